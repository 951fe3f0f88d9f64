"""The app without a browser: state, controller, overlays, sessions, the widget tree."""

import json

import numpy as np
import pytest
import traitlets

import explorer
from explorer.app import overlay
from explorer.app.controller import Controller, parse_options
from explorer.app.state import AppState


@pytest.fixture(autouse=True)
def sessions(tmp_path, monkeypatch):
    """Every controller of these tests autosaves into a temporary store."""
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "sessions"))
    return tmp_path / "sessions"


@pytest.fixture
def ctl():
    c = Controller()
    assert c.load_pair("corridor")
    return c


def test_array_trait_is_read_only_and_notifies_only_on_change():
    st = AppState()
    seen = []
    st.observe(lambda ch: seen.append(ch.name), "x1")
    st.x1 = [[1, 2], [3, 4]]
    st.x1 = np.array([[1.0, 2.0], [3.0, 4.0]])  # same values: no event
    assert seen == ["x1"] and st.x1.shape == (2, 2)
    with pytest.raises(ValueError):
        st.x1[0, 0] = 5
    with pytest.raises(traitlets.TraitError):
        st.x1 = [[np.nan, 1.0]]


def test_state_history_undo_redo():
    st = AppState()
    st.edit(x1=[[1, 1]], x2=[[2, 2]])
    st.edit(method="normalized")
    assert st.can_undo and not st.can_redo and st.revision == 2
    assert st.undo() and st.method == "usac" and st.n_matches == 1
    assert st.undo() and st.n_matches == 0 and not st.undo()
    assert st.redo() and st.redo() and st.method == "normalized" and not st.redo()
    with pytest.raises(ValueError, match="not editable"):
        st.edit(status="x")


def test_two_clicks_add_a_match(ctl):
    st = ctl.state
    n = st.n_matches
    ctl.click(1, 10.5, 20.25)
    assert st.pending == (1, 10.5, 20.25) and st.n_matches == n and "image 2" in st.status
    ctl.click(1, 11.0, 21.0)  # another click in the same image replaces the pending point
    assert st.pending == (1, 11.0, 21.0)
    ctl.click(2, 30.0, 40.0)
    assert st.pending is None and st.n_matches == n + 1
    np.testing.assert_allclose(st.x1[-1], [11.0, 21.0])
    np.testing.assert_allclose(st.x2[-1], [30.0, 40.0])
    assert st.selection == ("match", n) and f"match {n} added" in st.status
    ctl.click(2, 5.0, 6.0)  # starting from image 2 works too
    ctl.click(1, 7.0, 8.0)
    np.testing.assert_allclose(st.x1[-1], [7.0, 8.0])
    np.testing.assert_allclose(st.x2[-1], [5.0, 6.0])


@pytest.mark.slow
def test_undo_redo_move_delete(ctl):
    st = ctl.state
    n = st.n_matches
    x1_before = st.x1.copy()
    ctl.click(1, 10, 20)
    ctl.click(2, 12, 22)
    ctl.move_point(n, 2, 50, 60)
    np.testing.assert_allclose(st.x2[n], [50, 60])
    ctl.delete_match(0)
    assert st.n_matches == n
    ctl.undo()
    assert st.n_matches == n + 1
    ctl.undo()
    np.testing.assert_allclose(st.x2[n], [12, 22])
    ctl.undo()  # the match
    ctl.undo()  # the pending point
    assert st.n_matches == n and st.pending is None
    np.testing.assert_array_equal(st.x1, x1_before)
    ctl.undo()
    assert st.status == "nothing to undo"
    for _ in range(4):
        ctl.redo()
    assert st.n_matches == n and not st.can_redo
    np.testing.assert_allclose(st.x2[n - 1], [50, 60])  # match 0 deleted: the new one is last
    ctl.select("match", 3)
    ctl.delete_selected()
    assert st.n_matches == n - 1 and st.selection is None
    ctl.delete_match(10_000)
    assert "no match 10000" in st.status


