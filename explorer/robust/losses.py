"""Robust rho functions and their weight functions w(x) = psi(x) / x (review 3.7.1).

Every weight function takes x = r / sigma (residuals divided by the robust standard
deviation) and a tuning constant c. Tukey's c = 4.6851 and Huber's c = 1.345 give 95 %
efficiency on Gaussian noise; Cauchy's 2.3849 likewise. The tri-weight function of
Olsen and Luong has fixed breakpoints at sigma and 3 sigma (its c is unused).
"""

from __future__ import annotations

import numpy as np


def tukey_weight(x, c=4.6851):
    """[1 - (x/c)^2]^2 for |x| <= c, else 0."""
    u = (x / c) ** 2
    return np.where(u <= 1.0, (1.0 - u) ** 2, 0.0)


def huber_weight(x, c=1.345):
    """1 for |x| <= c, else c / |x|."""
    ax = np.abs(x)
    return np.where(ax <= c, 1.0, c / np.maximum(ax, 1e-300))


def cauchy_weight(x, c=2.3849):
    """1 / (1 + (x/c)^2)."""
    return 1.0 / (1.0 + (x / c) ** 2)


def triweight_weight(x, c=None):
    """1 for |x| <= 1, 1/|x| for 1 < |x| <= 3, else 0 (the review's tri-weight)."""
    ax = np.abs(x)
    return np.where(ax <= 1.0, 1.0, np.where(ax <= 3.0, 1.0 / np.maximum(ax, 1e-300), 0.0))


LOSSES = {
    "tukey": (tukey_weight, 4.6851),
    "huber": (huber_weight, 1.345),
    "cauchy": (cauchy_weight, 2.3849),
    "triweight": (triweight_weight, None),
}

HARD_REJECTION = {"tukey", "triweight"}


def median(x: np.ndarray) -> float:
    """``float(np.median(x))`` of a 1-d array x (N,), to the bit, by one partition: the middle
    value, or the mean of the two middle ones (np.median's own steps without its overhead,
    several times its work below thousands of values); NaN when x holds a NaN (the largest
    value, which the partition puts last); np.median itself for an empty x."""
    n = x.size
    if not n:
        return float(np.median(x))
    lo, hi = (n - 1) // 2, n // 2
    p = np.partition(x, [lo, hi, n - 1])
    if np.isnan(p[-1]):
        return float("nan")
    return float(p[hi]) if lo == hi else float((p[lo] + p[hi]) / 2.0)


def robust_sigma(residuals: np.ndarray, n_params: int) -> float:
    """sigma = 1.4826 [1 + 5 / (n - p)] median |r_i| (review eq. 29)."""
    n = residuals.size
    return 1.4826 * (1.0 + 5.0 / max(n - n_params, 1)) * median(np.abs(residuals))
