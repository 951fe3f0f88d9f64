"""Adaptive stopping of a round of hypotheses (issue 12, finding 5).

A round of the energy grouping (:func:`explorer.planar.growth_pool.group_energy`) draws
hypotheses among the n matches the current labelling leaves on no plane (the seed pool), each
from a random match of that pool and 3 of its 6 nearest neighbours in image 1
(:func:`explorer.planar.growth_seeds.seed_indices`). Instead of a fixed budget, a round stops
once a plane of m matches not yet found would have been seeded by now with probability
``confidence`` -- RANSAC's stopping rule (Fischler & Bolles 1981; Hartley & Zisserman eq. 4.18)
with the probability of a clean sample computed for the local sampler instead of for 4
independent draws.

A seed lies inside a set S of the pool when its first match i is in S (probability 1/n each)
and the 3 neighbours drawn from i's 6 nearest are in S too: with k_i of those 6 in S, C(k_i, 3)
/ C(6, 3). So one hypothesis is seeded inside S with probability

    p(S) = (1 / n) sum_{i in S} C(k_i, 3) / C(6, 3) = (|S| / n) pi(S),

exact for the sampler; pi(S), the mean of C(k_i, 3) / C(6, 3) over S, is the set's local purity
(1 for a compact plane away from its borders, about (|S| / n)^3 for one scattered at random:
then p(S) is about (|S| / n)^4, 4 independent draws). An unseen plane cannot be measured, so a
round measures the purity of the supports it has grown (the verified matches of each proposal
that lie in the pool, pooled over the round's proposals, weighted by size; the previous round's
when the round has none yet) and takes it for the unseen plane: p(m) = (m / n) pi. After T
hypotheses such a plane has been missed with probability (1 - p(m))^T, and the round stops at
the first T with (1 - p(m))^T < 1 - confidence,

    T = ceil(log(1 - confidence) / log(1 - p(m))),

or at the cap ``hypotheses``. m is the smallest plane the energy keeps, its label cost in
matches (``grow_planes``'s support: a plane of fewer matches cannot pay for itself). A round over
a large pool runs to the cap (m / n small: many seeds are needed to find a small plane among
many matches), and so does one whose supports are scattered (a hard scene); a round over a
small pool of coherent leftovers stops after a few (an easy scene, once its planes are found).
The rounds themselves stop when two in a row lower the energy no further (as before).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import comb

from explorer.planar.growth_seeds import SEED_SIZE, SPREAD

STOP_CONFIDENCE = 0.99  # the probability that a round has seeded a plane as large as its best


class SeedingOdds:
    """The probability :math:`p(S)` that one hypothesis of a round is seeded inside a set S.

    Parameters: pos (n, 2) the positions in image 1 of the seed pool's point matches, ``index``
    (n,) their indices in the store (the index space of the supports), ``size`` the store's
    number of matches."""

    def __init__(self, pos, index, size: int):
        n = len(pos)
        self.n, self.spread = n, min(SPREAD, n - 1)
        self.local = np.full(size, -1)
        self.local[index] = np.arange(n)
        self.nn = np.zeros((n, 0), int)
        if self.spread >= SEED_SIZE - 1:
            self.nn = cKDTree(pos).query(pos, k=self.spread + 1)[1][:, 1:]

    def _ways(self, support) -> np.ndarray:
        """C(k_i, 3) / C(6, 3) (|S in pool|,) for the members i of S in the pool."""
        loc = self.local[np.asarray(support, int)]
        inside = np.zeros(self.n, bool)
        inside[loc[loc >= 0]] = True
        if self.nn.shape[1] == 0:
            return np.zeros(int(inside.sum()))
        k = inside[self.nn].sum(axis=1)
        return comb(k[inside], SEED_SIZE - 1) / comb(self.spread, SEED_SIZE - 1)

    def probability(self, support) -> float:
        """p(S) (module docstring) for ``support`` (store indices; those outside the pool
        cannot be seeded and do not count)."""
        return float(self._ways(support).sum() / self.n)

    def purity(self, support) -> tuple:
        """(sum of C(k_i, 3) / C(6, 3) over S's members in the pool, their number): pi(S) is
        their ratio, and sums of both pool several supports."""
        ways = self._ways(support)
        return float(ways.sum()), len(ways)


def trials_needed(p: float, confidence: float | None = None) -> float:
    """T(p): hypotheses after which a set seeded with probability p (per hypothesis) has been
    missed with probability below 1 - ``confidence`` (``STOP_CONFIDENCE`` when None; 1: never,
    the fixed budget); inf for p = 0, 1 for p = 1."""
    confidence = STOP_CONFIDENCE if confidence is None else confidence
    if p <= 0.0 or confidence >= 1.0:
        return float("inf")
    if p >= 1.0:
        return 1.0
    return float(np.ceil(np.log1p(-confidence) / np.log1p(-p)))
