"""``usac``: the default robust estimator of F, a USAC-class loop (see :mod:`explorer.robust.usac`).

Three thresholds, all Sampson distances in pixels (review 3.5: the first-order distance of
a match to the variety x2^T F x1 = 0):

* ``threshold`` scores the models: MSAC's truncation, or MAGSAC++'s largest threshold
  (sigma_max = threshold / 3.64), and counts the inliers of the stopping rule;
* ``lo_threshold`` (default: ``threshold``) selects the inliers that local optimisation and
  the final refinement refit;
* ``mask_threshold`` (default: ``threshold``) sets the returned inlier mask.

Exact duplicate matches are counted once (sampling, scores, the stopping rule) and
reported. After the loop, the run's least-cost minimal models within 7 outliers' loss of the
best go through degeneracy and local optimisation too (:func:`explorer.robust.usac._closing`:
on few matches an all-inlier minimal model seldom beats a locally optimised wrong
consensus, so the loop's LO never sees it). The best model is checked for a dominant plane once more at the end (the
minimal-sample test of DEGENSAC misses planes that only the whole consensus shows): when a
homography transfers half or more of its inliers, the plane-and-parallax recovery runs on
it with a larger sample and local optimisation; the better model is kept. Finally the
review's gradient criterion (3.5, LM over the 36 maps) refines F on the refinement inliers,
weighted by the score, and the result is kept only when its score does not get worse; then
MAGSAC++'s sigma-consensus refits every match with a largest threshold from the noise of
those inliers (:mod:`explorer.robust.sigma_consensus`; ``info['sigma_consensus_threshold']``).
"""

from __future__ import annotations

import functools

import numpy as np

from explorer._validate import MAX_SAMPLES
from explorer.failure import Undetermined
from explorer.geometry.fundamental.design import unique_matches
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.geometry.plane_search import plane_support
from explorer.robust.scores import make_score
from explorer.robust.sigma_consensus import sigma_consensus
from explorer.robust.usac import CLOSING_POOL, UsacOptions, local_optimization, model_costs, usac_loop

#: The recovery runs on a plane of this share of the best model's inliers or more; the search
#: finds such a plane with the estimator's ``confidence`` (eq. 30: 107 samples at 0.999).
#: At 0.99 (72 samples) the development pairs failed twice as often over 20 seeds (dino1 and
#: temple1, 46 and 30 matches, half of them on one plane: 0.20 failures a seed against 0.15).
DOMINANT_PLANE_SHARE = 0.5
#: Levenberg-Marquardt steps per round of sigma-consensus (a round of IRLS needs to lower its
#: weighted cost, not to converge: the next round reweights anyway).
SIGMA_LM_STEPS = 3
#: Levenberg-Marquardt steps of the final refinement before sigma-consensus: one step from
#: local optimisation's reweighted fit (already near the weighted Sampson minimum) gave the
#: same accuracy as ten over all the development data, 10 seeds (every case within one
#: standard error of the seeds; docs/estimators.md) at 2 % less time.
POLISH_STEPS = 1
#: Local optimisation's reweighting ends at a numerical fixed point: a reweighted fit that
#: moves F (unit norm) by at most this much with the same LO inliers (the next would move it
#: about 1e-3 times as much; exact fixed points never occur). The same results to 1e-4 px
#: over all the development data, 10 seeds; 4-5 % of the time at 1,000 matches.
IRLS_TOL = 1e-6


@functools.lru_cache(maxsize=32, typed=True)  # typed: 1 and True, 50 and 50.0 stay apart (validation tells them apart)
def _options(lo_t, confidence, min_iter, max_iter, local_optimization, degeneracy) -> UsacOptions:
    """The loop's options (frozen, validated once per distinct call: 18 us each time)."""
    return UsacOptions(
        lo_threshold=lo_t,
        confidence=confidence,
        min_iter=min_iter,
        max_iter=max_iter,
        local_optimization=local_optimization,
        degeneracy=degeneracy,
        closing=CLOSING_POOL,
        irls_tol=IRLS_TOL,
    )


