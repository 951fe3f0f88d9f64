"""The session store: one autosave per pair identity, a rotating history of versions, and the
images of the user's own pairs, all under one folder (:func:`explorer.app.session.session_dir`)::

    <store>/<identity>/current.json            the working session of the pair (every edit)
    <store>/<identity>/pair.json               its pair record (name, images: the pair picker)
    <store>/<identity>/versions/v<ns>_<N>m_<M>s_<reason>.json
                                               the last HISTORY versions, oldest dropped first
    <store>/images/<sha256><suffix>            own pairs' images, content-addressed

Every file is written atomically (temp file in the same folder + fsync + rename): a kill at
any moment leaves the previous or the new file under its name, never a partial one. Temp
files left by a kill (``.*.tmp``) are removed on a later write to their folder once they are
:data:`STALE_TMP_AGE` seconds old (a younger one may be another process's write in flight).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from explorer.app.session import SessionContent, SessionError, read_session, session_text
from explorer.app.session_schema import IDENTITY_RE, MAX_NAME_CHARS
from explorer.io import atomic_write_bytes, atomic_write_text
from explorer.manifest import read_limited

HISTORY = 20
VERSION_INTERVAL = 60.0  # s: an edit's autosave also becomes a version when the newest is this old
STALE_TMP_AGE = 60.0  # s
MAX_RECORD_BYTES = 64 * 2**10
REASONS = ("edit", "before-start-empty", "before-open", "before-restore")
_VERSION_RE = re.compile(r"^v(\d{20})_(\d+)m_(\d+)s_([a-z-]+)\.json$")


@dataclass(frozen=True)
class Version:
    """One saved version of a pair's session: ``id`` (its file's stem), ``saved_ns`` (ns since
    the epoch), the counts, and ``reason`` (one of :data:`REASONS`)."""

    id: str
    saved_ns: int
    n_matches: int
    n_segments: int
    reason: str

    @property
    def saved_at(self) -> str:
        """Local time, to the second."""
        return local_time(self.saved_ns / 1e9)

    @property
    def label(self) -> str:
        """The version as the picker lists it: when, what, how many."""
        what = "" if self.reason == "edit" else f" ({self.reason.replace('-', ' ')})"
        return f"{self.saved_at}: {self.n_matches} matches, {self.n_segments} segments{what}"


def local_time(seconds: float) -> str:
    """``seconds`` since the epoch as local "YYYY-MM-DD HH:MM:SS"."""
    return _dt.datetime.fromtimestamp(seconds).strftime("%Y-%m-%d %H:%M:%S")


def clean_stale_temp_files(folder: Path, max_age: float = STALE_TMP_AGE) -> int:
    """Remove the ``.*.tmp`` files of ``folder`` older than ``max_age`` s; how many were removed."""
    removed, now = 0, time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for e in entries:
        if e.name.startswith(".") and e.name.endswith(".tmp"):
            try:
                if now - e.stat(follow_symlinks=False).st_mtime >= max_age:
                    os.unlink(e.path)
                    removed += 1
            except OSError:
                pass  # gone meanwhile, or not ours to remove
    return removed


class SessionStore:
    """The store under ``root`` (see the module docstring). ``history``: versions kept per
    pair; ``version_interval``: seconds between the versions that edits make (0: every save)."""

    def __init__(self, root, *, history: int = HISTORY, version_interval: float = VERSION_INTERVAL):
        self.root = Path(root)
        self.history = int(history)
        self.version_interval = float(version_interval)

    # ------------------------------------------------------------------ paths
    def folder(self, identity: str) -> Path:
        """The store's folder of the pair ``identity``."""
        if not IDENTITY_RE.match(identity) or identity == "images":
            raise ValueError(f"identity: {identity!r} is not a pair identity")
        return self.root / identity

    def current_path(self, identity: str) -> Path:
        """The working session's file (``current.json``) of the pair ``identity``."""
        return self.folder(identity) / "current.json"

    def versions_folder(self, identity: str) -> Path:
        """The folder of the pair's rotating history of versions."""
        return self.folder(identity) / "versions"

    # ---------------------------------------------------------------- reading
    def read_current(self, identity: str) -> SessionContent | None:
        """The pair's autosave, None when it has none; :class:`SessionError` when unreadable."""
        path = self.current_path(identity)
        if not path.exists():
            return None
        return read_session(path)

    def set_aside(self, identity: str) -> Path:
        """Rename an unreadable autosave to ``current.unreadable-<ns>.json`` (kept, never
        written over) so that the next autosave does not replace it; the new name."""
        path = self.current_path(identity)
        aside = path.with_name(f"current.unreadable-{time.time_ns()}.json")
        os.replace(path, aside)
        return aside

    def versions(self, identity: str) -> list[Version]:
        """The pair's versions, newest first (read from the file names: no file is opened)."""
        try:
            names = os.listdir(self.versions_folder(identity))
        except OSError:
            return []
        out = []
        for n in names:
            m = _VERSION_RE.match(n)
            if m:
                out.append(Version(n[:-5], int(m[1]), int(m[2]), int(m[3]), m[4]))
        return sorted(out, key=lambda v: v.saved_ns, reverse=True)

    def own_pairs(self) -> list[tuple[str, str]]:
        """(identity, name) of the own pairs (not bundled) the store knows (opened once: their
        pair record), by name."""
        out = []
        for pair_file in self.root.glob("sha256-*/pair.json"):
            record = self.pair_record(pair_file.parent.name)
            name = record.get("name") if record else None
            if isinstance(name, str):
                out.append((pair_file.parent.name, name[:MAX_NAME_CHARS]))
        return sorted(out, key=lambda t: (t[1], t[0]))

    def pair_record(self, identity: str) -> dict | None:
        """The pair record (``pair.json``) of ``identity``; None when missing or unreadable
        (its session can still be opened as a file)."""
        try:
            record = json.loads(read_limited(self.folder(identity) / "pair.json", MAX_RECORD_BYTES, "pair record"))
        except (ValueError, OSError, TypeError, RecursionError):
            return None
        return record if isinstance(record, dict) else None

    def remember_pair(self, identity: str, record: dict) -> None:
        """Write the pair record of ``identity`` (the pair picker's entry) unless it has one."""
        folder = self.folder(identity)
        if not (folder / "pair.json").is_file():
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_text(folder / "pair.json", json.dumps(record))

    def read_version(self, identity: str, version_id: str) -> SessionContent:
        """The content of version ``version_id`` of the pair ``identity`` (checked as every session file)."""
        if not _VERSION_RE.match(f"{version_id}.json"):
            raise SessionError(f"no version {version_id!r} of {identity}")
        return read_session(self.versions_folder(identity) / f"{version_id}.json")

    # ---------------------------------------------------------------- writing
    def save(self, identity: str, data: dict) -> bool:
        """Write ``data`` as the pair's autosave, and as a version too when the newest version
        is :attr:`version_interval` old or there is none. True when a version was added.
        ``OSError`` on failure (the previous files are then left as they were)."""
        folder = self.folder(identity)
        folder.mkdir(parents=True, exist_ok=True)
        clean_stale_temp_files(folder)
        atomic_write_text(folder / "current.json", session_text(data))
        self.remember_pair(identity, data["pair"])
        newest = self.versions(identity)[:1]
        if newest and time.time_ns() - newest[0].saved_ns < self.version_interval * 1e9:
            return False
        self.add_version(identity, data, "edit")
        return True

    def add_version(self, identity: str, data: dict, reason: str) -> Version:
        """Keep ``data`` as a version of the pair (``reason`` one of :data:`REASONS`), then drop
        the oldest beyond :attr:`history`."""
        if reason not in REASONS:
            raise ValueError(f"reason: {reason!r} is not one of {REASONS}")
        folder = self.versions_folder(identity)
        folder.mkdir(parents=True, exist_ok=True)
        clean_stale_temp_files(folder)
        n_m, n_s = len(data["matches"]["x1"]), len(data["segments"]["s1"])
        ns = time.time_ns()
        v = Version(f"v{ns:020d}_{n_m}m_{n_s}s_{reason}", ns, n_m, n_s, reason)
        atomic_write_text(folder / f"{v.id}.json", session_text(data))
        for old in self.versions(identity)[self.history :]:
            (folder / f"{old.id}.json").unlink(missing_ok=True)
        return v

    def store_image(self, digest: str, suffix: str, data: bytes) -> Path:
        """The content-addressed copy ``images/<digest><suffix>`` of an image's bytes (written
        atomically unless it is already there with the same size)."""
        folder = self.root / "images"
        suffix = suffix.lower() if re.fullmatch(r"\.[A-Za-z0-9]{1,8}", suffix or "") else ""
        path = folder / f"{digest}{suffix}"
        if path.is_file() and path.stat().st_size == len(data):
            return path
        folder.mkdir(parents=True, exist_ok=True)
        clean_stale_temp_files(folder)
        return atomic_write_bytes(path, data)
