"""Robust re-estimation of a grown hypothesis (issue 12, finding 1).

The first passes of a growth accept candidates under the seed's wide covariance, and a
few gross mismatches among them can pull the batch update of eq. (26) off the plane; the
verification then rejects the true matches with the false ones and a hypothesis that
started on a plane collapses. Before the verification, the accepted set is re-estimated
robustly -- an MSAC over 4-match subsets of it (the a33 = 1 linear solution of eq. 17 for
each, scored by the truncated transfer distance) and a local optimisation (LO-RANSAC,
Chum et al. 2003): the matches within the gate under the measurement noise alone, the
filter refitted on them, repeated until the set is stable. The growth then starts again
from that clean state (:func:`explorer.planar.growth_hypothesis.grow`).
"""

from __future__ import annotations

import numpy as np

from explorer.robust.sampling import distinct_subsets, trials_needed

# The accepted set of a growth is mostly on its plane; half of it off the plane is the
# conservative bound the subsample count is sized for (eq. 30 at 99 %: 72 subsets).
_OUTLIER_BOUND, _CONFIDENCE = 0.5, 0.99
MIN_ACCEPTED = 8  # two minimal samples: fewer accepted matches cannot outvote a bad one
_LO_ROUNDS = 3


def _subset_states(M, c, subsets):
    """States a (S, 8) solving eq. (17) exactly for each 4-match subset (S, 4) of the point
    rows M (n, 2, 8), c (n, 2) (a33 = 1), the degenerate subsets left out."""
    A = M[subsets].reshape(len(subsets), 8, 8)
    b = -c[subsets].reshape(len(subsets), 8)
    scale = np.abs(A).max(axis=(1, 2)) ** 8
    ok = np.abs(np.linalg.det(A)) > 1e-10 * np.maximum(scale, 1e-300)
    return np.linalg.solve(A[ok], b[ok][..., None])[..., 0] if np.any(ok) else np.zeros((0, 8))


def _msac_best(st, pts, gate, rng):
    """The subset state of the accepted point matches ``pts`` with the least truncated cost
    sum min(d, gate), d the squared transfer distance in image 2 over the variance of a
    transfer (lam1 + lam2, the frames being Hartley-normalized); None when none is regular."""
    size = trials_needed(_OUTLIER_BOUND, _CONFIDENCE, 4)
    subsets = distinct_subsets(rng, len(pts), 4, size)
    M, c, X1 = st.points.M[pts], st.points.c[pts], st.points.X1[pts]
    states = _subset_states(M, c, subsets)
    if len(states) == 0:
        return None
    f = np.einsum("nij,sj->sni", M, states) + c[None]
    w = X1 @ states[:, 6:8].T + 1.0  # (n, S)
    lam = st.frames.lam
    with np.errstate(divide="ignore", invalid="ignore"):  # a match on a state's line at infinity: inf, truncated
        d = (f**2).sum(axis=2) / (w.T**2 * (lam[0] + lam[2]))
    cost = np.minimum(np.nan_to_num(d, nan=gate, posinf=gate), gate).sum(axis=1)
    return states[int(np.argmin(cost))]


def robust_state(st, accepted, gate, rng):
    """Re-estimate the state of the ``accepted`` matches (indices into the
    :class:`~explorer.planar.growth_store.MatchStore` ``st``) robustly: MSAC over 4-point
    subsets, then LO rounds (inliers by :meth:`MatchStore.noise_distances` < ``gate``, the
    filter refitted on them). Returns (a (8,), P (8, 8), inlier indices) or None when
    fewer than ``MIN_ACCEPTED`` point matches were accepted or no subset is regular."""
    pts = accepted[st.kind[accepted] == 0]
    if len(pts) < MIN_ACCEPTED:
        return None
    a = _msac_best(st, pts, gate, rng)
    if a is None:
        return None
    return local_optimisation(st, a, accepted, gate)


def local_optimisation(st, a, accepted, gate):
    """LO rounds from the state a (8,): the matches of ``accepted`` within ``gate`` under the
    noise alone, the filter refitted on them, until the set is stable. Returns (a, P,
    inliers) or None when fewer than 4 point matches are within the gate."""
    inl, fitted = accepted[st.noise_distances(a, accepted) < gate], None
    for _ in range(_LO_ROUNDS):
        if np.count_nonzero(st.kind[inl] == 0) < 4:
            break
        a, P = st.refit(a, inl)
        fitted, inl = inl, accepted[st.noise_distances(a, accepted) < gate]
        if np.array_equal(fitted, inl):
            break
    return None if fitted is None else (a, P, fitted)
