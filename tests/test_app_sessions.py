"""The app's sessions lose nothing (issue 10): one autosave per pair identity, restored on
loading the pair, versions, Open and Save as that never redirect the autosave, own pairs that
keep their images, checked files, and a SIGKILL loop during autosave. Everything goes
through the Controller with autosave on and the store in a temporary folder."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from explorer.app.controller import Controller, parse_options
from explorer.app.session import SessionError, parse_session, read_session


@pytest.fixture
def store(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "store"
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(root))
    return root


def loaded(pair="corridor", **kw) -> Controller:
    c = Controller(**kw)
    assert c.load_pair(pair), c.state.status
    return c


def add_matches(c: Controller, k: int, start: float = 5.0) -> None:
    """k matches by two clicks each."""
    for i in range(k):
        c.click(1, start + 7 * i, 30.0)
        c.click(2, start + 7 * i + 1, 31.0)


def saved_matches(path) -> np.ndarray:
    """The matches x1 (N, 2) of a session file, read as plain JSON."""
    return np.asarray(json.loads(Path(path).read_text())["matches"]["x1"], float).reshape(-1, 2)


def files_of(folder: Path) -> dict:
    """{relative path: bytes} of every file under ``folder``."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def write_pngs(folder: Path, names, rng) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for n in names:
        p = folder / n
        Image.fromarray(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)).save(p)
        out.append(p)
    return out


# ------------------------------------------------------------ the three losses
@pytest.mark.slow
def test_loading_a_pair_restores_its_autosave_and_two_clicks_keep_it(store):
    """Loss 1: Load pair > corridor then two clicks wiped a session of 1,107 matches."""
    c = loaded()
    add_matches(c, 3)
    c.draw_segment(1, 10, 10, 90, 40)
    c.draw_segment(2, 12, 11, 95, 42)
    before = c.state.x1.copy()
    assert c.state.n_matches == 109 and c.state.n_segments == 1
    assert c.load_pair("corridor")  # the same app: Load pair > corridor
    state = c.state
    assert state.status.startswith("restored autosave of corridor from ")
    assert "109 matches, 1 segments" in state.status
    np.testing.assert_allclose(state.x1, before)
    c.click(1, 300.0, 300.0)
    c.click(2, 301.0, 302.0)
    fresh = loaded()  # a new kernel
    assert fresh.state.n_matches == 110 and fresh.state.n_segments == 1
    np.testing.assert_allclose(fresh.state.x1[:109], before)
    assert "restored autosave of corridor" in fresh.state.status


@pytest.mark.slow
def test_open_and_save_as_never_redirect_the_autosave_of_another_pair(store, tmp_path):
    """Loss 2: after Open or Save, loading whiteboard and clicking once wrote into corridor.json."""
    c = loaded()
    add_matches(c, 1)
    mine = tmp_path / "mine.json"
    assert c.save_session_as(str(mine)) == mine
    assert c.open_session_from(str(mine))
    add_matches(c, 1, start=200)
    before, saved = files_of(store), mine.read_bytes()
    assert before
    assert c.load_pair("whiteboard")
    c.click(1, 50, 60)
    c.click(2, 52, 61)
    assert mine.read_bytes() == saved
    after = files_of(store)
    assert {k: after.get(k) for k in before} == before  # corridor's files untouched
    assert len(saved_matches(store / "whiteboard" / "current.json")) == c.state.n_matches
    # an own pair (two image files) does not write there either
    a, b = write_pngs(tmp_path / "own", ["a.png", "b.png"], np.random.default_rng(0))
    assert c.load_pair((a, b))
    add_matches(c, 1)
    assert mine.read_bytes() == saved and {k: files_of(store).get(k) for k in before} == before
    assert c.state.pair_name == "a.png + b.png"


