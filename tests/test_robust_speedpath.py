"""The batched scoring of the review's robust loops (residual_forms, ScoredSamples, the
integer sampler) computes what the per-model formulas compute."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.epipolar import batch_squared_distances
from explorer.geometry.fundamental.kernel import FundamentalKernel
from explorer.geometry.fundamental.residual_forms import row_counts
from explorer.robust import sampling
from explorer.robust.scored_samples import ScoredSamples
from explorer.robust.uniform_sampler import UniformSampler
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def kernel():
    s = random_scene(300, rng=np.random.default_rng(3), noise=0.5, outlier_fraction=0.3)
    return FundamentalKernel(s.x1, s.x2, "sampson")


def _models(kernel, rng, size=40):
    models, valid = kernel.fit_minimal(UniformSampler(kernel.n, 7).sample(rng, size))
    return models[valid]


def test_forms_match_the_line_formulas(kernel):
    models = _models(kernel, np.random.default_rng(0))
    for kind, fast in (("sampson", kernel.forms.sampson_sq), ("symmetric", kernel.forms.symmetric_sq)):
        ref = batch_squared_distances(models, kernel.x1h, kernel.x2h, kind, scales=kernel.scales)
        got = fast(models)
        # distances in px to float32's rounding of terms of order 1 in the Hartley frame
        # (~1e-7 of the image's extent); the near-epipole ones (beyond 100 px) lose more
        # (the symmetric distance divides by n1 n2: near an epipole its float32 quadratic
        # forms lose more, which moves no median)
        small = ref < 1e4
        d, scale = np.abs(np.sqrt(got[small]) - np.sqrt(ref[small])), np.sqrt(ref[small])
        assert np.mean(d <= 1e-3 + 1e-3 * scale) > 0.999 and np.all(d <= 0.05 + 1e-3 * scale)


def test_counts_match_the_float64_counts(kernel):
    models = _models(kernel, np.random.default_rng(1))
    for t in (0.5, 1.0, 3.0):
        ref = np.count_nonzero(
            batch_squared_distances(models, kernel.x1h, kernel.x2h, "sampson", scales=kernel.scales) <= t * t, axis=1
        )
        got = kernel.forms.sampson_counts(models, t * t)
        assert np.abs(got - ref).max() <= 1 and np.mean(got == ref) > 0.9
        assert np.array_equal(kernel.ransac_costs(models, t * t, "ransac"), -got.astype(float))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 2200), st.integers(0, 2**32 - 1))
def test_row_counts_equals_count_nonzero(m, n, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.random((m, n)), rng.random((m, n))
    assert np.array_equal(row_counts(np.less_equal, a, b), np.count_nonzero(a <= b, axis=1))


def test_scored_samples_replays_chunks(kernel):
    """Chunks taken from a block are the chunks one would score one at a time: the same
    least cost among the same subsamples."""

    def cost(models):
        return kernel.ransac_costs(models, 1.0, "ransac")

    stream = ScoredSamples(kernel, UniformSampler(kernel.n, 7), np.random.default_rng(7), cost)
    sizes = (32, 32, 17, 32, 5)
    rng = np.random.default_rng(7)
    got = [stream.take(k, remaining=10_000) for k in sizes]
    # replay by hand: the same blocks drawn, scored per chunk
    blocks, sampler = [], UniformSampler(kernel.n, 7)
    have, nxt = 0, 1
    for k in sizes:
        if have < k:
            size = min(max(k - have, nxt), 10_000)
            blocks.append(sampler.sample(rng, size))
            nxt = min(2 * max(nxt, size), stream.block)
            have += size
        have -= k
    idx = np.concatenate(blocks)
    start = 0
    for k, (c, model) in zip(sizes, got):
        models, valid = kernel.fit_minimal(idx[start : start + k])
        costs = cost(models[valid])
        assert c == costs.min()
        assert np.array_equal(model, models[valid][np.argmin(costs)])
        start += k


def test_uniform_sampler_draws_distinct_uniform_subsets():
    idx = UniformSampler(10, 7).sample(np.random.default_rng(0), 4000)
    assert idx.shape == (4000, 7)
    assert all(len(set(row)) == 7 for row in idx)
    freq = np.bincount(idx.ravel(), minlength=10) / idx.size
    assert np.allclose(freq, 0.1, atol=0.01)


@pytest.mark.parametrize("variant", ["ransac", "msac", "lo"])
def test_ransac_inliers_are_the_returned_models(variant):
    from explorer.robust.ransac import ransac

    s = random_scene(400, rng=np.random.default_rng(8), noise=0.5, outlier_fraction=0.4)
    k = FundamentalKernel(s.x1, s.x2, "sampson")
    out = ransac(
        k,
        UniformSampler(k.n, 7),
        threshold=1.0,
        confidence=0.99,
        max_iter=500,
        rng=np.random.default_rng(1),
        variant=variant,
    )
    assert np.array_equal(out.inliers, k.residuals_sq(out.model[None])[0] <= 1.0)
    assert 0.35 * k.n < out.inliers.sum() <= 0.6 * k.n  # 60 % inliers, most within 1 px


@pytest.mark.parametrize("adaptive", [None, (0.99, 2000)])
def test_lmeds_inliers_are_the_returned_models_at_its_sigma(adaptive):
    from explorer.robust.lmeds import lmeds

    s = random_scene(400, rng=np.random.default_rng(9), noise=0.5, outlier_fraction=0.3)
    k = FundamentalKernel(s.x1, s.x2, "symmetric")
    out = lmeds(k, UniformSampler(k.n, 7), n_samples=163, rng=np.random.default_rng(2), adaptive=adaptive)
    r2 = k.residuals_sq(out.model[None])[0]
    assert np.array_equal(out.inliers, r2 <= (2.5 * out.info["sigma"]) ** 2)
    assert out.info["median_sq"] == float(np.partition(k.forms.symmetric_sq(out.model[None]), k.n // 2)[0, k.n // 2])


def _has_repeat_pairwise(rows):
    """The repeat test before the sort-based one: every pair of entries of a row compared."""
    k = rows.shape[1]
    return ((rows[:, :, None] == rows[:, None, :]) & ~np.eye(k, dtype=bool)).any(axis=(1, 2))


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 16), st.integers(1, 30), st.integers(0, 2**32 - 1))
def test_sorted_repeat_test_flags_the_rows_the_pairwise_test_flags(size, k, n, seed):
    rows = np.random.default_rng(seed).integers(0, n, (size, k))
    assert np.array_equal(sampling._has_repeat(rows), _has_repeat_pairwise(rows))


@pytest.mark.parametrize(("n", "k", "size"), [(1000, 7, 128), (60, 14, 10), (9, 7, 200), (300, 2, 256)])
def test_distinct_subsets_draw_what_the_pairwise_redraws_drew(n, k, size, monkeypatch):
    """The same random stream and rows as with the pairwise test (the subsets of every
    estimator stay those of the same seed)."""
    fast = [sampling.distinct_subsets(np.random.default_rng(s), n, k, size) for s in range(20)]
    monkeypatch.setattr(sampling, "_has_repeat", _has_repeat_pairwise)
    slow = [sampling.distinct_subsets(np.random.default_rng(s), n, k, size) for s in range(20)]
    assert all(np.array_equal(a, b) for a, b in zip(fast, slow))
    assert all(len(set(r)) == k for a in fast for r in a.tolist())


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 130), st.integers(0, 2**32 - 1))
def test_split_gradient_coefficients_are_each_images_own(m, seed):
    from explorer.geometry.fundamental.residual_forms import gradient_coefficients, split_gradient_coefficients

    rng = np.random.default_rng(seed)
    Fs, (w1, w2) = rng.normal(size=(m, 3, 3)), rng.uniform(0.01, 100.0, 2)
    c1, c2 = split_gradient_coefficients(Fs, w1, w2)
    np.testing.assert_allclose(c1, gradient_coefficients(Fs, w1, 0.0), rtol=1e-12, atol=1e-12 * w1)
    np.testing.assert_allclose(c2, gradient_coefficients(Fs, 0.0, w2), rtol=1e-12, atol=1e-12 * w2)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 30), st.integers(1, 300), st.integers(0, 2**32 - 1), st.floats(0.0, 1.5))
def test_bounded_order_statistic_is_the_partitions_where_it_can_win(m, n, seed, q):
    from explorer.robust.lmeds import order_statistic

    rng = np.random.default_rng(seed)
    r2 = rng.exponential(size=(m, n)).astype(np.float32)
    r2[rng.random((m, n)) < 0.05] = np.inf
    h, bound = n // 2, float(np.float32(q))
    ref = np.partition(r2, h, axis=1)[:, h]
    got = order_statistic(r2, h, bound)
    win = ref < bound
    assert np.array_equal(got[win], ref[win]) and np.all(got[~win] == np.inf)
    assert np.array_equal(order_statistic(r2, h), ref)


@pytest.mark.parametrize(("seed", "eps"), [(0, 0.3), (1, 0.45), (2, 0.5)])
def test_lmeds_with_the_bound_answers_as_without(seed, eps, monkeypatch):
    """Models that cannot beat the least median are not partitioned: the same answer (or
    the same failure) as partitioning every model."""
    import explorer
    from explorer.robust import lmeds

    s = random_scene(600, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=eps)
    fast = explorer.estimate_fundamental(s.x1, s.x2, "lmeds", rng=seed)
    monkeypatch.setattr(lmeds, "order_statistic", lambda r2, h, bound=np.inf: np.partition(r2, h, axis=1)[:, h])
    import explorer.geometry.fundamental.kernel as fk

    monkeypatch.setattr(fk, "order_statistic", lmeds.order_statistic)
    slow = explorer.estimate_fundamental(s.x1, s.x2, "lmeds", rng=seed)
    assert bool(fast) == bool(slow)
    if fast:
        assert np.array_equal(fast.F, slow.F) and np.array_equal(fast.inliers, slow.inliers)
        assert fast.info == slow.info and fast.iterations == slow.iterations
    else:
        assert fast.reason == slow.reason


@pytest.mark.parametrize("best", [0, 1, 40, 150, 250, 300])
def test_counts_told_the_best_are_exact_for_every_model_that_can_beat_it(kernel, best):
    models = _models(kernel, np.random.default_rng(2), 80)
    full = kernel.ransac_costs(models, 1.0, "ransac")
    got = kernel.ransac_costs(models, 1.0, "ransac", best)
    win = full < -best
    assert np.array_equal(got[win], full[win])
    assert np.all((got[~win] == full[~win]) | (got[~win] == -best)) and np.all(got[~win] >= -best)


@pytest.mark.parametrize(("method", "seed", "eps"), [("ransac", 0, 0.3), ("ransac", 1, 0.5), ("lo_ransac", 2, 0.4)])
def test_ransac_told_its_best_count_answers_as_without(method, seed, eps, monkeypatch):
    import explorer
    from explorer.robust.ransac import BatchCost

    s = random_scene(700, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=eps)
    fast = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)

    def never_told(self, name, value):  # the best count stays 0: every model counted in full
        object.__setattr__(self, name, 0 if name == "best" else value)

    monkeypatch.setattr(BatchCost, "__setattr__", never_told)
    slow = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    assert fast and slow and np.array_equal(fast.F, slow.F) and np.array_equal(fast.inliers, slow.inliers)
    assert fast.iterations == slow.iterations and fast.info == slow.info
