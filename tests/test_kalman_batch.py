"""The batched measurement API of explorer.kalman (points, lines, segments): the same
equations as the one-match Measurements, the closed forms against numpy, the batch update
against the recursive filter, and the numbers plane growing used before it moved here."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.kalman.batch_equations import LineBatch, PointBatch, SegmentBatch
from explorer.kalman.batch_filter import (
    batch_distances,
    batch_update,
    chi2_quantile,
    information_update,
    innovation_cov,
    mahalanobis,
    psd_inverse,
    within_gate,
)
from explorer.kalman.homography import (
    endpoint_measurement,
    line_from_segment,
    line_measurement,
    point_measurement,
)
from explorer.kalman.implicit_ekf import ImplicitEKF

A_TRUE = np.array([1.02, 0.03, 0.1, -0.02, 0.97, -0.05, 0.02, -0.03])


def _scene():
    """A fixed scene without random numbers (12 point matches, 4 segment matches) in
    normalized coordinates: the image-2 points off the true plane by about 0.01."""
    g = np.linspace(-1.0, 1.0, 4)
    X1 = np.array([(x, y) for x in g for y in g[:3]])
    q = np.c_[X1, np.ones(len(X1))] @ np.append(A_TRUE, 1).reshape(3, 3).T
    k = np.arange(len(X1))
    X2 = q[:, :2] / q[:, 2:] + 0.01 * np.c_[np.sin(k), np.cos(3 * k)]
    Q1 = np.c_[X1[:4], X1[4:8]]
    P2 = np.c_[X2[:4] + 0.2 * (X2[4:8] - X2[:4]), X2[:4] + 0.9 * (X2[4:8] - X2[:4])] + 0.003
    return X1, X2, Q1, P2


LAM = np.array([1e-4, 1e-4, 2e-4, 2e-4])
LAM_SEG = np.r_[np.full(4, LAM[0]), np.full(4, LAM[2])]
A0 = A_TRUE + 0.01 * np.cos(np.arange(8))


def _random_spd(rng, k, p):
    L = rng.normal(size=(k, p, p))
    return L @ np.swapaxes(L, 1, 2) + 0.1 * np.eye(p)


# ----------------------------------------------------------------------------- the equations


def test_point_batch_is_the_one_match_equation_17():
    X1, X2, _, _ = _scene()
    b = PointBatch(X1, X2, LAM)
    f, W, Jx = b.residuals(A0), b.noise_cov(A0), b.jacobian_x(A0)
    for i in range(len(X1)):
        m = point_measurement(X1[i], X2[i], cov=np.diag(LAM))
        f1, fx, fa = m.linearize(A0)
        assert np.allclose(f[i], f1, rtol=0, atol=1e-14)
        assert np.allclose(b.M[i], fa, rtol=0, atol=1e-14)
        assert np.allclose(Jx[i], fx, rtol=0, atol=1e-14)
        assert np.allclose(W[i], fx @ m.cov @ fx.T, rtol=1e-12, atol=0)


def test_segment_batch_is_the_image1_endpoint_equation():
    X1, X2, Q1, P2 = _scene()
    b = SegmentBatch(Q1, P2, LAM_SEG)
    f, W = b.residuals(A0), b.noise_cov(A0)
    for i in range(len(Q1)):
        n2, cov_n2 = line_from_segment(P2[i], cov=np.diag(LAM_SEG[4:]))
        m = endpoint_measurement(n2, Q1[i], cov_n2, cov_segment=np.diag(LAM_SEG[:4]), segment_image=1)
        f1, fx, fa = m.linearize(A0)
        assert np.allclose(f[i], f1, rtol=0, atol=1e-14)
        assert np.allclose(b.M[i], fa, rtol=0, atol=1e-14)
        assert np.allclose(W[i], fx @ m.cov @ fx.T, rtol=1e-10, atol=0)


def test_line_batch_is_the_one_match_equation_6(rng):
    n1, n2 = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    c1, c2 = _random_spd(rng, 7, 3) * 1e-3, _random_spd(rng, 7, 3) * 1e-3
    b = LineBatch(n1, n2, c1, c2)
    f, W, Jx = b.residuals(A0), b.noise_cov(A0), b.jacobian_x(A0)
    for i in range(7):
        m = line_measurement(n1[i], n2[i], c1[i], c2[i])
        f1, fx, fa = m.linearize(A0)
        assert np.allclose(f[i], f1, rtol=0, atol=1e-13)
        assert np.allclose(b.M[i], fa, rtol=0, atol=1e-13)
        assert np.allclose(Jx[i], fx, rtol=0, atol=1e-13)
        assert np.allclose(W[i], fx @ m.cov @ fx.T, rtol=1e-10, atol=1e-16)


@pytest.mark.parametrize("kind", ["point", "segment", "line"])
def test_batch_jacobians_match_finite_differences(kind, rng):
    X1, X2, Q1, P2 = _scene()
    if kind == "point":
        x = np.c_[X1, X2]
        make = lambda x: PointBatch(x[:, :2], x[:, 2:], LAM)  # noqa: E731
    elif kind == "segment":
        x = np.c_[Q1, P2]
        make = lambda x: SegmentBatch(x[:, :4], x[:, 4:], LAM_SEG)  # noqa: E731
    else:
        x = rng.normal(size=(5, 6))
        eye = np.eye(3)
        make = lambda x: LineBatch(x[:, :3], x[:, 3:], eye, eye)  # noqa: E731
    b, h = make(x), 1e-6
    Ja = np.stack([(make(x).residuals(A0 + h * e) - make(x).residuals(A0 - h * e)) / (2 * h) for e in np.eye(8)], -1)
    assert np.allclose(b.M, Ja, atol=1e-8)
    cols = []
    for j in range(x.shape[1]):
        dx = np.zeros_like(x)
        dx[:, j] = h
        cols.append((make(x + dx).residuals(A0) - make(x - dx).residuals(A0)) / (2 * h))
    assert np.allclose(b.jacobian_x(A0), np.stack(cols, -1), atol=1e-7)
    idx = np.array([2, 0])
    assert np.allclose(b.noise_cov(A0, idx), b.noise_cov(A0)[idx])  # subsets are the same rows


# ----------------------------------------------------------------------------- closed forms


@given(st.integers(1, 2), st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None)
def test_closed_form_mahalanobis_and_inverse_match_numpy(p, seed):
    rng = np.random.default_rng(seed)
    Q = _random_spd(rng, 6, p) * 10.0 ** rng.uniform(-6, 6)
    f = rng.normal(size=(6, p)) * np.sqrt(Q[:, 0, 0])[:, None]
    want = np.einsum("ki,kij,kj->k", f, np.linalg.inv(Q), f)
    assert np.allclose(mahalanobis(f, Q), want, rtol=1e-9)
    assert np.allclose(psd_inverse(Q), np.linalg.inv(Q), rtol=1e-9, atol=0)


def test_singular_covariances_give_infinite_distances_and_pseudo_inverses():
    Q = np.array([[[1.0, 1.0], [1.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]], [[np.nan, 0.0], [0.0, 1.0]], [[2.0, 0], [0, 1]]])
    d = mahalanobis(np.ones((4, 2)), Q)
    assert np.all(np.isinf(d[:3])) and np.isclose(d[3], 1.5)
    assert np.allclose(psd_inverse(Q[:2]), np.linalg.pinv(Q[:2]))


def test_innovation_covariance_and_gate():
    rng = np.random.default_rng(1)
    M, S = rng.normal(size=(5, 2, 8)), _random_spd(rng, 1, 8)[0]
    W = _random_spd(rng, 5, 2)
    Q = innovation_cov(M, W, S)
    assert np.allclose(Q, W + M @ S @ np.swapaxes(M, 1, 2))
    from scipy.stats import chi2

    for dof in (1, 2, 3, 4):
        assert chi2_quantile(0.99, dof) == pytest.approx(chi2.ppf(0.99, dof), rel=1e-12)
    assert chi2_quantile(0.99, 0) == np.inf
    thr = chi2_quantile(0.95, 2)
    assert within_gate([thr * 0.999, thr, thr * 1.001], 0.95).tolist() == [True, False, False]


# ----------------------------------------------------------------------------- the update


def test_batch_update_is_the_recursive_filter_linearized_at_the_same_state():
    """Eq. (26)-(27): the information update with a batch equals the covariance-form filter
    (23)-(25) fed the same matches one at a time, each linearized at the same state."""
    X1, X2, _, _ = _scene()
    S0 = np.diag(np.full(8, 1e-2))
    a1, P1 = batch_update(PointBatch(X1, X2, LAM), A0, np.linalg.inv(S0))
    ekf = ImplicitEKF(A0, S0)
    for i in range(len(X1)):
        ekf.update(point_measurement(X1[i], X2[i], cov=np.diag(LAM)), linearize_at=A0)
    assert np.allclose(a1, ekf.a, rtol=0, atol=1e-10)
    assert np.allclose(np.linalg.inv(P1), ekf.S, rtol=1e-7, atol=1e-16)
    d = batch_distances(PointBatch(X1, X2, LAM), a1, np.linalg.inv(P1))
    assert np.all(d < chi2_quantile(0.999, 2))  # the matches fit the refined state


def test_a_singular_batch_keeps_a_finite_state():
    X1 = np.zeros((3, 2))  # three identical matches: rank 2 of 8
    a, P = information_update(
        A0, np.zeros((8, 8)), *(lambda b: (b.residuals(A0), b.M, b.noise_cov(A0)))(PointBatch(X1, X1, LAM))
    )
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(P))


# ----------------------------------------------------------------------------- old numbers


def test_same_numbers_as_the_equations_plane_growing_had():
    """Plane growing (explorer/planar/growing.py) wrote eq. 17, the segment endpoint
    equations, the Mahalanobis distance and the information update a second time; these are
    the numbers that copy gave on the fixed scene (recorded from it before it went, and
    compared with this API while both existed), now from explorer.kalman."""
    X1, X2, Q1, P2 = _scene()
    S0 = np.diag(np.full(8, 1e-2)) + 1e-3
    P0 = np.linalg.inv(S0)
    pb, sb = PointBatch(X1, X2, LAM), SegmentBatch(Q1, P2, LAM_SEG)
    d = [0.0245951706939431, 0.06665960510598931, 0.02481414981468228, 0.01894602373541011, 0.00114733592276795]
    assert np.allclose(batch_distances(pb, A0, S0)[:5], d, rtol=1e-11, atol=0)
    a, P = batch_update(pb, A0, P0)
    ref_a = [1.016181659110778, 0.02955566205768699, 0.09957186265027752, -0.02072969492329235]
    ref_a += [0.96828979430248, -0.04895625275707666, 0.01903516831497985, -0.02707452619455062]
    ref_P = [21676.830239031355, 15699.279702008702, 38955.79599643295, 22765.712779663183]
    ref_P += [16579.976816721053, 40887.661532502214, 29038.561991816237, 22309.0594125172]
    assert np.allclose(a, ref_a, rtol=1e-11, atol=0) and np.allclose(np.diag(P), ref_P, rtol=1e-11, atol=0)
    d = [0.03604294296291118, 0.10077042641670617, 0.02107464747022278, 0.01552831526810724]
    assert np.allclose(batch_distances(sb, A0, S0), d, rtol=1e-10, atol=0)
    a, P = batch_update(sb, A0, P0)
    ref_a = [1.0236809448174111, 0.0147296565691221, 0.09933260018336036, -0.01772465026106522]
    ref_a += [0.9602863228243053, -0.04181455210154431, -0.02269072637172731, -0.00244563858831507]
    ref_P = [4324.326650652271, 4361.2505353267425, 12529.54218983813, 4912.983171911951]
    ref_P += [5067.102265845821, 14452.85549596935, 1114.6963650683174, 1654.4489758251873]
    assert np.allclose(a, ref_a, rtol=1e-10, atol=0) and np.allclose(np.diag(P), ref_P, rtol=1e-10, atol=0)


def test_growing_uses_the_kalman_equations_and_has_no_copy_of_them():
    """Issue 12's done-when: one Kalman filter. The growth modules import explorer.kalman's
    batched equations and define no linearization, Mahalanobis or update of their own."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "explorer/planar"
    files = [root / "growing.py", *sorted(root.glob("growth_*.py"))]
    defined, imported = set(), set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef):
                defined.add(node.name)
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("explorer.kalman.batch"):
                imported.update(a.name for a in node.names)
    old = {"_linearize", "_lin_points", "_linearize_segments", "_lin_any", "_mahal", "_update", "update_any"}
    copies = defined & (old | {"mahalanobis", "mahalanobis_any", "information_update"})
    assert not copies, copies
    assert {"PointBatch", "SegmentBatch", "information_update", "mahalanobis", "innovation_cov"} <= imported


