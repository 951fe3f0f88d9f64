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

``epipolar`` and ``gradient`` also give the Gauss-Newton normal equations directly
(``criterion.normal_equations``, see :func:`epipolar_normal_equations`), evaluated in the
Hartley frame of the matches, where the pixel residuals are the same functions of the
normalized F: with F = T2^T Fn T1, x2^T F x1 = xn2^T Fn xn1 and the first two components of
a pixel epipolar line are those of the normalized one times the scale s of T.

The derivatives by F are outer products: a distance d = r / (s sqrt(q)) to the line
L = F^T x2 of image 1 (q = L_0^2 + L_1^2) has dd/dF = x2 w^T with
w = (x1 - (r / q) (L_0, L_1, 0)) / (s sqrt(q)); to the line L = F x1 of image 2 it is
w x1^T with w from x2 likewise. Summed over the matches, the 9 x 9 products of these outer
products are Kronecker products: sum_n (x2 x2^T) (x) (w w^T) for image 1, whose 36 distinct
entries are the products of the 6 distinct entries of each factor (:func:`point_moments`),
one (6, N) @ (N, 6) product an image instead of a (9, 2N) matrix and its (9, 9) product.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.homogeneous import PRODUCT_MONOMIAL

_PIXELS = np.ones(2)


def _scales(r, n):
    """1 / sqrt(n) and r / n (like n), both zero where n = 0 (a point at the epipole)."""
    if not n.min() > 0:
        n = np.where(n > 0, n, np.inf)
    return 1.0 / np.sqrt(n), r / n


def _weights(X, L, c, inv_s):
    """(X - c (L_0, L_1, 0)) * inv_s for points X and lines L (..., 3, N), c and inv_s (..., N)."""
    W = X * inv_s[..., None, :]
    W[..., :2, :] -= L[..., :2, :] * (c * inv_s)[..., None, :]
    return W


def _pair_table():
    """(9, 9) flat indices into a (6, 6) table of products of pairs: entry ((i, j), (k, l))
    is at (pair (i, k), pair (j, l)), the pairs numbered as
    :data:`~explorer.geometry.homogeneous.PRODUCT_MONOMIAL`."""
    S = PRODUCT_MONOMIAL
    i, j, k, m = np.indices((3, 3, 3, 3))
    return (6 * S[i, k] + S[j, m]).reshape(9, 9)


_PAIRS = _pair_table()


def point_moments(X):
    """(2, 6, N): the products h_a h_b (a <= b) of the coordinates of the points X (2, 3, N)
    (:func:`stacked_points`), what :func:`epipolar_normal_equations` needs of the points
    beyond X (the same at every F: computed once for a minimization). In the order of
    :data:`~explorer.geometry.homogeneous.PRODUCT_MONOMIAL`: h_0 times h_0..h_2, h_1 times
    h_1..h_2, h_2 h_2 (by slices, no gather)."""
    P = np.empty((2, 6) + X.shape[2:])
    np.multiply(X[:, :1], X[:, 0:3], out=P[:, 0:3])
    np.multiply(X[:, 1:2], X[:, 1:3], out=P[:, 3:5])
    np.multiply(X[:, 2], X[:, 2], out=P[:, 5])
    return P


def stacked_points(x1h, x2h):
    """The points of both images as one C-ordered (2, 3, N) array."""
    X = np.empty((2, 3, x1h.shape[0]))
    X[0], X[1] = x1h.T, x2h.T
    return X


def _lines(F, X):
    """Epipolar lines (2, 3, N) of the points X (2, 3, N): F^T x2 in image 1, F x1 in image 2,
    and r = x2^T F x1 (N,)."""
    FF = np.empty((2, 3, 3))
    FF[0], FF[1] = F.T, F  # np.stack's values, without its call
    L = np.matmul(FF, X[::-1])
    return L, np.einsum("in,in->n", L[1], X[1])


def _epipolar_terms(F, X, s):
    """Distances d (2, N) (image 1, image 2; lines scaled by s (2,)) and their derivatives
    by F_ij at 3 i + j, A (9, 2N) (image 1's matches, then image 2's)."""
    L, r = _lines(F, X)
    inv_s, c = _scales(r, L[:, 0] ** 2 + L[:, 1] ** 2)
    inv_s /= s[:, None]
    W = _weights(X, L, c, inv_s)
    A = np.empty((3, 3, 2, r.size))
    np.multiply(X[1, :, None], W[0, None], out=A[:, :, 0])  # dd1/dF_ij = x2_i w_j
    np.multiply(W[1, :, None], X[0, None], out=A[:, :, 1])  # dd2/dF_ij = w_i x1_j
    return r * inv_s, A.reshape(9, -1)