@pytest.mark.slow
def test_open_of_a_smaller_file_keeps_the_autosave_restorable_and_the_file_untouched(store, tmp_path):
    """Loss 3: opening a 50-match file copied it over corridor's autosave of 109."""
    c = loaded()
    add_matches(c, 3)
    assert c.state.n_matches == 109
    data = c.session_dict()
    data["matches"] = {k: v[:50] for k, v in data["matches"].items()}
    fifty = tmp_path / "fifty.json"
    fifty.write_text(json.dumps(data))
    saved = fifty.read_bytes()
    assert c.open_session_from(str(fifty)) and c.state.n_matches == 50  # as the panel's Open
    add_matches(c, 2, start=300)
    assert fifty.read_bytes() == saved  # the opened file is never an autosave target
    kept = [v for v in c.session_versions() if v.reason == "before-open"]
    assert [v.n_matches for v in kept] == [109]
    assert c.restore_version(kept[0].id) and c.state.n_matches == 109
    assert loaded().state.n_matches == 109  # and that is what a new kernel restores
    c.undo()  # restoring a version is one undoable edit
    assert c.state.n_matches == 52


def test_two_own_pairs_autosave_to_two_places(store, tmp_path):
    """Loss 4a: every own pair autosaved to the same user_pair.json."""
    rng = np.random.default_rng(1)
    first = write_pngs(tmp_path / "p", ["IMG_1.png", "IMG_2.png"], rng)
    second = write_pngs(tmp_path / "q", ["IMG_3.png", "IMG_4.png"], rng)
    c = loaded(tuple(first))
    add_matches(c, 1, start=3)
    before = files_of(store)
    assert c.load_pair(tuple(second))
    add_matches(c, 2, start=10)
    after = files_of(store)
    assert {k: after.get(k) for k in before} == before  # the first pair's autosave is untouched
    currents = sorted(store.glob("sha256-*/current.json"))
    assert sorted(len(saved_matches(p)) for p in currents) == [1, 2]
    again = loaded(tuple(first))
    assert again.state.n_matches == 1 and "restored autosave of IMG_1.png + IMG_2.png" in again.state.status
    assert (c.state.pair_name, again.state.pair_name) == ("IMG_3.png + IMG_4.png", "IMG_1.png + IMG_2.png")


def test_own_pair_images_survive_deletion_of_the_originals(store, tmp_path):
    """Loss 4b: sessions pointed at /tmp/explorer-upload-* copies, gone after a reboot (an
    upload through the panel: test_the_session_widgets_drive_the_controller)."""
    folder = tmp_path / "upload"
    a, b = write_pngs(folder, ["left.png", "right.png"], np.random.default_rng(2))
    pixels = [np.asarray(Image.open(p)) for p in (a, b)]
    c = loaded((a, b))
    add_matches(c, 2, start=4)
    copy = c.save_session_as(str(tmp_path / "mine.json"))
    shutil.rmtree(folder)  # the originals are gone (a reboot wiped /tmp)
    record = json.loads(copy.read_text())["pair"]
    assert all(Path(p).is_file() and Path(p).is_relative_to(store) for p in record["images"])
    by_file = Controller()
    assert by_file.open_session(copy), by_file.state.status  # Open finds the stored images
    assert by_file.state.pair_name == "left.png + right.png" and by_file.state.n_matches == 2
    np.testing.assert_array_equal(by_file.state.image1, pixels[0])
    np.testing.assert_array_equal(by_file.state.image2, pixels[1])
    by_name = Controller()
    assert by_name.load_pair(c.source.identity), by_name.state.status  # the store knows the pair
    assert by_name.state.pair_name == "left.png + right.png" and by_name.state.n_matches == 2


def test_a_moved_store_still_finds_its_images_and_long_names_stay_readable(store, tmp_path, monkeypatch):
    names = ["a" * 200 + ".png", "b" * 200 + ".png"]
    a, b = write_pngs(tmp_path / "orig", names, np.random.default_rng(4))
    c = loaded((a, b))
    add_matches(c, 1)
    copy = c.save_session_as(str(tmp_path / "mine.json"))
    assert read_session(copy).pair["name"] == c.state.pair_name  # cut to what a file may hold
    moved = tmp_path / "moved"
    shutil.move(store, moved)
    shutil.rmtree(tmp_path / "orig")
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(moved))
    other = Controller()
    assert other.open_session(copy), other.state.status
    assert other.state.n_matches == 1 and other.source.images[0].startswith(str(moved))


