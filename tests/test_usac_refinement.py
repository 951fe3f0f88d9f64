"""The refinement thresholds of the robust defaults: estimate_homography's is wider than its
score's (explorer.planar.usac_homography.REFINE_FACTOR), and both the F and the H
refinements fit the matches within their own threshold."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import explorer
from explorer.geometry.epipolar import rms, symmetric_residuals
from explorer.geometry.fundamental.usac import _polish
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.planar.primitives import as_primitives
from explorer.planar.usac_homography import REFINE_FACTOR, UsacHomographyKernel
from explorer.robust.least_variance import FinalReweighting
from explorer.robust.scores import make_score
from explorer.robust.sigma_consensus import SigmaConsensus
from explorer.robust.usac import UsacOptions
from explorer.synthetic import plane_scene, random_scene
from explorer.synthetic.scenes import make_scene


def _transfer_rms(H, sc):
    g1, g2 = sc.x1_true[~sc.outliers], sc.x2_true[~sc.outliers]
    y = np.c_[g1, np.ones(len(g1))] @ H.T
    return float(np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - g2) ** 2, axis=1))))


def test_the_refinement_threshold_defaults_to_sqrt3_times_the_score_threshold_and_is_used():
    sc = plane_scene(300, rng=np.random.default_rng(3), noise=1.0, outlier_fraction=0.5)
    r = explorer.estimate_homography(sc.x1, sc.x2, rng=0)
    t = r.info["thresholds"]
    assert t["score"] == 3.0 and t["mask"] == 3.0 and t["refine"] == pytest.approx(3.0 * np.sqrt(3))
    assert REFINE_FACTOR == pytest.approx(np.sqrt(3))
    # the final refinement fitted more matches than the returned mask holds: those within sqrt(3) t
    assert r.inliers_points.sum() < r.info["refinement_inliers"] <= np.count_nonzero(~sc.outliers) + 3


def test_a_refinement_threshold_equal_to_the_score_threshold_fits_the_mask():
    sc = plane_scene(300, rng=np.random.default_rng(4), noise=1.0, outlier_fraction=0.5)
    r = explorer.estimate_homography(sc.x1, sc.x2, rng=0, lo_threshold=3.0)
    assert r.info["thresholds"]["refine"] == 3.0
    assert r.info["refinement_inliers"] == r.inliers_points.sum()


def test_refitting_every_inlier_is_more_accurate_than_refitting_the_score_inliers():
    # 1 px noise in both images: 3 px of symmetric transfer leaves out ~10 % of the inliers,
    # mostly where H magnifies the noise; sqrt(3) x 3 px leaves out ~0.1 %. The
    # Levenberg-Marquardt step of the refinement from the loop's model, on either set (the
    # last step, sigma-consensus, refits every match: tested below)
    wide, tight = [], []
    for seed in range(12):
        sc = plane_scene(300, rng=np.random.default_rng(100 + seed), noise=1.0, outlier_fraction=0.6)
        kernel = UsacHomographyKernel(as_primitives(sc.x1, sc.x2))
        model = kernel.from_pixels(explorer.estimate_homography(sc.x1, sc.x2, rng=seed, refine=False).H)
        r2 = kernel.residuals_sq(model[None])[0]
        for t, out in ((3.0 * REFINE_FACTOR, wide), (3.0, tight)):
            out.append(_transfer_rms(kernel.to_pixels(kernel.polish(model, (r2 <= t * t).astype(float))), sc))
    assert np.mean(wide) < 0.97 * np.mean(tight), (np.mean(wide), np.mean(tight))


def test_the_fundamental_matrix_refinement_fits_the_matches_within_its_own_threshold():
    sc = random_scene(400, rng=np.random.default_rng(5), noise=1.0, outlier_fraction=0.3)
    kernel = UsacFundamentalKernel(sc.x1, sc.x2, 3.0)
    model = kernel.from_pixels(sc.F)
    score = make_score("msac", 1.5)
    cost = float(score.loss(kernel.residuals_sq(model[None])).sum())
    wide = kernel.residuals_sq(model[None])[0] <= 9.0
    assert 0 < wide.sum() < len(wide)

    def cost_on_wide(F):
        return float(kernel.residuals_sq(F[None])[0][wide].sum())

    f_wide, _, ok_wide = _polish(kernel, score, model, cost, UsacOptions(lo_threshold=3.0))
    f_tight, _, ok_tight = _polish(kernel, score, model, cost, UsacOptions(lo_threshold=1.5))
    assert ok_wide and ok_tight
    # the refinement at 3 px minimises the Sampson distances of the matches within 3 px (it
    # used to weight them by the score's weights, zero beyond 1.5 px: the same as f_tight)
    assert cost_on_wide(f_wide) < 0.999 * cost_on_wide(f_tight)
    base = explorer.estimate_fundamental(sc.x1, sc.x2, rng=0)
    assert base.info["thresholds"]["refine"] == 1.5 and base.info["refinement_inliers"] > 0.6 * len(sc.x1)


def _without_sigma_consensus(monkeypatch):
    """Both defaults with their refinement's last step (sigma-consensus; for H, the
    least-variance choice of its weights) switched off."""

    def identity(model, *args, **kwargs):
        return SigmaConsensus(model, None, 0)

    def identity_h(model, *args, **kwargs):
        return FinalReweighting(model, "sigma-consensus", None, 0, {})

    monkeypatch.setattr(sys.modules["explorer.geometry.fundamental.usac"], "sigma_consensus", identity)
    monkeypatch.setattr(sys.modules["explorer.planar.usac_homography"], "final_reweighting", identity_h)


def _f_error(F, sc, m=30):
    g = make_scene(
        sc.K1, sc.K2, sc.R, sc.t, m, rng=np.random.default_rng(1), image_size=sc.image_size, depth=(3.0, 8.0)
    )
    return rms(symmetric_residuals(F, g.x1_true, g.x2_true))


def test_sigma_consensus_refits_the_tails_of_the_noise_that_the_refinement_threshold_cuts(monkeypatch):
    # 1 px noise: the Sampson distance of an inlier is N(0, 1 px), so the 1.5 px refinement
    # threshold leaves out 13 % of the inliers, the most informative ones about the noise's
    # tails; MAGSAC++'s weights at 2 x 3.64 sigma_hat (about 7 px) take them back
    scenes = [random_scene(300, rng=np.random.default_rng(700 + s), noise=1.0, outlier_fraction=0.3) for s in range(10)]
    runs = [explorer.estimate_fundamental(sc.x1, sc.x2, rng=s) for s, sc in enumerate(scenes)]
    with_step = [_f_error(r.F, sc) for r, sc in zip(runs, scenes)]
    for r in runs:
        t = r.info["sigma_consensus_threshold"]
        # sigma_hat of the inliers within 1.5 px: 0.6-1 times the true 1 px (the cut biases it low)
        assert 2 * 3.64 * 0.6 < t < 2 * 3.64 * 1.0
        assert r.info["thresholds"]["refine"] == 1.5
    _without_sigma_consensus(monkeypatch)
    without = [_f_error(explorer.estimate_fundamental(sc.x1, sc.x2, rng=s).F, sc) for s, sc in enumerate(scenes)]
    # ~210 inliers at 1 px: F's error on noise-free points is a fraction of the noise
    assert np.mean(with_step) < 0.4 and np.mean(with_step) < 0.85 * np.mean(without), (
        np.mean(with_step),
        np.mean(without),
    )


def test_sigma_consensus_makes_the_homography_nearly_independent_of_the_refinement_threshold(monkeypatch):
    # with 3 px as the refinement threshold the LM step drops the tails (the test above the
    # sigma-consensus ones); the last step refits every match and recovers them
    scenes = [plane_scene(300, rng=np.random.default_rng(100 + s), noise=1.0, outlier_fraction=0.6) for s in range(12)]

    def errors(**kw):
        return [
            _transfer_rms(explorer.estimate_homography(sc.x1, sc.x2, rng=s, **kw).H, sc) for s, sc in enumerate(scenes)
        ]

    tight, wide = errors(lo_threshold=3.0), errors()
    _without_sigma_consensus(monkeypatch)
    tight_without = errors(lo_threshold=3.0)
    assert np.mean(tight) < 0.9 * np.mean(tight_without), (np.mean(tight), np.mean(tight_without))
    assert abs(np.mean(tight) - np.mean(wide)) < 0.05 * np.mean(wide)
