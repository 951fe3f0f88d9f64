"""Fuzzing the reconstruction: triangulation (every method), the cameras of F, E, a basis
and a plane, reconstruct and reconstruct_matches, point and motion covariances. See the
coverage table in tests/test_fuzz.py."""

import numpy as np
import pytest
from fuzz_strategies import (
    assert_failure,
    assert_finite,
    assert_unit,
    coords,
    finite,
    fuzz,
    hostile,
    intrinsics,
    matches,
    matrix3,
    rank2_F,
    refuses,
)
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.geometry.homogeneous import normalize_matrix
from explorer.pipeline import reconstruct_matches
from explorer.reconstruction import (
    cameras_from_fundamental,
    choose_motion,
    fundamental_from_cameras,
    metric_cameras,
    metric_upgrade,
    motions_from_essential,
)
from explorer.reconstruction.model import reconstruct
from explorer.reconstruction.uncertainty import motion_covariance
from explorer.synthetic import random_scene

K0 = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
SCENE = random_scene(12, rng=np.random.default_rng(7), noise=0.0)
P1, P2 = SCENE.K1 @ np.eye(3, 4), SCENE.K2 @ np.c_[SCENE.R, SCENE.t]

cameras = st.one_of(
    arrays(np.float64, (3, 4), elements=finite),
    arrays(np.float64, (3, 4), elements=st.floats(-1e150, 1e150)),
    st.just(np.c_[np.eye(3), np.zeros(3)]),
    st.just(np.zeros((3, 4))),
)


def _check_triangulation(tri, n):
    assert tri.X.shape == (n, 4) and tri.points.shape == (n, 3)
    assert tri.at_infinity.shape == (n,) and tri.in_front.shape == (n, 2)
    assert_finite(tri.X, tri.points)
    assert not np.any(np.isnan(tri.reprojection_errors))
    assert np.all(np.isfinite(tri.points[~tri.at_infinity]))


@pytest.mark.slow
@pytest.mark.parametrize("method", explorer.TRIANGULATION_METHODS)
@fuzz(30)
@given(P1=cameras, P2=cameras, data=matches(n_min=1, n_max=15))
def test_triangulation_on_any_cameras(method, P1, P2, data):
    tri = refuses(lambda: explorer.triangulate(P1, P2, *data, method))
    if tri is not None:
        _check_triangulation(tri, len(data[0]))


@pytest.mark.parametrize("method", explorer.TRIANGULATION_METHODS)
@fuzz(20)
@given(scale=st.sampled_from([1.0, 1e-150, 1e150, 1e300]), data=matches(n_min=1, n_max=10))
def test_triangulation_at_any_coordinate_scale(method, scale, data):
    x1, x2 = data[0] * scale, data[1] * scale
    if not (np.isfinite(x1).all() and np.isfinite(x2).all()):
        return
    tri = refuses(lambda: explorer.triangulate(P1, P2, x1, x2, method))
    if tri is not None:
        _check_triangulation(tri, len(x1))


@fuzz(60)
@given(F=st.one_of(rank2_F(), matrix3()))
def test_cameras_of_F_are_finite_or_refused(F):
    c = refuses(lambda: cameras_from_fundamental(F))
    if c is None:
        return
    assert_finite(c.P1, c.P2)
    G, Fn = fundamental_from_cameras(c.P1, c.P2), normalize_matrix(F)
    assert min(np.linalg.norm(G - Fn), np.linalg.norm(G + Fn)) < 1e-5  # the pair is one of F's


@fuzz(40)
@given(P1=cameras, P2=cameras)
def test_fundamental_of_any_cameras(P1, P2):
    F = refuses(lambda: fundamental_from_cameras(P1, P2))
    if F is not None:
        assert_unit(F)


