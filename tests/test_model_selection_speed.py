"""GRIC's residuals of F by the contiguous-rows form (issue 11, item 4): the squared Sampson
residuals of :func:`explorer.geometry.epipolar.sampson_residuals`, its guarded form at an
epipole included. No timings."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.epipolar import sampson_residuals
from explorer.geometry.model_selection import sampson_sq
from explorer.synthetic.scenes import random_scene


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 400), outliers=st.sampled_from([0.0, 0.3, 0.7]))
def test_sampson_sq_is_the_squared_sampson_residual(seed, n, outliers):
    rng = np.random.default_rng(seed)
    sc = random_scene(n, rng=rng, noise=0.5, outlier_fraction=outliers)
    F = sc.F + 1e-3 * rng.normal(size=(3, 3)) * np.abs(sc.F).max()  # rank 3 too
    for G in (sc.F, F):
        np.testing.assert_allclose(
            sampson_sq(G, sc.x1, sc.x2), sampson_residuals(G, sc.x1, sc.x2) ** 2, rtol=1e-9, atol=1e-12
        )


def test_a_point_at_both_epipoles_gets_the_guarded_zero():
    rng = np.random.default_rng(4)
    F = np.array([[1.0, 2.0, 0.0], [3.0, -1.0, 0.0], [0.0, 0.0, 0.0]])  # both epipoles at the origin
    x1 = np.r_[rng.uniform(-50, 50, (40, 2)), [[0.0, 0.0]]]
    x2 = np.r_[rng.uniform(-50, 50, (40, 2)), [[0.0, 0.0]]]
    got = sampson_sq(F, x1, x2)
    assert np.all(np.isfinite(got)) and got[-1] == 0.0 and np.all(got[:-1] > 0)
    np.testing.assert_allclose(got, sampson_residuals(F, x1, x2) ** 2, rtol=1e-9, atol=1e-12)
    assert sampson_sq(F, x1[:0], x2[:0]).shape == (0,)
