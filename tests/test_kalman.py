"""The implicit extended Kalman filter (Faugeras & Lustman 1988, appendix A.1-A.5) and its
application to the collineation A of a plane (section 7, eq. 17 and eq. 6; section 9.1)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from explorer.failure import EstimationFailure
from explorer.geometry.homogeneous import hartley_transform, normalize_matrix
from explorer.kalman.homography import (
    HomographyPrior,
    endpoint_measurement,
    homography_from_motion,
    kalman_homography,
    line_from_segment,
    line_measurement,
    matrix_to_params,
    params_to_matrix,
    point_measurement,
    prior_from_motion,
    rotation_derivatives,
    vertical_axis_covariance,
)
from explorer.kalman.implicit_ekf import (
    ImplicitEKF,
    Measurement,
    batch_weighted_least_squares,
    relinearized_filter,
)

DEG = np.pi / 180
K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])


# ----------------------------------------------------------------------------- helpers


def _motion():
    """10 degrees about the vertical (y, down in the camera frame), a plane 5 units ahead."""
    R = Rotation.from_rotvec([0, 10 * DEG, 0]).as_matrix()
    t = np.array([-0.5, 0.05, 0.1])
    n = np.array([0.1, 0.0, -1.0]) / np.linalg.norm([0.1, 0.0, -1.0])
    return R, t, n, -5.0


def _A_true():
    A = homography_from_motion(*_motion(), K=K)
    return A / A[2, 2]


def _map(A, x):
    q = np.c_[x, np.ones(len(x))] @ A.T
    return q[:, :2] / q[:, 2:]


def _points(rng, A, N, sigma):
    x1 = rng.uniform([20, 20], [620, 460], (N, 2))
    x2 = _map(A, x1)
    return x1 + rng.normal(0, sigma, x1.shape), x2 + rng.normal(0, sigma, x2.shape)


def _segments(rng, A, L, sigma):
    """Segment matches whose image-2 endpoints slide along the line: not corresponding."""
    a, b = rng.uniform([20, 20], [620, 460], (L, 2)), rng.uniform([20, 20], [620, 460], (L, 2))
    Am, Bm = _map(A, a), _map(A, b)
    u, w = rng.uniform(-0.3, 0.3, (L, 1)), rng.uniform(0.7, 1.3, (L, 1))
    s1, s2 = np.c_[a, b], np.c_[Am + u * (Bm - Am), Am + w * (Bm - Am)]
    return s1 + rng.normal(0, sigma, s1.shape), s2 + rng.normal(0, sigma, s2.shape)


def _lines(segs, sigma):
    out = [line_from_segment(s, sigma=sigma) for s in segs]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def _data(kind, rng, A, sigma):
    if kind == "points":
        x1, x2 = _points(rng, A, 30, sigma)
        return dict(x1=x1, x2=x2)
    s1, s2 = _segments(rng, A, 20, sigma)
    if kind == "lines":
        (l1, c1), (l2, c2) = _lines(s1, sigma), _lines(s2, sigma)
        return dict(lines1=l1, lines2=l2, line_cov1=c1, line_cov2=c2)
    if kind == "segments":
        return dict(lines1=s1, lines2=s2)
    if kind == "segments2":
        return dict(lines1=s1, lines2=s2, line_equation="endpoints2")
    if kind == "segments-eq6":
        return dict(lines1=s1, lines2=s2, line_equation="eq6")
    x1, x2 = _points(rng, A, 10, sigma)  # mix
    return dict(x1=x1, x2=x2, lines1=s1[:10], lines2=s2[:10])


def _nees(res, A):
    """(â - a)^T S^-1 (â - a) for the 8 pixel parameters (scaled to a correlation first)."""
    e = res.params - matrix_to_params(A)
    D = np.sqrt(np.diag(res.cov_params))
    return float((e / D) @ np.linalg.solve(res.cov_params / np.outer(D, D), e / D))


def _linear_problem(rng, n=6, k=40, p=2, m=3):
    """f_i(x, a) = M_i a - G_i x with x measured (Λ_i); returns (a_true, measurements)."""
    a_true = rng.normal(size=n)
    meas = []
    for _ in range(k):
        M, G = rng.normal(size=(p, n)), rng.normal(size=(p, m))
        L = np.diag(rng.uniform(0.1, 1.0, m))
        x = np.linalg.lstsq(G, M @ a_true, rcond=None)[0] + rng.multivariate_normal(np.zeros(m), L)
        meas.append(Measurement(lambda x, a, M=M, G=G: M @ a - G @ x, lambda x, a, G=G: -G, lambda x, a, M=M: M, x, L))
    return a_true, meas


def _fd(fun, z, h=1e-6):
    """Central finite-difference Jacobian of fun at z."""
    cols = []
    for i in range(z.size):
        dz = np.zeros_like(z)
        dz[i] = h * max(1.0, abs(z[i]))
        cols.append((fun(z + dz) - fun(z - dz)) / (2 * dz[i]))
    return np.stack(cols, axis=-1)


# ----------------------------------------------------------------------------- the filter (A.1-A.3)


def test_recursive_filter_equals_batch_least_squares_on_a_linear_problem():
    """Kalman recursion (23)-(25) gives the exact minimizer of criterion (27) and its covariance."""
    rng = np.random.default_rng(1)
    a_true, meas = _linear_problem(rng)
    a0, S0 = a_true + rng.normal(size=6), np.diag(rng.uniform(1, 4, 6))
    ekf = ImplicitEKF(a0, S0)
    records = ekf.run(meas)
    batch = batch_weighted_least_squares(a0, S0, meas, iterations=1)
    np.testing.assert_allclose(ekf.a, batch.a, atol=1e-9, rtol=0)
    np.testing.assert_allclose(ekf.S, batch.S, atol=1e-9, rtol=0)
    assert all(r.accepted and r.gain_norm > 0 for r in records)
    # the record chains: each step starts where the last one ended
    assert all(np.array_equal(r.a_after, s.a_before) for r, s in zip(records, records[1:]))
    # stopping after k and resuming from (a_k, S_k) is the same (end of A.3)
    half = ImplicitEKF(a0, S0)
    half.run(meas[:15])
    resumed = ImplicitEKF(half.a, half.S)
    resumed.run(meas[15:])
    np.testing.assert_allclose(resumed.a, batch.a, atol=1e-9, rtol=0)


def test_information_start_gives_classical_least_squares():
    """S0^-1 = 0 (eq. 26-27): the estimate is numpy's lstsq of the stacked equations."""
    rng = np.random.default_rng(2)
    n, sigma = 5, 0.3
    Ms, xs, meas = [], [], []
    for _ in range(25):
        M = rng.normal(size=(2, n))
        x = M @ np.arange(1.0, n + 1) + rng.normal(0, sigma, 2)
        Ms.append(M)
        xs.append(x)
        meas.append(
            Measurement(
                lambda x, a, M=M: M @ a - x, lambda x, a: -np.eye(2), lambda x, a, M=M: M, x, sigma**2 * np.eye(2)
            )
        )
    M, x = np.concatenate(Ms), np.concatenate(xs)
    expected = np.linalg.lstsq(M, x, rcond=None)[0]
    ekf = ImplicitEKF.from_information(rng.normal(size=n) * 100)  # an arbitrary a0 plays no role
    records = ekf.run(meas)
    assert [r.dof for r in records[:3]] == [0, 0, 1]  # undetermined parameters absorb the first ones
    assert records[0].S_before is None and ekf.determined
    np.testing.assert_allclose(ekf.a, expected, atol=1e-10)
    np.testing.assert_allclose(ekf.S, sigma**2 * np.linalg.inv(M.T @ M), atol=1e-12)
    huge = ImplicitEKF(np.zeros(n), 1e8 * np.eye(n))  # "no prior" by a huge S0 is close
    huge.run(meas)
    np.testing.assert_allclose(huge.a, expected, atol=1e-6)


