"""The dominant plane of a set of matches: the homography x2 ~ H x1 that transfers the most
of them within a tolerance, found from random 4-point samples and refitted on its support.

The one search of the project: the degeneracy check of every estimator of F
(:func:`explorer.geometry.fundamental.configuration.dominant_plane`), GRIC's model
selection (:mod:`explorer.geometry.model_selection`) and ``usac``'s plane-and-parallax
recovery (:mod:`explorer.geometry.fundamental.usac`) call :func:`plane_support`.

1. The matches are moved to their Hartley frame (review 3.2.5); the tolerance scales with
   image 2's factor. 4-point homographies come in closed form, all at once
   (:func:`~explorer.geometry.four_point_homography.four_point_homographies`; three
   collinear points give none), and the matches each transfers within the tolerance are
   counted by one float32 product with the 9 rows (x1h, u x1h, v x1h) of the matches, whose
   results are the transfer residuals' components and w, without a division:
   |x2 w - (u', v')|^2 <= t^2 w^2 for (u', v', w) = H x1h.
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
   the normalized DLT (that of :func:`~explorer.geometry.homography_dlt.normalized_dlt`, in
   the Hartley frame of its support, from the moments of the matches:
   :class:`~explorer.geometry.dlt_moments.DltMoments`) on its support while the support
   grows (at most :data:`REFITS` times). Supports are counted in the Hartley frame of all
   the matches, the homography returned in the frame of the points given.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from explorer.geometry.dlt_moments import DltMoments
from explorer.geometry.four_point_homography import four_point_homographies
from explorer.geometry.fundamental.design import normalization
from explorer.geometry.fundamental.residual_forms import row_counts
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


def transfer_basis(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """(9, n) float32 rows (x1h, u x1h, v x1h) of matches x1 (n, 2), x2 = (u, v) (n, 2), x1h
    = (x, y, 1): the transfer residuals of H are linear in them (:func:`_counts`)."""
    h = np.vstack([x1.T, np.ones(len(x1))])
    return np.vstack([h, x2[:, 0] * h, x2[:, 1] * h]).astype(np.float32)


def _counts(Hs: np.ndarray, basis: np.ndarray, t: float) -> np.ndarray:
    """(K,) matches each of Hs (K, 3, 3) transfers within t, for the :func:`transfer_basis`
    (9, n) of the matches, in blocks of :data:`MAX_ERRORS`; NaN compares false. For rows
    h_0, h_1, h_2 of H, x2 w - (u', v') with (u', v', w) = H x1h is
    (h_0 . x1h - u h_2 . x1h, h_1 . x1h - v h_2 . x1h): one float32 product per block gives
    both components and t w as contiguous (k, n) blocks, compared without a division as
    |.|^2 <= (t w)^2; the counts by
    :func:`~explorer.geometry.fundamental.residual_forms.row_counts`."""
    chunk = max(1, MAX_ERRORS // max(1, basis.shape[1]))
    out = []
    for a in range(0, len(Hs), chunk):
        H = Hs[a : a + chunk]
        k = len(H)
        C = np.zeros((3, k, 9), np.float32)
        C[0, :, :3], C[0, :, 3:6] = H[:, 0], -H[:, 2]
        C[1, :, :3], C[1, :, 6:] = H[:, 1], -H[:, 2]
        C[2, :, :3] = t * H[:, 2]
        eu, ev, tw = (C.reshape(3 * k, 9) @ basis).reshape(3, k, -1)
        with np.errstate(invalid="ignore", over="ignore"):
            eu *= eu
            ev *= ev
            eu += ev
            tw *= tw
            out.append(row_counts(np.less_equal, eu, tw))
    return np.concatenate(out)


def _within(H: np.ndarray, coords: np.ndarray, t2: float) -> np.ndarray:
    """(n,) bool: the matches that H (3, 3) transfers within sqrt(t2), for their coordinates
    ``coords`` (2, 2, n) (image, x or y, match)."""
    u, v, w = H[:, :2] @ coords[0] + H[:, 2:]
    e = (u - coords[1, 0] * w) ** 2 + (v - coords[1, 1] * w) ** 2
    return (e <= t2 * w * w) & (w != 0)


def _refitted(H, moments: DltMoments, t2):
    """(support (n,), H): the support of H (3, 3) among the matches of ``moments`` grown by
    normalized-DLT refits (:meth:`~explorer.geometry.dlt_moments.DltMoments.homography`) while
    each refit's is larger."""
    support = _within(H, moments.coords, t2)
    for _ in range(REFITS):
        Hn = moments.homography(support) if support.sum() >= 4 else None
        grown = None if Hn is None else _within(Hn, moments.coords, t2)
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
    basis, t = transfer_basis(norm.x1, norm.x2), threshold * norm.T2[0, 0]  # the tolerance in that frame
    needed = n_samples or min(MAX_SAMPLES, trials_needed(1.0 - min_share, confidence, 4, n))
    idx = distinct_subsets(rng, n, 4, needed)  # the bound's samples, drawn and solved at once
    h, ok = four_point_homographies(norm.x1[idx], norm.x2[idx])
    moments = None  # of the matches in that frame, for the refits (made at the first)
    best, best_count, refit, done = None, 0, None, 0
    while done < needed:  # counted in a first batch, then the rest of the (shrinking) bound
        size = needed - done if n_samples or done else min(needed, FIRST_BATCH)
        j, count = _best_of_batch(h[done : done + size], ok[done : done + size], basis, t)
        done += size
        if count <= best_count:
            continue
        best, best_count, refit = h[done - size + j].reshape(3, 3), count, None
        if not n_samples and count >= 0.5 * min_share * n:  # may stop early: its refitted share
            moments = moments or DltMoments(norm.x1, norm.x2)
            refit = _refitted(best, moments, t * t)
            needed = min(needed, max(done, trials_needed(1.0 - max(min_share, refit[0].mean()), confidence, 4, n)))
    if best is None:
        return PlaneSupport(np.zeros(n, bool), None, done)
    support, H = refit or _refitted(best, moments or DltMoments(norm.x1, norm.x2), t * t)
    H = norm.inverse_T2() @ H @ norm.T1  # in the frame of the points given
    return PlaneSupport(support, H / np.linalg.norm(H), done)


def _best_of_batch(h: np.ndarray, ok: np.ndarray, basis: np.ndarray, t: float):
    """(j, count): the index among the 4-point homographies h (S, 9) of the normalized frame
    (valid where ``ok``) of the one of largest support within t (the first on ties) and its
    support, for the :func:`transfer_basis` of the matches; (0, -1) when none is valid."""
    if not ok.any():
        return 0, -1
    valid = np.flatnonzero(ok)
    counts = _counts(h[valid].reshape(-1, 3, 3), basis, t)
    j = int(np.argmax(counts))
    return int(valid[j]), int(counts[j])
