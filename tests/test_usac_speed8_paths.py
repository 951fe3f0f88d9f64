"""Same-result fast paths of the F default and its checks, against the plain ones: the
median by one partition against np.median (to the bit, NaN and inf included), the
homography residuals of GRIC against the former (3, N) product and np.where guards, and the
loop's options made once per distinct call (the same object; bad options still refused)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.geometry.fundamental import usac as usac_f
from explorer.geometry.model_selection import homography_residuals_sq
from explorer.robust.losses import median
from explorer.synthetic.scenes import random_scene


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(0, 60), elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_median_is_numpys_to_the_bit(x):
    if x.size:
        with np.errstate(all="ignore"):  # infinities of both signs, or two middle values whose sum overflows
            want, got = float(np.median(x)), median(x)
        assert (np.isnan(got) and np.isnan(want)) or got == want


def _plain_homography_residuals(H, x1, x2):
    """The former form: y from the (3, N) homogeneous rows, np.where on finiteness."""
    u, v = x2[:, 0], x2[:, 1]
    y1, y2, y3 = H @ np.vstack([x1.T, np.ones(len(x1))])
    e1, e2 = y1 - u * y3, y2 - v * y3
    j11, j12 = H[0, 0] - u * H[2, 0], H[0, 1] - u * H[2, 1]
    j21, j22 = H[1, 0] - v * H[2, 0], H[1, 1] - v * H[2, 1]
    w = y3 * y3
    a, b, c = j11 * j11 + j12 * j12 + w, j11 * j21 + j12 * j22, j21 * j21 + j22 * j22 + w
    with np.errstate(all="ignore"):
        d2 = (c * e1 * e1 - 2.0 * b * e1 * e2 + a * e2 * e2) / (a * c - b * b)
        t2 = (e1 * e1 + e2 * e2) / w
    return np.where(np.isfinite(d2) & (d2 >= 0), d2, np.inf), np.where(np.isfinite(t2), t2, np.inf)


@pytest.mark.parametrize("seed", range(5))
def test_the_homography_residuals_are_the_former_ones(seed):
    rng = np.random.default_rng(seed)
    H = np.eye(3) + rng.normal(0, 0.1, (3, 3)) * [[1, 1, 50], [1, 1, 50], [1e-3, 1e-3, 0]]
    x1 = rng.uniform(0, 640, (500, 2))
    x2 = rng.uniform(0, 640, (500, 2))
    H[2] = 0.5, 0.0, -50.0  # maps x = 100 to infinity: w = 0 exactly there
    x1[0] = 100.0, 5.0
    got, want = homography_residuals_sq(H, x1, x2), _plain_homography_residuals(H, x1, x2)
    for g, w in zip(got, want):
        assert np.allclose(g, w, rtol=1e-12, atol=0) and np.array_equal(np.isinf(g), np.isinf(w))
    assert np.isinf(got[1][0])


def test_the_loops_options_are_made_once_and_bad_ones_still_refused():
    s = random_scene(120, rng=np.random.default_rng(0), noise=0.5, outlier_fraction=0.2)
    usac_f._options.cache_clear()
    a = explorer.estimate_fundamental(s.x1, s.x2, rng=0)
    b = explorer.estimate_fundamental(s.x1, s.x2, rng=0)
    assert a and b and np.array_equal(a.F, b.F)
    info = usac_f._options.cache_info()
    assert info.misses == 1 and info.hits == 1
    for bad in ({"local_optimization": 1}, {"min_iter": 50.0}, {"lo_threshold": [1.0]}, {"confidence": 2.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            explorer.estimate_fundamental(s.x1, s.x2, rng=0, **bad)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(8, 40), st.floats(1e-4, 1.0))
def test_the_least_eigenvector_is_eighs(seed, n, noise):
    from explorer.geometry.fundamental.usac_kernel import least_eigenvector

    rng = np.random.default_rng(seed)
    U = rng.normal(size=(n, 9))
    U[:, 8] = -U[:, :8] @ rng.normal(size=8) + noise * rng.normal(size=n)  # a small least eigenvalue
    N = U.T @ U
    got, want = least_eigenvector(N), np.linalg.eigh(N)[1][:, 0]
    assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-9
    assert np.isclose(np.linalg.norm(got), 1.0)


def test_the_least_eigenvector_of_a_non_finite_matrix_is_numpys():
    from explorer.geometry.fundamental.usac_kernel import least_eigenvector

    N = np.eye(9)
    N[0, 0] = np.nan
    got, want = least_eigenvector(N), np.linalg.eigh(N)[1][:, 0]
    assert np.array_equal(got, want, equal_nan=True)  # whatever LAPACK makes of a NaN: numpy's answer


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, (3, 3), elements=st.floats(-1e3, 1e3)))
def test_the_3x3_determinant_is_numpys(M):
    from explorer.geometry.fundamental.usac_polish import _det3

    scale = max(1.0, float(np.prod(np.linalg.norm(M, axis=1))))  # Hadamard's bound
    with np.errstate(divide="ignore", invalid="ignore"):  # numpy's det (the reference) on subnormal entries
        want = np.linalg.det(M)
    assert abs(_det3(M) - want) <= 1e-12 * scale


@pytest.mark.parametrize("seed", range(4))
def test_the_reweighted_fit_from_moments_is_the_plain_weighted_fit(seed):
    from explorer.geometry.fundamental.usac_kernel import _MOMENT_FIT, UsacFundamentalKernel, rank2_least_squares

    rng = np.random.default_rng(seed)
    s = random_scene(600, rng=rng, noise=0.5, outlier_fraction=0.3)
    k = UsacFundamentalKernel(s.x1, s.x2, 1.5)
    for size in (_MOMENT_FIT + 1, 300, 600):
        keep = np.sort(rng.choice(600, size, replace=False))
        w = rng.random(size) * 5.0
        got = k.fit_weighted(keep[None], w[None])[0]
        want = rank2_least_squares(k.U[keep][None], (w / w.max())[None])[0]
        assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-10
        assert np.isclose(np.linalg.norm(got), 1.0) and abs(np.linalg.det(got)) < 1e-12
