"""The estimators of F, one function per method of the review, named after its sections.

Each method function takes validated pixel matches (x1, x2), a numpy Generator ``rng``,
a :class:`~explorer.progress.Control` and its options, and returns a dict with at least
``F`` (pixel frame, any scale) and optionally ``inliers``, ``iterations``, ``solutions``,
``warnings`` and ``info``; or a str, the reason the data could not determine F.
:func:`explorer.geometry.fundamental.estimate.estimate_fundamental` wraps them.
"""

from __future__ import annotations

import numpy as np

from explorer._validate import MAX_SAMPLES
from explorer.failure import Undetermined
from explorer.geometry.epipolar import sampson_residuals, symmetric_residuals
from explorer.geometry.fundamental.analytic_rank2 import analytic_rank2_solution
from explorer.geometry.fundamental.criteria import epipolar_criterion, gradient_criterion
from explorer.geometry.fundamental.design import design_matrix, normalization
from explorer.geometry.fundamental.kernel import FundamentalKernel
from explorer.geometry.fundamental.linear import best_fixed_coefficient, eigen_solution
from explorer.geometry.fundamental.nonlinear import FTOL, refine
from explorer.geometry.fundamental.reprojection import reprojection_criterion
from explorer.geometry.fundamental.seven_point import seven_point_solutions
from explorer.geometry.fundamental.usac import usac
from explorer.geometry.homogeneous import enforce_rank2, to_homogeneous
from explorer.robust.lmeds import lmeds as lmeds_loop
from explorer.robust.lmeds import scale_problem
from explorer.robust.losses import HARD_REJECTION, LOSSES, robust_sigma
from explorer.robust.ransac import ransac as ransac_loop
from explorer.robust.sampling import BucketSampler, bounded_trials
from explorer.robust.uniform_sampler import UniformSampler

CRITERIA = {"epipolar": epipolar_criterion, "gradient": gradient_criterion, "reprojection": reprojection_criterion}


def seven_point(x1, x2, rng, control, *, normalize=True):
    """Section 3.1. All real solutions of the cubic; F is the one of least RMS residual."""
    norm = normalization(x1, x2, normalize)
    sols = [norm.denormalize(F) for F in seven_point_solutions(norm.x1, norm.x2)]
    if not sols:
        return Undetermined("the 7-point system is rank deficient: the matches do not determine F")
    costs = [np.mean(symmetric_residuals(F, x1, x2) ** 2) for F in sols]
    return {"F": sols[int(np.argmin(costs))], "solutions": sols}


def linear(x1, x2, rng, control, *, rank2=True, normalize=False):
    """Section 3.2.1: one coefficient set to -1, all nine tried, the best kept."""
    norm = normalization(x1, x2, normalize)
    F = best_fixed_coefficient(design_matrix(norm.x1, norm.x2), x1, x2, rank2=rank2, to_pixels=norm.denormalize)
    if F is None:
        return Undetermined("every one of the nine least-squares systems is rank deficient")
    return {"F": norm.denormalize(F)}


def eigen(x1, x2, rng, control, *, rank2=True, normalize=False):
    """Section 3.2.2 (with 3.2.3 when rank2): the least eigenvector of U_n^T U_n."""
    norm = normalization(x1, x2, normalize)
    return {"F": norm.denormalize(eigen_solution(design_matrix(norm.x1, norm.x2), rank2=rank2))}


def normalized(x1, x2, rng, control, *, rank2=True):
    """Section 3.2.5: Hartley's isotropic scaling, then the eigen method."""
    return eigen(x1, x2, rng, control, rank2=rank2, normalize=True)


def analytic_rank2(x1, x2, rng, control, *, normalize=True):
    """Section 3.3: rank 2 imposed inside the linear solution, 36 coefficient pairs."""
    norm = normalization(x1, x2, normalize)
    F, n_cand = analytic_rank2_solution(design_matrix(norm.x1, norm.x2))
    if F is None:
        return Undetermined("no coefficient pair gives a rank-2 solution")
    return {"F": norm.denormalize(F), "info": {"candidates": n_cand}}


