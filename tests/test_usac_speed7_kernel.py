"""The usac kernel's fast paths of issue 11, item 4 (round 7) against the plain computations
they replace: the oriented epipolar check as one bilinear product per sample (with the rows
that fit_minimal gathered, or without), and the polish on the kernel's gathered rows. No timings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel, _same_signs, cross
from explorer.geometry.fundamental.usac_polish import _orthonormal, _tangent, polish_sampson
from explorer.robust.sampling import distinct_subsets
from explorer.synthetic.scenes import random_scene


def _kernel(seed, n=300, eps=0.4, scene=False):
    sc = random_scene(n, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=eps)
    k = UsacFundamentalKernel(sc.x1, sc.x2, 1.5)
    return (k, sc) if scene else k


def _plain_check(k, F, idx):
    """The former check: the signs of (e2 x x2) . (F x1) from the epipolar lines."""
    e = cross(F[..., :, 0], F[..., :, 1])
    B, m = F.shape[:2]
    lines = (F.reshape(B, 3 * m, 3) @ np.swapaxes(k.h1[idx], 1, 2)).reshape(B, m, 3, -1)
    p2 = k.h2[idx]
    x, y = p2[:, None, :, 0], p2[:, None, :, 1]
    ex, ey, ez = e[..., 0, None], e[..., 1, None], e[..., 2, None]
    sgn = (ey - ez * y) * lines[:, :, 0] + (ez * x - ex) * lines[:, :, 1] + (ex * y - ey * x) * lines[:, :, 2]
    return np.all(sgn > 0, axis=2) | np.all(sgn < 0, axis=2)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_oriented_check_is_the_plain_one(seed):
    rng = np.random.default_rng(seed)
    k = _kernel(seed % 4)
    idx = distinct_subsets(rng, k.n, 7, 64)
    F, valid = k.fit_minimal(idx)
    F = np.where(valid[..., None, None], F, np.nan)  # invalid slots (NaN) pass neither check
    fast = k.check_sample(F, idx)
    assert np.array_equal(fast, _plain_check(k, F, idx) & valid)
    assert fast.any() and not fast.all()  # outliers make some samples inconsistent
    other = idx.copy()  # not the array fit_minimal saw: the rows are gathered afresh
    assert np.array_equal(k.check_sample(F, other), fast)
    shuffled = idx[::-1].copy()
    assert np.array_equal(k.check_sample(F[::-1], shuffled), fast[::-1])


def test_same_signs_word_test():
    v = np.array([[1.0] * 7, [-1.0] * 7, [1.0] * 6 + [-1.0], [1.0] * 6 + [0.0], [np.nan] + [1.0] * 6, [-2.0] * 7])
    assert _same_signs(v[None]).tolist() == [[True, True, False, False, False, True]]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polish_on_gathered_rows_is_polish_sampson(seed):
    k, sc = _kernel(seed, scene=True)
    rng = np.random.default_rng(seed)
    inl = np.flatnonzero(~sc.outliers)
    F = k.fit_weighted(rng.choice(inl, 30, replace=False)[None], None)[0]  # near the true F
    r2 = k.residuals_sq(F[None])[0]
    mask = r2 <= 4.0
    assert mask.sum() > 100
    w = rng.uniform(0.2, 1.0, k.n)
    got = k.polish(F, mask, w, max_iter=4)
    ref = polish_sampson(F, k.h1[mask], k.h2[mask], k.scales, w[mask], max_iter=4)
    assert np.abs(got - ref).max() < 1e-12
    assert np.abs(got - F).max() > 1e-6  # the polish moved F


@pytest.mark.parametrize("t", [0.1, 0.7, 1.3])
def test_tangent_is_the_generator_products(t):
    rng = np.random.default_rng(int(10 * t))
    U, V, _ = _orthonormal(np.linalg.svd(rng.normal(size=(3, 3)))[0] @ np.diag([1.0, 0.5, 0.0]))
    G = np.array([np.cross(np.eye(3)[k], -np.eye(3)) for k in range(3)])  # [e_k]x
    d = np.array([np.cos(t), np.sin(t), 0.0])
    by_a, by_b = ((U @ G) * d) @ V.T, (U * d) @ np.swapaxes(G, 1, 2) @ V.T
    ref = np.concatenate([by_a, by_b, ((U * (-d[1], d[0], 0.0)) @ V.T)[None]])
    np.testing.assert_allclose(_tangent(U, V, t), ref, atol=1e-14)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_one_model_sampson_is_the_two_product_one(seed):
    rng = np.random.default_rng(seed)
    k = _kernel(seed % 3)
    F = k.fit_weighted(rng.choice(k.n, 12, replace=False)[None], None)
    fast = k._sampson(F, None)  # one (5, 6) product
    plain = k._sampson(F, slice(None))  # a subset (all matches): the two products and seven passes
    for a, b in zip(fast, plain):
        assert a.shape == b.shape == (1, k.n)
        assert np.array_equal(a, b)
