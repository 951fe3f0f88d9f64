"""Atomic, verified writes of a file or of a folder of files.

A failed or killed write never leaves a partial file (or a half-replaced folder) under the
final name, and never reports success for data that did not reach the file:

* **A file** goes to a temporary ``.<name>.<8 random characters>.tmp`` beside it, created
  with mode ``0o666 & ~umask`` (as ``open`` would; not ``mkstemp``'s 0600), written with
  ``os.write`` until every byte is out, fsynced, then **verified**: its size and its bytes,
  read back, must be what was written, and the caller's ``check`` (a format's own parse of
  those bytes) must pass. Only then is it renamed over the target and the folder fsynced.
  Any failure (ENOSPC, a short write, a check) removes the temporary, keeps the previous
  file byte for byte, and raises (OSError, or the check's ValueError) naming the path.
* **A folder** (:func:`atomic_write_folder`) is written whole into a hidden sibling
  ``.<name>.swap-new`` and swapped in: in one step where the system can exchange two
  folders (Linux ``renameat2(RENAME_EXCHANGE)``), else by renaming the old folder to
  ``.<name>.swap-old`` and the new one into place. A writer killed between those two renames
  is finished or rolled back by the next write (or :func:`recover_folder`): a reader finds
  the complete old model or the complete new one, never a mix.
* **Stale temporaries** of a target (left by a killed writer) are removed by the next write
  to it once they are older than :data:`STALE_AGE` seconds; a live writer's are fresher.
"""

from __future__ import annotations

import ctypes
import errno
import functools
import os
import re
import secrets
import shutil
import stat
import sys
import time
from contextlib import contextmanager, suppress
from pathlib import Path

#: Seconds after which a temporary of a target is taken as left by a killed writer.
STALE_AGE = 600.0
#: Seconds a folder writer waits for another one writing beside it.
LOCK_TIMEOUT = 60.0
_CHUNK = 1 << 20
_ALPHABET = "abcdefghijklmnopqrstuvwxyz0123456789_"
_RENAME_EXCHANGE, _AT_FDCWD = 2, -100


def named_path(path, name: str = "path") -> Path:
    """``path`` as a Path; a ValueError naming ``name`` when it names no file or folder of its
    own (``""``, ``"."``, ``".."``, a root: writing there would write into the current folder)."""
    p = Path(path)
    if p.name in ("", ".", ".."):
        raise ValueError(f"{name} must name a file or folder, got {str(path)!r}")
    return p


def target_path(path, name: str = "path") -> Path:
    """:func:`named_path` ``path`` whose folder exists (created when missing); a ValueError
    naming ``name`` when a file is in the way of its folder."""
    p = named_path(path, name)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as e:
        raise ValueError(f"{name} {str(p)!r}: its folder {str(p.parent)!r} cannot be created ({e.strerror})") from e
    return p


def remove_stale_temps(path, max_age: float = STALE_AGE) -> list:
    """Remove the temporaries of ``path`` (``.<name>.<8 characters>.tmp`` beside it) last
    modified more than ``max_age`` seconds ago; returns the paths removed."""
    path = Path(path)
    pattern = re.compile(rf"\.{re.escape(path.name)}\.[a-z0-9_]{{8}}\.tmp")
    removed, now = [], time.time()
    with suppress(FileNotFoundError), os.scandir(path.parent) as entries:
        for e in entries:
            if not pattern.fullmatch(e.name):
                continue
            with suppress(FileNotFoundError):
                if now - e.stat(follow_symlinks=False).st_mtime > max_age:
                    _remove(Path(e.path))
                    removed.append(Path(e.path))
    return removed


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with suppress(FileNotFoundError):
            os.unlink(p)


def _fsync_dir(folder) -> None:
    """Make a rename in ``folder`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        with suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def _write_all(fd: int, data, path: Path) -> None:
    view, done = memoryview(data).cast("B"), 0
    try:
        while done < len(view):
            n = os.write(fd, view[done : done + _CHUNK])
            if n <= 0:
                raise OSError(errno.EIO, "the system wrote nothing")
            done += n
        os.fsync(fd)
    except OSError as e:
        raise OSError(e.errno, f"{e.strerror} while writing {path} ({done} of {len(view)} bytes written)") from e


def _verify(tmp: Path, data: bytes, path: Path, check) -> None:
    size = os.stat(tmp).st_size
    if size != len(data):
        raise OSError(errno.EIO, f"{path}: {len(data)} bytes written but {size} on disk; the previous file is kept")
    with open(tmp, "rb") as f:
        back = f.read()
    if back != data:
        raise OSError(errno.EIO, f"{path}: the bytes read back differ from those written; the previous file is kept")
    if check is not None:
        try:
            check(back)
        except ValueError as e:
            raise ValueError(f"{path}: the file written does not read back ({e}); the previous file is kept") from e


def _write_new(dest: Path, data: bytes, path: Path, mode: int, check) -> None:
    """Create ``dest`` (it must not exist), write, fsync and verify ``data`` in it."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(dest, flags, mode)
    try:
        _write_all(fd, data, path)
    finally:
        os.close(fd)
    _verify(dest, data, path, check)