def iterative_linear(x1, x2, rng, control, *, normalize=True, max_iter=10, tol=1e-10, rank2=True):
    """Section 3.4.1: the 8-point algorithm reweighted by w_i of eq. (16) until F settles."""
    norm = normalization(x1, x2, normalize)
    U = design_matrix(norm.x1, norm.x2)
    Fn = eigen_solution(U, rank2=False)
    it = 0
    for it in range(1, max_iter + 1):
        F = norm.denormalize(Fn)
        F = F / np.linalg.norm(F)
        w = _epipolar_weights(F, x1, x2)
        Fn_new = eigen_solution(U * w[:, None], rank2=False)
        change = min(np.linalg.norm(Fn_new - Fn), np.linalg.norm(Fn_new + Fn))
        Fn = Fn_new
        if change < tol:
            break
    Fn = enforce_rank2(Fn) if rank2 else Fn
    return {"F": norm.denormalize(Fn), "iterations": it}


def _epipolar_weights(F, x1, x2):
    """w_i of eq. (16): sqrt(1/(l1^2 + l2^2) + 1/(l1'^2 + l2'^2)) for a pixel F."""
    l2 = to_homogeneous(x1) @ F.T
    l1 = to_homogeneous(x2) @ F
    n1 = l1[:, 0] ** 2 + l1[:, 1] ** 2
    n2 = l2[:, 0] ** 2 + l2[:, 1] ** 2
    floor = 1e-12 * max(n1.max(initial=0.0), n2.max(initial=0.0), 1e-300)
    return np.sqrt(1.0 / np.maximum(n1, floor) + 1.0 / np.maximum(n2, floor))


def _initial(x1, x2, rng, control, init):
    start = METHOD_FUNCTIONS[init](x1, x2, rng, control)
    if isinstance(start, Undetermined):
        return start
    return enforce_rank2(start["F"])


def _lm_warning(lm, max_iter: int) -> str:
    """Why the Levenberg-Marquardt refinement stopped before a first-order optimum."""
    if lm.stalled:
        return "Levenberg-Marquardt stalled: no step lowered the cost, away from a minimum (ill-conditioned)"
    return f"Levenberg-Marquardt stopped after {max_iter} iterations"


def _minimize(x1, x2, rng, control, criterion, *, init, max_iter, sqrt_w=None, F0=None, ftol=FTOL, **stops):
    F0 = _initial(x1, x2, rng, control, init) if F0 is None else F0
    if isinstance(F0, Undetermined):
        return F0
    norm = normalization(x1, x2)
    ref = refine(x1, x2, F0, CRITERIA[criterion], norm=norm, sqrt_w=sqrt_w, max_iter=max_iter, ftol=ftol, **stops)
    info = {"map": (ref.map.i0, ref.map.j0, ref.map.k), "map_switches": ref.lm.switches, "cost": ref.lm.cost}
    warnings = () if ref.lm.converged else (_lm_warning(ref.lm, max_iter),)
    return {"F": ref.F, "iterations": ref.lm.iterations, "info": info, "warnings": warnings}


def nonlinear(x1, x2, rng, control, *, init="normalized", max_iter=100):
    """Section 3.4.2: distances to epipolar lines in both images (eq. 15), LM over the
    36-map parameterization, starting from ``init``."""
    return _minimize(x1, x2, rng, control, "epipolar", init=init, max_iter=max_iter)


def gradient(x1, x2, rng, control, *, init="normalized", max_iter=100):
    """Section 3.5: gradient-weighted epipolar errors f_i / g_i (eq. 21)."""
    return _minimize(x1, x2, rng, control, "gradient", init=init, max_iter=max_iter)


def reprojection(x1, x2, rng, control, *, init="gradient", max_iter=50):
    """Section 3.6: distances between observations and reprojections, the structure
    separated from F as in eq. (23)."""
    return _minimize(x1, x2, rng, control, "reprojection", init=init, max_iter=max_iter)


