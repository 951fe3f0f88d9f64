"""Fuzzing the piecewise-planar engine: homographies (points, lines, segments, every method),
the Kalman filter, decomposition and pruning, section 6's choices, plane growing in both
modes and the grid calibration. See the coverage table in tests/test_fuzz.py."""

import numpy as np
import pytest
from fuzz_strategies import (
    assert_failure,
    assert_finite,
    assert_unit,
    check_homography,
    coords,
    finite,
    fuzz,
    hostile,
    intrinsics,
    matches,
    matrix3,
    refuses,
    segments,
)
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.kalman.homography import kalman_homography, prior_from_motion, vertical_axis_covariance
from explorer.planar import (
    by_known_angle,
    by_second_plane,
    by_third_view,
    compose_homography,
    fundamental_from_plane_motion,
    points_from_line_match,
)
from explorer.reconstruction.plane_cameras import cameras_from_plane

K0 = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])


@st.composite
def primitives(draw):
    """Points, and lines as homogeneous (M, 3) or segments (M, 4), at least 4 in all mostly."""
    x1, x2 = draw(matches(n_min=0, n_max=20))
    s1, s2 = draw(segments(m_max=6))
    form = draw(st.sampled_from(["none", "segments", "lines"]))
    if form == "none":
        return x1, x2, None, None
    if form == "lines":
        s1, s2 = s1[:, :3], s2[:, :3]
    return x1, x2, s1, s2


@pytest.mark.slow
@pytest.mark.parametrize("method", explorer.HOMOGRAPHY_METHODS)
@fuzz(25)
@given(data=primitives())
def test_homography_estimators_never_give_garbage(method, data):
    x1, x2, l1, l2 = data
    opts = {"max_iter": 50} if method in ("ransac", "lmeds") else {}
    r = refuses(lambda: explorer.estimate_homography(x1, x2, l1, l2, method=method, rng=0, **opts))
    if r is not None:
        check_homography(r, len(x1), 0 if l1 is None else len(l1))


@fuzz(30)
@given(data=primitives(), gate=st.sampled_from([None, 0.5, 0.99]), equation=st.sampled_from(["auto", "eq6"]))
def test_kalman_homography_never_gives_garbage(data, gate, equation):
    x1, x2, l1, l2 = data
    r = refuses(lambda: kalman_homography(x1, x2, l1, l2, confidence=gate, line_equation=equation))
    if r is None:
        return
    if not r:
        return assert_failure(r)
    assert_unit(r.A)
    assert_finite(r.cov_A, r.a_normalized, r.S_normalized)
    if r.params is not None:
        assert_finite(r.params, r.cov_params)
    assert r.point_inliers.shape == (len(x1),)


@fuzz(30)
@given(
    R_angle=st.floats(-3, 3),
    t=arrays(np.float64, 3, elements=finite),
    n=arrays(np.float64, 3, elements=finite),
    d=st.one_of(finite, st.just(0.0)),
    c=st.floats(0, 10),
)
def test_prior_from_motion_is_finite_or_refuses(R_angle, t, n, d, c):
    R = np.array([[np.cos(R_angle), -np.sin(R_angle), 0], [np.sin(R_angle), np.cos(R_angle), 0], [0, 0, 1]])
    C = vertical_axis_covariance(c, c + 1.0)
    p = refuses(lambda: prior_from_motion(R, t, n, d, C, np.eye(3) * c, np.eye(3) * c, c, K=K0))
    if p is not None:
        assert_finite(p.a, p.S, p.A)


matrices = st.one_of(
    matrix3(),
    matrix3(st.floats(-1e300, 1e300)),
    matrix3(st.floats(-1e-300, 1e-300)),
    matrix3().map(lambda A: A * 1e300),
    matrix3().map(lambda A: A * 1e-300),
    st.floats(-3, 3).map(
        lambda a: np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ),  # pure rotations: a triple singular value
)


