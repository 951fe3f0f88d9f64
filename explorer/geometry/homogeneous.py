"""Homogeneous coordinates, Hartley's normalization and the unit-norm sign rule.

Conventions (docs/conventions.md): points are (N, 2) pixel arrays with the origin at the
top-left pixel; lines are (N, 3) arrays (a, b, c) with a x + b y + c = 0.
"""

from __future__ import annotations

import numpy as np


def to_homogeneous(x: np.ndarray) -> np.ndarray:
    """(N, 2) points -> (N, 3) homogeneous points with last coordinate 1."""
    return np.concatenate([x, np.ones((x.shape[0], 1))], axis=1)


def skew(v: np.ndarray) -> np.ndarray:
    """The 3x3 antisymmetric matrix [v]x with [v]x w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def hartley_transform(x: np.ndarray) -> np.ndarray:
    """Hartley's isotropic normalization (review section 3.2.5) of (N, 2) points.

    Returns the 3x3 similarity T that moves the centroid to the origin and scales the
    points so that their mean distance from it is sqrt(2). When all points coincide the
    scale is 1 (the caller detects that degeneracy separately).
    """
    return hartley_normalize(x)[0]


def hartley_normalize(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, x normalized (N, 2)) of :func:`hartley_transform` for (N >= 1, 2) points, the
    normalized points as s (x - centroid). (Sums by a product with ones: numpy's column
    reductions of an (N, 2) array are several times slower.)"""
    n = x.shape[0]
    d = np.array(x.T, dtype=np.float64, order="C")  # (2, N): contiguous coordinate rows
    c = d.sum(axis=1) / n
    d -= c[:, None]
    mean_dist = np.sqrt(d[0] * d[0] + d[1] * d[1]).sum() / n  # no overflow below 1e150 px
    s = np.sqrt(2.0) / mean_dist if mean_dist > 1e-12 * (1.0 + np.abs(c).max()) else 1.0
    d *= s
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]]), d.T


def similarity_inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of a 3x3 scaling-and-translation T = [[s1, 0, a], [0, s2, b], [0, 0, 1]]
    (s1, s2 nonzero), in closed form."""
    a, b = 1.0 / T[0, 0], 1.0 / T[1, 1]
    return np.array([[a, 0.0, -T[0, 2] * a], [0.0, b, -T[1, 2] * b], [0.0, 0.0, 1.0]])


def apply_transform(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Apply a 3x3 affine transform (last row 0, 0, 1) to (N, 2) points."""
    return x @ T[:2, :2].T + T[:2, 2]


def normalize_matrix(M: np.ndarray) -> np.ndarray:
    """Scale M to unit Frobenius norm with the sign rule of docs/conventions.md.

    Sign rule: the entry of largest absolute value is positive (the first such entry in
    row-major order on ties). Works on (..., 3, 3) stacks. A zero matrix is returned as is.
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
    """Closest rank-2 matrix in Frobenius norm (review section 3.2.3 and appendix B)."""
    U, s, Vt = np.linalg.svd(F)
    s[..., -1] = 0.0
    return (U * s[..., None, :]) @ Vt


def null_vector(M: np.ndarray) -> np.ndarray:
    """Unit right null vector (least right singular vector) of a matrix or a stack."""
    return np.linalg.svd(M)[2][..., -1, :]


def unit_norm_jacobian(M) -> np.ndarray:
    """(9, 9) derivative of :func:`normalize_matrix` (M / ||M|| with the sign rule) with
    respect to M.ravel() (row-major) at the (3, 3) matrix ``M``: first-order propagation of a
    covariance of M to one of its normalized form."""
    f = np.asarray(M, dtype=np.float64).ravel()
    n = np.linalg.norm(f)
    sign = np.sign(normalize_matrix(np.asarray(M, dtype=np.float64)).ravel() @ f)
    return sign * (np.eye(9) - np.outer(f, f) / (n * n)) / n