def _gradient_terms(F, X, s):
    """f / g (N,), g^2 = s1^2 q1 + s2^2 q2 summing both lines' squared gradients, and its
    derivative by F, A (9, N) at 3 i + j."""
    L, r = _lines(F, X)
    s2 = s**2
    inv_s, c = _scales(r, s2[0] * (L[0, 0] ** 2 + L[0, 1] ** 2) + s2[1] * (L[1, 0] ** 2 + L[1, 1] ** 2))
    A = X[1, :, None] * _weights(X[0], L[0], c * s2[0], inv_s)[None]
    A[:2] -= (L[1, :2] * (c * s2[1] * inv_s))[:, None] * X[0][None]
    return r * inv_s, A.reshape(9, -1)


def epipolar_criterion(F, dF, x1h, x2h):
    """The signed epipolar distances (review eq. 15) and their Jacobian.

    Parameters
    ----------
    F : (3, 3) ndarray
        Pixel fundamental matrix, x2^T F x1 = 0.
    dF : (9, 7) ndarray
        Derivative of vec(F) (row-major) with respect to the 7 parameters.
    x1h, x2h : (N, 3) ndarray
        Homogeneous pixel points of the matches.

    Returns
    -------
    r : (M,) ndarray
        Residuals in pixels, M = 2N: d1 (x1 to F^T x2) of every match, then d2 (x2 to F x1).
    J : (M, 7) ndarray
        Their derivatives with respect to the 7 parameters.
    """
    d, A = _epipolar_terms(F, stacked_points(x1h, x2h), _PIXELS)
    return d.ravel(), (dF.T @ A).T


def gradient_criterion(F, dF, x1h, x2h):
    """The gradient-weighted (Sampson) distances (review eq. 21) and their Jacobian.

    Same parameters as :func:`epipolar_criterion`; r (M,) with M = N: f_i / g_i, with
    g_i = sqrt(l1^2 + l2^2 + l1'^2 + l2'^2), and J (M, 7).
    """
    d, A = _gradient_terms(F, stacked_points(x1h, x2h), _PIXELS)
    return d, (dF.T @ A).T


def epipolar_normal_equations(F, dF, X, s, sqrt_w=None, moments=None):
    """(r, J^T r, J^T J) of :func:`epipolar_criterion` without forming J (M, 7): from the
    9 x 9 products of the derivatives by F (module docstring). F, dF: any frame whose points
    X (2, 3, N) (:func:`stacked_points`) and line scales s (2,) give pixel distances (the
    Hartley frame: s = the scales of T1, T2). ``sqrt_w`` (2N,) multiplies the residuals;
    ``moments``: :func:`point_moments` of X when already computed."""
    s = np.asarray(s, dtype=np.float64)
    L, r = _lines(F, X)
    L2 = L[:, :2]
    q = np.einsum("kin,kin->kn", L2, L2)
    if not q.min() > 0:  # a point at an epipole: its distance has no derivative there
        d, A = _epipolar_terms(F, X, s)
        return _normal_equations(d.ravel(), A, dF, sqrt_w)
    inv = 1.0 / np.sqrt(q)
    inv /= s[:, None]
    d = r * inv  # (2, N): image 1's distances, image 2's
    W = X * inv[:, None]
    W[:, :2] -= L2 * (d / q)[:, None]
    if sqrt_w is not None:
        w = sqrt_w.reshape(2, -1)
        d, W = d * w, W * w[:, None]
    P = point_moments(X) if moments is None else moments
    Q = point_moments(W)
    G = (P[1] @ Q[0].T).ravel()[_PAIRS] + (Q[1] @ P[0].T).ravel()[_PAIRS]
    g = (X[1] * d[0]) @ W[0].T + (W[1] * d[1]) @ X[0].T
    return d.ravel(), dF.T @ g.ravel(), _symmetric(dF.T @ G @ dF)


def gradient_normal_equations(F, dF, X, s, sqrt_w=None):
    """(r, J^T r, J^T J) of :func:`gradient_criterion`, as :func:`epipolar_normal_equations`;
    ``sqrt_w`` (N,)."""
    d, A = _gradient_terms(F, X, np.asarray(s, dtype=np.float64))
    return _normal_equations(d, A, dF, sqrt_w)


def _normal_equations(d, A, dF, sqrt_w):
    """(r, J^T r, J^T J) for residuals d (M,) whose derivatives by F are A (9, M): J = A^T dF."""
    if sqrt_w is not None:
        d, A = d * sqrt_w, A * sqrt_w
    return d, dF.T @ (A @ d), _symmetric(dF.T @ (A @ A.T) @ dF)


def _symmetric(M):
    """(M + M^T) / 2: dF^T G dF is symmetric only to rounding."""
    return 0.5 * (M + M.T)


epipolar_criterion.normal_equations = epipolar_normal_equations
gradient_criterion.normal_equations = gradient_normal_equations
