"""Manifests that cannot hurt: one schema check, ValueError naming the key, paths kept
inside the pair folder, no file's content in a message, bounded sizes, images that are
decompression bombs refused; names made safe for paths."""

import json
import os
import shutil
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import explorer
from explorer.manifest import MAX_DATA_BYTES, MAX_MANIFEST_BYTES, ROLES, role_of
from explorer.pairs import safe_name

ROOT = Path(__file__).resolve().parent.parent
SECRET = "s3cret-line-of-another-file"


def copy_pair(name, dst: Path) -> Path:
    shutil.copytree(ROOT / "sample_pairs" / name, dst)
    return dst


@pytest.fixture
def folder(tmp_path):
    """A copy of the corridor pair."""
    return copy_pair("corridor", tmp_path / "pair")


def edit(folder: Path, change) -> Path:
    path = folder / "manifest.json"
    man = json.loads(path.read_text())
    change(man)
    path.write_text(json.dumps(man).replace('"1e400"', "1e400"))  # "1e400": that number, beyond float64
    return folder


def refused(folder, *words) -> str:
    """The message of the ValueError of loading ``folder`` (its images too); each of
    ``words`` is in it, and no secret."""
    with pytest.raises(ValueError) as info:
        explorer.load_pair(folder).load_images()
    msg = str(info.value)
    for w in words:
        assert w in msg, msg
    assert SECRET not in msg and "root:" not in msg
    return msg


def png_header(w: int, h: int) -> bytes:
    """A PNG file declaring w x h pixels (a few hundred bytes: a decompression bomb's header)."""

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


# ------------------------------------------------------------------ the schema, key by key
def _set(path):
    def change(man):
        *parents, last = path[0]
        obj = man
        for k in parents:
            obj = obj[k]
        obj[last] = path[1]

    return change


SCHEMA = [
    ((("matches", "format"), None), "matches.format"),
    ((("image_sizes",), [["1e400", 512], [512, 512]]), "image_sizes[0][0]"),
    ((("reference",), {"t": [0, 0, "1e400"]}), "reference.t"),
    ((("image_sizes",), [[0, 512], [512, 512]]), "image_sizes[0][0]"),
    ((("image_sizes",), [[512, 512], [512, 100000]]), "image_sizes[1][1]"),
    ((("image_sizes",), [[512.5, 512], [512, 512]]), "image_sizes[0][0]"),
    ((("image_sizes",), [[True, 512], [512, 512]]), "image_sizes[0][0]"),
    ((("image_sizes",), [[512, 512]]), "image_sizes"),
    ((("matches", "labels"), ["tentative", "hand"]), "matches.labels"),
    ((("matches", "labels"), {"one": "plane 1"}), "matches.labels.one"),
    ((("matches", "labels"), {"1": {"meaning": "x", "role": "maybe"}}), "matches.labels.1.role"),
    ((("name",), 123), "name"),
    ((("name",), "../../outside/owned"), "name"),
    ((("name",), "two\nlines"), "name"),
    ((("images",), ["corrA.png"]), "images"),
    ((("images",), "corrA.png"), "images"),
    ((("intrinsics",), {"K1": [[1, 0, 0], [0, 1, 0], [0, 0, 0]]}), "intrinsics.K1"),
    ((("intrinsics",), {"K1": [[1, 0, 0], [0, 1, 0]]}), "intrinsics.K1"),
    ((("reference",), {"planes": [{"n": [0, 0, 1], "d": 1}]}), "reference.planes[0].label"),
    ((("reference",), {"planes": [{"label": 1, "n": [0, 0, 1], "d": 0}]}), "reference.planes[0].d"),
    ((("reference",), {"planes": [{"label": 1, "n": [0, 0, 0], "d": 1}]}), "reference.planes[0].n"),
    ((("reference",), {"planes": {"label": 1}}), "reference.planes"),
    ((("reference",), {"F": "identity"}), "reference.F"),
    ((("reference",), [1, 2]), "reference"),
    ((("validation",), {"file": "corr_pts.txt"}), "validation.format"),
    ((("label_maps",), ["corrA.png"]), "label_maps"),
]


@pytest.mark.parametrize(("change", "key"), SCHEMA, ids=[k for _, k in SCHEMA])
def test_each_schema_error_is_a_value_error_naming_the_key(folder, change, key):
    if change[1] is None:
        edit(folder, lambda m: m["matches"].pop("format"))
    else:
        edit(folder, _set(change))
    assert f": {key}: " in refused(folder)