@fuzz(40)
@given(
    seg=arrays(np.float64, 4, elements=coords),
    x=arrays(np.float64, 2, elements=coords),
    sigma=st.sampled_from([-1.0, 0.0, 1e-300, 1.0, np.inf]),
    A=matrices,
    r=arrays(np.float64, 3, elements=st.floats(-10, 10)),
)
def test_kalman_helpers_reject_or_answer(seg, x, sigma, A, r):
    from explorer.kalman import homography as kh

    line = refuses(lambda: kh.line_from_segment(seg, sigma=sigma))
    if line is not None:
        assert_finite(*line)
    m = refuses(lambda: kh.point_measurement(x, x + 1.0, sigma=sigma))
    if m is not None:
        assert_finite(m.x, m.cov)
    a = refuses(lambda: kh.matrix_to_params(A))
    if a is not None:
        assert_finite(a, kh.params_to_matrix(a))
    assert_finite(kh.rotation_derivatives(r))
    Hm = refuses(lambda: kh.homography_from_motion(np.eye(3), r, r[::-1], 1.0, K=K0))
    if Hm is not None:
        assert_finite(Hm)


def _check_decomposition(dec):
    if not dec:
        return assert_failure(dec)
    assert dec.case in ("distinct", "double", "triple")
    assert_finite(dec.singular_values, dec.U, dec.V)
    assert np.isfinite(dec.scale)
    for c in dec.candidates:
        assert_finite(c.R, c.t_over_d, c.t)
        assert np.allclose(c.R @ c.R.T, np.eye(3), atol=1e-6)
        if c.n is not None:
            assert_finite(c.n)
            assert np.isclose(np.linalg.norm(c.n), 1.0)


@fuzz(80)
@given(A=matrices, x=arrays(np.float64, (5, 2), elements=st.floats(-2, 2)))
def test_decomposition_and_pruning_are_finite_at_any_scale(A, x):
    dec = refuses(lambda: explorer.decompose_homography(A))
    if dec is None:
        return
    _check_decomposition(dec)
    if not dec:
        return
    pr = explorer.prune(dec, x, x + 0.01)
    assert len(pr.verdicts) == len(dec.candidates)
    assert all(isinstance(v.reason, str) and v.reason for v in pr.verdicts)
    assert pr.ambiguous == (len(pr.remaining) > 1)


@fuzz(40)
@given(H=matrix3(), K1=intrinsics(), K2=intrinsics())
def test_pixel_decomposition_refuses_bad_intrinsics(H, K1, K2):
    dec = refuses(lambda: explorer.decompose_pixel_homography(H, K1, K2))
    if dec is not None:
        _check_decomposition(dec)


@fuzz(30)
@given(
    R=matrix3(st.floats(-1, 1)),
    t=arrays(np.float64, 3, elements=finite),
    n=arrays(np.float64, 3, elements=finite),
    d=finite,
)
def test_compose_homography_is_finite_or_refuses(R, t, n, d):
    A = refuses(lambda: compose_homography(R, t, n, d))
    if A is not None:
        assert_finite(A)


@fuzz(30)
@given(R=matrix3(st.floats(-1, 1)), t=arrays(np.float64, 3, elements=finite), K1=intrinsics(), K2=intrinsics())
@example(R=np.eye(3), t=np.zeros(3), K1=K0, K2=K0)
def test_plane_motion_F_is_finite_or_refused(R, t, K1, K2):
    F = refuses(lambda: fundamental_from_plane_motion(R, t, K1, K2))
    if F is not None:
        assert_unit(F)


@fuzz(30)
@given(A=matrices, B=matrices, x=arrays(np.float64, (4, 2), elements=st.floats(-1, 1)), angle=st.floats(-7, 7))
def test_section6_choices_are_reasoned(A, B, x, angle):
    da, db = refuses(lambda: explorer.decompose_homography(A)), refuses(lambda: explorer.decompose_homography(B))
    if not da or not db:
        return
    pa, pb = explorer.prune(da, x), explorer.prune(db, x)
    for choose in (by_second_plane, by_third_view):
        c = choose(pa, pb)
        assert isinstance(c.reason, str) and c.reason
        if c:
            assert np.all([np.isfinite(s.total) or s.total == np.inf for s in c.scores])
    lines = np.c_[x[:2], np.ones(2)]
    c = refuses(lambda: by_known_angle(pa, lines, lines, angle))
    if c is not None:
        assert isinstance(c.reason, str) and c.reason


