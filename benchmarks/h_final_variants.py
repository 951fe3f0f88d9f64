"""Noise-adaptive final stages of the robust H default, measured by benchmarks/h_variants.py
(issue 11; docs/estimators.md, "Noise-adaptive final stages").

Each is a function ``(kernel, model, cost, sc, rs) -> (model, cost, refined, threshold)`` of
:func:`explorer.planar.usac_homography.final_refinement`'s signature, set in its place for a
variant's calls only: ``kernel`` the :class:`~explorer.planar.usac_homography.UsacHomographyKernel`,
``model`` the loop's best H (normalized frame) of cost ``cost`` under the loop's score ``sc``,
``rs`` the score at the refinement threshold T (sqrt(3) x 3 px). The residual r of a match is
the one of the final refinement (sqrt(2) x its Sampson distance, pixels): with Gaussian noise
s on the four coordinates of a match, r is Rayleigh of scale s_r = sqrt(2) s (two degrees of
freedom), so its median is s_r sqrt(2 ln 2) and r <= k_q s_r, k_q = sqrt(chi2_2(q)), holds
with probability q.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from scipy import special
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

import explorer.planar.usac_homography as uh
import explorer.robust.sigma_consensus as sigma_consensus
from explorer.robust.least_variance import M_CONSTANTS as LV_CONSTANTS
from explorer.robust.least_variance import FinalReweighting, chi_scale
from explorer.robust.scores import MagsacScore, make_score

#: The M-estimators' tuning constants in units of the scale (95 % efficiency at a Gaussian).
M_CONSTANTS = {**LV_CONSTANTS, "tukey": 4.685}
#: At least this many residuals within T give a scale (fewer: the default's final stage).
MIN_SCALE = 10


def _sigma_step(kernel, model, cost, sc, threshold):
    """The last step as it was before the least-variance choice (issue 11): sigma-consensus
    alone. (model, cost, its FinalReweighting)."""
    last = sigma_consensus.sigma_consensus(model, kernel.final_residuals_sq, kernel.polish, threshold, 8)
    if last.rounds:
        model, cost = last.model, _cost(kernel, last.model, sc)
    return model, cost, FinalReweighting(last.model, "sigma-consensus", last.threshold, last.rounds, {})


def sigma_final(kernel, model, cost, sc, rs):
    """The final stage before the least-variance choice: the LM step, then :func:`_sigma_step`."""
    model, cost, refined = uh.lm_step(kernel, model, cost, sc, rs)
    return (*_sigma_step(kernel, model, cost, sc, rs.threshold)[:2], refined, None)


#: The final stage the variants below were measured against, and fall back on: the default's
#: before the least-variance choice (the variants take its module-level name while they run).
DEFAULT_FINAL = sigma_final


def chi_quantile(q: float, dof: int = 2) -> float:
    """k with P(chi_dof <= k) = q."""
    return float(np.sqrt(special.chdtri(dof, 1.0 - q)))


def rayleigh_scale(r: np.ndarray, T: float) -> float:
    """The scale s of a Rayleigh distribution truncated at ``T`` whose median is that of the
    residuals ``r`` (all <= T): the robust noise scale of a consensus, corrected for its cut
    (:func:`explorer.robust.least_variance.chi_scale` of two degrees of freedom)."""
    return chi_scale(r, T, 2)


def _residuals(kernel, model):
    r = np.sqrt(kernel.final_residuals_sq(model))
    return np.where(np.isfinite(r), r, np.inf)


def _cost(kernel, model, sc):
    return float(sc.loss(kernel.residuals_sq(model[None])).sum())


def adaptive_set(q: float, consensus: str | None = "adaptive", fixed_point: bool = False):
    """Idea 1: the refinement inliers within min(T, k_q s_hat), s_hat the truncation-corrected
    Rayleigh scale of the loop model's residuals within T (``fixed_point``: T replaced by
    k_q s_hat until it stops moving); the LM step on them, then sigma-consensus with its
    scale from the same set (``consensus`` 'adaptive'), from the residuals within T ('T'),
    or none (None)."""
    k = chi_quantile(q)

    def final(kernel, model, cost, sc, rs):
        T = t = rs.threshold
        r = _residuals(kernel, model)
        for _ in range(20 if fixed_point else 1):
            if np.count_nonzero(r <= t) < MIN_SCALE:
                return DEFAULT_FINAL(kernel, model, cost, sc, rs)
            t_new = min(T, k * rayleigh_scale(r[r <= t], t))
            done, t = abs(t_new - t) <= 1e-6 * t, t_new
            if done:
                break
        model, cost, refined = uh.lm_step(kernel, model, cost, sc, make_score(rs.name, float(t)))
        if consensus is None:
            return model, cost, refined, None
        model, cost, last = _sigma_step(kernel, model, cost, sc, t if consensus == "adaptive" else T)
        return model, cost, refined, last

    return final


def _irls(kernel, model, sc, weights_of, rounds=10):
    """Reweighted LM steps from ``model``: weights_of(r (N,)) -> (N,) weights, re-evaluated
    on each round's residuals, until H stops moving. (model, cost, refined, None)."""
    for _ in range(rounds):
        w = weights_of(_residuals(kernel, model))
        if w is None:
            break
        cand = kernel.polish(model, w)
        moved = min(np.linalg.norm(cand - model), np.linalg.norm(cand + model))
        model = cand
        if moved < 1e-8:
            break
    return model, _cost(kernel, model, sc), True, None