@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
@settings(max_examples=60, deadline=None)
def test_the_closed_form_point_prediction_is_the_generic_innovation(seed, k):
    """PointBatch.predicted (the gate's residuals, noise and innovation covariances from one
    gather, M S M^T without forming M) against the generic path: M a + c, noise_cov and
    innovation_cov(M, W, S), on any state, any covariance and any subset (repeats allowed)."""
    rng = np.random.default_rng(seed)
    b = PointBatch(rng.normal(0, 2, (50, 2)), rng.normal(0, 2, (50, 2)), rng.uniform(0.01, 1, 4))
    a, L = rng.normal(0, 0.5, 8), rng.normal(size=(8, 8))
    S, idx = L @ L.T, rng.integers(0, 50, k)
    f, W, Q = b.predicted(a, S, idx)
    M = b.M[idx]
    scale = np.abs(innovation_cov(M, b.noise_cov(a, idx), S)).max()
    assert np.allclose(f, M @ a + b.c[idx], rtol=0, atol=1e-12 * (1 + np.abs(f).max()))
    assert np.array_equal(W, b.noise_cov(a, idx))
    assert np.allclose(Q, innovation_cov(M, W, S), rtol=0, atol=1e-12 * scale)
    assert np.array_equal(Q, np.swapaxes(Q, 1, 2))
    assert np.allclose(b.residuals(a), b.M @ a + b.c, atol=1e-12 * (1 + np.abs(f).max()))
