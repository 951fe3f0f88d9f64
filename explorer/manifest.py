"""The schema of a pair folder's ``manifest.json``, checked in one place.

:func:`read_manifest` reads the file (at most :data:`MAX_MANIFEST_BYTES`, strict JSON: no
NaN or Infinity, nesting at most :data:`MAX_DEPTH` deep) and
:func:`check_manifest` checks every key the loader uses, returning a :class:`Manifest`.
Anything wrong raises ``ValueError`` naming the manifest and the key (``matches.format``,
``reference.planes[1].label``, ...); no other exception type escapes, and no message quotes
the content of a file the manifest points at.

Keys (all paths relative to the pair folder; every path is resolved, symlinks followed, and
must lie inside the folder):

- ``name``: a string (1 to 200 characters, no control characters, no ``/`` or ``\\``);
  default the folder's name;
- ``images``: two paths; ``image_sizes``: [[w1, h1], [w2, h2]] (or ``image_size`` for
  both), integers from 1 to :data:`MAX_IMAGE_SIDE`;
- ``intrinsics``: {"K1": 3x3, "K2": 3x3}, finite and invertible;
- ``reference``: "F", "H", "R" (3x3), "t" (3,), "planes": [{"label": k >= 1, "n": [3]
  (non-zero), "d": non-zero, "name": optional}];
- ``matches``: {"file", "format" (one of :data:`FORMATS`), "labels"}: ``labels`` maps a
  label ("0", "1", ...) to its meaning, either a string or {"meaning": str, "role": one
  of :data:`ROLES`}; a string's role is read from its words by :func:`role_of`;
- ``validation``: {"file", "format"}; ``label_maps``: none or two paths.

Other keys (description, source, citation, ...) are kept as they are.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Largest manifest.json read, in bytes.
MAX_MANIFEST_BYTES = 1 << 20
#: Largest matches or validation file read, in bytes.
MAX_DATA_BYTES = 64 << 20
#: Image sides must be below this many pixels.
MAX_IMAGE_SIDE = 100_000
#: Deepest nesting of arrays and objects in a manifest.
MAX_DEPTH = 32
#: Largest label of a match.
MAX_LABEL = 1_000_000
#: Columns of each matches format.
FORMATS = {"x1 y1 1 x2 y2 1 label": 7, "x1 y1 x2 y2": 4, "x1 y1 w1 x2 y2 w2": 6}
#: What a label says about its matches. Every role but ``ground_truth`` is shown to the
#: estimators, as a user's tentative matches are.
ROLES = {
    "tentative": "a match of unknown correctness (from a feature matcher): estimate from it",
    "outlier": "a known wrong match: the estimators see it, scores never use it",
    "inlier": "a known correct match",
    "plane": "a known correct match on the reference plane of the same label",
    "ground_truth": "a correspondence annotated by hand: kept from the estimators, scored on",
}
#: How :func:`role_of` reads a meaning string: the first role one of whose phrases the
#: meaning contains (case-insensitive), else "tentative".
ROLE_PHRASES = (
    ("tentative", ("tentative",)),
    ("outlier", ("outlier", "wrong match")),
    ("ground_truth", ("by hand", "hand-annotated", "annotated", "ground truth")),
    ("plane", ("plane",)),
    ("inlier", ("inlier", "exact", "correct")),
)


@dataclass(frozen=True)
class DataFile:
    """A matches or validation file: its resolved ``path`` and ``format`` (of :data:`FORMATS`)."""

    path: Path
    format: str


@dataclass(frozen=True)
class Manifest:
    """A checked manifest: paths resolved inside the pair folder, sizes as int pairs,
    ``labels`` {label: (meaning, role)}, ``K1``/``K2`` (3, 3) or None, ``reference`` arrays
    (F, H, R (3, 3), t (3,), planes [{"label", "n" (3,), "d"}]); ``raw``: the parsed JSON."""

    name: str | None
    images: tuple
    image_sizes: tuple
    matches: DataFile | None = None
    labels: dict = field(default_factory=dict)
    validation: DataFile | None = None
    label_maps: tuple = ()
    K1: np.ndarray | None = None
    K2: np.ndarray | None = None
    reference: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)


def role_of(meaning: str) -> str:
    """The role (a key of :data:`ROLES`) of a label's meaning string, by :data:`ROLE_PHRASES`:
    "outlier (wrong match)" is an outlier, "tentative match (outliers included)" tentative,
    "correspondence annotated by hand" ground truth, "plane 2" a plane, "exact match of a
    random 3D point" an inlier; anything else is tentative."""
    text = str(meaning).lower()
    for role, phrases in ROLE_PHRASES:
        if any(p in text for p in phrases):
            return role
    return "tentative"


