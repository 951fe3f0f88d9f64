"""The dominant plane of a set of matches: the homography x2 ~ H x1 that transfers the most
of them within a tolerance, found from random 4-point samples and refitted on its support.

The one search of the project: the degeneracy check of every estimator of F
(:func:`explorer.geometry.fundamental.configuration.dominant_plane`), GRIC's model
selection (:mod:`explorer.geometry.model_selection`) and ``usac``'s plane-and-parallax
recovery (:mod:`explorer.geometry.fundamental.usac`) call :func:`plane_support`.

1. The matches are moved to their Hartley frame (review 3.2.5); the tolerance scales with
   image 2's factor. 4-point homographies come from one batched LU solve
   (:func:`~explorer.geometry.homography_dlt.null_vectors_8x9`; three collinear points
   give none), and the matches each transfers within the tolerance are counted by one
   float32 product, without a division: |x2 w - (u, v)|^2 <= t^2 w^2 for (u, v, w) = H x1.
2. **Adaptive stop.** A plane holding a share s of the n matches puts all four points of a
   sample on it with probability p(s) = prod_{i<4} (s n - i) / (n - i) (about s^4), so
   k(s) = ceil(log(1 - P) / log(1 - p(s))) samples hit it with confidence P: review
   eq. 30 at outlier fraction 1 - s, :func:`explorer.robust.sampling.trials_needed`. A
   caller needs the planes with a share of at least ``min_share`` (the degeneracy check:
   WARN_SHARE = 0.6, k = 50 for P = 0.999 and large n, where 100 samples were drawn
   before; ``usac``'s recovery: 0.5, k = 107). When the best plane found so far already
   holds a share s_hat > min_share, only a larger plane could change the answer, and
   k(s_hat) < k(min_share) samples find that one with the same confidence: the search
   stops after max(k(max(min_share, s_hat)), the samples drawn) (k(0.8) = 14, k(0.95) = 5).
   s_hat is the share of the best sample's support refitted as in 3. (noise makes a
   4-point homography transfer less than its plane: at 0.5 px noise and a 2 px tolerance
   the best of 16 samples of an 80 % plane transfers 57 %, its refit 80 %); that refit is
   run only for a sample whose own share is at least half of min_share (else the bound
   stays k(min_share): a refit could only shorten the search). The bound's samples (at
   most :data:`MAX_SAMPLES`) are drawn and solved at once and counted in a first batch of
   :data:`FIRST_BATCH`, then the rest of the bound. Consequences: a plane of
   share >= min_share is found as before (confidence P); a general scene, whose best
   plane is below min_share, draws k(min_share) samples, so its reported share may be
   lower than with 100 samples -- only below min_share, where no verdict depends on it.
   ``n_samples`` fixes the count instead (one batch: the search of 100 samples the callers
   ran before, the same masks for the same ``rng``).
3. Noise breaks the assumption that an all-plane sample transfers the whole plane (its H
   extrapolates badly away from its four points), so the best homography is refitted by
   the normalized DLT (:func:`~explorer.geometry.homography_dlt.normalized_dlt`, in the
   Hartley frame of its support) on its support while the support grows (at most
   :data:`REFITS` times); its support is counted in the frame of the points given.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from explorer.geometry.fundamental.design import normalization
from explorer.geometry.fundamental.residual_forms import row_counts
from explorer.geometry.homography_dlt import homography_rows, normalized_dlt, null_vectors_8x9
from explorer.robust.sampling import distinct_subsets, trials_needed

#: Samples of the first batch (k(0.8) = 14 at P = 0.999: a plane of 80 % stops there).
FIRST_BATCH = 16
#: Samples at most (the bound grows without limit for a handful of matches: 2 of 4 matches
#: on a plane are never all four of a sample).
MAX_SAMPLES = 1000
#: DLT refits of the best homography at most.
REFITS = 5
#: Transfer errors counted at once (models x matches): blocks that stay in the cache.
MAX_ERRORS = 2**16


class PlaneSupport(NamedTuple):
    """mask (N,) bool: the matches on the plane; H (3, 3) unit norm, x2 ~ H x1 in the frame of
    the points given, or None when no sample gave a homography; samples: samples drawn."""

    mask: np.ndarray
    H: np.ndarray | None
    samples: int


def _counts(Hs: np.ndarray, p1T: np.ndarray, p2T: np.ndarray, t2: float) -> np.ndarray:
    """(K,) matches each of Hs (K, 3, 3) transfers within sqrt(t2), for (3, n) float32 rows
    (x, y, 1) of both images, in blocks of :data:`MAX_ERRORS`; NaN compares false. One
    product per block gives u, v, w = H x1 of all its models as contiguous (k, n) blocks;
    the counts by :func:`~explorer.geometry.fundamental.residual_forms.row_counts`."""
    chunk = max(1, MAX_ERRORS // max(1, p1T.shape[1]))
    rows, t2 = np.ascontiguousarray(Hs.transpose(1, 0, 2), dtype=np.float32), np.float32(t2)  # (3, K, 3)
    out = []
    for a in range(0, len(Hs), chunk):
        k = len(Hs[a : a + chunk])
        u, v, w = (rows[:, a : a + chunk].reshape(3 * k, 3) @ p1T).reshape(3, k, -1)
        tmp = np.empty_like(u)
        with np.errstate(invalid="ignore", over="ignore"):
            u -= np.multiply(p2T[0], w, out=tmp)
            v -= np.multiply(p2T[1], w, out=tmp)
            u *= u
            v *= v
            u += v
            w *= w
            w *= t2
            out.append(row_counts(np.less_equal, u, w))
    return np.concatenate(out)


def _within(H: np.ndarray, x1T: np.ndarray, x2T: np.ndarray, t2: float) -> np.ndarray:
    """(n,) bool: the matches that H (3, 3) transfers within sqrt(t2), for the rows (x, y, 1)
    (3, n) of image 1 and (x, y) (2, n) of image 2."""
    u, v, w = H @ x1T
    e = (u - x2T[0] * w) ** 2 + (v - x2T[1] * w) ** 2
    return (e <= t2 * w * w) & (w != 0)


def _refitted(H, x1, x2, t2):
    """(support (n,), H): the support of H (3, 3) among the matches x1, x2 (n, 2) grown by
    normalized-DLT refits while each refit's is larger."""
    x1T, x2T = np.vstack([x1.T, np.ones(len(x1))]), x2.T
    support = _within(H, x1T, x2T, t2)
    for _ in range(REFITS):
        Hn = normalized_dlt(x1[support], x2[support]) if support.sum() >= 4 else None
        grown = None if Hn is None else _within(Hn, x1T, x2T, t2)
        if grown is None or grown.sum() <= support.sum():
            break
        support, H = grown, Hn
    return support, H