def test_homography_filter_equals_batch_after_relinearization():
    """On eq. (17) the EKF linearizes each match at the running estimate, the batch (27) at
    its own; relinearizing every match at the previous pass's result (a pass with fixed
    linearization points is a linear filter, i.e. a Gauss-Newton step of (27)) reaches the
    batch minimizer to 1e-9; the single-pass EKF is already within a small fraction of the
    standard deviation."""
    rng = np.random.default_rng(3)
    A = _A_true()
    x1, x2 = _points(rng, A, 30, 1.0)
    T1, T2 = hartley_transform(x1), hartley_transform(x2)
    y1, y2 = _map(T1, x1), _map(T2, x2)
    s1, s2 = T1[0, 0], T2[0, 0]
    meas = [point_measurement(p, q, cov=(s1**2 * np.eye(2), s2**2 * np.eye(2))) for p, q in zip(y1, y2)]
    a0 = matrix_to_params(T2 @ A @ np.linalg.inv(T1)) + rng.normal(0, 1e-3, 8)
    batch = batch_weighted_least_squares(a0, None, meas)
    assert batch.converged and batch.determined
    relin = relinearized_filter(a0, None, meas)
    assert relin.converged
    np.testing.assert_allclose(relin.a, batch.a, atol=1e-9, rtol=0)
    np.testing.assert_allclose(relin.S, batch.S, atol=1e-9, rtol=1e-6)
    assert relin.criterion == pytest.approx(batch.criterion, rel=1e-9)
    ekf = ImplicitEKF.from_information(a0)
    ekf.run(meas)
    z = (ekf.a - batch.a) / np.sqrt(np.diag(batch.S))
    assert np.abs(z).max() < 0.05


