"""Laveau's distance (review 4.1) and Delta F."""

import numpy as np
import pytest

import explorer
from explorer.synthetic import random_scene


def test_distance_zero_and_symmetric(rng):
    s = random_scene(50, rng=rng)
    G = explorer.estimate_fundamental(s.x1 + rng.normal(0, 1, s.x1.shape), s.x2, "normalized").F
    assert explorer.fundamental_distance(s.F, 3.0 * s.F, s.image_size, 5000, rng=1) < 1e-9
    d12 = explorer.fundamental_distance(s.F, G, s.image_size, 5000, rng=1)
    d21 = explorer.fundamental_distance(G, s.F, s.image_size, 5000, rng=1)
    assert d12 > 0 and d12 == d21


def test_distance_grows_with_the_error(rng):
    s = random_scene(100, rng=rng)
    ds = []
    for noise in (0.2, 1.0, 4.0):
        x1 = s.x1_true + np.random.default_rng(0).normal(0, noise, s.x1.shape)
        G = explorer.estimate_fundamental(x1, s.x2_true, "nonlinear").F
        ds.append(explorer.fundamental_distance(s.F, G, s.image_size, 5000, rng=1))
    assert ds[0] < ds[1] < ds[2]


def test_distance_is_in_pixels(rng):
    """A pure vertical offset of image 2 by 2 px moves every epipolar line of a
    horizontal-stereo F by 2 px: the distance is 2."""
    F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # x2^T F x1 = y1 - y2
    T = np.array([[1, 0, 0], [0, 1, 2.0], [0, 0, 1]])  # y2 -> y2 + 2
    G = np.linalg.inv(T).T @ F
    assert np.isclose(explorer.fundamental_distance(F, G, (640, 480), 4000, rng=0), 2.0)


def test_distance_sizes_and_errors(rng):
    F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    assert explorer.fundamental_distance(F, F, ((640, 480), (320, 240)), 100, rng=0) == pytest.approx(0, abs=1e-9)
    with pytest.raises(ValueError, match="image_size"):
        explorer.fundamental_distance(F, F, (0, 10))
    with pytest.raises(ValueError, match="F1"):
        explorer.fundamental_distance(np.zeros((2, 2)), F, (10, 10))
    far = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, -1e5]])  # lines y2 = y1 + 1e5: never inside
    with pytest.raises(ValueError, match="never cross"):
        explorer.fundamental_distance(far, F, (64, 48), 100, rng=0)


def test_frobenius_difference():
    F = np.diag([1.0, 1.0, 0.0])
    assert explorer.frobenius_difference(F, -2 * F) == 0
    assert explorer.frobenius_difference(F, np.diag([1.0, -1.0, 0.0])) == pytest.approx(np.sqrt(2))
