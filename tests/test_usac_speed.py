"""The fast pieces of the usac default (issue 11, item 4): each gives what the slower
reference it replaced gives -- the vectorised final polish the review's gradient criterion
by LM over the 36 maps, the plane search in the kernel's frame the pixel-frame
search, the cofactor cubic the determinants, the sort-based duplicate finder
np.unique. No timings: equivalences and invariants only."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.criteria import gradient_criterion
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.nonlinear import refine
from explorer.geometry.fundamental.pencil import _cubic_coefficients, rank2_members
from explorer.geometry.fundamental.usac import unique_matches
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.geometry.fundamental.usac_polish import polish_sampson
from explorer.geometry.homography_dlt import normalized_dlt
from explorer.geometry.plane_search import plane_support
from explorer.synthetic.scenes import make_scene, project, random_scene


def _noisy_kernel(rng, n=400, noise=0.5):
    sc = random_scene(n, rng=rng, noise=noise)
    return UsacFundamentalKernel(sc.x1, sc.x2, 1.5), sc


def _sampson_cost(k, F, mask):
    return float(k.residuals_sq(F[None])[0][mask].sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polish_reaches_the_minimum_of_the_reviews_gradient_criterion(seed):
    rng = np.random.default_rng(seed)
    k, sc = _noisy_kernel(rng)
    mask = np.ones(k.n, bool)
    start = k.fit_weighted(rng.choice(k.n, 12, replace=False)[None], None)[0]  # a rough fit
    ours = k.polish(start, mask)
    ref = refine(k.x1, k.x2, k.to_pixels(start), gradient_criterion, norm=Normalization(k.x1, k.x2), max_iter=50)
    theirs = k.from_pixels(ref.F / np.linalg.norm(ref.F))
    c0, c1, c2 = (_sampson_cost(k, F, mask) for F in (start, ours, theirs))
    assert c1 < c0
    assert c1 == pytest.approx(c2, rel=1e-4)
    s = np.linalg.svd(ours, compute_uv=False)
    assert np.linalg.norm(ours) == pytest.approx(1.0) and s[2] < 1e-12 * s[0]


def test_polish_weights_and_never_raises_the_cost():
    rng = np.random.default_rng(3)
    k, sc = _noisy_kernel(rng, n=200)
    F0 = k.from_pixels(sc.F)
    w = rng.uniform(0, 1, k.n)
    F = polish_sampson(F0, k.h1, k.h2, k.scales, w)
    r2 = lambda G: k.residuals_sq(G[None])[0]  # noqa: E731
    assert np.sum(w * r2(F)) <= np.sum(w * r2(F0))
    # zero weight on half the matches: those do not pull the fit
    w2 = np.r_[np.ones(100), np.zeros(100)]
    F2 = polish_sampson(F0, k.h1, k.h2, k.scales, w2)
    F3 = polish_sampson(F0, k.h1[:100], k.h2[:100], k.scales)
    assert min(np.linalg.norm(F2 - F3), np.linalg.norm(F2 + F3)) < 1e-6


def test_polish_at_the_minimum_returns_it():
    rng = np.random.default_rng(4)
    k, sc = _noisy_kernel(rng, n=100, noise=0.0)
    F0 = k.from_pixels(sc.F)
    F = k.polish(F0, np.ones(k.n, bool))
    assert min(np.linalg.norm(F - F0), np.linalg.norm(F + F0)) < 1e-9


def _two_planes(rng, n_plane=150, n_off=60, noise=0.3):
    sc = random_scene(10, rng=rng)
    pix = rng.uniform([0, 0], [639, 479], (20 * n_plane, 2))
    rays = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(sc.K1).T
    nrm = np.array([0.1, -0.2, -1.0]) / np.linalg.norm([0.1, -0.2, -1.0])
    X = rays * (-5.0 / (rays @ nrm))[:, None]
    y = project(sc.K2, X @ sc.R.T + sc.t)
    ok = np.all((y >= 0) & (y <= [639, 479]), axis=1) & ((X @ sc.R.T + sc.t)[:, 2] > 0.1)
    X = np.r_[X[ok][:n_plane], make_scene(sc.K1, sc.K2, sc.R, sc.t, n_off, rng=rng, depth=(3.0, 8.0)).X]
    x1 = project(sc.K1, X) + rng.normal(0, noise, (len(X), 2))
    x2 = project(sc.K2, X @ sc.R.T + sc.t) + rng.normal(0, noise, (len(X), 2))
    return x1, x2, np.r_[np.ones(n_plane, bool), np.zeros(n_off, bool)]


@pytest.mark.parametrize("seed", [0, 1])
def test_plane_support_finds_the_plane_in_the_kernels_frame(seed):
    rng = np.random.default_rng(seed)
    x1, x2, on = _two_planes(rng)
    k = UsacFundamentalKernel(x1, x2, 1.5)
    tol = np.sqrt(k.h_t2)
    mask, H, _ = plane_support(k.norm.x1, k.norm.x2, tol * k.scales[1], np.random.default_rng(seed))
    assert H is not None
    ref = plane_support(x1, x2, tol, np.random.default_rng(seed)).mask  # the pixel-frame search
    assert mask[on].mean() > 0.97 and mask[~on].mean() < 0.5
    assert np.array_equal(mask, ref)  # the search does not depend on the frame
    # the returned homography is the plane's, in the kernel's frame: its transfer in pixels
    assert np.median(np.sqrt(k.transfer_sq(H))[on]) < 1.0


def test_plane_support_and_dlt_refuse_what_cannot_give_a_homography():
    rng = np.random.default_rng(5)
    line = np.c_[np.linspace(0, 1, 10), np.linspace(0, 2, 10)]
    mask, H, _ = plane_support(line, line, 1e-4, rng)
    assert H is None and not mask.any()
    assert normalized_dlt(line, line) is None
    assert plane_support(line[:3], line[:3], 1.0, rng).H is None


def test_cubic_from_cofactors_is_the_determinant():
    rng = np.random.default_rng(6)
    F1, F2 = rng.normal(size=(2, 50, 3, 3))
    coef, D = _cubic_coefficients(F1, F2)
    for t in (-1.3, 0.0, 0.7, 2.5):
        direct = np.linalg.det(F2 + t * D)
        assert np.allclose(coef @ t ** np.arange(4), direct, rtol=1e-10, atol=1e-12)
    Fs, valid = rank2_members(F1, F2)
    assert valid.any(axis=1).all()  # a real cubic has a real root
    assert np.all(np.abs(np.linalg.det(Fs[valid])) < 1e-10)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(0, 40), st.sampled_from([4, 10**6]))
def test_unique_matches_is_np_unique(seed, n, n_dup, spread):
    rng = np.random.default_rng(seed)
    x = rng.integers(0, spread, (n, 4)).astype(float)  # 4: many exact repeats; 10**6: few ties
    x = np.r_[x, x[rng.integers(0, n, n_dup)]]
    x[rng.random(len(x)) < 0.1, 0] = -0.0  # -0.0 equals 0.0
    first, inverse = unique_matches(x[:, :2], x[:, 2:])
    _, f_ref, i_ref = np.unique(x, axis=0, return_index=True, return_inverse=True)
    assert np.array_equal(first, f_ref) and np.array_equal(inverse, i_ref.ravel())