def plane_support(
    x1: np.ndarray,
    x2: np.ndarray,
    threshold: float,
    rng: np.random.Generator,
    *,
    min_share: float = 0.6,
    confidence: float = 0.999,
    n_samples: int | None = None,
) -> PlaneSupport:
    """The dominant plane of matches: the support of the homography that transfers most.

    Parameters
    ----------
    x1, x2 : (N, 2) ndarray
        Matches of images 1 and 2 in any one frame (pixels, or a normalized frame).
    threshold : float
        Transfer error in image 2 (units of x2) within which a match is on the plane.
    rng : numpy.random.Generator
        Draws the 4-point samples.
    min_share : float
        The search finds, with probability ``confidence``, a plane holding at least this
        share of the matches, or a larger one (module docstring).
    confidence : float
        That probability, in (0, 1).
    n_samples : int, optional
        Draw this many 4-point samples instead.

    Returns
    -------
    PlaneSupport
        ``mask`` (N,) bool of the matches on the plane, ``H`` (3, 3) with x2 ~ H x1 in the
        frame of the points given, and the number of samples drawn; all False and None with
        fewer than 4 matches or when no sample gives a homography.
    """
    n = len(x1)
    if n < 4:
        return PlaneSupport(np.zeros(n, bool), None, 0)
    norm = normalization(x1, x2)
    rows = [np.vstack([p.T, np.ones(n)]).astype(np.float32) for p in (norm.x1, norm.x2)]
    t2 = threshold * threshold
    needed = n_samples or min(MAX_SAMPLES, trials_needed(1.0 - min_share, confidence, 4, n))
    idx = distinct_subsets(rng, n, 4, needed)  # the bound's samples, drawn and solved at once
    h, ok = null_vectors_8x9(homography_rows(norm.x1[idx], norm.x2[idx]))
    Ti2, T1 = norm.inverse_T2(), norm.T1  # back to the frame of the points, for each new best only
    best, best_count, refit, done = None, 0, None, 0
    while done < needed:  # counted in a first batch, then the rest of the (shrinking) bound
        size = needed - done if n_samples or done else min(needed, FIRST_BATCH)
        j, count = _best_of_batch(h[done : done + size], ok[done : done + size], rows, t2 * norm.T2[0, 0] ** 2)
        done += size
        if count <= best_count:
            continue
        best, best_count, refit = Ti2 @ h[done - size + j].reshape(3, 3) @ T1, count, None
        if not n_samples and count >= 0.5 * min_share * n:  # may stop early: its refitted share
            refit = _refitted(best, x1, x2, t2)
            needed = min(needed, max(done, trials_needed(1.0 - max(min_share, refit[0].mean()), confidence, 4, n)))
    if best is None:
        return PlaneSupport(np.zeros(n, bool), None, done)
    support, H = refit or _refitted(best, x1, x2, t2)
    return PlaneSupport(support, H / np.linalg.norm(H), done)


def _best_of_batch(h: np.ndarray, ok: np.ndarray, rows, t2: float):
    """(j, count): the index among the 4-point homographies h (S, 9) of the normalized frame
    (valid where ``ok``) of the one of largest support (the first on ties) and its support,
    for ``rows`` the float32 (3, n) rows of both images; (0, -1) when none is valid."""
    if not ok.any():
        return 0, -1
    valid = np.flatnonzero(ok)
    counts = _counts(h[valid].reshape(-1, 3, 3), rows[0], rows[1], t2)
    j = int(np.argmax(counts))
    return int(valid[j]), int(counts[j])
