"""The 7-point solver's small-stack shortcuts give numpy's own values (review 3.1)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from explorer.geometry.fundamental.pencil import _cofactors, _real_roots_monic, frobenius

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=100, deadline=None)
@given(M=arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 4), st.integers(1, 9)), elements=finite))
def test_frobenius_is_numpy_norm(M):
    for axis in range(M.ndim):
        assert np.array_equal(frobenius(M, axis), np.linalg.norm(M, axis=axis))
        assert np.array_equal(frobenius(M, axis, keepdims=True), np.linalg.norm(M, axis=axis, keepdims=True))


@settings(max_examples=100, deadline=None)
@given(A=arrays(np.float64, st.tuples(st.integers(1, 8), st.just(3), st.just(3)), elements=finite))
def test_cofactors_are_the_cross_products_of_rows(A):
    C = _cofactors(A)
    rows = np.stack([np.cross(A[:, 1], A[:, 2]), np.cross(A[:, 2], A[:, 0]), np.cross(A[:, 0], A[:, 1])], axis=1)
    assert np.allclose(C, rows, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(A).max() ** 2))
    scale = max(1.0, np.abs(A).max()) ** 3  # det's rounding
    with np.errstate(divide="ignore", invalid="ignore"):  # numpy's det (the reference) on subnormal entries
        det = np.linalg.det(A)
    assert np.allclose(np.einsum("bij,bij->b", A[:, :1], C[:, :1]), det, rtol=1e-9, atol=1e-12 * scale)


def test_cubic_roots_are_roots(rng):
    """Three real roots, one real root and a pair: each real one nulls the cubic."""
    roots = np.stack([rng.normal(size=3) for _ in range(50)])
    a3 = np.stack(
        [
            -roots.sum(1),
            (roots[:, 0] * roots[:, 1] + roots[:, 1] * roots[:, 2] + roots[:, 0] * roots[:, 2]),
            -roots.prod(1),
        ],
        1,
    )[:, ::-1]  # [a0, a1, a2]
    re, im = _real_roots_monic(a3)
    assert np.all(im == 0)
    assert np.allclose(np.sort(re, 1), np.sort(roots, 1), atol=1e-6)
    one = np.array([[1.0, 0.0, 0.0]])  # z^3 + 1: z = -1 and a complex pair
    re, im = _real_roots_monic(one)
    assert np.isclose(re[0, 0], -1.0) and im[0, 0] == 0 and np.allclose(np.abs(im[0, 1:]), np.sqrt(3) / 2)
