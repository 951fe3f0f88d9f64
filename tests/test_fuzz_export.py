"""Fuzzing the exports: every format on reconstructions with hostile points (NaN, inf, huge,
duplicated, none valid), covariances and planes. An export either writes a file that reads
back with finite numbers only (and leaves no temporary file), or raises ValueError. See the
coverage table in tests/test_fuzz.py."""

import copy
import json
import re
import shutil
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fuzz_strategies import fuzz
from hypothesis import given
from hypothesis import strategies as st

import explorer
from explorer.pipeline import reconstruct_matches
from explorer.synthetic import random_scene

_SCENE = random_scene(30, rng=np.random.default_rng(3), noise=0.3)
BASES = {
    "metric": reconstruct_matches(_SCENE.x1, _SCENE.x2, "normalized", K1=_SCENE.K1, K2=_SCENE.K2),
    "projective": reconstruct_matches(_SCENE.x1, _SCENE.x2, "normalized", planes=False),
}
HOSTILE_VALUES = [np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300, 0.0]


@st.composite
def hostile_specs(draw):
    """What to break in a base reconstruction (printed by hypothesis as the minimal example):
    the points of ``rows`` set to a hostile value, to point 0 (duplicates) or all points
    collapsed; the valid flags; the covariances; the planes."""
    base = draw(st.sampled_from(sorted(BASES)))
    n = len(BASES[base].points)
    rows = draw(st.lists(st.integers(0, n - 1), max_size=n, unique=True))
    how = draw(st.sampled_from(["value", "duplicate", "collapse"]))
    values = [(draw(st.integers(0, 2)), draw(st.sampled_from(HOSTILE_VALUES))) for _ in rows] if how == "value" else []
    valid = draw(st.sampled_from(["kept", "all", "none", "random"]))
    flags = draw(st.lists(st.booleans(), min_size=n, max_size=n)) if valid == "random" else None
    return {
        "base": base,
        "rows": rows,
        "how": how,
        "values": values,
        "valid": flags if flags is not None else valid,
        "covariances": draw(st.sampled_from(["kept", "none", "hostile"])),
        "cov_value": draw(st.sampled_from(HOSTILE_VALUES)),
        "planes": draw(st.booleans()),
    }


def build(spec):
    """The reconstruction a :func:`hostile_specs` spec describes."""
    r = copy.deepcopy(BASES[spec["base"]])
    n = len(r.points)
    if spec["how"] == "collapse":
        r.points[:] = r.points[0]
    elif spec["how"] == "duplicate":
        r.points[spec["rows"]] = r.points[0]
    for i, (axis, value) in zip(spec["rows"], spec["values"]):
        r.points[i, axis] = value
    r.X = np.c_[r.points, np.ones(n)]
    valid = spec["valid"]
    if not isinstance(valid, str):
        r.valid = np.asarray(valid, bool)
    elif valid != "kept":
        r.valid = np.full(n, valid == "all")
    if spec["covariances"] == "none":
        r.covariances = None
    elif spec["covariances"] == "hostile" and r.covariances is not None:
        r.covariances[spec["rows"]] = spec["cov_value"]
    if not spec["planes"]:
        r.planes = []
    return r


def _strict_json(text):
    def refuse(token):
        raise AssertionError(f"non-finite number {token} in an export")

    return json.loads(text, parse_constant=refuse)


def _no_word(text, words=("nan", "inf", "infinity")):
    found = re.findall(r"(?<![\w.])[-+]?(" + "|".join(words) + r")(?![\w])", text, flags=re.IGNORECASE)
    assert not found, f"non-finite numbers in an export: {found[:3]}"


def _read_back(path: Path, fmt: str):
    """Read an export with an independent reader and check that every number is finite."""
    if fmt in ("ply", "vtp", "vtk"):
        if fmt == "ply":
            import meshio

            pts = meshio.read(path).points
        else:
            import pyvista

            pts = pyvista.read(path).points
        assert np.all(np.isfinite(pts))
    elif fmt in ("json", "gltf"):
        _strict_json(path.read_text())
    elif fmt == "glb":
        raw = path.read_bytes()
        (length,) = struct.unpack("<I", raw[12:16])
        _strict_json(raw[20 : 20 + length].decode())
    elif fmt == "html":
        text = path.read_text()
        assert not re.search(r"\bNaN\b|\bInfinity\b", text)
    else:
        for f in path.glob("*.txt"):
            _no_word(f.read_text())


@pytest.mark.parametrize("fmt", explorer.export.FORMATS)
@fuzz(12)
@given(spec=hostile_specs())
def test_exports_of_hostile_reconstructions(fmt, spec):
    r = build(spec)
    folder = Path(tempfile.mkdtemp(prefix="fuzz-export-"))
    try:
        target = folder / ("model_colmap" if fmt == "colmap" else f"scene.{fmt}")
        try:
            path = explorer.export(r, target)
        except ValueError as exc:
            assert str(exc)
            assert sorted(p.name for p in folder.iterdir()) == []  # a refused export writes nothing
            return
        assert Path(path).exists()
        assert sorted(p.name for p in folder.iterdir()) == [target.name]  # no temporary file left
        _read_back(Path(path), fmt)
    finally:
        shutil.rmtree(folder)


@fuzz(30)
@given(
    points=st.lists(st.tuples(*[st.sampled_from(HOSTILE_VALUES + [1.0, -2.5])] * 3), max_size=6),
    colors=st.integers(0, 255),
)
def test_ply_bytes_of_hostile_points(points, colors):
    P = np.array(points, float).reshape(-1, 3)
    C = np.full((len(P), 3), colors, np.uint8)
    try:
        raw = explorer.export.ply_bytes(P, C)
    except ValueError as exc:
        assert str(exc)
        return
    header, _, body = raw.partition(b"end_header\n")
    count = int(re.search(rb"element vertex (\d+)", header).group(1))
    assert count <= len(P)
    assert len(body) >= count * 15


@fuzz(20)
@given(spec=hostile_specs())
def test_matrices_of_hostile_reconstructions_are_finite_or_refused(spec):
    r = build(spec)
    try:
        m = explorer.export.matrices(r)
    except ValueError as exc:
        assert str(exc)
        return
    _strict_json(json.dumps(m, allow_nan=True))