def m_estimator(kind: str, capped: bool = True):
    """Idea 2: IRLS of an M-estimator (``kind`` of M_CONSTANTS) whose scale is re-estimated
    each round (:func:`rayleigh_scale` of the residuals within T), from the loop's model;
    ``capped``: weight 0 beyond T."""
    c = M_CONSTANTS[kind]

    def weight(u):
        if kind == "cauchy":
            return 1.0 / (1.0 + u * u)
        if kind == "huber":
            return np.minimum(1.0, 1.0 / np.maximum(u, 1e-12))
        return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)

    def final(kernel, model, cost, sc, rs):
        T = rs.threshold

        def weights_of(r):
            if np.count_nonzero(r <= T) < MIN_SCALE:
                return None
            w = np.where(
                np.isfinite(r), weight(np.where(np.isfinite(r), r, 0.0) / (c * rayleigh_scale(r[r <= T], T))), 0
            )
            return np.where(r <= T, w, 0.0) if capped else w

        return _irls(kernel, model, sc, weights_of)

    return final


def mixture_weights(r: np.ndarray, T: float, rounds: int = 50) -> np.ndarray:
    """EM of a mixture on the residuals ``r`` (all <= T): inliers Rayleigh(s), outliers
    uniform in the disc of radius T of the residual's plane (density 2 r / T^2); returns
    each residual's posterior probability of being an inlier."""
    s, eps = rayleigh_scale(r, T), 0.05
    for _ in range(rounds):
        odds = eps / (1 - eps) * 2 * s * s / (T * T) * np.exp(np.minimum(r * r / (2 * s * s), 700.0))
        p = 1.0 / (1.0 + odds)
        s_new, eps_new = np.sqrt((p * r * r).sum() / (2 * p.sum())), float(np.clip(1 - p.mean(), 1e-6, 1 - 1e-6))
        done = abs(s_new - s) <= 1e-6 * s and abs(eps_new - eps) <= 1e-6
        s, eps = s_new, eps_new
        if done:
            break
    return p


def mixture(hard: bool = False, consensus: bool = False):
    """Idea 1 by likelihood: the final fit weighted by the posterior inlier probabilities of
    :func:`mixture_weights` on the residuals within T, re-estimated each round (``hard``:
    weight 1 where it is above 1/2, else 0); ``consensus``: sigma-consensus after it."""

    def final(kernel, model, cost, sc, rs):
        T = rs.threshold

        def weights_of(r):
            m = r <= T
            if np.count_nonzero(m) < MIN_SCALE:
                return None
            p = mixture_weights(r[m], T)
            w = np.zeros(len(r))
            w[m] = (p > 0.5) if hard else p
            return w

        model, cost, refined, _ = _irls(kernel, model, sc, weights_of, rounds=5)
        if not consensus:
            return model, cost, refined, None
        model, cost, last = _sigma_step(kernel, model, cost, sc, T)
        return model, cost, refined, last

    return final


def consensus_two_dof(lm_first: bool = True, prior: float = 2.0):
    """Sigma-consensus with the residual's own two degrees of freedom: MAGSAC++'s weights of
    chi_2 (not chi_4) and sigma_max = ``prior`` x the Rayleigh scale of the residuals within
    T (not 2 x eq. 29's 1.4826 x their median), threshold k_0.99 sigma_max; the rest of
    :func:`explorer.robust.sigma_consensus.sigma_consensus` as it is (its score and threshold
    replaced for the call); ``lm_first``: the default's LM step before it."""
    k = chi_quantile(0.99)

    def threshold(r2, lo_threshold, n_params):
        r = np.sqrt(r2[r2 <= lo_threshold**2])
        return k * prior * rayleigh_scale(r, lo_threshold) if r.size >= MIN_SCALE else None

    def final(kernel, model, cost, sc, rs):
        refined = False
        if lm_first:
            model, cost, refined = uh.lm_step(kernel, model, cost, sc, rs)
        saved = sigma_consensus.MagsacScore, sigma_consensus.adaptive_threshold
        sigma_consensus.MagsacScore, sigma_consensus.adaptive_threshold = partial(MagsacScore, dof=2), threshold
        try:
            model, cost, last = _sigma_step(kernel, model, cost, sc, rs.threshold)
        finally:
            sigma_consensus.MagsacScore, sigma_consensus.adaptive_threshold = saved
        return model, cost, refined, last

    return final


