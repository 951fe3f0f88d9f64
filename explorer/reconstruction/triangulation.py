"""Two-view triangulation: Zhang's review, appendix A.3, plus Hartley & Sturm's optimal method.

Given two cameras P1, P2 (3x4, x ~ P X) and matches (x1, x2) in pixels, recover the space
points X (homogeneous, 4-vectors) in the frame of the cameras (projective or metric):

* ``linear_eigen`` (A.3.1): eliminate the scalars s, s' of eqs. (43)-(44) to get A X = 0,
  eq. (45), and take the least right singular vector of A (the least eigenvector of A^T A).
* ``linear_ls`` (A.3.1): impose t = 1 and solve the 4x3 system in (x, y, z) by least squares.
* ``iterative_linear`` (A.3.2): reweight the rows of eq. (45) by 1 / p3^T X and 1 / p3'^T X
  from the previous solution so that the algebraic error becomes the image error.
* ``nonlinear`` (A.3.3): minimize the image reprojection error of eqs. (43)-(44) over the 3
  degrees of freedom of each point by Levenberg-Marquardt, batched over points.
* ``optimal`` (A.3.3, Hartley & Sturm 1994/1997): correct each match onto the epipolar
  constraint by the global minimum of a degree-6 polynomial in the pencil parameter, then
  triangulate the (now exactly consistent) corrected points linearly.

The image-based methods (``optimal``, ``nonlinear``) are invariant to the projective frame:
with P H the result is H^-1 X. Points at infinity and points behind a camera are flagged,
never turned into NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer._validate import as_matches, choice, positive
from explorer.geometry.homogeneous import normalize_matrix, null_vector, skew

TRIANGULATION_METHODS = ("linear_eigen", "linear_ls", "iterative_linear", "nonlinear", "optimal")

#: |w| / ||X|| below this marks a point at infinity.
INFINITY_TOL = 1e-10
#: |h3| / max(|h1|, |h2|) of a projection h = P X below this: X projects to infinity (beyond
#: 1e100 px, whose squared reprojection error would overflow).
PROJECTION_TOL = 1e-100
#: Reciprocal condition number below which the t = 1 system of ``linear_ls`` is ill-conditioned.
LS_RCOND = 1e-12


@dataclass(frozen=True)
class Triangulation:
    """Result of :func:`triangulate`.

    Attributes
    ----------
    X : (N, 4) homogeneous points, unit norm, last coordinate >= 0 (for points at infinity
        the entry of largest magnitude is positive instead).
    points : (N, 3) Euclidean points X[:3] / X[3]; rows of zeros where ``at_infinity``.
    at_infinity : (N,) bool, |w| tiny relative to ||X|| (or, for ``linear_ls``, an
        ill-conditioned t = 1 system).
    in_front : (N, 2) bool, positive depth in camera 1 and camera 2: for P = [M | p4] the
        depth sign is sign(det M) * w * (P X)_3 (False at infinity).
    reprojection_errors : (N, 2) image distance in pixels between each observation and the
        projection of X (inf where X projects to infinity).
    method : the method used.
    iterations : iterations run (reweightings for ``iterative_linear``, LM steps for
        ``nonlinear``; 0 for the closed-form methods).
    """

    X: np.ndarray
    points: np.ndarray
    at_infinity: np.ndarray
    in_front: np.ndarray
    reprojection_errors: np.ndarray
    method: str
    iterations: int


# ----------------------------------------------------------------------------- validation


def _as_camera(P, name: str) -> np.ndarray:
    """P (3, 4) of rank 3, divided by its largest entry (x ~ P X: any scale; no overflow)."""
    arr = v.as_matrix(P, name, (3, 4))
    big = np.abs(arr).max()
    arr = arr / (big if big > 0 else 1.0)
    s = np.linalg.svd(arr, compute_uv=False)
    if s[0] == 0 or s[2] <= 1e-12 * s[0]:
        raise ValueError(f"{name} must have rank 3")
    return arr


# ----------------------------------------------------------------------------- helpers


def fundamental_from_cameras(P1, P2) -> np.ndarray:
    """The fundamental matrix of two cameras, x2^T F x1 = 0 for x1 ~ P1 X, x2 ~ P2 X.

    F = [e2]x P2 P1^+ with e2 = P2 C1 and C1 the null vector (centre) of P1: the review's
    eq. (6) written in this package's convention (image 1 on the right).

    Parameters
    ----------
    P1, P2 : (3, 4) array_like
        The cameras, pixels.

    Returns
    -------
    (3, 3) ndarray
        F, unit Frobenius norm and the sign rule of
        :func:`explorer.geometry.homogeneous.normalize_matrix`; ``ValueError`` when the
        cameras share their centre.

    Examples
    --------
    >>> P1 = np.c_[np.eye(3), np.zeros(3)]
    >>> P2 = np.c_[np.eye(3), [1.0, 0.0, 0.0]]  # X2 = X1 + (1, 0, 0): horizontal epipolar lines
    >>> np.round(fundamental_from_cameras(P1, P2), 4) + 0.0
    array([[ 0.    ,  0.    ,  0.    ],
           [ 0.    ,  0.    ,  0.7071],
           [ 0.    , -0.7071,  0.    ]])
    """
    P1 = _as_camera(P1, "P1")
    P2 = _as_camera(P2, "P2")
    C1 = null_vector(P1)
    e2 = P2 @ C1
    if np.linalg.norm(e2) <= 1e-12 * np.linalg.norm(P2):
        raise ValueError("P1, P2: the cameras share the same centre, the fundamental matrix is undefined")
    return normalize_matrix(skew(e2) @ P2 @ np.linalg.pinv(P1))


def _design(P1, P2, x1, x2) -> np.ndarray:
    """The (N, 4, 4) matrices A of eq. (45), rows p1 - u p3, p2 - v p3, p1' - u' p3', p2' - v' p3'."""
    rows1 = P1[None, :2, :] - x1[:, :, None] * P1[None, 2:3, :]
    rows2 = P2[None, :2, :] - x2[:, :, None] * P2[None, 2:3, :]
    return np.concatenate([rows1, rows2], axis=1)


def _project(P, X):
    """Projections (N, 2) of homogeneous X (N, 4) and the validity mask: false where the
    projection lies beyond ``1 / PROJECTION_TOL`` px (the third coordinate zero or nearly
    so), whose squared error would overflow."""
    h = X @ P.T
    ok = np.abs(h[:, 2]) > PROJECTION_TOL * np.abs(h[:, :2]).max(axis=1)
    den = np.where(ok, h[:, 2], 1.0)
    return h[:, :2] / den[:, None], ok


def _normalize_sign(X: np.ndarray) -> np.ndarray:
    """Unit norm; last coordinate >= 0, or largest-magnitude entry > 0 for points at infinity."""
    n = np.linalg.norm(X, axis=1, keepdims=True)
    X = X / np.where(n > 0, n, 1.0)
    inf = np.abs(X[:, 3]) <= INFINITY_TOL
    big = np.take_along_axis(X, np.argmax(np.abs(X), axis=1)[:, None], axis=1)[:, 0]
    s = np.where(inf, np.sign(big), np.sign(X[:, 3]))
    return X * np.where(s == 0, 1.0, s)[:, None]


def _eigen(A: np.ndarray) -> np.ndarray:
    """Least right singular vector of each A in a stack (least eigenvector of A^T A)."""
    return np.linalg.svd(A)[2][:, -1, :]


def _linear_eigen(P1, P2, x1, x2):
    return _eigen(_design(P1, P2, x1, x2))


def _linear_ls(P1, P2, x1, x2):
    """t = 1, least squares in (x, y, z); ill-conditioned systems fall back to the eigen solution."""
    A = _design(P1, P2, x1, x2)
    A3, b = A[:, :, :3], -A[:, :, 3]
    U, s, Vt = np.linalg.svd(A3, full_matrices=False)
    ill = ~(s[:, 2] > LS_RCOND * s[:, 0])
    # well-conditioned rows have s >= s_3 > LS_RCOND s_1: 1 / s stays finite; ill rows use 1
    sinv = np.where(ill[:, None], 0.0, 1.0 / np.where(ill[:, None], 1.0, s))
    # pseudo-inverse solve: xyz = V diag(1/s) U^T b
    xyz = np.einsum("nki,nk->ni", Vt, sinv * np.einsum("njk,nj->nk", U, b))
    X = np.concatenate([xyz, np.ones((len(b), 1))], axis=1)
    if np.any(ill):
        X[ill] = _eigen(A[ill])
    return X, ill


def _iterative_linear(P1, P2, x1, x2, max_iter, tol):
    """Eq. (45) with rows reweighted by 1 / p3^T X and 1 / p3'^T X (A.3.2)."""
    A = _design(P1, P2, x1, x2)
    X = _eigen(A)
    X = X * np.where(X[:, 3:] < 0, -1.0, 1.0)
    w = np.ones((len(X), 2))
    active = np.ones(len(X), dtype=bool)
    it = 0
    while it < max_iter and np.any(active):
        it += 1
        w_new = np.abs(np.stack([X @ P1[2], X @ P2[2]], axis=1))
        scale = np.max(w_new, axis=1, keepdims=True)
        w_new = np.where(w_new > 1e-12 * np.where(scale > 0, scale, 1.0), w_new, w)  # on a principal plane: keep
        w_new = w_new / np.max(w_new, axis=1, keepdims=True)
        Aw = A / np.repeat(w_new, 2, axis=1)[:, :, None]
        X_new = _eigen(Aw[active])
        X_old = X[active]
        X_new = X_new * np.where(np.sum(X_new * X_old, axis=1, keepdims=True) < 0, -1.0, 1.0)
        dX = np.linalg.norm(X_new - X_old, axis=1)
        dw = np.max(np.abs(w_new[active] - w[active]), axis=1)
        X[active] = X_new
        w = w_new
        idx = np.flatnonzero(active)
        active[idx[(dX < tol) | (dw < tol)]] = False
    return X, it


