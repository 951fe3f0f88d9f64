"""Exports on full disks, under SIGKILL and with hostile points.

For every format: a full disk (simulated, a real tmpfs, a file size limit) or a write that
silently drops bytes raises and leaves the previous file byte for byte; VTK never sees the
disk (its XML writer crashed on a failed write); a writer SIGKILLed at random times leaves a
complete old or complete new file or COLMAP model, never a mix; NaN or inf points marked
valid reach no file; a path naming no file of its own raises.
"""

import dataclasses
import errno
import json
import os
import pickle
import select
import signal
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from test_export_formats import accessor, embedded, read_colmap
from test_io_atomic import exchange_works, write_failing_after

import explorer.io as eio
from explorer.export import SUFFIXES, export
from explorer.io import STALE_AGE, recover_folder
from explorer.pipeline import reconstruct_pair

NAMES = [f"scene{s}" for s in SUFFIXES] + ["model_colmap"]


@pytest.fixture(scope="module")
def metric():
    return reconstruct_pair("synthetic_corridor")


def rows(r, index, jitter=0.0, rng=None):
    """The reconstruction of ``r``'s rows ``index`` (repeats allowed), points moved by up to
    ``jitter`` so that repeated rows are distinct (0: exact duplicates)."""
    index = np.asarray(index)
    points = r.points[index] + (0 if not jitter else rng.uniform(-jitter, jitter, (len(index), 3)))
    X = np.c_[points, np.ones(len(index))]
    return dataclasses.replace(
        r,
        X=X,
        points=points,
        colors=r.colors[index],
        valid=r.valid[index],
        reprojection_errors=r.reprojection_errors[index],
        x1=r.x1[index],
        x2=r.x2[index],
        covariances=r.covariances[index],
    )


@pytest.fixture(scope="module")
def small_and_big(metric):
    """A reconstruction of 50 valid points (every export fits in 64 kB) and one of 5,000
    (none does)."""
    rng = np.random.default_rng(7)
    ok = np.flatnonzero(metric.valid)
    return rows(metric, ok[:50]), rows(metric, rng.choice(ok, 5000), 1e-3, rng)


def snapshot(path):
    """The bytes of a file, or of every file of a folder."""
    if path.is_dir():
        return {p.name: p.read_bytes() for p in sorted(path.iterdir())}
    return path.read_bytes()


def others(folder, name):
    return sorted(p.name for p in folder.iterdir() if p.name != name)


# --- full disks -----------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("lie", [False, True], ids=["ENOSPC", "dropped bytes"])
@pytest.mark.parametrize("name", NAMES)
def test_a_full_disk_or_dropped_bytes_keep_every_formats_previous_file(small_and_big, tmp_path, monkeypatch, name, lie):
    small, big = small_and_big
    path = export(small, tmp_path / name)
    before = snapshot(path)
    write_failing_after(monkeypatch, 4096, lie=lie)
    with pytest.raises(OSError) as e:
        export(big, path)
    assert e.value.errno == (errno.EIO if lie else errno.ENOSPC) and name in str(e.value)
    monkeypatch.undo()
    assert snapshot(path) == before and others(tmp_path, name) == []


@pytest.fixture(scope="module")
def tiny_disk(tmp_path_factory):
    """A 64 kB tmpfs, where mounting one is allowed (root); skipped elsewhere unless on CI."""
    where = tmp_path_factory.mktemp("tiny")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)], capture_output=True)
    if done.returncode != 0:
        reason = f"cannot mount a tmpfs here: {done.stderr.decode().strip() or done.returncode}"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


#: Exports ``big`` over the file given, after setting a file size limit (when not 0), in a
#: process of its own (VTK's XML writer died of a failed write); prints the errno raised.
CHILD = textwrap.dedent(
    """
    import json, pickle, resource, sys
    from explorer.export import export
    big = pickle.load(open(sys.argv[1], "rb"))
    limit = int(sys.argv[3])
    if limit:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    try:
        export(big, sys.argv[2])
        print(json.dumps(None))
    except OSError as e:
        print(json.dumps(e.errno))
    """
)


