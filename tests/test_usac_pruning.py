"""The exact pruning of a batch of usac's loop (explorer.robust.usac._best_of): the model it
picks and its cost are, to the bit, the argmin and minimum of the full scoring, with or
without a bound, for MSAC and MAGSAC++; it draws no random numbers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust.sampling import distinct_subsets
from explorer.robust.scores import make_score
from explorer.robust.usac import _best_of
from explorer.synthetic.scenes import random_scene


def _batch(seed, n, outliers):
    rng = np.random.default_rng(seed)
    s = random_scene(n, rng=rng, noise=0.5, outlier_fraction=outliers)
    k = UsacFundamentalKernel(s.x1, s.x2, 1.5)
    models, valid = k.fit_minimal(distinct_subsets(rng, k.n, 7, 64))
    return k, models[valid]


def _full_cost(k, score, cand):
    """The costs of all models on all matches at once (no pruning, no blocks)."""
    return score.loss(k.residuals_sq(cand)).sum(axis=1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.3, 0.5, 0.7]), st.sampled_from(["msac", "magsac"]))
def test_the_pruned_batch_gives_the_argmin_of_the_full_scoring(seed, outliers, name):
    k, cand = _batch(seed, 400, outliers)
    score = make_score(name, 1.5)
    c = _full_cost(k, score, cand)
    halves = (np.arange(200), np.arange(200, 400))
    for bound in (np.inf, float(np.median(c)), float(c.min()), float(c.min()) - 1.0):
        got = _best_of(k, score, cand, bound, halves)
        j = int(np.argmin(c))
        if c[j] < bound:
            assert got == (j, float(c[j]))
        else:
            assert got is None


@pytest.mark.parametrize("n_cand", [1, 3, 9, 12])
def test_small_batches_and_ties(n_cand):
    k, cand = _batch(1, 300, 0.3)
    cand = np.r_[cand[:n_cand], cand[:n_cand]]  # every model twice: the first of a tie wins
    score = make_score("msac", 1.5)
    c = _full_cost(k, score, cand)
    got = _best_of(k, score, cand, np.inf, (np.arange(150), np.arange(150, 300)))
    assert got == (int(np.argmin(c)), float(c.min())) and got[0] < n_cand