def _residuals(P1, P2, x1, x2, X):
    p1, ok1 = _project(P1, X)
    p2, ok2 = _project(P2, X)
    r = np.concatenate([p1 - x1, p2 - x2], axis=1)
    return r, ok1 & ok2


def _damped_normal_equations(P1, P2, Xa, B, r, lam):
    """(J^T J + lam diag, J^T r) in the tangent basis B (n, 4, 3) of each unit X (n, 4). A
    point whose Jacobian overflows (near a focal plane) gets (I, 0): a zero step, so it stops."""
    J = np.empty((len(Xa), 4, 4))
    with np.errstate(all="ignore"):
        for P, sl in ((P1, slice(0, 2)), (P2, slice(2, 4))):
            h = Xa @ P.T
            proj = h[:, :2] / h[:, 2:3]
            J[:, sl, :] = (P[None, :2, :] - proj[:, :, None] * P[None, 2:3, :]) / h[:, 2, None, None]
        Jb = J @ B  # (n, 4, 3)
        H = Jb.transpose(0, 2, 1) @ Jb
        g = np.einsum("nij,ni->nj", Jb, r)
        d = np.diagonal(H, axis1=1, axis2=2)
        damp = lam[:, None] * (d + 1e-12 * np.max(d, axis=1, keepdims=True) + 1e-300)
        Hd = H + damp[:, :, None] * np.eye(3)[None]
    bad = ~(np.isfinite(Hd).all(axis=(1, 2)) & np.isfinite(g).all(axis=1))
    Hd[bad], g[bad] = np.eye(3), 0.0
    return Hd, g