def export_in_child(recon, path, tmp_path, limit=0):
    pickled = tmp_path / "recon.pickle"
    pickled.write_bytes(pickle.dumps(recon))
    return subprocess.run([sys.executable, "-c", CHILD, str(pickled), str(path), str(limit)], capture_output=True)


@pytest.mark.slow
@pytest.mark.parametrize("disk", ["tmpfs", "file size limit"])
@pytest.mark.parametrize("name", NAMES)
def test_a_real_full_disk_raises_in_every_format_and_keeps_the_previous_file(
    small_and_big, tmp_path, disk, name, request
):
    small, big = small_and_big
    folder = request.getfixturevalue("tiny_disk") if disk == "tmpfs" else tmp_path / "out"
    path = export(small, folder / name)
    before = snapshot(path)
    try:
        done = export_in_child(big, path, tmp_path, limit=0 if disk == "tmpfs" else 65536)
        assert done.returncode == 0, done.stderr.decode()[-2000:]  # SIGSEGV / SIGABRT (-11, -6) before
        assert json.loads(done.stdout) == (errno.ENOSPC if disk == "tmpfs" else errno.EFBIG)
        assert snapshot(path) == before and others(folder, name) == []
    finally:
        eio._remove(path)


@pytest.mark.slow
@pytest.mark.parametrize("suffix", SUFFIXES)
def test_exactly_duplicated_points_export_in_every_format(metric, tmp_path, suffix):
    import pyvista as pv

    ok = np.flatnonzero(metric.valid)
    twice = rows(metric, np.r_[ok, ok])
    path = tmp_path / f"twice{suffix}"
    done = export_in_child(twice, path, tmp_path)
    assert done.returncode == 0 and json.loads(done.stdout) is None, done.stderr.decode()[-2000:]
    if suffix in (".ply", ".vtp", ".vtk"):
        mesh = pv.read(path)
        assert mesh.n_points == 2 * len(ok) and np.allclose(mesh.points, twice.points, rtol=1e-6)
    else:
        assert path.stat().st_size > 0


# --- kills ----------------------------------------------------------------------------

#: Exports two reconstructions (50 and 120 points) in turn to one path until killed; says
#: "ready" once the first export is done; argv: pickles, path, "two renames" or not.
LOOP = textwrap.dedent(
    """
    import pickle, sys
    import explorer.io
    from explorer.export import export
    a, b = pickle.load(open(sys.argv[1], "rb"))
    if sys.argv[3] == "two renames":
        explorer.io._exchange = lambda x, y: False
    export(a, sys.argv[2])
    print("ready", flush=True)
    while True:
        export(b, sys.argv[2])
        export(a, sys.argv[2])
    """
)
KILLS = 30


def kill_loop(recons, path, tmp_path, inspect, *, mode="exchange", seed=0):
    """SIGKILL a :data:`LOOP` writer ``KILLS`` times at random moments of its loop, calling
    ``inspect()`` after each kill; returns what each call returned."""
    pickled = tmp_path / "recons.pickle"
    pickled.write_bytes(pickle.dumps(recons))
    t = time.perf_counter()
    for r in recons:
        export(r, tmp_path / f"timing_{path.name}")
    cycle = time.perf_counter() - t  # the kill moments span two turns of the loop
    eio._remove(tmp_path / f"timing_{path.name}")
    rng, seen = np.random.default_rng(seed), []
    for _ in range(KILLS):
        child = subprocess.Popen([sys.executable, "-c", LOOP, str(pickled), str(path), mode], stdout=subprocess.PIPE)
        try:
            ready, _, _ = select.select([child.stdout], [], [], 120)
            assert ready and child.stdout.readline() == b"ready\n", "the writer never started"
            time.sleep(rng.uniform(0, 2 * cycle))
        finally:
            child.send_signal(signal.SIGKILL)
            child.wait()
            child.stdout.close()
        seen.append(inspect())
    return seen


