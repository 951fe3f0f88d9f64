"""Random subsamples for LMedS and RANSAC, vectorized; with Zhang's bucketing (3.7.2)."""

from __future__ import annotations

import math

import numpy as np

from explorer._validate import MAX_SAMPLES


def trials_needed(outlier_fraction: float, confidence: float, sample_size: int, n: int | None = None) -> int:
    """m = log(1 - P) / log(1 - (1 - eps)^p) (review eq. 30), rounded up; >= 1, and
    2**31 - 1 when no sample can be all inliers.

    163 for eps = 0.4, P = 0.99, p = 7. With ``n`` matches the chance of an all-inlier
    sample is the exact one of drawing without replacement, prod_i (k - i) / (n - i) for
    k = (1 - eps) n inliers (eq. 30's power overstates it when n is small: 0.0099 against
    0.0041 for 15 inliers of 29).
    """
    if n is None:
        good = (1.0 - outlier_fraction) ** sample_size
    else:
        k = (1.0 - outlier_fraction) * n
        good = float(np.prod(np.maximum(k - np.arange(sample_size), 0.0) / (n - np.arange(sample_size))))
    if good >= 1.0:
        return 1
    if good <= 0.0:
        return 2**31 - 1
    return max(1, math.ceil(math.log(1.0 - confidence) / math.log1p(-good)))


def bounded_trials(outlier_fraction: float, confidence: float, sample_size: int) -> int:
    """:func:`trials_needed`, or ``ValueError`` naming ``outlier_fraction`` when it asks for
    more than :data:`explorer._validate.MAX_SAMPLES` subsamples (LMedS would run for hours:
    46 million for 90 % outliers and 7-point samples)."""
    m = trials_needed(outlier_fraction, confidence, sample_size)
    if m > MAX_SAMPLES:
        raise ValueError(
            f"outlier_fraction={outlier_fraction:g} with confidence={confidence:g} needs {m:,} subsamples of "
            f"{sample_size}, more than the cap of {MAX_SAMPLES:,}: lower them or give n_samples"
        )
    return m


#: Most random keys (subsets x candidates) drawn at once: memory linear in the candidates.
MAX_KEYS = 2**20


def weighted_subsets(rng: np.random.Generator, weights: np.ndarray, k: int, size: int) -> np.ndarray:
    """``size`` subsets of k distinct indices, each drawn sequentially without replacement
    with probability proportional to ``weights`` (Gumbel top-k). (size, k) int.

    The keys are drawn in chunks of subsets (at most :data:`MAX_KEYS` at once, the same
    random stream as one draw), so memory stays linear in ``weights.size``."""
    with np.errstate(divide="ignore"):
        logw = np.log(weights)
    chunk = max(1, MAX_KEYS // max(1, weights.size))
    out = np.empty((size, k), dtype=np.intp)
    for a in range(0, size, chunk):
        b = min(size, a + chunk)
        keys = logw[None, :] - np.log(-np.log(rng.random((b - a, weights.size))))
        out[a:b] = np.argpartition(-keys, k - 1, axis=1)[:, :k]
    return out


def uniform_subsets(rng: np.random.Generator, n: int, k: int, size: int) -> np.ndarray:
    """``size`` subsets of k distinct indices out of n, uniformly. (size, k) int."""
    return weighted_subsets(rng, np.ones(n), k, size)


class BucketSampler:
    """Zhang's regularly random selection (review 3.7.2, Figs. 2 and 3).

    The bounding box of the points of image 1 is divided into b x b buckets; empty buckets
    are dropped; a subsample takes k mutually different buckets, each with probability
    proportional to its number of matches, and one random match in each. Falls back to
    uniform sampling (``self.bucketed`` False) when fewer than k buckets are occupied.
    """

    def __init__(self, x1: np.ndarray, k: int, buckets: int = 8):
        lo, hi = x1.min(axis=0), x1.max(axis=0)
        span = np.where(hi - lo > 0, hi - lo, 1.0)
        cell = np.minimum(((x1 - lo) / span * buckets).astype(int), buckets - 1)
        ids = cell[:, 1] * buckets + cell[:, 0]
        self.order = np.argsort(ids, kind="stable")
        uniq, start, count = np.unique(ids[self.order], return_index=True, return_counts=True)
        self.start, self.count = start, count
        self.k, self.n = k, x1.shape[0]
        self.bucketed = uniq.size >= k

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """(size, k) match indices, k distinct matches a row (from k distinct buckets when
        ``bucketed``)."""
        if not self.bucketed:
            return uniform_subsets(rng, self.n, self.k, size)
        b = weighted_subsets(rng, self.count.astype(float), self.k, size)
        pick = self.start[b] + (rng.random(b.shape) * self.count[b]).astype(int)
        return self.order[pick]


def distinct_subsets(rng: np.random.Generator, n: int, k: int, size: int) -> np.ndarray:
    """(size, k) int: subsets of k distinct indices of range(n) (n >= k), drawn as integers
    and the rows with a repeat drawn again; rows still repeating after a few rounds (k near
    n) are drawn by random keys instead, so every row is a uniform k-subset."""
    out = rng.integers(0, n, (size, k))
    for _ in range(8):
        bad = _has_repeat(out)
        if not bad.any():
            return out
        out[bad] = rng.integers(0, n, (int(bad.sum()), k))
    bad = _has_repeat(out)
    if bad.any():
        out[bad] = np.argpartition(rng.random((int(bad.sum()), n)), k - 1, axis=1)[:, :k]
    return out


def _has_repeat(rows: np.ndarray) -> np.ndarray:
    """(size,) bool: the rows of ``rows`` (size, k) with a repeated entry, from each row
    sorted (k log k comparisons a row, against k^2 for all pairs: the same mask)."""
    s = np.sort(rows, axis=1)
    return (s[:, 1:] == s[:, :-1]).any(axis=1)