def _nonlinear(P1, P2, x1, x2, X, max_steps, tol):
    """Levenberg-Marquardt on the image error of A.3.3 over the 3-dof tangent space of each unit X."""
    N = len(X)
    X = X / np.linalg.norm(X, axis=1, keepdims=True)
    r, ok = _residuals(P1, P2, x1, x2, X)
    cost = np.where(ok, np.sum(r * r, axis=1), np.inf)
    lam = np.full(N, 1e-3)
    active = ok.copy()
    steps = 0
    while steps < max_steps and np.any(active):
        steps += 1
        idx = np.flatnonzero(active)
        Xa = X[idx]
        B = np.linalg.svd(Xa[:, None, :])[2][:, 1:, :].transpose(0, 2, 1)  # (n, 4, 3) basis of X^perp
        Hd, g = _damped_normal_equations(P1, P2, Xa, B, r[idx], lam[idx])
        delta = -np.linalg.solve(Hd, g[:, :, None])[:, :, 0]
        Xt = Xa + np.einsum("nij,nj->ni", B, delta)
        Xt = Xt / np.linalg.norm(Xt, axis=1, keepdims=True)
        rt, okt = _residuals(P1, P2, x1[idx], x2[idx], Xt)
        ct = np.where(okt, np.sum(rt * rt, axis=1), np.inf)
        better = ct < cost[idx]
        acc = idx[better]
        decrease = cost[acc] - ct[better]
        X[acc], r[acc], cost[acc] = Xt[better], rt[better], ct[better]
        lam[acc] = np.maximum(lam[acc] / 10.0, 1e-12)
        rej = idx[~better]
        lam[rej] = lam[rej] * 10.0
        step = np.linalg.norm(delta, axis=1)
        done = np.zeros(len(idx), dtype=bool)
        done[better] = (decrease <= tol * np.maximum(cost[acc], 1e-300)) | (step[better] < tol)
        done[~better] = (lam[rej] > 1e12) | (step[~better] < tol)
        active[idx[done]] = False
    return X, steps


