"""Criteria minimized by the nonlinear estimators, with their derivatives.

Each criterion is ``c(F, dF, x1h, x2h) -> (r, J)``: F is the pixel fundamental matrix,
dF (9, 7) the derivative of vec(F) (row-major) with respect to the 7 parameters, x1h, x2h
(N, 3) homogeneous pixel points; r (M,) are the residuals in pixels and J (M, 7) their
derivatives.

* ``epipolar`` (review eq. 15): M = 2N, the signed distances d1 (x1 to F^T x2) then
  d2 (x2 to F x1).
* ``gradient`` (review section 3.5, eq. 21): M = N, f_i / g_i with
  g_i = sqrt(l1^2 + l2^2 + l1'^2 + l2'^2) (the Sampson distance).
* ``reprojection`` is in :mod:`explorer.geometry.fundamental.reprojection`.
"""

from __future__ import annotations

import numpy as np


def _terms(F, x1h, x2h):
    l2 = x1h @ F.T  # epipolar lines in image 2
    l1 = x2h @ F  # epipolar lines in image 1
    r = np.einsum("ij,ij->i", l2, x2h)
    dr = (x2h[:, :, None] * x1h[:, None, :]).reshape(-1, 9)
    n = x1h.shape[0]
    dn2 = np.zeros((n, 3, 3))  # d(l2_0^2 + l2_1^2)/dF
    dn2[:, :2, :] = 2.0 * l2[:, :2, None] * x1h[:, None, :]
    dn1 = np.zeros((n, 3, 3))  # d(l1_0^2 + l1_1^2)/dF
    dn1[:, :, :2] = 2.0 * x2h[:, :, None] * l1[:, None, :2]
    n1 = l1[:, 0] ** 2 + l1[:, 1] ** 2
    n2 = l2[:, 0] ** 2 + l2[:, 1] ** 2
    return r, dr, n1, n2, dn1.reshape(n, 9), dn2.reshape(n, 9)


def _ratio(r, dr, q, dq):
    """r / sqrt(q) and its derivative; zero where q vanishes (a point at the epipole)."""
    ok = q > 0
    s = np.sqrt(np.where(ok, q, 1.0))
    val = np.where(ok, r / s, 0.0)
    der = dr / s[:, None] - (r / (2.0 * s**3))[:, None] * dq
    return val, np.where(ok[:, None], der, 0.0)


def epipolar_criterion(F, dF, x1h, x2h):
    r, dr, n1, n2, dn1, dn2 = _terms(F, x1h, x2h)
    d1, j1 = _ratio(r, dr, n1, dn1)
    d2, j2 = _ratio(r, dr, n2, dn2)
    return np.concatenate([d1, d2]), np.concatenate([j1, j2]) @ dF


def gradient_criterion(F, dF, x1h, x2h):
    r, dr, n1, n2, dn1, dn2 = _terms(F, x1h, x2h)
    s, js = _ratio(r, dr, n1 + n2, dn1 + dn2)
    return s, js @ dF