def test_copy_is_independent():
    rng = np.random.default_rng(4)
    _, meas = _linear_problem(rng)
    ekf = ImplicitEKF(np.zeros(6), np.eye(6))
    twin = ekf.copy()
    ekf.run(meas[:5])
    assert np.array_equal(twin.a, np.zeros(6)) and np.array_equal(twin.S, np.eye(6))


# ----------------------------------------------------------------------------- the gate (A.5)


@pytest.mark.slow
def test_mahalanobis_distance_is_chi_square_on_a_linear_problem():
    """d = f^T Q^-1 f (eq. 28) of correct measurements passes the 95 % gate 95 % of the time,
    also when Q is rank deficient (pseudo-inverse, q = rank Q: footnote b)."""
    rng = np.random.default_rng(5)
    n, S = 4, np.diag([0.5, 1.0, 2.0, 0.2])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # a third, dependent equation: Q of rank 2
    accept, accept_def, dofs = [], [], set()
    for _ in range(2000):
        a_true = rng.normal(size=n)
        a_hat = rng.multivariate_normal(a_true, S)
        M = rng.normal(size=(2, n))
        L = np.diag([0.3, 0.8])
        x = M @ a_true + rng.multivariate_normal(np.zeros(2), L)
        ekf = ImplicitEKF(a_hat, S)
        lin = Measurement(lambda x, a, M=M: M @ a - x, lambda x, a: -np.eye(2), lambda x, a, M=M: M, x, L)
        accept.append(ekf.innovation(lin, confidence=0.95).accept)
        dep = Measurement(lambda x, a, M=M: C @ (M @ a - x), lambda x, a: -C, lambda x, a, M=M: C @ M, x, L)
        inn = ekf.innovation(dep, confidence=0.95)
        accept_def.append(inn.accept)
        dofs.add(inn.dof)
    # the dependent equation adds nothing: the pseudo-inverse gain gives the same update
    one, two = ImplicitEKF(a_hat, S), ImplicitEKF(a_hat, S)
    one.update(lin)
    two.update(dep)
    np.testing.assert_allclose(two.a, one.a, atol=1e-10)
    np.testing.assert_allclose(two.S, one.S, atol=1e-10)
    assert abs(np.mean(accept) - 0.95) < 0.02
    assert abs(np.mean(accept_def) - 0.95) < 0.02
    assert dofs == {2}


@pytest.mark.slow
def test_mahalanobis_gate_on_homography_points():
    """Fresh correct matches against a filtered A pass the 95 % gate 95 % of the time; a
    match 40 px off is rejected."""
    A = _A_true()
    accept, outlier = [], []
    for seed in range(300):
        rng = np.random.default_rng(100 + seed)
        x1, x2 = _points(rng, A, 20, 1.0)
        res = kalman_homography(x1, x2, sigma=1.0)
        ekf = ImplicitEKF(res.a_normalized, res.S_normalized)
        c = (res.T1[0, 0] ** 2 * np.eye(2), res.T2[0, 0] ** 2 * np.eye(2))
        y1, y2 = _points(rng, A, 5, 1.0)
        for p, q in zip(_map(res.T1, y1), _map(res.T2, y2)):
            accept.append(ekf.innovation(point_measurement(p, q, cov=c)).accept)
        bad = _map(res.T2, y2[:1] + [40.0, 0.0])[0]
        outlier.append(ekf.innovation(point_measurement(_map(res.T1, y1[:1])[0], bad, cov=c)).accept)
    assert abs(np.mean(accept) - 0.95) < 0.02
    assert not any(outlier)


