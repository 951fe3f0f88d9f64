"""explorer.io: atomic, verified writes of files and folders.

Modes follow the umask; stale temporaries of a killed writer go on the next write (by age);
a full disk, a short or a lying write, a failed check or a failed rename keep the previous
file byte for byte; a folder is swapped in whole, and a swap killed between its renames is
finished or rolled back by the next write.
"""

import errno
import os
import stat
import time

import pytest

import explorer.io as eio
from explorer.io import (
    STALE_AGE,
    atomic_write_bytes,
    atomic_write_folder,
    atomic_write_text,
    recover_folder,
    remove_stale_temps,
)


@pytest.fixture
def umask():
    """``os.umask``, the process's umask restored after the test."""
    saved = os.umask(0o022)
    yield os.umask
    os.umask(saved)


def mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


def names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_files_get_the_umask_mode_not_0600(tmp_path, umask):
    for mask in (0o022, 0o027, 0o002):
        umask(mask)
        p = atomic_write_text(tmp_path / f"a{mask:o}.txt", "x")
        assert mode(p) == 0o666 & ~mask
        f = atomic_write_folder(tmp_path / f"m{mask:o}", {"a.txt": b"a"})
        assert mode(f / "a.txt") == 0o666 & ~mask and mode(f) == 0o777 & ~mask
    umask(0o022)
    assert mode(atomic_write_bytes(tmp_path / "secret", b"k", mode=0o600)) == 0o600


def temp_of(target, token, age):
    """A temporary a killed writer of ``target`` would leave, last modified ``age`` s ago."""
    p = target.parent / f".{target.name}.{token}.tmp"
    p.write_bytes(b"partial")
    t = time.time() - age
    os.utime(p, (t, t))
    return p


def test_stale_temporaries_of_the_target_go_on_the_next_write_fresh_ones_stay(tmp_path):
    target = tmp_path / "scene.ply"
    stale = [temp_of(target, tok, STALE_AGE + 60) for tok in ("abcdefgh", "0123_xyz")]
    fresh = temp_of(target, "live0001", 5)  # a live writer's: it writes as it goes
    other = temp_of(tmp_path / "other.ply", "abcdefgh", STALE_AGE + 60)
    unrelated = tmp_path / ".scene.ply.not-ours.tmp"
    unrelated.write_bytes(b"")
    atomic_write_bytes(target, b"new")
    assert not any(p.exists() for p in stale) and fresh.exists() and other.exists() and unrelated.exists()
    assert target.read_bytes() == b"new"
    assert remove_stale_temps(tmp_path / "other.ply") == [other] and not other.exists()


def write_failing_after(monkeypatch, limit, *, err=errno.ENOSPC, lie=False):
    """Make os.write fail with ``err`` once ``limit`` bytes are out (a disk filling up), or,
    with ``lie``, silently drop the bytes past ``limit`` while reporting them written (a
    writer that does not check its result, as VTK's XML writer did)."""
    real, out = os.write, [0]

    def write(fd, data):
        room = limit - out[0]
        if room <= 0 and not lie:
            raise OSError(err, os.strerror(err))
        n = real(fd, bytes(data[: max(room, 0)])) if room > 0 else 0
        out[0] += n
        return len(data) if lie else n

    monkeypatch.setattr(os, "write", write)


@pytest.mark.parametrize("lie", [False, True])
def test_a_full_disk_or_a_lying_write_keeps_the_previous_file(tmp_path, monkeypatch, lie):
    target = atomic_write_bytes(tmp_path / "f.bin", b"good" * 1000)
    write_failing_after(monkeypatch, 1500, lie=lie)
    with pytest.raises(OSError, match="f.bin") as e:
        atomic_write_bytes(target, b"new!" * 1000)
    assert e.value.errno == (errno.EIO if lie else errno.ENOSPC)
    assert target.read_bytes() == b"good" * 1000 and names(tmp_path) == ["f.bin"]


def test_short_writes_are_continued_until_every_byte_is_out(tmp_path, monkeypatch):
    real, calls = os.write, []

    def short(fd, data):
        calls.append(len(data))
        return real(fd, bytes(data[:7]))

    monkeypatch.setattr(os, "write", short)
    data = bytes(range(256)) * 10
    assert atomic_write_bytes(tmp_path / "f", data).read_bytes() == data and len(calls) == -(-len(data) // 7)


def test_a_failing_check_or_rename_keeps_the_previous_file(tmp_path, monkeypatch):
    target = atomic_write_text(tmp_path / "f.json", "{}")

    def reject(data):
        raise ValueError("not a model")

    with pytest.raises(ValueError, match="f.json.*not a model.*previous file is kept"):
        atomic_write_text(target, '{"a": 1}', check=reject)
    seen = []
    atomic_write_text(target, '{"b": 2}', check=seen.append)
    assert seen == [b'{"b": 2}']
    monkeypatch.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(OSError(errno.EIO, "rename failed")))
    with pytest.raises(OSError, match="rename failed"):
        atomic_write_text(target, "[]")
    assert target.read_text() == '{"b": 2}' and names(tmp_path) == ["f.json"]


