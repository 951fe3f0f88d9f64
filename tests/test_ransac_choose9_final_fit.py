"""The final fit of LMedS and the RANSAC family (methods._refine_inliers): the fits before the
last only choose the inliers, by the normalized 8-point method (3.2.5); the F returned is the
eq.-15 LM (the review's nonlinear method) on the final inlier set, converged to REFINE_FTOL,
and the inliers returned are those of that F."""

from types import SimpleNamespace

import numpy as np
import pytest

import explorer
from explorer.geometry.epipolar import rms, sampson_residuals, symmetric_residuals
from explorer.geometry.fundamental import kernel as kernel_module
from explorer.geometry.fundamental import methods
from explorer.geometry.fundamental.criteria import epipolar_criterion
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.nonlinear import refine
from explorer.synthetic import random_scene

METHODS = ["ransac", "msac", "lo_ransac", "lmeds"]


def _spied(monkeypatch):
    """Lists of the LM fits (x1, x2, ftol, out) and of the 8-point fits (masks) of the final
    fit of one call (lo_ransac's local optimisation in the loop fits too: not counted)."""
    lm, eight, final = [], [], []
    minimize, fit, refine_inliers = methods._minimize, kernel_module.FundamentalKernel.fit, methods._refine_inliers

    def spy_refine_inliers(*a, **k):
        final.append(True)
        return refine_inliers(*a, **k)

    def spy_minimize(x1, x2, *a, **k):
        out = minimize(x1, x2, *a, **k)
        lm.append((x1, x2, k["ftol"], out))
        return out

    def spy_fit(self, mask):
        if final:
            eight.append(mask.copy())
        return fit(self, mask)

    monkeypatch.setattr(methods, "_minimize", spy_minimize)
    monkeypatch.setattr(kernel_module.FundamentalKernel, "fit", spy_fit)
    monkeypatch.setattr(methods, "_refine_inliers", spy_refine_inliers)
    return lm, eight


def _unit(F):
    F = F / np.linalg.norm(F)
    return F * np.sign(F.flat[np.argmax(np.abs(F))])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1])
def test_the_final_f_is_the_eq15_lm_on_the_final_inliers(method, seed, monkeypatch):
    """One LM fit, on the last chosen set, within REFINE_FTOL of the minimum of eq. 15 there
    (a tight LM from its F lowers the cost by less than twice that share); at most
    REFINE_ROUNDS - 1 choosing 8-point fits; the returned F is the LM's and the returned
    mask is the inlier set of that F."""
    lm, eight = _spied(monkeypatch)
    s = random_scene(600, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=0.3)
    res = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    assert res
    assert len(lm) == 1 and lm[0][2] == methods.REFINE_FTOL
    assert 1 <= len(eight) <= methods.REFINE_ROUNDS - 1
    x1, x2, _, out = lm[0]
    tight = refine(x1, x2, out["F"], epipolar_criterion, norm=Normalization(x1, x2), ftol=1e-13)
    assert out["info"]["cost"] - tight.lm.cost <= 2 * methods.REFINE_FTOL * tight.lm.cost
    assert not out["warnings"]
    assert np.allclose(_unit(res.F), _unit(out["F"]), atol=1e-12)
    if method != "lmeds":  # the RANSAC family's masks: Sampson distance <= the threshold (1 px)
        assert np.array_equal(res.inliers, np.abs(sampson_residuals(res.F, s.x1, s.x2)) <= 1.0)
        kernel = kernel_module.FundamentalKernel(s.x1, s.x2, "sampson")
        last = kernel.to_pixels(kernel.fit(eight[-1]))  # the last 8-point fit: its inliers are the LM's
        assert np.array_equal(x1, s.x1[np.abs(sampson_residuals(last, s.x1, s.x2)) <= 1.0])


def test_a_fit_that_keeps_the_inliers_is_followed_by_the_lm_on_them(monkeypatch):
    """Noise-free inliers: the 8-point fit on the loop's inliers is exact and keeps the set,
    so the LM comes next, on that same set (one choosing fit, not two)."""
    lm, eight = _spied(monkeypatch)
    s = random_scene(200, rng=np.random.default_rng(5), noise=0.0, outlier_fraction=0.2)
    assert explorer.estimate_fundamental(s.x1, s.x2, "ransac", rng=0)
    assert len(eight) == 1 and len(lm) == 1
    assert np.array_equal(lm[0][0], s.x1[eight[0]])


@pytest.mark.parametrize("method", METHODS)
def test_the_error_is_within_a_bound_of_the_noise(method):
    """30 % outliers, 0.5 px noise, 600 matches, ten seeds: the RMS distance of the noise-free
    inliers to the epipolar lines of the returned F is at most 3 sigma sqrt(7 / N) in the median
    over the seeds (7 parameters fitted to N inliers leave the lines an error of order
    sigma sqrt(7 / N); the eq.-15 fit of the true inliers from the true F gives 1.4 of it), and
    at most twice the error of that fit (a 1 px Sampson threshold at 0.5 px noise drops some
    true inliers: 1.2-1.7 times measured)."""
    ratios, to_oracle = [], []
    for seed in range(10):
        s = random_scene(600, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=0.3)
        res = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
        assert res
        x1, x2 = s.x1[~s.outliers], s.x2[~s.outliers]
        oracle = refine(x1, x2, s.F, epipolar_criterion, norm=Normalization(x1, x2)).F
        g1, g2 = s.x1_true[~s.outliers], s.x2_true[~s.outliers]
        err = rms(symmetric_residuals(res.F, g1, g2))
        ratios.append(err / (s.noise * np.sqrt(7 / len(x1))))
        to_oracle.append(err / rms(symmetric_residuals(oracle, g1, g2)))
    assert np.median(ratios) <= 3.0
    assert np.median(to_oracle) <= 2.0


def test_a_choosing_fit_that_would_leave_fewer_than_8_inliers_is_not_taken(monkeypatch):
    """An 8-point fit whose F keeps almost no match (here a wrong F forced on the kernel) does
    not replace the loop's inliers: the LM runs on them and returns F near the truth."""
    s = random_scene(300, rng=np.random.default_rng(2), noise=0.5, outlier_fraction=0.3)
    kernel = kernel_module.FundamentalKernel(s.x1, s.x2, "sampson")
    start = np.abs(sampson_residuals(s.F, s.x1, s.x2)) <= 1.0
    wrong = kernel.from_pixels(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
    assert np.count_nonzero(np.abs(sampson_residuals(kernel.to_pixels(wrong), s.x1, s.x2)) <= 1.0) < 8
    monkeypatch.setattr(kernel, "fit", lambda mask: wrong)
    outcome = SimpleNamespace(model=kernel.from_pixels(s.F), inliers=start)
    F, inliers = methods._refine_inliers(s.x1, s.x2, kernel, outcome, np.random.default_rng(0), None, True, 1.0)
    assert np.count_nonzero(inliers) >= 0.9 * np.count_nonzero(start)
    assert rms(symmetric_residuals(F, s.x1_true[~s.outliers], s.x2_true[~s.outliers])) < 0.5
