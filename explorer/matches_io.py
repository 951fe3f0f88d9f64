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
from pathlib import Path

import numpy as np

from explorer import _validate as v
from explorer.io import atomic_write_bytes, atomic_write_text

SUFFIXES = (".csv", ".npz", ".json")
_HEADER = ["kind", "a", "b", "c", "d", "e", "f", "g", "h", "label", "score"]


def _check(x1, x2, labels, scores, s1, s2, segment_scores):
    out = {}
    if x1 is not None or x2 is not None:
        a, b = v.as_matches(np.zeros((0, 2)) if x1 is None else x1, np.zeros((0, 2)) if x2 is None else x2)
        out["x1"], out["x2"] = a, b
        n = len(a)
        out["labels"] = np.zeros(n, int) if labels is None else np.asarray(labels).astype(int).reshape(n)
        out["scores"] = np.full(n, np.nan) if scores is None else np.asarray(scores, float).reshape(n)
    if s1 is not None or s2 is not None:
        a, b = (np.asarray(s, float).reshape(-1, 4) if s is not None else np.zeros((0, 4)) for s in (s1, s2))
        if a.shape != b.shape:
            raise ValueError(f"s1 and s2 must have the same shape, got {a.shape} and {b.shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError("s1 or s2 contains NaN or inf")
        out["s1"], out["s2"] = a, b
        m = len(a)
        out["segment_scores"] = (
            np.full(m, np.nan) if segment_scores is None else np.asarray(segment_scores, float).reshape(m)
        )
    return out


def save_matches(
    path, *, x1=None, x2=None, labels=None, scores=None, s1=None, s2=None, segment_scores=None, meta=None
) -> Path:
    """Write matches to ``path`` (.csv, .npz or .json) atomically; returns the path."""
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


def _floats(row, n):
    return [float(r) if r != "" else np.nan for r in row[:n]]


def load_matches(path) -> dict:
    """Read a file written by :func:`save_matches`: a dict with the arrays present (x1, x2,
    labels, scores; s1, s2, segment_scores) and ``meta``. Raises ``ValueError`` naming the
    file when it is missing, unreadable or malformed."""
    path = Path(path)
    v.choice(path.suffix.lower(), "path suffix", SUFFIXES)
    if not path.is_file():
        raise ValueError(f"path: no such file: {path}")
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as z:
                out = {k: z[k] for k in z.files if k != "meta"}
                out["meta"] = json.loads(str(z["meta"])) if "meta" in z.files else {}
        elif path.suffix.lower() == ".json":
            raw = json.loads(path.read_text())
            out = {
                k: np.array(
                    [
                        [np.nan if e is None else e for e in r] if isinstance(r, list) else (np.nan if r is None else r)
                        for r in val
                    ],
                    float,
                )
                for k, val in raw.items()
                if k != "meta"
            }
            out["meta"] = raw.get("meta", {})
        else:
            out = _read_csv(path)
    except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"path: cannot read matches from {path}: {exc}") from None
    for k in ("x1", "x2"):
        if k in out:
            out[k] = np.asarray(out[k], float).reshape(-1, 2)
    for k in ("s1", "s2"):
        if k in out:
            out[k] = np.asarray(out[k], float).reshape(-1, 4)
    if "labels" in out:
        out["labels"] = np.asarray(out["labels"]).astype(int)
    _check(
        out.get("x1"),
        out.get("x2"),
        out.get("labels"),
        out.get("scores"),
        out.get("s1"),
        out.get("s2"),
        out.get("segment_scores"),
    )
    return out


def _read_csv(path: Path) -> dict:
    lines = path.read_text().splitlines()
    meta = json.loads(lines[0][2:]) if lines and lines[0].startswith("# ") else {}
    rows = list(csv.reader(lines[1 if meta or lines[0].startswith("#") else 0 :]))
    if not rows or rows[0] != _HEADER:
        raise ValueError(f"expected the header {','.join(_HEADER)}")
    pts = [r for r in rows[1:] if r and r[0] == "point"]
    segs = [r for r in rows[1:] if r and r[0] == "segment"]
    if len(pts) + len(segs) != len([r for r in rows[1:] if r]):
        raise ValueError("every row must be of kind point or segment")
    out = {"meta": meta}
    if pts:
        p = np.array([_floats(r[1:5], 4) for r in pts])
        out.update(
            x1=p[:, :2],
            x2=p[:, 2:],
            labels=np.array([int(r[9]) for r in pts]),
            scores=np.array([float(r[10]) if r[10] else np.nan for r in pts]),
        )
    if segs:
        s = np.array([_floats(r[1:9], 8) for r in segs])
        out.update(s1=s[:, :4], s2=s[:, 4:], segment_scores=np.array([float(r[10]) if r[10] else np.nan for r in segs]))
    return out