@pytest.mark.slow
def test_opening_the_autosave_file_itself_restores_it(store):
    c = loaded()
    add_matches(c, 2)
    path, before = c.autosave_path(), c.autosave_path().read_bytes()
    other = loaded("whiteboard")
    assert other.open_session(path) and other.state.pair_name == "corridor" and other.state.n_matches == 108
    assert "restored autosave of corridor" in other.state.status and path.read_bytes() == before


@pytest.mark.slow
def test_versions_rotate_and_every_one_is_a_complete_session(store):
    """Loss 5a: the .bak was a non-atomic copy; now a history of atomically written versions."""
    c = loaded()
    c.store.version_interval = 0.0  # a version on every autosave
    add_matches(c, 15)  # 30 autosaves
    vs = c.session_versions()
    assert len(vs) == c.store.history == 20
    assert [v.saved_ns for v in vs] == sorted((v.saved_ns for v in vs), reverse=True)
    for v in vs:
        content = c.store.read_version("corridor", v.id)
        assert (len(content.x1), len(content.s1)) == (v.n_matches, v.n_segments)
    assert vs[0].n_matches == 121 and f"{vs[0].n_matches} matches, 0 segments" in vs[0].label
    assert not list(store.rglob(".*.tmp")) and not list(store.rglob("*.bak"))


def test_save_as_refuses_to_overwrite_and_keeps_the_autosave_target(store, tmp_path):
    """Loss 5b: "Save as" overwrote any file, and became the autosave target."""
    c = loaded()
    precious = tmp_path / "precious.json"
    precious.write_text("my notes")
    assert c.save_session_as(str(precious)) is None
    assert "exists" in c.state.status and precious.read_text() == "my notes"
    assert c.save_session_as(str(precious), overwrite=True) == precious
    assert json.loads(precious.read_text())["pair"]["name"] == "corridor"
    written = precious.read_bytes()
    add_matches(c, 1)
    assert precious.read_bytes() == written
    assert len(saved_matches(store / "corridor" / "current.json")) == 107


# ------------------------------------------------------------- the actions
def test_start_empty_is_undoable_and_keeps_the_previous_session(store):
    c = loaded()
    add_matches(c, 2)
    assert c.start_empty() and c.state.n_matches == 0 and c.state.n_segments == 0
    assert [v.n_matches for v in c.session_versions() if v.reason == "before-start-empty"] == [108]
    assert loaded().state.n_matches == 0  # the autosave follows the working session
    c.undo()
    assert c.state.n_matches == 108
    assert c.start_empty(with_pair_matches=True) and c.state.n_matches == 106
    assert sorted(v.n_matches for v in c.session_versions() if v.reason == "before-start-empty") == [108, 108]


def test_a_pending_autosave_is_written_before_another_pair_loads(store, monkeypatch):
    """In a kernel the autosave runs 0.25 s after the edit; loading a pair first writes it."""
    import asyncio

    from explorer.app import jobs as jobs_module

    loop = asyncio.new_event_loop()  # never run: the scheduled autosave waits there
    monkeypatch.setattr(jobs_module, "kernel_loop", lambda: loop)
    try:
        c = loaded()
        with c.deferring():
            add_matches(c, 1)
        assert c.autosave_path() is not None and not c.autosave_path().exists()
        assert c.load_pair("corridor") and c.state.n_matches == 107
    finally:
        loop.close()


@pytest.mark.slow
def test_open_loads_the_pair_of_the_file_and_refuses_one_that_cannot_be_found(store, tmp_path):
    c = loaded("whiteboard")
    add_matches(c, 1)
    white = c.save_session_as(str(tmp_path / "white.json"))
    c.load_pair("corridor")
    add_matches(c, 1)
    corridor = files_of(store / "corridor")
    assert c.open_session(white) and c.state.pair_name == "whiteboard"
    assert c.state.n_matches == len(saved_matches(white))
    assert files_of(store / "corridor") == corridor
    data = json.loads(white.read_text())
    data["pair"] = {"name": "gone.png + gone2.png", "identity": "sha256-" + "0" * 64, "kind": "images",
                    "images": [str(tmp_path / "gone.png"), str(tmp_path / "gone2.png")]}  # fmt: skip
    lost = tmp_path / "lost.json"
    lost.write_text(json.dumps(data))
    n = c.state.n_matches
    assert not c.open_session(lost)
    assert "cannot be found" in c.state.status and "gone.png" in c.state.status
    assert c.state.pair_name == "whiteboard" and c.state.n_matches == n


