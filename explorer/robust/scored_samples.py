"""Random subsamples fitted and scored in large blocks, handed to a robust loop in chunks.

The loops of LMedS and RANSAC look at their subsamples in chunks (128 and 32): after each
chunk that improves the best model, the number of subsamples still needed is updated (eq.
30). Fitting and scoring a chunk at a time pays numpy's per-call overhead on every chunk;
:class:`ScoredSamples` draws, fits and scores blocks of several chunks at once (the block
grows while the loop keeps asking) and replays them chunk by chunk, so the loop stops after
exactly the subsamples it would have looked at one chunk at a time. A block holds at most
:data:`explorer.robust.kernel.MAX_RESIDUALS` residuals; subsamples drawn beyond the stop
are discarded (at most one block).
"""

from __future__ import annotations

import numpy as np

from explorer.robust.kernel import batch_size

#: Models scored by one call of the cost: their residuals stay in the cache.
CHUNK = 64


class ScoredSamples:
    """``cost(models (M, ...)) -> (M,)`` of the minimal models of ``kernel``'s subsamples
    drawn by ``sampler`` with ``rng``; ``block``: most subsamples fitted at once."""

    def __init__(self, kernel, sampler, rng, cost, block: int = 256):
        self.kernel, self.sampler, self.rng, self.cost = kernel, sampler, rng, cost
        self.block = batch_size(block, kernel.n)
        self.next_block = 1
        self.costs = np.zeros(0)
        self.models = None
        self.owner = np.zeros(0, dtype=np.intp)  # subsample of each model, from the buffer's start
        self.have = 0  # subsamples in the buffer

    def _draw(self, size: int) -> None:
        models, valid = self.kernel.fit_minimal(self.sampler.sample(self.rng, size))
        owner = np.nonzero(valid)[0] + self.have
        cand = models[valid]
        costs = np.concatenate([np.zeros(0)] + [self.cost(cand[a : a + CHUNK]) for a in range(0, len(cand), CHUNK)])
        self.models = cand if self.models is None else np.concatenate([self.models, cand])
        self.costs = np.concatenate([self.costs, costs])
        self.owner = np.concatenate([self.owner, owner])
        self.have += size

    def take(self, k: int, remaining: int):
        """(cost, model) of the least cost among the next ``k`` subsamples ((inf, None) when
        none gave a model); ``remaining`` (>= k): how many the loop may still ask for."""
        if self.have < k:
            size = min(max(k - self.have, self.next_block), max(remaining - self.have, k - self.have))
            self._draw(min(size, max(self.block, k - self.have)))
            self.next_block = min(2 * max(self.next_block, size), self.block)
        cut = int(np.searchsorted(self.owner, k))
        best = (np.inf, None)
        if cut:
            j = int(np.argmin(self.costs[:cut]))
            best = (float(self.costs[j]), self.models[j])
        self.costs, self.models, self.owner = self.costs[cut:], self.models[cut:], self.owner[cut:] - k
        self.have -= k
        return best
