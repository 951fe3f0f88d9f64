"""The 7-point solver with the batch last (issue 11, speed): its null basis, cofactors, cubic
roots and members against the plain formulas (numpy's SVD, cross products, np.roots,
np.linalg.det), and its batches sample by sample."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.design import design_matrix, normalization
from explorer.geometry.fundamental.pencil import _cofactor_rows, _monic_root_rows, pencil_rows, stack_members
from explorer.geometry.fundamental.seven_point import (
    _MATCH_COLUMNS,
    _null_rows,
    _repeated_rows,
    _seven_point_svd,
    seven_point_batch,
)
from explorer.synthetic import random_scene


def _samples(seed, B, outliers=0.5):
    """B 7-point design systems (B, 7, 9) of a random scene in the Hartley frame."""
    rng = np.random.default_rng(seed)
    s = random_scene(200, rng=rng, noise=0.5, outlier_fraction=outliers)
    norm = normalization(s.x1, s.x2)
    U = design_matrix(norm.x1, norm.x2)
    return U[np.stack([rng.choice(len(U), 7, replace=False) for _ in range(B)])]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 40))
def test_null_rows_are_an_orthonormal_basis_of_the_svd_null_space(seed, B):
    U = _samples(seed, B)
    F1, F2, ok = _null_rows(U)
    assert F1.shape == F2.shape == (9, B) and ok.all()
    assert np.allclose(np.sum(F1 * F1, 0), 1, atol=1e-12) and np.allclose(np.sum(F2 * F2, 0), 1, atol=1e-12)
    assert np.allclose(np.sum(F1 * F2, 0), 0, atol=1e-12)
    null = np.linalg.svd(U)[2][:, -2:]  # (B, 2, 9): numpy's null space
    for f in (F1.T, F2.T):
        assert np.allclose(np.linalg.norm(np.einsum("bkj,bj->bk", null, f), axis=1), 1, atol=1e-9)


def test_an_ill_conditioned_sample_goes_to_the_svd_and_leaves_the_others_alone(rng):
    U = _samples(int(rng.integers(2**31)), 24)
    U[5, :, 1] = U[5, :, 0]  # A singular: the LU's solution blows up or fails
    F1, F2, ok = _null_rows(U)
    assert not ok[5] and ok[np.arange(24) != 5].all()
    Fs, valid = seven_point_batch(U, repeats=False)
    for k in (0, 5, 23):  # a sample alone gives its values in the batch (numpy's SIMD cos, cbrt: to rounding)
        Fk, vk = seven_point_batch(U[k : k + 1], repeats=False)
        assert np.array_equal(vk[0], valid[k]) and np.allclose(Fk[0][vk[0]], Fs[k][valid[k]], rtol=0, atol=1e-13)
    Fb, vb = _seven_point_svd(U[5:6], 1e-10)
    assert np.array_equal(vb[0], valid[5]) and np.allclose(Fb[0][vb[0]], Fs[5][valid[5]], rtol=0, atol=1e-13)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 64))
def test_the_lu_path_gives_the_svd_solutions(seed, B):
    U = _samples(seed, B, outliers=0.3)
    Fs, valid = seven_point_batch(U, repeats=False)
    Fr, vr = _seven_point_svd(U, 1e-10)
    for k in range(B):
        a, b = Fs[k][valid[k]].reshape(-1, 9), Fr[k][vr[k]].reshape(-1, 9)
        assert len(a) == len(b)
        # the same set of unit matrices, up to sign and order (|cos| of the angle is 1)
        cos = np.abs(a @ b.T)
        assert np.allclose(cos.max(axis=1), 1, atol=1e-7) and np.allclose(cos.max(axis=0), 1, atol=1e-7)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 8), st.integers(1, 20))
def test_cofactor_rows_are_cross_products(seed, k, B):
    A = np.random.default_rng(seed).normal(size=(k, 3, 3, B))
    C = _cofactor_rows(A)
    a = np.moveaxis(A, -1, 1)  # (k, B, 3, 3)
    rows = np.stack(
        [
            np.cross(a[..., 1, :], a[..., 2, :]),
            np.cross(a[..., 2, :], a[..., 0, :]),
            np.cross(a[..., 0, :], a[..., 1, :]),
        ],
        -2,
    )
    assert np.allclose(np.moveaxis(C, -1, 1), rows, rtol=1e-13, atol=1e-13)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 30), st.sampled_from([1e-3, 1.0, 1e3]))
def test_monic_root_rows_are_numpys_roots(seed, B, scale):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, B)) * scale ** np.array([3, 2, 1])[:, None]  # roots of size ~scale
    re, im = _monic_root_rows(a.copy())
    for k in range(B):
        ref = np.roots([1.0, a[2, k], a[1, k], a[0, k]])
        got = re[:, k] + 1j * im[:, k]
        # each reference root has a computed root near it (numpy's eigenvalues of the companion)
        assert np.all(np.min(np.abs(ref[:, None] - got[None]), axis=1) <= 1e-6 * scale)
        real = im[:, k] == 0
        assert np.all(np.abs(np.polyval([1.0, a[2, k], a[1, k], a[0, k]], re[real, k])) <= 1e-8 * scale**3)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 30))
def test_stack_members_are_the_rank2_members_of_the_plain_determinant(seed, B):
    rng = np.random.default_rng(seed)
    F1, F2 = rng.normal(size=(2, 9, B))
    Fs, valid = stack_members(pencil_rows(F1, F2))
    D = (F1 - F2).T.reshape(B, 3, 3)
    G = F2.T.reshape(B, 3, 3)
    ts = np.array([-1.0, 0.0, 1.0, 2.0])
    dets = np.linalg.det(G[:, None] + ts[None, :, None, None] * D[:, None])  # (B, 4)
    coef = np.linalg.solve(np.vander(ts, 4), dets.T).T  # highest power first
    for k in range(B):
        roots = np.roots(coef[k])
        gaps = np.abs(roots[:, None] - roots[None])[~np.eye(len(roots), dtype=bool)]
        if len(roots) < 3 or gaps.min() < 1e-4:
            continue  # a near-double root: whether it counts as real is up to the tolerance
        real = np.sort(roots[np.abs(roots.imag) < 1e-9].real)
        ref = G[k] + real[:, None, None] * D[k]
        ref /= np.linalg.norm(ref.reshape(-1, 9), axis=1)[:, None, None]
        got = Fs[k][valid[k]].reshape(-1, 9)
        assert len(got) == len(real)
        cos = np.abs(got @ ref.reshape(-1, 9).T)
        assert np.allclose(cos.max(axis=1), 1, atol=1e-8)
        assert np.all(np.abs(np.linalg.det(Fs[k][valid[k]])) < 1e-10)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 40), st.integers(2, 6))
def test_repeated_rows_is_the_plain_pairwise_comparison(seed, B, levels):
    rng = np.random.default_rng(seed)
    U = rng.integers(0, levels, (B, 7, 9)).astype(float)  # few levels: many equal rows
    U[rng.random(U.shape) < 0.05] = -0.0  # -0.0 equals 0.0
    k = U[:, :, _MATCH_COLUMNS]
    same = np.all(k[:, :, None] == k[:, None], axis=-1)  # (B, 7, 7): every pair, the diagonal too
    assert np.array_equal(_repeated_rows(U), np.count_nonzero(same, axis=(1, 2)) > 7)
