"""The usac loop's fast paths of issue 11, item 4 (round 7) against the plain ones: the
pruning's halves as slices and screening blocks sized by values (the F kernel's
``slice_subsets`` and ``block_values``) give the plain loop's outcome bit for bit; a subset's
gathered forms are those of the same indices, not of the last ones. No timings."""

from __future__ import annotations

import numpy as np
import pytest

from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust.sampling import distinct_subsets
from explorer.robust.scores import make_score
from explorer.robust.usac import BLOCK, UsacOptions, _block_size, losses, usac_loop
from explorer.synthetic.scenes import random_scene


class _PlainKernel(UsacFundamentalKernel):
    """The F kernel scored as a generic kernel: index-array halves, blocks of BLOCK models."""

    slice_subsets = False
    block_values = False


def _scene(seed, n, eps):
    sc = random_scene(n, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=eps)
    return sc.x1, sc.x2


@pytest.mark.parametrize(
    ("seed", "n", "eps", "score"), [(0, 1000, 0.5, "msac"), (1, 600, 0.5, "magsac"), (2, 400, 0.6, "msac")]
)
def test_loop_with_fast_subsets_is_the_plain_loop(seed, n, eps, score):
    x1, x2 = _scene(seed, n, eps)
    sc = make_score(score, 1.5)
    opts = UsacOptions(lo_threshold=1.5, closing=8)
    outs = [
        usac_loop(K(x1, x2, 1.5), sc, opts, np.random.default_rng(seed)) for K in (UsacFundamentalKernel, _PlainKernel)
    ]
    assert outs[0].iterations == outs[1].iterations > 128  # more than one batch: the screening ran
    assert outs[0].cost == outs[1].cost
    assert np.array_equal(outs[0].model, outs[1].model)
    assert outs[0].info == outs[1].info


def test_block_sizes():
    x1, x2 = _scene(0, 1000, 0.3)
    fast, plain = UsacFundamentalKernel(x1, x2, 1.5), _PlainKernel(x1, x2, 1.5)
    assert _block_size(fast, None) == _block_size(plain, np.arange(100)) == BLOCK
    assert _block_size(fast, np.arange(100)) == 10 * BLOCK
    assert _block_size(fast, slice(0, 500)) == 2 * BLOCK


def test_screening_losses_follow_the_subset():
    x1, x2 = _scene(3, 800, 0.5)
    k = UsacFundamentalKernel(x1, x2, 1.5)
    rng = np.random.default_rng(3)
    F, valid = k.fit_minimal(distinct_subsets(rng, k.n, 7, 128))
    cand, sc = F[valid], make_score("msac", 1.5)
    for _ in range(3):
        sub = rng.choice(k.n, 100, replace=False)
        got = losses(k, sc, cand, sub)
        sub[:] = rng.choice(k.n, 100, replace=False)  # the same array, new indices
        assert np.array_equal(losses(k, sc, cand, sub), sc.loss(k.forms.sampson_sq(cand, sub)))
        assert not np.array_equal(got, losses(k, sc, cand, sub))
