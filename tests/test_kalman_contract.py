"""kalman_homography keeps the project's error contract (docs/conventions.md, issue 14).

A caller's mistake raises ValueError naming the argument -- fewer than 4 primitives without
a prior, like estimate_homography; data that cannot determine A give a falsy
EstimationFailure with a reason -- a start or a running estimate where an equation is
undefined included (it raised a ValueError naming the internal "meas" before).
"""

import numpy as np
import pytest
from fuzz_strategies import assert_failure, assert_finite, assert_unit, fuzz
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.failure import EstimationFailure
from explorer.kalman.homography import kalman_homography, point_measurement
from explorer.kalman.implicit_ekf import ImplicitEKF, UndefinedAtEstimate
from explorer.kalman.measurements import endpoint_measurement

A_TRUE = np.array([[1.05, 0.02, 12.0], [-0.03, 0.98, -7.0], [1e-4, -2e-4, 1.0]])


def _map(A, x):
    q = np.c_[x, np.ones(len(x))] @ A.T
    return q[:, :2] / q[:, 2:]


def _segments(rng, count):
    a = rng.uniform(20, 620, (count, 2))
    b = a + rng.uniform(30, 200, (count, 2))
    return np.c_[a, b], np.c_[_map(A_TRUE, a), _map(A_TRUE, b)]


@pytest.mark.parametrize("count", [0, 1, 3])
def test_too_few_primitives_without_a_prior_raise_like_estimate_homography(count):
    x1 = np.random.default_rng(count).uniform(0, 600, (count, 2))
    x2 = _map(A_TRUE, x1)
    for estimate in (kalman_homography, explorer.estimate_homography):
        with pytest.raises(ValueError, match=rf"x1/x2, lines1/lines2: need at least 4 primitives .*got {count}"):
            estimate(x1, x2)


def test_three_primitives_with_a_prior_are_enough():
    x1 = np.array([[100.0, 80.0], [500.0, 120.0], [300.0, 400.0]])
    a0 = (A_TRUE / A_TRUE[2, 2]).ravel()[:8]
    res = kalman_homography(x1, _map(A_TRUE, x1), prior=(a0, np.eye(8)))
    assert res and res.n_used == 3


def test_a_start_where_the_segment_equation_is_undefined_gives_a_failure():
    """A33 = 1 with every other coefficient 0 (a vague prior at a = 0) is singular: the image-2
    endpoint equation n1^T A^-1 p = 0 cannot be evaluated there."""
    s1, s2 = _segments(np.random.default_rng(1), 5)
    res = kalman_homography(lines1=s1, lines2=s2, prior=(np.zeros(8), 1e6 * np.eye(8)), line_equation="endpoints2")
    assert isinstance(res, EstimationFailure) and not res
    assert res.method == "kalman_homography" and "domain of the equations" in res.reason
    assert res.elapsed > 0


def test_the_filter_alone_still_raises_a_value_error_at_a_singular_state():
    """UndefinedAtEstimate is a ValueError for direct users of the filter and its equations."""
    m = endpoint_measurement([0.0, 1.0, -5.0], [0.0, 5.0, 3.0, 5.0], np.eye(3), segment_image=2)
    with pytest.raises(UndefinedAtEstimate, match="singular"):
        m.linearize(np.zeros(8))
    assert issubclass(UndefinedAtEstimate, ValueError)
    with pytest.raises(ValueError, match="meas"):
        ImplicitEKF(np.zeros(3), np.eye(3)).update(point_measurement([0, 0], [1, 1]))  # a shape mistake


def test_a_segment_too_short_for_a_line_is_named():
    """Not coincident in pixels (that check names lines1 already) but too short to give a line
    in the filter's frame: the ValueError names the argument and the row."""
    rng = np.random.default_rng(2)
    x1 = rng.uniform(0, 1000, (6, 2))
    s1, s2 = _segments(rng, 3)
    s1[1] = [1.0, 1.0, 1.0 + 1e-12, 1.0]
    with pytest.raises(ValueError, match=r"lines1\[1\]"):
        kalman_homography(x1, _map(A_TRUE, x1), s1, s2)


@fuzz(40)
@given(
    n_points=st.integers(0, 6),
    n_segments=st.integers(1, 4),
    a0=arrays(np.float64, 8, elements=st.sampled_from([0.0, 1.0, -1.0, 1e-3, 50.0, 1e6])),
    scale=st.sampled_from([0.0, 1e-9, 1.0, 1e6]),
    equation=st.sampled_from(["auto", "eq6", "endpoints1", "endpoints2"]),
    linearize=st.sampled_from([None, "running", "start"]),
    gate=st.sampled_from([None, 0.9]),
    seed=st.integers(0, 2**16),
)
def test_any_valid_prior_gives_an_estimate_or_a_failure(
    n_points, n_segments, a0, scale, equation, linearize, gate, seed
):
    """Well-formed primitives and any finite prior: never an exception (the caller made no
    mistake), a valid estimate or a failure with a reason."""
    rng = np.random.default_rng(seed)
    x1 = rng.uniform(0, 640, (n_points, 2))
    x2 = x1 + rng.normal(0, 20, x1.shape)
    s1, s2 = _segments(rng, n_segments)
    s2 += rng.normal(0, 20, s2.shape)
    r = kalman_homography(
        x1 if n_points else None,
        x2 if n_points else None,
        s1,
        s2,
        prior=(a0, scale * np.eye(8)),
        line_equation=equation,
        linearize=linearize,
        confidence=gate,
    )
    if not r:
        return assert_failure(r)
    assert_unit(r.A)
    assert_finite(r.cov_A, r.a_normalized, r.S_normalized)
