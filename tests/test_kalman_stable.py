"""The Kalman filter with a vague prior (Faugeras & Lustman 1988, appendix A.3): the
covariance form (25), S - K (W + M S M^T) K^T, cancels catastrophically when S_0 = 1e8 I
(the Joseph form too: it kept about 4 of the 16 digits of S, and a vague prior in pixels
became a normalized covariance too ill-conditioned to use at all). The filter must give the
batch least-squares solution of criterion (27) and its inverse-information covariance to a
bound of float64's eps times the information's condition number, with a symmetric positive
definite covariance after every update, and gate with that covariance (eq. 28)."""

import numpy as np
import pytest

from explorer.geometry.homogeneous import hartley_transform
from explorer.kalman.homography import kalman_homography, matrix_to_params, point_measurement
from explorer.kalman.implicit_ekf import ImplicitEKF, Measurement
from explorer.kalman.parameters import reparameterize_information

EPS = np.finfo(float).eps
VAGUE = 1e8
A_TRUE = np.array([[1.05, 0.02, 12.0], [-0.03, 0.98, -7.0], [1e-4, -5e-5, 1.0]])


def _plane(rng, n=30, sigma=0.5):
    """n matches (pixels) of the plane x2 ~ A_TRUE x1 in a 640 x 480 image, noise ``sigma``."""
    x1 = rng.uniform([0, 0], [640, 480], size=(n, 2))
    q = np.c_[x1, np.ones(n)] @ A_TRUE.T
    return x1, q[:, :2] / q[:, 2:] + rng.normal(0.0, sigma, (n, 2)) * (sigma > 0)


def _normalized(rng, sigma):
    """Point measurements (eq. 17) in Hartley frames, the true a there and a start near it."""
    x1, x2 = _plane(rng, sigma=sigma)
    T1, T2 = hartley_transform(x1), hartley_transform(x2)
    y1, y2 = x1 @ T1[:2, :2].T + T1[:2, 2], x2 @ T2[:2, :2].T + T2[:2, 2]
    cov = ((T1[0, 0] * 0.5) ** 2 * np.eye(2), (T2[0, 0] * 0.5) ** 2 * np.eye(2))
    meas = [point_measurement(p, q, cov=cov) for p, q in zip(y1, y2)]
    a_true = matrix_to_params(T2 @ A_TRUE @ np.linalg.inv(T1))
    return meas, a_true + rng.normal(0.0, 0.05, 8)


def _reference(meas, a_lin, a0, S0):
    """The minimizer of (27) linearized at a_lin, by numpy's least squares (QR) of the whitened
    stack [S0^-1/2; W_i^-1/2 M_i]: (a (8,), S (8, 8) = the inverse information, its condition)."""
    w, V = np.linalg.eigh(S0)
    rows, rhs = [V.T / np.sqrt(w)[:, None]], [(V.T / np.sqrt(w)[:, None]) @ a0]
    for m in meas:
        f, fx, fa = m.linearize(a_lin)
        Wl = np.linalg.cholesky(fx @ m.cov @ fx.T)
        rows.append(np.linalg.solve(Wl, fa))
        rhs.append(np.linalg.solve(Wl, -f + fa @ a_lin))
    G = np.concatenate(rows)
    a = np.linalg.lstsq(G, np.concatenate(rhs), rcond=None)[0]
    s = np.linalg.svd(G, compute_uv=False)
    Vt = np.linalg.svd(G)[2]
    return a, (Vt.T / s**2) @ Vt, (s[0] / s[-1]) ** 2


@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_a_vague_prior_gives_the_batch_solution_and_its_covariance(sigma):
    """S_0 = 1e8 I: the estimate and covariance of the filter (linearized at a fixed point, a
    linear filter) are the least-squares minimizer of (27) and the inverse information to
    64 eps kappa (kappa the information's condition number), over 10 seeds."""
    for seed in range(10):
        meas, a0 = _normalized(np.random.default_rng(seed), sigma)
        S0 = VAGUE * np.eye(8)
        ekf = ImplicitEKF(a0, S0)
        records = ekf.run(meas, linearize_at=a0)
        a_ref, S_ref, kappa = _reference(meas, a0, a0, S0)
        bound = 64 * EPS * kappa
        assert np.abs(ekf.a - a_ref).max() <= bound * np.abs(a_ref).max()
        assert np.abs(ekf.S - S_ref).max() <= bound * np.abs(S_ref).max()
        for r in records:  # symmetric positive definite after every update
            assert np.array_equal(r.S_after, r.S_after.T)
            assert np.linalg.eigvalsh(r.S_after)[0] > 0


