"""The 36-map parameterization (review 3.4.2) and the derivatives of the criteria."""

import itertools

import numpy as np
import pytest

from explorer.geometry.epipolar import epipoles
from explorer.geometry.fundamental.criteria import epipolar_criterion, gradient_criterion
from explorer.geometry.fundamental.parameterization import Map, choose_map, from_params, map_criterion, to_params
from explorer.geometry.fundamental.reprojection import reprojection_criterion
from explorer.geometry.homogeneous import to_homogeneous
from tests.conftest import f_error

ALL_MAPS = [Map(i, j, k) for i, j, k in itertools.product(range(3), range(3), range(4))]


def _rank2(rng):
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
    return U @ np.diag([1.0, rng.uniform(0.2, 1.0), 0.0]) @ Vt


def test_36_maps():
    assert len(set(ALL_MAPS)) == 36


@pytest.mark.parametrize("m", ALL_MAPS)
def test_round_trip_every_map(m, rng):
    F = _rank2(rng)
    p = to_params(F, m)
    assert p.shape == (7,)
    G = from_params(p, m)
    assert np.linalg.matrix_rank(G, tol=1e-10) == 2
    assert f_error(G, F) < 1e-9
    e1, e2 = epipoles(G)
    assert np.allclose(G @ e1, 0, atol=1e-12) and np.allclose(e2 @ G, 0, atol=1e-12)


@pytest.mark.parametrize("m", ALL_MAPS[::5])
def test_parameter_jacobian_matches_finite_differences(m, rng):
    p = to_params(_rank2(rng), m)
    _, J = from_params(p, m, jacobian=True)
    h = 1e-6
    Jn = np.stack([(from_params(p + h * e, m) - from_params(p - h * e, m)).ravel() / (2 * h) for e in np.eye(7)], 1)
    assert np.allclose(J, Jn, atol=1e-7)


def test_map_criterion_picks_largest_epipole_components(rng):
    for _ in range(50):
        F = _rank2(rng)
        e1, e2 = epipoles(F)
        m = choose_map(F)
        assert m.j0 == np.argmax(np.abs(e1)) and m.i0 == np.argmax(np.abs(e2))
        # the literal criterion of the review, from the 2x2 block
        i1, i2 = [i for i in range(3) if i != m.i0]
        j1, j2 = [j for j in range(3) if j != m.j0]
        F = F / np.linalg.norm(F)
        a, b, c, d = F[i1, j1], F[i1, j2], F[i2, j1], F[i2, j2]
        lit = (a * d - b * c) ** 2 * np.linalg.norm(e1) / abs(e1[m.j0]) * np.linalg.norm(e2) / abs(e2[m.i0])
        assert np.isclose(lit, map_criterion(F)[m.i0, m.j0])


@pytest.mark.parametrize("criterion", [epipolar_criterion, gradient_criterion, reprojection_criterion])
def test_criterion_jacobians_match_finite_differences(criterion, scene):
    m = choose_map(scene.F)
    p = to_params(scene.F, m)
    x1h, x2h = to_homogeneous(scene.x1[:30]), to_homogeneous(scene.x2[:30])

    def res(q):
        F, dF = from_params(q, m, jacobian=True)
        return criterion(F, dF, x1h, x2h)

    r, J = res(p)
    h = 1e-6 * np.maximum(np.abs(p), 1e-3)
    Jn = np.stack([(res(p + hk * e)[0] - res(p - hk * e)[0]) / (2 * hk) for hk, e in zip(h, np.eye(7))], 1)
    assert np.allclose(J, Jn, rtol=1e-3, atol=1e-5 * np.abs(Jn).max())


def test_map_switch_happens_when_the_epipole_moves_into_the_image(rng):
    """Forward motion (epipole inside the image, the homogeneous component largest),
    started from a sideways motion (epipole far right, x component largest): the
    minimization must change maps on the way and still reach the truth."""
    from explorer.geometry.fundamental.criteria import epipolar_criterion
    from explorer.geometry.fundamental.design import Normalization
    from explorer.geometry.fundamental.nonlinear import refine
    from explorer.synthetic import fundamental_from_motion, intrinsics, make_scene, rotation

    K, R = intrinsics(500.0, (640, 480)), rotation([0, 1, 0], 0.05)
    s = make_scene(K, K, R, np.array([0.05, 0.02, 1.0]), 150, rng=rng, noise=0.3, depth=(3, 10))
    for t0 in ([1, 0, 0.3], [1, 0.2, 0.5]):
        F0 = fundamental_from_motion(K, K, R, np.array(t0, float))
        assert choose_map(Normalization(s.x1, s.x2).normalize(F0)).j0 != 2
        ref = refine(s.x1, s.x2, F0, epipolar_criterion, norm=Normalization(s.x1, s.x2))
        assert ref.lm.switches >= 1 and ref.map.j0 == 2
        assert f_error(ref.F, s.F) < 5e-3
