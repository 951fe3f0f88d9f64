"""Faugeras & Lustman (1988) sections 4-6: decomposition of A, pruning, disambiguation."""

import cv2
import numpy as np
import pytest

from explorer.failure import EstimationFailure
from explorer.geometry.homogeneous import normalize_matrix
from explorer.planar.decomposition import (
    compose_homography,
    compose_pixel_homography,
    decompose_homography,
    decompose_pixel_homography,
    prune,
    rotation_angle_deg,
)
from explorer.planar.disambiguation import by_known_angle, by_second_plane, by_third_view, line_direction
from explorer.synthetic.scenes import rotation

K = np.array([[520.0, 0.0, 319.5], [0.0, 510.0, 239.5], [0.0, 0.0, 1.0]])


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _plane_points(n, d, rng, count=30, half=0.4):
    """Points of the plane n^T X = d seen through image 1 in [-half, half]^2."""
    m = np.c_[rng.uniform(-half, half, (count, 2)), np.ones(count)]
    return m * (d / (m @ n))[:, None]


def _project(X):
    return X[:, :2] / X[:, 2:3]


def _scene(rng):
    """Random (R, t, n, d) with the paper's orientation (n towards camera 1, d < 0) and
    points in front of both cameras."""
    while True:
        R = rotation(rng.normal(size=3), rng.uniform(0.05, 0.7))
        n = _unit(rng.normal(size=3) * [0.5, 0.5, 0.3] + [0, 0, -1])
        d = -rng.uniform(1.5, 4.0)
        t = rng.normal(size=3) * 0.6
        X1 = _plane_points(n, d, rng)
        X2 = X1 @ R.T + t
        if np.all(X1[:, 2] > 0) and np.all(X2[:, 2] > 0):
            return R, t, n, d, X1, X2


def _error(c, R, t, n, d):
    """Distance of a candidate to the truth (R, t/d, n)."""
    return np.linalg.norm(c.R - R) + np.linalg.norm(c.t_over_d - t / d) + np.linalg.norm(c.n - n)


def _is_rotation(R):
    return np.allclose(R.T @ R, np.eye(3), atol=1e-12) and abs(np.linalg.det(R) - 1.0) < 1e-12


@pytest.mark.parametrize("seed", range(8))
def test_truth_is_a_candidate_and_survives_pruning(seed):
    rng = np.random.default_rng(seed)
    R, t, n, d, X1, X2 = _scene(rng)
    A = compose_homography(R, t, n, d) * rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 100)
    dec = decompose_homography(A)
    assert dec.case == "distinct" and len(dec.candidates) == 8
    assert np.all(np.diff(dec.singular_values) <= 0) and dec.scale == dec.singular_values[1]
    assert min(_error(c, R, t, n, d) for c in dec.candidates) < 1e-10
    for c in dec.candidates:
        assert _is_rotation(c.R)
        assert abs(np.linalg.norm(c.n) - 1) < 1e-12 and c.d == -1.0
        assert np.allclose(A / c.scale, c.normalized_matrix(), atol=1e-12 * np.abs(A / c.scale).max())
        back = normalize_matrix(compose_homography(c.R, c.t, c.n, c.d))
        assert min(np.linalg.norm(back - normalize_matrix(A)), np.linalg.norm(back + normalize_matrix(A))) < 1e-12
    pr = prune(dec, _project(X1), _project(X2))
    assert len(pr.after_proposition4) == 2
    assert 1 <= len(pr.remaining) <= 2 and pr.ambiguous == (len(pr.remaining) == 2)
    assert min(_error(c, R, t, n, d) for c in pr.remaining) < 1e-10
    assert len({c.d_prime_sign for c in pr.after_proposition4}) == 1  # the sign of d' is fixed by point 0


def test_pruning_gives_a_reason_for_every_rejection():
    rng = np.random.default_rng(3)
    R, t, n, d, X1, X2 = _scene(rng)
    pr = prune(decompose_homography(compose_homography(R, t, n, d)), _project(X1))
    assert len(pr.verdicts) == 8
    for v in pr.verdicts:
        if v.kept:
            assert v.reason == "kept" and v.candidate in pr.remaining
        else:
            assert v.reason.startswith(("Proposition 4:", "Proposition 5:")) and "point " in v.reason
    reasons = [v.reason for v in pr.verdicts if not v.kept]
    assert sum(r == "Proposition 4: Z2/Z1 < 0 at point 0 (sign of d)" for r in reasons) == 4
    assert sum(r == "Proposition 4: n.m1/d < 0 at point 0 (behind camera 1)" for r in reasons) == 2


