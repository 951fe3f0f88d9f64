"""Issue 13, "Every failure shown" and "Numbers that agree", without a browser: every callback
and job reports its exception (status line + traceback in the error log), matchers that fail
are reported, bad files never raise out of an action; the estimator panel's RMS says its set
and agrees with the Compare tab's, the 7-point solutions can be chosen, the anchors'
degeneracy warnings are shown, the histogram has counts and says its clipping."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_usac import _plane_scene

import explorer
from explorer.app import errors
from explorer.app.controller import Controller
from explorer.app.jobs import JobRunner
from explorer.app.panels import EstimatorPanel, StatusLine, button, histogram_counts, histogram_svg
from explorer.synthetic import random_scene

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def sessions(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(tmp_path / "sessions"))
    return tmp_path / "sessions"


@pytest.fixture
def ctl():
    c = Controller(autosave=False)
    assert c.load_pair("corridor")
    return c


@pytest.fixture
def app():
    from explorer.app import ExplorerApp

    a = ExplorerApp("corridor", autosave=False, max_size=256)
    yield a
    a.close_all()


def _boom(*_args, **_kwargs):
    raise TypeError("boom: a bug, not the user's mistake")


def _shows_error(status_line, state, where: str, text: str) -> None:
    """The status says ``where`` failed with ``text``; the log holds its traceback, open-able."""
    assert f"{where} failed" in state.status and text in state.status
    assert "ex-status-error" in status_line.text._dom_classes
    log = status_line.error_log.latest
    assert log["where"] == where and "Traceback (most recent call last)" in log["traceback"]
    assert text in log["traceback"]
    assert '<details class="ex-log">' in status_line.errors.value and "ex-traceback" in status_line.errors.value
    assert status_line.errors.layout.display == ""


# ----------------------------------------------------------------- every failure shown
def test_a_bug_in_an_estimator_is_an_error_with_its_traceback_not_quiet_text(app, monkeypatch):
    """The controller caught TypeError as if it were a bad option: the bug became status text."""
    assert app.status_line.errors.layout.display == "none"  # no error yet: no log shown
    monkeypatch.setattr(explorer, "estimate_fundamental", _boom)
    app.controller.set_method("normalized")
    r = app.state.result
    assert not r and "TypeError: boom" in r.reason
    _shows_error(app.status_line, app.state, "estimate (normalized)", "boom")
    assert 'data-success="0"' in app.estimator_panel.result.value


def test_a_button_callback_that_raises_is_reported_to_its_app(app):
    b = button("Broken", "ex-broken", lambda: 1 / 0, state=app.state)
    b.click()
    _shows_error(app.status_line, app.state, "Broken", "ZeroDivisionError")
    app.controller.click(1, 10, 10)  # the next action's sentence replaces it; the log keeps it
    assert "ex-status-error" not in app.status_line.text._dom_classes and len(app.controller.log.entries) == 1


def test_a_button_without_a_state_reports_to_the_live_apps_or_raises_without_one(app, monkeypatch):
    b = button("Orphan", "ex-orphan", lambda: {}["missing"])  # as the other views make theirs
    b.click()
    assert "Orphan failed: KeyError" in app.state.status
    monkeypatch.setattr(errors, "_LOGS", errors.weakref.WeakKeyDictionary())  # a script: no app
    with pytest.raises(KeyError):
        errors.guarded(lambda: {}["missing"], "orphan")()


def test_a_canvas_event_that_raises_is_reported(app, monkeypatch):
    monkeypatch.setattr(app.controller, "click", _boom)
    app.canvas._on_custom_msg(None, {"type": "click", "side": 1, "x": 10.0, "y": 20.0, "id": 3}, [])
    _shows_error(app.status_line, app.state, "canvas event", "boom")


def test_a_panel_observer_that_raises_is_reported(app, monkeypatch):
    monkeypatch.setattr(app.controller, "set_method", _boom)
    app.estimator_panel.method.value = "eigen"
    _shows_error(app.status_line, app.state, "method", "boom")


def test_a_job_and_its_done_callback_report_their_exceptions(app):
    runner = app.jobs
    assert runner.report == app.controller.report  # wired when the app gives the controller its runner

    def broken(progress, cancel):
        raise RuntimeError("the job broke")

    out = []
    assert runner.start("broken job", broken, out.append)
    runner.wait(10)
    assert not out[0] and "RuntimeError: the job broke" in out[0].reason
    _shows_error(app.status_line, app.state, "broken job", "the job broke")
    assert runner.start("fine job", lambda p, c: 42, lambda _r: _boom())
    runner.wait(10)
    _shows_error(app.status_line, app.state, "fine job (showing its result)", "boom")
    assert len(app.controller.log.entries) == 2


def test_a_runner_without_an_app_prints_the_traceback(monkeypatch, capsys):
    monkeypatch.setattr(errors, "_LOGS", errors.weakref.WeakKeyDictionary())
    runner, out = JobRunner(), []
    runner.start("alone", lambda p, c: 1 / 0, out.append)
    runner.wait(10)
    assert not out[0] and "ZeroDivisionError" in capsys.readouterr().err


def test_a_status_view_that_fails_is_logged_once_not_in_a_loop(ctl, monkeypatch):
    line = StatusLine(ctl.state)
    monkeypatch.setattr(line, "_show", _boom)  # bound before: patch the handler it observes
    ctl.state.observe(errors.guarded(_boom, "the status line", ctl.state), "status")
    ctl.state.status = "something"
    assert len(ctl.log.entries) == 1 and "the status line failed" in ctl.state.status


def test_a_matcher_that_fails_at_run_time_is_reported(ctl, monkeypatch):
    import cv2

    from explorer.matching import available_matchers

    assert available_matchers()["orb"][0]  # probed and cached before it breaks

    def broken(*_a, **_k):
        raise cv2.error("OpenCV(5.1.0) orb.cpp: the detector broke")

    monkeypatch.setattr(cv2, "ORB_create", broken)
    n = ctl.state.n_matches
    assert not ctl.auto_match("orb")
    assert "matching (orb) failed: error: OpenCV(5.1.0) orb.cpp" in ctl.state.status
    assert "Traceback" in ctl.log.latest["traceback"] and ctl.state.n_matches == n


def test_an_unavailable_matcher_says_why_in_the_panel_and_the_status(ctl, monkeypatch):
    import cv2

    from explorer.app.panels import MatchPanel
    from explorer.matching import available_matchers

    monkeypatch.delattr(cv2, "AKAZE_create", raising=False)  # OpenCV 5: in the contrib module
    monkeypatch.delattr(cv2, "xfeatures2d", raising=False)
    try:
        ok, why = available_matchers(refresh=True)["akaze"]
        assert not ok and "AKAZE" in why and "AttributeError" in why
        panel = MatchPanel(ctl)
        assert ("akaze (unavailable)", "akaze") in panel.matcher.options
        panel.matcher.value = "akaze"
        assert "AKAZE" in panel.note.value
        assert not ctl.auto_match("akaze") and ctl.state.status == why
    finally:
        monkeypatch.undo()
        available_matchers(refresh=True)


def _pair_variant(tmp_path, name, change) -> Path:
    d = tmp_path / name
    shutil.copytree(ROOT / "sample_pairs" / "corridor", d)
    manifest = json.loads((d / "manifest.json").read_text())
    change(manifest, d)
    (d / "manifest.json").write_text(json.dumps(manifest))
    return d


BAD_PAIRS = {
    "images of the wrong type": (lambda m, d: m.__setitem__("images", 5), "images"),
    "missing images": (lambda m, d: m.__setitem__("images", ["x.png", "y.png"]), "x.png"),
    "sizes of the wrong type": (lambda m, d: m.__setitem__("image_sizes", "big"), "image_sizes"),
    "no matches object": (lambda m, d: m.__setitem__("matches", None), "matches"),
    "a missing matches file": (lambda m, d: m["matches"].__setitem__("file", "nope.txt"), "nope.txt"),
    "a matches file of words": (lambda m, d: (d / "corr_pts.txt").write_text("a b c\n1 2\n"), "corr_pts.txt"),
    "NaN matches": (lambda m, d: (d / "corr_pts.txt").write_text("nan 1 1 2 3 1 0\n" * 10), "NaN"),
    "a bad K": (lambda m, d: m.__setitem__("intrinsics", {"K1": "x"}), "intrinsics.K1"),
    "a bad reference F": (lambda m, d: m.__setitem__("reference", {"F": [[1, 2], [3]]}), "reference.F"),
    "a truncated image": (
        lambda m, d: (d / "corrA.png").write_bytes((d / "corrA.png").read_bytes()[:200]),
        "corrA.png",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_PAIRS))
def test_a_bad_pair_folder_is_a_status_naming_the_key_never_an_exception(ctl, tmp_path, case):
    change, named = BAD_PAIRS[case]
    n = ctl.state.n_matches
    assert not ctl.load_pair(str(_pair_variant(tmp_path, "pair", change)))
    assert named in ctl.state.status and ctl.state.pair_name == "corridor" and ctl.state.n_matches == n
    assert not ctl.log.entries  # a bad file is the user's problem, said plainly: not an error of the app


BAD_SESSIONS = {
    "a folder": (None, "not a regular file"),
    "binary bytes": (b"\x00\xff" * 100, "not UTF-8"),
    "UTF-16": ("{}".encode("utf-16"), "not UTF-8"),
    "deep nesting": (b'{"a":' * 50_000, "nested too deeply"),
    "a session without its pair": (
        json.dumps({"format": "explorer-session", "version": 1, "matches": {"x1": "s", "x2": 5}}).encode(),
        "pair",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_SESSIONS))
def test_a_bad_session_file_is_a_status_never_an_exception(ctl, tmp_path, case):
    content, said = BAD_SESSIONS[case]
    path = tmp_path / "s.json"
    path.mkdir() if content is None else path.write_bytes(content)
    assert not ctl.open_session(path)
    assert said in ctl.state.status and "nothing was loaded" in ctl.state.status and not ctl.log.entries


def test_save_as_into_a_folder_or_nowhere_is_a_status(ctl, tmp_path):
    (tmp_path / "folder").mkdir()
    assert ctl.save_session_as(str(tmp_path / "folder")) is None and "is a folder" in ctl.state.status
    assert ctl.save_session_as("/proc/no/such/place.json") is None and "cannot save" in ctl.state.status


# ----------------------------------------------------------------- numbers that agree
def _data(html: str, name: str) -> float:
    return float(re.search(rf'data-{name}="([^"]+)"', html).group(1))


def test_the_panel_rms_says_its_set_and_agrees_with_the_compare_tab(ctl):
    """LMedS: 0.27 px over its inliers, 2.08 px over all 106 matches -- Table 1's number."""
    from explorer.app.compare import MethodComparison

    ctl.set_method("lmeds")
    panel = EstimatorPanel(ctl)
    html, r = panel.result.value, ctl.state.result
    n = ctl.state.n_matches
    assert f"RMS over the <b>{r.n_inliers}</b> inliers" in html and f"over all {n} matches" in html
    rms_in, rms_all = _data(html, "rms"), _data(html, "rms-all")
    assert rms_in == pytest.approx(r.rms, abs=1e-6) and rms_all > 3 * rms_in
    cmp = MethodComparison(ctl, JobRunner())
    assert cmp.run(["lmeds", "normalized"], n_samples=200, wait=True)
    assert cmp.result.row("lmeds").rms == pytest.approx(rms_all, abs=1e-6)
    assert "| RMS, all matches |" in cmp.table1.splitlines()[0]
    ctl.set_method("normalized")  # all inliers: one RMS, said so
    html = panel.result.value
    assert f"RMS over all {n} matches (all inliers)" in html
    assert cmp.result.row("normalized").rms == pytest.approx(_data(html, "rms-all"), abs=1e-6)


