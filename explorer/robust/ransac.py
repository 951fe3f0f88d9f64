"""RANSAC (Fischler and Bolles 1981; review 3.9), MSAC and LO-RANSAC, generic over a
:class:`Kernel`.

* ``ransac``: the score is the number of matches with residual <= threshold.
* ``msac`` (Torr and Zisserman 2000): the cost sum_i min(r_i^2, t^2).
* ``lo`` (Chum, Matas and Kittler 2003): RANSAC scoring, and every new best model is
  locally optimized by iterated least squares on its inliers with a threshold shrinking
  from 3 t to t.
The number of subsamples adapts to the best inlier ratio seen (eq. 30) up to ``max_iter``.
"""

from __future__ import annotations

import numpy as np

from explorer.progress import Control
from explorer.robust.kernel import batch_size
from explorer.robust.lmeds import RobustOutcome
from explorer.robust.sampling import trials_needed
from explorer.robust.scored_samples import ScoredSamples

VARIANTS = ("ransac", "msac", "lo")
LO_STEPS = (3.0, 2.0, 1.5, 1.0)


def _cost(r2, t2, variant):
    if variant == "msac":
        return np.fmin(r2, t2).sum(axis=-1)
    return -np.count_nonzero(r2 <= t2, axis=-1).astype(float)


class BatchCost:
    """``cost(models) -> (M,)`` of ``variant`` for many models: the kernel's own batched
    scoring when it has one (``ransac_costs``, told the best inlier count so far,
    ``best``: models that cannot beat it may cost minus that count), else from its squared
    residuals."""

    def __init__(self, kernel, t2, variant):
        self.kernel, self.t2, self.variant, self.best = kernel, t2, variant, 0
        self.fast = getattr(kernel, "ransac_costs", None)

    def __call__(self, models):
        """(M,) costs of ``models`` (M, ...); lower is better."""
        if self.fast is None:
            return _cost(self.kernel.residuals_sq(models), self.t2, self.variant)
        if self.variant == "ransac":
            return self.fast(models, self.t2, self.variant, self.best)
        return self.fast(models, self.t2, self.variant)


def _local_optimization(kernel, model, t2, variant):
    best_model, best_cost = model, _cost(kernel.residuals_sq(model[None])[0], t2, variant)
    current = model
    for mult in LO_STEPS:
        mask = kernel.residuals_sq(current[None])[0] <= mult * mult * t2
        fitted = kernel.fit(mask)
        if fitted is None:
            break
        current = fitted
        cost = _cost(kernel.residuals_sq(current[None])[0], t2, variant)
        if cost < best_cost:
            best_model, best_cost = current, cost
    return best_model, best_cost


def ransac(
    kernel,
    sampler,
    *,
    threshold: float,
    confidence: float,
    max_iter: int,
    rng,
    variant: str = "ransac",
    control: Control | None = None,
    batch: int = 32,
):
    """RANSAC, MSAC or LO-RANSAC over a kernel, with the adaptive number of subsamples.

    Parameters
    ----------
    kernel : Kernel
        The model family fitted to the N matches (:class:`~explorer.robust.kernel.Kernel`,
        e.g. :class:`~explorer.geometry.fundamental.kernel.FundamentalKernel`).
    sampler : object
        Draws the subsamples: ``sample(rng, size) -> (size, k)`` match indices (e.g.
        :class:`~explorer.robust.uniform_sampler.UniformSampler`,
        :class:`~explorer.robust.sampling.BucketSampler`).
    threshold : float
        Inlier threshold t on the kernel's residual, pixels.
    confidence : float
        Probability in (0, 1) that one subsample was outlier-free, for the adaptive count
        (eq. 30).
    max_iter : int
        Most subsamples drawn.
    rng : numpy.random.Generator
        The source of the subsamples.
    variant : str
        ``"ransac"``, ``"msac"`` or ``"lo"`` (module docstring).
    control : Control, optional
        Progress and cancellation (:mod:`explorer.progress`).
    batch : int
        Subsamples scored together (fewer when N is large, see
        :func:`~explorer.robust.kernel.batch_size`).

    Returns
    -------
    RobustOutcome or None
        The best model in the kernel's frame, its inliers (N,) bool (residual <= threshold),
        the number of subsamples drawn and ``info`` (``local_optimizations``,
        ``threshold``); None when no subsample gave a model.

    Examples
    --------
    >>> import numpy as np, explorer
    >>> from explorer.geometry.fundamental.kernel import FundamentalKernel
    >>> from explorer.robust.ransac import ransac
    >>> from explorer.robust.uniform_sampler import UniformSampler
    >>> x1, x2 = explorer.load_pair("corridor").tentative()
    >>> kernel = FundamentalKernel(x1, x2, "sampson")  # models: normalized F (3, 3)
    >>> sampler = UniformSampler(kernel.n, kernel.sample_size)
    >>> out = ransac(kernel, sampler, threshold=1.0, confidence=0.99, max_iter=1000, rng=np.random.default_rng(0))
    >>> kernel.to_pixels(out.model).shape, out.inliers.shape, int(out.inliers.sum()) > 60
    ((3, 3), (93,), True)
    """
    t2 = threshold * threshold
    control = control or Control(total=max_iter)
    needed, done = max_iter, 0
    best_cost, best_model, lo_runs = np.inf, None, 0
    score_variant = "ransac" if variant == "lo" else variant
    cost_of = BatchCost(kernel, t2, score_variant)
    samples = ScoredSamples(kernel, sampler, rng, cost_of)
    while done < needed:
        b = min(batch_size(batch, kernel.n), needed - done)
        cost, model = samples.take(b, needed - done)
        done += b
        if cost < best_cost:
            best_cost, best_model = cost, model
            if variant == "lo":
                best_model, best_cost = _local_optimization(kernel, best_model, t2, score_variant)
                lo_runs += 1
            inliers = kernel.residuals_sq(best_model[None])[0] <= t2  # the best's: returned at the end
            n_in = np.count_nonzero(inliers)
            if score_variant == "ransac":  # a model needs more inliers than the best's count to win
                cost_of.best = int(round(-best_cost))
            needed = min(max_iter, max(done, trials_needed(1.0 - n_in / kernel.n, confidence, kernel.sample_size)))
        control.total = needed
        control.step(done)
    if best_model is None:
        return None
    return RobustOutcome(best_model, inliers, done, {"local_optimizations": lo_runs, "threshold": threshold})
