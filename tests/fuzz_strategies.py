"""Hypothesis strategies and result checks shared by the fuzz suites (tests/test_fuzz*.py).

The contract every public function is held to: for any input it returns a valid result
(finite numbers, documented shapes; a truthy estimate with a finite unit-norm model, or a
falsy failure with a non-empty reason) or raises ``ValueError`` -- never another exception,
never NaN in a result marked valid, never a RuntimeWarning (pytest makes it an error).
"""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays


def fuzz(max_examples: int):
    """The settings of every fuzz test: ``max_examples`` (kept modest: the suite runs in a
    minute on two cores; ``EXPLORER_FUZZ_SCALE=20`` multiplies them for a deeper search by
    hand), no deadline (a shared CI machine), no too_slow health check. The CI profile of
    conftest.py (derandomized, no database) is the parent when loaded."""
    return settings(
        max_examples=max(1, round(max_examples * float(os.environ.get("EXPLORER_FUZZ_SCALE", "1")))),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


coords = st.one_of(
    st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, 1.0, -1.0, 1e-9, 511.0, 1e4]),
)
finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
huge = st.sampled_from([1e150, -1e150, 1e300, 1e-300, 0.0])


def _project(H, x):
    h = np.c_[x, np.ones(len(x))] @ H.T
    with np.errstate(all="ignore"):
        p = h[:, :2] / h[:, 2:]
    return np.where(np.isfinite(p), p, 0.0)


@st.composite
def matches(draw, n_min=8, n_max=40):
    """(x1, x2) (N, 2): random, identical, shifted, half-duplicated, or on one plane (x2 = H x1
    for a random H near the identity, with a few outliers)."""
    n = draw(st.integers(n_min, n_max))
    x1 = draw(arrays(np.float64, (n, 2), elements=coords))
    kind = draw(st.sampled_from(["random", "copy", "shift", "dupes", "plane"]))
    if kind == "copy":
        x2 = x1.copy()
    elif kind == "shift":
        x2 = x1 + draw(st.floats(-50, 50))
    elif kind == "plane":
        H = np.eye(3) + draw(arrays(np.float64, (3, 3), elements=st.floats(-0.3, 0.3)))
        H[2, :2] *= 1e-3
        x2 = _project(H, x1)
        k = draw(st.integers(0, n // 3))
        x2[:k] += draw(arrays(np.float64, (k, 2), elements=st.floats(-100, 100)))
    else:
        x2 = draw(arrays(np.float64, (n, 2), elements=coords))
    if kind == "dupes" and n:
        x1[: n // 2] = x1[0]
    return x1, x2


@st.composite
def segments(draw, m_min=0, m_max=8):
    """(s1, s2) (M, 4) segment matches: random, or zero-length, or identical in both images."""
    m = draw(st.integers(m_min, m_max))
    s1 = draw(arrays(np.float64, (m, 4), elements=coords))
    kind = draw(st.sampled_from(["random", "copy", "points"]))
    s2 = s1.copy() if kind == "copy" else draw(arrays(np.float64, (m, 4), elements=coords))
    if kind == "points":
        s1[:, 2:] = s1[:, :2]
    return s1, s2


hostile = st.one_of(
    arrays(np.float64, st.tuples(st.integers(0, 6), st.integers(0, 4)), elements=st.floats(allow_nan=True)),
    st.just([[1, 2], [3, "x"]]),
    st.just(None),
    st.just(np.full((5, 2), np.inf)),
    st.just(np.ones((5, 2)) * (1 + 1j)),
)


@st.composite
def rank2_F(draw):
    """A random rank-2 F (any scale): the product of two random 3 x 3 with one singular value dropped."""
    A = draw(arrays(np.float64, (3, 3), elements=st.floats(-10, 10, allow_nan=False)))
    U, s, Vt = np.linalg.svd(A + np.eye(3) * draw(st.floats(0.1, 5)))
    return U @ np.diag([s[0], max(s[1], 1e-3 * s[0]), 0.0]) @ Vt


@st.composite
def intrinsics(draw):
    """A 3 x 3 K: a plausible camera, or a hostile one (singular, zero focal, negative, huge,
    not upper triangular)."""
    kind = draw(st.sampled_from(["camera", "camera", "singular", "zero", "random", "huge"]))
    f = draw(st.floats(1.0, 5000.0))
    K = np.array([[f, 0, draw(st.floats(-100, 1000))], [0, f * draw(st.floats(0.5, 2)), draw(finite)], [0, 0, 1.0]])
    if kind == "singular":
        K[1] = K[0]
    elif kind == "zero":
        K[:] = 0.0
    elif kind == "random":
        K = draw(arrays(np.float64, (3, 3), elements=st.floats(-10, 10)))
    elif kind == "huge":
        K[:2, :2] *= 1e150
    return K


def matrix3(elements=finite):
    return arrays(np.float64, (3, 3), elements=elements)


def refuses(call):
    """Run ``call()``: its result, or None when it raised ValueError (a refused input). Any
    other exception propagates and fails the test."""
    try:
        return call()
    except ValueError as exc:
        assert str(exc), "a ValueError must say what is wrong"
        return None


def reads(call):
    """Run a file reader ``call()``: its result, or None when it refused the file with a
    ValueError or an OSError saying why. Any other exception fails the test."""
    try:
        return call()
    except (ValueError, OSError) as exc:
        assert str(exc), "a refusal must say what is wrong"
        return None


def assert_finite(*arrays_):
    for a in arrays_:
        assert a is not None
        assert np.all(np.isfinite(np.asarray(a, float))), a


def assert_unit(M, shape=(3, 3)):
    M = np.asarray(M)
    assert M.shape == shape
    assert_finite(M)
    assert np.isclose(np.linalg.norm(M), 1.0)


def assert_failure(r):
    """A falsy estimate must say why."""
    assert not r
    assert isinstance(r.reason, str) and r.reason


def check_fundamental(r, n):
    """A result of estimate_fundamental on n matches: valid, or a failure with a reason."""
    if not r:
        return assert_failure(r)
    assert_unit(r.F)
    assert r.residuals.shape == (n,) and np.all(np.isfinite(r.residuals))
    assert r.inliers.shape == (n,) and r.inliers.dtype == bool
    assert not np.any(np.isnan(np.concatenate(r.epipole_pixels)))


def check_homography(r, n_points, n_lines):
    """A result of estimate_homography / kalman_homography: valid, or a failure with a reason."""
    if not r:
        return assert_failure(r)
    assert_unit(r.H)
    assert r.inliers_points.shape == (n_points,) and r.inliers_lines.shape == (n_lines,)
    assert r.residuals_points.shape == (n_points,) and r.residuals_lines.shape == (n_lines,)
    for res in (r.residuals_points, r.residuals_lines):
        assert not np.any(np.isnan(res)) and np.all(res >= 0)
    assert np.all(np.isfinite(r.residuals_points[r.inliers_points]))
    assert np.all(np.isfinite(r.residuals_lines[r.inliers_lines]))
    assert np.isfinite(r.rms)
    if r.cov is not None:
        assert_finite(r.cov)