# ----------------------------------------------------------------------------- optimal


def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched product of polynomials with coefficients in increasing degree, (N, m) x (N, n)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out


def optimal_correction(F, x1, x2):
    """Hartley & Sturm's optimal correction of matches onto x2^T F x1 = 0.

    For each match, the pair (x1c, x2c) with x2c^T F x1c = 0 that minimizes
    ||x1c - x1||^2 + ||x2c - x2||^2 (the criterion of A.3.3 restricted to consistent pairs).
    Each match is translated to the origin, the epipoles are rotated onto the x-axis, and the
    pencil of epipolar lines is parameterized by t; the stationary points are the roots of a
    degree-6 polynomial, found for all matches at once as the eigenvalues of (N, 6, 6)
    companion matrices. The cost is evaluated at every root (real parts of all roots: a
    superset of the real ones, harmless because every t is a feasible pencil line) and at
    t = infinity, and the global minimum is kept.

    Parameters
    ----------
    F : (3, 3) array_like
        Finite, x2^T F x1 = 0 (any scale).
    x1, x2 : (N, 2) array_like
        The matches, pixels.

    Returns
    -------
    x1c, x2c : (N, 2) ndarray
        The corrected matches, on F's epipolar geometry.
    cost : (N,) ndarray
        The minimal sum of squared distances, pixels^2.
    """
    F = np.asarray(F, dtype=np.float64)
    if F.shape != (3, 3) or not np.all(np.isfinite(F)):
        raise ValueError(f"F must be a finite (3, 3) matrix, got shape {F.shape}")
    x1, x2 = as_matches(x1, x2)
    if len(x1) == 0:
        return x1.copy(), x2.copy(), np.zeros(0)
    F = F / np.linalg.norm(F)
    U, _, Vt = np.linalg.svd(F)
    (T1, R1, f1, degenerate1), (T2, R2, f2, degenerate2) = _epipole_frame(Vt[2], x1), _epipole_frame(U[:, 2], x2)
    # F in the new frames: x2_new = R2 T2 x2, x1_new = R1 T1 x1.
    G = R2 @ np.linalg.inv(T2).transpose(0, 2, 1) @ F[None] @ np.linalg.inv(T1) @ R1.transpose(0, 2, 1)
    pencil = (G[:, 1, 1], G[:, 1, 2], G[:, 2, 1], G[:, 2, 2], f1, f2)
    l1, l2 = _best_lines(pencil, _polished_roots(_pencil_polynomial(*pencil)))
    x1c, ok1 = _foot(l1, R1, T1)
    x2c, ok2 = _foot(l2, R2, T2)
    keep = degenerate1 | degenerate2 | ~ok1 | ~ok2
    x1c[keep], x2c[keep] = x1[keep], x2[keep]
    total = np.sum((x1c - x1) ** 2, axis=1) + np.sum((x2c - x2) ** 2, axis=1)
    return x1c, x2c, total


