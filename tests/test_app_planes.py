"""The planes view and the epipolar bands without a browser: plane growing through the
JobRunner, its replay (step, back, slider, jumps, play), the overlay bytes it draws, cancel,
priors, and the uncertainty band of a point's epipolar line (analytic or Monte Carlo)."""

from __future__ import annotations

import asyncio
import threading

import numpy as np
import pytest

import explorer
from explorer.app import overlay as ov
from explorer.app.bands import Bands
from explorer.app.controller import Controller
from explorer.app.jobs import JobRunner
from explorer.app.planes import MAX_GATES, PlanesController
from explorer.planar.growth_view import growth_context, transfer
from explorer.synthetic import random_scene


def _planes(pair, **traits):
    traits.setdefault("marginalise", "sigma" not in traits)  # a sigma given is forced
    c = Controller(autosave=False)
    assert c.load_pair(pair)
    changes = []
    pl = PlanesController(c, JobRunner(), on_change=lambda: changes.append(1), **traits)
    return c, pl, changes


def _grown(pair, **traits):
    c, pl, changes = _planes(pair, **traits)
    assert pl.grow(), pl.status
    pl.jobs.wait(120)
    assert pl.growth is not None, pl.status
    return c, pl, changes


@pytest.fixture(scope="module")
def corridor():
    return _grown("corridor")


@pytest.fixture(scope="module")
def synthetic():
    return _grown("synthetic_corridor", sigma=0.3, min_support=15, hypotheses=10)


@pytest.mark.slow
def test_growth_runs_in_the_job_runner_with_the_pairs_intrinsics(synthetic):
    c, pl, _ = synthetic
    g = pl.growth
    assert pl.n_events == len(g.events) > 0 and pl.k == pl.n_events  # the view shows the result: the end
    assert len(g.planes) >= 2 and "planes" in pl.status and "events" in pl.status
    assert pl.jobs.message.startswith("grow planes: done")
    rows = pl.planes_table()
    planes = [r for r in rows if r["label"]]
    assert [r["size"] for r in planes] == [len(p.members) for p in g.planes]
    assert all(r["verdict"] == p.pruning.reason for r, p in zip(planes, g.planes, strict=True))  # K was passed
    assert rows[-1]["label"] == 0 and rows[-1]["verdict"].startswith("motion (planes 1, 2)")
    np.testing.assert_allclose(np.array(rows[0]["rgb"]), ov.PLANE_RGB[0])


@pytest.mark.slow
def test_step_back_slider_and_jumps_follow_replay(corridor):
    c, pl, changes = corridor
    g = pl.growth
    pl.step_by = "event"
    pl.to_start()
    pl.step()
    assert pl.k == 1 and pl.replayed()["hypothesis"] == g.replay(1)["hypothesis"]
    pl.step(5)
    assert pl.k == 6
    pl.back()
    assert pl.k == 5
    np.testing.assert_array_equal(pl.replayed()["support"], g.replay(5)["support"])
    for kind in ("pass", "hypothesis", "plane"):
        pl.step_by = kind
        pl.seek(3)
        pl.step()
        nxt = pl.k
        assert g.events[nxt - 1].kind in ((kind,) if kind != "plane" else ("plane", "abandon"))
        assert all(e.kind != g.events[nxt - 1].kind for e in g.events[3 : nxt - 1])
        pl.back()
        assert pl.k < nxt
    pl.step_by = "event"
    pl.seek(10**9)
    assert pl.k == pl.n_events
    pl.to_start()
    assert pl.k == 0 and pl.replayed()["planes"] == []
    pl.to_end()
    end = pl.replayed()
    np.testing.assert_array_equal(end["labels"], g.labels)
    assert end["planes"] == [p.label for p in g.planes]
    pl.seek(-3)
    assert pl.k == 0
    assert changes, "each change of step asks the canvas to redraw"
    assert pl.describe(0).startswith(f"event 0 of {pl.n_events}: the start")
    k_acc = next(i + 1 for i, e in enumerate(g.events) if e.kind == "accept")
    assert "accepted, Mahalanobis distance" in pl.describe(k_acc)