def model_size(folder):
    """The number of points of a complete COLMAP model in ``folder`` (asserting it is one:
    every image observes every point, the tracks point back at them; pycolmap agrees)."""
    cameras, images, points = read_colmap(folder)
    ids = sorted(points)
    assert len(cameras) == 2 and sorted(images) == [1, 2]
    for im in images.values():
        assert im["ids"].tolist() == ids == list(range(1, len(ids) + 1))
    assert all(p["track"].tolist() == [1, k - 1, 2, k - 1] for k, p in points.items())
    try:
        import pycolmap
    except ImportError:
        return len(ids)
    rec = pycolmap.Reconstruction(str(folder))
    assert rec.num_points3D() == len(ids) and rec.num_images() == 2
    return len(ids)


@pytest.fixture(scope="module")
def turns(metric):
    ok = np.flatnonzero(metric.valid)
    return rows(metric, ok[:50]), rows(metric, ok[:120])


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["exchange", "two renames"])
def test_a_colmap_model_killed_while_written_is_the_old_or_the_new_never_a_mix(turns, tmp_path, mode, tmp_path_factory):
    if mode == "exchange" and not exchange_works(tmp_path_factory.mktemp("exchange")):
        pytest.skip("this file system cannot exchange two folders")
    folder = tmp_path / "model_colmap"
    new, old = eio._generations(folder)

    def inspect():
        if mode == "exchange":
            assert folder.is_dir()  # one exchange: never a moment without a model
        state = "between renames" if not folder.exists() else "mid-write" if old.exists() or new.exists() else "done"
        if state == "between renames":
            assert model_size(old) in (50, 120)
        else:
            assert model_size(folder) in (50, 120)
        recover_folder(folder)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["model_colmap", "recons.pickle"]
        return state, model_size(folder)

    seen = kill_loop(turns, folder, tmp_path, inspect, mode=mode)
    states = [s for s, _ in seen]
    print(
        f"{mode}: {len(seen)} kills, {states.count('mid-write')} mid-write, "
        f"{states.count('between renames')} between the renames, models {sorted({n for _, n in seen})}"
    )
    assert {n for _, n in seen} <= {50, 120}


#: Exports the first reconstruction, then dies by SIGKILL inside the second export, right
#: after the old model is renamed aside (two renames, no exchange).
DIE_BETWEEN_RENAMES = textwrap.dedent(
    """
    import os, pickle, signal, sys
    import explorer.io
    from explorer.export import export
    a, b = pickle.load(open(sys.argv[1], "rb"))
    export(a, sys.argv[2])
    explorer.io._exchange = lambda x, y: False
    rename = os.rename

    def rename_then_die(src, dst):
        rename(src, dst)
        if str(dst).endswith(".swap-old"):
            os.kill(os.getpid(), signal.SIGKILL)

    os.rename = rename_then_die
    export(b, sys.argv[2])
    """
)


@pytest.mark.slow
def test_a_colmap_writer_killed_between_its_renames_is_finished_by_the_next_write(turns, tmp_path):
    folder = tmp_path / "model_colmap"
    new, old = eio._generations(folder)
    (tmp_path / "recons.pickle").write_bytes(pickle.dumps(turns))
    script = [sys.executable, "-c", DIE_BETWEEN_RENAMES, str(tmp_path / "recons.pickle"), str(folder)]
    assert subprocess.run(script).returncode == -signal.SIGKILL
    assert not folder.exists() and model_size(old) == 50 and model_size(new) == 120
    recover_folder(folder)  # the new model was complete before the old one was moved: finish
    assert model_size(folder) == 120 and not old.exists() and not new.exists()


