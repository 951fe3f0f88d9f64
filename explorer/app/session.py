"""Session files of the app: reading them with bounds (regular files only, at most
:data:`MAX_SESSION_BYTES`, nesting errors caught) into a checked
:class:`~explorer.app.session_schema.SessionContent`, and writing a copy atomically without
replacing an existing file unless asked to. Where the autosaves live is
:mod:`explorer.app.session_store`."""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

from explorer.app.session_schema import (
    SESSION_FORMAT,
    SESSION_VERSION,
    SessionContent,
    SessionError,
    check_session,
)
from explorer.io import atomic_write_text
from explorer.manifest import read_limited

MAX_SESSION_BYTES = 64 * 2**20

__all__ = [
    "MAX_SESSION_BYTES",
    "SESSION_FORMAT",
    "SESSION_VERSION",
    "SessionContent",
    "SessionError",
    "parse_session",
    "read_session",
    "session_dir",
    "session_text",
    "write_session_copy",
]


def session_dir() -> Path:
    """The session store: ``$EXPLORER_SESSION_DIR`` or ``~/.explorer/sessions``."""
    return Path(os.environ.get("EXPLORER_SESSION_DIR") or Path.home() / ".explorer" / "sessions").expanduser()


def parse_session(text: str, where) -> SessionContent:
    """The checked content of a session file's ``text`` (``where`` names it in messages)."""
    try:
        data = json.loads(text)
    except RecursionError:
        raise SessionError(f"session file {where} is corrupt (nested too deeply to be a session)") from None
    except ValueError as exc:
        raise SessionError(f"session file {where} is corrupt (not JSON: {exc})") from None
    return check_session(data, where)


def _read_bounded(path: Path) -> str:
    try:
        raw = read_limited(path, MAX_SESSION_BYTES, "session")
    except ValueError as exc:  # missing, not a regular file, too large, unreadable
        raise SessionError(f"cannot read {exc}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SessionError(f"session file {path} is corrupt (not UTF-8: {exc.reason} at byte {exc.start})") from None


def read_session(path) -> SessionContent:
    """The checked content of the session file ``path``; raises :class:`SessionError` saying
    why it cannot be used and that nothing was loaded. A file that is not a regular file (a
    device, a pipe) or larger than :data:`MAX_SESSION_BYTES` is refused without reading it."""
    path = Path(path)
    try:
        return parse_session(_read_bounded(path), path)
    except SessionError as exc:
        raise SessionError(f"{exc}; nothing was loaded") from None


def _plain(value):
    """A JSON stand-in for what an option may hold beyond JSON (a set, a numpy value, ...)."""
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=repr)
    if hasattr(value, "tolist"):
        return value.tolist()
    return repr(value)


def session_text(data: dict) -> str:
    """The JSON text of a session dict (compact). Option values JSON has no type for are
    written as lists or their repr, so that an odd option never stops the matches being saved."""
    return json.dumps(data, separators=(",", ":"), default=_plain)


def write_session_copy(path, data: dict, *, overwrite: bool = False) -> Path:
    """Write the session ``data`` to ``path`` atomically (temp file + fsync + rename). An
    existing ``path`` raises ``FileExistsError`` unless ``overwrite``: the new file is linked
    into place, which fails rather than replace one that appeared meanwhile. ``OSError`` on
    failure."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder")
    if overwrite:
        return atomic_write_text(path, session_text(data))
    if path.exists():
        raise FileExistsError(f"{path} exists")
    staged = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")  # complete before it is linked
    atomic_write_text(staged, session_text(data))
    try:
        os.link(staged, path)
    except FileExistsError:
        raise
    except OSError:  # a file system without hard links: check, then rename
        if path.exists():
            raise FileExistsError(f"{path} exists") from None
        os.replace(staged, path)
    finally:
        staged.unlink(missing_ok=True)
    return path