def test_gated_filter_rejects_outliers():
    rng = np.random.default_rng(6)
    A = _A_true()
    x1, x2 = _points(rng, A, 40, 1.0)
    bad = np.arange(10, 40, 4)
    x2[bad] += rng.choice([-1, 1], (len(bad), 2)) * rng.uniform(20, 60, (len(bad), 2))
    res = kalman_homography(x1, x2, sigma=1.0, confidence=0.99)
    assert not res.point_inliers[bad].any()
    assert res.point_inliers.sum() >= 40 - len(bad) - 2
    assert res.n_used + res.n_rejected == 40
    rec = res.records[bad[0]]
    assert not rec.accepted and rec.distance > 100 and rec.dof == 2
    assert [r.dof for r in res.records[:4]] == [0, 0, 0, 0]  # the hypothesis: four points
    g = np.stack(np.meshgrid(np.linspace(0, 640, 9), np.linspace(0, 480, 7)), -1).reshape(-1, 2)
    assert np.sqrt(np.mean(np.linalg.norm(_map(res.A, g) - _map(A, g), axis=1) ** 2)) < 2.0


# ----------------------------------------------------------------------------- the collineation


@pytest.mark.parametrize(
    "kind, bound",
    [("points", 2.0), ("lines", 3.0), ("segments", 3.0), ("segments2", 3.0), ("segments-eq6", 3.0), ("mix", 3.0)],
)
def test_kalman_homography_recovers_A(kind, bound):
    """The error of A itself -- the RMS transfer error of true points on a grid over the
    whole image -- stays below ``bound`` sigma (about twice its mean over 100 seeds: 0.97
    sigma for 30 points, 1.6 for 20 segments, 1.5 for the mix), and within the chi-square
    99.9 % bound (26.1, 8 dof) of the estimate's own covariance."""
    rng = np.random.default_rng(7)
    A, sigma = _A_true(), 1.0
    res = kalman_homography(**_data(kind, rng, A, sigma), sigma=sigma)
    assert res and res.n_used == len(res.records)
    g = np.stack(np.meshgrid(np.linspace(0, 640, 9), np.linspace(0, 480, 7)), -1).reshape(-1, 2)
    transfer = np.linalg.norm(_map(res.A, g) - _map(A, g), axis=1)
    assert np.sqrt(np.mean(transfer**2)) < bound * sigma
    assert _nees(res, A) < 26.1
    assert np.isclose(np.linalg.norm(res.A), 1.0) and res.H is res.A
    # cov_A is the covariance of the unit-norm A: tangent to the sphere, rank 8
    assert np.abs(res.cov_A @ res.A.ravel()).max() < 1e-9 * np.abs(res.cov_A).max()
    D = np.sqrt(np.diag(res.cov_A))
    assert np.linalg.matrix_rank(res.cov_A / np.outer(D, D), tol=1e-9) == 8


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["points", "lines", "mix"])
def test_covariance_is_consistent(kind):
    """The normalized estimation error squared over seeded trials averages about 8."""
    A = _A_true()
    nees = []
    for seed in range(120):
        rng = np.random.default_rng(1000 + seed)
        nees.append(_nees(kalman_homography(**_data(kind, rng, A, 1.0), sigma=1.0), A))
    assert 6.0 < np.mean(nees) < 10.0


