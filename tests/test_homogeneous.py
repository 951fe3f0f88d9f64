import numpy as np

from explorer.geometry.fundamental.design import Normalization, design_matrix
from explorer.geometry.homogeneous import apply_transform, enforce_rank2, hartley_transform, normalize_matrix


def test_sign_rule_and_unit_norm(rng):
    M = rng.normal(size=(20, 3, 3))
    N = normalize_matrix(M)
    assert np.allclose(np.linalg.norm(N.reshape(20, 9), axis=1), 1)
    flat = N.reshape(20, 9)
    assert np.all(flat[np.arange(20), np.argmax(np.abs(flat), axis=1)] > 0)
    assert np.allclose(normalize_matrix(-3.7 * M), N)


def test_hartley_transform_centres_and_scales(rng):
    x = rng.uniform(0, 1000, (50, 2))
    y = apply_transform(hartley_transform(x), x)
    assert np.allclose(y.mean(axis=0), 0, atol=1e-12)
    assert np.isclose(np.linalg.norm(y, axis=1).mean(), np.sqrt(2))


def test_rank2_is_closest(rng):
    F = rng.normal(size=(3, 3))
    G = enforce_rank2(F)
    s = np.linalg.svd(F, compute_uv=False)
    assert np.isclose(np.linalg.norm(F - G), s[2])
    assert np.linalg.matrix_rank(G) == 2


def test_design_matrix_matches_convention(rng):
    x1, x2, F = rng.normal(size=(5, 2)), rng.normal(size=(5, 2)), rng.normal(size=(3, 3))
    h1 = np.c_[x1, np.ones(5)]
    h2 = np.c_[x2, np.ones(5)]
    assert np.allclose(design_matrix(x1, x2) @ F.ravel(), np.einsum("ij,jk,ik->i", h2, F, h1))


def test_normalization_round_trip(rng):
    x1, x2 = rng.uniform(0, 500, (30, 2)), rng.uniform(0, 500, (30, 2))
    n = Normalization(x1, x2)
    F = rng.normal(size=(3, 3))
    assert np.allclose(n.denormalize(n.normalize(F)), F)
    Fn = rng.normal(size=(3, 3))
    # the algebraic residual is the same in both frames
    U, Un = design_matrix(x1, x2), design_matrix(n.x1, n.x2)
    assert np.allclose(U @ n.denormalize(Fn).ravel(), Un @ Fn.ravel())


def test_epipole_at_infinity_has_no_nan():
    from explorer.geometry.epipolar import epipole_pixels

    assert np.array_equal(epipole_pixels(np.array([1.0, 0.0, 0.0])), [np.inf, 0.0])
    assert np.array_equal(epipole_pixels(np.array([-1.0, 2.0, 0.0])), [-np.inf, np.inf])
    assert np.allclose(epipole_pixels(np.array([2.0, 4.0, 2.0])), [1.0, 2.0])
