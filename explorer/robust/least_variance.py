"""The last step of the robust default of H: the final weights chosen by the data, between
MAGSAC++'s sigma-consensus and the classical M-estimators, by the least asymptotic variance.

Sigma-consensus (:mod:`explorer.robust.sigma_consensus`) is the tightest reweighting when
the inliers' noise is Gaussian, and it is the step the default keeps there. Real detectors'
noise is not Gaussian: a real matcher's inliers have a heavier tail (sub-pixel localisation
for most matches, a few matches off by one or two pixels — repeated texture, a keypoint
shifted by the warp), under which a bounded-influence M-estimator wastes less of the data.
Which of them fits the data is measured on the data, by the classical criterion of adaptive
M-estimation (Huber, *Robust Statistics*, 1981, 3.2 and 7.6; Hogg 1974): the asymptotic
variance of the estimate. With residual vectors e_i of d degrees of freedom (d = 2 for the
residual of a point under H: sqrt(2) x its Sampson distance, the final refinement's
residual) and a weight function w of their norm r, the estimating equation
sum_i J_i^T w(r_i) e_i = 0 has the sandwich covariance (A / B^2) (J^T J)^-1 with
A = E[w^2 r^2] / d and B = E[w + r w'(r) / d] (for isotropic e: E[e e^T / r^2] = I / d).
The design J^T J is the same for every w, so the factor A / B^2 ranks the weight functions;
least squares (w = 1) gives E[r^2] / d, the variance of one coordinate.

:func:`final_reweighting` evaluates that factor on the residuals within the refinement
threshold T for sigma-consensus's weights (at its own threshold) and for Huber's and
Cauchy's weights (their 95 %-efficiency constants times the noise scale of those residuals,
weight 0 beyond T), and takes an M-estimator only when its factor is smaller than
sigma-consensus's by more than 1.645 standard errors of the log of their ratio (the delta
method over the residuals: a one-sided test at 5 %). Gaussian noise therefore keeps
sigma-consensus, to the bit (of the 300 synthetic planes at 0.5-1 px of noise of
benchmarks/robust.py one passes the test, at 70 % outliers); SIFT matches of real images
under known warps take an M-estimator (their factor ratio Huber / sigma-consensus is about
0.78) and gain in accuracy: 5.9 % on the median of the 42 cases it was found on, 2-2.5 %
on two fresh sets of warps (docs/estimators.md, "The last step's weights, chosen by the data").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, special

from explorer.robust.sigma_consensus import MIN_SIGMA, MagsacScore, adaptive_threshold, sigma_consensus
from explorer.robust.sigma_consensus import ROUNDS as SIGMA_ROUNDS

#: The M-estimators' tuning constants in units of the noise scale (95 % efficiency at a Gaussian).
M_CONSTANTS = {"huber": 1.345, "cauchy": 2.385}
#: The test's one-sided 5 % quantile of the standard normal.
Z_TEST = 1.645
#: At least this many residuals within the threshold give a noise scale and a test.
MIN_RESIDUALS = 10
#: The M-estimator's IRLS rounds at most: sigma-consensus's budget (each an LM refit).
ROUNDS = SIGMA_ROUNDS


@dataclass(frozen=True)
class FinalReweighting:
    """The outcome: ``model`` (the input where no round lowered the cost), ``weights`` (the
    chosen weight function: 'sigma-consensus', 'huber' or 'cauchy'), ``threshold``
    (sigma-consensus's largest threshold in pixels, or None), ``rounds`` kept and the
    variance ``factors`` (px^2) that chose them (empty when not measured)."""

    model: np.ndarray
    weights: str
    threshold: float | None
    rounds: int
    factors: dict


def chi_scale(r: np.ndarray, T: float, dof: int) -> float:
    """The scale s of a chi distribution of ``dof`` degrees of freedom (a Rayleigh for 2),
    truncated at ``T``, whose median is that of the residuals ``r`` (all <= T, pixels): the
    noise scale of an inlier set, corrected for its cut. 0 for a median of at most
    ``MIN_SIGMA`` (no noise to measure)."""
    m = float(np.median(r))
    if not m > MIN_SIGMA:
        return 0.0
    s0 = m / np.sqrt(2.0 * special.gammaincinv(dof / 2.0, 0.5))  # the untruncated median

    def gap(s):  # F(m) - F(T) / 2, F the CDF of s chi_dof: decreasing in s
        return special.gammainc(dof / 2.0, m * m / (2 * s * s)) - 0.5 * special.gammainc(dof / 2.0, T * T / (2 * s * s))

    return float(optimize.brentq(gap, s0, 50 * s0)) if gap(s0) > 0 > gap(50 * s0) else s0


def m_weights(kind: str, c: float, T: float):
    """The weight function r (N,) -> (N,) of the M-estimator ``kind`` ('huber' or 'cauchy')
    of scale ``c`` (pixels), 0 beyond ``T``."""
    if kind == "huber":
        return lambda r: np.where(r <= T, np.minimum(1.0, c / np.maximum(r, 1e-300)), 0.0)
    if kind == "cauchy":
        return lambda r: np.where(r <= T, 1.0 / (1.0 + (r / c) ** 2), 0.0)
    raise ValueError(f"kind: unknown M-estimator {kind!r}; known: {sorted(M_CONSTANTS)}")


def m_loss(kind: str, c: float, T: float, r: np.ndarray) -> float:
    """The summed loss rho of the M-estimator whose weights are :func:`m_weights` (w = rho' / r),
    constant beyond ``T``."""
    u = np.minimum(r, T)
    if kind == "huber":
        rho = np.where(u <= c, u * u / 2, c * u - c * c / 2)
    else:
        rho = c * c / 2 * np.log1p((u / c) ** 2)
    return float(rho.sum())


def variance_terms(w_of, r: np.ndarray, dof: int):
    """Per residual, the terms (a (N,), b (N,)) of the asymptotic variance factor
    mean(a) / mean(b)^2 (px^2) of the weight function ``w_of`` under the residuals ``r``
    (N,) of ``dof`` degrees of freedom: a = w^2 r^2 / dof, b = w + r w'(r) / dof (module
    docstring); r w'(r) = dw / d ln r by central differences."""
    h = 1e-4
    w = w_of(r)
    dw = (w_of(r * np.exp(h)) - w_of(r * np.exp(-h))) / (2 * h)
    return w * w * r * r / dof, w + dw / dof


def factor(terms) -> float:
    """mean(a) / mean(b)^2 of :func:`variance_terms` (inf where mean(b) <= 0)."""
    a, b = terms
    return float(a.mean() / b.mean() ** 2) if b.mean() > 0 else np.inf


def tighter(new, old, z: float | None = None) -> bool:
    """Whether the variance factor of the terms ``new`` is below that of ``old`` (both of
    :func:`variance_terms` on the same residuals) by more than ``z`` (default ``Z_TEST``)
    standard errors of the log of their ratio (the delta method over the residuals)."""
    z = Z_TEST if z is None else z
    (an, bn), (ao, bo) = new, old
    means = an.mean(), bn.mean(), ao.mean(), bo.mean()
    if min(means) <= 0 or an.size < 2:
        return False
    An, Bn, Ao, Bo = means
    log_ratio = np.log(An) - 2 * np.log(Bn) - np.log(Ao) + 2 * np.log(Bo)
    zi = an / An - 2 * bn / Bn - ao / Ao + 2 * bo / Bo
    return bool(log_ratio < -z * zi.std(ddof=1) / np.sqrt(zi.size))


def choose(r: np.ndarray, T: float, t_sigma: float, dof: int):
    """(name, factors): the weight function of least variance factor for the residuals ``r``
    (N,) of every match — sigma-consensus at its largest threshold ``t_sigma`` unless an
    M-estimator is :func:`tighter` (the residuals within ``T``)."""
    inl = r[r <= T]
    magsac = MagsacScore(t_sigma)
    base = variance_terms(lambda x: magsac.weights(x * x), inl, dof)
    factors = {"sigma-consensus": factor(base)}
    s = chi_scale(inl, T, dof)
    best = "sigma-consensus"
    if not s > 0:  # no noise to measure (every residual within T is zero)
        return best, factors
    for kind, k in M_CONSTANTS.items():
        terms = variance_terms(m_weights(kind, k * s, T), inl, dof)
        factors[kind] = factor(terms)
        if factors[kind] < factors[best] and tighter(terms, base):
            best = kind
    return best, factors


def _moved(a, b) -> float:
    """How far model ``b`` is from ``a`` as homogeneous models (unit norm, either sign);
    the plain distance where either is zero."""
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if not (na > 0 and nb > 0):
        return float(np.linalg.norm(a - b))
    return float(min(np.linalg.norm(a / na - b / nb), np.linalg.norm(a / na + b / nb)))


def m_estimate(model, residuals_sq, fit, kind: str, T: float, dof: int):
    """IRLS of the M-estimator ``kind`` from ``model`` (``residuals_sq`` and ``fit`` as for
    :func:`final_reweighting`; ``T`` pixels), its scale (M_CONSTANTS x
    :func:`chi_scale`) re-measured on each round's residuals within ``T``: at most ROUNDS
    rounds, each kept only when its loss at that scale falls, and the last when it falls by
    at most 1e-4 of itself (sigma-consensus's rules). (model, rounds kept)."""
    kept, r = 0, np.sqrt(residuals_sq(model))
    for _ in range(ROUNDS):
        inl = r[r <= T]
        c = M_CONSTANTS[kind] * chi_scale(inl, T, dof) if inl.size >= MIN_RESIDUALS else 0.0
        if not c > 0:
            break
        cand = fit(model, m_weights(kind, c, T)(r))
        rc = np.sqrt(residuals_sq(cand))
        before, after = m_loss(kind, c, T, r), m_loss(kind, c, T, rc)
        if not (np.all(np.isfinite(cand)) and np.isfinite(after) and after < before):
            break
        settled = before - after <= 1e-4 * after or _moved(model, cand) < 1e-8
        model, r, kept = cand, rc, kept + 1
        if settled:
            break
    return model, kept


def final_reweighting(model, residuals_sq, fit, lo_threshold: float, n_params: int, dof: int) -> FinalReweighting:
    """The last step of the final refinement from ``model``: sigma-consensus
    (:func:`explorer.robust.sigma_consensus.sigma_consensus`, the same arguments) or the
    M-estimator that :func:`choose` finds tighter on the residuals within ``lo_threshold``
    (pixels), of ``dof`` degrees of freedom each.

    ``model``: a homogeneous model array (H or F, (3, 3), in the caller's frame: usac's
    normalized one); residuals_sq(model) -> (N,) squared residuals in pixels of every match
    (inf where undefined); fit(model, weights (N,)) -> the model minimising the weighted
    squared residuals of the matches of positive weight; ``n_params``: the model's degrees
    of freedom (8 for H). Returns a :class:`FinalReweighting` (its model in the same frame)."""
    r2 = residuals_sq(model)
    r = np.sqrt(np.where(np.isfinite(r2), r2, np.inf))
    t = adaptive_threshold(r2, lo_threshold, n_params)
    kind, factors = "sigma-consensus", {}
    if t is not None and np.count_nonzero(r <= lo_threshold) >= MIN_RESIDUALS:
        kind, factors = choose(r, lo_threshold, t, dof)
    if kind == "sigma-consensus":
        last = sigma_consensus(model, residuals_sq, fit, lo_threshold, n_params)
        return FinalReweighting(last.model, kind, last.threshold, last.rounds, factors)
    out, kept = m_estimate(model, residuals_sq, fit, kind, lo_threshold, dof)
    return FinalReweighting(out, kind, None, kept, factors)