def test_overlay_bytes_show_planes_seed_support_and_gates(corridor):
    c, pl, _ = corridor
    g = pl.growth
    x1, x2 = c.state.x1, c.state.x2
    # at the end: every match of a plane is a disc of its plane's colour, in both images
    pl.to_end()
    d = ov.build_overlay(c)
    dots = ov.unpack(d["dots"], ov.DOT_COLS)
    assert d["fade_markers"] and d["caption"].startswith(f"event {pl.n_events} of {pl.n_events}")
    on = np.flatnonzero(g.labels > 0)
    for side, x in ((1, x1), (2, x2)):
        discs = dots[(dots[:, 0] == side) & (dots[:, 3] == ov.DISC)]
        assert len(discs) == len(on)
        order = np.lexsort((discs[:, 2], discs[:, 1]))
        ref = np.lexsort((x[on, 1], x[on, 0]))
        np.testing.assert_allclose(discs[order, 1:3], x[on][ref], atol=1e-3)
        np.testing.assert_allclose(discs[order, 4:7], ov.plane_rgb(g.labels[on][ref]), atol=1e-6)
    assert len(ov.unpack(d["shapes"], ov.SHAPE_COLS)) == 0  # no hypothesis alive: no gates
    # in a pass that rejected candidates: the seed (stars), the support (rings), the
    # rejected (x), predictions H x1 (squares) in image 2 inside their gates
    k = next(i + 1 for i, e in enumerate(g.events) if e.kind == "pass" and len(e.data.get("rejected", ())))
    pl.seek(k)
    state = g.replay(k)
    hyp, last = growth_context(g, k)
    d = ov.build_overlay(c)
    dots, shapes = ov.unpack(d["dots"], ov.DOT_COLS), ov.unpack(d["shapes"], ov.SHAPE_COLS)
    seed = np.asarray(hyp.data["seed"], int)
    stars = dots[(dots[:, 3] == ov.STAR) & (dots[:, 0] == 1)]
    np.testing.assert_allclose(stars[:, 1:3], x1[seed], atol=1e-3)
    rings = dots[(dots[:, 3] == ov.RING) & (dots[:, 0] == 2)]
    np.testing.assert_allclose(np.sort(rings[:, 1]), np.sort(x2[state["support"], 0]), atol=1e-3)
    np.testing.assert_allclose(rings[0, 4:7], ov.plane_rgb([len(state["planes"]) + 1])[0], atol=1e-6)
    crosses = dots[(dots[:, 3] == ov.XCROSS) & (dots[:, 0] == 1)]
    assert len(crosses) == len(last.data["rejected"])
    squares = dots[dots[:, 3] == ov.SQUARE]
    assert 0 < len(squares) <= MAX_GATES and np.all(squares[:, 0] == 2)
    H = last.data["H_start"]  # the Kalman state at the start of the pass: the filter's own prediction
    p, _ = transfer(H, x1[seed])
    np.testing.assert_allclose(squares[: len(seed), 1:3], p, atol=1e-3)  # the seed's predictions first
    gates = shapes[shapes[:, 8] == ov.SOLID]
    assert len(gates) == 32 * len(squares) and np.all(gates[:, 0] == 2)
    centre = gates[:32, 1:3].mean(axis=0)  # the first gate is centred on the first prediction
    np.testing.assert_allclose(centre, squares[0, 1:3], atol=0.05)
    radius = np.hypot(*(gates[:32, 1:3] - centre).T)
    assert np.all(radius > pl.sigma * np.sqrt(g.info["gate"]) * 0.99)  # at least the noise alone: sigma sqrt(gate)
    assert "pass" in d["caption"] and "near misses" in d["caption"]


