"""explorer.geometry.levenberg_marquardt against scipy.optimize.least_squares, and what its
flags mean (issue 14): ``converged`` only at a first-order optimal point (a damped step can
be tiny far from a minimum), ``stalled`` when the damping ran out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from explorer.geometry.levenberg_marquardt import GTOL, gradient_cosine, levenberg_marquardt, normal_matrix

T = np.linspace(0.0, 10.0, 60)


def exponentials(y, k: int):
    """Residuals and Jacobian of sum_i a_i exp(-b_i t) + c - y, p = (a1, b1, ..., ak, bk, c)."""

    def fun(p):
        a, b = p[0 : 2 * k : 2], p[1 : 2 * k : 2]
        with np.errstate(over="ignore", invalid="ignore"):
            E = np.exp(-np.outer(T, b))
            r = E @ a + p[-1] - y
            J = np.empty((T.size, 2 * k + 1))
            J[:, 0 : 2 * k : 2] = E
            J[:, 1 : 2 * k : 2] = -E * T[:, None] * a
        J[:, -1] = 1.0
        return r, J

    return fun


def problem(seed: int, k: int):
    """A noisy sum of k exponentials and a start off the truth, both from ``seed``."""
    rng = np.random.default_rng(seed)
    truth = np.array([1.0, 0.3, 0.8, 1.1, 0.5, 3.0][: 2 * k] + [0.2]) * rng.uniform(0.7, 1.3, 2 * k + 1)
    y = exponentials(np.zeros(T.size), k)(truth)[0] + rng.normal(0.0, 0.01, T.size)
    return exponentials(y, k), truth * rng.uniform(0.5, 1.5, truth.size)


def cosine_at(fun, p) -> float:
    r, J = fun(p)
    return gradient_cosine(J.T @ r, normal_matrix(J), float(r @ r))


def scipy_cost(fun, p0) -> float:
    sol = least_squares(lambda p: fun(p)[0], p0, jac=lambda p: fun(p)[1], method="lm", xtol=1e-15, ftol=1e-15)
    return 2.0 * sol.cost  # scipy's cost is half the sum of squares


def test_converged_means_first_order_optimal_on_an_ill_conditioned_fit():
    # Three exponentials and a constant (7 parameters): before, 11 of these 200 fits stopped
    # on a tiny damped step with a gradient cosine up to 0.1 and said converged.
    ends = [(levenberg_marquardt(f, p0), f) for f, p0 in (problem(s, 3) for s in range(200))]
    converged = [(lm, f) for lm, f in ends if lm.converged]
    assert len(converged) >= 150
    assert all(cosine_at(f, lm.p) <= GTOL for lm, f in converged)
    assert all(not lm.converged for lm, f in ends if cosine_at(f, lm.p) > GTOL)


@pytest.mark.parametrize("seed", range(10))
def test_the_end_point_is_scipys_on_a_well_posed_fit(seed):
    fun, p0 = problem(seed, 1)  # one exponential and a constant: one minimum near the start
    lm = levenberg_marquardt(fun, p0)
    assert lm.converged and not lm.stalled
    assert abs(lm.cost - scipy_cost(fun, p0)) <= 1e-9 * lm.cost


def test_linear_least_squares_in_one_step_to_lstsq():
    rng = np.random.default_rng(3)
    A, b = rng.normal(size=(40, 5)), rng.normal(size=40)
    lm = levenberg_marquardt(lambda p: (A @ p - b, A), np.zeros(5))
    best = np.linalg.lstsq(A, b, rcond=None)[0]
    assert lm.converged and np.allclose(lm.p, best, atol=1e-9)
    assert math.isclose(lm.cost, float(np.sum((A @ best - b) ** 2)), rel_tol=1e-12)


def test_rosenbrock_reaches_its_minimum_like_scipy():
    def fun(p):
        x, y = p
        return np.array([10.0 * (y - x * x), 1.0 - x]), np.array([[-20.0 * x, 10.0], [-1.0, 0.0]])

    lm = levenberg_marquardt(fun, np.array([-1.2, 1.0]), max_iter=500)
    assert lm.converged and np.allclose(lm.p, [1.0, 1.0], atol=1e-6)
    assert lm.cost <= scipy_cost(fun, np.array([-1.2, 1.0])) + 1e-20


def test_a_wrong_jacobian_stalls_and_is_not_converged():
    rng = np.random.default_rng(5)
    A, b = rng.normal(size=(30, 4)), rng.normal(size=30)
    lm = levenberg_marquardt(lambda p: (A @ p - b, -A), np.zeros(4))  # J of the wrong sign: every step goes up
    assert lm.stalled and not lm.converged
    assert np.array_equal(lm.p, np.zeros(4))
    assert cosine_at(lambda p: (A @ p - b, A), lm.p) > GTOL