def _bisected_scene(all_closer_to_camera1: bool):
    """A frontal plane Z = 3 and camera 2 displaced sideways by 1 (its centre at x = 1):
    points with x < 0.5 are closer to camera 1. Either all points on that side, or both."""
    rng = np.random.default_rng(7)
    R = rotation([0.0, 1.0, 0.0], np.radians(-10.0))
    C2 = np.array([1.0, 0.0, 0.0])
    t = -R @ C2
    n, d = np.array([0.0, 0.0, -1.0]), -3.0
    lo, hi = (-0.25, 0.1) if all_closer_to_camera1 else (-0.25, 0.4)
    m = np.c_[rng.uniform(lo, hi, 20), rng.uniform(-0.2, 0.2, 20), np.ones(20)]
    X1 = 3.0 * m
    closer1 = np.linalg.norm(X1, axis=1) < np.linalg.norm(X1 - C2, axis=1)
    assert closer1.all() == all_closer_to_camera1
    return R, t, n, d, X1, X1 @ R.T + t


@pytest.mark.parametrize("all_closer", [True, False])
def test_proposition5_leaves_one_unless_all_points_are_closer_to_one_camera(all_closer):
    R, t, n, d, X1, X2 = _bisected_scene(all_closer)
    pr = prune(decompose_homography(compose_homography(R, t, n, d)), _project(X1), _project(X2))
    assert len(pr.after_proposition4) == 2
    assert len(pr.remaining) == (2 if all_closer else 1)
    assert min(_error(c, R, t, n, d) for c in pr.remaining) < 1e-10
    if not all_closer:
        (wrong,) = [v for v in pr.verdicts if not v.kept and v.candidate in pr.after_proposition4]
        assert wrong.reason.startswith("Proposition 5: point ") and "behind camera" in wrong.reason


@pytest.mark.parametrize("seed", range(4))
def test_opencv_solutions_are_among_ours(seed):
    """cv2.decomposeHomographyMat (x2 ~ H x1, X2 = R X1 + t, its t is t/d for its plane
    N^T X1 = d > 0, N pointing away from camera 1) returns our four d' > 0 candidates with
    T = -t_over_d and N = -n (our normal points towards camera 1, d = -1)."""
    rng = np.random.default_rng(100 + seed)
    R, t, n, d, _, _ = _scene(rng)
    H = compose_pixel_homography(R, t, n, d, K, K)
    ours = decompose_pixel_homography(H, K, K).candidates
    count, Rs, Ts, Ns = cv2.decomposeHomographyMat(H, K)
    matched = set()
    for Rc, Tc, Nc in zip(Rs, Ts, Ns, strict=True):
        err = [np.linalg.norm(Rc - c.R) + np.linalg.norm(Tc.ravel() + c.t_over_d) + np.linalg.norm(Nc.ravel() + c.n)
               for c in ours]  # fmt: skip
        k = int(np.argmin(err))
        assert err[k] < 1e-9
        matched.add(k)
    assert count == 4 and len(matched) == 4 and {ours[k].d_prime_sign for k in matched} == {1}


@pytest.mark.parametrize("lam", [0.6, -0.6, 1.7, -1.7])
def test_translation_along_the_normal_gives_a_double_singular_value(lam):
    rng = np.random.default_rng(11)
    R = rotation([0.2, 1.0, 0.1], 0.4)
    n, d = _unit([0.1, 0.2, -1.0]), -2.0
    t = lam * R @ n
    dec = decompose_homography(compose_homography(R, t, n, d))
    assert dec.case == "double" and len(dec.candidates) == 4 and "Proposition 6" in dec.reason
    sv = dec.singular_values
    assert np.isclose(sv[0], sv[1]) if abs(d + lam) < abs(d) else np.isclose(sv[1], sv[2])  # A = R (d I + lam n n^T)
    assert all(_is_rotation(c.R) for c in dec.candidates)
    assert min(_error(c, R, t, n, d) for c in dec.candidates) < 1e-10
    X1 = _plane_points(n, d, rng, half=0.2)
    pr = prune(dec, _project(X1))
    assert len(pr.after_proposition4) == 1 and len(pr.remaining) == 1 and not pr.ambiguous
    assert _error(pr.remaining[0], R, t, n, d) < 1e-10