@pytest.mark.slow
def test_default_line_covariance_and_mixed_line_forms():
    """Homogeneous lines without covariances (weighted as 100 px segments around the foot
    from the centroid: unknown lengths and positions cost accuracy, about like an unweighted
    linear estimate), and a line in one image against a segment in the other (n1^T A^-1 p =
    0 or n2^T A q = 0), still give A; RMS transfer errors over 10 seeds at sigma = 0.5 px."""
    A, sigma = _A_true(), 0.5
    g = np.stack(np.meshgrid(np.linspace(0, 640, 5), np.linspace(0, 480, 5)), -1).reshape(-1, 2)
    rms = []
    for seed in range(10):
        rng = np.random.default_rng(300 + seed)
        s1, s2 = _segments(rng, A, 20, sigma)
        (l1, c1), (l2, c2) = _lines(s1, sigma), _lines(s2, sigma)
        cases = (
            dict(lines1=l1, lines2=l2, line_cov1=c1, line_cov2=c2),
            dict(lines1=3.0 * l1, lines2=l2),
            dict(lines1=l1, lines2=s2, line_cov1=c1),
            dict(lines1=s1, lines2=l2, line_cov2=c2),
        )
        row = []
        for kw in cases:
            res = kalman_homography(**kw, sigma=sigma)
            row.append(np.sqrt(np.mean(np.linalg.norm(_map(res.A, g) - _map(A, g), axis=1) ** 2)))
        rms.append(row)
    exact, default, seg2, seg1 = np.mean(rms, axis=0)
    assert exact < 3 * sigma and seg2 < 3 * sigma and seg1 < 3 * sigma
    assert default < 12 * sigma


# ----------------------------------------------------------------------------- Jacobians


def _check_measurement(meas, a, atol=1e-6):
    fx = meas.jac_x(meas.x, a)
    fa = meas.jac_a(meas.x, a)
    np.testing.assert_allclose(fx, _fd(lambda x: meas.f(x, a), meas.x), rtol=1e-6, atol=atol)
    np.testing.assert_allclose(fa, _fd(lambda b: meas.f(meas.x, b), a), rtol=1e-6, atol=atol)


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(9)
    for _ in range(5):
        A = np.eye(3) + rng.normal(0, 0.2, (3, 3))
        A /= A[2, 2]
        a = matrix_to_params(A)
        p, q = rng.normal(size=2), rng.normal(size=2)
        _check_measurement(point_measurement(p, q), a)
        n1, n2 = rng.normal(size=3), rng.normal(size=3)
        _check_measurement(line_measurement(n1, n2, np.eye(3), np.eye(3)), a)
        seg = rng.normal(size=4)
        _check_measurement(endpoint_measurement(n2, seg, np.eye(3), segment_image=1), a)
        _check_measurement(endpoint_measurement(n1, seg, np.eye(3), segment_image=2), a)
        # the line through a segment: its covariance is J sigma^2 J^T with J the normalization's
        n, C = line_from_segment(seg, sigma=0.7)
        J = _fd(lambda s: line_from_segment(s)[0], seg)
        np.testing.assert_allclose(C, 0.49 * J @ J.T, rtol=1e-6, atol=1e-9)
        assert np.isclose(np.hypot(n[0], n[1]), 1.0) and abs(np.append(seg[:2], 1) @ n) < 1e-12


def test_rotation_derivatives_and_prior_jacobian():
    rng = np.random.default_rng(10)
    for r in (rng.normal(0, 0.5, 3), np.zeros(3)):
        num = _fd(lambda v: Rotation.from_rotvec(v).as_matrix(), r)  # (3, 3, 3): last index i
        np.testing.assert_allclose(rotation_derivatives(r), np.moveaxis(num, -1, 0), atol=1e-8)
    r, t, n, d = np.array([0.1, 0.2, -0.05]), np.array([0.3, -0.1, 0.2]), np.array([0.1, -0.2, -1.0]), -4.0
    C = np.diag(rng.uniform(0.01, 0.1, 10))

    def params(z):
        A = homography_from_motion(Rotation.from_rotvec(z[:3]).as_matrix(), z[3:6], z[6:9], z[9], K=K)
        return matrix_to_params(A)

    z = np.concatenate([r, t, n, [d]])
    J = _fd(params, z)
    prior = prior_from_motion(
        Rotation.from_rotvec(r).as_matrix(), t, n, d, C[:3, :3], C[3:6, 3:6], C[6:9, 6:9], C[9, 9], K=K
    )
    assert isinstance(prior, HomographyPrior)
    np.testing.assert_allclose(prior.a, params(z), rtol=1e-12)
    np.testing.assert_allclose(prior.S, J @ C @ J.T, rtol=1e-5, atol=1e-9 * np.abs(prior.S).max())
    np.testing.assert_allclose(params_to_matrix(prior.a), prior.A)