def gold_standard_polish(kernel, H, weights, max_nfev=50):
    """Idea 3: the gold standard (Hartley & Zisserman 4.5) in place of the Sampson LM: H and
    corrected points of image 1 minimising the weighted reprojection errors in both images
    (pixels) of the points of positive ``weights``; normalized frame H in and out."""
    pm = np.flatnonzero(weights[: kernel.n_points] > 0)
    if pm.size < 5:
        return H
    n, sw = pm.size, np.sqrt(weights[pm])
    H = H / np.abs(H).max()
    free = np.arange(9) != int(np.argmax(np.abs(H.ravel())))
    x1, x2 = kernel.h1[:2, pm], kernel.h2[:2, pm]

    def unpack(p):
        h = H.ravel().copy()
        h[free] = p[:8]
        return h.reshape(3, 3), p[8:].reshape(2, n)

    def fun(p):
        Hm, xh = unpack(p)
        y = Hm @ np.vstack([xh, np.ones(n)])
        return np.concatenate([((x1 - xh) / kernel.s1 * sw).ravel(), ((x2 - y[:2] / y[2]) / kernel.s2 * sw).ravel()])

    J, i = lil_matrix((4 * n, 8 + 2 * n), dtype=int), np.arange(n)
    for c in range(2):
        J[c * n + i, 8 + c * n + i] = 1
        J[2 * n + c * n + i, :8] = 1
        J[2 * n + c * n + i, 8 + i] = 1
        J[2 * n + c * n + i, 8 + n + i] = 1
    try:
        with np.errstate(all="ignore"):
            p0 = np.concatenate([H.ravel()[free], x1.ravel()])
            sol = least_squares(fun, p0, jac_sparsity=J, method="trf", max_nfev=max_nfev, x_scale="jac")
    except (ValueError, np.linalg.LinAlgError):
        return H
    out = unpack(sol.x)[0]
    return out / np.linalg.norm(out) if np.all(np.isfinite(out)) else H


def gold_standard(kernel, model, cost, sc, rs):
    """The default's final stage with :func:`gold_standard_polish` for both its LM step and
    sigma-consensus's refits."""
    kernel.polish = lambda H, w, max_nfev=50: gold_standard_polish(kernel, H, w, max_nfev)
    try:
        return DEFAULT_FINAL(kernel, model, cost, sc, rs)
    finally:
        del kernel.polish


class AdaptiveLoKernel(uh.UsacHomographyKernel):
    """The kernel with local optimisation's reweighting noise-adaptive too: its IRLS weights
    at min(T, k_0.99 s_hat) (s_hat of the residuals within T) instead of at T."""

    def irls_weights(self, H, r2, score):
        r = np.sqrt(r2[r2 <= score.t2])
        if r.size < MIN_SCALE:
            return score.weights(r2)
        t = min(score.threshold, chi_quantile(0.99) * rayleigh_scale(r, score.threshold))
        return make_score(score.name, float(t)).weights(r2)


#: name: final stage, for benchmarks/h_variants.py
FINAL_STAGES = {
    "refinement set k_0.95 s_hat (+ sigma-consensus on it)": adaptive_set(0.95),
    "refinement set k_0.99 s_hat (+ sigma-consensus on it)": adaptive_set(0.99),
    "refinement set k_0.999 s_hat (+ sigma-consensus on it)": adaptive_set(0.999),
    "refinement set k_0.99 s_hat, sigma-consensus's scale within T": adaptive_set(0.99, "T"),
    "refinement set k_0.99 s_hat, fixed-point scale": adaptive_set(0.99, fixed_point=True),
    "refinement set k_0.95 s_hat, LM only": adaptive_set(0.95, None),
    "refinement set k_0.99 s_hat, LM only": adaptive_set(0.99, None),
    "refinement set k_0.999 s_hat, LM only": adaptive_set(0.999, None),
    "Cauchy IRLS, scale each round, within T": m_estimator("cauchy"),
    "Huber IRLS, scale each round, within T": m_estimator("huber"),
    "Tukey IRLS, scale each round, within T": m_estimator("tukey"),
    "Cauchy IRLS, scale each round, every match": m_estimator("cauchy", capped=False),
    "mixture EM weights": mixture(),
    "mixture EM, posterior > 1/2": mixture(hard=True),
    "mixture EM weights, then sigma-consensus": mixture(consensus=True),
    "sigma-consensus with 2 dof": consensus_two_dof(),
    "sigma-consensus with 2 dof, no LM step": consensus_two_dof(lm_first=False),
    "gold-standard LM (not Sampson)": gold_standard,
    "sigma-consensus alone (before the least-variance choice)": sigma_final,
}
