"""Bounded work and memory: caps on the options that ask for work, memory linear in the
number of matches (measured with tracemalloc, never with a clock)."""

import tracemalloc

import numpy as np
import pytest

import explorer
from explorer import _validate as v
from explorer.geometry.fundamental import compare, uncertainty
from explorer.robust import sampling
from explorer.synthetic import random_scene


@pytest.fixture
def pts(rng):
    s = random_scene(60, rng=rng, noise=0.3)
    return s.x1, s.x2


def _peak_bytes(call):
    tracemalloc.start()
    try:
        out = call()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


LINEAR_BOUND = 1200 * 200_000 + 64 * 2**20  # bytes for 200,000 matches


@pytest.fixture(scope="module")
def many():
    """200,000 matches of a random scene (7-point solutions used to ask for 298 GiB here)."""
    s = random_scene(200_000, rng=np.random.default_rng(3), noise=0.5)
    return s.x1, s.x2


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, options",
    [("seven_point", {}), ("normalized", {}), ("lmeds", {"n_samples": 200}), ("ransac", {"max_iter": 200})],
)
def test_memory_is_linear_in_the_number_of_matches(many, method, options):
    r, peak = _peak_bytes(lambda: explorer.estimate_fundamental(*many, method, rng=0, **options))
    assert r and r.inliers.size == 200_000
    # linear: the inputs are 32 bytes a match, a refinement by Levenberg-Marquardt about 800
    assert peak < LINEAR_BOUND, f"{peak / 2**20:.0f} MiB"


@pytest.mark.slow
def test_homographies_of_many_matches_in_bounded_memory(many):
    r, peak = _peak_bytes(lambda: explorer.estimate_homography(*many, method="ransac", rng=0, max_iter=100))
    assert r and r.inliers_points.size == 200_000
    assert peak < LINEAR_BOUND, f"{peak / 2**20:.0f} MiB"


def test_chunked_subsets_are_the_same_draws(monkeypatch):
    """The keys of weighted_subsets are drawn in chunks: the very same subsets as in one draw."""
    w = np.arange(1.0, 301.0)
    whole = sampling.weighted_subsets(np.random.default_rng(5), w, 7, 50)
    monkeypatch.setattr(sampling, "MAX_KEYS", 1000)  # three subsets a chunk
    assert np.array_equal(sampling.weighted_subsets(np.random.default_rng(5), w, 7, 50), whole)


@pytest.mark.parametrize("fraction", [0.9, 0.999999])
def test_lmeds_refuses_an_outlier_fraction_asking_for_millions_of_samples(pts, fraction):
    with pytest.raises(ValueError, match=r"outlier_fraction=.*more than the cap of 100,000"):
        explorer.estimate_fundamental(*pts, "lmeds", outlier_fraction=fraction)
    assert sampling.trials_needed(0.9, 0.99, 7) > v.MAX_SAMPLES  # 46 million
    r = explorer.estimate_fundamental(*pts, "lmeds", outlier_fraction=fraction, n_samples=50, rng=0)
    assert r.iterations == 50  # given n_samples, the fraction is not used


@pytest.mark.parametrize(
    "method, option, value",
    [
        ("lmeds", "n_samples", v.MAX_SAMPLES + 1),
        ("ransac", "max_iter", v.MAX_SAMPLES + 1),
        ("msac", "max_iter", 10**12),
        ("opencv_ransac", "max_iter", v.MAX_SAMPLES + 1),
        ("kornia_ransac", "max_iter", v.MAX_SAMPLES // 2048 + 1),
        ("nonlinear", "max_iter", v.MAX_ITERATIONS + 1),
        ("iterative_linear", "max_iter", v.MAX_ITERATIONS + 1),
        ("m_estimator", "max_iter", 10**9),
    ],
)
def test_fundamental_work_is_capped(pts, method, option, value):
    with pytest.raises(ValueError, match=rf"{option} must be at most"):
        explorer.estimate_fundamental(*pts, method, **{option: value})


@pytest.mark.parametrize("method, option", [("ransac", "max_iter"), ("lmeds", "n_samples")])
def test_homography_work_is_capped(pts, method, option):
    with pytest.raises(ValueError, match=rf"{option} must be at most 100,000"):
        explorer.estimate_homography(*pts, method=method, **{option: v.MAX_SAMPLES + 1})


def test_other_loops_are_capped(pts):
    s = random_scene(20, rng=np.random.default_rng(1), noise=0.3)
    P1, P2 = s.K1 @ np.eye(3, 4), s.K2 @ np.c_[s.R, s.t]
    with pytest.raises(ValueError, match="max_iter must be at most"):
        explorer.triangulate(P1, P2, s.x1, s.x2, "nonlinear", max_iter=v.MAX_ITERATIONS + 1)
    with pytest.raises(ValueError, match="n_trials must be at most"):
        explorer.covariance_monte_carlo(s.F, s.x1, s.x2, lambda a, b: s.F, n_trials=uncertainty.MAX_TRIALS + 1)
    with pytest.raises(ValueError, match="n_samples must be at most"):
        explorer.fundamental_distance(s.F, s.F, (640, 480), compare.MAX_DISTANCE_SAMPLES + 1)


@pytest.mark.slow
def test_laveau_distance_draws_in_bounded_chunks(monkeypatch):
    """Many samples are drawn in chunks: memory 16 bytes a sample, not the whole draw at once."""
    s = random_scene(20, rng=np.random.default_rng(2), noise=0.3)
    d, peak = _peak_bytes(lambda: explorer.fundamental_distance(s.F, s.F, (640, 480), 1_000_000, rng=0))
    assert d < 1e-6
    assert peak < 2 * 16 * 1_000_000 + 80 * compare.DRAW_CHUNK * 8, f"{peak / 2**20:.0f} MiB"
