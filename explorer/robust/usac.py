"""A USAC-class robust loop (Raguram, Chum, Pollefeys, Matas and Frahm, "USAC: a universal
framework for random sample consensus", TPAMI 2013), generic over a kernel (F or H).

Each batch of minimal samples is drawn by integer sampling with rejection, solved at once,
filtered by the kernel's sample check (the oriented epipolar constraint for F), scored
first on a random subset of the matches (preemption: only models that may beat the best
are scored on all of them), then in full. A model better than every earlier one goes
through the kernel's degeneracy test (DEGENSAC for F: a degenerate model is replaced by
the plane-and-parallax recovery or dropped), then local optimisation (an inner RANSAC on
non-minimal samples of its inliers, then iteratively reweighted least squares), whose
result is kept only when its score on all matches is better (re-verified). The loop stops
when the probability of having missed a better all-inlier sample falls below
1 - confidence, counted on the unique matches, after at least ``min_iter`` samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from explorer import _validate as v
from explorer.progress import Control
from explorer.robust.sampling import distinct_subsets, trials_needed
from explorer.robust.scores import make_score

LO_ROUNDS = 3
#: Minimal models of least cost kept for the closing local optimisations (:func:`_closing`):
#: as many as every batch scores on all matches at least (``PRUNE_PROBES``).
CLOSING_POOL = 8


class UsacKernel(Protocol):
    """What the loop needs from a model family on N (unique) matches.

    Models live in the kernel's frame (e.g. Hartley-normalized); residuals are in pixels.

    Attributes
    ----------
    sample_size : int
        Matches per minimal sample (k).
    min_fit : int
        Fewest matches of a non-minimal fit.
    n : int
        Number of matches N.

    Notes
    -----
    The methods:

    * ``fit_minimal(idx (B, k)) -> (models (B, m, ...), valid (B, m))``;
    * ``check_sample(models (B, m, ...), idx (B, k)) -> (B, m) bool``: the models the
      sample allows;
    * ``residuals_sq(models (K, ...), subset=None) -> (K, N) or (K, len(subset))``:
      squared residuals in pixels;
    * ``fit_weighted(idx (S, s), w (S, s) | None) -> models (S, ...)``: least-squares fits;
    * ``irls_weights(model, r2 (N,), score) -> (N,)``: the weights of a reweighted fit;
    * ``degeneracy(model, sample (k,), rng, score)``: None (not degenerate) or the
      candidate models (K, ...) that replace it (K = 0: dropped).

    Optional flags: ``slice_subsets`` (``residuals_sq`` takes a slice as its subset) and
    ``block_values`` (a model's residuals do not depend on the models scored with it).
    """

    sample_size: int
    min_fit: int
    n: int


@dataclass(frozen=True)
class UsacOptions:
    """Settings of :func:`usac_loop`, validated when made (ValueError naming the field).

    Parameters
    ----------
    lo_threshold : float
        Pixels: the matches within it are the inliers that local optimisation refits.
    confidence : float
        Probability of having drawn one all-inlier sample when the loop stops.
    min_iter, max_iter : int
        Bounds on the number of minimal samples.
    batch : int
        Minimal samples solved at once.
    preemption : int
        Matches in the random subset that screens each batch (0: off).
    local_optimization : bool
        Run local optimisation on every new best model.
    lo_inner, lo_sample : int
        Inner samples per local optimisation, and their size.
    irls : int
        Reweighted refits per round of local optimisation.
    irls_tol : float
        A reweighted fit that moves the model by at most this much (relative, see
        :func:`_converged`) with the same matches of positive weight ends the round's
        reweighting: the next would move it by far less (0: only exact fixed points).
    degeneracy : bool
        Call the kernel's degeneracy test on every new best minimal model.
    closing : int
        Least-cost minimal models kept for the closing local optimisations (0: none).
    """

    lo_threshold: float
    confidence: float = 0.999
    min_iter: int = 50
    max_iter: int = 10000
    batch: int = 128
    preemption: int = 100
    local_optimization: bool = True
    lo_inner: int = 10
    lo_sample: int = 14
    irls: int = 4
    irls_tol: float = 0.0
    degeneracy: bool = True
    closing: int = 0

    def __post_init__(self):
        v.positive(self.lo_threshold, "lo_threshold")
        v.probability(self.confidence, "confidence")
        v.count(self.max_iter, "max_iter", cap=v.MAX_SAMPLES, what="samples")
        for name in ("min_iter", "preemption", "irls", "closing"):
            v.positive(getattr(self, name), name, allow_zero=True, integer=True)
        for name in ("batch", "lo_inner", "lo_sample"):
            v.positive(getattr(self, name), name, integer=True)
        v.positive(self.irls_tol, "irls_tol", allow_zero=True)
        if self.min_iter > self.max_iter:
            raise ValueError(f"min_iter must be at most max_iter ({self.max_iter}), got {self.min_iter}")
        for name in ("local_optimization", "degeneracy"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")


@dataclass
class UsacOutcome:
    """The outcome of :func:`usac_loop`.

    Attributes
    ----------
    model : ndarray or None
        The best model, in the kernel's frame (None when no sample gave a usable one).
    cost : float
        Its cost: the sum of the score's losses over the N matches.
    iterations : int
        Minimal samples drawn.
    info : dict
        Counters: ``degenerate`` (models the degeneracy test replaced or dropped) and
        ``local_optimizations``.
    """

    model: np.ndarray
    cost: float
    iterations: int
    info: dict = field(default_factory=dict)


#: Models scored at once: their (models x matches) residual arrays stay in the cache (a
#: batch of 300 F on 500 matches scores 2.5 times faster in blocks of 64, the same values).
BLOCK = 64


def _blocks(k: int, size: int = BLOCK):
    """[(start, stop)]: ``k`` models in ceil(k / size) near-equal blocks (each of at least
    size / 2 models when there are several: a kernel may score one or two models in
    another precision than three or more)."""
    nb = max(1, -(-k // size))
    return [(k * i // nb, k * (i + 1) // nb) for i in range(nb)]


def _block_size(kernel, subset) -> int:
    """Models a block scores at once: :data:`BLOCK`, or as many as make the block's
    (models x matches) array that of BLOCK models on all matches when the kernel's
    ``block_values`` says that its residuals of a model do not depend on the models scored
    with it (the F kernel: a screening subset of 100 matches is scored in one block, not
    in five, the same values)."""
    if subset is None or not getattr(kernel, "block_values", False):
        return BLOCK
    m = len(range(kernel.n)[subset]) if isinstance(subset, slice) else len(subset)
    return max(BLOCK, BLOCK * kernel.n // max(m, 1))


def losses(kernel, score, models, subset=None, *, summed: bool = False) -> np.ndarray:
    """Per-match losses of models, computed in blocks of models (:func:`_block_size`).

    Parameters
    ----------
    kernel : UsacKernel
        The model family and its N matches.
    score : MsacScore or MagsacScore
        Maps squared residuals (pixels^2) to losses in [0, 1].
    models : ndarray, shape (K, ...)
        Models in the kernel's frame.
    subset : index array or slice, optional
        The n matches to score (default: all N).
    summed : bool
        Return each model's sum of losses instead.

    Returns
    -------
    ndarray, shape (K, n) or (K,)
        ``score.loss(kernel.residuals_sq(models, subset))``, or its row sums.
    """
    parts = []
    for a, b in _blocks(len(models), _block_size(kernel, subset)):
        loss = score.loss(kernel.residuals_sq(models[a:b], subset))
        parts.append(loss.sum(axis=1) if summed else loss)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def model_costs(kernel, score, models, subset=None) -> np.ndarray:
    """(K,) costs of models: the sums of their losses (:func:`losses`, its parameters, ``summed``)."""
    return losses(kernel, score, models, subset, summed=True)


#: Pruning of a batch: the best-on-half models whose full cost sets the bound, and the
#: slack of the bound (float32 sums of N non-negative losses are exact to ~1e-6).
PRUNE_PROBES, PRUNE_SLACK = 8, 1e-4
#: Fewest matches in each half for the pruning.
PRUNE_MIN = 100


def _best_of(kernel, score, cand, bound: float, halves):
    """(j, cost): the model of ``cand`` of least cost on all matches (the first on ties, the
    same cost to the bit as :func:`model_costs`), or None when none costs less than ``bound``
    (from :func:`_scored`)."""
    probes, full = _scored(kernel, score, cand, bound, halves)
    j = int(np.argmin(full))
    return (int(probes[j]), float(full[j])) if full[j] < bound else None


def _scored(kernel, score, cand, bound: float, halves):
    """(indices (K,), costs (K,)): the models of ``cand`` whose cost on all matches was
    computed, in increasing index order; they include every model that costs less than
    ``bound`` and the one of least cost.

    Exact pruning: a cost is a sum of non-negative losses, so a model whose cost on the
    first half of the matches already exceeds the bound cannot win. Without a bound (the
    first batch), the full costs of the :data:`PRUNE_PROBES` best models on that half set
    it. The survivors' losses on the two halves, side by side, are their losses on all
    matches (the same float32 residuals, computed for at least 3 models at once as the full
    scoring does). No random numbers are drawn."""
    if len(cand) <= PRUNE_PROBES or halves is None:
        return np.arange(len(cand)), model_costs(kernel, score, cand)
    first, second = halves
    loss_a = losses(kernel, score, cand, first)
    part = loss_a.sum(axis=1)
    probes = np.sort(np.argpartition(part, PRUNE_PROBES - 1)[:PRUNE_PROBES])
    full = np.concatenate([loss_a[probes], score.loss(kernel.residuals_sq(cand[probes], second))], axis=1).sum(axis=1)
    limit = min(bound, float(full.min())) * (1.0 + PRUNE_SLACK)
    within = part <= limit
    within[probes] = False
    rest = np.flatnonzero(within)  # np.setdiff1d's sorted indices, without its sorts
    if len(rest):
        extra = np.concatenate(
            [loss_a[rest], losses(kernel, score, cand[_at_least_3(rest, probes)], second)[: len(rest)]],
            axis=1,
        )
        probes, full = np.r_[probes, rest], np.r_[full, extra.sum(axis=1)]
    order = np.argsort(probes, kind="stable")
    return probes[order], full[order]


def _halves(kernel):
    """The two halves of the matches that :func:`_scored` prunes on (None with fewer than
    ``2 PRUNE_MIN``): slices for a kernel whose ``slice_subsets`` is true (views: no gathered
    copies of its points for every block of models, the same residuals), else index arrays."""
    if kernel.n < 2 * PRUNE_MIN:
        return None
    h = kernel.n // 2
    if getattr(kernel, "slice_subsets", False):
        return slice(0, h), slice(h, kernel.n)
    return np.arange(h), np.arange(h, kernel.n)


def _at_least_3(rest, probes):
    """``rest`` padded with probes to 3 indices (the kernel scores one or two models in float64)."""
    return np.r_[rest, probes[: max(0, 3 - len(rest))]]


def _lo_round(kernel, score, model, cost, options: UsacOptions, rng, memo: dict):
    """(model, cost) after one round: the inner RANSAC, then ``irls`` reweighted fits, cut
    short at a fixed point (weights equal to the previous ones give the same fit again) or,
    with ``irls_tol``, at a numerical one (:func:`_converged`).
    ``memo`` holds the reweighted steps of the earlier rounds of the same local optimisation
    (:func:`_irls_step`): a round whose reweighting starts from one of their models repeats
    them, and takes them from there."""
    best, best_cost = model, cost
    r2 = kernel.residuals_sq(model[None])[0]
    inl = np.flatnonzero(r2 <= options.lo_threshold**2)
    if inl.size < kernel.min_fit:
        return best, best_cost
    if inl.size > options.lo_sample:
        cands = kernel.fit_weighted(inl[distinct_subsets(rng, inl.size, options.lo_sample, options.lo_inner)], None)
        c = model_costs(kernel, score, cands)
        j = int(np.argmin(c))
        if c[j] < best_cost:
            best, best_cost = cands[j], float(c[j])
            r2 = kernel.residuals_sq(best[None])[0]
    current, previous = best, None
    weigh = make_score(score.name, float(options.lo_threshold))
    for _ in range(options.irls):
        step = memo.get(current.tobytes())
        if step is None:
            step = memo[current.tobytes()] = [kernel.irls_weights(current, r2, weigh), None]
        w = step[0]
        if previous is not None and np.array_equal(w, previous):
            break
        if step[1] is None:
            step[1] = _irls_step(kernel, score, w)
        if step[1] is False:
            break
        start = current
        (current, r2, c), previous = step[1], w
        if c < best_cost:
            best, best_cost = current, c
        if options.irls_tol and _converged(start, current, r2, w, options):
            break
    return best, best_cost


def _converged(start, model, r2, w, options: UsacOptions) -> bool:
    """Whether a reweighted fit from ``start`` to ``model`` reached a numerical fixed point:
    the model moved by at most ``irls_tol`` of its norm (up to sign: models are defined up to
    scale) and the matches within the LO threshold are those the fit weighted."""
    a, b = start.ravel(), model.ravel()
    d, e = a - b, a + b  # norms as np.linalg.norm takes them (sqrt of the dot), without its overhead
    move = math.sqrt(min(d @ d, e @ e))
    if move > options.irls_tol * math.sqrt(b @ b):
        return False
    return bool(np.array_equal(r2 <= options.lo_threshold**2, w > 0))


def _irls_step(kernel, score, w):
    """(model, its squared residuals, its cost) of the fit weighted by ``w`` (N,), or False
    with fewer than ``kernel.min_fit`` matches of positive weight."""
    keep = np.flatnonzero(w > 0)
    if keep.size < kernel.min_fit:
        return False
    model = kernel.fit_weighted(keep[None], w[keep][None])[0]
    r2 = kernel.residuals_sq(model[None])[0]
    return model, r2, float(score.loss(r2).sum())


def local_optimization(kernel, score, model, cost, options: UsacOptions, rng):
    """(model, cost) after local optimisation (Lebeda, Matas and Chum, "Fixing the locally
    optimized RANSAC", BMVC 2012): an inner RANSAC of ``lo_inner`` least-squares fits to
    random ``lo_sample``-subsets of the LO inliers, then ``irls`` reweighted fits from the
    best, weighted by the score at the LO threshold; every candidate is kept only when its
    cost on all matches is lower (re-verified), and rounds repeat while they improve (at
    most :data:`LO_ROUNDS`: a rough model from a sample with an outlier grows into the
    consensus in two or three). LO+'s weighting threshold shrinking from 3x was measured
    and left out: on the development data it was worse (docs/estimators.md). Stopping the
    IRLS when its cost stops falling, or the rounds when it converged, was measured worse
    too (a failure on the development pairs): only exact fixed points are cut short.

    Parameters
    ----------
    kernel : UsacKernel
        The model family and its N matches.
    score : MsacScore or MagsacScore
        The score of the costs.
    model : ndarray
        The model to improve, in the kernel's frame.
    cost : float
        Its cost on the N matches.
    options : UsacOptions
        ``lo_threshold``, ``lo_inner``, ``lo_sample`` and ``irls``.
    rng : numpy.random.Generator
        Draws the inner samples.

    Returns
    -------
    model : ndarray
        The best model found (the input when nothing lowered the cost).
    cost : float
        Its cost on the N matches.
    """
    memo = {}  # model bytes -> [its IRLS weights, the fit they give] (at most LO_ROUNDS * irls)
    for _ in range(LO_ROUNDS):
        new, new_cost = _lo_round(kernel, score, model, cost, options, rng, memo)
        if not new_cost < cost:
            break
        model, cost = new, new_cost
    return model, cost


def _screen(kernel, score, cand, which, best_cost, options, rng):
    """Models of a batch that may beat ``best_cost``, by their cost on a random subset
    (kept unless 3 standard deviations of a subset's cost above the best). The first batch
    (no best yet) is scored in full: screening it against its own best on the subset was
    measured worse on the short-baseline scenes and the development pairs."""
    n, m = kernel.n, options.preemption
    if not len(cand) or not m or n <= 2 * m or not np.isfinite(best_cost):
        return cand, which
    sub = rng.choice(n, m, replace=False)
    keep = model_costs(kernel, score, cand, sub) * (n / m) <= best_cost + 3.0 * math.sqrt(0.25 * m) * (n / m)
    return cand[keep], tuple(w[keep] for w in which)


def _new_best(kernel, score, model, cost, sample, options, rng, counters):
    """The candidate that a new best minimal model becomes (degeneracy, then LO), or None."""
    if options.degeneracy:
        repl = kernel.degeneracy(model, sample, rng, score)
        if repl is not None:
            counters["degenerate"] += 1
            if not len(repl):
                return None
            c = model_costs(kernel, score, repl)
            j = int(np.argmin(c))
            model, cost = repl[j], float(c[j])
    if options.local_optimization:
        model, cost = local_optimization(kernel, score, model, cost, options, rng)
        counters["local_optimizations"] += 1
    return model, cost


class _Pool:
    """The ``size`` minimal models of least cost on all matches seen so far (only those whose
    full cost a batch computed: :func:`_scored`), with their samples; ``tried`` marks the
    ones that already went through :func:`_new_best` in the loop."""

    def __init__(self, size: int):
        self.size, self.items = size, []  # [cost, model, sample, tried], in increasing cost

    def add(self, costs, models, samples) -> None:
        if not self.size:
            return
        worst = self.items[-1][0] if len(self.items) == self.size else np.inf
        for i in np.flatnonzero(costs < worst):
            self.items.append([float(costs[i]), models[i], samples[i], False])
        self.items.sort(key=lambda item: item[0])
        del self.items[self.size :]

    def mark(self, cost: float, sample) -> None:
        """Mark the model of ``cost`` from ``sample`` tried."""
        for item in self.items:
            if item[0] == cost and np.array_equal(item[2], sample):
                item[3] = True


def _closing(kernel, score, pool, best, best_cost, options, rng, counters):
    """(model, cost): the best of ``best`` and of the untried models of ``pool``, each through
    :func:`_new_best` (degeneracy, then LO, re-verified).

    LO runs in the loop only on a minimal model that beats the best model, whose cost LO has
    already lowered; on few matches, where the cost of a minimal model says little, an
    all-inlier minimal model seldom does so (on a real pair of 29 matches and 15 inliers, 5 %
    of them beat a locally optimised wrong consensus of 14), and the stopping rule, which
    counts all-inlier samples, then ends a run that never gave LO one of them. LO from the
    run's least-cost minimal models gives them that chance. Only models within the loss of
    ``sample_size`` outliers of the best go through it: a minimal model fits its own sample
    exactly, so its cost can be lower than a locally optimised one's by up to that much on
    the sample alone, and a cost within it says nothing against the model; a wider gap does
    (on hundreds of matches the gap is tens to hundreds of outliers' loss, so there the
    closing costs nothing)."""
    margin = kernel.sample_size * float(score.loss(np.array([np.inf]))[0])  # k outliers' loss
    for cost, model, sample, tried in list(pool.items):
        if tried or not cost < best_cost + margin:
            continue
        got = _new_best(kernel, score, model, cost, sample, options, rng, counters)
        if got is not None and got[1] < best_cost:
            best, best_cost = got
    return best, best_cost


def usac_loop(kernel, score, options: UsacOptions, rng: np.random.Generator, control: Control | None = None):
    """Run the loop (module docstring), then :func:`_closing`.

    Parameters
    ----------
    kernel : UsacKernel
        The model family and its N matches.
    score : MsacScore or MagsacScore
        The score of the costs; its threshold ``t2`` (pixels^2) counts the inliers of the
        stopping rule.
    options : UsacOptions
        The loop's settings.
    rng : numpy.random.Generator
        Draws every sample.
    control : Control, optional
        Progress and cancellation.

    Returns
    -------
    UsacOutcome
        The best model, in the kernel's frame; None when no sample gave a usable one (its
        counters say whether they were all degenerate).
    """
    control = control or Control(total=options.max_iter)
    control.total = options.max_iter
    best, best_cost, done, needed = None, np.inf, 0, options.max_iter
    counters = {"degenerate": 0, "local_optimizations": 0}
    pool = _Pool(options.closing)
    halves = _halves(kernel)
    while done < needed:
        idx = distinct_subsets(rng, kernel.n, kernel.sample_size, min(options.batch, needed - done))
        done += len(idx)
        models, valid = kernel.fit_minimal(idx)
        valid &= kernel.check_sample(models, idx)
        which = np.nonzero(valid)
        cand, which = _screen(kernel, score, models[valid], which, best_cost, options, rng)
        probes, full = _scored(kernel, score, cand, best_cost, halves) if len(cand) else ((), np.array([np.inf]))
        pool.add(full, cand[probes], idx[which[0][probes]]) if len(cand) else None
        if full.min() < best_cost:
            c_j, j = float(full.min()), int(probes[int(np.argmin(full))])
            pool.mark(c_j, idx[which[0][j]])
            got = _new_best(kernel, score, cand[j], c_j, idx[which[0][j]], options, rng, counters)
            if got is not None and got[1] < best_cost:
                best, best_cost = got
                n_in = int(np.count_nonzero(kernel.residuals_sq(best[None])[0] <= score.t2))
                k = trials_needed(1.0 - n_in / kernel.n, options.confidence, kernel.sample_size, kernel.n)
                needed = min(options.max_iter, max(options.min_iter, k))
        control.total = needed
        control.step(min(done, needed))
    best, best_cost = _closing(kernel, score, pool, best, best_cost, options, rng, counters)
    return UsacOutcome(best, best_cost, done, counters)