@pytest.mark.slow
def test_changed_matches_make_the_growth_stale_and_play_runs_on_a_loop():
    c, pl, _ = _grown("corridor", hypotheses=5)
    pl.speed = 100.0

    async def run():
        assert pl.play(asyncio.get_running_loop())
        await asyncio.sleep(0.3)
        pl.pause()
        k = pl.k
        await asyncio.sleep(0.15)
        return k

    k = asyncio.run(run())
    assert 0 < k < pl.n_events and pl.k == k and not pl.playing  # paused: no more steps
    pl.speed = 2000.0
    asyncio.run(_play_to_end(pl))
    assert pl.k == pl.n_events and not pl.playing and pl.status == "end of the history"
    assert not PlanesController(c, JobRunner()).play(), "play needs a growth"
    c.delete_match(0)
    assert pl.stale and "matches changed" in ov.build_overlay(c)["caption"]
    left = ov.unpack(ov.build_overlay(c)["dots"], ov.DOT_COLS)  # the stale growth draws nothing ...
    assert np.allclose(left[:, 4:7], ov.DOMINANT_PLANE_RGB)  # ... but F's dominant plane may show
    c.set_show_plane(False)
    assert len(ov.unpack(ov.build_overlay(c)["dots"], ov.DOT_COLS)) == 0


async def _play_to_end(pl):
    assert pl.play(asyncio.get_running_loop())
    for _ in range(200):
        await asyncio.sleep(0.05)
        if not pl.playing:
            return


def test_cancel_mid_growth_leaves_a_clear_status_and_no_half_state():
    c, pl, _ = _planes("synthetic_corridor", sigma=0.3)
    gate = __import__("threading").Event()

    def slow_progress(done, total, _orig=pl.jobs._progress):  # hold the job until cancelled
        _orig(done, total)
        gate.wait(5)

    pl.jobs._progress = slow_progress
    assert pl.grow()
    pl.jobs.cancel()
    gate.set()
    pl.jobs.wait(60)
    assert pl.growth is None and pl.n_events == 0 and pl.k == 0
    assert "stopped" in pl.status and "nothing changed" in pl.status and "no growth is shown" in pl.status
    assert "cancel" in pl.jobs.message and not pl.jobs.running
    assert ov.build_overlay(c)["caption"] == ""


@pytest.mark.slow
def test_priors_need_intrinsics(corridor, synthetic):
    c, pl, _ = _planes("corridor")
    pl.use_prior = True
    assert not pl.grow()
    assert pl.status.startswith("no prior:") and "intrinsics" in pl.status and pl.growth is None
    assert "this pair has none" in pl.prior_note()
    cs, pls, _ = synthetic
    assert "reference motion" in pls.prior_note()
    prior = pls.prior()
    assert prior.a.shape == (8,) and prior.S.shape == (8, 8)
    # the floor's homography of the reference motion, in pixels of the shown images
    ref = cs.pair.reference
    floor = ref["planes"][0]
    A = cs.state.K1 @ (floor["d"] * np.asarray(ref["R"]) + np.outer(ref["t"], floor["n"])) @ np.linalg.inv(cs.state.K1)
    np.testing.assert_allclose(prior.A, A / A[2, 2], rtol=1e-6, atol=1e-9)
    c2, pl2, _ = _planes("synthetic_corridor", sigma=0.3, min_support=15, hypotheses=5, use_prior=True)
    assert pl2.grow()
    pl2.jobs.wait(120)
    assert pl2.growth is not None and "with the vertical axis prior" in pl2.status


@pytest.mark.slow
def test_the_panel_is_wired_to_the_planes_controller(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path))
    from explorer.app import ExplorerApp
    from explorer.app.planes_panel import PlanesPanel

    app = ExplorerApp("corridor", autosave=False)
    panel = next(p for p in app.views.children if isinstance(p, PlanesPanel))
    assert panel.band_box in app.canvas_panel.options_row.children
    assert panel.use_prior.disabled and 'data-available="0"' in panel.prior_note.value
    panel.hypotheses.value = 5
    assert panel.planes.hypotheses == 5
    panel._grow()
    app.jobs.wait(60)
    assert panel.planes.growth is not None and app.growth is panel.planes.growth
    assert panel.slider.max == panel.planes.n_events
    assert 'data-planes="1"' in panel.table.value or "data-planes" in panel.table.value
    seq = app.canvas.overlay_seq
    panel.slider.value = 7
    assert panel.planes.k == 7 and app.canvas.overlay_seq > seq and 'data-k="7"' in panel.event.value
    assert len(app.canvas.dots) > 0 and app.canvas.caption.startswith("event 7 of")
    panel.planes.step()
    assert panel.slider.value == 8
    panel.play.value = True  # no kernel loop in a test: a clear status and the button back up
    assert not panel.play.value and "use Step" in panel.planes.status
    panel.band_box.value = False
    assert not panel.bands.enabled
    row = app.canvas_panel.options_row.children
    assert panel.band_source in row and panel.band_trials in row and panel.band_trials.value == 100
    panel.band_trials.value = 4
    panel.band_source.value = "monte_carlo"  # a job of the app's runner (its progress bar and Cancel)
    assert panel.bands.n_trials == 4 and panel.bands.source == "monte_carlo"
    app.jobs.wait(60)
    assert panel.bands.covariance().method == "monte_carlo" and "Monte Carlo covariance of F (4 trials of usac)" in (
        panel.band_status.value
    )


