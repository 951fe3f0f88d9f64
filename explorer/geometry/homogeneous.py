"""Homogeneous coordinates, Hartley's normalization and the unit-norm sign rule.

Conventions (docs/conventions.md): points are (N, 2) pixel arrays with the origin at the
top-left pixel; lines are (N, 3) arrays (a, b, c) with a x + b y + c = 0.
"""

from __future__ import annotations

import numpy as np

#: The index of the monomial of the product h_i h_k of the coordinates of h = (u, v, 1) in
#: :func:`quadratic_monomials`' order (u^2, u v, u, v^2, v, 1): the six distinct products
#: h_a h_b (a <= b) of a point's coordinates, in the order h_0 h_0..h_2, h_1 h_1..h_2, h_2 h_2.
PRODUCT_MONOMIAL = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])


def quadratic_monomials(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(6, N) monomials (u^2, u v, u, v^2, v, 1) of points (u, v) (each (N,)): the products
    h_i h_k of h = (u, v, 1) at :data:`PRODUCT_MONOMIAL` [i, k] (the moments of the DLT's
    and the 8-point fit's normal matrices are their weighted sums)."""
    return np.array([u * u, u * v, u, v * v, v, np.ones_like(u)])


def to_homogeneous(x: np.ndarray) -> np.ndarray:
    """Points as homogeneous points.

    Parameters
    ----------
    x : (N, 2) ndarray
        Points (pixels, origin at the centre of the top-left pixel, or any frame).

    Returns
    -------
    (N, 3) ndarray
        (x, y, 1) per row.

    Examples
    --------
    >>> to_homogeneous(np.array([[3.0, 4.0]]))
    array([[3., 4., 1.]])
    """
    return np.concatenate([x, np.ones((x.shape[0], 1))], axis=1)


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix of a 3-vector.

    Parameters
    ----------
    v : (3,) ndarray
        Any 3-vector (a translation, an epipole).

    Returns
    -------
    (3, 3) ndarray
        The antisymmetric [v]x with [v]x w = v x w (so E = [t]x R).

    Examples
    --------
    >>> v, w = np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 0.0])
    >>> bool(np.allclose(skew(v) @ w, np.cross(v, w)))
    True
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def hartley_transform(x: np.ndarray) -> np.ndarray:
    """Hartley's isotropic normalization (review section 3.2.5) of points.

    Parameters
    ----------
    x : (N, 2) ndarray
        Points of one image (pixels), N >= 1.

    Returns
    -------
    (3, 3) ndarray
        The similarity T (x' = T x) that moves the centroid to the origin and scales the
        points so that their mean distance from it is sqrt(2). When all points coincide
        the scale is 1 (the caller detects that degeneracy separately).

    Examples
    --------
    Two points sqrt(2) from their centroid (1, 1) are only moved:

    >>> hartley_transform(np.array([[0.0, 0.0], [2.0, 2.0]]))
    array([[ 1.,  0., -1.],
           [ 0.,  1., -1.],
           [ 0.,  0.,  1.]])
    """
    return hartley_normalize(x)[0]