def test_segments_by_two_drags(ctl):
    st = ctl.state
    ctl.draw_segment(1, 10, 10, 200, 150)
    assert st.pending_segment == (1, 10.0, 10.0, 200.0, 150.0) and st.n_segments == 0
    ctl.draw_segment(2, 12, 11, 205, 149)
    assert st.n_segments == 1 and st.pending_segment is None
    np.testing.assert_allclose(st.s1[0], [10, 10, 200, 150])
    np.testing.assert_allclose(st.s2[0], [12, 11, 205, 149])
    ctl.undo()
    assert st.n_segments == 0 and st.pending_segment is not None
    ctl.cancel()
    assert st.pending_segment is None


def test_estimators_update_the_result(ctl):
    st = ctl.state
    results = {}
    for m in ("lmeds", "normalized", "m_estimator", "ransac", "opencv_8point"):
        ctl.set_method(m)
        assert st.result and st.result.method == m and st.method == m
        results[m] = st.result.F
    assert np.linalg.norm(results["lmeds"] - results["normalized"]) > 1e-6
    res, inl = ctl.point_residuals()
    assert res.shape == (st.n_matches,) and inl.dtype == bool
    e1, e2 = ctl.epipoles()
    assert e1.shape == (2,) and e2.shape == (2,)
    line = ctl.epipolar_line(1, *st.x1[0])
    expected = explorer.epipolar_lines(st.result.F, st.x1[:1], from_image=1)[0]
    np.testing.assert_allclose(line, expected)
    ctl.set_method("dlt", "homography")
    assert st.model == "homography" and st.result and st.result.H.shape == (3, 3)
    assert ctl.epipolar_line(1, 0, 0) is None
    ctl.undo()
    assert st.model == "fundamental" and st.result.method == "opencv_8point"
    ctl.set_method("nope")
    assert "unknown fundamental method" in st.status and st.method == "opencv_8point"


def test_an_edit_reestimates_and_changes_the_result(ctl):
    st = ctl.state
    ctl.set_method("normalized")
    F0 = st.result.F
    ctl.click(1, 10, 400)
    assert st.result.F is F0  # a pending point changes no match: no re-estimate
    ctl.click(2, 500, 20)  # a gross outlier moves the linear estimate
    assert np.linalg.norm(st.result.F - F0) > 1e-4 and st.result.residuals.shape == (st.n_matches,)


def test_failures_and_mistakes_are_status_not_tracebacks(ctl):
    st = ctl.state
    ctl.set_method("normalized")
    ctl.clear_matches()
    for k in range(5):
        ctl.add_match((10 * k, 5 * k + 1), (10 * k + 1, 5 * k))
    assert not st.result and "at least 8" in st.result.reason and "at least 8" in st.status
    ctl.set_method("seven_point")
    ctl.clear_matches()
    for k in range(7):
        ctl.add_match((k, 2 * k), (k, 2 * k))  # collinear: a failure of the data
    assert not st.result and st.result.reason
    ctl.load_pair("corridor")  # restores the autosave of these 7 matches
    assert st.n_matches == 7
    ctl.start_empty(with_pair_matches=True)
    ctl.set_method("lmeds")
    ctl.set_options_text("bogus=1")  # the estimator refuses an unknown option: its message, not a traceback
    assert not st.result and "bogus" in st.status
    assert not ctl.set_options_text("no equals sign")
    assert not ctl.load_pair("no_such_pair") and "no pair" in st.status
    assert st.pair_name == "corridor"


def test_parse_options():
    assert parse_options("") == {}
    assert parse_options("threshold=1.5, max_iter=100, loss=huber, w=[1, 2]") == {
        "threshold": 1.5,
        "max_iter": 100,
        "loss": "huber",
        "w": [1, 2],
    }
    with pytest.raises(ValueError, match="key=value"):
        parse_options("1=2")