def test_a_manifest_that_is_not_an_object_or_not_json(folder):
    (folder / "manifest.json").write_text("[1, 2]")
    refused(folder, "manifest: must be a JSON object")
    (folder / "manifest.json").write_text('{"images": NaN}')
    refused(folder, "malformed JSON")
    (folder / "manifest.json").write_bytes(b'{"name": "\xff\xfe"}')
    refused(folder, "not UTF-8")
    for depth in (40, 100_000):  # within the size cap; json itself recurses past ~1000
        (folder / "manifest.json").write_text('{"description": ' + "[" * depth + "]" * depth + "}")
        refused(folder, "nested deeper")


def test_sizes_are_capped_before_reading(folder):
    with open(folder / "manifest.json", "ab") as f:
        f.write(b" " * MAX_MANIFEST_BYTES)
    refused(folder, "manifest.json", "more than")
    edit(copy_pair("corridor", folder.parent / "b"), lambda m: None)
    with open(folder.parent / "b" / "corr_pts.txt", "r+b") as f:  # sparse: nothing is written
        f.truncate(MAX_DATA_BYTES + 1)
    refused(folder.parent / "b", "corr_pts.txt", "more than")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_pipe_as_matches_file_is_refused_without_blocking(folder):
    (folder / "corr_pts.txt").unlink()
    os.mkfifo(folder / "corr_pts.txt")
    refused(folder, "not a regular file")


def test_bad_rows_of_the_matches_file_are_named_without_their_content(folder):
    rows = (folder / "corr_pts.txt").read_text().splitlines()
    (folder / "corr_pts.txt").write_text("\n".join([*rows[:3], f"{SECRET} 1 2 3 4 5 6"]) + "\n")
    refused(folder, "corr_pts.txt", "not a table of numbers", "row 3")
    (folder / "corr_pts.txt").write_text("\n".join([*rows[:3], "1 2 1 3 4 1 -2"]) + "\n")
    refused(folder, "labels must be integers")
    (folder / "corr_pts.txt").write_text("\n".join([*rows[:3], "1 2 1 3 4 1 1.5"]) + "\n")
    refused(folder, "labels must be integers")


def test_a_homogeneous_w_of_zero_is_refused(tmp_path):
    wb = copy_pair("whiteboard", tmp_path / "wb")
    lines = (wb / "WhiteBoard_validation.txt").read_text().splitlines()
    (wb / "WhiteBoard_validation.txt").write_text("\n".join([*lines[:2], "1 2 0 3 4 1"]) + "\n")
    refused(wb, "WhiteBoard_validation.txt", "w is zero")


def test_an_empty_matches_file_is_a_pair_without_matches(folder):
    (folder / "corr_pts.txt").write_text("# no rows\n")
    p = explorer.load_pair(folder)
    assert p.x1.shape == (0, 2) and p.tentative()[0].shape == (0, 2)


# ------------------------------------------------------------------ paths stay inside the folder
PATH_KEYS = [
    (lambda m, v: m["images"].__setitem__(0, v), "images[0]"),
    (lambda m, v: m["matches"].__setitem__("file", v), "matches.file"),
    (lambda m, v: m.__setitem__("validation", {"file": v, "format": "x1 y1 1 x2 y2 1 label"}), "validation.file"),
    (lambda m, v: m.__setitem__("label_maps", ["corrA.png", v]), "label_maps[1]"),
]


@pytest.mark.parametrize(("put", "key"), PATH_KEYS, ids=[k for _, k in PATH_KEYS])
def test_no_manifest_path_leaves_the_pair_folder(folder, put, key):
    outside = folder.parent / "outside.txt"
    outside.write_text(f"{SECRET}\n")
    (folder / "link.txt").symlink_to(outside)
    (folder / "sub").mkdir()
    (folder / "sub" / "up").symlink_to(folder.parent)
    cases = {
        "/etc/passwd": "absolute",
        str(outside): "absolute",
        "../outside.txt": "outside the pair folder",
        "sub/../../outside.txt": "outside the pair folder",
        "link.txt": "outside the pair folder",
        "sub/up/outside.txt": "outside the pair folder",
        "": "non-empty path",
    }
    for value, why in cases.items():
        edit(folder, lambda m, v=value: put(m, v))
        refused(folder, f": {key}: ", why)


def test_a_symlink_inside_the_folder_is_followed(folder):
    (folder / "data").mkdir()
    shutil.move(folder / "corr_pts.txt", folder / "data" / "pts.txt")
    (folder / "corr_pts.txt").symlink_to(Path("data") / "pts.txt")
    p = explorer.load_pair(folder)
    assert len(p.x1) == 106


