"""Every estimator against synthetic ground truth with known cameras."""

import numpy as np
import pytest

import explorer
from explorer.geometry.fundamental.seven_point import seven_point_solutions
from explorer.synthetic import random_scene, zhang_like_scene
from tests.conftest import f_error, true_line_rms

METHODS = explorer.FUNDAMENTAL_METHODS
NOISE, N = 0.5, 200
# With pixel noise sigma on each coordinate, an estimator that is efficient for the
# point-to-line criterion leaves an RMS error of its epipolar lines at the (noise-free)
# data points of about sigma * sqrt(2 * 7 / N) (7 parameters, residuals of variance
# 2 sigma^2); the bounds allow 2.5 times that for the statistically sound methods.
EFFICIENT = NOISE * np.sqrt(14 / N)
BOUNDS = {m: 2.5 * EFFICIENT for m in METHODS}
BOUNDS.update(seven_point=12 * EFFICIENT, linear=6 * EFFICIENT, eigen=30 * EFFICIENT)


@pytest.mark.parametrize("method", METHODS)
def test_exact_data_recovers_F(method, exact_scene):
    r = explorer.estimate_fundamental(exact_scene.x1, exact_scene.x2, method, rng=0)
    assert r, r
    assert f_error(r.F, exact_scene.F) < 1e-7
    assert r.rms < 1e-6
    assert np.linalg.matrix_rank(r.F, tol=1e-10) == 2
    assert np.isclose(np.linalg.norm(r.F), 1.0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_data_within_noise_bound(method, seed):
    s = random_scene(N, rng=np.random.default_rng(seed), noise=NOISE)
    r = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    assert r, r
    assert true_line_rms(r.F, s) < BOUNDS[method]
    assert r.F.shape == (3, 3) and r.residuals.shape == (N,) and r.inliers.shape == (N,)
    assert np.all(np.isfinite(r.residuals))


def test_seven_point_truth_among_solutions(rng):
    for _ in range(20):
        s = random_scene(7, rng=rng, noise=0.0)
        sols = seven_point_solutions(s.x1, s.x2)
        assert len(sols) in (1, 2, 3)
        assert min(f_error(F, s.F) for F in sols) < 1e-6
        r = explorer.estimate_fundamental(s.x1, s.x2, "seven_point")
        assert len(r.solutions) == len(sols)
        for F in r.solutions:
            assert abs(np.linalg.det(F)) < 1e-9
            assert np.max(np.abs(explorer.sampson_residuals(F, s.x1, s.x2))) < 1e-6


def test_seven_point_three_solutions_occur(rng):
    counts = []
    for _ in range(60):
        s = random_scene(7, rng=rng)
        counts.append(len(seven_point_solutions(s.x1, s.x2)))
    assert 1 in counts and 3 in counts


def _similarity(scale, angle, shift):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[scale * c, -scale * s, shift[0]], [scale * s, scale * c, shift[1]], [0, 0, 1]])


@pytest.mark.parametrize("method", ["normalized", "analytic_rank2", "iterative_linear", "nonlinear", "gradient"])
def test_normalized_methods_invariant_to_similarity(method, scene):
    # analytic_rank2 fixes chosen coefficients of F, so it is invariant to the scaling and
    # translation that Hartley's normalization removes, not to rotations of the frame
    # the distance criteria (15), (21) weigh the two images' pixels alike: invariant when
    # both images get the same scale (any rotations and translations)
    a1, a2 = (0.0, 0.0) if method == "analytic_rank2" else (0.3, -1.1)
    s2 = 0.7 if method in ("normalized", "analytic_rank2") else 2.5
    S1, S2 = _similarity(2.5, a1, (40, -7)), _similarity(s2, a2, (-300, 120))
    y1 = scene.x1 @ S1[:2, :2].T + S1[:2, 2]
    y2 = scene.x2 @ S2[:2, :2].T + S2[:2, 2]
    F = explorer.estimate_fundamental(scene.x1, scene.x2, method).F
    G = explorer.estimate_fundamental(y1, y2, method).F
    expected = np.linalg.inv(S2).T @ F @ np.linalg.inv(S1)
    assert f_error(G, expected) < (1e-9 if method in ("normalized", "analytic_rank2") else 1e-6)


@pytest.mark.parametrize("method", ["lmeds", "ransac", "msac", "lo_ransac"])
def test_robust_methods_with_40_percent_outliers(method):
    s = random_scene(300, rng=np.random.default_rng(7), noise=0.5, outlier_fraction=0.4)
    r = explorer.estimate_fundamental(s.x1, s.x2, method, rng=3)
    assert r, r
    assert true_line_rms(r.F, s) < 2.5 * 0.5 * np.sqrt(14 / 180)
    # outliers are random pixels: a few fall near their epipolar line by chance
    assert np.count_nonzero(r.inliers & s.outliers) <= 0.05 * s.outliers.sum()
    assert np.count_nonzero(r.inliers & ~s.outliers) >= 0.9 * (~s.outliers).sum()


def test_lmeds_default_163_subsamples_and_bucketing(scene):
    r = explorer.estimate_fundamental(scene.x1, scene.x2, "lmeds", rng=0)
    assert r.iterations == 163
    r2 = explorer.estimate_fundamental(scene.x1, scene.x2, "lmeds", rng=0, n_samples=20, bucketing=False)
    assert r2.iterations == 20


def test_m_estimator_downweights_bad_locations():
    s = random_scene(200, rng=np.random.default_rng(4), noise=0.5, n_bad_location=10, bad_location_error=8.0)
    plain = explorer.estimate_fundamental(s.x1, s.x2, "gradient")
    for loss in ("tukey", "huber", "cauchy", "triweight"):
        robust = explorer.estimate_fundamental(s.x1, s.x2, "m_estimator", loss=loss)
        assert true_line_rms(robust.F, s) < true_line_rms(plain.F, s)
    tukey = explorer.estimate_fundamental(s.x1, s.x2, "m_estimator")
    assert np.count_nonzero(~tukey.inliers & s.bad_location) >= 8


def test_results_are_deterministic_for_a_seed(scene):
    a = explorer.estimate_fundamental(scene.x1, scene.x2, "lmeds", rng=5)
    b = explorer.estimate_fundamental(scene.x1, scene.x2, "lmeds", rng=5)
    assert np.array_equal(a.F, b.F) and np.array_equal(a.inliers, b.inliers)


def test_zhang_like_scene_is_built_like_the_paper():
    s = zhang_like_scene(rng=np.random.default_rng(0))
    e1, e2 = explorer.epipoles(s.F)
    assert len(s.x1) == 241
    for e in (e1, e2):
        p = e[:2] / e[2]
        assert np.all(np.abs(p - 256) > 1000)  # far outside the 512 x 512 image
    rms_true = explorer.epipolar_rms(s.F, s.x1, s.x2)
    assert 0.8 < rms_true < 1.3  # the Calib. row's RMS is 0.99 px
