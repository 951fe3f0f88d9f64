"""Least median of squares (review 3.7.2), generic over a :class:`Kernel`.

Steps 1-4 of the review: m subsamples of p matches, every model of each, the median of
the squared residuals over all matches, the model of least median kept. Then the robust
standard deviation sigma = 1.4826 [1 + 5/(n - p)] sqrt(M_J) and the weights
w_i = 1 if r_i^2 <= (2.5 sigma)^2 else 0 select the inliers for step 5 (refinement, done
by the caller). Subsamples are processed in vectorized batches.

Two guards beyond the review, both documented in docs/estimators.md:

* ``adaptive=(confidence, cap)``: the count m of eq. 30 assumes an outlier fraction; after
  each batch that improves the median, the fraction is re-estimated from the best model
  (the matches beyond 2.5 sigma) and m raised to what eq. 30 asks for it (at most ``cap``),
  so that 50 % of outliers does not leave the default 163 subsamples short.
* :func:`scale_problem`: a least median that is an outlier's residual (more than half of
  the matches are outliers: LMedS's breakdown point) shows as a robust sigma of a sizeable
  share of the image; such an answer is a failure with the reason, never a silent one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.progress import Control
from explorer.robust.kernel import batch_size
from explorer.robust.sampling import trials_needed
from explorer.robust.scored_samples import ScoredSamples

#: A robust sigma above this share of the images' extent (and above SCALE_FLOOR px) means
#: the least median is an outlier's residual.
SCALE_SHARE = 0.02
SCALE_FLOOR = 3.0


@dataclass
class RobustOutcome:
    """What a robust loop found: ``model`` (the kernel's frame, e.g. a normalized F (3, 3)),
    ``inliers`` (N,) bool, ``iterations`` (subsamples drawn) and loop-specific ``info``."""

    model: np.ndarray
    inliers: np.ndarray
    iterations: int
    info: dict = field(default_factory=dict)


def _sigma(kernel, median_sq):
    n, p = kernel.n, kernel.n_params
    return 1.4826 * (1.0 + 5.0 / max(n - p, 1)) * np.sqrt(median_sq)


def order_statistic(r2: np.ndarray, h: int, bound: float = np.inf) -> np.ndarray:
    """(M,) order statistic h of each row of r2 (M, N); +inf, without that row's partition,
    for the rows with at most h entries below ``bound`` (their statistic is at least
    ``bound``: the least median so far cannot be beaten by them). One comparison pass
    instead of a selection for every model that cannot win."""
    if not np.isfinite(bound):
        return np.partition(r2, h, axis=1)[:, h]
    out = np.full(len(r2), np.inf, r2.dtype)
    win = np.count_nonzero(r2 < bound, axis=1) > h
    if win.any():
        out[win] = np.partition(r2[win], h, axis=1)[:, h]
    return out


class _MedianCost:
    """``cost(models) -> (M,)``: the median order statistic (the upper one for even n) of
    each model's squared residuals (the kernel's own ``median_sq`` when it has one), +inf
    for the models that cannot beat ``bound`` (the loop's least median when the models are
    scored: a model set to inf there would not have become the best either)."""

    def __init__(self, kernel):
        self.kernel, self.h, self.bound = kernel, kernel.n // 2, np.inf
        self.fast = getattr(kernel, "median_sq", None)

    def __call__(self, models):
        if self.fast is not None:
            return self.fast(models, self.h, self.bound)
        return order_statistic(self.kernel.residuals_sq(models), self.h, self.bound)


def lmeds(kernel, sampler, *, n_samples: int, rng, control: Control | None = None, batch: int = 128, adaptive=None):
    """Least median of squares over a kernel (review 3.7.2, steps 1-4).

    Parameters
    ----------
    kernel : Kernel
        The model family fitted to the N matches (:class:`~explorer.robust.kernel.Kernel`).
    sampler : object
        Draws the subsamples, ``sample(rng, size) -> (size, k)`` match indices.
    n_samples : int
        Subsamples drawn (the m of eq. 30), or the start of the adaptive count.
    rng : numpy.random.Generator
        The source of the subsamples.
    control : Control, optional
        Progress and cancellation (:mod:`explorer.progress`).
    batch : int
        Subsamples scored together.
    adaptive : tuple, optional
        None (exactly ``n_samples``) or (confidence, cap) (module docstring).

    Returns
    -------
    RobustOutcome or None
        The model of least median in the kernel's frame, its inliers (N,) bool (squared
        residual <= (2.5 sigma)^2), the number of subsamples drawn and ``info``
        (``median_sq`` in pixels^2, ``sigma`` in pixels); None when no subsample gave a model.
    """
    control = control or Control(total=n_samples)
    control.total = n_samples
    best_med, best_model, best_r2 = np.inf, None, None
    done = 0
    cost = _MedianCost(kernel)
    samples = ScoredSamples(kernel, sampler, rng, cost)
    while done < n_samples:
        b = min(batch_size(batch, kernel.n), n_samples - done)
        med, model = samples.take(b, n_samples - done)
        done += b
        if med < best_med:
            best_med, best_model, best_r2 = med, model, None
            cost.bound = best_med
            if adaptive is not None:
                limit = (2.5 * _sigma(kernel, best_med)) ** 2
                best_r2 = kernel.residuals_sq(best_model[None])[0]  # the best's: its inliers at the end
                ratio = np.count_nonzero(best_r2 <= limit) / kernel.n
                need = trials_needed(1.0 - ratio, adaptive[0], kernel.sample_size)
                n_samples = max(n_samples, min(adaptive[1], need))
                control.total = n_samples
        control.step(done)
    if best_model is None:
        return None
    sigma = _sigma(kernel, best_med)
    r2 = kernel.residuals_sq(best_model[None])[0] if best_r2 is None else best_r2
    inliers = r2 <= (2.5 * sigma) ** 2
    return RobustOutcome(best_model, inliers, done, {"median_sq": best_med, "sigma": float(sigma)})


def scale_problem(sigma: float, points: np.ndarray) -> str | None:
    """Why a robust ``sigma`` (pixels) of LMedS cannot be the noise of the inliers of
    (N, 2) ``points`` (one image's), or None: more than :data:`SCALE_SHARE` of the extent
    of the points and more than :data:`SCALE_FLOOR` px."""
    extent = float(np.sqrt(2.0) * np.mean(np.linalg.norm(points - points.mean(axis=0), axis=1))) if len(points) else 0.0
    if sigma > max(SCALE_FLOOR, SCALE_SHARE * extent):
        return (
            f"no consensus of half of the matches: LMedS's robust sigma is {sigma:.3g} px, "
            f"{100 * sigma / max(extent, 1e-300):.0f}% of the images' extent, so its least median is an "
            "outlier's residual (more than half of the matches are outliers, LMedS's breakdown point); "
            "use a RANSAC-type method (usac) instead"
        )
    return None
