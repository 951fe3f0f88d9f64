"""The default robust estimators (issue 11): USAC-class F and H, their thresholds,
degeneracy handling, duplicates and model selection, against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest

import explorer
from explorer.geometry.epipolar import rms, sampson_residuals, symmetric_residuals
from explorer.geometry.fundamental.design import design_matrix
from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel
from explorer.geometry.model_selection import gric, select_model
from explorer.robust.sampling import distinct_subsets, trials_needed
from explorer.robust.scores import MagsacScore, MsacScore, make_score
from explorer.synthetic.scenes import intrinsics, make_scene, project, random_scene, rotation


def _gt_error(F, scene, rng, m=30):
    """RMS epipolar distance of noise-free correspondences of the scene under F (px)."""
    g = make_scene(scene.K1, scene.K2, scene.R, scene.t, m, rng=rng, image_size=scene.image_size, depth=(3.0, 8.0))
    return rms(symmetric_residuals(F, g.x1_true, g.x2_true))


def _plane_scene(rng, n=300, share_plane=0.8, outliers=0.3, noise=0.5):
    """A general scene whose inliers lie 80 % on one plane; (x1, x2, labels, scene):
    labels 1 plane, 2 off the plane, 0 outlier."""
    sc = random_scene(n, rng=rng)
    n_in = int((1 - outliers) * n)
    n_plane = int(share_plane * n_in)
    nrm = np.array([0.1, -0.2, -1.0]) / np.linalg.norm([0.1, -0.2, -1.0])
    pix = rng.uniform([0, 0], [639, 479], (20 * n, 2))
    rays = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(sc.K1).T
    X = rays * (-5.0 / (rays @ nrm))[:, None]
    y = project(sc.K2, X @ sc.R.T + sc.t)
    ok = np.all((y >= 0) & (y <= [639, 479]), axis=1) & ((X @ sc.R.T + sc.t)[:, 2] > 0.1)
    X = X[ok][:n_plane]
    off = make_scene(sc.K1, sc.K2, sc.R, sc.t, n_in - n_plane, rng=rng, image_size=(640, 480), depth=(3.0, 8.0))
    X = np.r_[X, off.X]
    x1 = project(sc.K1, X) + rng.normal(0, noise, (len(X), 2))
    x2 = project(sc.K2, X @ sc.R.T + sc.t) + rng.normal(0, noise, (len(X), 2))
    o = rng.uniform([0, 0], [639, 479], (2, n - n_in, 2))
    labels = np.r_[np.ones(n_plane), 2 * np.ones(n_in - n_plane), np.zeros(n - n_in)].astype(int)
    return np.r_[x1, o[0]], np.r_[x2, o[1]], labels, sc


# ------------------------------------------------------------------- the pieces
def test_distinct_subsets_draw_distinct_indices_uniformly():
    rng = np.random.default_rng(0)
    s = distinct_subsets(rng, 9, 7, 4000)
    assert s.shape == (4000, 7)
    assert all(len(set(r)) == 7 for r in s)
    counts = np.bincount(s.ravel(), minlength=9) / s.size
    assert np.allclose(counts, 1 / 9, atol=0.01)


def test_trials_needed_is_eq_30():
    assert trials_needed(0.4, 0.99, 7) == 163  # the review's 163 for 40 % outliers
    assert trials_needed(0.0, 0.999, 7) == 1
    assert trials_needed(1.0, 0.999, 7) == 2**31 - 1


@pytest.mark.parametrize("cls", [MsacScore, MagsacScore])
def test_scores_are_zero_at_zero_one_beyond_the_threshold_and_monotone(cls):
    s = cls(2.0)
    r2 = np.linspace(0, 8, 500)
    loss = s.loss(r2)
    assert loss[0] == 0 and np.all(np.diff(loss) >= 0) and np.all(loss[r2 >= 4.0 + 1e-9] == 1.0)
    assert s.loss(np.array([np.nan, np.inf]))[0] == 1.0 and s.loss(np.array([np.inf]))[0] == 1.0
    w = s.weights(r2)
    assert w[0] == 1.0 and np.all(w[r2 > 4.0] == 0) and np.all(np.diff(w) <= 1e-7)


def test_magsac_weights_are_the_derivative_of_its_loss():
    """rho'(r) / r is proportional to w(r): the IRLS weights minimise the loss."""
    s = MagsacScore(3.0)
    r = np.linspace(0.3, 2.7, 40)
    h = 0.05  # well above the tables' step (threshold^2 / 4096)
    d = (s.loss((r + h) ** 2) - s.loss((r - h) ** 2)) / (2 * h) / r
    ratio = d / s.weights(r**2)
    assert np.allclose(ratio, ratio.mean(), rtol=0.05)