def test_near_double_within_rtol():
    R = rotation([0.0, 1.0, 0.0], 0.3)
    n = _unit([0.0, 0.1, -1.0])
    t = 0.5 * R @ n + 1e-5 * np.array([1.0, -0.5, 0.2])  # splits d1 = d2 at second order only: ~7e-11
    A = compose_homography(R, t, n, -1.0)
    assert decompose_homography(A).case == "double"
    assert decompose_homography(A, rtol=1e-12).case == "distinct"


def test_pure_rotation_gives_a_triple_singular_value():
    R = rotation([0.3, 1.0, 0.0], 0.5)
    dec = decompose_homography(-3.0 * R)
    assert dec.case == "triple" and len(dec.candidates) == 1
    (c,) = dec.candidates
    assert c.n is None and np.allclose(c.t_over_d, 0) and np.allclose(c.R, R, atol=1e-12)
    assert "pure rotation" in dec.reason and dec.family is not None
    pr = prune(dec, np.array([[0.1, 0.2], [-0.2, 0.0]]))
    assert pr.remaining == [c]


def test_transparent_plane_gives_a_triple_singular_value():
    R = rotation([1.0, 0.2, 0.0], 0.3)
    n, d = _unit([0.2, 0.0, -1.0]), -1.5
    dec = decompose_homography(compose_homography(R, -2 * d * R @ n, n, d))
    assert dec.case == "triple" and "transparent" in dec.reason
    assert "normal is undefined" in dec.family.reason
    member = dec.family.member(n)
    assert np.allclose(member.R, R, atol=1e-12) and np.allclose(member.t_over_d, -2 * R @ n, atol=1e-12)
    other = dec.family.member(_unit([0.5, 0.3, -1.0]))  # every normal fits: the family is degenerate
    assert _is_rotation(other.R)
    assert np.allclose(normalize_matrix(other.normalized_matrix()), normalize_matrix(dec.A * np.sign(other.scale)))


def test_bad_input_and_degenerate_data():
    with pytest.raises(ValueError, match="A"):
        decompose_homography(np.ones((2, 3)))
    with pytest.raises(ValueError, match="A"):
        decompose_homography(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="rtol"):
        decompose_homography(np.eye(3), rtol=-1)
    failed = decompose_homography(np.outer([1.0, 2, 3], [0.0, 1, 1]))
    assert isinstance(failed, EstimationFailure) and not failed and "rank" in failed.reason
    dec = decompose_homography(compose_homography(np.eye(3), [0.1, 0, 0], [0, 0, -1.0], -1.0))
    with pytest.raises(ValueError, match="x1"):
        prune(dec, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="x1"):
        prune(dec, np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="d"):
        compose_homography(np.eye(3), np.zeros(3), [0, 0, 1.0], float("nan"))


def test_pixel_decomposition_matches_normalized_one():
    rng = np.random.default_rng(5)
    R, t, n, d, _, _ = _scene(rng)
    K2 = K * [[1.1], [1.0], [1.0]]
    H = compose_pixel_homography(R, t, n, d, K, K2)
    dec = decompose_pixel_homography(H, K, K2)
    assert min(_error(c, R, t, n, d) for c in dec.candidates) < 1e-9


# --------------------------------------------------------------------- section 6


def _two_after_prop4(R, t, n, d, rng):
    X1 = _plane_points(n, d, rng)
    return prune(decompose_homography(compose_homography(R, t, n, d)), _project(X1)).after_proposition4


def test_by_second_plane_finds_the_common_motion():
    rng = np.random.default_rng(21)
    R = rotation([0.1, 1.0, 0.2], 0.35)
    t = np.array([0.4, -0.1, 0.15])
    n1, d1 = _unit([0.2, -0.1, -1.0]), -3.0
    n2, d2 = _unit([-0.6, 0.3, -0.7]), -2.0
    c1, c2 = _two_after_prop4(R, t, n1, d1, rng), _two_after_prop4(R, t, n2, d2, rng)
    assert len(c1) == 2 and len(c2) == 2
    ch = by_second_plane(c1, c2)
    assert ch and not ch.ambiguous and len(ch.scores) == 4
    a, b = ch.chosen
    assert _error(a, R, t, n1, d1) < 1e-10 and _error(b, R, t, n2, d2) < 1e-10
    assert ch.scores[0].total < 1e-6 and ch.margin > 1.0 and "second plane" in ch.reason
    assert ch.consistent
    # a "second plane" seen under another motion (a wrong plane): no pair agrees, and it says so
    other = _two_after_prop4(rotation([1.0, 0.0, 0.3], 0.9), np.array([-0.5, 0.4, 0.1]), n2, d2, rng)
    bad = by_second_plane(c1, other)
    assert not bad.consistent and bad.scores[0].total > 10 and "not to be trusted" in bad.reason


