"""The epipolar criterion's normal equations from the Kronecker moments (criteria.py) are the
ones of its (9, 2N) derivative rows: the plain product A A^T of the derivatives by F, and
the literal J of the pixel residuals (review eq. 15)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.criteria import (
    _epipolar_terms,
    _normal_equations,
    epipolar_criterion,
    epipolar_normal_equations,
    point_moments,
    stacked_points,
)
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.parameterization import chart, from_params
from explorer.geometry.homogeneous import to_homogeneous
from explorer.synthetic import random_scene


def _plain(F, dF, X, s, sqrt_w=None):
    """(r, J^T r, J^T J) from the (9, 2N) derivative rows A: J = A^T dF."""
    d, A = _epipolar_terms(F, X, np.asarray(s, float))
    return _normal_equations(d.ravel(), A, dF, sqrt_w)


def _frame(n, rng, outliers=0.2):
    s = random_scene(n, rng=rng, noise=0.5, outlier_fraction=outliers)
    norm = Normalization(s.x1, s.x2)
    Fn = norm.normalize(s.F)
    m, p = chart(Fn / np.linalg.norm(Fn))
    Fn, dFn = from_params(p + rng.normal(0, 1e-2, 7), m, jacobian=True)
    X = stacked_points(to_homogeneous(norm.x1), to_homogeneous(norm.x2))
    return s, norm, Fn, dFn, X, (norm.T1[0, 0], norm.T2[0, 0])


def _close(got, ref, rtol):
    for a, b in zip(got, ref):
        assert a.shape == b.shape
        assert np.abs(a - b).max() <= rtol * np.abs(b).max()


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(8, 400), st.booleans(), st.booleans())
def test_moments_give_the_derivative_rows_normal_equations(seed, n, weighted, cached):
    rng = np.random.default_rng(seed)
    _, _, Fn, dFn, X, s = _frame(n, rng)
    w = rng.uniform(0.0, 2.0, 2 * n) if weighted else None
    got = epipolar_normal_equations(Fn, dFn, X, s, w, **({"moments": point_moments(X)} if cached else {}))
    _close(got, _plain(Fn, dFn, X, s, w), 1e-12)
    assert np.array_equal(got[2], got[2].T)


def test_moments_give_the_pixel_criterions_jacobian(rng):
    """Against epipolar_criterion on the pixel F, whose J (2N, 7) is formed."""
    s, norm, Fn, dFn, X, sc = _frame(300, rng)
    r, J = epipolar_criterion(norm.denormalize(Fn), norm.jacobian() @ dFn, to_homogeneous(s.x1), to_homogeneous(s.x2))
    got = epipolar_normal_equations(Fn, dFn, X, sc, moments=point_moments(X))
    _close(got, (r, J.T @ r, J.T @ J), 1e-8)


def test_a_match_at_an_epipole_takes_the_plain_path(rng):
    """A match whose epipolar line has no direction (x1 at the epipole of image 1): the same
    finite normal equations as the derivative rows give (the distance counts as zero)."""
    _, _, Fn, dFn, X, s = _frame(50, rng)
    Fn[:, 2] = 0.0  # rank 2 with e1 = (0, 0, 1): F x1 is exactly 0 there
    X = X.copy()
    X[0, :2, 7] = 0.0  # match 7's x1 at e1: image 2's line of it vanishes
    got = epipolar_normal_equations(Fn, dFn, X, s, moments=point_moments(X))
    assert all(np.isfinite(a).all() for a in got)
    assert got[0][50 + 7] == 0.0
    _close(got, _plain(Fn, dFn, X, s), 1e-12)


@pytest.mark.parametrize("n", [8, 1000])
def test_point_moments_are_the_coordinate_products(n, rng):
    X = rng.normal(size=(2, 3, n))
    P = point_moments(X)
    pairs = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    assert P.shape == (2, 6, n)
    for t, (a, b) in enumerate(pairs):
        assert np.array_equal(P[:, t], X[:, a] * X[:, b])
