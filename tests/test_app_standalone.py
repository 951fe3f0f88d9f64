"""Own pairs and the user's workspace (issue 13): the pair words of ``explorer lab`` and
``explorer app``, the workspace (copies of the notebooks, never the package's folder), the
generated app notebook, exports outside the package, the drop zone's transfer of two images
into an own pair, and the pair picker listing own pairs by name as soon as they are opened.
The browser side is tests/browser/test_app_standalone_browser.py."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from explorer.app.controller import Controller
from explorer.app.drop import INVITE, DropZone
from explorer.app.pair_args import pair_spec
from explorer.app.workspace import (
    NOTEBOOK_DIR,
    PACKAGE_DIR,
    app_notebook,
    app_source,
    copy_notebooks,
    default_workspace,
    inside_package,
)

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def store(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "store"
    monkeypatch.setenv("EXPLORER_SESSION_DIR", str(root))
    return root


def write_pngs(folder: Path, names, rng, size=(48, 64)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for n in names:
        Image.fromarray(rng.integers(0, 255, (*size, 3), dtype=np.uint8)).save(folder / n)
        out.append(folder / n)
    return out


# ------------------------------------------------------------------ the pair words
def test_pair_words_name_a_pair_a_folder_or_two_images(tmp_path):
    a, b = write_pngs(tmp_path / "two", ["b_right.png", "a_left.png"], np.random.default_rng(0))
    assert pair_spec([]) == "corridor" and pair_spec(["unihouse"]) == "unihouse"
    assert pair_spec([str(a), str(b)]) == (str(a.resolve()), str(b.resolve()))  # in the order given
    assert pair_spec([str(tmp_path / "two")]) == (str(b.resolve()), str(a.resolve()))  # a folder: by name
    (tmp_path / "two" / "notes.txt").write_text("not an image")
    assert len(pair_spec([str(tmp_path / "two")])) == 2  # other files do not count
    assert pair_spec([str(ROOT / "sample_pairs" / "corridor")]) == str((ROOT / "sample_pairs" / "corridor").resolve())


@pytest.mark.parametrize(
    ("words", "said"),
    [
        (["{d}/a.png", "{d}/missing.png"], "image2: no such image file"),
        (["{d}/missing.png", "{d}/a.png"], "image1: no such image file"),
        (["{d}"], "3 images"),
        (["{d}/empty"], "0 images"),
        (["{d}/a.png"], "is one image"),
        (["nowhere"], "no pair 'nowhere'"),
        (["{d}/a.png", "{d}/b.png", "{d}/c.png"], "got 3 arguments"),
    ],
)
def test_pair_words_that_name_no_pair_are_refused_naming_the_argument(tmp_path, words, said):
    write_pngs(tmp_path, ["a.png", "b.png", "c.png"], np.random.default_rng(1))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=said):
        pair_spec([w.format(d=tmp_path) for w in words])


# ------------------------------------------------------------------ the workspace
def test_the_workspace_is_in_the_current_folder_or_home_never_the_package(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_workspace(tmp_path) == tmp_path / "explorer-workspace"
    for inside in (NOTEBOOK_DIR, PACKAGE_DIR, PACKAGE_DIR / "app"):
        assert inside_package(inside)
        assert default_workspace(inside) == tmp_path / "home" / "explorer"
    assert not inside_package(tmp_path) and not inside_package(ROOT)


def test_the_workspace_gets_copies_of_the_notebooks_and_keeps_the_users_edits(tmp_path):
    ws = tmp_path / "ws"
    made = copy_notebooks(ws)
    names = sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))
    assert sorted(p.name for p in made) == names and "01_explorer.ipynb" in names
    assert (ws / "01_explorer.ipynb").read_bytes() == (NOTEBOOK_DIR / "01_explorer.ipynb").read_bytes()
    (ws / "01_explorer.ipynb").write_text("my edits")
    assert copy_notebooks(ws) == [] and (ws / "01_explorer.ipynb").read_text() == "my edits"


@settings(max_examples=30, deadline=None)
@given(st.text(min_size=1, max_size=40).filter(lambda s: "\x00" not in s), st.text(min_size=1, max_size=40))
def test_the_app_cell_opens_exactly_the_given_pair(a, b):
    """Any path text (quotes, backslashes, newlines) is passed as itself, never as code."""
    for spec, expected in (((a, b), (a, b)), (a, a)):
        tree = ast.parse(app_source(spec))
        call = tree.body[1].value
        assert isinstance(call, ast.Call) and call.func.id == "ExplorerApp"
        assert ast.literal_eval(call.args[0]) == expected


def test_the_app_notebook_has_the_cell_and_its_outputs():
    nb = app_notebook(("x.png", "y.png"), outputs=[{"output_type": "stream", "name": "stdout", "text": "hi"}])
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) == 1 and "ExplorerApp(('x.png', 'y.png'))" in code[0].source and code[0].outputs
    assert [c.cell_type for c in app_notebook("corridor", intro=False).cells] == ["code"]


def test_exports_default_to_the_working_folder_never_into_the_package(tmp_path, monkeypatch):
    from explorer.app.export_panel import default_folder

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    assert default_folder() == tmp_path / "exports"
    monkeypatch.chdir(NOTEBOOK_DIR)  # a notebook opened from the package's own folder
    assert default_folder() == tmp_path / "home" / "explorer" / "exports"
    assert not inside_package(default_folder())


# ------------------------------------------------------------------ the drop zone
def drop(zone: DropZone, files, chunk: int = 1000, drop_id: int = 1) -> None:
    """What drop.js sends for a drop of ``files`` (name, bytes): begin, chunks, end."""
    zone._on_custom_msg(zone, {"type": "begin", "id": drop_id, "names": [n for n, _ in files],
                               "sizes": [len(b) for _, b in files]}, [])  # fmt: skip
    if len(files) != 2:
        return
    for k, (_n, data) in enumerate(files):
        for off in range(0, len(data), chunk):
            msg = {"type": "chunk", "id": drop_id, "file": k, "offset": off}
            zone._on_custom_msg(zone, msg, [memoryview(data[off : off + chunk])])
    zone._on_custom_msg(zone, {"type": "end", "id": drop_id}, [])


def test_two_dropped_images_become_an_own_pair_named_after_them(store, tmp_path):
    from explorer.app.session_panel import SessionBox

    c = Controller()
    assert c.load_pair("corridor")
    zone, box = DropZone(c), SessionBox(c)
    assert zone.pair_name == "corridor" and zone.message == INVITE
    a, b = write_pngs(tmp_path / "d", ["left.png", "right.png"], np.random.default_rng(2))
    drop(zone, [(p.name, p.read_bytes()) for p in (a, b)], chunk=777)
    assert c.state.pair_name == "left.png + right.png" and zone.pair_name == "left.png + right.png"
    assert c.state.image_sizes == ((64, 48), (64, 48)) and not zone.busy
    assert [Path(p).read_bytes() for p in c.source.images] == [a.read_bytes(), b.read_bytes()]
    assert all(Path(p).parent == store / "images" for p in c.source.images)  # content-addressed copies
    # the picker lists it by name at once, before any edit autosaves it, and reopens it
    assert ("left.png + right.png (own)", c.source.identity) in box.pairs.options
    assert box.pairs.value == c.source.identity
    identity = c.source.identity
    assert c.load_pair("corridor") and c.load_pair(identity), c.state.status
    assert c.state.pair_name == "left.png + right.png" and c.state.image_sizes == ((64, 48), (64, 48))


def test_a_drop_that_is_no_pair_is_said_never_raised(store, tmp_path):
    c = Controller()
    assert c.load_pair("corridor")
    zone = DropZone(c)
    a, b, third = write_pngs(tmp_path, ["a.png", "b.png", "c.png"], np.random.default_rng(4))
    drop(zone, [(p.name, p.read_bytes()) for p in (a, b, third)])
    assert "drop two images at once (got 3 files)" in zone.message and c.state.pair_name == "corridor"
    drop(zone, [("a.png", a.read_bytes()), ("notes.png", b"plain text, no image")], drop_id=2)
    assert c.state.pair_name == "corridor" and not zone.busy
    assert zone.message == c.state.status and zone.message != INVITE
    assert list((store / "images").glob("*")) == []  # the upload's copies are removed again
    data = a.read_bytes()
    zone._on_custom_msg(zone, {"type": "begin", "id": 3, "names": ["a.png", "b.png"], "sizes": [len(data)] * 2}, [])
    zone._on_custom_msg(zone, {"type": "chunk", "id": 3, "file": 0, "offset": 10}, [memoryview(data[10:])])
    assert "out of order" in zone.message and not zone.busy
    zone._on_custom_msg(zone, {"type": "end", "id": 3}, [])  # the broken transfer was dropped
    zone._on_custom_msg(zone, {"type": "begin", "id": 4, "names": ["a"], "sizes": "x"}, [])
    assert "malformed" in zone.message
    assert c.state.pair_name == "corridor"


def test_an_image_too_large_is_refused_before_its_bytes(store, monkeypatch):
    import explorer.app.drop as drop_module

    monkeypatch.setattr(drop_module, "MAX_IMAGE_BYTES", 100)
    c = Controller()
    assert c.load_pair("corridor")
    zone = DropZone(c)
    zone._on_custom_msg(zone, {"type": "begin", "id": 1, "names": ["a.png", "b.png"], "sizes": [50, 101]}, [])
    assert "b.png has 101 bytes, more than 100" in zone.message and zone._transfer is None


def test_an_own_folder_pair_joins_the_picker_when_opened(store):
    from explorer.app.session_panel import SessionBox

    c = Controller()
    assert c.load_pair(str(ROOT / "sample_pairs" / "corridor")) and c.source.kind == "bundled"
    records = [json.loads(p.read_text()) for p in store.glob("sha256-*/pair.json")]
    assert records == []  # a bundled pair is not an own pair, even by its folder
    assert c.load_pair((str(ROOT / "sample_pairs" / "corridor" / "corrA.png"),) * 2)
    assert (c.source.identity, "corrA.png + corrA.png") in c.store.own_pairs()
    assert ("corrA.png + corrA.png (own)", c.source.identity) in SessionBox(c).pairs.options
