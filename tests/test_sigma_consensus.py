"""The last step of the robust defaults' refinement: MAGSAC++'s sigma-consensus++ with a
largest threshold from the noise of the refinement inliers (explorer.robust.sigma_consensus)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.robust.scores import MagsacScore
from explorer.robust.sigma_consensus import NOISE_PRIOR, adaptive_threshold, sigma_consensus


@given(sigma=st.floats(0.2, 3.0), seed=st.integers(0, 2**32 - 1))
@settings(max_examples=25, deadline=None)
def test_the_threshold_is_k_times_twice_the_noise_of_the_inliers(sigma, seed):
    rng = np.random.default_rng(seed)
    r = np.r_[rng.normal(0.0, sigma, 4000), rng.uniform(20 * sigma, 50 * sigma, 1000)]  # outliers beyond lo
    t = adaptive_threshold(r**2, 10 * sigma, 7)
    # eq. 29 on the inliers is sigma to the spread of a median of |N(0, sigma)| over 4000 draws:
    # relative sd 1 / (2 sqrt(n) f(m) m) = 1.167 / sqrt(n) = 1.8 %; the bound is 5 sd (it was
    # 6 %, 3.3 sd, which one of hypothesis's draws in a few hundred crossed: 6.2 %);
    # k = 3.64 (MAGSAC++'s chi_4 quantile)
    assert abs(t / (3.64 * NOISE_PRIOR * sigma) - 1.0) < 5 * 1.167 / np.sqrt(4000)


def test_no_threshold_without_enough_inliers_or_noise():
    assert adaptive_threshold(np.r_[np.full(8, 0.25), np.full(50, 100.0)], 1.0, 7) is None
    assert adaptive_threshold(np.zeros(50), 1.0, 7) is None
    out = sigma_consensus(np.eye(3), lambda m: np.zeros(50), lambda m, w: m + 1.0, 1.0, 8)
    assert out.threshold is None and out.rounds == 0 and np.array_equal(out.model, np.eye(3))


def _line_problem(rng, n=400, noise=0.5, outliers=0.3):
    """y = a x + b with Gaussian noise and gross outliers: residual functions of (a, b)."""
    x = rng.uniform(-10, 10, n)
    y = 2.0 * x + 1.0 + rng.normal(0, noise, n)
    bad = rng.random(n) < outliers
    y[bad] += rng.uniform(-40, 40, bad.sum())

    def residuals_sq(m):
        return (y - m[0] * x - m[1]) ** 2

    def fit(m, w):
        A = np.c_[x, np.ones(n)] * np.sqrt(w)[:, None]
        return np.linalg.lstsq(A, y * np.sqrt(w), rcond=None)[0]

    return residuals_sq, fit


def test_the_cost_never_rises_and_a_worse_fit_is_refused():
    rng = np.random.default_rng(3)
    residuals_sq, fit = _line_problem(rng)
    start = np.array([2.05, 0.8])
    out = sigma_consensus(start, residuals_sq, fit, 1.5, 2)
    score = MagsacScore(out.threshold)
    assert out.rounds >= 1
    assert score.loss(residuals_sq(out.model)).sum() < score.loss(residuals_sq(start)).sum()
    assert np.abs(out.model - [2.0, 1.0]).max() < 0.1  # 0.5 px noise on ~280 inliers
    worse = sigma_consensus(start, residuals_sq, lambda m, w: m + 0.5, 1.5, 2)
    assert worse.rounds == 0 and np.array_equal(worse.model, start) and worse.threshold == out.threshold