@fuzz(40)
@given(E=st.one_of(matrix3(), matrix3(st.floats(-1e300, 1e300))), data=matches(n_min=1, n_max=10))
def test_motions_of_any_essential_matrix(E, data):
    ms = refuses(lambda: motions_from_essential(E))
    if ms is None:
        return
    assert len(ms) == 4
    for R, t in ms:
        assert_finite(R, t)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(R), 1.0)
    out = refuses(lambda: choose_motion(E, *data))
    if out is not None:
        R, t, counts = out
        assert_finite(R, t)
        assert len(counts) == 4 and all(0 <= c <= len(data[0]) for c in counts)


@fuzz(60)
@given(F=rank2_F(), K1=intrinsics(), K2=intrinsics(), data=matches(n_min=1, n_max=10))
def test_metric_cameras_refuse_bad_intrinsics(F, K1, K2, data):
    c = refuses(lambda: metric_cameras(F, K1, K2, *data))
    if c is None:
        return
    assert_finite(c.P1, c.P2, c.R, c.t)
    T = metric_upgrade(cameras_from_fundamental(F), c)
    assert_unit(T, (4, 4))


@fuzz(60)
@given(
    F=st.one_of(rank2_F(), matrix3()),
    data=matches(n_min=1, n_max=12),
    calibrated=st.sampled_from([None, "good", "bad"]),
    K=intrinsics(),
    method=st.sampled_from(explorer.TRIANGULATION_METHODS),
)
def test_reconstruct_is_finite_or_refused(F, data, calibrated, K, method):
    ks = {} if calibrated is None else {"K1": K0 if calibrated == "good" else K, "K2": K}
    r = refuses(lambda: reconstruct(F, *data, method=method, **ks))
    if r is None:
        return
    n = len(data[0])
    assert r.points.shape == (n, 3) and r.valid.shape == (n,) and r.colors.shape == (n, 3)
    assert_finite(r.X, r.points, r.cameras.P1, r.cameras.P2)
    assert np.all(np.isfinite(r.reprojection_errors[r.valid]))
    if r.to_metric is not None:
        assert_finite(r.to_metric)


def test_reconstruct_names_a_singular_K():
    F = explorer.estimate_fundamental(SCENE.x1, SCENE.x2, "normalized").F
    for K1, K2, name in ((np.zeros((3, 3)), K0, "K1"), (K0, np.diag([1.0, 1.0, 0.0]), "K2")):
        with pytest.raises(ValueError, match=name):
            reconstruct(F, SCENE.x1, SCENE.x2, K1=K1, K2=K2)


@fuzz(25)
@given(
    data=matches(n_min=8, n_max=30),
    estimate=st.sampled_from(["normalized", "lmeds", "ransac"]),
    calibrated=st.booleans(),
    planes=st.booleans(),
    image=st.sampled_from([None, "grey", "rgb16", "float"]),
)
@pytest.mark.slow
def test_reconstruct_matches_is_finite_or_a_failure(data, estimate, calibrated, planes, image):
    x1, x2 = data
    pixels = {
        None: None,
        "grey": np.zeros((5, 7), np.uint8),
        "rgb16": np.full((4, 4, 3), 65535, np.uint16),
        "float": np.ones((3, 3)),
    }[image]
    ks = {"K1": K0, "K2": K0} if calibrated else {}
    r = refuses(
        lambda: reconstruct_matches(x1, x2, estimate, image1=pixels, image_sizes=((640, 480),) * 2, planes=planes, **ks)
    )
    if r is None:
        return
    if not r:
        return assert_failure(r)
    assert_finite(r.points, r.X, r.F)
    assert not np.any(np.isnan(r.covariances))  # inf: a point whose depth the rays leave free
    if r.F_cov is not None:
        assert_finite(r.F_cov)
    if r.motion_cov is not None:
        assert_finite(r.motion_cov)
    for q in r.planes:
        assert_finite(q.normal, q.polygon)


@fuzz(40)
@given(F=rank2_F(), C=arrays(np.float64, (9, 9), elements=st.floats(-1, 1)), K1=intrinsics(), K2=intrinsics())
def test_motion_covariance_is_finite_or_refused(F, C, K1, K2):
    c = refuses(lambda: metric_cameras(F, K0, K0, SCENE.x1, SCENE.x2))
    R, t = (np.eye(3), np.array([1.0, 0, 0])) if c is None else (c.R, c.t)
    M = refuses(lambda: motion_covariance(F, C @ C.T, K1, K2, R, t))
    if M is not None:
        assert M.shape == (6, 6)
        assert_finite(M)


