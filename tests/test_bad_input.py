"""A caller's mistake raises ValueError naming the parameter; data that cannot determine F
returns a falsy failure with a reason."""

import threading
import warnings

import numpy as np
import pytest

import explorer
from explorer.synthetic import intrinsics, make_scene, random_scene, rotation


@pytest.fixture
def pts(rng):
    s = random_scene(40, rng=rng, noise=0.3)
    return s.x1, s.x2


@pytest.mark.parametrize(
    "x1, x2, match",
    [
        (np.zeros((10, 3)), np.zeros((10, 2)), "x1"),
        (np.zeros((10, 2)), np.zeros(10), "x2"),
        (np.zeros((10, 2)), np.zeros((9, 2)), "same length"),
        (np.full((10, 2), np.nan), np.zeros((10, 2)), "x1 contains NaN"),
        (np.zeros((10, 2)), np.full((10, 2), np.inf), "x2 contains NaN or inf"),
        ([["a", "b"]] * 10, np.zeros((10, 2)), "x1"),
        (np.zeros((5, 2)), np.zeros((5, 2)), "at least 8"),
    ],
)
def test_bad_arrays(x1, x2, match):
    with pytest.raises(ValueError, match=match):
        explorer.estimate_fundamental(x1, x2, "normalized")


@pytest.mark.parametrize(
    "method, options, match",
    [
        ("nope", {}, "method"),
        ("ransac", {"threshold": -1.0}, "threshold"),
        ("ransac", {"threshold": 0}, "threshold"),
        ("ransac", {"confidence": 1.5}, "confidence"),
        ("lmeds", {"n_samples": 0}, "n_samples"),
        ("lmeds", {"n_samples": 2.5}, "n_samples"),
        ("lmeds", {"buckets": 0}, "buckets"),
        ("lmeds", {"outlier_fraction": 1.0}, "outlier_fraction"),
        ("m_estimator", {"loss": "l1"}, "loss"),
        ("nonlinear", {"init": "lmeds"}, "init"),
        ("normalized", {"bogus": 1}, "bogus"),
        ("normalized", {"rank2": "yes"}, "rank2"),
        ("normalized", {"degeneracy_check": 1}, "degeneracy_check"),
        ("lmeds", {"progress": 3}, "progress"),
    ],
)
def test_bad_options(pts, method, options, match):
    with pytest.raises(ValueError, match=match):
        explorer.estimate_fundamental(*pts, method, **options)


def test_bad_rng(pts):
    with pytest.raises(ValueError, match="rng"):
        explorer.estimate_fundamental(*pts, "lmeds", rng="seed")


def test_seven_point_needs_seven(pts):
    assert explorer.estimate_fundamental(pts[0][:7], pts[1][:7], "seven_point")
    with pytest.raises(ValueError, match="at least 7"):
        explorer.estimate_fundamental(pts[0][:6], pts[1][:6], "seven_point")


@pytest.mark.parametrize("method", explorer.FUNDAMENTAL_METHODS)
def test_identical_points_fail_with_reason(method):
    x = np.tile([[10.0, 20.0]], (30, 1))
    r = explorer.estimate_fundamental(x, x + 1, method)
    assert not r and "coincide" in r.reason
    with pytest.raises(explorer.FailedEstimationError, match="coincide"):
        _ = r.F


def test_a_failure_behaves_under_hasattr_and_getattr():
    x = np.tile([[10.0, 20.0]], (30, 1))
    r = explorer.estimate_fundamental(x, x + 1)
    assert not hasattr(r, "F") and not hasattr(r, "H")
    assert getattr(r, "F", None) is None and getattr(r, "H", "none") == "none"
    with pytest.raises(RuntimeError, match="coincide"):  # as before: reading the model says why
        _ = r.H


@pytest.mark.parametrize("method", explorer.FUNDAMENTAL_METHODS)
def test_collinear_points_fail(method, rng):
    t = rng.uniform(0, 100, 30)
    x1 = np.c_[t, 2 * t + 3]
    x2 = rng.uniform(0, 100, (30, 2))
    r = explorer.estimate_fundamental(x1, x2, method)
    assert not r and "collinear" in r.reason


