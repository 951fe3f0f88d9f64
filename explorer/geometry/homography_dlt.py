"""The normalized direct linear transform for a homography x2 ~ H x1, vectorized.

A minimal building block: the degeneracy check of the F estimators uses it, and the
planar engine builds its estimators (points and lines, Kalman, robust) on it.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.homogeneous import to_homogeneous
from explorer.robust.sampling import distinct_subsets


def homography_rows(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The (..., 2N, 9) DLT system A h = 0 with h = H.ravel(), for (..., N, 2) points."""
    h1 = np.concatenate([x1, np.ones(x1.shape[:-1] + (1,))], axis=-1)
    z = np.zeros_like(h1)
    u, v = x2[..., 0:1], x2[..., 1:2]
    r1 = np.concatenate([z, -h1, v * h1], axis=-1)
    r2 = np.concatenate([h1, z, -u * h1], axis=-1)
    return np.stack([r1, r2], axis=-2).reshape(x1.shape[:-2] + (-1, 9))


def null_vectors_8x9(A: np.ndarray):
    """(h (B, 9) unit, ok (B,)) of stacks of 8 x 9 systems A h = 0 (normalized frame) by one
    batched LU solve with h9 = 1, five times faster than the SVD. ok is False where the
    system has rank below 8 -- every 8 x 8 minor then vanishes (three collinear points,
    concurrent lines), so |det A8| is compared with Hadamard's bound -- or h9 = 0."""
    B = len(A)
    h, ok = np.zeros((B, 9)), np.ones(B, bool)
    try:
        h[:, :8] = np.linalg.solve(A[:, :, :8], -A[:, :, 8:])[:, :, 0]
    except np.linalg.LinAlgError:  # a singular system in the stack: solve one by one
        for i in range(B):
            try:
                h[i, :8] = np.linalg.solve(A[i, :, :8], -A[i, :, 8])
            except np.linalg.LinAlgError:
                ok[i] = False
    h[:, 8] = 1.0
    ok &= np.all(np.isfinite(h), axis=1) & (np.abs(h).max(axis=1) < 1e8)
    bound = np.prod(np.linalg.norm(A[:, :, :8], axis=2), axis=1)
    ok &= np.abs(np.linalg.det(A[:, :, :8])) > 1e-10 * bound
    h = np.where(ok[:, None], h, 0.0)
    h[~ok, 8] = 1.0
    return h / np.linalg.norm(h, axis=1, keepdims=True), ok


def dlt_homographies(x1: np.ndarray, x2: np.ndarray):
    """Homographies (B, 3, 3) from stacks of point sets (B, n>=4, 2) (normalize them
    first), with a validity mask (B,): False where the system is rank deficient (e.g.
    three of four points collinear)."""
    A = homography_rows(x1, x2)
    _, s, Vt = np.linalg.svd(A, full_matrices=A.shape[-2] < 9)  # 4 points: 8 rows, keep the null vector
    return Vt[:, -1].reshape(-1, 3, 3), s[:, 7] > 1e-9 * s[:, 0]


def normalized_dlt(x1: np.ndarray, x2: np.ndarray):
    """The normalized DLT homography (3, 3) in pixels of (N >= 4, 2) matches, or None when
    the matches do not determine it."""
    norm = Normalization(x1, x2)
    H, ok = dlt_homographies(norm.x1[None], norm.x2[None])
    return np.linalg.inv(norm.T2) @ H[0] @ norm.T1 if ok[0] else None


def transfer_errors_sq(Hs: np.ndarray, x1h: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Squared transfer errors (M, N) in image 2, |x2 - H x1|^2, pixels^2."""
    u, v, w = (Hs[:, k, :] @ x1h.T for k in range(3))  # (M, N) each
    with np.errstate(divide="ignore", invalid="ignore"):
        du = u / w - x2[:, 0]
        dv = v / w - x2[:, 1]
        out = du * du + dv * dv
    out[~np.isfinite(out)] = np.inf
    return out


def _best_support(Hs, x1h, x2, t2, max_elements: int = 2**20) -> np.ndarray:
    """Inlier mask (N,) of the homography of Hs (M, 3, 3) with the most transfer errors
    within t2 (first on ties), in chunks of models: at most ``max_elements`` errors at once."""
    chunk = max(1, max_elements // max(1, x1h.shape[0]))
    counts = np.concatenate(
        [
            np.count_nonzero(transfer_errors_sq(Hs[k : k + chunk], x1h, x2) <= t2, axis=1)
            for k in range(0, len(Hs), chunk)
        ]
    )
    j = int(np.argmax(counts))
    return transfer_errors_sq(Hs[j : j + 1], x1h, x2)[0] <= t2


def homography_support(x1: np.ndarray, x2: np.ndarray, threshold: float, rng, n_samples: int = 100) -> np.ndarray:
    """Mask (N,) of the matches explained by a homography (transfer error <= threshold px):
    the best of ``n_samples`` 4-point homographies, refitted by the normalized DLT on its
    inliers until its support stops growing. All False when none is valid."""
    n = x1.shape[0]
    if n < 4:
        return np.zeros(n, bool)
    norm = Normalization(x1, x2)
    x1h = to_homogeneous(x1)
    idx = distinct_subsets(rng, n, 4, n_samples)
    Hs, valid = dlt_homographies(norm.x1[idx], norm.x2[idx])
    if not np.any(valid):
        return np.zeros(n, bool)
    Hs = np.linalg.inv(norm.T2) @ Hs[valid] @ norm.T1
    best = _best_support(Hs, x1h, x2, threshold**2)
    for _ in range(5):
        if best.sum() < 4:
            break
        H = normalized_dlt(x1[best], x2[best])
        if H is None:
            break
        new = transfer_errors_sq(H[None], x1h, x2)[0] <= threshold**2
        if new.sum() <= best.sum():
            break
        best = new
    return best
