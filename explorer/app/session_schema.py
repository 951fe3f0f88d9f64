"""The schema of a session file, checked in one place: :func:`check_session` turns the parsed
JSON into a :class:`SessionContent` or raises :class:`SessionError` naming the key at fault.

Version 2 (written now) records the pair's identity (see :mod:`explorer.app.pair_source`);
version 1 files (the earlier layout, without it) are read too; newer versions are refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from explorer.app.state import MODELS

SESSION_FORMAT = "explorer-session"
SESSION_VERSION = 2
PAIR_KINDS = ("bundled", "folder", "images")
IDENTITY_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
MAX_NAME_CHARS = 300
# the arguments the app passes to an estimator or matcher itself: never options of a file
RESERVED_OPTIONS = frozenset(
    {"x1", "x2", "method", "rng", "progress", "cancel", "lines1", "lines2", "image1", "image2", "s1", "s2"}
)


class SessionError(ValueError):
    """A session file that cannot be used (unreadable, too large, corrupt, not a session,
    of a newer version, or of a pair that cannot be found)."""


@dataclass
class SessionContent:
    """A checked session: ``pair`` (the file's pair record: name, and for version 2 identity
    and kind, maybe folder, images, sources), matches ``x1``, ``x2`` (N, 2) and segments
    ``s1``, ``s2`` (M, 4) in pixels of the image files, the estimator and matcher settings."""

    version: int
    pair: dict
    x1: np.ndarray
    x2: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    model: str = "fundamental"
    method: str = "usac"
    options: dict = field(default_factory=dict)
    matcher: str = "sift"
    matcher_options: dict = field(default_factory=dict)
    saved_at: str = ""

    @property
    def counts(self) -> str:
        """How many matches and segment matches, in words."""
        return f"{len(self.x1)} matches, {len(self.s1)} segments"


def _fail(where, key: str, problem: str):
    raise SessionError(f"session file {where}: {key}: {problem}")


_KIND_NAMES = {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}


def _kind_of(value) -> str:
    return _KIND_NAMES.get(type(value), type(value).__name__)


def _get(obj: dict, key: str, types, where, prefix: str, default=None, *, required=False):
    if key not in obj:
        if required:
            _fail(where, prefix + key, "missing")
        return default
    value = obj[key]
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
        _fail(where, prefix + key, f"{_kind_of(value)} where {types[0].__name__} expected")
    return value


def _version(data: dict, where) -> int:
    v = _get(data, "version", (int,), where, "", required=True)
    if v > SESSION_VERSION:
        newer = f"{v} is newer than this app reads (up to {SESSION_VERSION}): update explorer to open it"
        _fail(where, "version", newer)
    if v < 1:
        _fail(where, "version", f"unknown session version {v}")
    return v


def _rows(block: dict, key: str, cols: int, where, prefix: str) -> np.ndarray:
    value = _get(block, key, (list,), where, prefix, required=True)
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):  # not numbers, ragged, or an int beyond float
        _fail(where, prefix + key, f"rows of {cols} numbers expected")
    if a.size == 0:
        return np.zeros((0, cols))
    if a.ndim != 2 or a.shape[1] != cols:
        _fail(where, prefix + key, f"rows of {cols} numbers expected, got an array of shape {a.shape}")
    if not np.isfinite(a).all():
        _fail(where, prefix + key, "NaN or infinite coordinates")
    return a


def _pairs_of_rows(data: dict, key: str, names, cols: int, where):
    block = _get(data, key, (dict,), where, "", required=True)
    a, b = (_rows(block, n, cols, where, f"{key}.") for n in names)
    if len(a) != len(b):
        _fail(where, f"{key}.{names[1]}", f"{len(b)} rows where {names[0]} has {len(a)}")
    return a, b


def _str_list(pair: dict, key: str, where):
    value = _get(pair, key, (list,), where, "pair.")
    if value is not None and (len(value) != 2 or not all(isinstance(p, str) for p in value)):
        _fail(where, f"pair.{key}", "two file paths expected")
    return value


def _pair(data: dict, version: int, where) -> dict:
    pair = _get(data, "pair", (dict,), where, "", required=True)
    name = _get(pair, "name", (str,), where, "pair.", required=True)
    if not name or len(name) > MAX_NAME_CHARS:
        _fail(where, "pair.name", f"a name of 1 to {MAX_NAME_CHARS} characters expected")
    out = {"name": name}
    if version >= 2:
        ident = _get(pair, "identity", (str,), where, "pair.", required=True)
        if not IDENTITY_RE.match(ident):
            _fail(where, "pair.identity", f"{ident[:80]!r} is not a pair identity")
        kind = _get(pair, "kind", (str,), where, "pair.", required=True)
        if kind not in PAIR_KINDS:
            _fail(where, "pair.kind", f"{kind[:40]!r} is not one of {PAIR_KINDS}")
        out.update(identity=ident, kind=kind)
    folder = _get(pair, "folder", (str,), where, "pair.")
    if folder is not None:
        out["folder"] = folder
    for key in ("images", "sources"):
        value = _str_list(pair, key, where)
        if value is not None:
            out[key] = list(value)
    return out


def _options(settings: dict, key: str, where) -> dict:
    value = _get(settings, key, (dict,), where, "settings.", {})
    for k in value:
        if not k.isidentifier() or k in RESERVED_OPTIONS:
            _fail(where, f"settings.{key}", f"{k[:40]!r} is not an option name")
    return dict(value)


def _settings(data: dict, where) -> dict:
    from explorer.app.controller import methods  # the estimators the app offers (imported late: it imports us)

    cfg = _get(data, "settings", (dict,), where, "", required=True)
    model = _get(cfg, "model", (str,), where, "settings.", "fundamental")
    if model not in MODELS:
        _fail(where, "settings.model", f"{model[:40]!r} is not one of {MODELS}")
    method = _get(cfg, "method", (str,), where, "settings.", "usac")
    if method not in methods(model):
        _fail(where, "settings.method", f"{method[:40]!r} is not a {model} method")
    matcher = _get(cfg, "matcher", (str,), where, "settings.", "sift")
    return {
        "model": model,
        "method": method,
        "options": _options(cfg, "options", where),
        "matcher": matcher,
        "matcher_options": _options(cfg, "matcher_options", where),
    }


def check_session(data, where) -> SessionContent:
    """``data`` (parsed JSON of the file ``where``) checked as a session: format, version (1 or
    2; a newer one is refused with a message saying so), pair, matches, segments, settings.
    Raises :class:`SessionError` naming the key that is wrong."""
    if not isinstance(data, dict) or data.get("format") != SESSION_FORMAT:
        raise SessionError(f"{where} is not an explorer session file")
    version = _version(data, where)
    pair = _pair(data, version, where)
    x1, x2 = _pairs_of_rows(data, "matches", ("x1", "x2"), 2, where)
    s1, s2 = _pairs_of_rows(data, "segments", ("s1", "s2"), 4, where)
    saved_at = _get(data, "saved_at", (str,), where, "", "")
    _get(data, "result", (dict, type(None)), where, "")
    return SessionContent(version, pair, x1, x2, s1, s2, saved_at=saved_at[:64], **_settings(data, where))
