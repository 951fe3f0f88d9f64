"""Homographies from points, lines and segments (Faugeras & Lustman sections 3 and 7)."""

import cv2
import numpy as np
import pytest

import explorer
from explorer.planar.homography import estimate_homography


def _H(rng):
    H = np.eye(3) + rng.normal(0, 0.1, (3, 3))
    H[2, :2] *= 0.005
    H[:2, 2] = rng.normal(0, 30, 2)
    return H


def _map(H, x):
    q = np.c_[x, np.ones(len(x))] @ H.T
    return q[:, :2] / q[:, 2:]


def _segments(rng, H, n):
    a, b = rng.uniform(0, 640, (n, 2)), rng.uniform(0, 480, (n, 2))
    s1 = np.c_[a, b]
    A, B = _map(H, a), _map(H, b)
    u, w = rng.uniform(-0.3, 0.3, (n, 1)), rng.uniform(0.7, 1.3, (n, 1))
    s2 = np.c_[A + u * (B - A), A + w * (B - A)]  # endpoints slide along the line: not corresponding
    return s1, s2


CASES = [
    (m, k)
    for m in ("a33", "dlt", "ransac", "lmeds")
    for k in ("points", "lines", "segments", "1+3", "3+1")
    if m in ("a33", "dlt") or k in ("points", "lines", "segments")
]  # minimal mixes: linear methods only


@pytest.mark.parametrize("method, mix", CASES)
def test_exact_recovery(method, mix, rng):
    H = _H(rng)
    x1 = rng.uniform(0, 640, (12, 2))
    x2 = _map(H, x1)
    s1, s2 = _segments(rng, H, 12)
    l1 = np.cross(np.c_[s1[:, :2], np.ones(12)], np.c_[s1[:, 2:], np.ones(12)])
    l2 = np.cross(np.c_[s2[:, :2], np.ones(12)], np.c_[s2[:, 2:], np.ones(12)])
    args = {
        "points": dict(x1=x1, x2=x2),
        "lines": dict(lines1=l1, lines2=l2),
        "segments": dict(lines1=s1, lines2=s2),
        "1+3": dict(x1=x1[:1], x2=x2[:1], lines1=s1[:3], lines2=s2[:3]),
        "3+1": dict(x1=x1[:3], x2=x2[:3], lines1=s1[:1], lines2=s2[:1]),
    }[mix]
    r = estimate_homography(**args, method=method, rng=0)
    assert r, r
    assert explorer.frobenius_difference(r.H, H) < 1e-6
    assert np.isclose(np.linalg.norm(r.H), 1)


@pytest.mark.parametrize(
    "case",
    ["collinear", "concurrent", "two_and_two"],
)
def test_degenerate_sets_fail_with_a_reason(case, rng):
    H = _H(rng)
    if case == "collinear":
        x1 = np.array([[0, 0], [10, 10], [20, 20.0], [5, 40]])
        r = estimate_homography(x1, _map(H, x1))
    elif case == "concurrent":
        ang = rng.uniform(0, np.pi, 5)
        l1 = np.c_[np.cos(ang), np.sin(ang), -(np.cos(ang) * 100 + np.sin(ang) * 50)]  # all through (100, 50)
        l2 = l1 @ np.linalg.inv(H)  # n2 ~ H^-T n1
        r = estimate_homography(lines1=l1, lines2=l2)
    else:
        x1 = rng.uniform(0, 640, (2, 2))
        s1, s2 = _segments(rng, H, 2)
        r = estimate_homography(x1, _map(H, x1), s1, s2)
    assert not r and "projectively independent" in r.reason


def test_noisy_points_bound_and_opencv_agree(rng):
    H = _H(rng)
    x1 = rng.uniform(0, 640, (200, 2))
    x2 = _map(H, x1) + rng.normal(0, 0.5, (200, 2))
    r = estimate_homography(x1, x2, method="dlt")
    G, _ = cv2.findHomography(x1, x2, 0)  # OpenCV's least squares, refined by Levenberg-Marquardt
    assert explorer.frobenius_difference(r.H, G) < 2e-3
    # transfer error at the noise-free points: ~ 0.5 sqrt(2 * 8 / 200) = 0.14 px for an efficient fit
    err = np.linalg.norm(_map(r.H, x1) - _map(H, x1), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.4


def test_robust_with_outliers_in_points_and_segments(rng):
    H = _H(rng)
    x1 = rng.uniform(0, 640, (100, 2))
    x2 = _map(H, x1) + rng.normal(0, 0.3, (100, 2))
    out = rng.random(100) < 0.4
    x2[out] = rng.uniform(0, 640, (out.sum(), 2))
    s1, s2 = _segments(rng, H, 20)
    d = s2[:6, 2:] - s2[:6, :2]
    normal = np.c_[-d[:, 1], d[:, 0]] / np.linalg.norm(d, axis=1)[:, None]
    s2[:6] += 25.0 * np.c_[normal, normal]  # moved off their true lines
    for method in ("ransac", "lmeds"):
        r = estimate_homography(x1, x2, s1, s2, method=method, rng=1)
        assert r and explorer.frobenius_difference(r.H, H) < 5e-3
        assert np.array_equal(r.inliers_points, ~out) or np.mean(r.inliers_points == ~out) > 0.97
        assert not r.inliers_lines[:6].any() and r.inliers_lines[6:].all()


def test_bad_input(rng):
    x = rng.random((5, 2))
    with pytest.raises(ValueError, match="at least 4"):
        estimate_homography(x[:3], x[:3])
    with pytest.raises(ValueError, match="method"):
        estimate_homography(x, x, method="magic")
    with pytest.raises(ValueError, match="lines1"):
        estimate_homography(lines1=np.zeros((4, 5)), lines2=np.zeros((4, 5)))
    with pytest.raises(ValueError, match="together"):
        estimate_homography(x, None)
    with pytest.raises(ValueError, match="threshold"):
        estimate_homography(x, x, method="ransac", threshold=-1)
    with pytest.raises(ValueError, match="both"):
        estimate_homography(lines1=np.ones((4, 3)), lines2=np.ones((4, 4)))


@pytest.mark.slow
def test_kalman_covariance_is_consistent(rng):
    """Over seeded trials the normalized estimation error squared of H (through the 8
    parameters of the filter, a33 = 1) averages about 8."""
    nees = []
    for _ in range(60):
        H = _H(rng)
        x1 = rng.uniform(0, 640, (30, 2))
        x2 = _map(H, x1) + rng.normal(0, 0.5, (30, 2))
        x1 = x1 + rng.normal(0, 0.5, (30, 2))  # the filter's model: noise of sigma in both images
        r = estimate_homography(x1, x2, method="kalman", sigma=0.5)
        k = r.info["kalman"]
        e = k.params - (H / H[2, 2]).ravel()[:8]
        nees.append(e @ np.linalg.solve(k.cov_params, e))
    assert 6 < np.mean(nees) < 10