def test_a_version_1_file_of_the_old_layout_opens(store, tmp_path):
    c = loaded()
    old = c.session_dict()
    old["version"] = 1
    old["pair"] = {"name": "corridor", "folder": "/somewhere/sample_pairs/corridor"}
    old["matches"] = {k: v[:20] for k, v in old["matches"].items()}
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    assert c.open_session(path) and c.state.n_matches == 20


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda d: d["settings"].update(options=[1, 2]), "settings.options"),
        (lambda d: d["settings"].update(options="threshold=1"), "settings.options"),
        (lambda d: d["settings"].update(method=5), "settings.method"),
        (lambda d: d["settings"].update(model="xyz"), "settings.model"),
        (lambda d: d["settings"].update(method="dlt"), "settings.method"),
        (lambda d: d.update(version=999), "version: 999 is newer"),
        (lambda d: d.update(version="1"), "version"),
        (lambda d: d.pop("version"), "version: missing"),
        (lambda d: d["settings"].update(options={"rng": 1}), "settings.options: 'rng'"),
        (lambda d: d["matches"].update(x1=[[1, 2], [3]]), "matches.x1"),
        (lambda d: d["matches"]["x1"][0].__setitem__(0, 10**400), "matches.x1"),
        (lambda d: d["matches"].update(x1=d["matches"]["x1"][:3]), "matches.x2"),
        (lambda d: d["matches"]["x2"][0].__setitem__(0, float("nan")), "matches.x2"),
        (lambda d: d["segments"].update(s1=[[1, 2, 3]]), "segments.s1"),
        (lambda d: d.pop("pair"), "pair: missing"),
        (lambda d: d["pair"].update(name=123), "pair.name"),
        (lambda d: d["pair"].update(identity="../../etc"), "pair.identity"),
    ],
)
@pytest.mark.slow
def test_a_bad_session_file_changes_nothing_and_names_the_key(store, tmp_path, change, key):
    c = loaded()
    add_matches(c, 1)
    data = c.session_dict()
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    autosave = c.autosave_path().read_bytes()
    n, method = c.state.n_matches, c.state.method
    assert not c.open_session(path)
    assert key in c.state.status and "nothing was loaded" in c.state.status
    assert (c.state.n_matches, c.state.method) == (n, method)
    assert c.autosave_path().read_bytes() == autosave


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@pytest.fixture(scope="module")
def good_session() -> dict:
    c = Controller(autosave=False)  # the store is neither read nor written
    assert c.load_pair("corridor")
    c.set_matches(c.state.x1[:12], c.state.x2[:12])
    c.add_segment((1, 2, 3, 4), (5, 6, 7, 8))
    return c.session_dict()


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.lists(st.sampled_from(["pair", "matches", "segments", "settings", "x1", "s2", "options",
                                      "method", "model", "version", "name", "identity", "kind", "images", 0]),
                     min_size=1, max_size=3), value=JSON)  # fmt: skip
def test_any_change_to_a_session_is_read_or_refused_with_a_session_error(good_session, path, value):
    data = json.loads(json.dumps(good_session))
    node = data
    for key in path[:-1]:
        node = node.get(key) if isinstance(node, dict) else (node[key] if isinstance(node, list) and node else None)
        if not isinstance(node, (dict, list)):
            return
    if isinstance(node, dict):
        node[path[-1]] = value
    elif node:
        node[0] = value
    try:
        content = parse_session(json.dumps(data), "fuzzed.json")
    except SessionError as exc:
        assert str(exc).startswith(("session file fuzzed.json", "fuzzed.json is not"))
        return
    assert content.x1.shape == (len(content.x2), 2) and content.s1.shape == (len(content.s2), 4)
    assert np.isfinite(content.x1).all() and isinstance(content.options, dict)


