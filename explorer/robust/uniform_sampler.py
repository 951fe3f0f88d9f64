"""Uniform random subsamples drawn as integers (RANSAC without bucketing).

:func:`explorer.robust.sampling.distinct_subsets` draws k integers per subsample and redraws
the rows with a repeat: 0.4 microseconds a 7-subsample of 1,000 matches, against 14 for
random keys over all matches (:func:`~explorer.robust.sampling.uniform_subsets`, a top-k of
N Gumbel keys per subsample); both give every k-subset the same probability.
"""

from __future__ import annotations

import numpy as np

from explorer.robust.sampling import distinct_subsets


class UniformSampler:
    """Subsamples of ``k`` distinct matches out of ``n``, uniformly (the sampler interface
    of :class:`~explorer.robust.sampling.BucketSampler`: ``sample(rng, size) -> (size, k)``)."""

    bucketed = False

    def __init__(self, n: int, k: int):
        self.n, self.k = int(n), int(k)

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """(size, k) match indices, k distinct matches a row, uniformly."""
        return distinct_subsets(rng, self.n, self.k, size)
