"""The final refinement before sigma-consensus takes POLISH_STEPS Levenberg-Marquardt steps
(issue 11, item 4, second pass): from local optimisation's reweighted fit one step reaches
the weighted Sampson minimum to 1e-3 of the cost (the accuracy measured the same as ten
steps: docs/estimators.md). No timings."""

from __future__ import annotations

import numpy as np
import pytest

import explorer.geometry.fundamental.usac as fusac
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust.scores import make_score
from explorer.robust.usac import UsacOptions, local_optimization, model_costs
from explorer.synthetic.scenes import random_scene


def _lo_model(seed):
    """(kernel, score, options, LO's model, its cost) on a scene with 40 % outliers."""
    rng = np.random.default_rng(seed)
    sc = random_scene(500, rng=rng, noise=0.8, outlier_fraction=0.4)
    k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    score, opts = make_score("msac", 1.5), UsacOptions(lo_threshold=1.5)
    start = k.from_pixels(sc.F) + rng.normal(0.0, 2e-3, (3, 3))
    start /= np.linalg.norm(start)
    m, c = local_optimization(k, score, start, float(model_costs(k, score, start[None])[0]), opts, rng)
    return k, score, opts, m, c


@pytest.mark.parametrize("seed", range(6))
def test_polish_is_the_kernels_polish_of_polish_steps(seed):
    k, score, opts, m, c = _lo_model(seed)
    got, _, refined = fusac._polish(k, score, m, c, opts)
    r2 = k.residuals_sq(m[None])[0]
    want = k.polish(m, r2 <= 1.5**2, score.weights(r2), max_iter=fusac.POLISH_STEPS)
    assert refined
    assert np.array_equal(got, want)


@pytest.mark.parametrize("seed", range(8))
def test_one_step_from_local_optimisation_nearly_reaches_the_minimum(seed):
    """The weighted Sampson cost after POLISH_STEPS steps: below LO's, and within 1e-3 of
    it of the cost that ten steps reach."""
    k, score, _, m, _ = _lo_model(seed)
    r2 = k.residuals_sq(m[None])[0]
    mask, w = r2 <= 1.5**2, score.weights(r2)

    def cost(F):
        return float(np.sum((w * k.residuals_sq(F[None])[0])[mask]))

    few = k.polish(m, mask, w, max_iter=fusac.POLISH_STEPS)
    ten = k.polish(m, mask, w, max_iter=10)
    assert fusac.POLISH_STEPS < 10
    assert cost(few) < cost(m)
    assert cost(few) - cost(ten) <= 1e-3 * cost(ten)
