"""Fuzzing what reads and writes files: matches (exact atomic round trip; arbitrary bytes),
pair manifests, the app's session files and images. A reader either returns valid content
or raises ValueError (OSError for a file the system cannot read). See the coverage table in
tests/test_fuzz.py."""

import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fuzz_strategies import assert_finite, fuzz, reads
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.app.session import parse_session, read_session
from explorer.pipeline import reconstruct_pair

any_float = st.floats(allow_nan=False, allow_infinity=False)  # subnormals and 1e308 included
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=12),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)
json_safe = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**53), 2**53) | any_float | st.text(max_size=12),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=3),
    max_leaves=8,
)


def _tmpdir():
    return Path(tempfile.mkdtemp(prefix="fuzz-io-"))


@st.composite
def match_content(draw):
    n = draw(st.integers(0, 12))
    m = draw(st.integers(0, 5))
    out = {}
    if n or draw(st.booleans()):
        out["x1"] = draw(arrays(np.float64, (n, 2), elements=any_float))
        out["x2"] = draw(arrays(np.float64, (n, 2), elements=any_float))
        out["labels"] = draw(arrays(np.int64, n, elements=st.integers(-(2**31), 2**31)))
        out["scores"] = draw(arrays(np.float64, n, elements=st.floats(allow_infinity=False)))
    if m or draw(st.booleans()):
        out["s1"] = draw(arrays(np.float64, (m, 4), elements=any_float))
        out["s2"] = draw(arrays(np.float64, (m, 4), elements=any_float))
        out["segment_scores"] = draw(arrays(np.float64, m, elements=st.floats(allow_infinity=False)))
    out["meta"] = draw(st.dictionaries(st.text(max_size=8), json_safe, max_size=3))
    return out


@pytest.mark.slow
@fuzz(40)
@given(content=match_content(), suffix=st.sampled_from(explorer.matches_io.SUFFIXES))
def test_matches_round_trip_exactly_and_atomically(content, suffix):
    folder = _tmpdir()
    try:
        path = explorer.save_matches(folder / f"m{suffix}", **content)
        assert sorted(os.listdir(folder)) == [path.name]  # no temporary file left behind
        back = explorer.load_matches(path)
        assert back["meta"] == content["meta"]
        for key, val in content.items():
            if key == "meta" or (key not in back and len(val) == 0 and suffix == ".csv"):
                continue  # a CSV without rows of a kind cannot say it had an empty array of them
            np.testing.assert_array_equal(back[key], val, err_msg=key)  # NaN where NaN, bit for bit
    finally:
        shutil.rmtree(folder)


@st.composite
def damaged_matches_file(draw):
    """Bytes of a matches file: garbage, or a valid file truncated, with bytes changed or
    with a line removed."""
    suffix = draw(st.sampled_from(explorer.matches_io.SUFFIXES))
    kind = draw(st.sampled_from(["garbage", "truncated", "flipped", "json"]))
    if kind == "garbage":
        return suffix, draw(st.binary(max_size=300))
    if kind == "json":
        return suffix, json.dumps(draw(json_values)).encode()
    folder = _tmpdir()
    try:
        content = draw(match_content())
        raw = explorer.save_matches(folder / f"m{suffix}", **content).read_bytes()
    finally:
        shutil.rmtree(folder)
    if kind == "truncated":
        return suffix, raw[: draw(st.integers(0, max(len(raw) - 1, 0)))]
    i = draw(st.integers(0, max(len(raw) - 1, 0)))
    return suffix, raw[:i] + bytes([draw(st.integers(0, 255))]) + raw[i + 1 :]


@pytest.mark.slow
@fuzz(150)
@given(data=damaged_matches_file())
def test_load_matches_on_damaged_files(data):
    suffix, raw = data
    folder = _tmpdir()
    try:
        path = folder / f"m{suffix}"
        path.write_bytes(raw)
        out = reads(lambda: explorer.load_matches(path))
        if out is None:
            return
        for key in ("x1", "x2", "s1", "s2"):
            if key in out:
                assert_finite(out[key])
        if "x1" in out:
            assert out["x1"].shape == out["x2"].shape and out["x1"].shape[1:] == (2,)
            assert out["labels"].shape == (len(out["x1"]),)
        if "s1" in out:
            assert out["s1"].shape == out["s2"].shape and out["s1"].shape[1:] == (4,)
        assert isinstance(out["meta"], dict)
    finally:
        shutil.rmtree(folder)


def _png(path, size, mode="L"):
    from PIL import Image

    Image.new(mode, size).save(path)