@pytest.fixture
def noisy_points():
    pair = explorer.load_pair("synthetic_points")
    rng = np.random.default_rng(4)
    c = Controller(autosave=False)
    assert c.load_pair("synthetic_points")
    c.set_method("normalized")
    c.set_matches(pair.x1 + rng.normal(0, 0.5, pair.x1.shape), pair.x2 + rng.normal(0, 0.5, pair.x2.shape))
    assert c.state.result, c.state.status
    return c, pair


def test_bands_enclose_the_noise_free_match_near_the_true_epipolar_line(noisy_points):
    c, pair = noisy_points
    bands = Bands(c)
    F_true = np.asarray(pair.reference["F"])
    inside, widths = 0, []
    pts = range(0, len(pair.x1), 10)
    for i in pts:
        b = bands.band(1, *pair.x1[i])
        inside += bool(b.contains(pair.x2[i][None])[0])
        polys = bands.polylines(1, *pair.x1[i])
        assert len(polys) == 2
        line = F_true @ np.r_[pair.x1[i], 1.0]
        line = line / np.hypot(*line[:2])
        for q in polys:
            q = q[np.all(np.isfinite(q), axis=1)]
            dist = np.abs(np.c_[q, np.ones(len(q))] @ line)
            assert dist.max() < 8.0  # the band hugs the true line (0.5 px noise)
            w, h = c.state.image_sizes[1]
            assert np.all((q >= -0.5 - 1e-9) & (q <= np.array([w, h]) - 0.5 + 1e-9))  # clipped to the image
        widths.append(np.nanmedian(np.abs(np.c_[polys[0], np.ones(len(polys[0]))] @ line)))
    assert inside >= 0.8 * len(pts)  # a 95 % band holds the noise-free match (most of the time)
    assert np.median(widths) > 0.05  # and has a width


def test_bands_follow_the_hover_and_the_checkbox(noisy_points):
    c, _ = noisy_points
    bands = Bands(c)
    c.hover(1, 100.0, 120.0)
    d = ov.build_overlay(c)
    rows = ov.unpack(d["band_lines"], ov.SHAPE_COLS)
    assert bands.drawn >= 1 and len(rows) > 20 and np.all(rows[:, 0] == 2) and np.all(rows[:, 8] == ov.DASHED)
    line = c.epipolar_line(1, 100.0, 120.0)
    line = line / np.hypot(*line[:2])
    assert np.median(np.abs(np.c_[rows[:, 1:3], np.ones(len(rows))] @ line)) < 5.0
    assert "analytic covariance" in bands.status
    cov = bands.covariance()
    assert bands.covariance() is cov  # once per result
    bands.enabled = False
    assert len(ov.build_overlay(c)["band_lines"]) == 0 and bands.drawn == 0
    bands.enabled = True
    c.hover(None)
    c.select("match", 3)
    ov.build_overlay(c)
    assert bands.drawn == 2  # the selected match: a band in each image
    c.select(None, -1)
    c.set_method("lmeds", model="homography")
    c.hover(1, 100.0, 120.0)
    ov.build_overlay(c)
    assert bands.drawn == 0 and bands.covariance() is None and bands.status == "no band: estimate F first"