def test_make_score_is_cached_and_checks_its_name():
    assert make_score("magsac", 2.0) is make_score("magsac", 2.0)
    with pytest.raises(ValueError, match="score"):
        make_score("lmeds", 2.0)


def _exact_pair(rng, n=60):
    sc = random_scene(n, rng=rng)
    return sc.x1, sc.x2, sc


def test_oriented_constraint_accepts_true_samples_and_rejects_a_flipped_one():
    rng = np.random.default_rng(1)
    x1, x2, sc = _exact_pair(rng)
    k = UsacFundamentalKernel(x1, x2, 1.0)
    idx = distinct_subsets(rng, len(x1), 7, 50)
    F, valid = k.fit_minimal(idx)
    ok = k.check_sample(F, idx)
    true = np.array(
        [
            [min(np.linalg.norm(k.to_pixels(f) - sc.F), np.linalg.norm(k.to_pixels(f) + sc.F)) < 1e-6 for f in row]
            for row in F
        ]
    )
    assert np.all(ok[valid & true])  # every true solution is oriented right
    # a match whose point in image 2 is mirrored through the epipole breaks the orientation
    e2 = np.linalg.svd(sc.F)[0][:, 2]
    e2 = e2[:2] / e2[2]
    bad = x2.copy()
    bad[idx[0, 0]] = 2 * e2 - x2[idx[0, 0]]
    k2 = UsacFundamentalKernel(x1, bad, 1.0)
    F2 = np.tile(k2.from_pixels(sc.F), (1, 1, 1, 1))
    assert not k2.check_sample(F2, idx[:1])[0, 0]


def test_degensac_sees_five_coplanar_points_and_plane_and_parallax_recovers_F():
    rng = np.random.default_rng(2)
    x1, x2, labels, sc = _plane_scene(rng, noise=0.0, outliers=0.0)
    k = UsacFundamentalKernel(x1, x2, 1.0)
    plane, off = np.flatnonzero(labels == 1), np.flatnonzero(labels == 2)
    sample = np.r_[plane[:5], off[:2]]
    Fn = k.from_pixels(sc.F)
    H = k.sample_homography(Fn, sample)
    assert H is not None
    assert np.all(np.sqrt(k.transfer_sq(H))[plane] < 1e-6)  # the plane's own homography
    cands = k.plane_and_parallax(H, rng)
    err = [min(np.linalg.norm(k.to_pixels(f) - sc.F), np.linalg.norm(k.to_pixels(f) + sc.F)) for f in cands]
    assert min(err) < 1e-6
    # a sample with at most four points on the plane is not degenerate
    assert k.sample_homography(Fn, np.r_[plane[:3], off[:4]]) is None


def test_gric_formula():
    r2 = np.array([0.0, 1.0, 100.0])
    # F: d = 3, k = 7, rho capped at 2 (r - d) = 2
    assert gric(r2, 1.0, "F") == pytest.approx(0 + 1 + 2 + np.log(4) * 3 * 3 + np.log(12) * 7)
    assert gric(r2, 1.0, "H") == pytest.approx(0 + 1 + 4 + np.log(4) * 2 * 3 + np.log(12) * 8)


# --------------------------------------------------------------- the estimator
def test_usac_is_the_default_and_is_seeded():
    rng = np.random.default_rng(3)
    sc = random_scene(200, rng=rng, noise=0.5, outlier_fraction=0.4)
    r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=7)
    assert r.method == "usac"
    r2 = explorer.estimate_fundamental(sc.x1, sc.x2, "usac", rng=7)
    assert np.array_equal(r.F, r2.F) and np.array_equal(r.inliers, r2.inliers)


@pytest.mark.slow
@pytest.mark.parametrize("outliers", [0.3, 0.5, 0.7])
def test_usac_recovers_F_within_the_noise(outliers):
    noise = 0.5
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        sc = random_scene(300, rng=rng, noise=noise, outlier_fraction=outliers)
        r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=seed)
        assert r, r.reason
        # 210 to 90 inliers with 0.5 px noise: the error of F on noise-free points stays
        # well under the noise (a generous 2 sigma bound), and the mask finds the inliers
        assert _gt_error(r.F, sc, rng) < 2 * noise
        truth = ~sc.outliers
        assert (r.inliers & truth).sum() >= 0.85 * truth.sum()
        assert (r.inliers & ~truth).sum() <= 0.05 * (~truth).sum() + 3