def _pair_files(folder: Path) -> None:
    """The files of a small valid pair (:data:`PAIR_MANIFEST`): two PNGs and a matches file."""
    _png(folder / "a.png", (40, 30))
    _png(folder / "b.png", (40, 30))
    rows = np.c_[np.arange(10.0), np.arange(10.0), np.ones(10), np.arange(10.0) + 1, np.arange(10.0), np.ones(10)]
    np.savetxt(folder / "m.txt", np.c_[rows, np.arange(10) % 2])


K_SMALL = [[50, 0, 20], [0, 50, 15], [0, 0, 1]]
PAIR_MANIFEST = {
    "name": "fuzzed",
    "images": ["a.png", "b.png"],
    "image_sizes": [[40, 30], [40, 30]],
    "intrinsics": {"K1": K_SMALL, "K2": K_SMALL},
    "reference": {"H": np.eye(3).tolist(), "planes": [{"label": 1, "n": [0, 0, 1], "d": 1.0}]},
    "matches": {
        "file": "m.txt",
        "format": "x1 y1 1 x2 y2 1 label",
        "labels": {"0": "tentative match", "1": {"meaning": "on the plane", "role": "plane"}},
    },
}


hostile_paths = st.sampled_from(
    ["../outside", "/etc/passwd", "a.png/../../x", "", ".", "missing.png", "m.txt", "\x00", "a" * 300]
)


@st.composite
def mutated(draw, base):
    """``base`` (a JSON object) with one value replaced (by any JSON value or a hostile path),
    a key removed, or a key added, at a random depth."""
    data = json.loads(json.dumps(base))
    node = data
    for _ in range(draw(st.integers(0, 3))):
        keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        keys = [k for k in keys if isinstance(node[k], (dict, list)) and node[k]]
        if not keys:
            break
        node = node[draw(st.sampled_from(keys))]
    keys = list(node) if isinstance(node, dict) else list(range(len(node)))
    action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
    if action == "add" or not keys:
        if isinstance(node, dict):
            node[draw(st.text(max_size=8))] = draw(json_values)
        else:
            node.append(draw(json_values))
    elif action == "delete":
        del node[draw(st.sampled_from(keys))]
    else:
        node[draw(st.sampled_from(keys))] = draw(st.one_of(json_values, hostile_paths))
    return data


@pytest.mark.slow
@fuzz(120)
@given(manifest=mutated(PAIR_MANIFEST))
@example(manifest={**PAIR_MANIFEST, "matches": {**PAIR_MANIFEST["matches"], "format": []}})  # was a TypeError
def test_load_pair_on_fuzzed_manifests(manifest):
    root = _tmpdir()
    try:
        folder = root / "pair"
        folder.mkdir()
        _pair_files(folder)
        (folder / "manifest.json").write_text(json.dumps(manifest))
        try:
            pair = explorer.load_pair(folder)
        except (ValueError, OSError) as exc:
            assert str(exc)
            assert "root:" not in str(exc)  # never quotes a file outside the folder (/etc/passwd)
            return
        assert_finite(pair.x1, pair.x2)
        assert pair.x1.shape == pair.x2.shape and pair.x1.shape[1:] == (2,)
        for p in pair.images:
            assert Path(p).resolve().is_relative_to(folder.resolve())
        for K in (pair.K1, pair.K2):
            if K is not None:
                assert_finite(K)
                assert abs(np.linalg.det(K)) > 0
        pair.matches(0)
        pair.tentative_mask()
        images = reads(pair.load_images)
        if images is not None:
            assert [im.size for im in images] == [tuple(s) for s in pair.image_sizes]
        r = reads(lambda: reconstruct_pair(pair, estimator="normalized", planes=False))
        if r:
            assert_finite(r.points, r.F)
        elif r is not None:
            assert r.reason
    finally:
        shutil.rmtree(root)


VALID_SESSION = {
    "format": "explorer-session",
    "version": 2,
    "pair": {"name": "corridor", "identity": "corridor", "kind": "bundled"},
    "matches": {"x1": [[1.0, 2.0], [3.0, 4.0]], "x2": [[1.5, 2.5], [3.5, 4.5]]},
    "segments": {"s1": [[0, 0, 10, 10]], "s2": [[1, 1, 11, 11]]},
    "settings": {"model": "fundamental", "method": "lmeds", "options": {"threshold": 1.0}},
    "saved_at": "2024-01-01T00:00:00",
}


