"""The usac kernel remembers the residuals of single models (issue 11, item 4: the loop,
the recovery, the polish and the mask ask again for the same models): what it returns is
what a fresh computation gives, keyed by the model's values, read-only, and the IRLS
weights it derives from the remembered gradients are the review's (3.5); the polish's Jacobian
(its derivatives without the zero column of x2 q^T) is the derivative of its residuals. No timings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.epipolar import sampson_residuals
from explorer.geometry.fundamental.usac_kernel import _MEMO, _MEMO_VALUES, UsacFundamentalKernel
from explorer.robust.scores import make_score
from explorer.synthetic.scenes import random_scene


def _kernel(seed, n=300):
    sc = random_scene(n, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=0.3)
    return UsacFundamentalKernel(sc.x1, sc.x2, 1.5), sc


def _models(k, rng, m):
    return k.fit_weighted(np.array([rng.choice(k.n, 12, replace=False) for _ in range(m)]), None)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_remembered_residuals_are_the_sampson_distances_of_that_model(seed):
    rng = np.random.default_rng(seed)
    k, _ = _kernel(seed % 5)
    models = _models(k, rng, 3)
    for F in models:
        r2 = k.residuals_sq(F[None])
        ref = sampson_residuals(k.to_pixels(F), k.x1, k.x2) ** 2
        np.testing.assert_allclose(r2[0], ref, rtol=1e-9, atol=1e-12)
        again = k.residuals_sq(F.copy()[None])  # the same values, another array
        assert np.array_equal(again, r2)
        assert not again.flags.writeable  # a caller cannot corrupt what others get
    moved = models[0] + 1e-9 * rng.normal(size=(3, 3))  # another model: computed afresh
    np.testing.assert_allclose(
        k.residuals_sq(moved[None])[0], sampson_residuals(k.to_pixels(moved), k.x1, k.x2) ** 2, rtol=1e-9, atol=1e-12
    )
    assert not np.array_equal(k.residuals_sq(moved[None]), k.residuals_sq(models[0][None]))


def test_memory_is_bounded_and_subsets_and_batches_are_not_remembered():
    rng = np.random.default_rng(7)
    k, _ = _kernel(1)
    models = _models(k, rng, 3 * _MEMO)
    for F in models:
        k.residuals_sq(F[None])
    assert k.memo_size == _MEMO and len(k._memo) == _MEMO
    first = k.residuals_sq(models[0][None])  # forgotten, then computed again: the same values
    np.testing.assert_allclose(first[0], sampson_residuals(k.to_pixels(models[0]), k.x1, k.x2) ** 2, rtol=1e-9)
    before = len(k._memo)
    sub = k.residuals_sq(models[1][None], np.arange(10))
    batch = k.residuals_sq(models[:4])
    assert sub.shape == (1, 10) and batch.shape == (4, k.n) and sub.flags.writeable and batch.flags.writeable
    assert len(k._memo) == before


@pytest.mark.parametrize("score", ["msac", "magsac"])
def test_irls_weights_are_the_score_over_the_squared_gradient(score):
    rng = np.random.default_rng(11)
    k, _ = _kernel(2)
    sc = make_score(score, 1.5)
    for F in _models(k, rng, 4):
        r2 = k.residuals_sq(F[None])[0]
        l2, l1 = F @ k.h1T, F.T @ k.h2T  # the former computation: F x1 and F^T x2 again
        s1, s2 = k.scales
        g2 = (l1[0] ** 2 + l1[1] ** 2) * s1 * s1 + (l2[0] ** 2 + l2[1] ** 2) * s2 * s2
        np.testing.assert_allclose(k.irls_weights(F, r2, sc), sc.weights(r2) / g2, rtol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_polish_jacobian_is_the_derivative_of_the_sampson_distances(seed):
    from explorer.geometry.fundamental import usac_polish as P

    rng = np.random.default_rng(seed)
    k, sc = _kernel(seed)
    F = _models(k, rng, 1)[0]
    pts = P._Points(k.h1T, k.h2T, k.scales)
    U, V, t = P._orthonormal(F)
    r, a, g = pts.residuals(P._compose(U, V, t))
    J = P._jacobian(pts, r, a, g, P._tangent(U, V, t), np.ones(k.n))
    eps = 1e-6
    for i in range(7):  # central differences along each of the seven parameters
        d = np.zeros(7)
        d[i] = eps
        moved = [P._compose(U @ P._rotation(s * d[:3]), V @ P._rotation(s * d[3:6]), t + s * d[6]) for s in (1, -1)]
        rp, rm = (pts.residuals(G)[0] for G in moved)
        np.testing.assert_allclose(J[i], (rp - rm) / (2 * eps), rtol=1e-4, atol=1e-6 * np.abs(J).max())


def test_memory_of_many_matches_is_bounded():
    rng = np.random.default_rng(3)
    n = _MEMO_VALUES // 16  # 8 models' worth of the bound (two arrays of n float64 each)
    x1 = rng.uniform(0, 640, (n, 2))
    k = UsacFundamentalKernel(x1, x1 + rng.normal(0, 1, (n, 2)), 1.5)
    assert k.memo_size == 8
    for F in _models(k, rng, 12):
        k.residuals_sq(F[None])
    assert len(k._memo) == 8
    assert sum(a.nbytes for hit in k._memo.values() for a in hit) <= 8 * _MEMO_VALUES