def test_by_third_view_finds_the_common_normal():
    rng = np.random.default_rng(22)
    n, d = _unit([0.3, -0.2, -1.0]), -2.5
    R2, t2 = rotation([0.0, 1.0, 0.1], 0.3), np.array([-0.5, 0.05, 0.1])
    R3, t3 = rotation([0.2, -1.0, 0.0], 0.25), np.array([0.45, 0.2, -0.05])
    c12, c13 = _two_after_prop4(R2, t2, n, d, rng), _two_after_prop4(R3, t3, n, d, rng)
    ch = by_third_view(c12, c13)
    assert ch and not ch.ambiguous
    assert _error(ch.chosen[0], R2, t2, n, d) < 1e-10 and _error(ch.chosen[1], R3, t3, n, d) < 1e-10
    assert ch.scores[0].details["normal_deg"] < 1e-6 and ch.margin > 1.0


def test_line_direction_convention():
    """l1 x R^T l2 is the direction of the 3D line (X2 = R X1 + t)."""
    rng = np.random.default_rng(23)
    R, t = rotation([0.3, 1.0, 0.0], 0.4), np.array([0.3, -0.1, 0.2])
    P, u = np.array([0.2, -0.1, 3.0]), _unit([1.0, 0.4, 0.3])
    X1 = np.stack([P, P + u])
    X2 = X1 @ R.T + t
    l1, l2 = np.cross(*np.c_[_project(X1), np.ones(2)]), np.cross(*np.c_[_project(X2), np.ones(2)])
    v = line_direction(R, l1 * rng.uniform(1, 5), l2)
    assert min(np.linalg.norm(v - u), np.linalg.norm(v + u)) < 1e-10


@pytest.mark.parametrize("angle_deg", [90.0, 60.0])
def test_by_known_angle_picks_the_rotation_that_keeps_the_angle(angle_deg):
    rng = np.random.default_rng(24)
    R = rotation([0.2, 1.0, -0.1], 0.4)
    t = np.array([0.5, 0.1, 0.1])
    n, d = _unit([0.3, -0.4, -1.0]), -2.0
    two = _two_after_prop4(R, t, n, d, rng)
    e1 = _unit(np.cross(n, [1.0, 0, 0]))
    e2 = np.cross(n, e1)
    a = np.radians(angle_deg)
    P = d * n  # the foot of the perpendicular from camera 1: n^T P = d
    ends = [P, P + e1, P + 0.3 * e2, P + 0.3 * e2 + np.cos(a) * e1 + np.sin(a) * e2]
    X1 = np.stack(ends)
    X2 = X1 @ R.T + t
    h1, h2 = np.c_[_project(X1), np.ones(4)], np.c_[_project(X2), np.ones(4)]
    lines1 = np.stack([np.cross(h1[0], h1[1]), np.cross(h1[2], h1[3])])
    lines2 = np.stack([np.cross(h2[0], h2[1]), np.cross(h2[2], h2[3])])
    ch = by_known_angle(two, lines1, lines2, a)
    assert ch and not ch.ambiguous and _error(ch.candidate, R, t, n, d) < 1e-10
    assert ch.scores[0].total < 1e-6 and ch.scores[1].total > 1.0
    assert rotation_angle_deg(ch.candidate.R.T @ R) < 1e-6


def test_disambiguation_bad_input():
    rng = np.random.default_rng(25)
    R, t, n, d, _, _ = _scene(rng)
    two = _two_after_prop4(R, t, n, d, rng)
    with pytest.raises(ValueError, match="lines1"):
        by_known_angle(two, np.ones((3, 3)), np.ones((2, 3)), 1.0)
    with pytest.raises(ValueError, match="angle_rad"):
        by_known_angle(two, np.ones((2, 3)), np.ones((2, 3)), float("nan"))
    with pytest.raises(ValueError, match="pruned1"):
        by_second_plane("nope", two)
    assert not by_third_view([], two)