def test_session_round_trip(ctl, tmp_path, monkeypatch):
    st = ctl.state
    ctl.click(1, 10, 20)
    ctl.click(2, 12, 22)
    ctl.draw_segment(1, 1, 2, 3, 4)
    ctl.draw_segment(2, 5, 6, 7, 8)
    ctl.set_method("normalized")
    path = ctl.save_session_as(str(tmp_path / "mine.json"))
    data = json.loads(path.read_text())
    assert data["format"] == "explorer-session" and data["settings"]["method"] == "normalized"
    assert data["result"]["success"] and len(data["result"]["F"]) == 3 and data["pair"]["name"] == "corridor"
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "elsewhere"))  # another machine's store
    other = Controller()
    other.load_pair("corridor")
    assert other.state.n_matches == st.n_matches - 1
    assert other.open_session_from(str(path))
    np.testing.assert_allclose(other.state.x1, st.x1)
    np.testing.assert_allclose(other.state.s2, st.s2)
    assert other.state.method == "normalized" and other.state.result.method == "normalized"
    other.undo()  # opening is one undoable edit
    assert other.state.n_matches == st.n_matches - 1


def test_autosave_after_every_edit(ctl, sessions):
    path = sessions / "corridor" / "current.json"
    assert ctl.autosave_path() == path and not path.exists()  # loading writes nothing
    ctl.click(1, 10, 20)
    ctl.click(2, 12, 22)
    data = json.loads(path.read_text())
    assert len(data["matches"]["x1"]) == ctl.state.n_matches and data["matches"]["x2"][-1] == [12.0, 22.0]
    ctl.undo()
    assert len(json.loads(path.read_text())["matches"]["x1"]) == ctl.state.n_matches
    assert not list(sessions.rglob(".*.tmp"))  # atomic writes leave no temporary file


def test_a_corrupt_session_file_changes_nothing(ctl, tmp_path):
    ctl.click(1, 10, 20)
    ctl.click(2, 12, 22)
    autosave = ctl.autosave_path().read_bytes()
    n = ctl.state.n_matches
    path = tmp_path / "s.json"
    path.write_text('{"format": "explorer-session", "matches": {"x1": [[1, 2]')  # truncated
    assert not ctl.open_session(path)
    assert "corrupt" in ctl.state.status and "nothing was loaded" in ctl.state.status
    assert ctl.state.n_matches == n and ctl.autosave_path().read_bytes() == autosave
    ctl.click(1, 1, 1)  # the autosave goes on, the corrupt file is left as it is
    assert path.read_text().endswith("[[1, 2]")
    good = ctl.session_dict()
    good["matches"]["x2"] = []
    path.write_text(json.dumps(good))
    assert not ctl.open_session(path) and "matches.x2" in ctl.state.status
    path.write_text("[1, 2]")
    assert not ctl.open_session(path) and "not an explorer session" in ctl.state.status
    assert not ctl.open_session(tmp_path / "missing.json") and "cannot read" in ctl.state.status


def test_session_of_a_downscaled_pair_is_in_file_pixels(tmp_path, sessions, monkeypatch):
    c = Controller(max_size=256)
    c.load_pair("corridor")
    assert c.state.image_sizes == ((256, 256), (256, 256)) and c.state.scales[0] == (0.5, 0.5)
    pair = explorer.load_pair("corridor")
    np.testing.assert_allclose(c.state.x1, (pair.x1 + 0.5) * 0.5 - 0.5)
    c.click(1, 9.5, 19.5)
    c.click(2, 0, 0)
    data = json.loads(c.autosave_path().read_text())
    np.testing.assert_allclose(data["matches"]["x1"][:-1], pair.x1)
    np.testing.assert_allclose(data["matches"]["x1"][-1], [19.5, 39.5])
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "elsewhere"))
    full = Controller()
    full.load_pair("corridor")
    assert full.open_session(c.autosave_path())
    np.testing.assert_allclose(full.state.x1[-1], [19.5, 39.5])