@fuzz(40)
@given(F=matrix3(), seg=arrays(np.float64, 4, elements=coords), line=arrays(np.float64, 3, elements=coords))
@example(F=np.zeros((3, 3)), seg=np.zeros(4), line=np.zeros(3))
def test_points_from_line_match_are_finite_or_none(F, seg, line):
    out = refuses(lambda: points_from_line_match(F, seg, line))
    if out is not None:
        assert_finite(*out)


def _check_growth(g, n, max_planes):
    assert g, getattr(g, "reason", "")
    assert g.labels.shape == (n,) and g.labels.dtype.kind == "i"
    assert len(g.planes) <= max_planes
    assert set(np.unique(g.labels)) <= {0, *(p.label for p in g.planes)}
    for p in g.planes:
        assert_unit(p.H)
        assert_finite(p.cov, p.H_cov)
        assert np.all(g.labels[p.members] == p.label) if g.mode == "grouping" else True
        if p.pruning is not None:
            assert all(v.reason for v in p.pruning.verdicts)
    for ev in g.events:
        for key in ("distance", "rejected_distance"):
            assert not np.any(np.isnan(ev.data.get(key, 0.0))), (ev.kind, key)
        for key in ("A", "H_start", "H_cov_start"):
            if ev.data.get(key) is not None:
                assert_finite(ev.data[key])
    state = g.replay(len(g.events))
    assert state["labels"].shape == g.labels.shape if g.mode == "grouping" else True


A0 = np.array([1.1, 0.02, 5.0, 0.01, 0.95, -3.0, 1e-5, 2e-5])
priors = st.one_of(
    st.none(),
    st.tuples(arrays(np.float64, 8, elements=st.floats(-2, 2)), st.sampled_from([np.eye(8), np.eye(8) * 1e-6])),
    st.sampled_from(
        [
            (A0 * np.nan, np.eye(8)),
            (A0, -np.eye(8)),
            (A0 + 1j, np.eye(8)),
            (A0[:5], np.eye(8)),
            (A0, np.ones((8, 8)) + np.eye(8) * 1e-300),
            (A0 * 1e300, np.eye(8) * 1e300),
            "prior",
            5,
        ]
    ),
)


@st.composite
def growth_options(draw):
    return {
        "sigma": draw(st.sampled_from([0.3, 1.0, 50.0])),
        "confidence": draw(st.sampled_from([0.5, 0.99, 0.999999])),
        "min_support": draw(st.integers(4, 12)),
        "max_planes": draw(st.integers(1, 3)),
        "hypotheses": draw(st.integers(1, 6)),
        "max_passes": draw(st.integers(1, 4)),
        "rng": draw(st.integers(0, 3)),
        "record": draw(st.booleans()),
    }


@fuzz(50)
@given(
    data=matches(n_min=0, n_max=60),
    seg=segments(m_max=6),
    opts=growth_options(),
    calibrated=st.booleans(),
    prior=priors,
)
def test_grouping_on_hostile_matches(data, seg, opts, calibrated, prior):
    x1, x2 = data
    lines = {"lines1": seg[0], "lines2": seg[1]} if len(seg[0]) else {}
    ks = {"K1": K0, "K2": K0} if calibrated else {}
    g = refuses(lambda: explorer.grow_planes(x1, x2, **lines, **ks, prior=prior, **opts))
    if g is None:
        assert len(x1) < 4 or prior is not None
        return
    _check_growth(g, len(x1), opts["max_planes"])
    if lines:
        assert g.line_labels.shape == (len(seg[0]),)
    if calibrated and g.info.get("motion") is not None:
        assert_finite(g.info["motion"]["choice"].candidate.R)


