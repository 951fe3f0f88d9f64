"""The notebooks' matplotlib figures (explorer/figures.py) build from real data and save."""

import matplotlib
import numpy as np
import pytest

import explorer
from explorer import figures
from explorer.geometry.homogeneous import apply_transform
from explorer.planar.stability import fig5_sweep
from explorer.synthetic.planar import grid_corners, grid_world


def _scatters(ax):
    return {c.get_gid(): len(c.get_offsets()) for c in ax.collections if c.get_gid()}


def _saves(fig, tmp_path, name):
    path = tmp_path / f"{name}.png"
    fig.savefig(path, dpi=50)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def corridor():
    p = explorer.load_pair("synthetic_corridor")
    return p, p.load_images()


@pytest.fixture(scope="module")
def growth(corridor):
    p, _ = corridor
    return explorer.grow_planes(p.x1, p.x2, sigma=0.3, rng=0, min_support=15, max_planes=2, hypotheses=5, record=True)


def test_pair_figure_draws_every_match_and_line(corridor, tmp_path):
    p, (im1, im2) = corridor
    lines2 = explorer.epipolar_lines(p.reference["F"], p.x1[:25])
    fig = figures.pair_figure(im1, im2, p.x1, p.x2, p.labels, lines=(None, lines2))
    assert len(fig.axes) == 2
    for ax in fig.axes:
        (sc,) = [c for c in ax.collections if isinstance(c, matplotlib.collections.PathCollection)]
        assert len(sc.get_offsets()) == len(p.x1) == 600
        assert len(ax.images) == 1
    colours = fig.axes[0].collections[0].get_facecolors()
    assert len({tuple(c) for c in colours}) == len(np.unique(p.labels))  # one colour per plane
    (lc,) = [c for c in fig.axes[1].collections if isinstance(c, matplotlib.collections.LineCollection)]
    assert len(lc.get_segments()) == 25
    _saves(fig, tmp_path, "pair")


def test_pair_figure_rejects_mismatched_labels(corridor):
    p, (im1, im2) = corridor
    with pytest.raises(ValueError, match="labels"):
        figures.pair_figure(im1, im2, p.x1, p.x2, p.labels[:-1])
    with pytest.raises(ValueError, match="x2"):
        figures.pair_figure(im1, im2, p.x1, p.x2[:-1])


@pytest.mark.slow
def test_growth_step_figure_mid_hypothesis(corridor, growth, tmp_path):
    p, (im1, im2) = corridor
    k = next(i for i, e in enumerate(growth.events) if e.kind == "pass" and len(e.data.get("rejected", ())))
    k += 1
    state = growth.replay(k)
    rejected = len(growth.events[k - 1].data["rejected"])
    fig = figures.growth_step_figure(growth, k, im1, im2, p.x1, p.x2, sigma=0.3)
    s1, s2 = _scatters(fig.axes[0]), _scatters(fig.axes[1])
    assert s1["planes"] == s2["planes"] == 600
    assert s1["seed"] == 4 and s1["support"] == len(state["support"]) > 0 and s1["rejected"] == rejected
    assert s2["predicted"] == s2["gates"] == 4 + rejected  # the seed and the rejected
    _saves(fig, tmp_path, "growth_mid")


def test_growth_step_figure_at_the_end(corridor, growth, tmp_path):
    p, (im1, im2) = corridor
    fig = figures.growth_step_figure(growth, len(growth.events), im1, im2, p.x1, p.x2)
    s = _scatters(fig.axes[0])
    assert set(s) == {"planes"}  # no hypothesis alive after the last plane
    colours = {tuple(c) for c in fig.axes[0].collections[0].get_facecolors()}
    assert len(colours) == len(np.unique(growth.labels))  # each plane in its colour, the rest grey
    _saves(fig, tmp_path, "growth_end")
    with pytest.raises(ValueError, match="k"):
        figures.growth_step_figure(growth, len(growth.events) + 1, im1, im2, p.x1, p.x2)
    with pytest.raises(ValueError, match="x1"):
        figures.growth_step_figure(growth, 0, im1, im2, p.x1[:-1], p.x2)


