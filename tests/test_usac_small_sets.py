"""usac on few matches (explorer.robust.usac._closing): local optimisation from the run's
least-cost minimal models after the loop.

On 40 matches with 60 % outliers (16 inliers), an all-inlier minimal model seldom beats a
locally optimised wrong consensus, so LO in the loop never sees one; the closing gives them
LO. The bound comes from the noise: with the right consensus the noise-free points lie
within about 0.75 sigma (RMS Sampson distance) of the estimate; more than 3 sigma is a wrong
consensus. The code before the closing had 8 such scenes of these 60, it has 3.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import explorer
from explorer.geometry.epipolar import rms, sampson_residuals
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust.scores import make_score
from explorer.robust.usac import UsacOptions, usac_loop
from explorer.synthetic.scenes import random_scene

SIGMA = 0.5


def _scene(k, n=40, outliers=0.6):
    return random_scene(n, rng=np.random.default_rng((5, n, k)), noise=SIGMA, outlier_fraction=outliers)


@pytest.mark.slow
def test_tiny_sets_find_the_consensus():
    wrong = 0
    for k in range(60):
        sc = _scene(k)
        r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=k)
        inl = ~sc.outliers
        err = rms(sampson_residuals(r.F, sc.x1_true[inl], sc.x2_true[inl])) if r else np.inf
        wrong += err > 3 * SIGMA
    assert wrong <= 4


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([30, 60, 300]))
def test_the_closing_never_raises_the_cost_and_leaves_the_loop_alone(seed, n):
    """The closing runs after the loop: the same samples (iterations), and a cost no higher
    than the loop's best (every candidate re-verified on all matches)."""
    sc = random_scene(n, rng=np.random.default_rng(seed), noise=SIGMA, outlier_fraction=0.5)
    kernel = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    score = make_score("msac", 1.5)
    out = {}
    for closing in (0, 8):
        opts = UsacOptions(lo_threshold=1.5, max_iter=100_000, closing=closing)
        out[closing] = usac_loop(kernel, score, opts, np.random.default_rng(seed))
    assert out[8].iterations == out[0].iterations
    assert out[8].cost <= out[0].cost
    if out[8].cost < out[0].cost:  # a new model, at its own cost
        r2 = kernel.residuals_sq(out[8].model[None])
        assert np.isclose(float(score.loss(r2).sum()), out[8].cost, rtol=1e-5)