def _check_session(content):
    assert_finite(content.x1, content.x2, content.s1, content.s2)
    assert content.x1.shape == content.x2.shape and content.x1.shape[1:] == (2,)
    assert content.s1.shape == content.s2.shape and content.s1.shape[1:] == (4,)
    assert isinstance(content.pair["name"], str) and content.pair["name"]
    assert isinstance(content.options, dict) and isinstance(content.method, str)


@fuzz(150)
@given(text=st.one_of(mutated(VALID_SESSION).map(json.dumps), json_values.map(json.dumps), st.text(max_size=200)))
def test_parse_session_on_fuzzed_json(text):
    try:
        content = parse_session(text, "fuzzed.json")
    except ValueError as exc:
        assert "fuzzed.json" in str(exc)
        return
    _check_session(content)


@fuzz(40)
@given(raw=st.one_of(st.binary(max_size=300), mutated(VALID_SESSION).map(lambda d: json.dumps(d).encode())))
def test_read_session_on_fuzzed_files(raw):
    folder = _tmpdir()
    try:
        path = folder / "s.json"
        path.write_bytes(raw)
        try:
            content = read_session(path)
        except ValueError as exc:
            assert str(exc)
            return
        _check_session(content)
    finally:
        shutil.rmtree(folder)


@st.composite
def image_files(draw):
    """Bytes of an image file: a tiny valid image (any mode), truncated, or garbage."""
    from PIL import Image

    kind = draw(st.sampled_from(["valid", "valid", "truncated", "garbage"]))
    if kind == "garbage":
        return ".png", draw(st.binary(max_size=200))
    mode = draw(st.sampled_from(["L", "RGB", "RGBA", "I;16", "1", "P", "LA", "F", "CMYK"]))
    size = (draw(st.integers(1, 24)), draw(st.integers(1, 24)))
    fmt = draw(st.sampled_from([".png", ".tif", ".bmp", ".jpg"]))
    pixels = draw(arrays(np.uint8, (size[1], size[0]), elements=st.integers(0, 255)))
    img = Image.fromarray(pixels.astype(np.uint16) * 257) if mode == "I;16" else Image.fromarray(pixels).convert(mode)
    buf = io.BytesIO()
    try:
        img.save(buf, format={".png": "PNG", ".tif": "TIFF", ".bmp": "BMP", ".jpg": "JPEG"}[fmt])
    except (OSError, ValueError, KeyError):
        assume(False)  # Pillow cannot write this mode in this format
    raw = buf.getvalue()
    if kind == "truncated":
        raw = raw[: draw(st.integers(0, len(raw) - 1))]
    return fmt, raw


@pytest.mark.slow
@fuzz(80)
@given(data=image_files(), max_size=st.sampled_from([None, 1, 8, 1000]))
def test_load_image_on_any_file(data, max_size):
    fmt, raw = data
    folder = _tmpdir()
    try:
        path = folder / f"i{fmt}"
        path.write_bytes(raw)
        im = reads(lambda: explorer.load_image(path, max_size=max_size))
        if im is None:
            return
        assert im.pixels.dtype in (np.uint8, np.uint16)
        assert im.pixels.ndim in (2, 3) and (im.pixels.ndim == 2 or im.pixels.shape[2] == 3)
        assert all(np.isfinite(s) and s > 0 for s in im.scale)
        if max_size is not None:
            assert max(im.size) <= max_size
    finally:
        shutil.rmtree(folder)


@fuzz(30)
@given(a=image_files(), b=image_files())
def test_load_pair_of_two_image_files(a, b):
    folder = _tmpdir()
    try:
        paths = [folder / f"a{a[0]}", folder / f"b{b[0]}"]
        for p, (_, raw) in zip(paths, (a, b)):
            p.write_bytes(raw)
        pair = reads(lambda: explorer.load_pair(paths))
        if pair is None:
            return
        assert pair.x1.shape == (0, 2) or pair.x1.shape[1:] == (2,)
        images = reads(pair.load_images)
        if images is not None:
            assert all(im.pixels.size for im in images)
    finally:
        shutil.rmtree(folder)


def test_load_matches_refuses_an_npz_of_an_unsupported_zip_version(tmp_path):
    path = explorer.save_matches(tmp_path / "m.npz", x1=np.zeros((2, 2)), x2=np.zeros((2, 2)))
    raw = bytearray(path.read_bytes())
    raw[raw.index(b"PK\x01\x02") + 6] = 64  # "version needed to extract" of the first entry: 6.4
    path.write_bytes(bytes(raw))
    assert reads(lambda: explorer.load_matches(path)) is None
