"""Batches of models scored in cache-sized blocks (issue 11, item 4): the same losses and
costs, bit for bit, as scoring the whole batch at once, for F (whose kernel scores one or
two models in float64, three or more in float32). No timings."""

from __future__ import annotations

import numpy as np
import pytest

from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust.sampling import distinct_subsets
from explorer.robust.scores import make_score
from explorer.robust.usac import BLOCK, _blocks, losses, model_costs
from explorer.synthetic.scenes import random_scene


@pytest.mark.parametrize("k", [0, 1, 2, 3, BLOCK - 1, BLOCK, BLOCK + 1, BLOCK + 2, 2 * BLOCK + 1, 5 * BLOCK + 3])
def test_blocks_cover_the_batch_in_order_and_none_is_small(k):
    b = _blocks(k)
    assert [a for a, _ in b] == [0] + [e for _, e in b[:-1]] and b[-1][1] == k
    sizes = [e - a for a, e in b]
    assert max(sizes) <= BLOCK
    if len(b) > 1:
        assert min(sizes) >= BLOCK // 2


@pytest.mark.parametrize("name", ["msac", "magsac"])
@pytest.mark.parametrize("count", [1, 2, 3, 40, BLOCK + 1, 3 * BLOCK + 2])
def test_blocked_scores_are_the_whole_batchs_bit_for_bit(name, count):
    rng = np.random.default_rng(count)
    s = random_scene(300, rng=rng, noise=0.5, outlier_fraction=0.4)
    k = UsacFundamentalKernel(s.x1, s.x2, 1.5)
    models, valid = k.fit_minimal(distinct_subsets(rng, k.n, 7, 4 * BLOCK))
    cand = models[valid][:count]
    assert len(cand) == count
    score = make_score(name, 1.5)
    sub = np.arange(100, 250)
    for subset in (None, sub):
        whole = score.loss(k.residuals_sq(cand, subset))
        got = losses(k, score, cand, subset)
        assert got.dtype == whole.dtype and np.array_equal(got, whole)
        assert np.array_equal(model_costs(k, score, cand, subset), whole.sum(axis=1))


def test_a_batchs_float32_residuals_are_each_models_own():
    rng = np.random.default_rng(5)
    s = random_scene(250, rng=rng, noise=0.5, outlier_fraction=0.4)
    k = UsacFundamentalKernel(s.x1, s.x2, 1.5)
    models, valid = k.fit_minimal(distinct_subsets(rng, k.n, 7, 40))
    cand = models[valid]
    batch = k.residuals_sq(cand)
    sub = k.residuals_sq(cand, np.arange(50, 200))
    assert batch.dtype == np.float32 and batch.shape == (len(cand), k.n)
    for j, F in enumerate(cand):  # each row is that model's (the float64 path of one model)
        one = k.residuals_sq(F[None])[0]
        np.testing.assert_allclose(batch[j], one, rtol=1e-3, atol=1e-4)
        np.testing.assert_array_equal(sub[j], batch[j, 50:200])
