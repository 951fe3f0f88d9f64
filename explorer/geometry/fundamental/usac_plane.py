"""The dominant plane of ``usac``'s consensus, found in the kernel's normalized frame.

The same search as :func:`explorer.geometry.homography_dlt.homography_support` -- the best
of ``n_samples`` 4-point homographies by the number of matches it transfers within the
tolerance, refitted by the DLT on its inliers until its support stops growing -- on the
points the F kernel holds already: 4-point homographies by one batched LU solve, the
candidates counted in float32 by one product, refits by the 9 x 9 normal equations.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.homography_dlt import homography_rows, null_vectors_8x9
from explorer.robust.sampling import distinct_subsets

#: 4-point homographies tried, and DLT refits at most.
PLANE_SAMPLES, PLANE_ROUNDS = 100, 5


def dlt_normal(p1: np.ndarray, p2: np.ndarray):
    """The DLT homography (3, 3), unit norm, of (m >= 4, 3) homogeneous points of a
    well-conditioned frame (last coordinate 1), by the least eigenvector of the normal
    matrix A^T A; None when the points do not determine it (rank below 8)."""
    A = homography_rows(p1[:, :2], p2[:, :2])
    ev, vec = np.linalg.eigh(A.T @ A)
    if not ev[1] > 1e-14 * ev[-1]:
        return None
    return vec[:, 0].reshape(3, 3)


def transfer_sq(Hs: np.ndarray, p1T: np.ndarray, p2T: np.ndarray) -> np.ndarray:
    """Squared transfer errors |x2 - H x1|^2 (K, n) in the frame of the points (3, n) for
    homographies Hs (K, 3, 3), in the points' dtype; inf where undefined."""
    y = (Hs.astype(p1T.dtype, copy=False).reshape(-1, 3) @ p1T).reshape(len(Hs), 3, -1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        d = (y[:, 0] / y[:, 2] - p2T[0]) ** 2 + (y[:, 1] / y[:, 2] - p2T[1]) ** 2
    d[~np.isfinite(d)] = np.inf
    return d


def _counts_within(Hs: np.ndarray, p1T: np.ndarray, p2T: np.ndarray, t2: float) -> np.ndarray:
    """(K,) matches each homography transfers within sqrt(t2): |w x2 - (u, v)|^2 <= t2 w^2
    for H x1 = (u, v, w), without a division (NaN compares false)."""
    y = (Hs.astype(p1T.dtype).reshape(-1, 3) @ p1T).reshape(len(Hs), 3, -1)
    w = y[:, 2]
    with np.errstate(invalid="ignore", over="ignore"):
        d = (y[:, 0] - p2T[0] * w) ** 2 + (y[:, 1] - p2T[1] * w) ** 2
        return np.count_nonzero(d <= (t2 * w) * w, axis=1)


def plane_support(p1: np.ndarray, p2: np.ndarray, t2: float, rng, n_samples: int = PLANE_SAMPLES):
    """(mask (m,), H (3, 3) or None): the matches (m, 3) homogeneous points of image 1 and 2
    that the best homography transfers within sqrt(t2) (units of the points' frame), and
    that homography (unit norm). All False and None when no 4-point sample gives one."""
    m = len(p1)
    none = np.zeros(m, bool), None
    if m < 4:
        return none
    idx = distinct_subsets(rng, m, 4, n_samples)
    h, ok = null_vectors_8x9(homography_rows(p1[idx][..., :2], p2[idx][..., :2]))
    if not ok.any():
        return none
    Hs = h[ok].reshape(-1, 3, 3)
    p1T, p2T = np.ascontiguousarray(p1.T), np.ascontiguousarray(p2.T)
    counts = _counts_within(Hs, p1T.astype(np.float32), p2T.astype(np.float32), t2)
    H = Hs[int(np.argmax(counts))]
    best = transfer_sq(H[None], p1T, p2T)[0] <= t2
    for _ in range(PLANE_ROUNDS):
        if best.sum() < 4:
            break
        Hn = dlt_normal(p1[best], p2[best])
        if Hn is None:
            break
        new = transfer_sq(Hn[None], p1T, p2T)[0] <= t2
        if new.sum() <= best.sum():
            break
        best, H = new, Hn
    return best, H