def test_band_polylines_are_kept_per_covariance_and_confidence(noisy_points):
    c, _ = noisy_points
    bands = Bands(c)
    first = bands.polylines(1, 100.0, 120.0)
    assert first and bands.polylines(1, 100.0, 120.0) is first  # the same point again: not recomputed
    other = bands.polylines(2, 100.0, 120.0)
    assert other is not first and bands.polylines(1, 100.0, 120.0) is first
    bands.confidence = 0.5  # narrower: new boundaries, closer to the line
    narrow = bands.polylines(1, 100.0, 120.0)
    assert narrow is not first and not np.allclose(np.nan_to_num(narrow[0]), np.nan_to_num(first[0]))
    bands.confidence = 0.95
    c.set_method("lmeds")  # a new result: a new covariance, new boundaries
    again = bands.polylines(1, 100.0, 120.0)
    assert again is not first and bands.covariance() is not None
    fresh = Bands(c).polylines(1, 100.0, 120.0)
    assert len(again) == len(fresh) and all(np.array_equal(a, b, equal_nan=True) for a, b in zip(again, fresh))


@pytest.fixture
def noisy_scene():
    """A random scene (0.5 px noise) on the synthetic_points pair's 640 x 480 images, F by the normalized method."""
    scene = random_scene(60, rng=np.random.default_rng(3), noise=0.5)
    c = Controller(autosave=False)
    assert c.load_pair("synthetic_points") and c.state.image_sizes[0] == scene.image_size
    c.set_method("normalized")
    c.set_matches(scene.x1, scene.x2)
    assert c.state.result, c.state.status
    return c, scene


def _band_width(bands, x1) -> float:
    """Median distance (px) of a band's boundaries to the estimated epipolar line of x1 in image 2."""
    line = bands.controller.epipolar_line(1, *x1)
    line = line / np.hypot(*line[:2])
    q = np.vstack(bands.polylines(1, *x1))
    q = q[np.all(np.isfinite(q), axis=1)]
    return float(np.median(np.abs(np.c_[q, np.ones(len(q))] @ line)))


@pytest.mark.slow
def test_monte_carlo_bands_run_as_a_job_and_hold_the_noise_free_matches(noisy_scene):
    c, scene = noisy_scene
    bands = Bands(c, JobRunner(), n_trials=60)
    analytic = bands.covariance()
    assert analytic.method == "analytic" and "analytic covariance" in bands.status
    widths_a = [_band_width(bands, p) for p in scene.x1_true[:10]]
    bands.source = "monte_carlo"  # starts the job; the analytic bands meanwhile
    assert bands.jobs.running or bands.monte_carlo() is not None
    bands.jobs.wait(60)
    assert bands.jobs.message.startswith("Monte Carlo covariance: done")
    mc = bands.covariance()
    assert mc.method == "monte_carlo" and mc.n_trials == 60 and bands.covariance() is mc  # kept per result
    assert bands.status == "bands from the Monte Carlo covariance of F (60 trials of normalized)"
    assert not bands.compute_monte_carlo()  # nothing to do: computed for this result
    widths_m = [_band_width(bands, p) for p in scene.x1_true[:10]]
    assert not np.allclose(widths_m, widths_a, rtol=0.02)  # another band ...
    np.testing.assert_allclose(np.median(widths_m), np.median(widths_a), rtol=0.5)  # ... of the same size
    for source in ("analytic", "monte_carlo"):
        bands.source = source
        inside = [bool(bands.band(1, *a).contains(b[None])[0]) for a, b in zip(scene.x1_true, scene.x2_true)]
        assert np.mean(inside) >= 0.8, source  # both 95 % bands hold the noise-free matches
    assert bands.covariance() is mc
    c.delete_match(0)  # a new result: the Monte Carlo covariance runs again for it
    bands.jobs.wait(60)
    assert bands.covariance() is not mc and bands.covariance().method == "monte_carlo"