def test_files_that_are_not_sessions_are_refused_without_reading_them(store, tmp_path):
    from explorer.app.session import MAX_SESSION_BYTES

    c = loaded()
    for path, why in [
        ("/dev/zero", "not a regular file"),
        (tmp_path, "not a regular file"),
        (tmp_path / "missing.json", "cannot read"),
    ]:
        assert not c.open_session(path) and why in c.state.status
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as f:
        f.truncate(MAX_SESSION_BYTES + 1)  # sparse: refused by its size, never read
    assert not c.open_session(huge) and f"more than the {MAX_SESSION_BYTES}" in c.state.status
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(SessionError, match="nested too deeply"):
        read_session(deep)
    for text, why in [("[1, 2]", "not an explorer session"), ('{"format": "explorer-session", "x', "corrupt")]:
        deep.write_text(text)
        assert not c.open_session(deep) and why in c.state.status
    assert c.state.n_matches == 106


def test_an_unreadable_autosave_is_kept_aside_not_written_over(store):
    loaded()  # makes nothing: no autosave yet
    folder = store / "corridor"
    folder.mkdir(parents=True)
    (folder / "current.json").write_text('{"format": "explorer-session", "matches": ')  # damaged by hand
    c = loaded()
    assert "could not be read" in c.state.status and c.state.n_matches == 106
    aside = list(folder.glob("current.unreadable-*.json"))
    assert len(aside) == 1 and aside[0].read_text().endswith('"matches": ')
    add_matches(c, 1)
    assert len(read_session(folder / "current.json").x1) == 107 and aside[0].exists()


def test_stale_temp_files_are_removed_on_the_next_write(store):
    from explorer.app.session_store import STALE_TMP_AGE

    c = loaded()
    add_matches(c, 1)
    folder = store / "corridor"
    stale, fresh = folder / ".current.json.dead.tmp", folder / ".current.json.live.tmp"
    for p in (stale, fresh):
        p.write_text("{")
    old = time.time() - 2 * STALE_TMP_AGE
    os.utime(stale, (old, old))
    add_matches(c, 1)
    assert not stale.exists() and fresh.exists()  # a young one may be another process's write


def test_load_pair_reports_bad_files_and_never_raises(store, tmp_path, monkeypatch):
    c = loaded()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    text = tmp_path / "a.png"
    text.write_text("not an image")
    for spec in [bad, (text, text), ("/dev/zero", "/dev/zero"), "no_such_pair", ("a",)]:
        assert not c.load_pair(spec), spec
        assert c.state.status and c.state.pair_name == "corridor"

    def bomb(*_a, **_k):
        raise Image.DecompressionBombError("30000 x 30000 pixels")

    monkeypatch.setattr("explorer.pairs.Pair.load_images", bomb)
    assert not c.load_pair("whiteboard")
    assert "DecompressionBombError: 30000 x 30000 pixels" in c.state.status and c.state.pair_name == "corridor"


def test_an_option_json_cannot_hold_does_not_stop_the_autosave(store):
    c = loaded()
    assert c.set_options_text("s={2, 1}, n=b'x'")
    add_matches(c, 1)
    saved = json.loads(c.autosave_path().read_text())
    assert len(saved["matches"]["x1"]) == 107 and saved["settings"]["options"] == {"s": [1, 2], "n": "b'x'"}


def test_parse_options_is_bounded():
    with pytest.raises(ValueError, match="options"):
        parse_options("a=" + "1+" * 100_000 + "1")
    with pytest.raises(ValueError, match="longer than"):
        parse_options("a=" + "1+" * 600 + "1")
    assert parse_options("loss='a,b', w=[1, (2, 3)], d={'k': 1}, t=1e-3") == {
        "loss": "a,b",
        "w": [1, (2, 3)],
        "d": {"k": 1},
        "t": 1e-3,
    }


def widget_of(box, cls: str):
    """The widget of CSS class ``cls`` inside ``box`` (depth first)."""
    for child in getattr(box, "children", ()):
        if cls in getattr(child, "_dom_classes", ()):
            return child
        found = widget_of(child, cls)
        if found is not None:
            return found
    return None