def test_dominant_plane_gives_the_right_F_and_is_flagged():
    for seed in range(3):
        rng = np.random.default_rng(200 + seed)
        x1, x2, labels, sc = _plane_scene(rng, noise=0.5)
        r = explorer.estimate_fundamental(x1, x2, rng=seed)
        assert r, r.reason
        assert _gt_error(r.F, sc, rng) < 1.0
        assert r.inliers[labels == 2].mean() > 0.8  # the few matches off the plane are kept
        ms = r.model_selection
        assert ms.verdict == "F" and ms.share > 0.6 and ms.plane[labels == 1].mean() > 0.8
        assert any("homography" in w for w in r.warnings)


def test_plain_msac_without_degeneracy_handling_is_fooled_more_often():
    """The degeneracy handling is what makes the dominant plane work (an ablation)."""
    errs = {True: [], False: []}
    for seed in range(6):
        rng = np.random.default_rng(300 + seed)
        x1, x2, _labels, sc = _plane_scene(rng, noise=0.5)
        for flag in (True, False):
            r = explorer.estimate_fundamental(x1, x2, rng=seed, degeneracy=flag, degeneracy_check=False)
            errs[flag].append(_gt_error(r.F, sc, rng) if r else np.inf)
    assert np.median(errs[True]) < 1.0
    assert np.mean(np.array(errs[True]) > 5) <= np.mean(np.array(errs[False]) > 5)


def test_duplicates_are_reported_and_counted_once():
    rng = np.random.default_rng(4)
    sc = random_scene(200, rng=rng, noise=0.5, outlier_fraction=0.3)
    k = rng.choice(200, 60, replace=False)
    x1, x2 = np.r_[sc.x1, sc.x1[k]], np.r_[sc.x2, sc.x2[k]]
    r = explorer.estimate_fundamental(x1, x2, rng=0)
    assert r.info["duplicates"] == 60 and r.info["unique_matches"] == 200
    assert any("duplicate" in w for w in r.warnings)
    assert len(r.inliers) == 260 and np.array_equal(r.inliers[200:], r.inliers[k])


def test_the_three_thresholds_are_honoured():
    rng = np.random.default_rng(5)
    sc = random_scene(300, rng=rng, noise=0.7, outlier_fraction=0.3)
    r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=0, threshold=2.0, lo_threshold=3.0, mask_threshold=1.0)
    assert r.info["thresholds"] == {"score": 2.0, "refine": 3.0, "mask": 1.0}
    d = np.abs(sampson_residuals(r.F, sc.x1, sc.x2))
    assert np.array_equal(r.inliers, d <= 1.0 + 1e-9) or np.mean(r.inliers == (d <= 1.0)) > 0.995
    wide = explorer.estimate_fundamental(sc.x1, sc.x2, rng=0, threshold=2.0, mask_threshold=4.0)
    assert wide.inliers.sum() > r.inliers.sum()


def test_gric_picks_H_on_a_plane_and_F_on_a_general_scene():
    rng = np.random.default_rng(6)
    sc = random_scene(300, rng=rng, noise=0.5, outlier_fraction=0.2)
    r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=0)
    assert r.model_selection.verdict == "F"
    K = intrinsics(600, (640, 480))
    R, t = rotation([0, 1, 0], 0.1), np.array([1.0, 0, 0.1])
    X = np.c_[rng.uniform(-2, 2, (300, 2)), np.full(300, 5.0)]
    x1 = project(K, X) + rng.normal(0, 0.5, (300, 2))
    x2 = project(K, X @ R.T + t) + rng.normal(0, 0.5, (300, 2))
    ms = select_model(x1, x2, sc.F, np.ones(300, bool), rng)  # any F: the plane decides
    assert ms.verdict == "H" and ms.plane.mean() > 0.9
    r = explorer.estimate_fundamental(x1, x2, rng=0)
    assert not r and ("plan" in r.reason or "homography" in r.reason)


