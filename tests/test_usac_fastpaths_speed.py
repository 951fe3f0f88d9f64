"""Faster paths of the usac default (issue 11, item 4), each against the plain computation it
replaced: the same values (to the bit, or to rounding where stated). No timings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special
from scipy.linalg import expm

from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.geometry.fundamental.usac_polish import _Points, _rotation
from explorer.robust import usac as usac_mod
from explorer.robust.scores import MagsacScore, make_score
from explorer.robust.usac import UsacOptions, local_optimization, model_costs
from explorer.synthetic.scenes import random_scene


def _magsac_tables_of(threshold: float, dof: int):
    """MAGSAC++'s float32 tables built on the r^2 grid of one threshold (the plain way)."""
    t2 = threshold**2
    k = float(np.sqrt(special.chdtri(dof, 0.01)))
    a = (dof - 1) / 2.0
    r2 = np.linspace(0.0, t2, 4097)
    w = np.maximum(special.gammaincc(a, r2 / (2.0 * (threshold / k) ** 2)) - special.gammaincc(a, k * k / 2.0), 0.0)
    rho = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(r2))])
    w[-1] = 0.0
    return (w / w[0]).astype(np.float32), (rho / rho[-1]).astype(np.float32)


@settings(max_examples=40, deadline=None)
@given(st.floats(1e-3, 1e3), st.sampled_from([2, 4]), st.integers(0, 2**32 - 1))
def test_magsac_score_is_the_per_threshold_table(threshold, dof, seed):
    """One pair of tables serves every threshold: the losses and weights are those of the
    tables built for that threshold, bit for bit, at random residuals and at the grid."""
    w, rho = _magsac_tables_of(threshold, dof)
    s = MagsacScore(threshold, dof)
    rng = np.random.default_rng(seed)
    r2 = np.r_[rng.uniform(0.0, 1.2 * threshold**2, 500), np.linspace(0.0, threshold**2, 97), np.inf, np.nan]
    idx = np.fmin(r2 * (4096 / threshold**2), 4096).astype(np.int32)
    assert np.array_equal(s.loss(r2), rho[idx])
    assert np.array_equal(s.weights(r2), w[idx].astype(float))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), st.sampled_from([1.0, 1e-7, 1e-13]))
def test_polish_rotation_is_the_matrix_exponential(w, scale):
    """The entry-by-entry Rodrigues formula of the polish is exp([w]x), small angles too."""
    w = np.array(w) * scale
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    np.testing.assert_allclose(_rotation(w), expm(K), rtol=0, atol=1e-13)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polish_residuals_are_the_kernels_sampson_distances(seed):
    """The one-product residual terms of the polish give the kernel's Sampson distances."""
    rng = np.random.default_rng(seed)
    sc = random_scene(300, rng=rng, noise=1.0, outlier_fraction=0.3)
    k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    F = k.from_pixels(sc.F) + rng.normal(0, 1e-2, (3, 3))
    r, _, _ = _Points(k.h1T, k.h2T, k.scales).residuals(F)
    np.testing.assert_allclose(r**2, k.residuals_sq(F[None])[0], rtol=1e-10)


def _lo_fits(run, k, *args):
    """(run(k, *args), the number of least-squares fits it asked the kernel k for)."""
    fits, fit = [], k.fit_weighted
    k.fit_weighted = lambda idx, w: fits.append(len(idx)) or fit(idx, w)
    try:
        return run(k, *args), len(fits)
    finally:
        k.fit_weighted = fit


def _plain_lo(k, score, model, cost, opts, rng):
    """The rounds of local optimisation, each computing its reweighted steps afresh."""
    for _ in range(usac_mod.LO_ROUNDS):
        new, new_cost = usac_mod._lo_round(k, score, model, cost, opts, rng, {})
        if not new_cost < cost:
            break
        model, cost = new, new_cost
    return model, cost


def test_local_optimisation_replaying_earlier_rounds_is_the_plain_one():
    """The rounds of one local optimisation share their reweighted steps: the same model, cost
    and random stream as rounds that compute theirs afresh, with fewer fits (from the true F
    the reweighting settles in the first round, which the next repeats)."""
    saved = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        sc = random_scene(400, rng=rng, noise=1.0, outlier_fraction=0.3)
        k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
        score, opts = make_score("msac", 1.5), UsacOptions(lo_threshold=1.5)
        start = k.from_pixels(sc.F)
        c0 = float(model_costs(k, score, start[None])[0])
        shared, fresh = np.random.default_rng(seed), np.random.default_rng(seed)
        ours, n_ours = _lo_fits(local_optimization, k, score, start, c0, opts, shared)
        plain, n_plain = _lo_fits(_plain_lo, k, score, start, c0, opts, fresh)
        assert ours[1] == plain[1] and np.array_equal(ours[0], plain[0])
        assert shared.random() == fresh.random()
        saved += n_plain - n_ours
    assert saved > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_one_models_sampson_terms_are_those_of_a_stack(seed):
    """The single-model residuals (the loop's memo, LO, polish and mask) equal those the
    stacked products give for the same model among two (float64 both)."""
    rng = np.random.default_rng(seed)
    sc = random_scene(500, rng=rng, noise=1.0, outlier_fraction=0.3)
    k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    F, G = k.from_pixels(sc.F), k.fit_weighted(rng.choice(k.n, 20, replace=False)[None], None)[0]
    one, two = k._sampson(F[None], None), k._sampson(np.stack([F, G]), None)
    for a, b in zip(one, two):
        assert a.shape == (1, k.n) and a.dtype == np.float64
        np.testing.assert_allclose(a[0], b[0], rtol=1e-14, atol=0)
    sub = rng.choice(k.n, 50, replace=False)
    np.testing.assert_allclose(k.residuals_sq(F[None], sub)[0], one[0][0, sub], rtol=1e-14, atol=0)