def test_cancelled_monte_carlo_leaves_the_analytic_bands_with_a_clear_status(noisy_scene):
    c, _ = noisy_scene
    bands = Bands(c, JobRunner())
    gate = threading.Event()

    def slow_progress(done, total, _orig=bands.jobs._progress):  # hold the job until cancelled
        _orig(done, total)
        gate.wait(5)

    bands.jobs._progress = slow_progress
    bands.source = "monte_carlo"
    assert bands.jobs.running and "Monte Carlo covariance running (100 trials" in bands.status
    bands.jobs.cancel()
    gate.set()
    bands.jobs.wait(60)
    assert bands.monte_carlo() is None and bands.covariance().method == "analytic"
    assert bands.status.startswith("Monte Carlo covariance stopped (")
    assert bands.status.endswith("the analytic one is used: bands from the analytic covariance of F on 60 inliers")
    assert "cancel" in bands.jobs.message and not bands.jobs.running
    c.hover(1, 100.0, 120.0)
    ov.build_overlay(c)
    assert bands.drawn == 1  # still a band, the analytic one


def test_segment_matches_are_grouped_with_the_planes_and_drawn_in_their_colours():
    """Segments drawn in the app go to the growth (section 7): a segment whose endpoints are
    matches of one plane is labelled with that plane, and drawn thick in its colour."""
    pair = explorer.load_pair("synthetic_corridor")
    c, pl, _ = _planes("synthetic_corridor", sigma=0.3, min_support=15, hypotheses=10)
    wall = np.flatnonzero(pair.labels == 3)[:6]  # the right wall: three segments between its matches
    for a, b in wall.reshape(-1, 2):
        c.add_segment(np.r_[pair.x1[a], pair.x1[b]], np.r_[pair.x2[a], pair.x2[b]])
    assert pl.grow(), pl.status
    pl.jobs.wait(120)
    g = pl.growth
    assert g.line_labels is not None and len(g.line_labels) == 3
    wall_plane = np.bincount(g.labels[wall]).argmax()
    assert wall_plane > 0 and np.all(g.line_labels == wall_plane), (g.line_labels, wall_plane)
    assert "3 of 3 segment matches" in pl.status
    pl.seek(pl.n_events)
    shapes = pl.layer()["shapes"]
    thick = shapes[shapes[:, -1] == ov.THICK]
    assert len(thick) == 6  # 3 segments in each image
    assert np.allclose(thick[:, 5:8], ov.plane_rgb([wall_plane])[0])
    c.add_segment(np.r_[pair.x1[0], pair.x1[1]], np.r_[pair.x2[0], pair.x2[1]])
    assert pl.stale  # the segments changed: the growth's indices no longer apply


def test_the_energy_groupings_steps_play_in_the_view(corridor):
    """The app's growth (grow_planes' default, grouping="energy") plays its new kinds of event:
    each is described, drawn, and after an assignment the discs are that labelling's."""
    c, pl, _ = corridor
    g = pl.growth
    said = {
        "regrow": "re-estimated robustly",
        "assignment": "chosen by the energy",
        "refit": "refitted on its",
        "degenerate": "ill-conditioned",
        "stop": "hypotheses (",
    }
    kinds = tuple(said)
    found = {kind: next((i + 1 for i, e in enumerate(g.events) if e.kind == kind), None) for kind in kinds}
    assert found["regrow"] and found["assignment"] and found["refit"] and found["stop"], found
    pl.step_by = "event"
    for kind, k in found.items():
        if k is None:
            continue
        pl.seek(k)
        assert pl.describe(k).startswith(f"event {k} of {pl.n_events}: ") and said[kind] in pl.describe(k)
        dots = ov.unpack(ov.build_overlay(c)["dots"], ov.DOT_COLS)
        if kind == "assignment":
            lab = g.events[k - 1].data["labels"][: len(g.labels)]
            assert np.count_nonzero(dots[:, 3] == ov.DISC) == 2 * np.count_nonzero(lab > 0)


@pytest.mark.slow
def test_the_app_grows_with_the_noise_marginalised_unless_a_sigma_is_forced():
    c, pl, _ = _grown("elderhalla", hypotheses=20)
    assert pl.marginalise and pl.growth.info["sigma_marginalised"]
    pl.k = pl.n_events
    assert pl.layer()  # the gates drawn at the growth's own sigma
    pl.marginalise, pl.sigma = False, 0.7
    assert pl.grow(), pl.status
    pl.jobs.wait(120)
    assert not pl.growth.info["sigma_marginalised"] and pl.growth.info["sigma"] == 0.7
    pl.k = pl.n_events
    assert pl.layer()