def test_a_pure_rotation_is_a_failure_with_the_reason():
    rng = np.random.default_rng(7)
    K = intrinsics(600, (640, 480))
    sc = make_scene(K, K, rotation([0.2, 1, 0], 0.15), np.zeros(3), 300, rng=rng, image_size=(640, 480), noise=0.5)
    r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=0)
    assert not r and ("rotat" in r.reason or "plan" in r.reason)


def test_usac_options_are_validated():
    rng = np.random.default_rng(8)
    sc = random_scene(50, rng=rng, noise=0.5)
    for bad in (
        {"threshold": -1},
        {"lo_threshold": 0},
        {"score": "lmeds"},
        {"confidence": 1.5},
        {"max_iter": 0},
        {"mask_threshold": float("nan")},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            explorer.estimate_fundamental(sc.x1, sc.x2, "usac", rng=0, **bad)


def test_design_matrix_rows_are_the_epipolar_constraint():
    """The kernel's algebra: U f = x2^T F x1 (guards the row layout the fast solvers use)."""
    rng = np.random.default_rng(9)
    x1, x2, sc = _exact_pair(rng, 20)
    U = design_matrix(x1, x2)
    assert np.allclose(U @ sc.F.ravel(), 0, atol=1e-9 * np.abs(U).max())


# ---------------------------------------------------------------------------- H
def _plane_pair(rng, n=300, eps=0.4, noise=0.7):
    K = intrinsics(600.0, (640, 480))
    R, t = rotation(rng.normal(size=3), 0.2), rng.normal(size=3)
    X = np.c_[rng.uniform(-2, 2, (n, 2)), np.full(n, 5.0)] @ rotation(rng.normal(size=3), 0.3).T + [0, 0, 3]
    x1t, x2t = project(K, X), project(K, X @ R.T + t)
    a, b = x1t + rng.normal(0, noise, x1t.shape), x2t + rng.normal(0, noise, x2t.shape)
    k = int(eps * n)
    b[:k] = rng.uniform(0, 640, (k, 2))
    return a, b, x1t, x2t, k


def test_homography_default_is_robust_and_refined():
    for seed in range(3):
        rng = np.random.default_rng(400 + seed)
        a, b, x1t, x2t, k = _plane_pair(rng)
        r = explorer.estimate_homography(a, b, rng=seed)
        assert r and r.method == "usac"
        y = np.c_[x1t[k:], np.ones(len(x1t) - k)] @ r.H.T
        err = np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - x2t[k:]) ** 2, axis=1)))
        assert err < 0.7  # noise 0.7 px, 180 inliers: far below the noise
        assert r.inliers_points[k:].mean() > 0.9 and r.inliers_points[:k].mean() < 0.05


def test_homography_lmeds_never_returns_a_wild_answer_silently():
    """With more outliers than LMedS tolerates it says so instead of a 1,000 px answer."""
    for seed in range(5):
        rng = np.random.default_rng(500 + seed)
        a, b, x1t, x2t, k = _plane_pair(rng, eps=0.7)
        r = explorer.estimate_homography(a, b, method="lmeds", rng=seed)
        if r:
            y = np.c_[x1t[k:], np.ones(len(x1t) - k)] @ r.H.T
            err = np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - x2t[k:]) ** 2, axis=1)))
            assert err < 5.0
        else:
            assert "outlier" in r.reason or "consensus" in r.reason


def test_distinct_subsets_when_k_is_close_to_n():
    """14 of 15 (local optimisation on few inliers): rejection alone would almost never finish."""
    s = distinct_subsets(np.random.default_rng(1), 15, 14, 50)
    assert s.shape == (50, 14) and all(len(set(r)) == 14 for r in s) and s.max() < 15


def test_few_matches_give_an_answer_or_a_reason():
    rng = np.random.default_rng(11)
    sc = random_scene(30, rng=rng, noise=0.5, outlier_fraction=0.4)
    for seed in range(5):
        r = explorer.estimate_fundamental(sc.x1, sc.x2, rng=seed)
        assert r or r.reason


def test_trials_needed_counts_draws_without_replacement():
    # 15 inliers of 29: C(15, 7) / C(29, 7) = 6435 / 1560780
    p = 6435 / 1560780
    assert trials_needed(14 / 29, 0.999, 7, 29) == int(np.ceil(np.log(0.001) / np.log1p(-p)))
    assert trials_needed(14 / 29, 0.999, 7, 29) > trials_needed(14 / 29, 0.999, 7)
    assert trials_needed(23 / 29, 0.999, 7, 29) == 2**31 - 1  # fewer inliers than a sample