def test_the_gate_uses_the_accurate_covariance():
    """The Mahalanobis distance (eq. 28) of each match once the state is determined (from the
    fifth on) is the one of the reference state of the matches before it, to 1e-8."""
    for seed in range(10):
        meas, a0 = _normalized(np.random.default_rng(seed), 0.5)
        S0 = VAGUE * np.eye(8)
        records = ImplicitEKF(a0, S0).run(meas, linearize_at=a0)
        for k in range(4, len(meas)):
            a_ref, S_ref, _ = _reference(meas[:k], a0, a0, S0)
            f, fx, fa = meas[k].linearize(a0)
            r = f + fa @ (a_ref - a0)
            d = r @ np.linalg.solve(fx @ meas[k].cov @ fx.T + fa @ S_ref @ fa.T, r)
            assert records[k].distance == pytest.approx(d, rel=1e-8, abs=1e-12)


def test_a_vague_pixel_prior_adds_only_its_information():
    """kalman_homography with the prior (A_TRUE, 1e8 I) in pixels: in the normalized frames
    its covariance is (S_none^-1 + P_prior)^-1, S_none that of the same matches without a
    prior and P_prior the prior's information moved there, to 1e-9; the same A."""
    for seed in range(10):
        x1, x2 = _plane(np.random.default_rng(seed), sigma=0.0)
        a_true = matrix_to_params(A_TRUE)
        none = kalman_homography(x1, x2, sigma=0.5)
        vague = kalman_homography(x1, x2, sigma=0.5, prior=(a_true, VAGUE * np.eye(8)), linearize="start")
        _, P = reparameterize_information(a_true, np.eye(8) / VAGUE, vague.T2, np.linalg.inv(vague.T1))
        expected = np.linalg.inv(np.linalg.inv(none.S_normalized) + P)
        scale = np.abs(expected).max()
        assert np.abs(vague.S_normalized - expected).max() <= 1e-9 * scale
        assert np.abs(vague.A - none.A).max() <= 1e-12


def test_an_exact_measurement_is_enforced_in_the_covariance_form():
    """A measurement with Λ = 0 (W singular where M is not) has no information (eq. 26):
    the filter moves to the covariance form and the estimate satisfies it exactly."""
    rng = np.random.default_rng(0)
    M, x = rng.normal(size=(2, 4)), rng.normal(size=2)
    exact = Measurement(lambda x, a: M @ a - x, lambda x, a: -np.eye(2), lambda x, a: M, x, np.zeros((2, 2)))
    ekf = ImplicitEKF(np.zeros(4), np.eye(4))
    ekf.update(exact)
    np.testing.assert_allclose(M @ ekf.a, x, atol=1e-12)
    np.testing.assert_allclose(M @ ekf.S @ M.T, 0.0, atol=1e-12)


def test_a_singular_prior_keeps_its_exact_directions():
    """S_0 singular (a33-like exactly known component): the covariance form keeps it fixed."""
    rng = np.random.default_rng(1)
    meas = []
    for _ in range(6):
        M = rng.normal(size=(2, 3))
        x = rng.normal(size=2)
        eq = Measurement(lambda x, a, M=M: M @ a - x, lambda x, a: -np.eye(2), lambda x, a, M=M: M, x, np.eye(2))
        meas.append(eq)
    ekf = ImplicitEKF(np.array([0.0, 0.0, 2.5]), np.diag([1.0, 1.0, 0.0]))
    ekf.run(meas)
    assert ekf.a[2] == pytest.approx(2.5, abs=1e-12)
    assert np.abs(ekf.S[2]).max() <= 1e-12
