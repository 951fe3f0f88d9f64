"""The canvas's Python side: overlay messages as splices (round trips), what an edit sends,
the layer widths' one source, the lines left to the canvas, focus and add mode (issue 13)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.app import overlay
from explorer.app.canvas import FOCUS_ZOOM, PairCanvas
from explorer.app.controller import Controller
from explorer.app.overlay_diff import FULL, apply_message, apply_splice, overlay_message, splice
from explorer.app.panels import CanvasPanel

COLS = 3


def _layer(rows) -> bytes:
    return overlay.pack(np.asarray(rows, float).reshape(-1, COLS), COLS)


@st.composite
def _edits(draw):
    """An old layer and a new one made from it by one edit (append, delete, move, replace)."""
    n = draw(st.integers(0, 30))
    old = np.asarray(draw(st.lists(st.floats(-1e4, 1e4, width=32), min_size=n * COLS, max_size=n * COLS)))
    old = old.reshape(n, COLS)
    kind = draw(st.sampled_from(["append", "delete", "move", "replace", "same"]))
    new = old.copy()
    if kind == "append":
        new = np.vstack([old, draw(st.lists(st.floats(-1e4, 1e4, width=32), min_size=COLS, max_size=COLS))])
    elif kind in ("delete", "move") and n:
        i = draw(st.integers(0, n - 1))
        if kind == "delete":
            new = np.delete(old, i, axis=0)
        else:
            new[i] += 1.0
    elif kind == "replace":
        new = np.asarray(draw(st.lists(st.floats(-1e4, 1e4, width=32), max_size=12 * COLS)))
        new = new[: len(new) // COLS * COLS].reshape(-1, COLS)
    return kind, _layer(old), _layer(new)


@pytest.mark.slow
@given(_edits())
@settings(max_examples=300, deadline=None)
def test_a_splice_rebuilds_the_new_layer_and_one_edit_sends_at_most_one_row(edit):
    kind, old, new = edit
    start, deleted, inserted = splice(old, new, COLS)
    assert apply_splice(old, start, deleted, inserted, COLS) == new
    if kind in ("append", "delete", "move", "same"):  # an edit changes one row: at most one goes
        assert len(inserted) <= 4 * COLS and deleted <= 1


def test_a_splice_that_does_not_fit_is_a_caller_mistake():
    old = _layer(np.zeros((4, COLS)))
    with pytest.raises(ValueError, match="start, deleted"):
        apply_splice(old, 3, 2, b"", COLS)
    with pytest.raises(ValueError, match="inserted"):
        apply_splice(old, 0, 0, b"\0" * 5, COLS)
    with pytest.raises(ValueError, match="data"):
        splice(b"\0" * 8, old, COLS)


def test_nan_rows_compare_by_their_bits():
    old = _layer([[np.nan, 1, 2], [3, 4, 5]])
    assert splice(old, old, COLS) == (2, 0, b"")


class _Recorder:
    """The messages a PairCanvas sends, applied to a view as canvas.js does."""

    def __init__(self, canvas: PairCanvas):
        self.view: dict = {}
        self.sizes: list = []
        canvas.send = self.receive

    def receive(self, content, buffers=None):
        self.sizes.append(sum(len(b) for b in buffers or []))
        self.view = apply_message(self.view, content, list(buffers or []), overlay.COLUMNS)


@pytest.fixture
def panel(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path))
    c = Controller(autosave=False)
    c.load_pair("corridor")
    c.set_method("normalized")
    return CanvasPanel(c)


def test_every_message_takes_the_view_to_the_canvas_state(panel):
    canvas, c = panel.canvas, panel.controller
    rec = _Recorder(canvas)
    canvas._on_custom_msg(canvas, {"type": "hello", "id": 1}, [])  # a view starts: a full message
    assert rec.view["seq"] == canvas.overlay_seq and canvas.ack == 1

    def same():
        want = canvas.overlay_state()
        assert {k: rec.view[k] for k in want} == want

    same()
    panel.all_lines.value = True
    c.click(1, 40.0, 50.0)
    same()
    c.click(2, 42.0, 51.0)
    same()
    c.move_point(3, 1, 100.0, 100.0)
    same()
    c.delete_match(5)
    c.hover(1, 30.0, 30.0)
    c.undo()
    same()
    assert rec.view["F"] is not None and rec.view["all_lines"]
    view, seq = dict(rec.view), rec.view["seq"]
    content, buffers = overlay_message(
        canvas.overlay_state(), canvas.overlay_state(), overlay.COLUMNS, seq=seq + 2, ack=0
    )
    with pytest.raises(ValueError, match="content"):  # a diff on a message the view has not seen
        apply_message(view, content, buffers, overlay.COLUMNS)


def test_an_added_match_sends_one_row_not_the_overlay(panel):
    canvas, c = panel.canvas, panel.controller
    rng = np.random.default_rng(0)
    x1 = rng.uniform(0, 500, (1000, 2))
    c.set_matches(x1, x1 + rng.normal(0, 1, x1.shape))
    c.auto_estimate = False  # the edit's own redraw (the estimate's follows with the new flags)
    panel.all_lines.value = True
    rec = _Recorder(canvas)
    canvas._on_custom_msg(canvas, {"type": "hello", "id": 1}, [])
    full = rec.sizes[-1]
    c.click(1, 10.0, 20.0)
    c.click(2, 11.0, 21.0)
    assert rec.sizes[-1] <= overlay.MARKER_COLS * 4 + 200 < full / 100  # one marker row and a few marks
    assert len(overlay.unpack(rec.view["markers"], overlay.MARKER_COLS)) == 1001
    assert rec.view["bg_lines"] == b""  # the 2,000 lines are drawn in the browser from F


def test_lines_in_canvas_send_f_and_points_not_lines(panel):
    c = panel.controller
    st_ = c.state
    c.select("match", 3)
    c.hover(1, 100.0, 200.0)
    mine = overlay.build_overlay(c, all_lines=True, lines_in_canvas=True)
    assert mine["bg_lines"] == b"" and mine["lines"] == b"" and mine["all_lines"]
    np.testing.assert_allclose(np.reshape(mine["F"], (3, 3)), st_.result.F)
    epi = overlay.unpack(mine["epi"], overlay.EPI_COLS)  # the selected match's two points, no hover
    np.testing.assert_allclose(epi[:, :3], [[1, *st_.x1[3]], [2, *st_.x2[3]]], atol=1e-3)
    np.testing.assert_allclose(epi[:, 3:], [overlay.SELECTED_RGB] * 2, atol=1e-6)
    python = overlay.build_overlay(c, all_lines=True)  # the Python-drawn overlay is unchanged
    assert python["F"] is None and len(overlay.unpack(python["lines"], overlay.LINE_COLS)) == 3
    assert len(overlay.unpack(python["bg_lines"], overlay.LINE_COLS)) > 2 * st_.n_matches - 10


def test_the_layer_widths_have_one_source():
    js = PairCanvas._esm
    assert not re.search(r"\b[A-Z]+_COLS\s*=", js)  # no width written in the JS
    used = set(re.findall(r"COLS\.(\w+)", js))
    assert used and used <= set(overlay.COLUMNS)
    assert PairCanvas().spec["columns"] == overlay.COLUMNS
    with pytest.raises(ValueError, match="layers"):
        PairCanvas().set_overlay(markerz=b"")
    with pytest.raises(ValueError, match="F"):
        PairCanvas().set_overlay(F=[1.0, 2.0])


def test_focus_converts_and_validates(panel):
    canvas, c = panel.canvas, panel.controller
    panel.focus_match(4)
    n, *xy, zoom = canvas.focus_target
    np.testing.assert_allclose(xy, [*c.state.x1[4], *c.state.x2[4]])
    assert zoom == 0 and c.state.selection == ("match", 4) and FOCUS_ZOOM > 1
    c.state.scales = ((0.5, 0.5), (0.25, 0.25))
    panel.focus(99.5, 9.5, 39.5, 3.5, frame="file")
    assert canvas.focus_target[0] == n + 1
    np.testing.assert_allclose(canvas.focus_target[1:5], [49.5, 4.5, 9.5, 0.5])
    for bad in (lambda: panel.focus(0, 0, 0, 0, frame="x"), lambda: canvas.focus(np.nan, 0, 0, 0)):
        with pytest.raises(ValueError):
            bad()
    with pytest.raises(ValueError, match="index"):
        panel.focus_match(10_000)


def test_the_add_mode_and_loupe_toggles_drive_the_canvas(panel):
    assert not panel.canvas.add_mode and not panel.canvas.loupe
    panel.add_mode.value = True
    panel.loupe.value = True
    assert panel.canvas.add_mode and panel.canvas.loupe
    panel.canvas.add_mode = False
    assert not panel.add_mode.value


def test_a_full_message_starts_from_nothing():
    content, buffers = overlay_message(None, PairCanvas().overlay_state(), overlay.COLUMNS, seq=1, ack=0)
    assert content["base"] == FULL and set(content["layers"]) == set(overlay.COLUMNS)
    assert apply_message({"seq": 99}, content, buffers, overlay.COLUMNS)["seq"] == 1