def _dominant_plane(kernel, score, model, cost, options, rng):
    """(model, cost, share, plane): the plane-and-parallax recovery from the homography of
    the best model's inliers when it transfers at least half of them; ``plane`` (M,) bool
    marks the unique matches on that homography (None with fewer than 8 inliers)."""
    inl = np.flatnonzero(kernel.residuals_sq(model[None])[0] <= options.lo_threshold**2)
    if inl.size < 8:
        return model, cost, 0.0, None
    tol = np.sqrt(kernel.h_t2) * kernel.scales[1]  # the kernel's frame
    support, H, _ = plane_support(
        kernel.norm.x1[inl],
        kernel.norm.x2[inl],
        tol,
        rng,
        min_share=DOMINANT_PLANE_SHARE,
        confidence=options.confidence,
    )
    plane = np.zeros(kernel.n, bool)
    plane[inl[support]] = True
    share = float(support.mean())
    if share < DOMINANT_PLANE_SHARE or H is None:
        return model, cost, share, plane
    cands = kernel.plane_and_parallax(kernel.refit_homography(H), rng, 4 * 64)
    if not len(cands):
        return model, cost, share, plane
    c = model_costs(kernel, score, cands)
    j = int(np.argmin(c))
    cand, c_j = local_optimization(kernel, score, cands[j], float(c[j]), options, rng)
    return (cand, c_j, share, plane) if c_j < cost else (model, cost, share, plane)


def _polish(kernel, score, model, cost, options):
    """(model, cost, refined): the final refinement on the refinement inliers, weighted by
    the score at the refinement threshold (:data:`POLISH_STEPS` Levenberg-Marquardt steps),
    kept when that cost does not rise."""
    rs = make_score(score.name, float(options.lo_threshold))
    r2 = kernel.residuals_sq(model[None])[0]
    mp = kernel.polish(model, r2 <= options.lo_threshold**2, rs.weights(r2), max_iter=POLISH_STEPS)
    r2p = kernel.residuals_sq(mp[None])
    if float(rs.loss(r2p).sum()) <= float(rs.loss(r2).sum()) * (1.0 + 1e-9) + 1e-12:
        return mp, float(score.loss(r2p).sum()), True
    return model, cost, False


def _sigma_consensus(kernel, score, model, cost, lo_t):
    """(model, cost, threshold): the last step of the refinement (:mod:`explorer.robust.sigma_consensus`)."""

    def fit(F, w):
        return kernel.polish(F, w > 0, w, max_iter=SIGMA_LM_STEPS)

    out = sigma_consensus(model, lambda F: kernel.residuals_sq(F[None])[0], fit, lo_t, 7)
    if out.rounds:
        cost = float(score.loss(kernel.residuals_sq(out.model[None])).sum())
    return out.model, cost, out.threshold