def _seven_matches_with_three_solutions():
    for seed in range(200):
        sc = random_scene(7, rng=np.random.default_rng(seed))
        r = explorer.estimate_fundamental(sc.x1, sc.x2, "seven_point", rng=0)
        if r and len(r.solutions) == 3:
            return sc.x1, sc.x2
    raise AssertionError("no 7-point configuration with 3 real solutions in 200 seeds")


def test_the_seven_point_solutions_can_be_chosen(ctl):
    x1, x2 = _seven_matches_with_three_solutions()
    ctl.set_method("seven_point")
    ctl.set_matches(x1, x2)
    panel = EstimatorPanel(ctl)
    best = ctl.state.result
    assert panel.solution.layout.display == "" and len(panel.solution.options) == 3
    assert panel.solution.value == ctl.solution_index()
    other = next(k for k in range(3) if k != ctl.solution_index())
    panel.solution.value = other
    r = ctl.state.result
    G = best.solutions[other]
    assert min(np.linalg.norm(r.F - G), np.linalg.norm(r.F + G)) < 1e-12 and ctl.solution_index() == other
    np.testing.assert_allclose(r.residuals, explorer.symmetric_residuals(G, x1, x2))
    assert _data(panel.result.value, "rms") == pytest.approx(r.rms, abs=1e-6)
    assert f"RMS {ctl.solution_rms()[other]:.3f} px" in panel.solution.options[other][0]
    assert not ctl.choose_solution(3) and "no solution 3" in ctl.state.status
    ctl.set_method("normalized")  # one solution: no selector
    assert panel.solution.layout.display == "none"
    sc = random_scene(40, rng=np.random.default_rng(1), noise=0.5)
    ctl.set_matches(sc.x1, sc.x2)
    changes = []
    panel.solution.observe(changes.append, ["options", "value"])
    for method in ("eigen", "normalized", "linear"):  # new results of one F each: nothing to send
        ctl.set_method(method)
        assert ctl.state.result and len(ctl.solution_rms()) == 1
    assert changes == [] and panel.solution.options == () and panel.solution.layout.display == "none"