@fuzz(40)
@given(a=hostile, b=hostile, K=intrinsics(), F=matrix3())
def test_reconstruction_entry_points_reject_or_answer(a, b, K, F):
    calls = [
        lambda: explorer.triangulate(np.c_[np.eye(3), np.zeros(3)], np.c_[np.eye(3), np.ones(3)], a, b),
        lambda: reconstruct(F, a, b),
        lambda: reconstruct(F, a, b, K1=K, K2=K),
        lambda: reconstruct_matches(a, b, "normalized"),
        lambda: metric_cameras(F, K, K, a, b),
        lambda: choose_motion(F, a, b),
        lambda: cameras_from_fundamental(a),
        lambda: fundamental_from_cameras(a, b),
    ]
    for call in calls:
        refuses(call)


@pytest.mark.slow
@fuzz(12)
@given(data=matches(n_min=9, n_max=20), method=st.sampled_from(["normalized", "lmeds"]))
def test_monte_carlo_covariance_is_finite_or_refused(data, method):
    x1, x2 = data
    r = explorer.estimate_fundamental(x1, x2, "normalized")
    if not r:
        return

    def estimator(a, b):
        return explorer.estimate_fundamental(a, b, method, rng=0).F

    c = refuses(lambda: explorer.covariance_monte_carlo(r.F, x1, x2, estimator, sigma=0.5, n_trials=3, rng=0))
    if c is None:
        return
    if not c:
        return assert_failure(c)
    assert_finite(c.cov_F, c.cov_params)
    assert np.isfinite(c.sigma)


def test_monte_carlo_refuses_an_estimator_that_is_not_callable():
    r = explorer.estimate_fundamental(SCENE.x1, SCENE.x2, "normalized")
    with pytest.raises(ValueError, match="estimator"):
        explorer.covariance_monte_carlo(r.F, SCENE.x1, SCENE.x2, "normalized", n_trials=4, rng=0)


@fuzz(30)
@given(
    F=st.one_of(rank2_F(), matrix3()),
    cov=arrays(np.float64, (9, 9), elements=st.floats(-1, 1)),
    x=arrays(np.float64, 2, elements=coords),
    from_image=st.sampled_from([1, 2]),
    confidence=st.sampled_from([0.5, 0.95, 0.999999]),
)
def test_epipolar_band_is_finite_or_refused(F, cov, x, from_image, confidence):
    band = refuses(lambda: explorer.epipolar_band(F, cov @ cov.T, x, from_image=from_image, confidence=confidence))
    if band is None:
        return
    up, lo = band.boundary((640, 480), 20)
    assert not np.any(np.isnan(up)) and not np.any(np.isnan(lo))


# Found by the properties above with EXPLORER_FUZZ_SCALE=8 (too rare for the default budget),
# kept as fixed cases: each must give a valid triangulation or a ValueError, no RuntimeWarning.


@pytest.mark.parametrize("method", explorer.TRIANGULATION_METHODS)
def test_triangulation_of_a_tiny_coordinate_on_identical_cameras(method):
    P = np.c_[np.eye(3), np.zeros(3)]
    tri = refuses(lambda: explorer.triangulate(P, P, [[1e-300, 0.0]], [[1e-300, 0.0]], method))
    if tri is not None:
        _check_triangulation(tri, 1)


@pytest.mark.parametrize("method", explorer.TRIANGULATION_METHODS)
def test_reconstruct_at_the_epipole_of_a_nearly_degenerate_F(method):
    F = np.array([[1.0, -3.2e-163, -3.2e-163], [3.2e-163, 0.5, 0.5], [3.2e-163, 0.5, 0.5]])
    r = refuses(lambda: reconstruct(F, [[0.0, 0.0]], [[0.0, 0.0]], method=method))
    if r is not None:
        assert_finite(r.points, r.X)