def test_clip_lines_to_the_image():
    ends, ok = overlay.clip_lines(np.array([[0, 1, -10.0], [1, 0, -5], [1, 1, 1000], [1, -1, 0]]), (100, 50))
    assert ok.tolist() == [True, True, False, True]
    np.testing.assert_allclose(np.sort(ends[0].reshape(2, 2), axis=0), [[-0.5, 10], [99.5, 10]])
    np.testing.assert_allclose(np.sort(ends[1].reshape(2, 2), axis=0), [[5, -0.5], [5, 49.5]])
    np.testing.assert_allclose(np.sort(ends[3].reshape(2, 2), axis=0), [[-0.5, -0.5], [49.5, 49.5]])


def test_overlay_bytes_decode_to_the_expected_lines(ctl):
    st = ctl.state
    ctl.hover(1, 100.0, 200.0)
    ov = overlay.build_overlay(ctl)
    lines = overlay.unpack(ov["lines"], overlay.LINE_COLS)
    assert lines.shape == (1, 8) and lines[0, 0] == 2  # drawn in image 2
    a, b, c = explorer.epipolar_lines(st.result.F, np.array([[100.0, 200.0]]), from_image=1)[0]
    ends = lines[0, 1:5].reshape(2, 2)
    np.testing.assert_allclose(ends @ [a, b] + c, 0, atol=1e-2)  # float32: 1e-2 px
    w, h = st.image_sizes[1]
    on_border = (np.abs(ends - [-0.5, -0.5]) < 1e-3) | (np.abs(ends - [w - 0.5, h - 0.5]) < 1e-3)
    assert on_border.any(axis=1).all()
    np.testing.assert_allclose(lines[0, 5:], overlay.HOVER_RGB, atol=1e-6)
    markers = overlay.unpack(ov["markers"], overlay.MARKER_COLS)
    np.testing.assert_allclose(markers[:, :2], st.x1, atol=1e-3)
    np.testing.assert_allclose(markers[:, 2:4], st.x2, atol=1e-3)
    assert (markers[:, 4] == np.where(st.result.inliers, overlay.INLIER, overlay.OUTLIER)).all()
    np.testing.assert_allclose(markers[:, 5], st.result.residuals, rtol=1e-6, atol=1e-5)
    marks = overlay.unpack(ov["marks"], overlay.MARK_COLS)
    e1, e2 = st.result.epipole_pixels
    np.testing.assert_allclose(marks[marks[:, 3] == 1][:, 1:3], [e1, e2], rtol=1e-5)
    all_lines = overlay.unpack(overlay.build_overlay(ctl, all_lines=True)["bg_lines"], overlay.LINE_COLS)
    assert len(all_lines) > 2 * st.n_matches - 10 and set(all_lines[:, 0]) == {1.0, 2.0}
    ctl.click(2, 50, 60)  # a pending point shows itself and its epipolar line in image 1
    marks = overlay.unpack(overlay.build_overlay(ctl)["marks"], overlay.MARK_COLS)
    assert [2, 50, 60, 0] in marks.tolist()


