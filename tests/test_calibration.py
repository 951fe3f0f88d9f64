"""Faugeras & Lustman (1988) section 11: extrinsic calibration from a planar grid."""

import numpy as np
import pytest

import explorer
from explorer.failure import EstimationFailure
from explorer.planar.calibration import calibrate_from_grid
from explorer.planar.decomposition import rotation_angle_deg
from explorer.synthetic.planar import grid_corners, grid_world
from explorer.synthetic.scenes import rotation

ROWS, COLS, SQUARE = 7, 9, 0.03


@pytest.fixture(scope="module")
def grid():
    world = grid_world(rows=ROWS, cols=COLS, square=SQUARE, n_cameras=3)
    ij, X, pixels = grid_corners(world, ROWS, COLS, SQUARE)
    return world, ij[:, ::-1] * SQUARE, X, pixels  # grid points (j, i) * square: first coordinate along u


def _errors(cal, cam):
    return rotation_angle_deg(cal.R.T @ cam.R), float(np.linalg.norm(cal.t - cam.t))


def _wrong(cal, cam):
    """The rotation error of the other Proposition-4 candidate."""
    others = [c for c in cal.pruning.after_proposition4 if c is not cal.choice.chosen[0]]
    return min(rotation_angle_deg(c.R.T @ cam.R) for c in others)


@pytest.mark.parametrize("third", [False, True])
def test_exact_grid(grid, third):
    world, g, X, (p1, p2, p3) = grid
    c1, c2, c3 = world.cameras
    kw = {"corners3": p3, "K3": c3.K} if third else {}
    cal = calibrate_from_grid(p1, p2, g, c1.K, c2.K, square=SQUARE, **kw)
    assert cal and cal.method == ("third view" if third else "right angles")
    rot, trans = _errors(cal, c2)
    assert rot < 1e-6 and trans < 1e-10
    n, d = world.plane(1)  # n . X = d with d > 0 in the world; ours points towards camera 1
    assert np.allclose(cal.n, -n, atol=1e-10) and np.isclose(cal.d, -d, rtol=1e-10)
    assert np.allclose(cal.points, X, atol=1e-10) and cal.grid_rms < 1e-10 and cal.residuals.max() < 1e-8
    assert not cal.choice.ambiguous and _wrong(cal, c2) > 5.0  # the other solution is far off
    assert "Proposition 5 agrees" in cal.reason
    verdicts = cal.pruning.verdicts
    assert len(verdicts) == 8 and all(v.kept or v.reason.startswith("Proposition") for v in verdicts)
    if third:
        assert rotation_angle_deg(cal.R3.T @ c3.R) < 1e-6 and np.linalg.norm(cal.t3 - c3.t) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("third", [False, True])
def test_noisy_grid(grid, third):
    """Pixel noise sigma = 0.5 px on 80 corners (f = 700 px, the grid spans about 330 x 250 px,
    |t| = 0.257 m). Measured over 50 draws (seed 0): rotation error mean 0.42-0.48 deg, max
    0.79-1.17 deg; translation error mean 5 mm, max 9-13 mm; OpenCV's decomposition of the
    same DLT H gives the same rotation errors (mean 0.44 deg): the error is the homography's.
    The errors scale with sigma (mean 0.83-0.87 deg and 9-10 mm at 1 px). Bounds: about 2x
    the measured maxima, i.e. 4 deg and 50 mm per pixel of sigma."""
    world, g, _, pixels = grid
    c1, c2, c3 = world.cameras
    sigma = 0.5
    rng = np.random.default_rng(2024)
    for _ in range(8):
        p1, p2, p3 = (p + rng.normal(0.0, sigma, p.shape) for p in pixels)
        kw = {"corners3": p3, "K3": c3.K} if third else {}
        cal = calibrate_from_grid(p1, p2, g, c1.K, c2.K, square=SQUARE, **kw)
        rot, trans = _errors(cal, c2)
        assert rot < 4.0 * sigma and trans < 0.05 * sigma
        assert not cal.choice.ambiguous and _wrong(cal, c2) > 5.0  # the criterion picked the right one
        assert cal.grid_rms < 0.003 * sigma and np.sqrt(np.mean(cal.residuals**2)) < 3 * sigma
        if third:
            assert rotation_angle_deg(cal.R3.T @ c3.R) < 4.0 * sigma and np.linalg.norm(cal.t3 - c3.t) < 0.05 * sigma


