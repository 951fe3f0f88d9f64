"""The LM's predicted-gain stop, used by the final fit of LMedS and RANSAC
(methods._refine_inliers): it ends where the plain LM ends, to its tolerance. The final fit's
rounds themselves are tested in tests/test_ransac_choose9_final_fit.py."""

import numpy as np
import pytest

from explorer.geometry.fundamental.criteria import epipolar_criterion
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.nonlinear import FTOL, refine
from explorer.geometry.levenberg_marquardt import GTOL, gradient_cosine, levenberg_marquardt, predicted_gain
from explorer.synthetic import random_scene


def test_predicted_gain_is_the_gauss_newton_steps_reduction(rng):
    """g^T A^-1 g = ||r||^2 - min_d ||r + J d||^2 (the linearized cost's least value)."""
    J, r = rng.normal(size=(40, 7)), rng.normal(size=40)
    d = np.linalg.lstsq(J, -r, rcond=None)[0]
    want = r @ r - np.sum((r + J @ d) ** 2)
    assert abs(predicted_gain(J.T @ J, J.T @ r) - want) <= 1e-10 * (r @ r)
    assert predicted_gain(np.zeros((7, 7)), J.T @ r) == np.inf  # singular: no prediction


def _refinement(seed, n=400):
    """A noisy inlier scene and a start F off the truth, for the eq.-15 LM."""
    s = random_scene(n, rng=np.random.default_rng(seed), noise=0.5)
    F0 = s.F / np.linalg.norm(s.F) + np.random.default_rng(seed + 1).normal(0, 2e-4, (3, 3))
    return s, F0, Normalization(s.x1, s.x2)


@pytest.mark.parametrize("ftol", [1e-8, FTOL])
def test_predicted_stop_ends_within_the_tolerance_of_the_plain_stop(ftol):
    """Over ten scenes: converged, the cost within ftol of the plain LM's (to rounding), never
    more evaluations, and fewer on some."""
    fewer = 0
    for seed in range(10):
        s, F0, norm = _refinement(seed)
        runs = {}
        for predicted in (False, True):
            calls = []

            def counted(criterion, calls=calls):
                def c(*a):
                    calls.append(1)
                    return criterion(*a)

                c.normal_equations = lambda *a, **k: (calls.append(1), criterion.normal_equations(*a, **k))[1]
                return c

            ref = refine(s.x1, s.x2, F0, counted(epipolar_criterion), norm=norm, ftol=ftol, predicted=predicted)
            runs[predicted] = (ref, len(calls))
        (plain, n_plain), (fast, n_fast) = runs[False], runs[True]
        assert plain.lm.converged and fast.lm.converged
        assert fast.lm.cost - plain.lm.cost <= 2 * ftol * plain.lm.cost + 1e-12 * plain.lm.cost
        assert n_fast <= n_plain
        fewer += n_fast < n_plain
    assert fewer >= 1


def test_predicted_stop_takes_no_step_at_a_minimum():
    s, F0, norm = _refinement(3)
    first = refine(s.x1, s.x2, F0, epipolar_criterion, norm=norm, ftol=1e-10)
    again = refine(s.x1, s.x2, first.F, epipolar_criterion, norm=norm, ftol=1e-8, predicted=True)
    assert again.lm.converged and again.lm.iterations == 0
    assert abs(again.lm.cost - first.lm.cost) <= 1e-9 * first.lm.cost


def test_predicted_stop_needs_the_gradient_test(rng):
    """A point whose Gauss-Newton model predicts no gain but whose gradient is not small
    (a singular direction of J) is not taken for a minimum: the plain stop decides."""
    t = np.linspace(0.0, 3.0, 30)
    y = 2.0 * np.exp(-1.3 * t) + rng.normal(0, 0.01, t.size)

    def fun(q):
        e = np.exp(-q[1] * t)
        return q[0] * e - y, np.stack([e, -q[0] * t * e], 1)

    res = levenberg_marquardt(fun, np.array([1.0, 0.5]), predicted=True)
    plain = levenberg_marquardt(fun, np.array([1.0, 0.5]))
    assert res.converged and np.allclose(res.p, plain.p, rtol=1e-5)
    r, J = fun(res.p)
    assert gradient_cosine(J.T @ r, J.T @ J, r @ r) <= GTOL