def usac(
    x1,
    x2,
    rng,
    control,
    *,
    threshold=1.5,
    lo_threshold=None,
    mask_threshold=None,
    score="msac",
    confidence=0.999,
    min_iter=50,
    max_iter=MAX_SAMPLES,
    local_optimization=True,
    degeneracy=True,
    oriented=True,
    refine=True,
):
    """The USAC-class estimator of F (module docstring).

    A method function of :mod:`explorer.geometry.fundamental.methods`: validated pixel
    matches in, a dict out.

    Parameters
    ----------
    x1, x2 : ndarray, shape (N, 2)
        Matched points, pixels of image 1 and image 2 (x2^T F x1 = 0).
    rng : numpy.random.Generator
        Draws every sample.
    control : Control or None
        Progress and cancellation of the loop.
    threshold : float
        Pixels (Sampson distance): the score's threshold (MSAC's truncation, MAGSAC++'s
        largest) and the inliers of the stopping rule.
    lo_threshold : float, optional
        Pixels: the inliers of local optimisation and the final refinement (default:
        ``threshold``).
    mask_threshold : float, optional
        Pixels: the returned inlier mask (default: ``threshold``).
    score : {'msac', 'magsac'}
        The score of the models.
    confidence : float
        Of the stopping rule, counted on the unique matches.
    min_iter, max_iter : int
        Bounds on the number of minimal samples.
    local_optimization, degeneracy, oriented, refine : bool
        Local optimisation on every new best; DEGENSAC's test and the dominant-plane
        recovery; the oriented epipolar constraint on minimal samples; the final
        refinement (the gradient criterion, then sigma-consensus).

    Returns
    -------
    dict or Undetermined
        ``F`` (3, 3) in pixels, unit norm; ``inliers`` (N,) bool (within
        ``mask_threshold``); ``plane``: None or (mask (N,) bool of the dominant plane's
        matches, its tolerance in pixels); ``iterations``; ``info`` (thresholds, cost,
        duplicates, counters, the sigma-consensus threshold); ``warnings``. An
        :class:`~explorer.failure.Undetermined` (falsy) when the matches do not determine
        F.
    """
    first, inverse = unique_matches(x1, x2)
    if first.size < 8:
        return Undetermined(f"only {first.size} distinct matches (8 are needed): the others are exact duplicates")
    lo_t = threshold if lo_threshold is None else lo_threshold
    mask_t = threshold if mask_threshold is None else mask_threshold
    sc = make_score(score, float(threshold))
    kernel = UsacFundamentalKernel(x1[first], x2[first], lo_t)
    if not oriented:
        kernel.check_sample = lambda F, idx: np.ones(F.shape[:2], bool)
    args = (lo_t, confidence, min(min_iter, max_iter), max_iter, local_optimization, degeneracy)
    try:
        opts = _options(*args)
    except TypeError:  # an unhashable option: validated (and refused) when made
        opts = _options.__wrapped__(*args)
    out = usac_loop(kernel, sc, opts, rng, control)
    if out.model is None:
        if out.info["degenerate"]:
            return Undetermined(
                "a homography explains every sample that could be scored, and no two matches off it recover F: "
                "the scene is planar or the camera only rotated, so F is not determined (review section 5.2)"
            )
        return Undetermined(
            "no sample gave a fundamental matrix (degenerate, repeated or inconsistently oriented matches)"
        )
    model, cost, share, plane = out.model, out.cost, 0.0, None
    if degeneracy:
        model, cost, share, plane = _dominant_plane(kernel, sc, model, cost, opts, rng)
    polished, sigma_t = False, None
    if refine:
        model, cost, polished = _polish(kernel, sc, model, cost, opts)
        model, cost, sigma_t = _sigma_consensus(kernel, sc, model, cost, lo_t)
    r2 = kernel.residuals_sq(model[None])[0]
    inliers = (r2 <= mask_t**2)[inverse]
    n_dup = len(x1) - first.size
    warnings = (f"{n_dup} exact duplicate matches were counted once",) if n_dup else ()
    info = {
        "thresholds": {"score": float(threshold), "refine": float(lo_t), "mask": float(mask_t)},
        "score": score,
        "cost": float(cost),
        "duplicates": int(n_dup),
        "unique_matches": int(first.size),
        "degenerate_samples": out.info["degenerate"],
        "local_optimizations": out.info["local_optimizations"],
        "dominant_plane_share": share,
        "refined": polished,
        "sigma_consensus_threshold": sigma_t,  # MAGSAC++'s largest threshold of the last step (px)
        "refinement_inliers": int(np.count_nonzero(r2 <= lo_t**2)),  # of the unique matches
    }
    return {
        "F": kernel.to_pixels(model),
        "inliers": inliers,
        # the dominant plane found above, for the degeneracy check and the model selection
        "plane": None if plane is None else (plane[inverse], float(np.sqrt(kernel.h_t2))),
        "iterations": out.iterations,
        "info": info,
        "warnings": warnings,
    }
