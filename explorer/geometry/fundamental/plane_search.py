"""The dominant plane's search of the degeneracy check, batched: the homography of largest
support among random 4-point samples, then refitted on its support.

The algorithm of :func:`explorer.geometry.homography_dlt.homography_support` (the same
subsamples for the same ``rng``, the same refits), computed faster: the 4-point homographies
by one batched LU solve (:func:`~explorer.geometry.homography_dlt.null_vectors_8x9`) instead
of a stack of SVDs, and the transfer errors of all of them by one matrix product, compared
without division: |x2 w - (u, v)|^2 < t^2 w^2 with (u, v, w) = H x1 (a transfer error of
exactly t, or w = 0 with H x1 = 0, counts out; the division counts the first in, not the
second).
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import normalization
from explorer.geometry.homography_dlt import homography_rows, normalized_dlt, null_vectors_8x9
from explorer.robust.sampling import distinct_subsets

#: Transfer errors computed at once (models x matches): small blocks stay in the cache.
MAX_ERRORS = 2**14


def _support_counts(Hs: np.ndarray, x1h: np.ndarray, x2s: np.ndarray) -> np.ndarray:
    """(M,) matches within t px of their transfer by each of Hs (M, 3, 3), whose third rows
    are scaled by t (pixels); x1h (3, N) homogeneous rows of image 1, x2s (2, N) the rows of
    image 2 divided by t: then |x2 w - (u, v)|^2 < t^2 w^2 reads |x2s w' - (u, v)|^2 < w'^2."""
    M = len(Hs)
    P = Hs.reshape(3 * M, 3) @ x1h  # (u, v, t w) of every model, (3M, N)
    u, v, w = P[0::3], P[1::3], P[2::3]
    u -= x2s[0] * w
    v -= x2s[1] * w
    u *= u
    v *= v
    u += v
    w *= w
    return np.count_nonzero(u < w, axis=1)


def _within(H: np.ndarray, x1t, x2t, t2: float) -> np.ndarray:
    """(N,) bool: the matches within sqrt(t2) px of their transfer by H (3, 3)."""
    u, v, w = H[:, :2] @ x1t + H[:, 2:]
    e = (u - x2t[0] * w) ** 2 + (v - x2t[1] * w) ** 2
    return (e <= t2 * w * w) & (w != 0)


def plane_support(x1: np.ndarray, x2: np.ndarray, threshold: float, rng, n_samples: int = 100) -> np.ndarray:
    """Mask (N,) of the (N, 2) matches explained by a homography (transfer error in image 2
    <= ``threshold`` px): the best of ``n_samples`` 4-point homographies (first on ties),
    refitted by the normalized DLT on its inliers until its support stops growing (at most 5
    times). All False when no sample gives a homography."""
    n = x1.shape[0]
    if n < 4:
        return np.zeros(n, bool)
    norm = normalization(x1, x2)
    idx = distinct_subsets(rng, n, 4, n_samples)
    h, ok = null_vectors_8x9(homography_rows(norm.x1[idx], norm.x2[idx]))
    if not ok.any():
        return np.zeros(n, bool)
    Hs = norm.inverse_T2() @ h[ok].reshape(-1, 3, 3) @ norm.T1
    x1t, x2t = x1.T, x2.T
    t2 = threshold * threshold
    x1h, x2s = np.vstack([x1t, np.ones(n)]), x2t / threshold
    scaled = Hs.copy()
    scaled[:, 2] *= threshold
    chunk = max(1, MAX_ERRORS // n)
    counts = np.concatenate([_support_counts(scaled[a : a + chunk], x1h, x2s) for a in range(0, len(Hs), chunk)])
    return _grown(_within(Hs[int(np.argmax(counts))], x1t, x2t, t2), x1, x2, t2)


def _grown(support: np.ndarray, x1, x2, t2: float, rounds: int = 5) -> np.ndarray:
    """``support`` (N,) grown by normalized-DLT refits on it while each refit's support is
    larger (at most ``rounds`` refits)."""
    for _ in range(rounds):
        H = normalized_dlt(x1[support], x2[support]) if support.sum() >= 4 else None
        grown = None if H is None else _within(H, x1.T, x2.T, t2)
        if grown is None or grown.sum() <= support.sum():
            return support
        support = grown
    return support
