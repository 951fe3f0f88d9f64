import io
import json
import os
import re
import tracemalloc
import zipfile

import numpy as np
import pytest
from numpy.lib import format as npformat

from explorer import matches_io
from explorer.matches_io import load_matches, save_matches


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".json"])
def test_round_trip(tmp_path, rng, suffix):
    x1, x2 = rng.random((7, 2)) * 500, rng.random((7, 2)) * 500
    s1, s2 = rng.random((3, 4)) * 500, rng.random((3, 4)) * 500
    p = save_matches(
        tmp_path / f"m{suffix}",
        x1=x1,
        x2=x2,
        labels=np.arange(7),
        scores=[0.5] * 6 + [np.nan],
        s1=s1,
        s2=s2,
        segment_scores=[1, 2, 3],
        meta={"pair": "corridor", "by": "hand"},
    )
    d = load_matches(p)
    assert np.array_equal(d["x1"], x1) and np.array_equal(d["x2"], x2)
    assert np.array_equal(d["s1"], s1) and np.array_equal(d["s2"], s2)
    assert list(d["labels"]) == list(range(7)) and np.isnan(d["scores"][-1]) and d["scores"][0] == 0.5
    assert d["meta"] == {"pair": "corridor", "by": "hand"}


def test_points_only_and_segments_only(tmp_path, rng):
    d = load_matches(save_matches(tmp_path / "p.csv", x1=rng.random((2, 2)), x2=rng.random((2, 2))))
    assert "s1" not in d and d["x1"].shape == (2, 2)
    d = load_matches(save_matches(tmp_path / "s.json", s1=rng.random((2, 4)), s2=rng.random((2, 4))))
    assert "x1" not in d and d["s1"].shape == (2, 4)


def test_bad_input_and_files(tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        save_matches(tmp_path / "m.txt", x1=np.zeros((1, 2)), x2=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="same length"):
        save_matches(tmp_path / "m.csv", x1=np.zeros((2, 2)), x2=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="NaN"):
        save_matches(tmp_path / "m.csv", s1=np.full((1, 4), np.nan), s2=np.zeros((1, 4)))
    (tmp_path / "bad.csv").write_text("garbage\n1,2\n")
    with pytest.raises(ValueError, match="cannot read matches"):
        load_matches(tmp_path / "bad.csv")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="cannot read matches"):
        load_matches(tmp_path / "bad.json")


def test_a_failed_write_leaves_the_good_file(tmp_path, monkeypatch):
    p = save_matches(tmp_path / "m.npz", x1=np.ones((3, 2)), x2=np.ones((3, 2)))
    good = p.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        save_matches(p, x1=np.zeros((5, 2)), x2=np.zeros((5, 2)))
    assert p.read_bytes() == good
    assert [f.name for f in tmp_path.iterdir()] == ["m.npz"]  # no temporary file left behind