def test_square_defaults_to_the_grid_spacing(grid):
    world, g, _, (p1, p2, _) = grid
    cal = calibrate_from_grid(p1, p2, g, world.cameras[0].K, world.cameras[1].K)
    assert np.linalg.norm(cal.t - world.cameras[1].t) < 1e-10


def test_bundled_synthetic_grid_pair():
    pair = explorer.load_pair("synthetic_grid")
    spec = pair.manifest["grid"]
    table = np.loadtxt(pair.folder / spec["corners_file"])
    ij, p1, p2, p3 = table[:, :2], table[:, 5:7], table[:, 7:9], table[:, 9:11]
    assert np.allclose(p1, pair.x1) and np.allclose(p2, pair.x2)
    g = ij[:, ::-1] * spec["square"]
    R, t = np.array(pair.reference["R"]), np.array(pair.reference["t"])
    third = pair.manifest["third_view"]
    K3, R3, t3 = (np.array(third[k]) for k in ("K", "R", "t"))
    for kw in ({}, {"corners3": p3, "K3": K3}):
        cal = calibrate_from_grid(pair.x1, pair.x2, g, pair.K1, pair.K2, square=spec["square"], **kw)
        # the corners are stored with 6 decimals (5e-7 px): errors at that level
        assert rotation_angle_deg(cal.R.T @ R) < 1e-3 and np.linalg.norm(cal.t - t) < 1e-5
        if kw:
            assert rotation_angle_deg(cal.R3.T @ R3) < 1e-3 and np.linalg.norm(cal.t3 - t3) < 1e-5
        plane = pair.reference["planes"][0]
        assert np.allclose(cal.n, -np.array(plane["n"]), atol=1e-5) and np.isclose(cal.d, -plane["d"], rtol=1e-5)


def test_degenerate_and_bad_input(grid):
    world, g, _, (p1, p2, p3) = grid
    K = world.cameras[0].K
    row = g[:, 1] == 0  # one grid line: collinear corners
    failed = calibrate_from_grid(p1[row], p2[row], g[row], K, K, square=SQUARE)
    assert isinstance(failed, EstimationFailure) and not failed and failed.reason
    same = calibrate_from_grid(p1, p1, g, K, K, square=SQUARE)  # identical views: no motion
    assert not same and "rotation" in same.reason
    with pytest.raises(ValueError, match="grid_points"):
        calibrate_from_grid(p1, p2, g[:-1], K, K)
    with pytest.raises(ValueError, match="corners3"):
        calibrate_from_grid(p1, p2, g, K, K, corners3=p3)
    with pytest.raises(ValueError, match="corners3"):
        calibrate_from_grid(p1, p2, g, K, K, corners3=p3[:-1], K3=K)
    with pytest.raises(ValueError, match="square"):
        calibrate_from_grid(p1, p2, g, K, K, square=-1.0)
    with pytest.raises(ValueError, match="x2"):
        calibrate_from_grid(p1, p2[:-1], g, K, K)


def test_translation_along_the_grid_normal_is_unique_after_pruning(grid):
    """Camera 2 moves along the grid's normal: a double singular value (Proposition 6),
    Proposition 4 already leaves one candidate and no criterion is needed."""
    world, g, X, (p1, _, _) = grid
    K = world.cameras[0].K
    n, _ = world.plane(1)
    R2 = rotation([0.2, 1.0, 0.0], np.radians(5.0))
    t2 = -R2 @ (0.15 * n)  # centre 0.15 towards the grid
    Xc = X @ R2.T + t2
    p2 = (Xc @ K.T)[:, :2] / Xc[:, 2:3]
    cal = calibrate_from_grid(p1, p2, g, K, K, square=SQUARE)
    assert cal.pruning.decomposition.case == "double" and cal.method == "unique after pruning"
    assert cal.choice is None and rotation_angle_deg(cal.R.T @ R2) < 1e-6 and np.linalg.norm(cal.t - t2) < 1e-10
