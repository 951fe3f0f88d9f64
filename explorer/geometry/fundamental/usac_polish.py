"""The final refinement of ``usac``: weighted Sampson distances minimised by a vectorised
Levenberg-Marquardt on the rank-2 manifold.

The cost is the review's gradient criterion (3.5), sum_i w_i e_i^2 / g_i with e_i = x2^T F x1
and g_i the squared norm of its gradient in pixels, i.e. the weighted squared Sampson
distances. F (3, 3) lives in a Hartley-normalized frame (the matches are (n, 3) homogeneous
points of that frame; ``scales`` (s1, s2) turn its units into pixels of image 1 and 2) and
is parameterised by Bartoli and Sturm's orthonormal representation ("Nonlinear estimation
of the fundamental matrix with minimal parameters", PAMI 2004): F = U diag(cos t, sin t, 0)
V^T, updated by U exp([a]x), V exp([b]x) and t + dt -- seven parameters, rank 2 and unit
norm at every step, with no map to switch. The Jacobian of every residual is one (n, 9)
product with the seven 3 x 3 directions of the tangent space.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

_GENERATORS = np.array(
    [
        [[0, 0, 0], [0, 0, -1], [0, 1, 0]],
        [[0, 0, 1], [0, 0, 0], [-1, 0, 0]],
        [[0, -1, 0], [1, 0, 0], [0, 0, 0]],
    ],
    dtype=float,
)  # [e_k]x


_EYE = np.eye(3)


def _rotation(w: np.ndarray) -> np.ndarray:
    """exp([w]x) (3, 3) by Rodrigues' formula."""
    a, b, c = (float(x) for x in w)
    th = float(np.sqrt(a * a + b * b + c * c))
    K = np.array([[0.0, -c, b], [c, 0.0, -a], [-b, a, 0.0]])  # [w]x
    if th < 1e-12:
        return _EYE + K
    return _EYE + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / th**2) * (K @ K)


def _orthonormal(F: np.ndarray):
    """(U, V, t): rotations and angle with F / |F| = U diag(cos t, sin t, 0) V^T (F rank 2)."""
    U, s, Vt, info = lapack.dgesdd(F)  # numpy's svd calls it too (bitwise), with more overhead
    if info:
        U, s, Vt = np.linalg.svd(F)
    U, V = U * np.linalg.det(U), Vt.T * np.linalg.det(Vt)  # proper rotations; the signs cancel
    return U, V, float(np.arctan2(s[1], s[0]))


def _residuals(F, h1, h2, scales):
    """(r (n,), l2 = F x1 (3, n), l1 = F^T x2 (3, n), g (n,), e (n,)): Sampson distances in
    pixels of the points h1, h2 (3, n)."""
    l2, l1 = F @ h1, F.T @ h2
    e = np.einsum("in,in->n", h2, l2)
    s1, s2 = scales
    g = s2 * s2 * (l2[0] ** 2 + l2[1] ** 2) + s1 * s1 * (l1[0] ** 2 + l1[1] ** 2)
    g = np.where(g > 0, g, np.inf)
    return e / np.sqrt(g), l2, l1, g, e


def _tangent(U, V, t) -> np.ndarray:
    """(7, 3, 3) derivatives of U diag(cos t, sin t, 0) V^T by (a, b, t)."""
    d = np.array([np.cos(t), np.sin(t), 0.0])
    left = ((U @ _GENERATORS) * d) @ V.T
    right = (U * d) @ np.swapaxes(_GENERATORS, 1, 2) @ V.T
    dt = (U * (-d[1], d[0], 0.0)) @ V.T
    return np.concatenate([left, right, dt[None]])


def _jacobian(h1, h2, scales, l2, l1, g, e, T) -> np.ndarray:
    """d r_i / d (a, b, t) (7, n) for the tangent basis T (7, 3, 3), points (3, n): r = e /
    sqrt(g) with de/dF = x2 x1^T and dg/dF = 2 (a x1^T + x2 b^T), a = s2^2 (F x1)_xy,
    b = s1^2 (F^T x2)_xy, so that dr/dF = p x1^T - x2 q^T (p, q below)."""
    s1, s2 = scales
    sg = np.sqrt(g)
    k = e / (g * sg)
    p = h2 / sg
    p[:2] -= (k * s2 * s2) * l2[:2]
    q = (k * s1 * s1) * l1[:2]  # q's third entry is 0: x2 q^T has no third column
    J9 = p[:, None, :] * h1[None, :, :]  # (3, 3, n): p x1^T
    J9[:, :2] -= h2[:, None, :] * q[None, :, :]
    return T.reshape(7, 9) @ J9.reshape(9, -1)


def _compose(U, V, t):
    """U diag(cos t, sin t, 0) V^T (3, 3)."""
    return (U[:, :2] * (np.cos(t), np.sin(t))) @ V[:, :2].T


def polish_sampson(F, h1, h2, scales, weights=None, *, max_iter: int = 10, tol: float = 1e-5) -> np.ndarray:
    """F (3, 3), rank 2 and unit norm, minimising sum_i w_i r_i^2 (r_i the Sampson distance
    in pixels of match i, w_i = ``weights`` (n,), default 1) from the rank-2 F (3, 3); h1, h2
    (n, 3) homogeneous points of the normalized frame of F. Levenberg-Marquardt, stopped when
    a step lowers the cost by less than ``tol`` of it, or after ``max_iter`` steps; the
    cost never rises (F itself when no step lowers it)."""
    h1, h2 = np.ascontiguousarray(h1.T), np.ascontiguousarray(h2.T)
    sw = np.ones(h1.shape[1]) if weights is None else np.sqrt(np.asarray(weights, float))
    U, V, t = _orthonormal(F)
    r, l2, l1, g, e = _residuals(_compose(U, V, t), h1, h2, scales)
    cost = float(np.sum((sw * r) ** 2))
    lam = 1e-3
    for _ in range(max_iter):
        J = _jacobian(h1, h2, scales, l2, l1, g, e, _tangent(U, V, t)) * sw
        A, grad = J @ J.T, J @ (sw * r)
        improved, diag = False, np.diag_indices(7)
        for _ in range(6):
            damped = A.copy()
            damped[diag] += lam * (A[diag] + 1e-12)
            try:
                d = np.linalg.solve(damped, -grad)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            Un, Vn, tn = U @ _rotation(d[:3]), V @ _rotation(d[3:6]), t + d[6]
            rn, l2n, l1n, gn, en = _residuals(_compose(Un, Vn, tn), h1, h2, scales)
            cn = float(np.sum((sw * rn) ** 2))
            if np.isfinite(cn) and cn < cost:
                improved, drop = True, cost - cn
                U, V, t, r, l2, l1, g, e, cost = Un, Vn, tn, rn, l2n, l1n, gn, en, cn
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if not improved or drop <= tol * cost:
            break
    out = _compose(U, V, t)
    return out / np.linalg.norm(out)