def test_paths_naming_no_file_raise_and_missing_folders_are_made(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for bad in ("", ".", "..", "a/..", "/"):
        with pytest.raises(ValueError, match="path must name a file"):
            atomic_write_bytes(bad, b"x")
        with pytest.raises(ValueError, match="folder must name a file"):
            atomic_write_folder(bad, {"a": b"x"})
    assert names(tmp_path) == []
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="cannot be created"):
        atomic_write_bytes(tmp_path / "file" / "x.bin", b"x")
    with pytest.raises(ValueError, match="is a file"):
        atomic_write_folder(tmp_path / "file", {"a": b"x"})
    assert atomic_write_bytes(tmp_path / "new" / "deep" / "x.bin", b"x").read_bytes() == b"x"


# --- folders --------------------------------------------------------------------------


def exchange_works(probe) -> bool:
    """Whether the file system of the folder ``probe`` (made here) exchanges two folders."""
    (probe / "a").mkdir()
    (probe / "b").mkdir()
    return eio._exchange(probe / "a", probe / "b")


@pytest.fixture(params=["exchange", "two renames"])
def swap(request, monkeypatch, tmp_path_factory):
    """Both ways a folder is swapped in: one exchange, or two renames where the system has none."""
    if request.param == "two renames":
        monkeypatch.setattr(eio, "_exchange", lambda a, b: False)
    elif not exchange_works(tmp_path_factory.mktemp("exchange")):
        pytest.skip("this file system cannot exchange two folders")
    return request.param


def contents(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_a_folder_is_replaced_whole_keeping_the_other_files(tmp_path, swap):
    f = atomic_write_folder(tmp_path / "model", {"a.txt": b"1", "b.txt": b"2"})
    (f / "notes.txt").write_text("mine")
    atomic_write_folder(f, {"a.txt": b"10", "c.txt": b"30"})
    assert contents(f) == {"a.txt": b"10", "c.txt": b"30", "notes.txt": b"mine", "b.txt": b"2"}
    assert names(tmp_path) == ["model"]
    (f / "sub").mkdir()
    with pytest.raises(ValueError, match="'sub', which is not a file"):
        atomic_write_folder(f, {"a.txt": b"nope"})
    assert (f / "a.txt").read_bytes() == b"10" and names(tmp_path) == ["model"]


def test_a_failed_swap_keeps_the_previous_folder(tmp_path, monkeypatch):
    f = atomic_write_folder(tmp_path / "model", {"a.txt": b"old", "b.txt": b"old"})
    monkeypatch.setattr(eio, "_exchange", lambda a, b: False)
    real, calls = os.rename, []

    def rename(a, b):
        calls.append(b)
        if len(calls) == 2:  # the old folder moved aside, the new one fails to move in
            raise OSError(errno.EIO, "rename failed")
        return real(a, b)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError, match="rename failed"):
        atomic_write_folder(f, {"a.txt": b"new", "b.txt": b"new"})
    assert contents(f) == {"a.txt": b"old", "b.txt": b"old"} and names(tmp_path) == ["model"]
    monkeypatch.undo()
    write_failing_after(monkeypatch, 1)  # a full disk while the new folder is written
    with pytest.raises(OSError, match="No space"):
        atomic_write_folder(f, {"a.txt": b"new", "b.txt": b"new"})
    assert contents(f) == {"a.txt": b"old", "b.txt": b"old"} and names(tmp_path) == ["model"]


def crashed(tmp_path, states):
    """The folders a swap of ``model`` killed part-way leaves: name -> contents."""
    for name, data in states.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "a.txt").write_bytes(data)
    return tmp_path / "model"


@pytest.mark.parametrize(
    "states, expect",
    [
        ({".model.swap-old": b"old", ".model.swap-new": b"new"}, b"new"),  # between the two renames: finish
        ({".model.swap-old": b"old"}, b"old"),  # no new folder left: roll back
        ({"model": b"cur", ".model.swap-new": b"partial"}, b"cur"),  # killed while writing the new one
        ({"model": b"cur", ".model.swap-old": b"old"}, b"cur"),  # killed while removing the old one
        ({".model.swap-new": b"partial"}, None),  # a first write killed: nothing
    ],
)
def test_a_swap_killed_part_way_is_finished_or_rolled_back(tmp_path, states, expect):
    folder = crashed(tmp_path, states)
    recover_folder(folder)
    assert names(tmp_path) == ([] if expect is None else ["model"])
    if expect is not None:
        assert (folder / "a.txt").read_bytes() == expect
    for p in tmp_path.iterdir():
        p.joinpath("a.txt").unlink()
        p.rmdir()
    crashed(tmp_path, states)
    atomic_write_folder(folder, {"a.txt": b"next"})  # the next write recovers first
    assert names(tmp_path) == ["model"] and (folder / "a.txt").read_bytes() == b"next"
