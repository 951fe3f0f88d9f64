"""Cameras of a two-view reconstruction (Zhang's review, appendix A.2; metric paths).

Convention (docs/conventions.md): x2^T F x1 = 0 and the world frame is camera 1's (the
review puts it on its second camera and writes the transpose of our F). Cameras are (3, 4)
projection matrices, x ~ P X.

* :func:`cameras_from_fundamental` -- A.2.1, factorization F = [e2]x M with the epipole
  normalized, M = -[e2]x F / |e2|^2: P1 = [I | 0], P2 = [M | e2] (the canonical pair).
* :func:`motions_from_essential` / :func:`choose_motion` -- E = K2^T F K1, its four
  (R, t) and the cheirality choice.
* :func:`metric_upgrade` -- the 4 x 4 that takes a projective reconstruction to the metric
  one once K1, K2 (and so R, t) are known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.geometry.epipolar import epipoles
from explorer.geometry.homogeneous import normalize_matrix, skew


@dataclass
class CameraPair:
    """P1, P2 (3, 4); ``kind`` 'projective' or 'metric'; for metric pairs K1, K2, R, t
    (X2 = R X1 + t, |t| = 1: the scale of a two-view reconstruction is free)."""

    P1: np.ndarray
    P2: np.ndarray
    kind: str
    K1: np.ndarray | None = None
    K2: np.ndarray | None = None
    R: np.ndarray | None = None
    t: np.ndarray | None = None


def cameras_from_fundamental(F) -> CameraPair:
    """The canonical projective pair of F (A.2.1): P1 = [I | 0], P2 = [M | e2] with
    F = [e2]x M, e2 the unit epipole of image 2 (F^T e2 = 0) and M = -[e2]x F."""
    F = normalize_matrix(v.as_matrix3(F, "F"))
    if np.linalg.matrix_rank(F, tol=1e-9) != 2:
        raise ValueError("F must have rank 2 (enforce it first, e.g. explorer.geometry.homogeneous.enforce_rank2)")
    _, e2 = epipoles(F)
    M = -skew(e2) @ F
    return CameraPair(np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([M, e2[:, None]]), "projective")


def motions_from_essential(E) -> list:
    """The four (R, t) of an essential matrix (E = [t]x R, X2 = R X1 + t, |t| = 1)."""
    U, _, Vt = np.linalg.svd(v.as_matrix3(E, "E"))
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = U[:, 2]
    return [(U @ W @ Vt, t), (U @ W @ Vt, -t), (U @ W.T @ Vt, t), (U @ W.T @ Vt, -t)]


def _depths(R, t, n1, n2):
    """Depths of the midpoint triangulation of normalized rays n1, n2 (N, 3) in both cameras."""
    d2 = n2
    d1 = n1 @ R.T  # ray 1 in camera 2's frame
    # solve z1 d1 - z2 d2 = -t in least squares for each point
    A = np.stack([d1, -d2], axis=2)  # (N, 3, 2): z1 d1 - z2 d2 = -t
    AtA = np.einsum("nki,nkj->nij", A, A)
    Atb = np.einsum("nki,k->ni", A, -t)
    z = np.linalg.solve(AtA + 1e-15 * np.eye(2), Atb[:, :, None])[:, :, 0]
    return z[:, 0], z[:, 1]


def choose_motion(E, x1n, x2n):
    """The (R, t) of E that puts the most points in front of both cameras (cheirality);
    x1n, x2n (N, 2) normalized camera coordinates. Returns (R, t, counts of the four)."""
    n1 = np.c_[v.as_points(x1n, "x1n"), np.ones(len(x1n))]
    n2 = np.c_[v.as_points(x2n, "x2n"), np.ones(len(x2n))]
    counts = []
    motions = motions_from_essential(E)
    for R, t in motions:
        z1, z2 = _depths(R, t, n1, n2)
        counts.append(int(np.count_nonzero((z1 > 0) & (z2 > 0))))
    R, t = motions[int(np.argmax(counts))]
    return R, t, counts


def metric_cameras(F, K1, K2, x1, x2) -> CameraPair:
    """The metric pair from F and the intrinsics: E = K2^T F K1 projected onto the
    essential manifold, its four motions, the cheirality choice on the matches (N, 2)."""
    K1, K2 = v.as_matrix3(K1, "K1"), v.as_matrix3(K2, "K2")
    E = K2.T @ v.as_matrix3(F, "F") @ K1
    U, _, Vt = np.linalg.svd(E)
    E = U @ np.diag([1.0, 1.0, 0.0]) @ Vt
    n1 = np.c_[x1, np.ones(len(x1))] @ np.linalg.inv(K1).T
    n2 = np.c_[x2, np.ones(len(x2))] @ np.linalg.inv(K2).T
    R, t, _ = choose_motion(E, n1[:, :2] / n1[:, 2:], n2[:, :2] / n2[:, 2:])
    P1 = K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K2 @ np.hstack([R, t[:, None]])
    return CameraPair(P1, P2, "metric", K1, K2, R, t)


def metric_upgrade(projective: CameraPair, metric: CameraPair) -> np.ndarray:
    """The 4 x 4 T with P1_metric ~ P1_proj T and P2_metric ~ P2_proj T (so that a
    projective point X maps to the metric T^-1 X), by linear least squares on the 24
    entries of both cameras (each up to its own scale)."""
    A = np.zeros((24, 18))  # Pp T - s_k Pm = 0: unknowns vec(T) (16) and one scale per camera
    for k, (Pp, Pm) in enumerate(((projective.P1, metric.P1), (projective.P2, metric.P2))):
        for i in range(3):
            for j in range(4):
                r = 12 * k + 4 * i + j
                A[r, j:16:4] = Pp[i]  # (Pp T)_ij = sum_l Pp_il T_lj
                A[r, 16 + k] = -Pm[i, j]
    x = np.linalg.svd(A)[2][-1]
    T = x[:16].reshape(4, 4)
    return T / np.linalg.norm(T)