def m_estimator(x1, x2, rng, control, *, loss="tukey", c=None, init="normalized", max_iter=20, tol=1e-8):
    """Section 3.7.1: iteratively reweighted least squares on the gradient-weighted
    residuals, robust sigma by eq. (29), weights w(r / sigma) of ``loss``."""
    weight, c_default = LOSSES[loss]
    c = c_default if c is None else c
    F = _initial(x1, x2, rng, control, init)
    if isinstance(F, Undetermined):
        return F
    norm = normalization(x1, x2)
    sigma, w, it = 0.0, np.ones(len(x1)), 0
    for it in range(1, max_iter + 1):
        r = sampson_residuals(F, x1, x2)
        sigma = robust_sigma(r, 7)
        if sigma <= 0:
            break
        w = weight(r / sigma, c)
        if np.count_nonzero(w > 0) < 8:
            return Undetermined(f"the {loss} weights leave fewer than 8 matches (robust sigma {sigma:.3g} px)")
        ref = refine(x1, x2, F, gradient_criterion, norm=norm, sqrt_w=np.sqrt(w), max_iter=20)
        Fa, Fb = F / np.linalg.norm(F), ref.F / np.linalg.norm(ref.F)
        F = ref.F
        if min(np.linalg.norm(Fa - Fb), np.linalg.norm(Fa + Fb)) < tol:
            break
    r = sampson_residuals(F, x1, x2)
    inliers = w > 0 if loss in HARD_REJECTION else np.abs(r) <= 2.5 * max(sigma, 1e-300)
    return {"F": F, "inliers": inliers, "iterations": it, "info": {"sigma": sigma, "loss": loss, "c": c}}


def _sampler(x1, bucketing, buckets):
    """Zhang's bucketing, or uniform subsamples (integer draws) without it or when fewer
    than 7 buckets hold matches (with a warning then)."""
    sampler = BucketSampler(x1, 7, buckets) if bucketing else None
    if sampler is not None and sampler.bucketed:
        return sampler, ()
    warnings = ()
    if bucketing:
        warnings = (f"fewer than 7 of the {buckets}x{buckets} buckets hold matches: sampled uniformly",)
    return UniformSampler(len(x1), 7), warnings


#: The LM tolerance of the final fits of LMedS and RANSAC (:func:`_refine_inliers`). The
#: epipolar criterion's LM converges linearly there (each step lowers the cost ~100 times
#: less than the one before), so 1e-12 takes 6-8 steps a round where 1e-8 takes 4-5; the
#: cost left above the minimum is then ~1e-10 of it (~2N sigma^2 for N inliers), which puts
#: F within ~1e-3 standard errors of the minimum (one standard error costs ~sigma^2).
REFINE_FTOL = 1e-8
#: Most rounds of fit and re-inlier in :func:`_refine_inliers`. One round (LMedS's step 5
#: read literally) or two were measured worse for ransac, msac and lmeds on the synthetic
#: cases and the real pairs (docs/estimators.md): the inliers of a minimal model miss many.
REFINE_ROUNDS = 3


def _inliers(kernel, model, limit_sq):
    """(N,) whether each match's squared residual (the kernel's kind, px^2) under the
    normalized-frame ``model`` (3, 3) is at most ``limit_sq``."""
    return kernel.residuals_sq(model[None])[0] <= limit_sq


def _refine_inliers(x1, x2, kernel, outcome, rng, control, refine_f, limit_sq, rounds=REFINE_ROUNDS):
    """Step 5 of LMedS / the final fit of RANSAC: fit F to the inliers, recompute the inliers
    under it (squared residual <= limit_sq), repeated while the inlier set changes, at most
    ``rounds`` fits. The fits before the last only choose the next inliers: the normalized
    8-point method (3.2.5) on them (a set it would shrink below 8 is not taken). The last is
    the nonlinear method (eq. 15, LM to :data:`REFINE_FTOL`) on the final set, from the
    8-point F; the inliers returned are those of its F. Returns the pixel F (3, 3) and the
    inliers (N,) bool."""
    model, inliers = outcome.model, outcome.inliers
    if not refine_f:
        return kernel.to_pixels(model), inliers
    for _ in range(rounds - 1):
        fitted = kernel.fit(inliers)  # None with fewer than 8 inliers
        chosen = None if fitted is None else _inliers(kernel, fitted, limit_sq)
        if chosen is None or np.count_nonzero(chosen) < 8:  # keep the set the fit came from
            break
        model, same, inliers = fitted, np.array_equal(chosen, inliers), chosen
        if same:
            break
    F = kernel.to_pixels(model)
    if np.count_nonzero(inliers) < 8:
        return F, inliers
    out = _minimize(
        x1[inliers],
        x2[inliers],
        rng,
        control,
        "epipolar",
        init=None,
        max_iter=50,
        F0=F,
        predicted=True,
        ftol=REFINE_FTOL,
    )
    if isinstance(out, Undetermined):
        return F, inliers
    return out["F"], _inliers(kernel, kernel.from_pixels(out["F"]), limit_sq)