@pytest.mark.slow
def test_the_widget_tree_and_its_events(sessions):
    from explorer.app import ExplorerApp

    app = ExplorerApp("corridor")
    assert app.canvas.left_png[:4] == b"\x89PNG" and app.canvas.sizes == [512, 512, 512, 512]
    n = app.state.n_matches
    seq = app.canvas.overlay_seq
    app.canvas._on_custom_msg(None, {"type": "click", "side": 1, "x": 100.0, "y": 50.0, "id": 7}, [])
    app.canvas._on_custom_msg(None, {"type": "click", "side": 2, "x": 101.0, "y": 52.0, "id": 8}, [])
    assert app.state.n_matches == n + 1 and app.canvas.ack == 8 and app.canvas.overlay_seq > seq
    assert overlay.unpack(app.canvas.markers, overlay.MARKER_COLS).shape == (n + 1, overlay.MARKER_COLS)
    before = app.estimator_panel.result.value
    app.estimator_panel.method.value = "normalized"
    assert app.state.method == "normalized" and 'data-method="normalized"' in app.estimator_panel.result.value
    assert app.estimator_panel.result.value != before and "ex-histogram" in app.estimator_panel.result.value
    app.canvas._on_custom_msg(None, {"type": "key", "key": "undo", "id": 9}, [])
    assert app.state.method == "usac" and app.estimator_panel.method.value == "usac"
    app.estimator_panel.model.value = "homography"
    assert app.state.model == "homography" and app.estimator_panel.method.options == explorer.HOMOGRAPHY_METHODS
    assert f'data-matches="{n + 1}"' in app.edit_panel.counts.value
    assert app.state.status in app.status_line.value or "&" in app.status_line.value
    assert (sessions / "corridor" / "current.json").is_file()  # autosaved by default in $EXPLORER_SESSION_DIR


def test_lab_opens_the_app_notebook(tmp_path):
    """The token and the loopback binding: tests/test_cli_and_pairs.py."""
    from explorer.app import launch

    assert launch.DEFAULT_NOTEBOOK.is_file()
    cmd = launch.lab_command(8899, launch.DEFAULT_NOTEBOOK, open_browser=False)
    assert "--LabApp.default_url=/lab/tree/01_explorer.ipynb" in cmd
    with pytest.raises(ValueError, match="no such notebook"):
        launch.lab(notebook=tmp_path / "none.ipynb")


def _run_in_a_loop_of_its_own(scenario, *, timeout: float) -> None:
    """Run the coroutine function ``scenario`` with asyncio in a thread of its own (another
    loop, Playwright's, may be running in this one) and re-raise what it raised."""
    import asyncio
    import threading

    errors = []

    def run():
        try:
            asyncio.run(scenario())
        except BaseException as exc:  # noqa: BLE001 (re-raised below)
            errors.append(exc)

    t = threading.Thread(target=run)
    t.start()
    t.join(timeout)
    if errors:
        raise errors[0]


@pytest.mark.slow
def test_canvas_events_defer_the_estimate_and_autosave_in_a_kernel_loop(tmp_path, monkeypatch):
    import asyncio

    from explorer.app import jobs as jobs_module

    monkeypatch.setattr(jobs_module, "kernel_loop", asyncio.get_running_loop)  # as in a kernel
    c = Controller()
    c.load_pair("corridor")
    c.set_method("normalized")
    r0 = c.state.result
    mtime = c.autosave_path().stat().st_mtime_ns

    async def scenario():
        with c.deferring():  # as the canvas's event handlers do
            c.click(1, 10, 400)
            c.click(2, 500, 20)
        assert c.state.n_matches == 107 and c.state.result is r0  # drawn first, estimated just after
        await asyncio.sleep(0.05)
        assert c.state.result is not r0 and c.state.result.residuals.shape == (107,)
        assert "match 106 added" in c.state.status and "normalized" in c.state.status
        await asyncio.sleep(0.4)
        assert c.autosave_path().stat().st_mtime_ns != mtime  # autosaved a moment later
        c.click(1, 5, 5)  # outside deferring(): all at once, as a script expects
        c.click(2, 6, 6)
        assert c.state.result.residuals.shape == (108,)

    _run_in_a_loop_of_its_own(scenario, timeout=30)