# ----------------------------------------------------------------------------- a priori knowledge (9.1)


def test_vertical_axis_covariance():
    np.testing.assert_array_equal(vertical_axis_covariance(1e-4, 0.5), np.diag([1e-4, 1e-4, 0.5]))
    np.testing.assert_allclose(vertical_axis_covariance(1e-4, 0.5, vertical=(0, 1, 0)), np.diag([1e-4, 0.5, 1e-4]))
    np.testing.assert_allclose(vertical_axis_covariance(1e-2, 0.5, angle=0.1), np.diag([1e-4, 1e-4, 0.5]))


def test_vertical_axis_prior_reduces_the_horizontal_rotation_error():
    """Six points with 2 px noise: decomposing A gives a rotation whose horizontal components
    are off by degrees; a prior saying the axis is vertical (0.2 degrees) brings them to the
    prior's level, and does much better than the same prior with an isotropic axis."""
    import cv2  # a hard dependency (OpenCV): imported, never skipped

    R, t, n, d = _motion()
    A = _A_true()
    r_true = Rotation.from_matrix(R).as_rotvec()

    def horizontal_error(H):
        _, Rs, _, Ns = cv2.decomposeHomographyMat(H, K)
        i = int(np.argmax([abs(float(N.ravel() @ n)) for N in Ns]))
        return np.linalg.norm((Rotation.from_matrix(Rs[i]).as_rotvec() - r_true)[[0, 2]])

    err = {"none": [], "vertical": [], "isotropic": []}
    covs = {
        "vertical": vertical_axis_covariance((0.2 * DEG) ** 2, (3 * DEG) ** 2, vertical=(0, 1, 0)),
        "isotropic": (3 * DEG) ** 2 * np.eye(3),
    }
    for seed in range(40):
        rng = np.random.default_rng(2000 + seed)
        x1, x2 = _points(rng, A, 6, 2.0)
        Rp = Rotation.from_rotvec([0, 10 * DEG + rng.normal(0, 3 * DEG), 0]).as_matrix()  # honest priors
        tp = t + rng.normal(0, 0.2, 3)
        n_p = n + rng.normal(0, 0.1, 3)
        for name, cr in covs.items():
            prior = prior_from_motion(Rp, tp, n_p / np.linalg.norm(n_p), d, cr, 0.04 * np.eye(3), 0.01 * np.eye(3), K=K)
            err[name].append(horizontal_error(kalman_homography(x1, x2, sigma=2.0, prior=prior).A))
        err["none"].append(horizontal_error(kalman_homography(x1, x2, sigma=2.0).A))
    mean = {k: np.mean(v) / DEG for k, v in err.items()}
    assert mean["vertical"] < 0.3 * mean["none"]
    assert mean["vertical"] < 0.5 * mean["isotropic"]
    assert mean["vertical"] < 0.5  # degrees


def test_prior_alone_needs_few_primitives():
    """With a prior, fewer than four primitives refine it (section 9.1): the covariance
    shrinks and the estimate stays consistent with the truth."""
    rng = np.random.default_rng(11)
    R, t, n, d = _motion()
    Rp = Rotation.from_rotvec(Rotation.from_matrix(R).as_rotvec() + rng.normal(0, 0.01, 3)).as_matrix()
    tp, n_p = t + rng.normal(0, 0.03, 3), n + rng.normal(0, 0.03, 3)
    prior = prior_from_motion(Rp, tp, n_p, d, 1e-4 * np.eye(3), 9e-4 * np.eye(3), 9e-4 * np.eye(3), K=K)
    x1, x2 = _points(rng, _A_true(), 2, 1.0)
    res = kalman_homography(x1, x2, prior=prior)
    assert res and res.n_used == 2
    assert np.trace(res.cov_params[6:, 6:]) < np.trace(prior.S[6:, 6:])
    assert np.all(np.diag(res.cov_params) < np.diag(prior.S))
    assert _nees(res, _A_true()) < 26.1
    assert normalize_matrix(params_to_matrix(prior.a)).shape == (3, 3)


# ----------------------------------------------------------------------------- failures and mistakes


