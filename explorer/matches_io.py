"""Save and load point and segment matches (hand-picked or automatic) as CSV, NPZ or JSON.

The format follows the suffix of the path. Every write is atomic (temporary file, then
rename), so a crash never leaves a half-written file in place of a good one.

Content: point matches ``x1``, ``x2`` (N, 2) pixels with optional ``labels`` (N,) int and
``scores`` (N,); segment matches ``s1``, ``s2`` (M, 4) (x_a, y_a, x_b, y_b) with optional
``segment_scores`` (M,); ``meta``, a JSON-able dict (which pair, which matcher ...).
CSV: a header line, then one row per match: ``kind`` (point | segment) and ten numbers
(point: x1 y1 x2 y2 label score and four empty; segment: the eight endpoint coordinates
and score and an empty label); ``meta`` goes into a first comment line ``# {json}``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile
import zlib
from pathlib import Path

import numpy as np
from numpy.lib import format as npformat

from explorer import _validate as v
from explorer.io import atomic_write_bytes, atomic_write_text

SUFFIXES = (".csv", ".npz", ".json")
_HEADER = ["kind", "a", "b", "c", "d", "e", "f", "g", "h", "label", "score"]


def _check(x1, x2, labels, scores, s1, s2, segment_scores):
    """The content checked (ValueError naming the parameter), with the defaults: labels 0,
    scores NaN."""
    out = {}
    if x1 is not None or x2 is not None:
        a, b = v.as_matches(np.zeros((0, 2)) if x1 is None else x1, np.zeros((0, 2)) if x2 is None else x2)
        out["x1"], out["x2"] = a, b
        out["labels"] = np.zeros(len(a), int) if labels is None else _integers(_column(labels, "labels", len(a)))
        out["scores"] = np.full(len(a), np.nan) if scores is None else _column(scores, "scores", len(a))
    if s1 is not None or s2 is not None:
        a, b = (
            v.as_matrix(np.zeros((0, 4)) if s is None else s, name, (None, 4)) for s, name in ((s1, "s1"), (s2, "s2"))
        )
        if a.shape != b.shape:
            raise ValueError(f"s1 and s2 must have the same shape, got {a.shape} and {b.shape}")
        out["s1"], out["s2"] = a, b
        m = len(a)
        out["segment_scores"] = (
            np.full(m, np.nan) if segment_scores is None else _column(segment_scores, "segment_scores", m)
        )
    return out


def _column(values, name: str, n: int) -> np.ndarray:
    """(n,) float64 values, one per match (NaN allowed), or ValueError naming ``name``."""
    arr = v.real_array(values, name, f"an ({n},) array")
    if arr.size != n or arr.ndim > 2:
        raise ValueError(f"{name} must hold {n} values (one per match), got shape {arr.shape}")
    return arr.reshape(n)


def save_matches(
    path, *, x1=None, x2=None, labels=None, scores=None, s1=None, s2=None, segment_scores=None, meta=None
) -> Path:
    """Write point and segment matches to a file, atomically (explorer.io).

    Parameters
    ----------
    path
        The file; its suffix (.csv, .npz or .json) chooses the format (module docstring).
    x1, x2 : (N, 2) array
        Matched pixels of image 1 and image 2, finite; both or neither.
    labels : (N,) array, optional
        Integer labels (a pair's manifest gives them roles).
    scores : (N,) array, optional
        The matcher's scores.
    s1, s2 : (M, 4) array
        Matched segments (x_a, y_a, x_b, y_b) in pixels; both or neither.
    segment_scores : (M,) array, optional
        The segment matcher's scores.
    meta : dict, optional
        JSON-able (which pair, which matcher, ...).

    Returns
    -------
    Path of the file written; :func:`load_matches` reads it back exactly.

    Raises
    ------
    ValueError
        Naming the argument for a wrong suffix, shape, length or a non-finite value;
        ``OSError`` when the file cannot be written (the previous file is then kept).

    Examples
    --------
    >>> import tempfile, numpy as np, explorer
    >>> x1, x2 = np.array([[10.0, 20.0], [30.5, 40.25]]), np.array([[12.0, 21.0], [33.0, 41.0]])
    >>> path = explorer.save_matches(tempfile.mkdtemp() + "/m.csv", x1=x1, x2=x2, meta={"pair": "mine"})
    >>> back = explorer.load_matches(path)
    >>> bool(np.array_equal(back["x1"], x1)), back["meta"]
    (True, {'pair': 'mine'})
    """
    path = Path(path)
    v.choice(path.suffix.lower(), "path suffix", SUFFIXES)
    data = _check(x1, x2, labels, scores, s1, s2, segment_scores)
    meta = dict(meta or {})
    json.dumps(meta)  # a caller's mistake: meta must be JSON-able (raises TypeError naming the value)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)), **data)
        return atomic_write_bytes(path, buf.getvalue())
    if suffix == ".json":
        body = {
            k: np.where(np.isnan(val), None, val).tolist() if val.dtype.kind == "f" else val.tolist()
            for k, val in data.items()
        }
        return atomic_write_text(path, json.dumps({"meta": meta, **body}, indent=1) + "\n")
    out = io.StringIO()
    out.write("# " + json.dumps(meta) + "\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(_HEADER)
    for i in range(len(data.get("x1", ()))):
        w.writerow(
            [
                "point",
                *map(_num, data["x1"][i]),
                *map(_num, data["x2"][i]),
                "",
                "",
                "",
                "",
                int(data["labels"][i]),
                _num(data["scores"][i]),
            ]
        )
    for i in range(len(data.get("s1", ()))):
        w.writerow(
            ["segment", *map(_num, data["s1"][i]), *map(_num, data["s2"][i]), "", _num(data["segment_scores"][i])]
        )
    return atomic_write_text(path, out.getvalue())


def _num(x) -> str:
    """Shortest text that reads back to the same float; empty for NaN."""
    return "" if not np.isfinite(x) else repr(float(x))


#: Most matches (rows of an array) a file may hold: an NPZ member beyond it is refused from
#: its header, before its data is read.
MAX_MATCHES = 10_000_000
#: Largest CSV or JSON file read (about 3 million matches of CSV text).
MAX_TEXT_BYTES = 256 * 2**20
#: Longest ``meta`` (its JSON text, characters) of an NPZ file.
MAX_META_CHARS = 2**20
# key -> (its rows, N or M; the shape of a row; the key whose length it shares)
_SHAPES = {
    "x1": ("N", (2,), None),
    "x2": ("N", (2,), "x1"),
    "labels": ("N", (), "x1"),
    "scores": ("N", (), "x1"),
    "s1": ("M", (4,), None),
    "s2": ("M", (4,), "s1"),
    "segment_scores": ("M", (), "s1"),
}
_READ_ERRORS = (OSError, ValueError, TypeError, KeyError, IndexError, AttributeError, OverflowError, RecursionError,
                EOFError, zipfile.BadZipFile, zlib.error, UnicodeDecodeError)  # fmt: skip


def load_matches(path) -> dict:
    """Read a file written by :func:`save_matches`: a dict with the arrays present (x1, x2
    (N, 2) pixels, labels (N,) int, scores (N,); s1, s2 (M, 4), segment_scores (M,)) and
    ``meta`` (a dict).

    Raises ``ValueError`` naming the file (and the key) when it is missing, too large
    (CSV or JSON beyond :data:`MAX_TEXT_BYTES`; an NPZ array beyond :data:`MAX_MATCHES`
    rows, refused from its header before its data is read), unreadable (empty, truncated,
    not the format of its suffix, nested too deeply, a CSV row of the wrong length) or
    malformed: an array of another shape than the above (an x1 stored as (2, N), flat or
    3-D is refused, never reshaped), NaN or inf coordinates, labels that are not integers,
    one of x1/x2 (s1/s2) without the other, or lengths that differ. NPZ never loads pickles.
    """
    path = Path(path)
    suffix = v.choice(path.suffix.lower(), "path suffix", SUFFIXES)
    if not path.is_file():
        raise ValueError(f"path: no such file: {path}")
    try:
        return _validated(_read_npz(path) if suffix == ".npz" else _read_text(path, suffix))
    except _READ_ERRORS as exc:
        what = str(exc) if type(exc) is ValueError else f"{type(exc).__name__}: {exc}"
        raise ValueError(f"path: cannot read matches from {path}: {what}") from None


def _read_text(path: Path, suffix: str) -> dict:
    size = path.stat().st_size
    if size > MAX_TEXT_BYTES:
        raise ValueError(f"{size:,} bytes, more than the {MAX_TEXT_BYTES:,} read from a {suffix} file")
    text = path.read_text(encoding="utf-8")
    if not text.strip():
        raise ValueError("the file is empty")
    return _read_json(text) if suffix == ".json" else _read_csv(text)


def _read_json(text: str) -> dict:
    raw = json.loads(text)
    if not isinstance(raw, dict):
        raise ValueError(f"expected a JSON object of arrays, got a {type(raw).__name__}")
    out = {"meta": raw.get("meta", {})}
    for key, val in raw.items():
        if key in _SHAPES:
            if not isinstance(val, list):
                raise ValueError(f"key {key!r}: expected a list, got a {type(val).__name__}")
            rows = [[_nan(e) for e in r] if isinstance(r, list) else _nan(r) for r in val]
            out[key] = np.array(rows, float) if rows else np.zeros((0, *_SHAPES[key][1]))
    return out


def _nan(e):
    return np.nan if e is None else e


def _read_csv(text: str) -> dict:
    lines = text.splitlines()
    meta = json.loads(lines[0][2:]) if lines[0].startswith("# ") else {}
    rows = list(csv.reader(lines[1:] if lines[0].startswith("#") else lines))
    if not rows or rows[0] != _HEADER:
        raise ValueError(f"expected the header {','.join(_HEADER)}")
    pts, segs = [], []
    for i, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(_HEADER) or r[0] not in ("point", "segment"):
            raise ValueError(f"row {i}: expected {len(_HEADER)} fields of kind point or segment, got {len(r)}: {r[:3]}")
        try:
            (pts if r[0] == "point" else segs).append(_csv_row(r))
        except ValueError as exc:
            raise ValueError(f"row {i}: {exc}") from None
    out = {"meta": meta}
    if pts:
        p = np.array(pts)
        out.update(x1=p[:, :2], x2=p[:, 2:4], labels=p[:, 8], scores=p[:, 9])
    if segs:
        q = np.array(segs)
        out.update(s1=q[:, :4], s2=q[:, 4:8], segment_scores=q[:, 9])
    return out


def _csv_row(r) -> list:
    """The ten numbers of a CSV row (empty fields NaN, the label an integer for points)."""
    if r[0] == "point" and not r[9].lstrip("-").isdigit():
        raise ValueError(f"the label must be an integer, got {r[9]!r}")
    return [float(e) if e != "" else np.nan for e in r[1:]]


def _read_npz(path: Path) -> dict:
    """The members of an NPZ; a zip feature zipfile does not support (a later zip version,
    an unknown compression, encryption: its NotImplementedError) is a ``ValueError``."""
    try:
        return _read_zip_members(path)
    except NotImplementedError as exc:
        raise ValueError(f"unsupported zip file: {exc}") from None


def _read_zip_members(path: Path) -> dict:
    out = {}
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if key == "meta" or key in _SHAPES:  # anything else is never read
                with zf.open(info) as f:
                    arr = _read_member(f, key)
                out[key] = json.loads(str(arr)) if key == "meta" else arr
    return out


def _read_member(f, key: str) -> np.ndarray:
    """The array of one NPZ member, its header checked before its data is read."""
    version = npformat.read_magic(f)
    if version not in ((1, 0), (2, 0), (3, 0)):
        raise ValueError(f"key {key!r}: unknown .npy version {version}")
    read_header = npformat.read_array_header_1_0 if version == (1, 0) else npformat.read_array_header_2_0
    shape, fortran, dtype = read_header(f)
    if dtype.hasobject:
        raise ValueError(f"key {key!r}: objects (pickles) are never loaded")
    if key == "meta":
        if shape != () or dtype.kind != "U" or dtype.itemsize > 4 * MAX_META_CHARS:
            raise ValueError(f"key 'meta': expected one JSON string of at most {MAX_META_CHARS:,} characters")
    else:
        _check_shape(key, shape, dtype.kind in "biuf")
    count = math.prod(shape)
    data = f.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize or f.read(1):
        raise ValueError(f"key {key!r}: the array does not have the size its header says")
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)


def _check_shape(key: str, shape: tuple, numeric: bool = True, rows=None) -> None:
    """ValueError naming ``key`` unless ``shape`` is (rows, ...) of :data:`_SHAPES` (rows at
    most :data:`MAX_MATCHES`, and ``rows`` when given) and the values numbers."""
    sym, tail, _ = _SHAPES[key]
    want = f"({', '.join([sym, *map(str, tail)])})" + ("" if rows is None else f" with {sym} = {rows}")
    if (
        not numeric
        or len(shape) != 1 + len(tail)
        or tuple(shape[1:]) != tail
        or (rows is not None and shape[0] != rows)
    ):
        raise ValueError(f"key {key!r} must be numbers of shape {want}, got shape {tuple(shape)}")
    if shape[0] > MAX_MATCHES:
        raise ValueError(f"key {key!r}: {shape[0]:,} rows, more than the {MAX_MATCHES:,} matches read")


def _validated(raw: dict) -> dict:
    """The arrays of ``raw`` checked key by key (shape, partner, length, integer labels;
    finite coordinates by :func:`_check`), with the defaults of :func:`save_matches`."""
    if not isinstance(raw.get("meta", {}), dict):
        raise ValueError(f"key 'meta' must be a JSON object, got a {type(raw['meta']).__name__}")
    for a, b in (("x1", "x2"), ("s1", "s2")):
        if (a in raw) != (b in raw):
            there, missing = (a, b) if a in raw else (b, a)
            raise ValueError(f"key {missing!r} is missing (key {there!r} is there)")
    arrays = {}
    for key, (_, _, partner) in _SHAPES.items():
        if key not in raw:
            continue
        if partner is not None and partner not in arrays:
            raise ValueError(f"key {key!r} without key {partner!r}")
        arr = np.asarray(raw[key])
        _check_shape(key, arr.shape, arr.dtype.kind in "biuf", None if partner is None else len(arrays[partner]))
        arrays[key] = arr
    out = _check(*(arrays.get(k) for k in ("x1", "x2", "labels", "scores", "s1", "s2", "segment_scores")))
    out["meta"] = raw.get("meta", {})
    return out


def _integers(labels: np.ndarray) -> np.ndarray:
    """Labels (N,) as int, or ValueError: NaN, fractions or beyond int64 are not labels."""
    ok = np.all(np.isfinite(labels)) and np.all(labels == np.round(labels)) and np.all(np.abs(labels) < 2**62)
    if not ok:
        raise ValueError("labels must be integers")
    return labels.astype(int)