def atomic_write_bytes(path, data: bytes, *, check=None, mode: int = 0o666) -> Path:
    """Write bytes to a file atomically and verified (see the module's docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write; its folder must exist.
    data : bytes
        The whole content.
    check : callable, optional
        Called with the bytes read back from the temporary; raises ValueError when they are
        not a valid file.
    mode : int
        Permission bits of a new file, masked by the umask.

    Returns
    -------
    pathlib.Path
        The path written. On any failure the previous file is left as it was.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from explorer.io import atomic_write_bytes
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = atomic_write_bytes(pathlib.Path(folder) / "a.txt", b"hello")
    ...     path.read_bytes(), sorted(p.name for p in path.parent.iterdir())  # no temporary left
    (b'hello', ['a.txt'])
    """
    path = target_path(path)
    remove_stale_temps(path)
    while True:
        tmp = path.parent / f".{path.name}.{''.join(secrets.choice(_ALPHABET) for _ in range(8))}.tmp"
        if not os.path.lexists(tmp):
            break
    try:
        _write_new(tmp, bytes(data), path, mode, check)
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path, text: str, *, check=None, mode: int = 0o666) -> Path:
    """Write UTF-8 ``text`` to ``path`` as :func:`atomic_write_bytes` does."""
    return atomic_write_bytes(path, text.encode("utf-8"), check=check, mode=mode)


# --- folders --------------------------------------------------------------------------


def _generations(folder: Path) -> tuple:
    return folder.parent / f".{folder.name}.swap-new", folder.parent / f".{folder.name}.swap-old"


@contextmanager
def _locked(parent: Path):
    """Hold an advisory lock on the folder ``parent`` (one folder writer at a time there;
    released by the system when its holder dies). No lock where the system has none."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    fd = os.open(parent, os.O_RDONLY)
    try:
        deadline = time.monotonic() + LOCK_TIMEOUT
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"another writer has held the folder {parent} for {LOCK_TIMEOUT:g} s") from None
                time.sleep(0.01)
            except OSError:  # a file system without locks
                break
        yield
    finally:
        os.close(fd)


def _recover(folder: Path) -> None:
    new, old = _generations(folder)
    if not os.path.lexists(folder) and os.path.lexists(old):
        # a swap died between its renames: the new folder is complete (the old one is only
        # moved aside once it is), so finish it; with no new folder left, roll back
        os.rename(new if os.path.lexists(new) else old, folder)
    for leftover in (new, old):
        if os.path.lexists(leftover):
            _remove(leftover)


def recover_folder(folder) -> Path:
    """Finish or roll back a folder swap of :func:`atomic_write_folder` that was killed
    part-way, and remove its leftovers; returns the folder. A no-op when none died."""
    folder = Path(folder)
    if folder.parent.is_dir():
        with _locked(folder.parent):
            _recover(folder)
    return folder


@functools.lru_cache(maxsize=1)
def _libc_renameat2():
    if not sys.platform.startswith("linux"):
        return None
    with suppress(OSError, AttributeError):
        fn = ctypes.CDLL(None, use_errno=True).renameat2
        fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
        return fn
    return None


def _exchange(a: Path, b: Path) -> bool:
    """Swap the paths ``a`` and ``b`` in one step; False where the system cannot."""
    fn = _libc_renameat2()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def _swap_in(new: Path, folder: Path, old: Path) -> None:
    """Put the complete folder ``new`` in the place of ``folder`` (existing); the previous
    one ends at ``new`` (exchanged) or ``old`` (two renames), to be removed."""
    if _exchange(new, folder):
        return
    os.rename(folder, old)
    try:
        os.rename(new, folder)
    except BaseException:
        os.rename(old, folder)
        raise


def _carry(folder: Path, new: Path, names) -> None:
    """Hard-link (or copy) the files of ``folder`` that are not ``names`` into ``new``."""
    with os.scandir(folder) as entries:
        for e in entries:
            if e.name in names:
                continue
            if e.is_symlink():
                os.symlink(os.readlink(e.path), new / e.name)
            elif e.is_file(follow_symlinks=False):
                try:
                    os.link(e.path, new / e.name)
                except OSError:
                    shutil.copy2(e.path, new / e.name)
            else:
                raise ValueError(
                    f"folder {str(folder)!r} holds {e.name!r}, which is not a file: it is replaced as a whole, "
                    "so it may hold files only (write into a folder of its own)"
                )


def atomic_write_folder(folder, files: dict, *, check=None, mode: int = 0o666) -> Path:
    """Write ``files`` (name -> bytes) as the folder ``folder``, all or nothing.

    The files are written and verified (each read back) in a hidden sibling, which then
    replaces ``folder`` as a whole (see the module's docstring). Files of an existing
    ``folder`` that are not in ``files`` are kept (hard-linked into the new one); a
    subfolder in it raises a ValueError before anything is written. ``check`` is called
    with the dict of bytes read back and raises ValueError when they are not a valid
    whole. Returns the folder; on any failure the previous one is left as it was."""
    folder = target_path(folder, "folder")
    if folder.is_symlink():
        folder = folder.resolve()
    if os.path.lexists(folder) and not folder.is_dir():
        raise ValueError(f"folder {str(folder)!r} is a file, not a folder")
    new, old = _generations(folder)
    with _locked(folder.parent):
        _recover(folder)
        remove_stale_temps(folder)
        os.mkdir(new)
        try:
            if folder.is_dir():
                os.chmod(new, stat.S_IMODE(os.stat(folder).st_mode))
                _carry(folder, new, files)
            for name, data in files.items():
                _write_new(new / name, bytes(data), folder / name, mode, None)
            if check is not None:
                _check_folder(new, files, folder, check)
            _fsync_dir(new)
            if folder.is_dir():
                _swap_in(new, folder, old)
            else:
                os.rename(new, folder)
            _fsync_dir(folder.parent)
        finally:  # leftovers go, except an old folder whose move back failed (the next write restores it)
            if os.path.lexists(folder) or not os.path.lexists(old):
                for leftover in (new, old):
                    if os.path.lexists(leftover):
                        _remove(leftover)
    return folder


def _check_folder(new: Path, files: dict, folder: Path, check) -> None:
    back = {name: (new / name).read_bytes() for name in files}
    try:
        check(back)
    except ValueError as e:
        raise ValueError(f"{folder}: the files written do not read back ({e}); the previous folder is kept") from e