def test_a_bundled_name_cannot_climb_out_of_sample_pairs(folder, monkeypatch):
    """A name is looked up among the bundled pairs only if it is one of them: a relative path
    from sample_pairs/ to a folder elsewhere is not a bundled pair (nor, from here, a folder)."""
    from explorer.pairs import SAMPLE_DIR

    name = os.path.relpath(folder, SAMPLE_DIR)
    deep = folder.parent / "a" / "b" / "c" / "d" / "e" / "f"
    deep.mkdir(parents=True)
    monkeypatch.chdir(deep)
    assert not (Path(name) / "manifest.json").exists()
    with pytest.raises(ValueError, match="no pair"):
        explorer.load_pair(name)


# ------------------------------------------------------------------ decompression bombs
def test_a_decompression_bomb_is_a_value_error_naming_the_file(folder):
    from PIL import Image

    (folder / "corrA.png").write_bytes(png_header(30000, 30000))
    pair = explorer.load_pair(folder)  # the manifest is fine: the image is read on demand
    for max_size in (None, 1000):
        with pytest.raises(ValueError) as info:
            pair.load_images(max_size=max_size)
        assert "corrA.png" in str(info.value) and "decompression bomb" in str(info.value)
        assert str(2 * Image.MAX_IMAGE_PIXELS) in str(info.value)


def test_an_image_past_pillows_warning_limit_gives_no_warning(tmp_path):
    """100 Mpixel: past Pillow's DecompressionBombWarning (89 Mpixel), under its error; our
    max_pixels refuses it, and no RuntimeWarning escapes."""
    from PIL import Image

    path = tmp_path / "big.png"
    path.write_bytes(png_header(10000, 10000))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(ValueError, match="more than max_pixels"):
            explorer.load_image(path)
        with pytest.raises(ValueError, match="big.png"):  # decoded on request: this one is truncated
            explorer.load_image(path, max_size=100)
    assert not [w for w in seen if issubclass(w.category, Image.DecompressionBombWarning)]


# ------------------------------------------------------------------ roles of labels
def test_role_of_reads_the_meaning_strings_of_old_manifests():
    assert role_of("outlier (wrong match)") == "outlier"
    assert role_of("tentative match (outliers included)") == "tentative"
    assert role_of("tentative match from a feature matcher (may be wrong): estimate from these") == "tentative"
    assert role_of("correspondence annotated by hand on zoomed images (ground truth): score on these") == (
        "ground_truth"
    )
    assert role_of("plane 3") == "plane" and role_of("exact match on plane 1 (floor)") == "plane"
    assert role_of("exact match of a random 3D point") == "inlier"
    assert role_of("something else") == "tentative"
    assert set(ROLES) == {"tentative", "outlier", "inlier", "plane", "ground_truth"}


def test_string_and_explicit_labels_give_the_same_pair(folder):
    explicit = explorer.load_pair(folder)
    edit(
        folder,
        lambda m: m["matches"].__setitem__("labels", {k: v["meaning"] for k, v in m["matches"]["labels"].items()}),
    )
    old = explorer.load_pair(folder)
    assert old.label_roles == explicit.label_roles == {0: "tentative", 1: "ground_truth"}
    assert old.label_meaning == explicit.label_meaning


def test_each_role_selects_its_rows():
    uni = explorer.load_pair("unihouse")
    x1, _ = uni.tentative()
    assert len(x1) == len(uni.x1) == 2084  # outliers included: a user's tentative matches
    assert uni.ground_truth_matches()[0].shape == (0, 2)
    assert np.array_equal(uni.inlier_mask(), uni.labels != 0)
    cor = explorer.load_pair("corridor")
    assert len(cor.tentative()[0]) == 93 and np.array_equal(cor.ground_truth_matches()[0], cor.matches(1)[0])
    assert cor.inlier_mask() is None and cor.score_matches()[2] == "the 13 hand-annotated matches"
    assert explorer.load_pair("fountain").score_matches() is None
    sub = cor.select(cor.tentative_mask())
    assert len(sub.x1) == 93 and set(sub.labels) == {0} and sub.label_roles == cor.label_roles
    with pytest.raises(ValueError, match="mask"):
        cor.select(np.ones(3, bool))


def test_a_label_without_a_meaning_is_tentative(folder):
    edit(folder, lambda m: m["matches"]["labels"].pop("1"))
    p = explorer.load_pair(folder)
    assert len(p.tentative()[0]) == 106 and p.score_matches() is None


# ------------------------------------------------------------------ hypothesis: only ValueError escapes
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=16,
)
KEYS = [
    ("name",),
    ("images",),
    ("images", 0),
    ("image_sizes",),
    ("image_sizes", 1),
    ("image_sizes", 0, 0),
    ("image_size",),
    ("intrinsics",),
    ("intrinsics", "K1"),
    ("intrinsics", "K2", 2),
    ("reference",),
    ("reference", "F"),
    ("reference", "t"),
    ("reference", "planes"),
    ("reference", "planes", 0),
    ("reference", "planes", 0, "label"),
    ("reference", "planes", 0, "n"),
    ("reference", "planes", 0, "d"),
    ("matches",),
    ("matches", "file"),
    ("matches", "format"),
    ("matches", "labels"),
    ("matches", "labels", "1"),
    ("matches", "labels", "1", "role"),
    ("validation",),
    ("label_maps",),
    ("label_maps", 1),
]


