"""Least median of squares (review 3.7.2), generic over a :class:`Kernel`.

Steps 1-4 of the review: m subsamples of p matches, every model of each, the median of
the squared residuals over all matches, the model of least median kept. Then the robust
standard deviation sigma = 1.4826 [1 + 5/(n - p)] sqrt(M_J) and the weights
w_i = 1 if r_i^2 <= (2.5 sigma)^2 else 0 select the inliers for step 5 (refinement, done
by the caller). Subsamples are processed in vectorized batches.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.progress import Control
from explorer.robust.kernel import batch_size, best_of_batch


@dataclass
class RobustOutcome:
    model: np.ndarray
    inliers: np.ndarray
    iterations: int
    info: dict = field(default_factory=dict)


def lmeds(kernel, sampler, *, n_samples: int, rng, control: Control | None = None, batch: int = 128):
    """Return a :class:`RobustOutcome` or None when no subsample gave a model."""
    control = control or Control(total=n_samples)
    control.total = n_samples
    best_med, best_model = np.inf, None
    done = 0
    h = kernel.n // 2  # the median order statistic (the upper one for even n)
    while done < n_samples:
        b = min(batch_size(batch, kernel.n), n_samples - done)
        med, model = best_of_batch(kernel, sampler, rng, b, lambda r2: np.partition(r2, h, axis=1)[:, h])
        done += b
        if med < best_med:
            best_med, best_model = med, model
        control.step(done)
    if best_model is None:
        return None
    n, p = kernel.n, kernel.n_params
    sigma = 1.4826 * (1.0 + 5.0 / max(n - p, 1)) * np.sqrt(best_med)
    r2 = kernel.residuals_sq(best_model[None])[0]
    inliers = r2 <= (2.5 * sigma) ** 2
    return RobustOutcome(best_model, inliers, done, {"median_sq": best_med, "sigma": float(sigma)})
