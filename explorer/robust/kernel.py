"""What the generic robust loops need from a model (F here; H in the planar engine)."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Kernel(Protocol):
    """A model family fitted to N matches.

    sample_size : minimal number of matches per subsample.
    n_params : degrees of freedom (for the small-sample factor of eq. 29).
    n : number of matches.
    fit_minimal(idx (B, k)) -> (models (B, m, ...), valid (B, m)) : all models of each
        subsample (m = most models a minimal sample can give, 3 for F's 7-point).
    residuals_sq(models (M, ...)) -> (M, N) : squared residuals in pixels^2.
    fit(mask (N,) bool) -> model | None : a least-squares fit to the masked matches.
    """

    sample_size: int
    n_params: int
    n: int

    def fit_minimal(self, idx: np.ndarray):
        """All models (B, m, ...) of the subsamples ``idx`` (B, k) and their validity (B, m)."""

    def residuals_sq(self, models: np.ndarray) -> np.ndarray:
        """(M, N) squared residuals, pixels^2, of ``models`` (M, ...) on the N matches."""

    def fit(self, mask: np.ndarray):
        """A least-squares model fitted to the matches where ``mask`` (N,) is True, or None."""


#: Most residuals (models x matches) a robust loop holds at once, so that its memory stays
#: linear in the number of matches N: batches of subsamples shrink when N is large.
MAX_RESIDUALS = 2**22


def batch_size(default: int, n: int, models_per_sample: int = 3) -> int:
    """The subsamples per batch: ``default``, fewer when n matches would hold more than
    :data:`MAX_RESIDUALS` residuals (at least 1)."""
    return int(max(1, min(default, MAX_RESIDUALS // max(1, n * models_per_sample))))


def best_of_batch(kernel, sampler, rng, size: int, cost):
    """Draw ``size`` subsamples, fit every minimal model, and return (cost, model) of the
    model of least ``cost(residuals_sq (M, N)) -> (M,)``; (inf, None) when none is valid."""
    models, valid = kernel.fit_minimal(sampler.sample(rng, size))
    cand = models[valid]
    if not cand.shape[0]:
        return np.inf, None
    c = cost(kernel.residuals_sq(cand))
    j = int(np.argmin(c))
    return float(c[j]), cand[j]