def test_gate_ellipses_of_the_identity():
    """x2 = x1: C = 2 sigma^2 I, so the gate r^T C^-1 r < g is a circle of radius sigma sqrt(2 g)."""
    c, w, h, _ = figures.gate_ellipses(np.eye(3), np.array([[1.0, 2.0], [3.0, 4.0]]), 0.5, 9.21)
    assert np.allclose(c, [[1, 2], [3, 4]]) and np.allclose(w, 2 * 0.5 * np.sqrt(2 * 9.21)) and np.allclose(h, w)


def test_fig5_figure(tmp_path):
    res = fig5_sweep(np.arange(0.0, 360.0, 30.0), noise=1e-3, draws=2, rng=0)
    fig = figures.fig5_figure(res)
    (ax,) = fig.axes
    assert len(ax.lines) == 2 + len(res.predicted)  # two error curves and the predicted peaks
    assert np.array_equal(ax.lines[0].get_xdata(), res.phis)
    _saves(fig, tmp_path, "fig5")


@pytest.fixture(scope="module")
def grid():
    world = grid_world(n_cameras=3)
    ij, _, pixels = grid_corners(world)
    rng = np.random.default_rng(5)
    noisy = [x + rng.normal(0.0, 0.5, x.shape) for x in pixels]
    c1, c2, c3 = world.cameras
    cal = explorer.calibrate_from_grid(noisy[0], noisy[1], ij[:, ::-1] * 0.03, c1.K, c2.K, corners3=noisy[2], K3=c3.K)
    return world, noisy, cal


@pytest.mark.slow
@pytest.mark.parametrize("views", [1, 2])
def test_calibration_figure(grid, views, tmp_path):
    world, noisy, cal = grid
    pair = explorer.load_pair("synthetic_grid")
    images = [pair.load_images()[1], explorer.load_image(pair.folder / "grid3.png")][:views]
    K = [c.K for c in world.cameras[1 : 1 + views]]
    fig = figures.calibration_figure(cal, noisy[1 : 1 + views], K, images)
    assert len(fig.axes) == views + 1
    for ax in fig.axes[:views]:
        offsets = [len(c.get_offsets()) for c in ax.collections if isinstance(c, matplotlib.collections.PathCollection)]
        assert offsets == [80, 80]  # observed and reprojected
    errors = fig.axes[-1].lines
    assert len(errors) == views and all(len(line.get_ydata()) == 80 for line in errors)
    rep = figures.reproject_grid(cal, world.cameras[1].K)
    assert np.allclose(errors[0].get_ydata(), np.linalg.norm(rep - noisy[1], axis=1))
    assert errors[0].get_ydata().max() < 5.0  # 0.5 px noise
    _saves(fig, tmp_path, f"calibration{views}")


def test_candidates_table(corridor):
    p, _ = corridor
    dec = explorer.decompose_pixel_homography(p.plane_homographies()[1], p.K1, p.K2)
    x1, x2 = p.matches(1)
    pr = explorer.prune(dec, apply_transform(np.linalg.inv(p.K1), x1), apply_transform(np.linalg.inv(p.K2), x2))
    rows = figures.candidates_table(pr)
    assert [r["index"] for r in rows] == list(range(8))
    assert sum(r["kept"] for r in rows) == len(pr.remaining)
    assert all(r["reason"].startswith("Proposition") for r in rows if not r["kept"])
    md = figures.candidates_table(pr, markdown=True).splitlines()
    assert len(md) == 2 + 8 and md[0].startswith("| # |")
    with pytest.raises(ValueError, match="pruning"):
        figures.candidates_table(dec)


def test_growth_steps(growth):
    steps = figures.growth_steps(growth, "plane")
    assert len(steps) == len(growth.planes) and all(growth.events[k - 1].kind == "plane" for k in steps)
    passes = figures.growth_steps(growth, "pass", with_rejected=True)
    assert passes and all(len(growth.events[k - 1].data["rejected"]) for k in passes)
    with pytest.raises(ValueError, match="kind"):
        figures.growth_steps(growth, "planes")


def test_calibration_sweep_table(grid):
    from explorer.planar.stability import calibration_noise_sweep

    world, _, _ = grid
    ij, _, pixels = grid_corners(world)
    c2 = world.cameras[1]
    rows = calibration_noise_sweep(
        pixels, ij[:, ::-1] * 0.03, [c.K for c in world.cameras], c2.R, c2.t, [0, 1], draws=2
    )
    md = figures.calibration_sweep_table(rows).splitlines()
    assert len(md) == 2 + 2 and "third view: 2" in md[-1]
