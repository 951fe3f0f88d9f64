"""GRIC's residuals of a homography (explorer.geometry.model_selection): the closed-form
Sampson distance in the 4-dimensional joint space is e^T (J J^T)^-1 e with the Jacobian J
of the algebraic error taken numerically, and the transfer error is |x2 - H x1|^2."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.model_selection import homography_residuals_sq


def _algebraic(H, p):
    """The algebraic error (2,) of one joint point p = (x1, y1, x2, y2)."""
    y = H @ np.r_[p[:2], 1.0]
    return np.array([y[0] - p[2] * y[2], y[1] - p[3] * y[2]])


def _sampson_numeric(H, x1, x2, h=1e-6):
    out = []
    for p in np.c_[x1, x2]:
        J = np.stack([(_algebraic(H, p + h * d) - _algebraic(H, p - h * d)) / (2 * h) for d in np.eye(4)], axis=1)
        e = _algebraic(H, p)
        out.append(e @ np.linalg.solve(J @ J.T, e))
    return np.array(out)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_closed_form_residuals_are_sampsons_and_the_transfer(seed):
    rng = np.random.default_rng(seed)
    H = np.eye(3) + rng.normal(0, 0.1, (3, 3)) * [[1, 1, 50], [1, 1, 50], [1e-3, 1e-3, 0]]
    x1 = rng.uniform(0, 640, (20, 2))
    y = np.c_[x1, np.ones(20)] @ H.T
    x2 = y[:, :2] / y[:, 2:] + rng.normal(0, 2.0, (20, 2))
    d2, t2 = homography_residuals_sq(H, x1, x2)
    assert np.allclose(d2, _sampson_numeric(H, x1, x2), rtol=1e-5, atol=1e-9)
    assert np.allclose(t2, np.sum((y[:, :2] / y[:, 2:] - x2) ** 2, axis=1), rtol=1e-12)


def test_undefined_residuals_are_infinite():
    H = np.array([[1.0, 0, 0], [0, 1, 0], [1, 0, 0]])  # maps x1 = (0, y) to infinity
    d2, t2 = homography_residuals_sq(H, np.array([[0.0, 5.0], [2.0, 1.0]]), np.array([[1.0, 1.0], [0.5, 0.5]]))
    assert np.isinf(t2[0]) and np.isfinite(t2[1]) and np.all(d2 >= 0)
