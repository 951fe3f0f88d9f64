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


_TRANSPOSED = [0, 3, 6, 1, 4, 7, 2, 5, 8]  # vec(F^T) from vec(F), row-major


def _scales(r, n):
    """1 / sqrt(n) and r / n (like n), both zero where n = 0 (a point at the epipole)."""
    if not n.min() > 0:
        n = np.where(n > 0, n, np.inf)
    return 1.0 / np.sqrt(n), r / n


def _weights(X, L, c, inv_s):
    """(X - c (L_0, L_1, 0)) / sqrt(n) for points X and lines L (..., 3, N), c and inv_s (..., N)."""
    W = X * inv_s[..., None, :]
    W[..., :2, :] -= L[..., :2, :] * (c * inv_s)[..., None, :]
    return W


# A distance d = r / sqrt(n) to the line L = F^T x2 of image 1 (n = L_0^2 + L_1^2) has
# dd/dF = x2 w^T with w = _weights(x1, L, r / n, 1 / sqrt(n)); to the line L = F x1 of
# image 2 it is w x1^T (w from x2): outer products, projected on dF by one product.


def epipolar_criterion(F, dF, x1h, x2h):
    X = np.empty((2, 3, x1h.shape[0]))  # the point of each image, C order
    X[0], X[1] = x1h.T, x2h.T
    L = np.matmul(np.stack((F.T, F)), X[::-1])  # its epipolar line (from the other image)
    r = np.einsum("in,in->n", L[1], X[1])
    inv_s, c = _scales(r, L[:, 0] ** 2 + L[:, 1] ** 2)
    A = X[::-1, :, None] * _weights(X, L, c, inv_s)[:, None]  # (2, 3, 3, N): other (x) w
    # image 1: dd1/dF_ij = x2_i w_j = A[0, i, j]; image 2: dd2/dF_ij = w_i x1_j = A[1, j, i]
    D = np.stack((dF.T, dF[_TRANSPOSED].T))
    n = r.size
    Jt = np.empty((D.shape[1], 2, n))
    np.matmul(D, A.reshape(2, 9, n), out=Jt.transpose(1, 0, 2))
    return (r * inv_s).ravel(), Jt.reshape(-1, 2 * n).T


def gradient_criterion(F, dF, x1h, x2h):
    X1, X2 = np.ascontiguousarray(x1h.T), np.ascontiguousarray(x2h.T)
    L1, L2 = F.T @ X2, F @ X1  # the epipolar lines of image 1 and image 2
    r = np.einsum("in,in->n", L2, X2)
    inv_s, c = _scales(r, L1[0] ** 2 + L1[1] ** 2 + L2[0] ** 2 + L2[1] ** 2)
    A = X2[:, None] * _weights(X1, L1, c, inv_s)[None]  # n = n1 + n2: both lines' terms
    A[:2] -= (L2[:2] * (c * inv_s))[:, None] * X1[None]
    return r * inv_s, (dF.T @ A.reshape(9, -1)).T
