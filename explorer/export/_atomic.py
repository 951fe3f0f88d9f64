"""Atomic writes of files a library writes by name, and of a folder of files.

A failure never leaves a half-written file (or a half-replaced model) in place of a good
one: data go to a temporary beside the target, are flushed to disk, then renamed over it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager, suppress
from pathlib import Path


def _fsync(path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


@contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path`` (ending in ``suffix``, default the path's own,
    so that a writer choosing its format by suffix chooses right); once the block succeeds
    it is flushed and renamed over ``path``, on a failure it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_folder(folder, files: dict) -> Path:
    """Write ``files`` (name -> bytes) into ``folder`` all or nothing.

    They are staged in a temporary folder beside ``folder``; a new folder is then renamed
    into place in one step. Into an existing folder each file is renamed over its old self
    (atomic per file) after a hard link (or copy) of the old one is kept, and a failure
    part-way puts the files already moved back. Other files of the folder are left alone."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    try:
        for name, data in files.items():
            with open(stage / name, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        if folder.is_dir():
            _move_in(stage, folder, list(files))
        else:
            os.replace(stage, folder)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return folder


def _move_in(stage: Path, folder: Path, names: list) -> None:
    moved = []  # (name, backup or None)
    try:
        for name in names:
            dst, backup = folder / name, None
            if dst.exists():
                backup = stage / f"{name}.old"
                try:
                    os.link(dst, backup)
                except OSError:
                    shutil.copy2(dst, backup)
            os.replace(stage / name, dst)
            moved.append((name, backup))
    except BaseException:
        for name, backup in reversed(moved):
            with suppress(OSError):
                if backup is None:
                    os.unlink(folder / name)
                else:
                    os.replace(backup, folder / name)
        raise
