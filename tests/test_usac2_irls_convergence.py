"""Local optimisation's reweighting stops at a numerical fixed point (issue 11, item 4, second
pass): a reweighted fit that moves the model by at most ``irls_tol`` of its norm, with the
same matches of positive weight, ends the round's reweighting. The F default passes the
tolerance; the H default keeps exact fixed points only (its results do not change). No
timings."""

from __future__ import annotations

import numpy as np
import pytest

import explorer
import explorer.geometry.fundamental.usac as fusac
import explorer.planar.usac_homography as husac
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.robust import usac as usac_mod
from explorer.robust.scores import make_score
from explorer.robust.usac import UsacOptions, _converged, model_costs
from explorer.synthetic.scenes import random_scene


def _counted_round(k, score, model, cost, opts, seed):
    """(model, cost, reweighted fits) of one round of local optimisation."""
    fits, step = [], usac_mod._irls_step

    def counting(*args):
        fits.append(1)
        return step(*args)

    usac_mod._irls_step = counting
    try:
        m, c = usac_mod._lo_round(k, score, model, cost, opts, np.random.default_rng(seed), {})
    finally:
        usac_mod._irls_step = step
    return m, c, len(fits)


@pytest.mark.parametrize("seed", range(6))
def test_reweighting_stops_at_a_numerical_fixed_point(seed):
    """From a perturbed true F, a round with the tolerance fits fewer times (or as often) than
    one with exact fixed points only, never more than ``irls``, and ends within the tolerance's
    reach of it: the same cost to 1e-6 and the same F to 1e-5 (up to sign)."""
    rng = np.random.default_rng(seed)
    sc = random_scene(500, rng=rng, noise=0.7, outlier_fraction=0.3)
    k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    score = make_score("msac", 1.5)
    start = k.from_pixels(sc.F) + rng.normal(0.0, 3e-3, (3, 3))
    start /= np.linalg.norm(start)
    c0 = float(model_costs(k, score, start[None])[0])
    exact = _counted_round(k, score, start, c0, UsacOptions(lo_threshold=1.5, irls=8), seed)
    loose = _counted_round(k, score, start, c0, UsacOptions(lo_threshold=1.5, irls=8, irls_tol=1e-6), seed)
    assert loose[2] <= exact[2] <= 8
    assert loose[1] == pytest.approx(exact[1], rel=1e-6)
    a, b = loose[0].ravel(), exact[0].ravel()
    assert min(np.linalg.norm(a - b), np.linalg.norm(a + b)) < 1e-5


def test_the_tolerance_saves_fits_over_scenes():
    """Over scenes, the tolerance cuts reweighted fits that exact fixed points would run (the
    reweighting converges linearly: the moves fall by orders of magnitude a step and are
    never exactly zero)."""
    saved = 0
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        sc = random_scene(500, rng=rng, noise=0.7, outlier_fraction=0.3)
        k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
        score = make_score("msac", 1.5)
        start = k.from_pixels(sc.F)
        c0 = float(model_costs(k, score, start[None])[0])
        exact = _counted_round(k, score, start, c0, UsacOptions(lo_threshold=1.5, irls=8), seed)
        loose = _counted_round(k, score, start, c0, UsacOptions(lo_threshold=1.5, irls=8, irls_tol=1e-6), seed)
        saved += exact[2] - loose[2]
    assert saved >= 6


def test_converged_is_up_to_sign_and_needs_the_same_support():
    opts = UsacOptions(lo_threshold=1.0, irls_tol=1e-6)
    F = np.arange(9.0).reshape(3, 3) / np.linalg.norm(np.arange(9.0))
    r2 = np.array([0.5, 2.0, 0.1])
    w = np.array([1.0, 0.0, 3.0])
    assert _converged(F, -F, r2, w, opts)  # the same model, the other sign
    assert _converged(F, F * (1 + 1e-7), r2, w, opts)
    assert not _converged(F, F + 1e-4, r2, w, opts)  # moved too far
    assert not _converged(F, F, np.array([0.5, 0.9, 0.1]), w, opts)  # a match came in


def _options_of(module, run):
    """The UsacOptions that ``module``'s call of usac_loop receives during ``run()``."""
    seen, loop = [], module.usac_loop

    def spy(kernel, score, options, *args, **kw):
        seen.append(options)
        return loop(kernel, score, options, *args, **kw)

    module.usac_loop = spy
    try:
        run()
    finally:
        module.usac_loop = loop
    return seen[0]


def test_the_f_default_passes_the_tolerance_and_h_does_not():
    sc = random_scene(200, rng=np.random.default_rng(3), noise=0.5, outlier_fraction=0.3)
    f_opts = _options_of(fusac, lambda: fusac.usac(sc.x1, sc.x2, np.random.default_rng(0), None))
    assert f_opts.irls_tol == fusac.IRLS_TOL > 0
    h = np.array([[1.0, 0.02, 5.0], [-0.01, 1.0, -3.0], [1e-5, 0.0, 1.0]])
    x1 = np.random.default_rng(4).uniform(0, 500, (80, 2))
    y = np.c_[x1, np.ones(80)] @ h.T
    x2 = y[:, :2] / y[:, 2:]
    h_opts = _options_of(husac, lambda: explorer.estimate_homography(x1, x2, rng=0))
    assert h_opts.irls_tol == 0.0
