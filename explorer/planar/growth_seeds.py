"""Forming a hypothesis (Faugeras & Lustman, section 9): four nearby matches supposed
coplanar, the Kalman state they give, and the nearest-first order of the candidates."""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_filter import point_information_update
from explorer.planar.homography import linear_homography
from explorer.planar.primitives import Primitives

SEED_SIZE, SPREAD = 4, 6  # a hypothesis: a random match and 3 of its 6 nearest neighbours


def seed_indices(rng, pool_pts, k=SEED_SIZE, spread=SPREAD):
    """A random match of the pool (positions ``pool_pts`` (N, 2)) and k - 1 of its
    ``spread`` nearest neighbours in image 1: indices (k,) into the pool, or None."""
    i = rng.integers(len(pool_pts))
    d = np.linalg.norm(pool_pts - pool_pts[i], axis=1)
    near = np.argsort(d)[1 : spread + 1]
    if len(near) < k - 1:
        return None
    return np.r_[i, rng.choice(near, k - 1, replace=False)]


def seed_state(X1, X2, lam, prior=None):
    """State (a (8,), P (8, 8)) from four (or more) seed point matches X1, X2 (K, 2) in the
    normalized frames (``lam`` (4,) their variances), or None if they are degenerate: their
    a33 = 1 linear estimate, then the seeds' information update (eq. 26) of a weak prior
    (P = 1e-8 I). With ``prior`` (a0, P0) in the normalized frames (section 9.1), the seeds
    update the prior instead, linearized at a0."""
    prim = Primitives(X1, X2, np.zeros((0, 3)), np.zeros((0, 3)), None, None)
    A = linear_homography(prim, normalize=False)
    if A is None or abs(A[2, 2]) < 1e-9 * np.abs(A).max():
        return None
    if prior is not None:
        return point_information_update(*prior, X1, X2, lam)
    return point_information_update((A / A[2, 2]).ravel()[:8], np.eye(8) * 1e-8, X1, X2, lam)


def by_distance(X1, cand, centre):
    """Candidates ``cand`` ordered by the distance of their positions X1[cand] in image 1
    from the hypothesis' centre (2,) (stable on ties)."""
    return cand[np.argsort(np.linalg.norm(X1[cand] - centre, axis=1), kind="stable")]


def chunks(n, first=8):
    """Slices of doubling size over range(n): the region grows outwards, and the state is
    refined by the nearer matches before the farther ones are tested."""
    start, size = 0, first
    while start < n:
        yield slice(start, start + size)
        start, size = start + size, 2 * size