def _epipole_frame(e, x):
    """The translation T (N, 3, 3) of each point x (N, 2) to the origin, the rotation R (N, 3, 3)
    putting its translated epipole e (3,) on the x-axis at (1, 0, f), f (N,), and where the
    point lies on its epipole (N,) bool (no frame: the match is kept as it is)."""
    N = len(x)
    et = np.stack([e[0] - x[:, 0] * e[2], e[1] - x[:, 1] * e[2], np.full(N, e[2])], axis=1)  # T e
    n = np.hypot(et[:, 0], et[:, 1])
    degenerate = n <= 1e-14 * np.abs(et[:, 2])
    et = et / np.where(degenerate, 1.0, n)[:, None]
    R = np.zeros((N, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = et[:, 0], et[:, 1], -et[:, 1], et[:, 0], 1.0
    T = np.tile(np.eye(3), (N, 1, 1))
    T[:, 0, 2], T[:, 1, 2] = -x[:, 0], -x[:, 1]
    return T, R, et[:, 2], degenerate


def _pencil_polynomial(a, b, c, d, f1, f2):
    """The (N, 7) coefficients, lowest degree first and scaled to a largest of 1, of
    g(t) = t ((a t + b)^2 + f2^2 (c t + d)^2)^2 - (a d - b c) (1 + f1^2 t^2)^2 (a t + b)(c t + d),
    whose roots are the stationary points of the cost along the pencil (Hartley & Sturm)."""
    N = len(a)
    p = np.stack([b, a], axis=1)
    q = np.stack([d, c], axis=1)
    s2 = _polymul(p, p) + (f2**2)[:, None] * _polymul(q, q)
    term1 = np.concatenate([np.zeros((N, 1)), _polymul(s2, s2)], axis=1)  # degree 5 -> 6 coefficients
    one_f = np.stack([np.ones(N), np.zeros(N), f1**2], axis=1)
    term2 = (a * d - b * c)[:, None] * _polymul(_polymul(one_f, one_f), _polymul(p, q))  # degree 6
    coef = np.zeros((N, 7))
    coef[:, :6] += term1
    coef += term2 * -1.0
    scale = np.max(np.abs(coef), axis=1, keepdims=True)
    return coef / np.where(scale > 0, scale, 1.0)


def _polished_roots(coef):
    """(N, 6) candidates t: the real parts of the roots of each polynomial (companion
    eigenvalues, clipped to +-1e40: beyond is the t = infinity candidate), polished by three
    Newton steps kept only where |g| decreases."""
    N = len(coef)
    # move the highest significant coefficient to degree 6 (multiplying by t^k only adds t = 0 candidates)
    sig = np.abs(coef) > 1e-13
    deg = np.where(sig.any(axis=1), 6 - np.argmax(sig[:, ::-1], axis=1), 0)
    cols = np.arange(7)[None, :] - (6 - deg)[:, None]
    shifted = np.where(cols >= 0, np.take_along_axis(coef, np.clip(cols, 0, 6), axis=1), 0.0)
    lead = shifted[:, 6]
    C = np.zeros((N, 6, 6))
    C[:, np.arange(1, 6), np.arange(5)] = 1.0
    C[:, :, 5] = -shifted[:, :6] / np.where(lead != 0, lead, 1.0)[:, None]
    C[lead == 0] = 0.0
    roots = np.clip(np.real(np.linalg.eigvals(C)), -1e40, 1e40)
    dcoef = coef[:, 1:] * np.arange(1, 7)[None, :]
    for _ in range(3):
        gv = _polyval(coef, roots)
        dv = _polyval(dcoef, roots)
        ok = np.abs(dv) > 1e-300
        cand = np.clip(roots - np.where(ok, gv / np.where(ok, dv, 1.0), 0.0), -1e40, 1e40)
        roots = np.where(np.abs(_polyval(coef, cand)) < np.abs(gv), cand, roots)
    return roots


def _best_lines(pencil, roots):
    """The epipolar lines (N, 3) in both new frames at the candidate of least cost, the roots
    (N, 6) or t = infinity: l1 = (t f1, 1, -t), l2 = (-f2 (c t + d), a t + b, c t + d)."""
    a, b, c, d, f1, f2 = pencil
    N = len(a)
    num2 = (c[:, None] * roots + d[:, None]) ** 2
    den2 = (a[:, None] * roots + b[:, None]) ** 2 + (f2**2)[:, None] * num2
    term_b = np.where(den2 > 0, num2 / np.where(den2 > 0, den2, 1.0), np.inf)
    costs = roots**2 / (1.0 + (f1**2)[:, None] * roots**2) + term_b
    with np.errstate(divide="ignore"):
        den_inf = a**2 + f2**2 * c**2
        cost_inf = np.where(f1 != 0, 1.0 / np.where(f1 != 0, f1**2, 1.0), np.inf) + np.where(
            den_inf > 0, c**2 / np.where(den_inf > 0, den_inf, 1.0), np.inf
        )
    best = np.argmin(costs, axis=1)
    tb = np.take_along_axis(roots, best[:, None], axis=1)[:, 0]
    use_inf = cost_inf < np.take_along_axis(costs, best[:, None], axis=1)[:, 0]
    l1 = np.stack([tb * f1, np.ones(N), -tb], axis=1)
    l2 = np.stack([-f2 * (c * tb + d), a * tb + b, c * tb + d], axis=1)
    l1[use_inf] = np.stack([f1, np.zeros(N), -np.ones(N)], axis=1)[use_inf]
    l2[use_inf] = np.stack([-f2 * c, a, c], axis=1)[use_inf]
    return l1, l2


def _foot(line, R, T):
    """The point of each line (N, 3) of the new frame closest to its origin, in pixels (N, 2),
    and where it is finite (N,) bool."""
    m = np.stack([-line[:, 0] * line[:, 2], -line[:, 1] * line[:, 2], line[:, 0] ** 2 + line[:, 1] ** 2], axis=1)
    h = np.einsum("nij,nj->ni", np.linalg.inv(T) @ R.transpose(0, 2, 1), m)
    okh = np.abs(h[:, 2]) > 0
    return h[:, :2] / np.where(okh, h[:, 2], 1.0)[:, None], okh


def _polyval(coef, t):
    """Evaluate (N, m) increasing-degree polynomials at (N, k) points."""
    out = np.zeros_like(t)
    for j in range(coef.shape[1] - 1, -1, -1):
        out = out * t + coef[:, j : j + 1]
    return out


# ----------------------------------------------------------------------------- API


def triangulate(P1, P2, x1, x2, method: str = "optimal", *, max_iter: int = 10, tol: float = 1e-10) -> Triangulation:
    """Triangulate matches (x1, x2) seen by cameras P1, P2 (appendix A.3 of Zhang's review).

    Parameters
    ----------
    P1, P2 : (3, 4) array
        Projection matrices, x ~ P X, eqs. (43) and (44).
    x1, x2 : (N, 2) array
        Matched pixels in image 1 and image 2, within ``MAX_COORDINATE`` (1e8 px).
    method
        One of ``TRIANGULATION_METHODS``:
        ``linear_eigen`` least eigenvector of A^T A with A of eq. (45); ``linear_ls`` t = 1 and
        linear least squares (ill-conditioned systems are flagged at infinity and given the
        eigen solution); ``iterative_linear`` eq. (45) reweighted by 1 / p3^T X (A.3.2);
        ``nonlinear`` Levenberg-Marquardt on the image error (A.3.3) from ``iterative_linear``;
        ``optimal`` Hartley & Sturm's polynomial correction, then linear triangulation.
    max_iter
        Reweightings of ``iterative_linear`` (also the start of ``nonlinear``); the
        Levenberg-Marquardt stage of ``nonlinear`` runs at most 5 * max_iter steps; a whole
        number in [1, MAX_ITERATIONS].
    tol
        Relative change in the solution or the weights (or the cost) that stops iterating.

    Returns
    -------
    :class:`Triangulation`: ``X`` (N, 4) homogeneous, ``points`` (N, 3) in the frame of the
    cameras (camera 1's for P1 = [I | 0]), ``in_front`` (N, 2), ``reprojection_errors``
    (N, 2) pixels, ``at_infinity`` (N,).

    Examples
    --------
    Two normalized cameras one unit apart along x (x ~ P X, X2 = X1 - (1, 0, 0)):

    >>> import numpy as np, explorer
    >>> P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    >>> P2 = np.hstack([np.eye(3), [[-1.0], [0.0], [0.0]]])
    >>> X = np.array([[0.0, 0.0, 5.0], [1.0, -0.5, 4.0]])
    >>> x1, x2 = X[:, :2] / X[:, 2:], (X - [1.0, 0.0, 0.0])[:, :2] / X[:, 2:]
    >>> tri = explorer.triangulate(P1, P2, x1, x2)
    >>> tri.points.round(6).tolist(), bool(tri.in_front.all())
    ([[0.0, 0.0, 5.0], [1.0, -0.5, 4.0]], True)
    """
    P1 = _as_camera(P1, "P1")
    P2 = _as_camera(P2, "P2")
    x1, x2 = as_matches(x1, x2, max_abs=v.MAX_COORDINATE)
    choice(method, "method", TRIANGULATION_METHODS)
    v.count(max_iter, "max_iter", cap=v.MAX_ITERATIONS, what="iterations")
    positive(tol, "tol")
    # Unit-norm cameras: the result does not depend on the cameras' arbitrary scale.
    Q1, Q2 = P1 / np.linalg.norm(P1), P2 / np.linalg.norm(P2)
    N = len(x1)
    ill = np.zeros(N, dtype=bool)
    iterations = 0
    if N == 0:
        X = np.zeros((0, 4))
    elif method == "linear_eigen":
        X = _linear_eigen(Q1, Q2, x1, x2)
    elif method == "linear_ls":
        X, ill = _linear_ls(Q1, Q2, x1, x2)
    elif method == "iterative_linear":
        X, iterations = _iterative_linear(Q1, Q2, x1, x2, max_iter, tol)
    elif method == "nonlinear":
        X0, _ = _iterative_linear(Q1, Q2, x1, x2, max_iter, tol)
        X, iterations = _nonlinear(Q1, Q2, x1, x2, X0, 5 * max_iter, tol)
    else:  # optimal
        F = fundamental_from_cameras(P1, P2)
        c1, c2, _ = optimal_correction(F, x1, x2)
        X = _linear_eigen(Q1, Q2, c1, c2)
    return _result(P1, P2, x1, x2, X, ill, method, iterations)


def _result(P1, P2, x1, x2, X, ill, method, iterations) -> Triangulation:
    X = _normalize_sign(np.asarray(X, dtype=np.float64).reshape(-1, 4))
    w = X[:, 3]
    at_inf = (np.abs(w) <= INFINITY_TOL) | ill
    wd = np.where(at_inf, 1.0, w)
    points = np.where(at_inf[:, None], 0.0, X[:, :3] / wd[:, None])
    front = []
    errs = []
    for P, x in ((P1, x1), (P2, x2)):
        depth = np.sign(np.linalg.det(P[:, :3])) * w * (X @ P[2])
        front.append((depth > 0) & ~at_inf)
        proj, ok = _project(P, X)
        errs.append(np.where(ok, np.linalg.norm(proj - x, axis=1), np.inf))
    return Triangulation(
        X=X,
        points=points,
        at_infinity=at_inf,
        in_front=np.stack(front, axis=1).reshape(-1, 2),
        reprojection_errors=np.stack(errs, axis=1).reshape(-1, 2),
        method=method,
        iterations=int(iterations),
    )
