"""Property-based tests: random and hostile arrays never give NaN, a crash or a hang."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.geometry.fundamental.compare import fundamental_distance

FAST = [m for m in explorer.FUNDAMENTAL_METHODS if m not in ("reprojection",)]

coords = st.one_of(
    st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, 1.0, -1.0, 1e-9, 511.0, 1e4]),
)


@st.composite
def matches(draw, n_min=8, n_max=40):
    n = draw(st.integers(n_min, n_max))
    x1 = draw(arrays(np.float64, (n, 2), elements=coords))
    kind = draw(st.sampled_from(["random", "copy", "shift", "dupes"]))
    if kind == "copy":
        x2 = x1.copy()
    elif kind == "shift":
        x2 = x1 + draw(st.floats(-50, 50))
    else:
        x2 = draw(arrays(np.float64, (n, 2), elements=coords))
    if kind == "dupes":
        x1[: n // 2] = x1[0]
    return x1, x2


def _check(r, n):
    if r:
        assert r.F.shape == (3, 3) and np.all(np.isfinite(r.F))
        assert np.isclose(np.linalg.norm(r.F), 1.0)
        assert r.residuals.shape == (n,) and np.all(np.isfinite(r.residuals))
        assert r.inliers.shape == (n,) and r.inliers.dtype == bool
        assert all(np.all(np.isfinite(e)) or np.any(np.isinf(e)) for e in r.epipole_pixels)
        assert not np.any(np.isnan(np.concatenate(r.epipole_pixels)))
    else:
        assert isinstance(r.reason, str) and r.reason


@pytest.mark.parametrize("method", FAST)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=matches())
def test_estimators_never_give_garbage(method, data):
    x1, x2 = data
    r = explorer.estimate_fundamental(x1, x2, method, rng=0, **({"n_samples": 30} if method == "lmeds" else {}))
    _check(r, len(x1))


@settings(max_examples=10, deadline=None)
@given(data=matches(n_max=15))
def test_reprojection_never_gives_garbage(data):
    _check(explorer.estimate_fundamental(*data, "reprojection"), len(data[0]))


@settings(max_examples=30, deadline=None)
@given(
    arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)),
    arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)),
)
def test_distance_is_finite_or_refuses(F1, F2):
    try:
        d = fundamental_distance(F1, F2, (100, 80), n_samples=200, rng=0)
    except ValueError:
        return
    assert np.isfinite(d) and d >= 0


@settings(max_examples=40, deadline=None)
@given(data=matches(n_min=9))
def test_uncertainty_is_finite_wherever_F_is(data):
    x1, x2 = data
    r = explorer.estimate_fundamental(x1, x2, "normalized")
    if not r:
        return
    c = explorer.covariance_analytic(r.F, x1, x2)
    assert np.all(np.isfinite(c.cov_F)) and np.all(np.isfinite(c.cov_params)) and np.isfinite(c.sigma)
    band = explorer.epipolar_band(r.F, c.cov_F, x1[0])
    up, lo = band.boundary((640, 480), 30)
    assert np.all(np.isfinite(up)) and np.all(np.isfinite(lo))


hostile = st.one_of(
    arrays(np.float64, st.tuples(st.integers(0, 6), st.integers(0, 4)), elements=st.floats(allow_nan=True)),
    st.just([[1, 2], [3, "x"]]),
    st.just(None),
    st.just(np.full((5, 2), np.inf)),
)


@settings(max_examples=60, deadline=None)
@given(a=hostile, b=hostile)
def test_public_helpers_reject_or_answer(a, b):
    F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    calls = [
        lambda: explorer.symmetric_residuals(F, a, b),
        lambda: explorer.sampson_residuals(F, a, b),
        lambda: explorer.epipolar_lines(F, a),
        lambda: explorer.epipolar_rms(F, a, b),
        lambda: explorer.epipoles(a),
        lambda: explorer.frobenius_difference(a, F),
        lambda: explorer.estimate_fundamental(a, b, "normalized"),
        lambda: explorer.covariance_analytic(F, a, b),
    ]
    for call in calls:
        try:
            out = call()
        except ValueError:
            continue
        for arr in out if isinstance(out, tuple) else (out,):
            if isinstance(arr, np.ndarray):
                assert not np.any(np.isnan(arr))


@st.composite
def rank2_F(draw):
    """A random rank-2 F (any scale): the product of two random 3 x 3 with one singular value dropped."""
    A = draw(arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)))
    U, s, Vt = np.linalg.svd(A + np.eye(3) * draw(st.floats(0.1, 5)))
    return U @ np.diag([s[0], max(s[1], 1e-3 * s[0]), 0.0]) @ Vt


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(F=rank2_F(), size=st.tuples(st.integers(2, 4000), st.integers(2, 4000)))
def test_basis_cameras_are_finite_or_a_failure(F, size):
    from explorer.reconstruction.cameras import cameras_from_basis

    c = cameras_from_basis(F, image_size=size)
    if c:
        assert np.isfinite(c.P1).all() and np.isfinite(c.P2).all()
        assert np.isfinite(c.basis[0]).all() and np.isfinite(c.basis[1]).all()
    else:
        assert c.reason


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pts=arrays(np.float64, (12, 3), elements=st.floats(-1e3, 1e3, allow_nan=False)),
    sigma=st.floats(1e-3, 10),
    data=st.data(),
)
def test_point_covariances_and_plane_patches_never_nan(pts, sigma, data):
    from explorer.reconstruction.model import plane_patches
    from explorer.reconstruction.uncertainty import ellipsoid_axes, point_covariances

    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    P1, P2 = K @ np.eye(3, 4), K @ np.c_[np.eye(3), [1.0, 0, 0]]
    C = point_covariances(P1, P2, pts, sigma)
    assert not np.isnan(C).any()
    lengths, dirs = ellipsoid_axes(C)
    assert not np.isnan(lengths).any() and not np.isnan(dirs).any()
    labels = np.asarray(data.draw(st.lists(st.integers(0, 3), min_size=12, max_size=12)))
    for q in plane_patches(pts, labels):
        assert np.isfinite(q.normal).all() and np.isfinite(q.polygon).all() and np.isfinite(q.offset)
        assert abs(np.linalg.norm(q.normal) - 1) < 1e-9