def label_entry(meaning: str, role: str) -> dict:
    """A label's entry in a manifest, ``{"meaning": meaning, "role": role}`` (a role of
    :data:`ROLES`; ValueError otherwise)."""
    if not isinstance(role, str) or role not in ROLES:
        raise ValueError(f"role: {role!r} is not one of {sorted(ROLES)}")
    return {"meaning": str(meaning), "role": role}


def read_limited(path, limit: int, what: str) -> bytes:
    """The bytes of the regular file ``path`` if it has at most ``limit`` of them; ValueError
    naming ``what`` otherwise (missing, not a regular file, too large, unreadable)."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{what}: {path} is not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{what}: {path} has {info.st_size} bytes, more than the {limit} allowed")
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise ValueError(f"{what}: cannot read {path}: {exc.strerror or type(exc).__name__}") from None
    if len(data) > limit:
        raise ValueError(f"{what}: {path} has more than the {limit} bytes allowed")
    return data


def _no_constant(name):
    raise ValueError(f"{name} is not a number JSON allows")


def _check_depth(obj, where) -> None:
    stack = [(obj, 1)]
    while stack:
        o, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ValueError(f"{where}: malformed manifest: nested deeper than {MAX_DEPTH} levels")
        children = o.values() if isinstance(o, dict) else o if isinstance(o, list) else ()
        stack.extend((c, depth + 1) for c in children)


def parse_json(data: bytes, where) -> object:
    """Strict JSON of ``data`` (UTF-8; no NaN/Infinity literals; at most :data:`MAX_DEPTH`
    deep), or ValueError naming ``where``. A number beyond float64 (1e400) reads as inf,
    which the checks of the keys then refuse by name."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{where}: malformed JSON: not UTF-8 text") from None
    try:
        obj = json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        raise ValueError(f"{where}: malformed manifest: nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as exc:
        raise ValueError(f"{where}: malformed JSON ({str(exc)[:200]})") from None
    _check_depth(obj, where)
    return obj


def _show(value) -> str:
    s = repr(value)
    return s if len(s) <= 60 else s[:57] + "..."


class _Checker:
    """Checks of one manifest's values; every error names the manifest and the key."""

    def __init__(self, folder: Path, where):
        self.root = Path(folder).resolve()
        self.where = where

    def fail(self, key: str, what: str) -> ValueError:
        return ValueError(f"{self.where}: {key}: {what}")

    def kind(self, value, types, key: str, what: str):
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            raise self.fail(key, f"must be {what}, got {type(value).__name__}")
        return value

    def text(self, value, key: str, limit: int = 1000) -> str:
        self.kind(value, (str,), key, "a string")
        if len(value) > limit:
            raise self.fail(key, f"longer than {limit} characters")
        return value

    def integer(self, value, key: str, lo: int, hi: int) -> int:
        integral = (isinstance(value, int) and not isinstance(value, bool)) or (
            isinstance(value, float) and math.isfinite(value) and value.is_integer()
        )
        if not integral or not lo <= value <= hi:
            raise self.fail(key, f"must be an integer from {lo} to {hi}, got {_show(value)}")
        return int(value)

    def number(self, value, key: str) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) < 1e300
        if not ok or not math.isfinite(value) or value == 0:
            raise self.fail(key, f"must be a finite non-zero number, got {_show(value)}")
        return float(value)

    def array(self, value, shape: tuple, key: str) -> np.ndarray:
        try:
            a = np.asarray(value)
        except (ValueError, TypeError, OverflowError):
            a = np.zeros(0)
        if a.dtype.kind not in "iuf" or a.shape != shape or not np.all(np.isfinite(a)):
            raise self.fail(key, f"must be an array of shape {shape} of finite numbers")
        return a.astype(float)

    def matrix(self, value, key: str) -> np.ndarray:
        """An invertible 3x3 matrix (intrinsics)."""
        K = self.array(value, (3, 3), key)
        with np.errstate(all="ignore"):
            try:
                ok = bool(np.linalg.cond(K) < 1e12)
            except np.linalg.LinAlgError:
                ok = False
        if not ok:
            raise self.fail(key, "must be an invertible matrix")
        return K

    def listed(self, value, key: str, counts: tuple) -> list:
        self.kind(value, (list,), key, "an array")
        if len(value) not in counts:
            raise self.fail(key, f"must have {' or '.join(map(str, counts))} entries, got {len(value)}")
        return value

    def inside(self, value, key: str) -> Path:
        """``value``, a path relative to the pair folder, resolved (symlinks followed); it
        must lie inside the folder."""
        if not isinstance(value, str) or not value or "\x00" in value:
            raise self.fail(key, "must be a non-empty path relative to the pair folder")
        rel = Path(value)
        if rel.is_absolute() or rel.drive:
            raise self.fail(key, f"{_show(value)} is an absolute path: give it relative to the pair folder")
        try:
            full = (self.root / rel).resolve()
        except (OSError, RuntimeError) as exc:
            raise self.fail(key, f"{_show(value)} cannot be resolved ({type(exc).__name__})") from None
        if not full.is_relative_to(self.root):
            raise self.fail(key, f"{_show(value)} lies outside the pair folder (paths and symlinks must stay inside)")
        return full

    def section(self, man: dict, key: str) -> dict:
        return self.kind(man.get(key, {}), (dict,), key, "an object")


