"""The refinement thresholds of the robust defaults: estimate_homography's is wider than its
score's (explorer.planar.usac_homography.REFINE_FACTOR), and both the F and the H
refinements fit the matches within their own threshold."""

from __future__ import annotations

import numpy as np
import pytest

import explorer
from explorer.geometry.fundamental.usac import _polish
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.planar.usac_homography import REFINE_FACTOR
from explorer.robust.scores import make_score
from explorer.robust.usac import UsacOptions
from explorer.synthetic import plane_scene, random_scene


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
    # mostly where H magnifies the noise; sqrt(3) x 3 px leaves out ~0.1 %
    wide, tight = [], []
    for seed in range(12):
        sc = plane_scene(300, rng=np.random.default_rng(100 + seed), noise=1.0, outlier_fraction=0.6)
        wide.append(_transfer_rms(explorer.estimate_homography(sc.x1, sc.x2, rng=seed).H, sc))
        tight.append(_transfer_rms(explorer.estimate_homography(sc.x1, sc.x2, rng=seed, lo_threshold=3.0).H, sc))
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