def test_robust_estimates_run_as_cancellable_jobs_in_a_kernel(tmp_path, monkeypatch):
    """In a kernel LMedS runs in the job runner (progress, Cancel, the UI live); an edit while it
    runs cancels it and the estimate starts again on the new matches."""
    import asyncio

    from explorer.app import jobs as jobs_module
    from explorer.app.jobs import JobRunner

    monkeypatch.setattr(jobs_module, "kernel_loop", asyncio.get_running_loop)  # as in a kernel
    c = Controller(autosave=False)
    c.load_pair("corridor")
    c.jobs = JobRunner()
    seen = []
    c.jobs.observe(lambda ch: seen.append(ch["new"]), "running")

    async def settle():
        for _ in range(400):
            await asyncio.sleep(0.01)
            if not c.jobs.running:
                await asyncio.sleep(0.01)
                return

    async def scenario():
        c.set_method("lmeds", options={"n_samples": 3000})
        assert c.jobs.running and c.jobs.name == "estimate"  # not done in the call: the kernel is free
        c.click(1, 10, 400)  # an edit while it runs
        c.click(2, 500, 20)
        await settle()
        await settle()
        r = c.state.result
        assert r and r.method == "lmeds" and r.residuals.shape == (c.state.n_matches,) == (107,)
        assert seen.count(True) >= 2  # the first run was cancelled and a second one ran

    _run_in_a_loop_of_its_own(scenario, timeout=60)


def test_the_model_selection_is_shown_and_its_plane_highlighted(ctl):
    """Issue 11: GRIC's verdict in the estimator panel, the dominant plane's matches drawn."""
    from test_usac import _plane_scene

    from explorer.app.panels import EstimatorPanel

    x1, x2, labels, _sc = _plane_scene(np.random.default_rng(3), noise=0.5)
    ctl.set_matches(x1, x2)
    r = ctl.state.result
    assert r and r.method == "usac" and r.model_selection.verdict == "F"
    plane = ctl.dominant_plane()
    assert plane is not None and plane[labels == 1].mean() > 0.8 and plane.sum() > 100
    panel = EstimatorPanel(ctl)
    assert 'class="ex-model-selection" data-verdict="F"' in panel.result.value
    assert f'data-plane="{plane.sum()}"' in panel.result.value
    dots = overlay.unpack(overlay.build_overlay(ctl)["dots"], overlay.DOT_COLS)
    assert len(dots) == 2 * plane.sum() and np.allclose(dots[:, 4:], overlay.DOMINANT_PLANE_RGB)
    panel.show_plane.value = False
    assert not ctl.show_plane and len(overlay.unpack(overlay.build_overlay(ctl)["dots"], overlay.DOT_COLS)) == 0


def test_layers_are_declared_on_the_controller_attached_and_detached():
    c = Controller(autosave=False)
    redraws = []
    c.on_update(lambda: redraws.append(1))
    layer = lambda _c: {"caption": "a layer of mine"}  # noqa: E731
    c.attach_layer(layer)
    c.attach_layer(layer)  # once only
    assert c.overlay_layers == [layer] and redraws
    assert "a layer of mine" in overlay.build_overlay(c)["caption"]
    c.detach_layer(layer)
    assert c.overlay_layers == [] and "a layer of mine" not in overlay.build_overlay(c)["caption"]
    with pytest.raises(ValueError, match="layer"):
        c.attach_layer("not callable")


def test_an_added_match_keeps_the_other_markers_flags_until_the_estimate_returns():
    c = Controller(autosave=False)
    assert c.load_pair("corridor")
    c.estimate()
    before = overlay.unpack(overlay.build_overlay(c)["markers"], overlay.MARKER_COLS)
    assert set(np.unique(before[:, 4])) <= {overlay.INLIER, overlay.OUTLIER}
    c.auto_estimate = False  # the new estimate has not returned yet
    c.add_match((10.0, 20.0), (11.0, 21.0))
    after = overlay.unpack(overlay.build_overlay(c)["markers"], overlay.MARKER_COLS)
    assert len(after) == len(before) + 1
    assert np.array_equal(after[:-1], before)  # one row changed: the diff sends that row
    assert after[-1, 4] == 0 and after[-1, 5] == -1  # the new match is not estimated yet