_LABEL_KEY = re.compile(r"[0-9]{1,7}")


def _name(c: _Checker, man: dict) -> str | None:
    if "name" not in man:
        return None
    name = c.text(man["name"], "name", 200)
    if not name or any(ch in name for ch in "/\\") or any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        raise c.fail("name", f"{_show(name)} must be 1 to 200 characters without '/', '\\' or control characters")
    return name


def _sizes(c: _Checker, man: dict) -> tuple:
    key = "image_sizes" if "image_sizes" in man else "image_size"
    if key not in man:
        raise c.fail("image_sizes", "missing: [[w1, h1], [w2, h2]] in pixels")
    sizes = c.listed(man[key], key, (2,)) if key == "image_sizes" else [man[key]] * 2
    out = []
    for k, s in enumerate(sizes):
        sk = f"{key}[{k}]" if key == "image_sizes" else key
        w, h = c.listed(s, sk, (2,))
        out.append((c.integer(w, f"{sk}[0]", 1, MAX_IMAGE_SIDE - 1), c.integer(h, f"{sk}[1]", 1, MAX_IMAGE_SIDE - 1)))
    return tuple(out)


def _data_file(c: _Checker, man: dict, key: str) -> DataFile | None:
    if key not in man:
        return None
    sec = c.section(man, key)
    for part in ("file", "format"):
        if part not in sec:
            raise c.fail(f"{key}.{part}", f"missing (formats: {sorted(FORMATS)})" if part == "format" else "missing")
    fmt = sec["format"]
    if not isinstance(fmt, str) or fmt not in FORMATS:
        raise c.fail(f"{key}.format", f"{_show(fmt)} is not one of {sorted(FORMATS)}")
    return DataFile(c.inside(sec["file"], f"{key}.file"), fmt)


def _labels(c: _Checker, man: dict) -> dict:
    if "matches" not in man or "labels" not in man["matches"]:
        return {}
    labels = c.kind(man["matches"]["labels"], (dict,), "matches.labels", "an object {label: meaning}")
    out = {}
    for k, v in labels.items():
        key = f"matches.labels.{str(k)[:20]}"
        if not _LABEL_KEY.fullmatch(str(k)) or int(k) > MAX_LABEL:
            raise c.fail(key, f"a label must be an integer from 0 to {MAX_LABEL}")
        if isinstance(v, dict):
            meaning = c.text(v.get("meaning", ""), f"{key}.meaning")
            role = v.get("role", role_of(meaning))
            if not isinstance(role, str) or role not in ROLES:
                raise c.fail(f"{key}.role", f"{_show(role)} is not one of {sorted(ROLES)}")
        else:
            meaning = c.text(v, key)
            role = role_of(meaning)
        out[int(k)] = (meaning, role)
    return out