def hartley_normalize(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hartley's normalization of points (N >= 1, 2), with the normalized points.

    Returns
    -------
    T : (3, 3) ndarray
        The similarity of :func:`hartley_transform` of ``x``.
    x_normalized : (N, 2) ndarray
        s (x - centroid), the points in T's frame.

    Notes
    -----
    Sums by a product with ones: numpy's column reductions of an (N, 2) array are several
    times slower.
    """
    n = x.shape[0]
    d = np.array(x.T, dtype=np.float64, order="C")  # (2, N): contiguous coordinate rows
    c = d.sum(axis=1) / n
    d -= c[:, None]
    mean_dist = np.sqrt(d[0] * d[0] + d[1] * d[1]).sum() / n  # no overflow below 1e150 px
    s = np.sqrt(2.0) / mean_dist if mean_dist > 1e-12 * (1.0 + np.abs(c).max()) else 1.0
    d *= s
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]]), d.T


def similarity_inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of a scaling-and-translation, in closed form.

    Parameters
    ----------
    T : (3, 3) ndarray
        [[s1, 0, a], [0, s2, b], [0, 0, 1]] with s1, s2 nonzero (a Hartley transform).

    Returns
    -------
    (3, 3) ndarray
        T^-1, of the same form.
    """
    a, b = 1.0 / T[0, 0], 1.0 / T[1, 1]
    return np.array([[a, 0.0, -T[0, 2] * a], [0.0, b, -T[1, 2] * b], [0.0, 0.0, 1.0]])


def apply_transform(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Points mapped by an affine transform.

    Parameters
    ----------
    T : (3, 3) ndarray
        An affine transform (last row 0, 0, 1), e.g. a Hartley transform.
    x : (N, 2) ndarray
        Points in T's source frame.

    Returns
    -------
    (N, 2) ndarray
        T x, dehomogenized (T's last row makes that a no-op).
    """
    return x @ T[:2, :2].T + T[:2, 2]


def normalize_matrix(M: np.ndarray) -> np.ndarray:
    """Scale a matrix to unit Frobenius norm with the sign rule of docs/conventions.md.

    Sign rule: the entry of largest absolute value is positive (the first such entry in
    row-major order on ties). A zero matrix is returned as is.

    Parameters
    ----------
    M : (3, 3) or (..., 3, 3) array_like
        An F or H (x2^T F x1 = 0, x2 ~ H x1), or a stack of them.

    Returns
    -------
    ndarray of M's shape
        M / ||M||_F times the sign that makes its largest entry positive.

    Examples
    --------
    >>> N = normalize_matrix(-3.0 * np.diag([1.0, 2.0, 4.0]))
    >>> round(float(np.linalg.norm(N)), 12), round(float(N[2, 2]), 4)  # unit norm, largest entry > 0
    (1.0, 0.8729)
    """
    M = np.asarray(M, dtype=np.float64)
    if M.ndim == 2:
        return _normalize_one(M)
    flat = M.reshape(M.shape[:-2] + (-1,))
    big = np.max(np.abs(flat), axis=-1, keepdims=True)
    flat = flat / np.where(big > 0, big, 1.0)  # no overflow in the norm for huge entries
    norm = np.linalg.norm(flat, axis=-1, keepdims=True)
    norm = np.where(norm > 0, norm, 1.0)
    idx = np.argmax(np.abs(flat), axis=-1)[..., None]
    sign = np.sign(np.take_along_axis(flat, idx, axis=-1))
    sign = np.where(sign == 0, 1.0, sign)
    return (flat * (sign / norm)).reshape(M.shape)


def _normalize_one(M: np.ndarray) -> np.ndarray:
    """:func:`normalize_matrix` of one matrix (fewer numpy calls than the stacked form)."""
    flat = M.ravel()
    k = int(np.argmax(np.abs(flat)))
    big = abs(float(flat[k]))
    if not big > 0:
        return M.copy()
    flat = flat / big
    return (flat * ((1.0 if flat[k] > 0 else -1.0) / np.sqrt(flat @ flat))).reshape(M.shape)


def enforce_rank2(F: np.ndarray) -> np.ndarray:
    """The closest rank-2 matrix in Frobenius norm (review section 3.2.3 and appendix B).

    Parameters
    ----------
    F : (3, 3) or (..., 3, 3) ndarray
        A fundamental matrix estimate (x2^T F x1 = 0), or a stack.

    Returns
    -------
    ndarray of F's shape
        U diag(s1, s2, 0) V^T of F's SVD (not rescaled).
    """
    U, s, Vt = np.linalg.svd(F)
    s[..., -1] = 0.0
    return (U * s[..., None, :]) @ Vt


def null_vector(M: np.ndarray) -> np.ndarray:
    """The unit right null vector (least right singular vector) of a matrix or a stack.

    Parameters
    ----------
    M : (m, n) or (..., m, n) ndarray
        E.g. F (its null vector is the epipole e1 of image 1, F e1 = 0) or a DLT system.

    Returns
    -------
    (n,) or (..., n) ndarray
        The right singular vector of the smallest singular value, unit norm.
    """
    return np.linalg.svd(M)[2][..., -1, :]


def unit_norm_jacobian(M) -> np.ndarray:
    """The derivative of :func:`normalize_matrix` with respect to the matrix.

    First-order propagation of a covariance of M to one of its normalized form:
    cov(normalize_matrix(M).ravel()) = J cov(M.ravel()) J^T.

    Parameters
    ----------
    M : (3, 3) array_like
        The matrix where the derivative is taken (row-major ravel).

    Returns
    -------
    (9, 9) ndarray
        J = sign (I - m m^T / |m|^2) / |m| with m = M.ravel(), sign that of the sign rule.
    """
    f = np.asarray(M, dtype=np.float64).ravel()
    n = np.linalg.norm(f)
    sign = np.sign(normalize_matrix(np.asarray(M, dtype=np.float64)).ravel() @ f)
    return sign * (np.eye(9) - np.outer(f, f) / (n * n)) / n
