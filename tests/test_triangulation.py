"""Two-view triangulation (review appendix A.3 and Hartley & Sturm's optimal method)."""

import cv2
import numpy as np
import pytest

from explorer.geometry.epipolar_correction import correct_matches
from explorer.reconstruction.triangulation import (
    TRIANGULATION_METHODS,
    fundamental_from_cameras,
    optimal_correction,
    triangulate,
)

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])


def _rotation(w):
    th = np.linalg.norm(w)
    k = w / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx


def _project(P, X):
    h = np.column_stack([X, np.ones(len(X))]) @ P.T
    return h[:, :2] / h[:, 2:]


def _scene(seed, n=100):
    rng = np.random.default_rng(seed)
    R = _rotation(rng.normal(0, 0.1, 3))
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([R, t[:, None]])
    X = []
    while len(X) < n:  # 3-8 units in front of both cameras
        p = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(3, 8)])
        if 3 <= (R @ p + t)[2] <= 8:
            X.append(p)
    X = np.array(X)
    return P1, P2, X, _project(P1, X), _project(P2, X), rng


def _cost(r):
    return np.sum(r.reprojection_errors**2)


@pytest.mark.parametrize("method", TRIANGULATION_METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_data_every_method(method, seed):
    P1, P2, X, x1, x2, _ = _scene(seed)
    r = triangulate(P1, P2, x1, x2, method)
    rel = np.linalg.norm(r.points - X, axis=1) / np.linalg.norm(X, axis=1)
    assert rel.max() < 1e-8
    assert r.reprojection_errors.max() < 1e-6
    assert r.X.shape == (len(X), 4) and np.allclose(np.linalg.norm(r.X, axis=1), 1.0)
    assert np.all(r.X[:, 3] > 0)
    assert r.in_front.all() and not r.at_infinity.any()
    assert r.method == method


def test_fundamental_from_cameras_epipolar_constraint():
    P1, P2, X, x1, x2, _ = _scene(3)
    F = fundamental_from_cameras(P1, P2)
    h1, h2 = np.column_stack([x1, np.ones(len(x1))]), np.column_stack([x2, np.ones(len(x2))])
    assert np.abs(np.einsum("ij,jk,ik->i", h2, F, h1)).max() < 1e-12 * np.abs(h2).max() * np.abs(h1).max()
    assert abs(np.linalg.norm(F) - 1) < 1e-12 and abs(np.linalg.det(F)) < 1e-12


@pytest.mark.parametrize("seed", [4, 5])
def test_noise_ordering_of_methods(seed):
    P1, P2, X, x1, x2, rng = _scene(seed, n=200)
    n1 = x1 + rng.normal(0, 0.5, x1.shape)
    n2 = x2 + rng.normal(0, 0.5, x2.shape)
    res = {m: triangulate(P1, P2, n1, n2, m) for m in TRIANGULATION_METHODS}
    cost = {m: _cost(r) for m, r in res.items()}
    opt, nl = cost["optimal"], cost["nonlinear"]
    assert abs(opt - nl) <= 1e-6 * opt
    assert opt <= nl * (1 + 1e-9)
    assert cost["linear_eigen"] > opt and cost["linear_ls"] > opt
    assert cost["iterative_linear"] >= opt * (1 - 1e-9)
    # per point too: the optimal cost is the global minimum of each point's cost
    per = {m: np.sum(r.reprojection_errors**2, axis=1) for m, r in res.items()}
    for m in TRIANGULATION_METHODS:
        assert np.all(per["optimal"] <= per[m] * (1 + 1e-7) + 1e-12)
    assert 1 <= res["iterative_linear"].iterations <= 10


def test_optimal_agrees_with_correct_matches_and_opencv():
    P1, P2, X, x1, x2, rng = _scene(6, n=200)
    n1 = x1 + rng.normal(0, 0.5, x1.shape)
    n2 = x2 + rng.normal(0, 0.5, x2.shape)
    F = fundamental_from_cameras(P1, P2)
    c1, c2, cost = optimal_correction(F, n1, n2)
    d1, d2 = correct_matches(F, n1, n2)
    assert np.abs(c1 - d1).max() < 1e-6 and np.abs(c2 - d2).max() < 1e-6
    o1, o2 = cv2.correctMatches(F, n1[None], n2[None])
    assert np.abs(c1 - o1[0]).max() < 1e-6 and np.abs(c2 - o2[0]).max() < 1e-6
    r = triangulate(P1, P2, n1, n2, "optimal")
    # the triangulated point projects onto the corrected matches
    assert np.abs(_project(P1, r.points) - c1).max() < 1e-6
    assert np.allclose(np.sum(r.reprojection_errors**2, axis=1), cost, rtol=1e-6, atol=1e-9)
    Xc = cv2.triangulatePoints(P1, P2, o1[0].T, o2[0].T).T
    Xc = Xc[:, :3] / Xc[:, 3:]
    assert (np.linalg.norm(r.points - Xc, axis=1) / np.linalg.norm(Xc, axis=1)).max() < 1e-6


def _same_up_to_scale(A, B, tol):
    A = A / np.linalg.norm(A, axis=1, keepdims=True)
    B = B / np.linalg.norm(B, axis=1, keepdims=True)
    s = np.sign(np.sum(A * B, axis=1, keepdims=True))
    return np.abs(A - s * B).max() < tol


def test_projective_frame_invariance():
    P1, P2, X, x1, x2, rng = _scene(7, n=50)
    H = rng.normal(size=(4, 4)) + 2 * np.eye(4)
    Hinv = np.linalg.inv(H)
    n1 = x1 + rng.normal(0, 0.5, x1.shape)
    n2 = x2 + rng.normal(0, 0.5, x2.shape)
    ref = triangulate(P1, P2, n1, n2, "optimal")
    new = triangulate(P1 @ H, P2 @ H, n1, n2, "optimal")
    assert _same_up_to_scale(new.X, ref.X @ Hinv.T, 1e-7)
    assert np.allclose(new.reprojection_errors, ref.reprojection_errors, atol=1e-7)
    nl = triangulate(P1 @ H, P2 @ H, n1, n2, "nonlinear")
    assert _same_up_to_scale(nl.X, ref.X @ Hinv.T, 1e-6)
    ref = triangulate(P1, P2, x1, x2, "linear_eigen")
    new = triangulate(P1 @ H, P2 @ H, x1, x2, "linear_eigen")
    assert _same_up_to_scale(new.X, ref.X @ Hinv.T, 1e-8)


@pytest.mark.parametrize("method", TRIANGULATION_METHODS)
def test_point_behind_a_camera_is_flagged(method):
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([_rotation(np.array([0.0, 0.05, 0.0])), np.array([[0.3], [0.0], [-6.0]])])
    X = np.array([[1.0, 1.0, 7.5], [-1.0, 0.5, 8.0], [0.5, -1.0, 7.0], [1.0, 0.5, 4.0]])  # last: behind camera 2
    r = triangulate(P1, P2, _project(P1, X), _project(P2, X), method)
    assert r.in_front[:-1].all()
    assert r.in_front[-1, 0] and not r.in_front[-1, 1]
    assert np.allclose(r.points, X, rtol=1e-7)
    assert np.isfinite(r.X).all() and np.isfinite(r.reprojection_errors).all()


@pytest.mark.parametrize("method", TRIANGULATION_METHODS)
def test_point_at_infinity_is_flagged_never_nan(method):
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([np.eye(3), np.array([[0.1], [0.02], [0.0]])])
    x = np.array([[300.0, 200.0], [100.0, 400.0]])
    x1 = np.vstack([x, [[320.0, 240.0]]])
    x2 = np.vstack([x, _project(P2, np.array([[0.0, 0.0, 5.0]]))])  # a finite point as well
    r = triangulate(P1, P2, x1, x2, method)
    for arr in (r.X, r.points, r.reprojection_errors):
        assert not np.isnan(arr).any()
    assert r.at_infinity.tolist() == [True, True, False]
    assert np.all(r.points[:2] == 0) and not r.in_front[:2].any()
    assert np.allclose(r.points[2], [0, 0, 5], rtol=1e-8)
    assert r.reprojection_errors.max() < 1e-6
    d = np.linalg.solve(K, np.column_stack([x, np.ones(2)]).T).T  # the directions
    assert _same_up_to_scale(r.X[:2, :3], d, 1e-8)


def test_empty_input():
    P1, P2, *_ = _scene(9, n=1)
    r = triangulate(P1, P2, np.zeros((0, 2)), np.zeros((0, 2)))
    assert r.X.shape == (0, 4) and r.in_front.shape == (0, 2) and r.reprojection_errors.shape == (0, 2)


def test_bad_input_names_the_parameter():
    P1, P2, X, x1, x2, _ = _scene(10, n=5)
    with pytest.raises(ValueError, match="P1"):
        triangulate(P1[:, :3], P2, x1, x2)
    with pytest.raises(ValueError, match="P2"):
        triangulate(P1, np.full((3, 4), np.nan), x1, x2)
    with pytest.raises(ValueError, match="P2"):
        triangulate(P1, np.zeros((3, 4)), x1, x2)
    with pytest.raises(ValueError, match="x1 and x2"):
        triangulate(P1, P2, x1, x2[:3])
    bad = x1.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="x1"):
        triangulate(P1, P2, bad, x2)
    with pytest.raises(ValueError, match="x2"):
        triangulate(P1, P2, x1, x2[:, :1])
    with pytest.raises(ValueError, match="method"):
        triangulate(P1, P2, x1, x2, "midpoint")
    with pytest.raises(ValueError, match="max_iter"):
        triangulate(P1, P2, x1, x2, max_iter=0)
    with pytest.raises(ValueError, match="tol"):
        triangulate(P1, P2, x1, x2, tol=-1.0)
    with pytest.raises(ValueError, match="P1, P2"):
        fundamental_from_cameras(P1, 2 * P1)


def test_optimal_is_never_worse_than_opencv_at_high_noise():
    P1, P2, X, x1, x2, rng = _scene(15, n=200)
    n1 = x1 + rng.normal(0, 30.0, x1.shape)
    n2 = x2 + rng.normal(0, 30.0, x2.shape)
    F = fundamental_from_cameras(P1, P2)
    c1, c2, cost = optimal_correction(F, n1, n2)
    o1, o2 = cv2.correctMatches(F, n1[None], n2[None])
    cv_cost = np.sum((o1[0] - n1) ** 2, axis=1) + np.sum((o2[0] - n2) ** 2, axis=1)
    assert np.all(cost <= cv_cost * (1 + 1e-9))
    nl = triangulate(P1, P2, n1, n2, "nonlinear")
    assert np.all(cost <= np.sum(nl.reprojection_errors**2, axis=1) * (1 + 1e-9))