def _rotation_scene(rng, n=120):
    K = intrinsics(600.0, (640, 480))
    return make_scene(K, K, rotation([0.2, 1, 0], 0.2), np.zeros(3), n, rng=rng, noise=0.3)


@pytest.mark.parametrize("method", ["normalized", "nonlinear", "lmeds", "ransac", "m_estimator"])
def test_pure_rotation_fails(method, rng):
    s = _rotation_scene(rng)
    r = explorer.estimate_fundamental(s.x1, s.x2, method, rng=0)
    assert not r and "homography" in r.reason and "rotated" in r.reason


def _plane_scene(rng, n, off_plane=0):
    K = intrinsics(600.0, (640, 480))
    R, t = rotation([0.1, 1, 0.2], 0.15), np.array([0.5, 0.1, 0.05])
    s = make_scene(K, K, R, t, n, rng=rng, noise=0.3)
    # move all but off_plane points onto the plane z = 5 along their rays of camera 1
    X = s.X.copy()
    X[off_plane:] *= (5.0 / X[off_plane:, 2])[:, None]
    from explorer.synthetic import project

    x1, x2 = project(K, X), project(K, X @ R.T + t)
    return x1 + rng.normal(0, 0.3, x1.shape), x2 + rng.normal(0, 0.3, x2.shape)


def test_planar_scene_fails_and_almost_planar_warns(rng):
    x1, x2 = _plane_scene(rng, 150)
    r = explorer.estimate_fundamental(x1, x2, "lmeds", rng=0)
    assert not r and "planar" in r.reason
    x1, x2 = _plane_scene(rng, 150, off_plane=30)
    r = explorer.estimate_fundamental(x1, x2, "lmeds", rng=0)
    assert r and any("homography explains" in w for w in r.warnings)
    assert explorer.estimate_fundamental(x1, x2, "lmeds", rng=0, degeneracy_check=False).warnings == ()


def test_cancel_gives_a_failure_and_progress_is_reported(pts):
    seen = []
    r = explorer.estimate_fundamental(*pts, "lmeds", n_samples=1000, progress=lambda d, t: seen.append((d, t)))
    assert r and seen[-1] == (1000, 1000)
    ev = threading.Event()
    ev.set()
    r = explorer.estimate_fundamental(*pts, "lmeds", n_samples=1000, cancel=ev)
    assert not r and "cancelled" in r.reason


def _complex(a):
    return np.asarray(a, float) * (1 + 0j)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda s: explorer.estimate_fundamental(_complex(s.x1), s.x2, "normalized"), "x1"),
        (lambda s: explorer.estimate_fundamental(s.x1, _complex(s.x2), "opencv_8point"), "x2"),
        (lambda s: explorer.epipolar_lines(_complex(s.F), s.x1), "F"),
        (lambda s: explorer.symmetric_residuals(s.F, _complex(s.x1), s.x2), "x1"),
        (lambda s: explorer.covariance_analytic(_complex(s.F), s.x1, s.x2), "F"),
        (lambda s: explorer.estimate_homography(s.x1, _complex(s.x2)), "x2"),
        (
            lambda s: explorer.estimate_homography(s.x1[:2], s.x2[:2], _complex(np.ones((3, 3))), np.ones((3, 3))),
            "lines1",
        ),
        (lambda s: explorer.estimate_homography(lines1=np.ones((4, 4)), lines2=_complex(np.ones((4, 4)))), "lines2"),
        (lambda s: explorer.decompose_homography(_complex(np.eye(3))), "A"),
        (lambda s: explorer.decompose_pixel_homography(np.eye(3), _complex(s.K1), s.K2), "K1"),
        (lambda s: explorer.triangulate(_complex(s.K1 @ np.eye(3, 4)), s.K2 @ np.c_[s.R, s.t], s.x1, s.x2), "P1"),
    ],
)
def test_complex_input_is_refused_never_truncated(call, name):
    s = random_scene(30, rng=np.random.default_rng(4), noise=0.3)
    with pytest.raises(ValueError, match=rf"{name} must be .*real numbers, got complex"):
        call(s)