@pytest.fixture(scope="module")
def rich(tmp_path_factory):
    """synthetic_corridor (intrinsics, planes, label maps) with a validation file too."""
    folder = copy_pair("synthetic_corridor", tmp_path_factory.mktemp("fuzz") / "pair")
    man = json.loads((folder / "manifest.json").read_text())
    man["validation"] = {"file": "corridor_matches.txt", "format": "x1 y1 1 x2 y2 1 label"}
    return folder, man


def _put(man: dict, key: tuple, value):
    obj = man
    for k in key[:-1]:
        try:
            obj = obj[k]
        except (KeyError, IndexError, TypeError):
            break
    if isinstance(obj, dict):
        obj[key[-1] if isinstance(key[-1], str) else str(key[-1])] = value
    elif isinstance(obj, list) and isinstance(key[-1], int) and key[-1] < len(obj):
        obj[key[-1]] = value


def _use(folder):
    try:
        pair = explorer.load_pair(folder)
        pair.load_images()
        pair.load_label_maps()
        pair.plane_homographies()
        pair.tentative(), pair.score_matches(), pair.inlier_mask()
    except (ValueError, OSError):
        pass


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(KEYS), value=JSON)
def test_fuzz_any_value_at_any_key_raises_only_value_error(rich, key, value):
    folder, base = rich
    man = json.loads(json.dumps(base))
    _put(man, key, value)
    (folder / "manifest.json").write_text(json.dumps(man))
    _use(folder)


@pytest.mark.slow
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_fuzz_any_bytes_as_manifest_or_matches_raise_only_value_error(rich, data):
    folder, base = rich
    (folder / "manifest.json").write_bytes(data)
    _use(folder)
    (folder / "manifest.json").write_text(json.dumps(base))
    backup = (folder / "corridor_matches.txt").read_bytes()
    try:
        (folder / "corridor_matches.txt").write_bytes(data)
        _use(folder)
    finally:
        (folder / "corridor_matches.txt").write_bytes(backup)


# ------------------------------------------------------------------ names used in paths
def test_safe_name():
    assert safe_name("../../outside/owned") == "outside_owned"
    assert safe_name("corridor") == "corridor" and safe_name("user pair") == "user_pair"
    assert safe_name("") == safe_name("...") == safe_name("/") == "pair"
    assert safe_name(".hidden") == "hidden" and safe_name("a" * 300) == "a" * 100
    assert safe_name(None, "x") == "None" and safe_name("", "x") == "x"


@given(st.text())
def test_safe_name_always_names_one_file_of_the_folder(name):
    s = safe_name(name)
    assert s and len(s) <= 100 and s[0] not in "._" and all(c.isascii() and (c.isalnum() or c in "_.-") for c in s)
    folder = Path("/exports")
    assert (folder / f"{s}_reconstruction.ply").parent == folder and (folder / s).resolve().parent == folder


def test_export_paths_stay_in_the_chosen_folder(tmp_path):
    from explorer.app.scene3d import export_path

    out = tmp_path / "exports"
    assert export_path(out, "../../outside/owned", "ply") == out / "outside_owned_reconstruction.ply"
    assert export_path(out, "", "colmap") == out / "pair_reconstruction_colmap"
    assert export_path("  ", "corridor", "glb") == Path("exports") / "corridor_reconstruction.glb"
    out.mkdir()
    (out / "corridor_reconstruction_colmap").symlink_to(tmp_path)
    with pytest.raises(ValueError, match="folder: .* outside"):
        export_path(out, "corridor", "colmap")


@pytest.mark.slow
def test_the_export_button_writes_inside_the_folder_whatever_the_pair_name(tmp_path):
    from explorer.app import ExplorerApp

    app = ExplorerApp("synthetic_points", session_path=tmp_path / "s.json", autosave=False)
    app.state.pair_name = "../../outside/owned"
    assert app.scene3d.reconstruct(wait=True)
    chosen = tmp_path / "a" / "b" / "exports"
    app.export_panel.folder.value = str(chosen)
    app.export_panel.buttons["ply"].click()
    assert "wrote" in app.scene3d.export_status
    assert [p.name for p in chosen.iterdir()] == ["outside_owned_reconstruction.ply"]
    assert not (tmp_path / "a" / "outside").exists() and not (tmp_path / "outside").exists()