def test_too_few_primitives_raise_and_degenerate_ones_fail_with_a_reason():
    rng = np.random.default_rng(12)
    x1, x2 = _points(rng, _A_true(), 3, 1.0)
    with pytest.raises(ValueError, match="4 primitives"):  # a caller's mistake (tests/test_kalman_contract.py)
        kalman_homography(x1, x2)
    line = np.c_[np.linspace(0, 600, 6), np.linspace(10, 400, 6)]  # six collinear points
    res = kalman_homography(line, _map(_A_true(), line))
    assert isinstance(res, EstimationFailure) and not res and "determine" in res.reason
    assert res.method == "kalman_homography"


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(x1=np.full((5, 2), np.nan), x2=np.zeros((5, 2))), "x1"),
        (dict(x1=np.zeros((5, 3)), x2=np.zeros((5, 2))), "x1"),
        (dict(x1=np.zeros((5, 2)), x2=np.zeros((4, 2))), "x1 and x2"),
        (dict(x1=np.zeros((5, 2))), "x1 and x2"),
        (dict(lines1=np.ones((4, 3))), "lines1 and lines2"),
        (dict(lines1=np.ones((4, 5)), lines2=np.ones((4, 5))), "lines1"),
        (dict(lines1=np.ones((4, 3)), lines2=np.ones((4, 3)), line_cov1=np.eye(2)), "line_cov1"),
        (dict(lines1=np.ones((4, 3)), lines2=np.ones((4, 3)), line_equation="endpoints1"), "endpoints1"),
        (dict(lines1=np.ones((4, 3)), lines2=np.ones((4, 3)), line_equation="nope"), "line_equation"),
        (dict(sigma=-1.0), "sigma"),
        (dict(confidence=1.5), "confidence"),
        (dict(linearize="later"), "linearize"),
        (dict(prior=(np.zeros(7), np.eye(8))), "prior a0"),
        (dict(prior=(np.zeros(8), -np.eye(8))), "prior S0"),
        (dict(prior=3), "prior"),
    ],
)
def test_bad_inputs_raise_naming_the_parameter(kwargs, name):
    rng = np.random.default_rng(13)
    x1, x2 = _points(rng, _A_true(), 6, 1.0)
    base = dict(x1=x1, x2=x2) if not ({"x1", "x2", "lines1"} & kwargs.keys()) else {}
    with pytest.raises(ValueError, match=name):
        kalman_homography(**{**base, **kwargs})


def test_filter_rejects_bad_inputs():
    with pytest.raises(ValueError, match="S0"):
        ImplicitEKF(np.zeros(2), np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ValueError, match="S0"):
        ImplicitEKF(np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="a0"):
        ImplicitEKF([0.0, np.nan], np.eye(2))
    with pytest.raises(ValueError, match="cov"):
        point_measurement([0, 0], [1, 1], cov=np.ones((3, 3)))
    with pytest.raises(ValueError, match="x1"):
        point_measurement([0, 0, 0], [1, 1])
    with pytest.raises(ValueError, match="segment"):
        line_from_segment([1.0, 2.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="confidence"):
        ImplicitEKF(np.zeros(8), np.eye(8)).gate_and_update(point_measurement([0, 0], [1, 1]), 0.0)
    with pytest.raises(ValueError, match="meas"):
        ImplicitEKF(np.zeros(3), np.eye(3)).update(point_measurement([0, 0], [1, 1]))  # 8 parameters, not 3
    with pytest.raises(ValueError, match="S0"):
        batch_weighted_least_squares(np.zeros(2), np.zeros((2, 2)), [])
    with pytest.raises(ValueError, match="R"):
        prior_from_motion(2 * np.eye(3), np.zeros(3), np.ones(3), 1.0, np.eye(3), np.eye(3), np.eye(3))
    with pytest.raises(ValueError, match="eps"):
        vertical_axis_covariance(-1.0, 1.0)
    with pytest.raises(ValueError, match="A"):
        matrix_to_params(np.zeros((3, 3)))


@pytest.mark.slow
def test_importing_the_filter_does_not_load_scipy_stats():
    code = "import sys, explorer.kalman.homography; print('scipy.stats' in sys.modules)"
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    assert out.stdout.strip() == "False"