@pytest.mark.parametrize(
    "call",
    [
        lambda s, k: explorer.estimate_fundamental(s.x1 * k, s.x2 * k, "normalized"),
        lambda s, k: explorer.estimate_homography(s.x1 * k, s.x2 * k, method="dlt"),
        lambda s, k: explorer.triangulate(s.K1 @ np.eye(3, 4), s.K2 @ np.c_[s.R, s.t], s.x1 * k, s.x2 * k, "optimal"),
        lambda s, k: explorer.covariance_analytic(s.F, s.x1 * k, s.x2 * k),
    ],
)
def test_coordinates_beyond_any_image_are_a_callers_mistake(call):
    """1e150 px is no pixel: ValueError naming x1 (it used to be a LinAlgError)."""
    s = random_scene(30, rng=np.random.default_rng(4), noise=0.3)
    with pytest.raises(ValueError, match=r"x1 has a coordinate of .* beyond the 1e\+08 px"):
        call(s, 1e150)


@pytest.mark.parametrize("scale", [1e300, 1e-300, -1e300])
def test_decomposition_is_the_same_at_any_scale(scale):
    R, n = rotation([0.1, 1, 0.2], 0.3), np.array([0.1, -0.2, -1.0]) / np.linalg.norm([0.1, -0.2, -1.0])
    A = explorer.planar.compose_homography(R, np.array([0.3, 0.1, 0.05]), n, -2.0)
    unit, scaled = explorer.decompose_homography(A), explorer.decompose_homography(A * scale)
    assert unit and scaled and scaled.case == unit.case and len(scaled) == len(unit) == 8
    for a, b in zip(unit.candidates, scaled.candidates):
        assert np.allclose(a.R, b.R, atol=1e-12) and np.allclose(a.t_over_d, b.t_over_d, atol=1e-12)
        assert np.allclose(a.n, b.n, atol=1e-12) and np.isclose(b.scale, a.scale * scale, rtol=1e-12)
    assert np.allclose(scaled.singular_values, unit.singular_values * abs(scale), rtol=1e-12)
    assert not explorer.decompose_homography(np.zeros((3, 3)))


def test_covariance_refuses_what_is_no_fundamental_matrix(pts):
    with pytest.raises(ValueError, match="F must be a fundamental matrix"):
        explorer.covariance_analytic(np.zeros((3, 3)), *pts)
    with pytest.raises(ValueError, match="estimator must be callable"):
        explorer.covariance_monte_carlo(explorer.estimate_fundamental(*pts, "normalized").F, *pts, "normalized")


@pytest.mark.parametrize("method", ["usac", "lmeds", "normalized", *explorer.ANCHOR_METHODS])
def test_read_only_arrays_are_taken_without_a_warning(method):
    # the app holds its matches read-only; torch.from_numpy warned on them (kornia_ransac)
    x1, x2 = explorer.load_pair("corridor").tentative()
    x1, x2 = x1.copy(), x2.copy()
    x1.flags.writeable = x2.flags.writeable = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert explorer.estimate_fundamental(x1, x2, method, rng=0)


@pytest.mark.slow
def test_every_f_and_h_result_shares_one_interface():
    x1, x2 = explorer.load_pair("corridor").tentative()
    coincident = np.tile([[10.0, 20.0]], (30, 1))
    for estimate, kind, name in (
        (explorer.estimate_fundamental, "fundamental", "F"),
        (explorer.estimate_homography, "homography", "H"),
    ):
        r = estimate(x1, x2, rng=0, threshold=3.0)
        assert r and r.model_kind == kind and r.model is getattr(r, name)
        assert r.options["threshold"] == 3.0 and isinstance(r.info, dict) and r.elapsed > 0
        assert isinstance(r.warnings, tuple) and r.method == "usac"
        failed = estimate(coincident, coincident + 1)
        assert not failed and failed.model_kind == kind and failed.reason
        assert getattr(failed, "model", None) is None
