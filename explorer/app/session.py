"""Session files of the app: one JSON file per pair with the hand-picked matches, segments,
settings and a summary of the result, written atomically after every edit; the file it
replaces, when it was a good session, is kept as ``<file>.bak``, and a corrupt file is
reported without touching either."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np

from explorer.io import atomic_write_text

SESSION_FORMAT = "explorer-session"
SESSION_VERSION = 1


class SessionError(ValueError):
    """A session file that cannot be read (corrupt, not a session, or of another pair)."""


def session_dir() -> Path:
    """Where sessions are autosaved: ``$EXPLORER_SESSION_DIR`` or ``~/.explorer/sessions``."""
    return Path(os.environ.get("EXPLORER_SESSION_DIR") or Path.home() / ".explorer" / "sessions").expanduser()


def default_session_path(pair_name: str) -> Path:
    """The autosave file of a pair: ``session_dir() / <pair name>.json``."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", pair_name).strip("._") or "session"
    return session_dir() / f"{safe}.json"


def backup_path(path) -> Path:
    """The last good copy of a session file: ``<path>.bak``."""
    path = Path(path)
    return path.with_name(path.name + ".bak")


def parse_session(text: str, path) -> dict:
    """The checked content of a session file's ``text`` (``path`` names it in messages);
    raises :class:`SessionError` saying what is wrong."""
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise SessionError(f"session file {path} is corrupt (not JSON: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != SESSION_FORMAT:
        raise SessionError(f"{path} is not an explorer session file")
    try:
        for key, cols in (("matches", ("x1", "x2")), ("segments", ("s1", "s2"))):
            a, b = (np.asarray(data[key][c], float) for c in cols)
            width = 2 if key == "matches" else 4
            a, b = a.reshape(-1, width), b.reshape(-1, width)
            if len(a) != len(b) or not (np.isfinite(a).all() and np.isfinite(b).all()):
                raise ValueError(f"{key}: two lists of the same length of finite numbers expected")
        if not isinstance(data["settings"], dict) or not isinstance(data["pair"], dict):
            raise ValueError("settings and pair must be objects")
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"session file {path} is corrupt ({exc})") from None
    return data


def read_session(path) -> dict:
    """The checked content of the session file ``path``; raises :class:`SessionError` whose
    message says why it cannot be used and that nothing was loaded, and where the last good
    copy is when there is one (both files are left as they are)."""
    path = Path(path)
    try:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise SessionError(f"cannot read session {path}: {exc}") from None
        return parse_session(text, path)
    except SessionError as exc:
        bak = backup_path(path)
        where = f"; the last good copy is kept at {bak}" if bak.is_file() else ""
        raise SessionError(f"{exc}; nothing was loaded{where}") from None


def write_session(path, data: dict, last_written=None) -> tuple:
    """Write the session ``data`` to ``path`` atomically, keeping the file it replaces as
    ``<path>.bak`` when that was a good session (a file this process did not write last,
    ``last_written`` = (path, mtime_ns, size), is checked first: a corrupt one never replaces
    the last good copy). Returns the new (path, mtime_ns, size); raises ``OSError``."""
    path = Path(path)
    if path.is_file():
        st = path.stat()
        try:
            if last_written != (path, st.st_mtime_ns, st.st_size):
                parse_session(path.read_text(encoding="utf-8"), path)
            shutil.copy2(path, backup_path(path))
        except (SessionError, UnicodeDecodeError):
            pass
    atomic_write_text(path, json.dumps(data, separators=(",", ":")))
    st = path.stat()
    return path, st.st_mtime_ns, st.st_size
