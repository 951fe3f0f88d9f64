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
product with the seven 3 x 3 directions of the tangent space. The residual terms of a step
come from one (5, 6) by (6, n) product (F x1 and F^T x2 side by side, scaled to pixels),
and the damped 7 x 7 systems are solved by LAPACK directly (numpy's overhead dominates
at that size).
"""

from __future__ import annotations

import math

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
_GENERATORS_T = np.ascontiguousarray(np.swapaxes(_GENERATORS, 1, 2))
_DIAG = np.diag_indices(7)


def _rotation(w: np.ndarray) -> np.ndarray:
    """exp([w]x) (3, 3) by Rodrigues' formula, I + sin(th) / th [w]x + (1 - cos(th)) / th^2
    [w]x^2 with [w]x^2 = w w^T - th^2 I, entry by entry."""
    a, b, c = float(w[0]), float(w[1]), float(w[2])
    th2 = a * a + b * b + c * c
    th = math.sqrt(th2)
    if th < 1e-12:
        return np.array([[1.0, -c, b], [c, 1.0, -a], [-b, a, 1.0]])
    s, k = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    ab, ac, bc = k * a * b, k * a * c, k * b * c
    return np.array(
        [
            [1.0 + k * (a * a - th2), ab - s * c, ac + s * b],
            [ab + s * c, 1.0 + k * (b * b - th2), bc - s * a],
            [ac - s * b, bc + s * a, 1.0 + k * (c * c - th2)],
        ]
    )


def _det3(M: np.ndarray) -> float:
    """det M of a 3 x 3 matrix by the rule of Sarrus (numpy's LU costs several microseconds)."""
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _orthonormal(F: np.ndarray):
    """(U, V, t): rotations and angle with F / |F| = U diag(cos t, sin t, 0) V^T (F rank 2)."""
    U, s, Vt, info = lapack.dgesdd(F)  # numpy's svd calls it too (bitwise), with more overhead
    if info:
        U, s, Vt = np.linalg.svd(F)
    U, V = U * _det3(U), Vt.T * _det3(Vt)  # proper rotations; the signs cancel
    return U, V, float(np.arctan2(s[1], s[0]))


class _Points:
    """The matches of one refinement: h1, h2 (3, n) homogeneous points of the normalized
    frame, stacked (6, n) for the residual product; scales (s1, s2) to pixels. ``stacked``
    (8, n), when given, holds them with x2's coordinates over s2 below (the kernel gathers
    its precomputed rows once: :meth:`from_stacked`)."""

    def __init__(self, h1: np.ndarray, h2: np.ndarray, scales, stacked=None):
        self.s1, self.s2 = float(scales[0]), float(scales[1])
        if stacked is None:
            stacked = np.concatenate([h1, h2, h2[:2] / self.s2])
        self.h1, self.h2, self.stacked = stacked[:3], stacked[3:6], stacked[:6]
        self.q2 = stacked[6:]  # x2's coordinates over s2: e from the scaled lines
        self._B = np.zeros((5, 6))  # the residual product's matrix (its zero blocks stay)

    @classmethod
    def from_stacked(cls, stacked: np.ndarray, scales):
        """The points of the (8, n) rows h1, h2, x2_xy / s2 (see the class)."""
        return cls(None, None, scales, stacked)

    def residuals(self, F: np.ndarray):
        """(r (n,), a (5, n), g (n,)): Sampson distances in pixels; a = s2 (F x1)_xy,
        s1 (F^T x2)_xy, (F x1)_w; g the squared gradient norms in pixels (inf where 0)."""
        B = self._B
        np.multiply(F[:2], self.s2, out=B[:2, :3])
        np.multiply(F[:, :2].T, self.s1, out=B[2:4, 3:])
        B[4, :3] = F[2]
        a = B @ self.stacked
        e = self.q2[0] * a[0]
        e += self.q2[1] * a[1]
        e += a[4]  # x2^T F x1
        g = np.einsum("in,in->n", a[:4], a[:4])
        g[g <= 0] = np.inf
        return e / np.sqrt(g), a, g


def _tangent_coefficients():
    """(P, Q) (7, 9): the tangent directions of :func:`_tangent` are U C_k V^T with C_k =
    cos(t) P_k + sin(t) Q_k (3 x 3, row-major): [e_k]x diag(d), diag(d) [e_k]x^T and
    diag(-sin t, cos t, 0) for d = (cos t, sin t, 0)."""
    e0, e1 = np.diag([1.0, 0.0, 0.0]), np.diag([0.0, 1.0, 0.0])
    P = np.concatenate([_GENERATORS @ e0, e0 @ _GENERATORS_T, e1[None]])
    Q = np.concatenate([_GENERATORS @ e1, e1 @ _GENERATORS_T, -e0[None]])
    return P.reshape(7, 9), Q.reshape(7, 9)


_P9, _Q9 = _tangent_coefficients()


def _tangent(U, V, t) -> np.ndarray:
    """(7, 3, 3) derivatives of U diag(cos t, sin t, 0) V^T by (a, b, t): U C_k V^T for the
    coefficients C_k of :func:`_tangent_coefficients`, one (7, 9) by (9, 9) product with the
    Kronecker product of U and V ((U C V^T)_ij = sum_ab U_ia V_jb C_ab)."""
    C = math.cos(t) * _P9
    C += math.sin(t) * _Q9
    K = (U[:, None, :, None] * V[None, :, None, :]).reshape(9, 9)
    return (C @ K.T).reshape(7, 3, 3)


def _jacobian(pts: _Points, r, a, g, T, sw) -> np.ndarray:
    """sw_i d r_i / d (a, b, t) (7, n) for the tangent basis T (7, 3, 3): r = e / sqrt(g)
    with de/dF = x2 x1^T and dg/dF = 2 (a x1^T + x2 b^T), a = s2^2 (F x1)_xy,
    b = s1^2 (F^T x2)_xy, so that dr/dF = p x1^T - x2 q^T with p = x2 / sqrt(g) - (r / g) a
    and q = (r / g) b (q's third entry is 0); each column scaled by sw."""
    ks = (r / g) * sw
    p = pts.h2 * (sw / np.sqrt(g))
    p[:2] -= (ks * pts.s2) * a[:2]
    q = (ks * pts.s1) * a[2:4]
    J9 = p[:, None, :] * pts.h1[None, :, :]  # (3, 3, n): p x1^T
    J9[:, :2] -= pts.h2[:, None, :] * q[None, :, :]
    return T.reshape(7, 9) @ J9.reshape(9, -1)


def _compose(U, V, t):
    """U diag(cos t, sin t, 0) V^T (3, 3)."""
    return (U[:, :2] * (math.cos(t), math.sin(t))) @ V[:, :2].T


def _step(A, grad, lam):
    """The damped Gauss-Newton step (7,) of the normal matrix A (7, 7) and gradient (7,),
    or None where the damped system is singular."""
    damped = A.copy()
    damped[_DIAG] += lam * (A[_DIAG] + 1e-12)
    _, _, d, info = lapack.dgesv(damped, -grad)
    return None if info else d


def polish_sampson(F, h1, h2, scales, weights=None, *, max_iter: int = 10, tol: float = 1e-5) -> np.ndarray:
    """Minimise the weighted squared Sampson distances over rank-2 F.

    Levenberg-Marquardt on sum_i w_i r_i^2 (r_i the Sampson distance in pixels of match
    i), stopped when a step lowers the cost by less than ``tol`` of it, or after
    ``max_iter`` steps; the cost never rises (F itself when no step lowers it).

    Parameters
    ----------
    F : ndarray, shape (3, 3)
        Rank-2 start, in the normalized frame of the points.
    h1, h2 : ndarray, shape (n, 3)
        Homogeneous points of image 1 and image 2, normalized frame.
    scales : (float, float)
        (s1, s2): the normalized frame's units in pixels of image 1 and image 2.
    weights : ndarray, shape (n,), optional
        w_i (default 1).
    max_iter : int
        Steps at most.
    tol : float
        Relative drop of the cost below which the iteration stops.

    Returns
    -------
    ndarray, shape (3, 3)
        The refined F, rank 2, unit norm, normalized frame.
    """
    pts = _Points(np.ascontiguousarray(h1.T), np.ascontiguousarray(h2.T), scales)
    return polish_points(F, pts, weights, max_iter=max_iter, tol=tol)


def polish_points(F, pts: _Points, weights=None, *, max_iter: int = 10, tol: float = 1e-5) -> np.ndarray:
    """:func:`polish_sampson` (its parameters and result) on the points ``pts`` already gathered."""
    sw = np.ones(pts.h1.shape[1]) if weights is None else np.sqrt(np.asarray(weights, float))
    U, V, t = _orthonormal(F)
    r, a, g = pts.residuals(_compose(U, V, t))
    swr = sw * r
    cost = float(swr @ swr)
    lam = 1e-3
    for _ in range(max_iter):
        J = _jacobian(pts, r, a, g, _tangent(U, V, t), sw)
        A, grad = J @ J.T, J @ swr
        improved = False
        for _ in range(6):
            d = _step(A, grad, lam)
            if d is None:
                lam *= 10.0
                continue
            Un, Vn, tn = U @ _rotation(d[:3]), V @ _rotation(d[3:6]), t + float(d[6])
            rn, an, gn = pts.residuals(_compose(Un, Vn, tn))
            swrn = sw * rn
            cn = float(swrn @ swrn)
            if math.isfinite(cn) and cn < cost:
                improved, drop = True, cost - cn
                U, V, t, r, a, g, swr, cost = Un, Vn, tn, rn, an, gn, swrn, cn
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if not improved or drop <= tol * cost:
            break
    out = _compose(U, V, t)
    return out / np.linalg.norm(out)