def _npz_header_only(path, rows, key="x1"):
    """An NPZ whose member ``key`` claims ``rows`` x 2 float64 in its header (a zip bomb's
    claim) and whose other member is valid."""
    hdr = io.BytesIO()
    npformat.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (rows, 2)})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open(f"{key}.npy", "w") as f:
            f.write(hdr.getvalue())
            for _ in range(rows * 16 // 2**16 if rows <= 10**6 else 0):
                f.write(bytes(2**16))  # zeros: a few hundred bytes once compressed
        other = io.BytesIO()
        np.save(other, np.zeros((rows if rows <= 10**6 else 1, 2)))
        zf.writestr("x2.npy" if key == "x1" else "x1.npy", other.getvalue())
    return path


def test_npz_arrays_beyond_the_cap_are_refused_from_their_headers(tmp_path, monkeypatch):
    p = _npz_header_only(tmp_path / "claim.npz", 10**12)  # 16 TB claimed by a 300-byte file
    with pytest.raises(ValueError, match=r"claim\.npz.*'x1'.*1,000,000,000,000 rows"):
        load_matches(p)
    monkeypatch.setattr(matches_io, "MAX_MATCHES", 100_000)
    p = _npz_header_only(tmp_path / "bomb.npz", 400_000)  # 6.4 MB of zeros in a few kB
    assert p.stat().st_size < 50_000
    with pytest.raises(ValueError, match="more than the 100,000") as refused:
        tracemalloc.start()
        try:
            load_matches(p)
        finally:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    assert refused and peak < 2**20  # refused before a byte of the array was read


def test_npz_never_loads_pickles(tmp_path):
    p = tmp_path / "obj.npz"
    np.savez(p, x1=np.array([{"a": 1}] * 3, dtype=object), x2=np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"obj\.npz.*'x1'.*pickles"):
        load_matches(p)


@pytest.mark.parametrize("stored", [lambda x: x.T, np.ravel, lambda x: x[:, None, :], lambda x: x[:, :1]])
@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_a_wrongly_shaped_x1_is_refused_never_reshaped(tmp_path, suffix, stored):
    x = np.arange(14.0).reshape(7, 2)
    p = tmp_path / f"m{suffix}"
    if suffix == ".npz":
        np.savez(p, x1=stored(x), x2=x)
    else:
        p.write_text(json.dumps({"x1": stored(x).tolist(), "x2": x.tolist()}))
    shape = re.escape(str(stored(x).shape))
    with pytest.raises(ValueError, match=rf"m\{suffix}.*key 'x1' must be numbers of shape \(N, 2\), got shape {shape}"):
        load_matches(p)


@pytest.mark.parametrize(
    "name, content, match",
    [
        ("empty.csv", "", "empty"),
        ("blank.csv", "\n\n", "empty"),
        ("short.csv", "kind,a,b,c,d,e,f,g,h,label,score\npoint,1,2\n", "row 2: expected 11 fields"),
        (
            "label.csv",
            "kind,a,b,c,d,e,f,g,h,label,score\npoint,1,2,3,4,,,,,1.5,\n",
            "row 2: the label must be an integer",
        ),
        ("kind.csv", "kind,a,b,c,d,e,f,g,h,label,score\nline,1,2,3,4,,,,,1,\n", "kind point or segment"),
        ("list.json", "[1, 2]", "JSON object"),
        ("nested.json", '{"x1": ' + "[" * 100_000 + "]" * 100_000 + "}", "RecursionError"),
        ("dict.json", '{"x1": {"a": 1}, "x2": []}', "key 'x1': expected a list"),
        ("alone.json", '{"x1": [[1, 2]]}', "key 'x2' is missing"),
        ("labels.json", '{"x1": [[1, 2]], "x2": [[1, 2]], "labels": [0.5]}', "labels must be integers"),
        ("orphan.json", '{"labels": [1]}', "key 'labels' without key 'x1'"),
        ("meta.json", '{"x1": [[1, 2]], "x2": [[1, 2]], "meta": [1]}', "'meta' must be a JSON object"),
        ("length.json", '{"x1": [[1, 2]], "x2": [[1, 2], [3, 4]]}', r"'x2'.*with N = 1"),
        ("nan.json", '{"x1": [[null, 2]], "x2": [[1, 2]]}', "x1 contains NaN"),
        ("empty.npz", b"", "BadZipFile"),
        ("garbage.npz", b"PK\x03\x04 not a zip at all", "BadZipFile"),
    ],
)
def test_bad_files_raise_value_error_naming_the_file(tmp_path, name, content, match):
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ValueError, match=rf"{re.escape(name)}.*{match}"):
        load_matches(p)


def test_a_truncated_npz_is_a_value_error(tmp_path, rng):
    p = save_matches(tmp_path / "m.npz", x1=rng.random((50, 2)), x2=rng.random((50, 2)))
    raw = p.read_bytes()
    for cut in (len(raw) // 3, len(raw) // 2, len(raw) - 30):
        p.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match=r"m\.npz"):
            load_matches(p)


def test_text_files_beyond_the_cap_are_refused_before_reading(tmp_path, rng, monkeypatch):
    p = save_matches(tmp_path / "m.csv", x1=rng.random((50, 2)), x2=rng.random((50, 2)))
    monkeypatch.setattr(matches_io, "MAX_TEXT_BYTES", 1000)
    with pytest.raises(ValueError, match=r"m\.csv.*more than the 1,000"):
        load_matches(p)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"x1": np.zeros((3, 2)) + 1j, "x2": np.zeros((3, 2))}, "x1 must be .* real numbers"),
        ({"s1": np.zeros((2, 4)) * 1j, "s2": np.zeros((2, 4))}, "s1 must be .* real numbers"),
        ({"s1": np.zeros(8), "s2": np.zeros(8)}, r"s1 must have shape \(N, 4\)"),
        ({"x1": np.zeros((3, 2)), "x2": np.zeros((3, 2)), "labels": [0.5, 1, 2]}, "labels must be integers"),
        ({"x1": np.zeros((3, 2)), "x2": np.zeros((3, 2)), "scores": [1, 2]}, "scores must hold 3 values"),
    ],
)
def test_save_refuses_what_load_would_refuse(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        save_matches(tmp_path / "m.npz", **kwargs)
    assert not (tmp_path / "m.npz").exists()