def ply_count(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int(data[:end].split(b"element vertex ")[1].split(b"\n")[0])
    assert len(data) == end + 15 * n
    xyz = np.frombuffer(data, [("xyz", "<f4", 3), ("rgb", "u1", 3)], n, end)["xyz"]
    assert np.isfinite(xyz).all()
    return n


def glb_count(path):
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    assert int.from_bytes(path.read_bytes()[8:12], "little") == path.stat().st_size
    return g.accessors[g.meshes[0].primitives[0].attributes.POSITION].count


@pytest.mark.slow
@pytest.mark.parametrize("suffix, count", [(".ply", ply_count), (".glb", glb_count)])
def test_a_file_killed_while_written_is_the_old_or_the_new_and_its_temporaries_go_later(turns, tmp_path, suffix, count):
    path = tmp_path / f"scene{suffix}"

    def inspect():
        temps = [p for p in tmp_path.iterdir() if p.name.startswith(f".{path.name}.")]
        return count(path), len(temps)

    seen = kill_loop(turns, path, tmp_path, inspect, seed=1)
    left = seen[-1][1]
    print(f"{suffix}: {len(seen)} kills, {left} temporaries left by them, sizes {sorted({n for n, _ in seen})}")
    assert {n for n, _ in seen} <= {50, 120}
    temps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    past = time.time() - STALE_AGE - 1
    for p in temps:
        os.utime(p, (past, past))
    export(turns[0], path)
    assert not any(p.exists() for p in temps) and count(path) == 50


# --- hostile points and paths ---------------------------------------------------------


def exported_points(path):
    """(M, 3) the points of an export, read by a reader independent of the writer."""
    import meshio
    import pygltflib
    import pyvista as pv

    suffix = path.suffix if path.is_file() else "colmap"
    if suffix in (".ply", ".vtp", ".vtk"):
        return np.asarray(pv.read(path).points)
    if suffix in (".glb", ".gltf"):
        g = pygltflib.GLTF2().load(str(path))
        g.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
        return accessor(g, g.binary_blob(), g.meshes[0].primitives[0].attributes.POSITION)
    if suffix == ".obj":
        m = meshio.read(path)
        assert np.isfinite(m.points).all()  # planes and frusta too
        element = path.read_text().rstrip("\n").rsplit("\n", 1)[1].split()  # p i1 i2 ... (1-based)
        assert element[0] == "p"
        return m.points[np.array(element[1:], int) - 1, :3]
    if suffix == ".html":
        import base64

        return np.frombuffer(base64.b64decode(embedded(path.read_text())["points"]), "<f4").reshape(-1, 3)
    return np.array([p["xyz"] for p in read_colmap(path)[2].values()])


def nonfinite(metric):
    """``metric`` with NaN and inf in three valid points, all marked valid afterwards."""
    pts = metric.points.copy()
    bad = np.flatnonzero(metric.valid)[:3]
    pts[bad[0]], pts[bad[1], 2], pts[bad[2], 0] = np.nan, np.inf, -np.inf
    r = dataclasses.replace(metric, points=pts, valid=np.ones(len(pts), bool))
    assert not r.valid[bad].any()  # the reconstruction's own rule
    r.valid[:] = True  # a caller marking them valid anyway
    return r, int(np.isfinite(pts).all(axis=1).sum())


@pytest.mark.parametrize("name", NAMES)
def test_nan_and_inf_points_marked_valid_reach_no_file(metric, tmp_path, name):
    r, n = nonfinite(metric)
    path = export(r, tmp_path / name)
    if name.endswith(".json"):
        d = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
        assert d["valid_points"] == n == len(d["covariances"]["indices"])
        return
    points = exported_points(path)
    assert points.shape == (n, 3) and np.isfinite(points).all()


def test_paths_naming_no_file_raise_and_write_nothing(metric, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for bad in ("", ".", "..", "out/.."):
        for fmt in (None, "ply", "colmap"):
            with pytest.raises(ValueError, match=f"path must name a file or folder, got '{bad}'"):
                export(metric, bad, format=fmt)
    assert list(tmp_path.iterdir()) == []
    assert export(metric, tmp_path / "a" / "b" / "scene.ply").is_file()
    assert (export(metric, tmp_path / "c" / "model", format="colmap") / "points3D.txt").is_file()
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="cannot be created"):
        export(metric, tmp_path / "f" / "scene.ply")


@pytest.mark.parametrize("name", NAMES)
def test_exports_take_the_umask_mode(metric, tmp_path, name):
    saved = os.umask(0o027)
    try:
        path = export(metric, tmp_path / name)
    finally:
        os.umask(saved)
    files = list(path.iterdir()) if path.is_dir() else [path]
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o640}
