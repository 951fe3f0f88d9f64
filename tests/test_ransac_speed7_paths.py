"""The fast paths of the review's RANSAC and LMedS (issue 11, item 4) compute what the plain
ones compute: the count coefficients built once per chunk, the kernel's cached residual
basis, the 7-point null space checked in one pass, the epipoles by LAPACK directly."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.epipolar import batch_squared_distances, epipoles
from explorer.geometry.fundamental.kernel import FundamentalKernel
from explorer.geometry.fundamental.residual_forms import gradient_coefficients, row_counts
from explorer.geometry.fundamental.seven_point import _seven_point_svd, seven_point_batch
from explorer.robust.uniform_sampler import UniformSampler
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def kernel():
    s = random_scene(400, rng=np.random.default_rng(7), noise=0.5, outlier_fraction=0.4)
    return FundamentalKernel(s.x1, s.x2, "sampson")


def _models(kernel, seed, size=60):
    models, valid = kernel.fit_minimal(UniformSampler(kernel.n, 7).sample(np.random.default_rng(seed), size))
    return models[valid]


def _plain_counts(forms, Fs, t2, subset):
    """The per-call formula: residual and gradient coefficients of these very models."""
    r = forms._residuals(Fs, subset)
    g = gradient_coefficients(Fs, t2 * forms.w1, t2 * forms.w2).astype(np.float32) @ forms.basis[4:15][:, subset]
    return row_counts(np.less_equal, r * r, g)


@pytest.mark.parametrize("t", [0.5, 1.0, 2.5])
def test_counts_from_shared_coefficients_equal_the_plain_counts(kernel, t):
    models, forms = _models(kernel, 1), kernel.forms
    coef = forms.count_coefficients(models, t * t)
    for subset in (slice(None), slice(0, 150), slice(150, kernel.n)):
        assert np.array_equal(forms.counts(coef, subset), _plain_counts(forms, models, t * t, subset))
    rows = np.flatnonzero(np.arange(len(models)) % 3 == 0)  # a loop's winners: rows of the chunk's coefficients
    tail = slice(250, kernel.n)
    got = forms.counts((coef[0][rows], coef[1][rows]), tail)
    assert np.array_equal(got, _plain_counts(forms, models[rows], t * t, tail))
    # the cached tensor of t2 is the one a fresh build gives
    assert np.array_equal(forms.count_coefficients(models, t * t)[1], coef[1])


@pytest.mark.parametrize("best", [0, 40, 120, 200])
def test_ransac_costs_with_a_bound_are_the_full_counts_or_the_bound(kernel, best):
    models = _models(kernel, 2)
    full = _plain_counts(kernel.forms, models, 1.0, slice(None))
    cost = -kernel.ransac_costs(models, 1.0, "ransac", best)
    win = full > best
    # a model that can beat the best gets its full count; one that cannot costs the bound
    assert np.array_equal(cost[win], full[win]) and np.all(cost[~win] <= np.maximum(full[~win], best))
    assert np.all(cost[~win] >= np.minimum(full[~win], best)) and np.all(cost[~win] <= best)


def test_cached_residual_basis_gives_the_plain_distances(kernel):
    models = _models(kernel, 3)
    for M in (models[:1], models[:2], models):  # float64 (one or two models) and float32 paths
        dtype = np.float32 if len(M) > 2 else np.float64
        ref = batch_squared_distances(M, kernel.x1h, kernel.x2h, "sampson", scales=kernel.scales, dtype=dtype)
        for _ in range(2):  # the first call builds the basis, the second reuses it
            assert np.array_equal(kernel.residuals_sq(M), ref, equal_nan=True)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 3))
def test_seven_point_lu_path_agrees_with_the_svd(seed, n_bad):
    """The LU null space (its rows checked in one pass, the bad ones sent to the SVD) gives
    the rank-2 solutions of the SVD's pencil, with repeated matches in some samples (their
    systems singular: the LU either refuses them or solves them consistently) and no
    floating-point warning."""
    rng = np.random.default_rng(seed)
    s = random_scene(60, rng=rng, noise=0.5, outlier_fraction=0.3)
    k = FundamentalKernel(s.x1, s.x2, "sampson")
    idx = UniformSampler(60, 7).sample(rng, 24)
    idx[:n_bad, 1] = idx[:n_bad, 0]  # a repeated match: a rank-deficient 7 x 9 system
    U = k.U[idx]
    with np.errstate(all="raise"):
        Fs, valid = seven_point_batch(U)
    Fr, vr = _seven_point_svd(U, 1e-10)
    for b in range(len(U)):
        for F in Fs[b][valid[b]]:
            # every solution is a unit rank-2 F through the sample's 7 rows
            assert abs(np.linalg.norm(F) - 1) < 1e-12 and abs(np.linalg.det(F)) < 1e-8
            assert np.abs(U[b] @ F.ravel()).max() < 1e-8
            if b >= n_bad:  # a full-rank system: one of the SVD's solutions, up to sign
                d = min((min(np.abs(F - G).max(), np.abs(F + G).max()) for G in Fr[b][vr[b]]), default=np.inf)
                assert d < 1e-6
        if b >= n_bad:
            assert valid[b].sum() == vr[b].sum()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-6, 1e6))
def test_epipoles_are_the_null_vectors_of_numpys_svd(seed, scale):
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(3, 3)) * scale
    U, _, Vt = np.linalg.svd(F / np.abs(F).max())
    e1, e2 = epipoles(F)
    assert np.array_equal(e1, Vt[-1]) and np.array_equal(e2, U[:, -1])
    z = np.zeros((3, 3))
    assert all(np.all(np.isfinite(e)) for e in epipoles(z))
