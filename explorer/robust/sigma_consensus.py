"""The last step of the robust defaults' final refinement: MAGSAC++'s sigma-consensus++
(Barath, Noskova, Ivashechkin and Matas, CVPR 2020) with a largest noise scale measured on
the refinement inliers.

After the least-squares refinement of the inliers within the refinement threshold, the
noise scale of those inliers is estimated by the review's robust standard deviation
(eq. 29: sigma = 1.4826 [1 + 5 / (n - p)] median |r|). MAGSAC++ marginalises the unknown
sigma uniformly over [0, sigma_max]; sigma_max = 2 sigma_hat makes that prior's mean the
measured scale, and the score's largest threshold is k sigma_max (k = 3.64, the 0.99
quantile of the chi distribution of :class:`~explorer.robust.scores.MagsacScore`): about
10.8 times the median residual. Iteratively reweighted least squares with MAGSAC++'s
weights at that threshold then refits ALL matches (weights 1 at r = 0, 0 from the
threshold on): the inliers that a hard cut dropped in the tails of the noise come back
with smaller weights, the near outliers that it kept lose theirs. Each round is kept only
when MAGSAC++'s loss at that threshold falls, so the step never makes its own cost worse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from explorer.robust.losses import robust_sigma
from explorer.robust.scores import MagsacScore

#: sigma_max / sigma_hat: the uniform prior of MAGSAC++ on [0, sigma_max] has mean sigma_hat.
NOISE_PRIOR = 2.0
#: A noise scale (pixels) at or below this is none: far below any measurement, and it keeps the
#: threshold's square and MagsacScore's table scale finite.
MIN_SIGMA = 1e-100
#: IRLS rounds (each a weighted least-squares refit of every match of positive weight).
ROUNDS = 4
_K = float(np.sqrt(special.chdtri(4, 0.01)))  # MagsacScore's k: threshold = k sigma_max


@dataclass(frozen=True)
class SigmaConsensus:
    """The outcome: ``model`` (the input where no round lowered the cost), the largest
    threshold used (pixels; None when the inliers do not give a noise scale) and the rounds
    kept."""

    model: np.ndarray
    threshold: float | None
    rounds: int


def adaptive_threshold(r2: np.ndarray, lo_threshold: float, n_params: int) -> float | None:
    """MAGSAC++'s largest threshold (pixels) from the squared residuals ``r2`` (N,) of all
    matches: k NOISE_PRIOR sigma_hat, sigma_hat eq. 29 on those within ``lo_threshold``;
    None with fewer than ``n_params + 2`` such inliers or a noise scale of at most
    ``MIN_SIGMA`` (exact data: nothing to marginalise)."""
    r = np.sqrt(r2[r2 <= lo_threshold**2])
    if r.size < n_params + 2:
        return None
    sigma = robust_sigma(r, n_params)
    return _K * NOISE_PRIOR * sigma if sigma > MIN_SIGMA else None


def sigma_consensus(model, residuals_sq, fit, lo_threshold: float, n_params: int) -> SigmaConsensus:
    """IRLS with MAGSAC++'s weights at :func:`adaptive_threshold` from ``model``.

    residuals_sq(model) -> (N,) squared residuals in pixels of every match;
    fit(model, weights (N,)) -> the model minimising the weighted squared residuals (from
    ``model``, of the matches of positive weight). ``n_params``: the model's degrees of
    freedom (7 for F, 8 for H)."""
    r2 = residuals_sq(model)
    t = adaptive_threshold(r2, lo_threshold, n_params)
    if t is None:
        return SigmaConsensus(model, None, 0)
    score = MagsacScore(t)
    cost, kept = float(score.loss(r2).sum()), 0
    for _ in range(ROUNDS):
        cand = fit(model, score.weights(r2))
        r2c = residuals_sq(cand)
        c = float(score.loss(r2c).sum())
        if not np.isfinite(c) or c >= cost:
            break
        drop, model, r2, cost, kept = cost - c, cand, r2c, c, kept + 1
        if drop <= 1e-4 * cost:
            break
    return SigmaConsensus(model, float(t), kept)