@pytest.mark.parametrize("method", ["opencv_8point", "opencv_magsac", "kornia_ransac", "normalized"])
def test_the_degeneracy_warning_is_shown_for_the_anchor_methods_too(ctl, method):
    """90 % of the matches on one plane: each method's result warns that F rests on the few
    matches off it, or (a robust method whose inliers are the plane) fails saying F is not
    determined; the panel shows either."""
    warned = 0
    for seed in (1, 2, 3, 4):
        x1, x2, _labels, _sc = _plane_scene(np.random.default_rng(seed), share_plane=0.9, outliers=0.0)
        ctl.set_method(method)
        ctl.set_matches(x1, x2)
        html, r = EstimatorPanel(ctl).result.value, ctl.state.result
        if r:
            assert any("one homography explains" in w for w in r.warnings), (seed, r)
            assert '<div class="ex-warning">&#9888; one homography explains' in html
            warned += 1
        else:
            assert "one homography explains" in r.reason and "not determined" in r.reason, (seed, r)
            assert 'data-success="0"' in html and "one homography explains" in html
    assert warned >= 2


def test_the_histogram_has_counts_and_says_its_clipping(ctl):
    ctl.set_method("lmeds")
    res, inl = ctl.point_residuals()
    svg = histogram_svg(res, inl)
    top = float(np.quantile(res, 0.98))
    ins = [int(v) for v in re.search(r'data-inliers="([^"]+)"', svg).group(1).split(",")]
    outs = [int(v) for v in re.search(r'data-outliers="([^"]+)"', svg).group(1).split(",")]
    assert sum(ins) == inl.sum() and sum(outs) == (~inl).sum()
    clipped = int((res > top).sum())
    assert clipped > 0 and f'data-clipped="{clipped}"' in svg
    assert f"range 0-{top:.2f} px (the 98th percentile)" in svg
    assert f"the {clipped} larger ones (up to {res.max():.1f} px) are counted in the last bin" in svg
    assert f">{max(a + b for a, b in zip(ins, outs))}</text>" in svg  # the tallest bar's count
    assert "<title>" in svg  # each bar's counts in its tooltip


@settings(max_examples=60, deadline=None)
@given(
    r=st.lists(st.floats(0, 1e6, allow_nan=False), min_size=1, max_size=80),
    seed=st.integers(0, 2**31 - 1),
)
def test_histogram_counts_sum_to_n_over_a_positive_range(r, seed):
    r = np.asarray(r)
    inl = np.random.default_rng(seed).random(len(r)) < 0.7
    edges, hi, ho, clipped = histogram_counts(r, inl)
    assert hi.sum() == inl.sum() and ho.sum() == (~inl).sum()
    assert edges[0] == 0 and edges[-1] > 0 and np.all(np.isfinite(edges)) and np.all(np.diff(edges) > 0)
    assert clipped == int((r > edges[-1]).sum())