def lmeds(
    x1,
    x2,
    rng,
    control,
    *,
    n_samples=None,
    outlier_fraction=0.4,
    confidence=0.99,
    bucketing=True,
    buckets=8,
    refine=True,
):
    """Section 3.7.2: least median of squares with 7-point subsamples and bucketing; with
    ``n_samples=None`` the count of eq. 30 for ``outlier_fraction`` (163 at 40 %) grows when
    the best model shows more outliers (:mod:`explorer.robust.lmeds`)."""
    m = bounded_trials(outlier_fraction, confidence, 7) if n_samples is None else n_samples
    sampler, warnings = _sampler(x1, bucketing, buckets)
    kernel = FundamentalKernel(x1, x2, "symmetric")
    adaptive = (confidence, MAX_SAMPLES) if n_samples is None else None
    out = lmeds_loop(kernel, sampler, n_samples=m, rng=rng, control=control, adaptive=adaptive)
    if out is None:
        return Undetermined("no subsample gave a fundamental matrix (degenerate or repeated matches)")
    # the review's d1^2 + d2^2 is twice a point-to-line distance squared: sigma / sqrt(2) px
    problem = scale_problem(out.info["sigma"] / np.sqrt(2.0), x2)
    if problem:
        return Undetermined(problem)
    limit = (2.5 * out.info["sigma"]) ** 2
    F, inliers = _refine_inliers(x1, x2, kernel, out, rng, control, refine, limit)
    return {"F": F, "inliers": inliers, "iterations": out.iterations, "info": out.info, "warnings": warnings}


def _ransac_family(x1, x2, rng, control, variant, threshold, confidence, max_iter, bucketing, buckets, refine):
    sampler, warnings = _sampler(x1, bucketing, buckets)
    kernel = FundamentalKernel(x1, x2, "sampson")
    out = ransac_loop(
        kernel,
        sampler,
        threshold=threshold,
        confidence=confidence,
        max_iter=max_iter,
        rng=rng,
        variant=variant,
        control=control,
    )
    if out is None:
        return Undetermined("no subsample gave a fundamental matrix (degenerate or repeated matches)")
    F, inliers = _refine_inliers(x1, x2, kernel, out, rng, control, refine, threshold**2)
    return {"F": F, "inliers": inliers, "iterations": out.iterations, "info": out.info, "warnings": warnings}


def ransac(
    x1, x2, rng, control, *, threshold=1.0, confidence=0.99, max_iter=10000, bucketing=False, buckets=8, refine=True
):
    """Section 3.9: RANSAC with 7-point subsamples; ``threshold`` on the Sampson distance, px."""
    return _ransac_family(x1, x2, rng, control, "ransac", threshold, confidence, max_iter, bucketing, buckets, refine)


def msac(
    x1, x2, rng, control, *, threshold=1.0, confidence=0.99, max_iter=10000, bucketing=False, buckets=8, refine=True
):
    """MSAC (Torr and Zisserman 2000): truncated quadratic cost instead of the inlier count."""
    return _ransac_family(x1, x2, rng, control, "msac", threshold, confidence, max_iter, bucketing, buckets, refine)


def lo_ransac(
    x1, x2, rng, control, *, threshold=1.0, confidence=0.99, max_iter=10000, bucketing=False, buckets=8, refine=True
):
    """LO-RANSAC (Chum, Matas and Kittler 2003): each new best model locally optimized."""
    return _ransac_family(x1, x2, rng, control, "lo", threshold, confidence, max_iter, bucketing, buckets, refine)


METHOD_FUNCTIONS = {
    "seven_point": seven_point,
    "linear": linear,
    "eigen": eigen,
    "normalized": normalized,
    "analytic_rank2": analytic_rank2,
    "iterative_linear": iterative_linear,
    "nonlinear": nonlinear,
    "gradient": gradient,
    "reprojection": reprojection,
    "m_estimator": m_estimator,
    "lmeds": lmeds,
    "ransac": ransac,
    "msac": msac,
    "lo_ransac": lo_ransac,
    "usac": usac,
}
