"""The final fit of LMedS and RANSAC (methods._refine_inliers) after the speed pass: the LM's
predicted-gain stop ends where the plain LM ends, to its tolerance; the rounds before the
last, which only choose inliers, end within CHOOSING_FTOL of their minimum and the last
within REFINE_FTOL."""

import numpy as np
import pytest

import explorer
from explorer.geometry.fundamental import methods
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


@pytest.mark.parametrize("method", ["ransac", "msac", "lo_ransac", "lmeds"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_rounds_reach_their_tolerances(method, seed, monkeypatch):
    """The rounds before the last end within CHOOSING_FTOL of the minimum of eq. 15 on their
    inliers, the last within REFINE_FTOL, without a warning (a tight LM from their F lowers
    the cost by less than twice that share of it); the returned F is the last round's."""
    fits = []
    original = methods._minimize

    def spy(x1, x2, *a, **k):
        out = original(x1, x2, *a, **k)
        fits.append((x1, x2, k["ftol"], out))
        return out

    monkeypatch.setattr(methods, "_minimize", spy)
    s = random_scene(600, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=0.3)
    res = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    assert res and 1 <= len(fits) <= methods.REFINE_ROUNDS
    assert [f[2] for f in fits] == [methods.CHOOSING_FTOL] * (len(fits) - 1) + [methods.REFINE_FTOL]
    for x1, x2, ftol, out in fits:
        tight = refine(x1, x2, out["F"], epipolar_criterion, norm=Normalization(x1, x2), ftol=1e-13)
        assert out["info"]["cost"] - tight.lm.cost <= 2 * ftol * tight.lm.cost
    assert not fits[-1][3]["warnings"]
    G = fits[-1][3]["F"] / np.linalg.norm(fits[-1][3]["F"])
    assert min(np.linalg.norm(res.F - G), np.linalg.norm(res.F + G)) < 1e-9


def test_a_round_that_keeps_the_inliers_is_followed_by_the_last(monkeypatch):
    """Where a choosing round leaves the inlier set as it was, the next fit is the converged
    one, on the same inliers (not a second choosing fit)."""
    fits = []
    original = methods._minimize

    def spy(x1, x2, *a, **k):
        fits.append((x1.copy(), k["ftol"]))
        return original(x1, x2, *a, **k)

    monkeypatch.setattr(methods, "_minimize", spy)
    s = random_scene(200, rng=np.random.default_rng(5), noise=0.0, outlier_fraction=0.2)
    assert explorer.estimate_fundamental(s.x1, s.x2, "ransac", rng=0)
    assert [f[1] for f in fits] == [methods.CHOOSING_FTOL, methods.REFINE_FTOL]
    assert np.array_equal(fits[0][0], fits[1][0])
