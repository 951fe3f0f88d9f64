"""The match inspector, auto-matching that adds, the layout and the planes playback, without a
browser: the table's residuals, sorting, filter and pages; a row's click selects and centres;
"delete outliers" and "delete residual > x" are one undoable edit each; auto-matching keeps the
hand-picked matches (duplicates not added twice); the images' column holds the planes player;
after Grow the view is at the end, the timeline is marked by plane and next / previous plane
seek to their starts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.app.controller import Controller
from explorer.app.inspector import MatchInspector
from explorer.app.match_rows import appended


@pytest.fixture(autouse=True)
def _store(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "sessions"))


def _corridor():
    c = Controller(autosave=False)
    assert c.load_pair("corridor")
    c.flush()
    assert c.state.result, c.state.status
    return c


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from explorer.app import ExplorerApp

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EXPLORER_SESSION_DIR", str(tmp_path_factory.mktemp("sessions")))
        a = ExplorerApp("corridor", autosave=False)
    a.controller.flush()
    return a


rows = st.lists(st.tuples(*[st.integers(0, 3)] * 4), max_size=12)


@settings(max_examples=60, deadline=None)
@given(old=rows, new=rows)
def test_appended_keeps_the_old_rows_and_adds_each_new_row_once(old, new):
    o = np.array(old, float).reshape(-1, 4)
    n = np.array(new, float).reshape(-1, 4)
    a, b = appended(o[:, :2], o[:, 2:], n[:, :2], n[:, 2:])
    got = np.hstack([a, b])
    np.testing.assert_array_equal(got[: len(o)], o)  # the user's rows untouched, their duplicates too
    added = [tuple(r) for r in got[len(o) :]]
    assert len(set(added)) == len(added)  # no new row twice
    assert set(added) == {tuple(r) for r in n} - {tuple(r) for r in o}


def test_auto_match_adds_to_hand_picked_matches_and_undo_removes_them():
    c = _corridor()
    hand = (np.array([[10.5, 20.25], [30.0, 40.0]]), np.array([[12.0, 21.0], [33.0, 41.0]]))
    c.set_matches(*hand)
    assert c.auto_match("orb")
    n = c.state.n_matches
    assert n > 100
    np.testing.assert_array_equal(c.state.x1[:2], hand[0])  # kept, first
    np.testing.assert_array_equal(c.state.x2[:2], hand[1])
    assert "new added to the 2 there" in c.state.status
    assert c.auto_match("orb")  # the same matches again: nothing duplicated
    assert c.state.n_matches == n and "0 new added" in c.state.status
    c.undo()
    c.undo()
    np.testing.assert_array_equal(c.state.x1, hand[0])
    assert c.auto_match("orb", replace=True)  # asked for: replaced, one undo brings them back
    assert c.state.n_matches == n - 2 and "2 replaced" in c.state.status
    c.undo()
    np.testing.assert_array_equal(c.state.x1, hand[0])


def test_the_apps_match_button_adds(app):
    c = app.controller
    n = c.state.n_matches
    c.set_matches(np.array([[5.0, 6.0]]), np.array([[7.0, 8.0]]))
    assert not app.match_panel.replace.value
    app.match_panel.matcher.value = "orb"
    app.match_panel._points()
    assert c.state.n_matches > 100 and np.array_equal(c.state.x1[0], [5.0, 6.0])
    c.undo()
    c.undo()
    assert c.state.n_matches == n


def test_the_table_has_the_residuals_and_inlier_flags_of_the_estimate():
    c = _corridor()
    ins = MatchInspector(c)
    res, inl = c.point_residuals()
    t = ins.table()
    assert t.shape == (c.state.n_matches, 7)
    np.testing.assert_array_equal(t[:, 0], np.arange(len(t)))
    np.testing.assert_allclose(t[:, 1], res)
    np.testing.assert_array_equal(t[:, 2], inl.astype(float))
    np.testing.assert_array_equal(t[:, 3:5], c.state.x1)
    np.testing.assert_array_equal(t[:, 5:7], c.state.x2)
    ins.sort("residual")
    r = ins.table()[ins.order(), 1]
    assert np.all(np.diff(r) >= 0)
    ins.sort("residual")  # again: descending
    assert ins.descending and ins.page_rows()[0, 1] == res.max()
    ins.sort("x2")
    assert not ins.descending and np.all(np.diff(ins.table()[ins.order(), 5]) >= 0)
    with pytest.raises(ValueError, match="column"):
        ins.sort("nope")


def test_filter_and_pages():
    c = _corridor()
    res, _ = c.point_residuals()
    ins = MatchInspector(c, page_size=10)
    assert ins.n_pages == -(-len(res) // 10) and len(ins.page_rows()) == 10
    ins.goto(99)
    assert ins.page == ins.n_pages - 1 and len(ins.page_rows()) == len(res) - 10 * (ins.n_pages - 1)
    ins.set_filter(1.0)
    assert ins.n_shown == int((res >= 1.0).sum()) and np.all(ins.table()[ins.order(), 1] >= 1.0)
    assert ins.page == 0 or ins.page < ins.n_pages  # the page stays in range
    ins.set_filter(0.5, 2.0)
    assert ins.n_shown == int(((res >= 0.5) & (res <= 2.0)).sum())
    for bad in ((-1, 2), (3, 1), (float("nan"), 1)):
        with pytest.raises(ValueError, match="low, high"):
            ins.set_filter(*bad)


def test_many_rows_send_one_page():
    c = _corridor()
    rng = np.random.default_rng(1)
    x1 = rng.uniform(0, 500, (2500, 2))
    c.set_matches(x1, x1 + rng.normal(0, 1, x1.shape))
    c.flush()
    ins = MatchInspector(c)
    ins.sort("residual")
    assert ins.n_shown == 2500 and ins.n_pages == 25 and ins.page_rows().shape == (100, 7)


def test_a_rows_click_selects_it_and_centres_both_images():
    c = _corridor()
    seen = []
    ins = MatchInspector(c, focus=lambda *xy: seen.append(xy))
    ins.click(7)
    assert c.state.selection == ("match", 7) and ins.selected() == 7
    assert seen == [(*c.state.x1[7], *c.state.x2[7])]
    assert "match 7" in c.state.status and "residual" in c.state.status
    ins.click(10_000)
    assert c.state.selection == ("match", 7) and "no match 10000" in c.state.status
    ins.page_size = 10
    c.select("match", 57)  # selected elsewhere (in the images): the table turns to its page
    assert ins.page == 5 and 57 in ins.page_rows()[:, 0]


def test_delete_outliers_is_one_edit_and_undo_restores_it():
    c = _corridor()
    x1, res_inl = c.state.x1, c.point_residuals()
    inl = res_inl[1]
    assert 0 < (~inl).sum() < len(inl)
    ins = MatchInspector(c)
    before = c.state.revision
    assert ins.delete_outliers() == int((~inl).sum())
    assert c.state.revision == before + 1  # one edit
    np.testing.assert_array_equal(c.state.x1, x1[inl])
    assert "deleted (the outliers" in c.state.status
    c.undo()
    np.testing.assert_array_equal(c.state.x1, x1)


def test_delete_residual_above_is_one_edit_and_checks_its_threshold():
    c = _corridor()
    x1, (res, _) = c.state.x1, c.point_residuals()
    ins = MatchInspector(c, threshold=1.0)
    assert ins.delete_above() == int((res > 1.0).sum()) > 0
    np.testing.assert_array_equal(c.state.x1, x1[res <= 1.0])
    c.undo()
    np.testing.assert_array_equal(c.state.x1, x1)
    for bad in (-1.0, float("nan"), "x"):
        assert c.delete_residual_above(bad) == 0
        assert c.state.status.startswith("threshold:") and len(c.state.x1) == len(x1)
    c.flush()
    assert c.delete_residual_above(1e9) == 0 and c.state.status.startswith("no matches to delete")


def test_no_estimate_no_deletion():
    c = _corridor()
    c.set_matches(c.state.x1[:3], c.state.x2[:3])
    c.flush()
    assert not c.state.result
    assert c.delete_outliers() == 0 and "cannot delete the outliers" in c.state.status
    assert c.state.n_matches == 3
    t = MatchInspector(c).table()
    assert np.all(np.isnan(t[:, 1])) and np.all(t[:, 2] == -1)
    assert c.delete_outliers("bogus") == 0 and c.state.status.startswith("kind:")


def _with_segments():
    """The corridor under H (LMedS) with four segment matches: three on H, one far off."""
    c = _corridor()
    c.set_method("lmeds", "homography")
    c.flush()
    H = c.state.result.H
    a = np.array([[100.0, 100, 200, 110], [150, 300, 250, 320], [300, 100, 320, 250], [50, 400, 120, 450]])
    ends = np.c_[a.reshape(-1, 2), np.ones(8)] @ H.T
    b = (ends[:, :2] / ends[:, 2:]).reshape(-1, 4)
    b[3] += 40.0
    for s1, s2 in zip(a, b, strict=True):
        c.add_segment(s1, s2)
    c.flush()
    return c


def test_segments_table_and_deletion_under_a_homography():
    c = _with_segments()
    ins = MatchInspector(c, kind="segment")
    t = ins.table()
    assert t.shape == (4, 11) and np.all(np.isfinite(t[:, 1]))
    assert np.argmax(t[:, 1]) == 3
    seen = []
    ins.focus = lambda *xy: seen.append(xy)
    ins.click(2)
    assert c.state.selection == ("segment", 2)
    np.testing.assert_allclose(seen[0], [*c.state.s1[2].reshape(2, 2).mean(0), *c.state.s2[2].reshape(2, 2).mean(0)])
    s1 = c.state.s1
    assert ins.delete_above(10.0) == 1
    np.testing.assert_array_equal(c.state.s1, s1[:3])
    c.undo()
    np.testing.assert_array_equal(c.state.s1, s1)
    c.set_method("usac", "fundamental")
    c.flush()
    assert np.all(np.isnan(ins.table()[:, 1]))  # F gives segments no residual
    assert c.delete_outliers("segment") == 0 and "under a homography only" in c.state.status


def test_the_panel_drives_the_inspector(app):
    panel = app.inspector_panel
    c = app.controller
    c.start_empty(with_pair_matches=True)
    c.flush()
    focused = []
    app.canvas.focus = lambda *xy: focused.append(xy)  # the canvas's focus, when it has one
    try:
        panel.table._on_custom_msg(panel.table, {"type": "row", "index": 4}, [])
        assert c.state.selection == ("match", 4) and panel.table.selected == 4 and len(focused) == 1
    finally:
        del app.canvas.focus
    panel.table._on_custom_msg(panel.table, {"type": "row", "index": 5}, [])  # the canvas's own focus
    assert c.state.selection == ("match", 5)
    x1, x2 = c.state.x1[5], c.state.x2[5]  # both images centred on match 5, in the shown images' pixels
    assert app.canvas.focus_target[1:5] == [float(x1[0]), float(x1[1]), float(x2[0]), float(x2[1])]
    panel.table._on_custom_msg(panel.table, {"type": "sort", "column": "residual"}, [])
    panel.table._on_custom_msg(panel.table, {"type": "sort", "column": "residual"}, [])
    res, inl = c.point_residuals()
    assert panel.table.sort_by == "residual" and panel.table.descending
    assert panel.table.rows[0][1] == pytest.approx(res.max(), abs=0.01) and len(panel.table.rows) == 100
    panel.high.value = "2"
    assert f'data-shown="{int((res <= 2).sum())}"' in panel.pages.value
    panel.high.value = "abc"
    assert c.state.status.startswith("residual filter:")
    panel.high.value = ""
    n = c.state.n_matches
    next(b for b in _buttons(panel) if "ex-delete-outliers" in b._dom_classes).click()
    assert c.state.n_matches == int(inl.sum()) < n
    assert f'data-total="{c.state.n_matches}"' in panel.pages.value
    app.edit_panel.undo.click()
    assert c.state.n_matches == n


def _buttons(widget):
    import ipywidgets as w

    if isinstance(widget, w.Button):
        yield widget
    for child in getattr(widget, "children", ()):
        yield from _buttons(child)


def test_the_layout_keeps_the_images_and_the_player_together(app):
    images, controls = app.children[0].children
    assert app.canvas_panel in images.children and app.planes_panel.player in images.children
    assert app.planes_panel.player not in app.planes_panel.children
    panels = [acc.children[0] for acc in controls.children]
    assert panels == [app.edit_panel, app.estimator_panel, app.match_panel, app.inspector_panel]
    assert all(acc.selected_index == 0 for acc in controls.children)  # open, each one collapsible
    assert controls.layout.overflow == "auto" and controls.layout.max_height
    assert app.children[1] is app.views


def test_after_grow_the_view_is_at_the_end_and_plays_by_plane(app):
    pl = app.planes_panel.planes
    app.controller.start_empty(with_pair_matches=True)
    app.controller.flush()
    assert pl.grow(), pl.status
    app.jobs.wait(120)
    g = pl.growth
    assert g is not None and pl.k == pl.n_events and "shown at the end" in pl.status
    assert f'data-k="{pl.n_events}"' in app.planes_panel.event.value
    marks = pl.plane_marks()
    assert [m["label"] for m in sorted(marks, key=lambda m: m["label"])] == [p.label for p in g.planes]
    for m in marks:
        assert 0 <= m["start"] <= m["grown"] <= m["accepted"] <= pl.n_events
        assert g.events[m["accepted"] - 1].kind == "plane" and g.events[m["accepted"] - 1].plane == m["label"]
        if m["start"]:
            assert g.events[m["start"] - 1].kind == "hypothesis"
    assert f'data-marks="{len(marks)}"' in app.planes_panel.timeline.value
    assert app.planes_panel.timeline.value.count('class="ex-mark"') == len(marks)
    pl.to_start()
    pl.next_plane()
    assert pl.k == marks[0]["start"]
    pl.next_plane()
    assert pl.k == (marks[1]["start"] if len(marks) > 1 else pl.n_events)
    pl.previous_plane()
    assert pl.k == marks[0]["start"]
    pl.previous_plane()
    assert pl.k == 0
    assert 'data-k="0"' in app.planes_panel.timeline.value