@pytest.mark.slow
def test_the_session_widgets_drive_the_controller(store, tmp_path):
    from explorer.app.session_panel import SessionBox

    c = loaded()
    c.store.version_interval = 0.0
    box = SessionBox(c)
    add_matches(c, 2)
    assert box.versions.options[0][1] == c.session_versions()[0].id and not box.restore.disabled
    oldest = box.versions.options[-1][1]
    box.versions.value = oldest
    box.restore.click()
    assert c.state.n_matches == c.store.read_version("corridor", oldest).x1.shape[0]
    box.path.value = str(tmp_path / "copy.json")
    save = widget_of(box, "ex-save")
    save.click()
    assert (tmp_path / "copy.json").is_file()
    add_matches(c, 1)
    save.click()  # a second Save as onto it is refused without the box ticked
    assert "exists" in c.state.status
    box.overwrite.value = True
    save.click()
    assert len(read_session(tmp_path / "copy.json").x1) == c.state.n_matches and not box.overwrite.value
    a, b = write_pngs(tmp_path / "up", ["u1.png", "u2.png"], np.random.default_rng(3))
    uploaded = [{"name": p.name, "content": memoryview(p.read_bytes())} for p in (a, b)]
    box._uploaded(SimpleNamespace(new=tuple(uploaded)))  # what FileUpload's observer gets
    assert c.state.pair_name == "u1.png + u2.png" and c.source.images[0].startswith(str(store / "images"))
    assert box.versions.options == () and box.restore.disabled
    add_matches(c, 1)  # its first autosave: the own pair joins the pair picker
    assert ("u1.png + u2.png (own)", c.source.identity) in box.pairs.options
    assert box.pairs.value == c.source.identity
    box.pairs.value = "corridor"
    widget_of(box, "ex-load").click()
    assert c.state.pair_name == "corridor" and box.pairs.value == "corridor"
    box.pairs.value = c.store.own_pairs()[0][0]
    widget_of(box, "ex-load").click()
    assert c.state.pair_name == "u1.png + u2.png" and c.state.n_matches == 1


# ------------------------------------------------------- SIGKILL during autosave
CHILD = """
import sys
from explorer.app.controller import Controller
c = Controller()
c.auto_estimate = False
c.store.version_interval = 0.0  # every save also writes and rotates a version
assert c.load_pair("corridor", with_matches=False), c.state.status
k = c.state.n_matches
print(f"start {k}", flush=True)
while True:
    c.add_match((float(k), 0.5), (float(k), 1.5))
    print(f"ack {k}", flush=True)
    k += 1
"""


def _run_until_killed(env, delay: float, deadline: float) -> list[str]:
    """Start the child, SIGKILL it ``delay`` s after it said "start"; its output lines."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    lines: list[str] = []
    started = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line.strip())
            started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    ok = started.wait(max(1.0, deadline - time.monotonic()))
    if ok:
        time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    reader.join(10)
    err = proc.stderr.read()
    proc.stderr.close()
    assert ok and lines[0].startswith("start"), f"the child did not start: {err[-2000:]}"
    return lines


@pytest.mark.slow
def test_sigkill_during_autosave_never_loses_an_acknowledged_edit(store):
    rng = np.random.default_rng(2024)
    env = dict(os.environ, EXPLORER_SESSION_DIR=str(store))
    deadline = time.monotonic() + 240  # a bound on the whole loop, never on one step
    kills, acked, last = 0, 0, -1
    for _ in range(40):
        lines = _run_until_killed(env, float(rng.uniform(0.0, 0.2)), deadline)
        kills += 1
        start = int(lines[0].split()[1])
        assert start == last + 1  # the restored autosave holds every edit acknowledged before
        acks = [int(x.split()[1]) for x in lines[1:] if x.startswith("ack")]
        acked += len(acks)
        last = acks[-1] if acks else last
        current = read_session(store / "corridor" / "current.json") if last >= 0 else None
        if current is not None:
            ids = current.x1[:, 0]
            np.testing.assert_array_equal(ids, np.arange(len(ids)))  # no edit missing in between
            assert len(ids) >= last + 1
            last = len(ids) - 1  # an edit saved but killed before its ack is kept too
        for v in (store / "corridor" / "versions").glob("*.json"):
            read_session(v)  # complete: never a partial file under a final name
        assert time.monotonic() < deadline, f"the loop ran out of time after {kills} kills"
    left = len(list(store.rglob(".*.tmp")))  # temp files of writes a kill cut short
    print(
        f"\n{kills} SIGKILLs, {acked} acknowledged edits, 0 lost; {last + 1} in the final autosave; {left} temp files"
    )
    assert kills == 40 and acked > 0
