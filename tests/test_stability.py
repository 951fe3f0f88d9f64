"""Fig. 5 of Faugeras & Lustman (1988, section 8.2) and grid calibration under noise (section 11)."""

import numpy as np
import pytest

from explorer.planar.stability import (
    calibration_noise_sweep,
    fig5_predicted_peaks,
    fig5_sweep,
    find_peaks,
    pose_errors,
)
from explorer.synthetic.planar import grid_corners, grid_world
from explorer.synthetic.scenes import rotation

COARSE = np.arange(0.0, 360.0, 10.0)


@pytest.fixture(scope="module")
def coarse():
    return fig5_sweep(COARSE, noise=1e-3, draws=10, rng=0)


def test_predicted_peaks_are_where_t_is_parallel_to_R_n():
    """R = 30 deg about y and n = (0, 0, -1): R n = (-sin 30, 0, -cos 30), at phi = 240 deg,
    and -R n at 60 deg (docs/benchmarks/fig5_stability.md)."""
    assert np.allclose(fig5_predicted_peaks(), [60.0, 240.0])


def test_coarse_sweep_peaks_at_the_predicted_angles(coarse):
    """Measured over seeds 0-5 (10 draws, 10 deg steps): both peaks exactly at 60 and 240 deg,
    0.87-1.33 deg of error there against a median 0.05-0.06 deg elsewhere."""
    assert [p for p, _ in coarse.peaks] == [60.0, 240.0]
    assert coarse.ok and coarse.tolerance == 20.0
    assert coarse.errors.shape == (len(COARSE), 2)
    assert min(e for _, e in coarse.peaks) > 5 * coarse.far_median(45.0)


def test_sweep_is_deterministic_for_a_seed(coarse):
    again = fig5_sweep(COARSE, noise=1e-3, draws=10, rng=np.random.default_rng(0))
    assert np.array_equal(again.errors, coarse.errors) and again.peaks == coarse.peaks
    other = fig5_sweep(COARSE, noise=1e-3, draws=10, rng=1)
    assert not np.array_equal(other.errors, coarse.errors)


def test_noise_free_sweep_has_no_error():
    r = fig5_sweep(COARSE[::3], noise=0.0, draws=1, rng=0)
    assert np.all(r.errors < 1e-6)


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"phis_deg": [0.0, 10.0]}, "phis_deg"),
        ({"phis_deg": [0.0, np.nan, 20.0]}, "phis_deg"),
        ({"draws": 0}, "draws"),
        ({"noise": -1e-3}, "noise"),
    ],
)
def test_bad_sweep_settings_name_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        fig5_sweep(**{"phis_deg": COARSE, **kw})


def test_find_peaks_needs_a_wide_span():
    with pytest.raises(ValueError, match="phis"):
        find_peaks([0.0, 10.0, 20.0], [1.0, 2.0, 1.0])
    assert find_peaks([0, 90, 180, 270], [0.0, 3.0, 0.0, 2.0]) == [(90.0, 3.0), (270.0, 2.0)]


def test_pose_errors():
    R = rotation([0.0, 1.0, 0.0], np.radians(30.0))
    e = pose_errors(rotation([0.0, 1.0, 0.0], np.radians(32.0)), [0.0, 0.0, 2.0], R, [0.0, 0.0, 1.0])
    assert np.isclose(e["rotation_deg"], 2.0) and np.isclose(e["translation"], 1.0) and e["direction_deg"] < 1e-6


@pytest.fixture(scope="module")
def grid():
    world = grid_world(n_cameras=3)
    ij, _, pixels = grid_corners(world)
    return world, ij[:, ::-1] * 0.03, pixels


@pytest.mark.parametrize("views", [2, 3])
def test_calibration_errors_grow_with_noise(grid, views):
    """Measured (5 draws, seed 0, three views): 0.43 deg / 5 mm at 0.5 px, 1.06 deg / 12 mm at 1 px."""
    world, g, pixels = grid
    K = [c.K for c in world.cameras[:views]]
    c2 = world.cameras[1]
    rows = calibration_noise_sweep(pixels[:views], g, K, c2.R, c2.t, [0.0, 0.5, 2.0], draws=4, square=0.03, rng=0)
    assert [r["sigma"] for r in rows] == [0.0, 0.5, 2.0]
    assert rows[0]["rotation_deg"] < 1e-8 and rows[0]["translation"] < 1e-10
    assert rows[1]["rotation_deg"] < rows[2]["rotation_deg"] < 4.0 * 2.0
    assert all(r["failures"] == 0 for r in rows)
    assert set(rows[1]["methods"]) == {"third view" if views == 3 else "right angles"}
    again = calibration_noise_sweep(pixels[:views], g, K, c2.R, c2.t, [0.0, 0.5, 2.0], draws=4, square=0.03, rng=0)
    assert again == rows


@pytest.mark.parametrize("sigmas", [[], [-1.0], [np.inf]])
def test_calibration_sweep_rejects_bad_sigmas(grid, sigmas):
    world, g, pixels = grid
    c2 = world.cameras[1]
    with pytest.raises(ValueError, match="sigmas"):
        calibration_noise_sweep(pixels[:2], g, [c.K for c in world.cameras[:2]], c2.R, c2.t, sigmas)