def _plane(c: _Checker, p, key: str) -> dict:
    c.kind(p, (dict,), key, "an object {label, n, d}")
    for part in ("label", "n", "d"):
        if part not in p:
            raise c.fail(f"{key}.{part}", "missing")
    n = c.array(p["n"], (3,), f"{key}.n")
    if not np.any(n):
        raise c.fail(f"{key}.n", "must be non-zero")
    out = {"label": c.integer(p["label"], f"{key}.label", 1, MAX_LABEL), "n": n, "d": c.number(p["d"], f"{key}.d")}
    if "name" in p:
        out["name"] = c.text(p["name"], f"{key}.name", 200)
    return out


def _reference(c: _Checker, man: dict) -> dict:
    sec = c.section(man, "reference")
    ref = {}
    for key, shape in (("F", (3, 3)), ("H", (3, 3)), ("R", (3, 3)), ("t", (3,))):
        if key in sec:
            ref[key] = c.array(sec[key], shape, f"reference.{key}")
    if "planes" in sec:
        planes = c.kind(sec["planes"], (list,), "reference.planes", "an array")
        ref["planes"] = [_plane(c, p, f"reference.planes[{k}]") for k, p in enumerate(planes)]
    return ref


def _intrinsics(c: _Checker, man: dict) -> tuple:
    sec = c.section(man, "intrinsics")
    return tuple(c.matrix(sec[k], f"intrinsics.{k}") if k in sec else None for k in ("K1", "K2"))


def check_manifest(man, folder, where=None) -> Manifest:
    """Check a parsed manifest against the schema of the module docstring.

    Parameters
    ----------
    man : object
        The parsed JSON (a dict when valid).
    folder : str or pathlib.Path
        The pair folder: every path of the manifest is resolved in it and must stay inside.
    where : str or pathlib.Path, optional
        What names the manifest in messages (default ``folder/manifest.json``).

    Returns
    -------
    Manifest
        Paths resolved, image sizes as (w, h) int pairs in pixels, K1, K2 (3, 3) or None,
        the reference arrays and the raw JSON.

    Raises
    ------
    ValueError
        Naming the manifest and the key (``matches.format``, ``reference.planes[1].label``,
        ...) of the first thing wrong.
    """
    c = _Checker(Path(folder), where or Path(folder) / "manifest.json")
    c.kind(man, (dict,), "manifest", "a JSON object")
    if "images" not in man:
        raise c.fail("images", "missing: the two image files")
    images = tuple(c.inside(p, f"images[{k}]") for k, p in enumerate(c.listed(man["images"], "images", (2,))))
    maps = c.listed(man.get("label_maps", []), "label_maps", (0, 2))
    K1, K2 = _intrinsics(c, man)
    return Manifest(
        name=_name(c, man),
        images=images,
        image_sizes=_sizes(c, man),
        matches=_data_file(c, man, "matches"),
        labels=_labels(c, man),
        validation=_data_file(c, man, "validation"),
        label_maps=tuple(c.inside(p, f"label_maps[{k}]") for k, p in enumerate(maps)),
        K1=K1,
        K2=K2,
        reference=_reference(c, man),
        raw=man,
    )


def read_manifest(folder) -> Manifest:
    """Read and check a pair folder's ``manifest.json``.

    Parameters
    ----------
    folder : str or pathlib.Path
        The pair folder.

    Returns
    -------
    Manifest
        As :func:`check_manifest` returns it.

    Raises
    ------
    ValueError
        Naming the file and the key: a missing, oversized or non-strict JSON file, or a
        key against the schema.

    Examples
    --------
    >>> from explorer.manifest import read_manifest
    >>> from explorer.pairs import SAMPLE_DIR
    >>> man = read_manifest(SAMPLE_DIR / "corridor")
    >>> man.name, man.image_sizes, man.images[0].name, man.matches.format
    ('corridor', ((512, 512), (512, 512)), 'corrA.png', 'x1 y1 1 x2 y2 1 label')
    """
    where = Path(folder) / "manifest.json"
    return check_manifest(parse_json(read_limited(where, MAX_MANIFEST_BYTES, "manifest"), where), folder, where)