@fuzz(40)
@given(
    seeds=matches(n_min=0, n_max=12),
    k1=arrays(np.float64, st.tuples(st.integers(0, 40), st.just(2)), elements=coords),
    k2=arrays(np.float64, st.tuples(st.integers(0, 40), st.just(2)), elements=coords),
    seg=segments(m_max=5),
    opts=growth_options(),
    calibrated=st.booleans(),
)
def test_matching_on_hostile_keypoints(seeds, k1, k2, seg, opts, calibrated):
    ks = {"K1": K0, "K2": K0} if calibrated else {}
    s = {"segments1": seg[0], "segments2": seg[1]} if len(seg[0]) else {}
    g = refuses(lambda: explorer.grow_planes(*seeds, mode="matching", keypoints1=k1, keypoints2=k2, **s, **ks, **opts))
    if g is None:
        assert min(len(seeds[0]), len(k1), len(k2)) < 4
        return
    _check_growth(g, len(g.labels), opts["max_planes"])
    assert g.matches.shape == (len(g.labels), 2)
    assert np.all(g.matches[:, 0] < len(k1)) and np.all(g.matches[:, 1] < len(k2))
    pm = g.info.get("line_point_matches")
    if pm is not None:
        assert_finite(*pm)


@fuzz(40)
@given(a=hostile, b=hostile, K=intrinsics())
def test_planar_entry_points_reject_or_answer(a, b, K):
    calls = [
        lambda: explorer.grow_planes(a, b, min_support=4, hypotheses=2),
        lambda: explorer.grow_planes(a, b, mode="matching", keypoints1=a, keypoints2=b, hypotheses=2),
        lambda: explorer.grow_planes(a, a, K1=K, K2=K, min_support=4, hypotheses=2),
        lambda: explorer.estimate_homography(a, b),
        lambda: explorer.estimate_homography(lines1=a, lines2=b),
        lambda: kalman_homography(a, b),
        lambda: explorer.calibrate_from_grid(a, b, a, K, K),
        lambda: cameras_from_plane(np.eye(3), K, K, a, b),
    ]
    for call in calls:
        refuses(call)


def _grid(n):
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    return np.c_[i.ravel(), j.ravel()].astype(float)


@fuzz(40)
@given(
    H=matrix3(st.floats(-2, 2)),
    noise=arrays(np.float64, (9, 2), elements=st.floats(-5, 5)),
    K1=intrinsics(),
    K2=intrinsics(),
    third=st.booleans(),
)
def test_grid_calibration_is_finite_or_a_failure(H, noise, K1, K2, third):
    g = _grid(3)
    x1 = g * 40 + 100
    h = np.c_[x1, np.ones(9)] @ (H + np.eye(3)).T
    with np.errstate(all="ignore"):
        x2 = h[:, :2] / h[:, 2:] + noise
    if not np.all(np.isfinite(x2)):
        return
    extra = {"corners3": x2[::-1].copy(), "K3": K2} if third else {}
    r = refuses(lambda: explorer.calibrate_from_grid(x1, x2, g, K1, K2, **extra))
    if r is None:
        return
    if not r:
        return assert_failure(r)
    assert_finite(r.R, r.t, r.n, r.H, r.residuals, r.points)
    assert np.isfinite(r.d) and np.isfinite(r.grid_rms) and r.reason


@fuzz(40)
@given(H=matrices, x=arrays(np.float64, (6, 2), elements=coords), K1=intrinsics(), K2=intrinsics())
def test_cameras_from_plane_are_finite_or_a_failure(H, x, K1, K2):
    m = refuses(lambda: cameras_from_plane(H, K1, K2, x, x + 1.0, second=(H.T, x, x)))
    if m is None:
        return
    if not m:
        return assert_failure(m)
    assert_finite(m.cameras.P1, m.cameras.P2, m.cameras.R, m.cameras.t)
    assert_unit(m.F)
