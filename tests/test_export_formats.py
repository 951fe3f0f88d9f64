"""Every export format written and read back by an independent reader.

glTF by pygltflib and by a manual chunk parse, OBJ / VTP / VTK by meshio and pyvista, the
HTML page by decoding its embedded arrays, COLMAP by a text parser written here (and by
pycolmap when installed). Atomicity, bad paths and empty reconstructions at the end (full
disks, kills and hostile points: test_export_reliability.py).
"""

import base64
import dataclasses
import io
import json
import os
import re
import struct
import time
import warnings

import numpy as np
import pytest

import explorer.io
from explorer.export import FORMATS, SUFFIXES, export
from explorer.export.colmap import quaternion
from explorer.pipeline import reconstruct_pair


@pytest.fixture(scope="module")
def metric():
    r = reconstruct_pair("synthetic_corridor")
    assert r.cameras.kind == "metric" and len(r.planes) >= 1 and r.covariances is not None
    return r


@pytest.fixture(scope="module")
def projective():
    r = reconstruct_pair("corridor", planes=False)
    assert r.cameras.kind == "projective"
    return r


def valid(r):
    return r.points[r.valid], r.colors[r.valid]


def centre2(r):
    return -r.cameras.R.T @ r.cameras.t


def project(P, X):
    x = np.c_[X, np.ones(len(X))] @ P.T
    return x[:, :2] / x[:, 2:3]


# --- glTF -----------------------------------------------------------------------------

SIZES = {5126: 4, 5121: 1, 5125: 4}
DTYPES = {5126: "<f4", 5121: "u1", 5125: "<u4"}
WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}


def accessor(g, blob, i):
    """An accessor's array, read by hand from the pygltflib document and its binary blob."""
    a = g.accessors[i]
    view = g.bufferViews[a.bufferView]
    start = (view.byteOffset or 0) + (a.byteOffset or 0)
    n = a.count * WIDTH[a.type]
    out = np.frombuffer(blob, DTYPES[a.componentType], n, start)
    return out.reshape(a.count, -1) if WIDTH[a.type] > 1 else out


def by_name(g):
    return {n.name: n for n in g.nodes}


def node_matrix(node):
    return np.array(node.matrix, float).reshape(4, 4).T  # column-major in glTF


@pytest.fixture(scope="module")
def glb(metric, tmp_path_factory):
    import pygltflib

    path = export(metric, tmp_path_factory.mktemp("glb") / "scene.glb")
    g = pygltflib.GLTF2().load(str(path))
    return path, g, g.binary_blob()


@pytest.mark.slow
def test_glb_nodes_points_and_colours_read_by_pygltflib(metric, glb):
    _, g, blob = glb
    nodes = by_name(g)
    assert {"points", "camera1", "camera2"} <= set(nodes)
    assert {f"plane_{p.label}" for p in metric.planes} <= set(nodes)
    assert len(g.cameras) == 2 and g.asset.version == "2.0"
    prim = g.meshes[nodes["points"].mesh].primitives[0]
    assert prim.mode == 0  # POINTS
    pts, rgb = valid(metric)
    xyz = accessor(g, blob, prim.attributes.POSITION)
    assert xyz.shape == pts.shape and np.allclose(xyz, pts, rtol=1e-6, atol=1e-6)
    color = g.accessors[prim.attributes.COLOR_0]
    assert color.normalized and np.array_equal(accessor(g, blob, prim.attributes.COLOR_0)[:, :3], rgb)


def test_glb_camera_nodes_give_centre_viewing_direction_and_fov(metric, glb):
    _, g, blob = glb
    nodes, R = by_name(g), metric.cameras.R
    M1, M2 = node_matrix(nodes["camera1"]), node_matrix(nodes["camera2"])
    assert np.allclose(M1 @ [0, 0, 0, 1], [0, 0, 0, 1]) and np.allclose(M2[:3, 3], centre2(metric))
    # a glTF camera looks down its -Z, with +Y up: our +Z (R's third row) and -Y (pixels down)
    assert np.allclose((M2 @ [0, 0, -1, 0])[:3], R[2]) and np.allclose((M2 @ [0, 1, 0, 0])[:3], -R[1])
    assert np.allclose((M1 @ [0, 0, -1, 0])[:3], [0, 0, 1])
    cam = g.cameras[nodes["camera2"].camera].perspective
    (w, h), K = metric.image_sizes[1], metric.cameras.K2
    assert cam.yfov == pytest.approx(2 * np.arctan(h / (2 * K[1, 1]))) and cam.aspectRatio == pytest.approx(w / h)
    # the frustum's corners, moved by the node matrix, project to the image's outer corners
    for name, P in (("camera1", metric.cameras.P1), ("camera2", metric.cameras.P2)):
        child = g.nodes[nodes[name].children[0]]
        prim = g.meshes[child.mesh].primitives[0]
        assert prim.mode == 1 and len(accessor(g, blob, prim.indices)) == 16  # 8 LINES
        local = accessor(g, blob, prim.attributes.POSITION).astype(float)
        world = local @ node_matrix(nodes[name])[:3, :3].T + node_matrix(nodes[name])[:3, 3]
        corners = [[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]]
        assert np.allclose(project(P, world[1:]), corners, atol=1e-3)


def test_glb_planes_are_translucent_fans_of_their_polygons(metric, glb):
    _, g, blob = glb
    nodes = by_name(g)
    for p in metric.planes:
        prim = g.meshes[nodes[f"plane_{p.label}"].mesh].primitives[0]
        assert prim.mode == 4 and g.materials[prim.material].alphaMode == "BLEND"
        assert g.materials[prim.material].pbrMetallicRoughness.baseColorFactor[3] < 1
        assert np.allclose(accessor(g, blob, prim.attributes.POSITION), p.polygon, atol=1e-5)
        assert len(accessor(g, blob, prim.indices)) == 3 * (len(p.polygon) - 2)
        assert np.allclose(accessor(g, blob, prim.attributes.NORMAL), p.normal, atol=1e-6)


def test_glb_chunks_by_hand_and_gltf_data_uri_hold_the_same_scene(metric, glb, tmp_path):
    path, g, blob = glb
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    n_json, kind = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20 : 20 + n_json])
    n_bin, kind_bin = struct.unpack_from("<II", data, 20 + n_json)
    assert kind == 0x4E4F534A and kind_bin == 0x004E4942 and n_json % 4 == 0 and n_bin % 4 == 0
    text = json.loads(export(metric, tmp_path / "scene.gltf").read_text())
    uri = text["buffers"][0]["uri"]
    assert uri.startswith("data:application/octet-stream;base64,")
    assert base64.b64decode(uri.split(",", 1)[1]) == data[28 + n_json : 28 + n_json + n_bin] == bytes(blob)
    text["buffers"][0].pop("uri")
    assert text == doc


def test_projective_gltf_has_points_but_no_camera(projective, tmp_path):
    import pygltflib

    g = pygltflib.GLTF2().load(str(export(projective, tmp_path / "p.glb")))
    assert [n.name for n in g.nodes] == ["points"] and not g.cameras
    assert g.accessors[g.meshes[0].primitives[0].attributes.POSITION].count == int(projective.valid.sum())


# --- OBJ, VTP, VTK --------------------------------------------------------------------


@pytest.mark.slow
def test_obj_read_by_meshio_and_pyvista(metric, tmp_path):
    import meshio
    import pyvista as pv

    path = export(metric, tmp_path / "scene.obj")
    text = path.read_text()
    names = re.findall(r"^o (\S+)$", text, re.M)
    assert names == [f"plane_{p.label}" for p in metric.planes] + ["camera1", "camera2", "points"]
    m = meshio.read(path)
    pts, rgb = valid(metric)
    n_tri = sum(len(p.polygon) - 2 for p in metric.planes)
    assert m.points.shape[1] == 6 and len(m.points) == sum(len(p.polygon) for p in metric.planes) + 10 + len(pts)
    assert np.allclose(m.points[-len(pts) :, :3], pts, atol=1e-6)
    assert np.allclose(m.points[-len(pts) :, 3:] * 255, rgb, atol=1e-3)
    assert sum(len(c.data) for c in m.cells if c.type == "triangle") == n_tri
    assert m.point_data["obj:vn"].shape == (len(m.points), 3)
    with warnings.catch_warnings():  # VTK's OBJ reader sizes its GroupIds by the faces alone
        warnings.filterwarnings("ignore", "PolyData mesh is not valid")
        mesh = pv.read(path)
    assert mesh.n_lines == 16 and mesh.extract_cells_by_type(pv.CellType.TRIANGLE).n_cells == n_tri
    assert np.allclose(mesh.points[10 + sum(len(p.polygon) for p in metric.planes) - 5][:3], centre2(metric))


def legacy_vtk_arrays(data: bytes, n: int) -> dict:
    """The points, colour scalars and field arrays of a binary legacy VTK file, parsed by hand
    (VTK's file-formats document: big-endian values after each keyword line)."""
    out = {}
    for m in re.finditer(rb"^(POINTS \d+ (\w+)|COLOR_SCALARS (\w+) 3|(\w+) (\d+) \d+ (double|float))\n", data, re.M):
        start = m.end()
        if m.group(2):
            out["points"] = np.frombuffer(data, ">f8" if m.group(2) == b"double" else ">f4", 3 * n, start)
        elif m.group(3):
            out[m.group(3).decode()] = np.frombuffer(data, "u1", 3 * n, start).reshape(n, 3)
        else:
            width, kind = int(m.group(5)), ">f8" if m.group(6) == b"double" else ">f4"
            out[m.group(4).decode()] = np.frombuffer(data, kind, width * n, start).reshape(n, width)
    return out


@pytest.mark.parametrize("suffix", [".vtp", ".vtk"])
def test_vtk_points_colours_covariances_read_back(metric, tmp_path, suffix):
    import pyvista as pv

    path = export(metric, tmp_path / f"cloud{suffix}")
    pts, rgb = valid(metric)
    cov = metric.covariances[metric.valid].reshape(-1, 9)
    mesh = pv.read(path)
    assert mesh.n_verts == len(pts) or mesh.n_cells == len(pts)
    assert np.allclose(mesh.points, pts, rtol=1e-6) and np.array_equal(mesh.point_data["rgb"], rgb)
    assert mesh.point_data["rgb"].dtype == np.uint8 and np.allclose(mesh.point_data["covariance"], cov, rtol=1e-12)
    if suffix == ".vtk":  # meshio reads neither POLYDATA legacy files nor .vtp: a parse by hand
        arrays = legacy_vtk_arrays(path.read_bytes(), len(pts))
        assert np.allclose(arrays["points"].reshape(-1, 3), pts, rtol=1e-12)
        assert np.array_equal(arrays["rgb"], rgb) and np.allclose(arrays["covariance"], cov, rtol=1e-12)


# --- HTML -----------------------------------------------------------------------------


def embedded(text):
    block = re.search(r'<script type="application/json" id="explorer-scene">(.*?)</script>', text, re.S)
    return json.loads(block.group(1))


def test_html_is_offline_and_embeds_exactly_the_points(metric, tmp_path):
    text = export(metric, tmp_path / "scene.html").read_text()
    assert "http://" not in text.lower() and "https://" not in text.lower() and "//cdn" not in text.lower()
    assert not re.search(r"\b(src|href)\s*=", text, re.I) and not re.search(r"\bimport\s*[(\"'{]", text)
    data = embedded(text)
    pts, rgb = valid(metric)
    decoded = np.frombuffer(base64.b64decode(data["points"]), "<f4").reshape(-1, 3)
    assert np.array_equal(decoded, pts.astype(np.float32))
    assert np.array_equal(np.frombuffer(base64.b64decode(data["colors"]), np.uint8).reshape(-1, 3), rgb)
    lines = np.frombuffer(base64.b64decode(data["lines"]), "<f4").reshape(-1, 3)
    assert len(lines) == 2 * 16 and np.allclose(lines[0], 0) and np.allclose(lines[16], centre2(metric), atol=1e-6)
    tris = np.frombuffer(base64.b64decode(data["triangles"]), "<f4")
    assert len(tris) == 9 * sum(len(p.polygon) - 2 for p in metric.planes)


def test_projective_html_has_no_frusta(projective, tmp_path):
    data = embedded(export(projective, tmp_path / "p.html").read_text())
    assert data["lines"] == "" and len(base64.b64decode(data["points"])) == 12 * int(projective.valid.sum())


def browser_executable():
    """Playwright's own Chromium when installed, else a system one, else None."""
    import shutil

    from playwright import sync_api

    with sync_api.sync_playwright() as p:
        own = p.chromium.executable_path
    if os.path.exists(own):
        return None, sync_api
    found = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if not found:  # CI installs Debian's chromium: its absence there is a failure
        if os.environ.get("CI"):
            pytest.fail("no Chromium for playwright")
        pytest.skip("no Chromium for playwright")
    return found, sync_api


def dark_pixels_once_drawn(page, first: int) -> int:
    """Wait for a frame drawn after ``first`` frames, then for it on screen (a deadline, never a
    fixed delay); the dark pixels below the caption: points and frusta."""
    from PIL import Image

    page.wait_for_function(f"() => window.__drawn > {first}")
    deadline, dark = time.monotonic() + 30, 0
    while dark <= 100 and time.monotonic() < deadline:
        shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("L"))
        dark = int((shot[60:] < 200).sum())
    return dark


LOSE_AND_RESTORE = """() => {
  const x = document.getElementById("view").getContext("webgl").getExtension("WEBGL_lose_context");
  const n = window.__drawn;
  x.loseContext();
  setTimeout(() => x.restoreContext(), 50);
  return n;
}"""


@pytest.mark.slow
def test_html_page_draws_offline_in_a_headless_browser(metric, tmp_path):
    executable, sync_api = browser_executable()
    path = export(metric, tmp_path / "scene.html")
    errors, requests = [], []
    with sync_api.sync_playwright() as p:
        args = ["--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
        browser = p.chromium.launch(executable_path=executable, args=args)
        page = browser.new_page(viewport={"width": 400, "height": 300})
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto(path.as_uri())
        page.wait_for_function("() => window.__drawn >= 1")  # the first frame, on load
        first = page.evaluate("() => window.__drawn")
        page.mouse.move(200, 150)
        page.mouse.down()
        page.mouse.move(260, 170, steps=3)
        page.mouse.up()
        page.mouse.wheel(0, 200)
        dark = dark_pixels_once_drawn(page, first)  # a frame after them
        # a lost WebGL context (a loaded machine loses it now and then) is drawn again once restored
        dark_restored = dark_pixels_once_drawn(page, page.evaluate(LOSE_AND_RESTORE))
        browser.close()
    assert not errors and requests == [path.as_uri()]
    assert dark > 100 and dark_restored > 100


# --- COLMAP ---------------------------------------------------------------------------


def read_colmap(folder):
    """A COLMAP text model parsed from its documented layout (independent of the writer)."""

    def rows(name):
        lines = (folder / name).read_text().splitlines()
        return [line for line in lines if line and not line.startswith("#")]

    cameras = {}
    for line in rows("cameras.txt"):
        cid, model, w, h, *params = line.split()
        cameras[int(cid)] = (model, int(w), int(h), np.array(params, float))
    images, lines = {}, rows("images.txt")
    for head, pts in zip(lines[::2], lines[1::2]):
        f = head.split()
        p = np.array(pts.split(), float).reshape(-1, 3)
        images[int(f[0])] = dict(q=np.array(f[1:5], float), t=np.array(f[5:8], float), camera=int(f[8]), name=f[9])
        images[int(f[0])].update(xy=p[:, :2], ids=p[:, 2].astype(int))
    points = {}
    for line in rows("points3D.txt"):
        f = line.split()
        points[int(f[0])] = dict(
            xyz=np.array(f[1:4], float), rgb=np.array(f[4:7], int), error=float(f[7]), track=np.array(f[8:], int)
        )
    return cameras, images, points


def rotation(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="module")
def colmap_model(metric, tmp_path_factory):
    return export(metric, tmp_path_factory.mktemp("c") / "model", format="colmap")


def test_colmap_cameras_and_poses_read_back(metric, colmap_model):
    cameras, images, _ = read_colmap(colmap_model)
    c = metric.cameras
    for cid, K in ((1, c.K1), (2, c.K2)):
        model, w, h, (fx, fy, cx, cy) = cameras[cid]
        assert model == "PINHOLE" and (w, h) == metric.image_sizes[cid - 1]
        # COLMAP's pixel centres are ours + 0.5: its principal point minus 0.5 is ours
        assert (fx, fy, cx - 0.5, cy - 0.5) == pytest.approx((K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    assert [images[i]["name"] for i in (1, 2)] == [os.path.basename(p) for p in metric.image_paths]
    assert np.allclose(rotation(images[1]["q"]), np.eye(3)) and np.allclose(images[1]["t"], 0)
    assert images[2]["q"][0] >= 0 and np.linalg.norm(images[2]["q"]) == pytest.approx(1)
    assert np.allclose(rotation(images[2]["q"]), c.R, atol=1e-12) and np.allclose(images[2]["t"], c.t)


def test_colmap_points_tracks_and_pixels_plus_half(metric, colmap_model):
    cameras, images, points = read_colmap(colmap_model)
    pts, rgb = valid(metric)
    ids = np.arange(1, len(pts) + 1)
    assert sorted(points) == ids.tolist()
    assert np.allclose([points[k]["xyz"] for k in ids], pts) and np.array_equal([points[k]["rgb"] for k in ids], rgb)
    errors = metric.reprojection_errors[metric.valid].mean(axis=1)
    assert np.allclose([points[k]["error"] for k in ids], errors)
    for i, x in ((1, metric.x1), (2, metric.x2)):
        im = images[i]
        assert np.array_equal(im["ids"], ids) and np.allclose(im["xy"] - 0.5, x[metric.valid])
        for k in (1, len(ids)):
            track = points[k]["track"].reshape(-1, 2)
            assert track.tolist() == [[1, k - 1], [2, k - 1]]
        # COLMAP's projection of each point (its K, its pose) lands on its 2D point
        fx, fy, cx, cy = cameras[im["camera"]][3]
        Xc = pts @ rotation(im["q"]).T + im["t"]
        uv = np.c_[fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy]
        assert np.allclose(uv, im["xy"], atol=1e-3)


def test_colmap_pixel_origin_moves_by_half(metric, tmp_path):
    x1 = metric.x1.copy()
    x1[np.flatnonzero(metric.valid)[0]] = (0.0, 0.0)
    folder = export(dataclasses.replace(metric, x1=x1, image_paths=None), tmp_path / "m_colmap")
    _, images, _ = read_colmap(folder)
    assert (folder / "images.txt").read_text().splitlines()[5].startswith("0.5 0.5 1 ")
    assert images[1]["name"] == "image1.png" and images[2]["name"] == "image2.png"


@pytest.mark.slow
def test_colmap_model_read_by_pycolmap(metric, colmap_model):
    import pycolmap

    rec = pycolmap.Reconstruction(str(colmap_model))
    assert rec.num_images() == 2 and rec.num_points3D() == int(metric.valid.sum())
    cam = rec.cameras[1]
    assert cam.principal_point_x - 0.5 == pytest.approx(metric.cameras.K1[0, 2])
    im = rec.images[2]
    pose = im.cam_from_world() if callable(im.cam_from_world) else im.cam_from_world
    assert np.allclose(pose.rotation.matrix(), metric.cameras.R, atol=1e-9)
    for k in (1, 7, rec.num_points3D()):
        xy = im.project_point(rec.points3D[k].xyz)
        assert np.allclose(xy, im.points2D[k - 1].xy, atol=1e-4) and im.points2D[k - 1].point3D_id == k
        assert np.allclose(xy - 0.5, metric.x2[metric.valid][k - 1], atol=1e-4)
    assert rec.compute_mean_reprojection_error() < 1e-3


def test_colmap_needs_a_metric_reconstruction(projective, tmp_path):
    with pytest.raises(ValueError, match="recon.*metric"):
        export(projective, tmp_path / "colmap")
    assert not (tmp_path / "colmap").exists()


def test_quaternion_matches_scipy_even_near_half_turns():
    from scipy.spatial.transform import Rotation

    rots = Rotation.random(200, random_state=0)
    half = Rotation.from_rotvec(
        np.pi * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]]) / [[1], [1], [1], [2**0.5]]
    )
    for r in list(rots) + list(half) + [Rotation.identity()]:
        x, y, z, w = r.as_quat()
        q = quaternion(r.as_matrix())
        assert q[0] >= 0 and np.allclose(np.abs(q @ [w, x, y, z]), 1, atol=1e-12)
        assert np.allclose(rotation(q), r.as_matrix(), atol=1e-12)


# --- JSON -----------------------------------------------------------------------------


def test_json_planes_covariances_and_essential(metric, tmp_path):
    d = json.loads(export(metric, tmp_path / "m.json").read_text())
    assert [p["label"] for p in d["planes"]] == [p.label for p in metric.planes]
    p0 = metric.planes[0]
    assert np.allclose(d["planes"][0]["normal"], p0.normal) and d["planes"][0]["offset"] == pytest.approx(p0.offset)
    assert np.allclose(d["planes"][0]["H"], p0.H) and d["planes"][0]["rms"] == pytest.approx(p0.rms)
    cov = d["covariances"]
    assert cov["indices"] == np.flatnonzero(metric.valid).tolist()
    assert np.allclose(cov["matrices"], metric.covariances[metric.valid])
    t, R = metric.cameras.t, metric.cameras.R
    E = np.cross(np.eye(3), t) @ R  # [t]x R, up to sign and scale
    E = E / np.linalg.norm(E)
    assert min(np.abs(np.array(d["E"]) - E).max(), np.abs(np.array(d["E"]) + E).max()) < 1e-6


# --- choosing the format, failures, empty reconstructions ------------------------------


def test_format_by_suffix_folder_or_name(metric, tmp_path):
    (tmp_path / "here").mkdir()
    assert (export(metric, tmp_path / "here") / "points3D.txt").exists()
    assert (export(metric, tmp_path / "out.colmap") / "cameras.txt").exists()
    assert export(metric, tmp_path / "scene.bin", format="glb").read_bytes()[:4] == b"glTF"
    assert set(SUFFIXES) <= {"." + f for f in FORMATS} and "colmap" in FORMATS
    with pytest.raises(ValueError, match="path"):
        export(metric, tmp_path / "scene.xyz")
    with pytest.raises(ValueError, match="format"):
        export(metric, tmp_path / "scene.glb", format="fbx")
    with pytest.raises(ValueError, match="recon"):
        export(object(), tmp_path / "scene.glb")


def fail_renames(monkeypatch):
    """Make every rename (a file's replace, a folder's exchange or renames) raise OSError."""

    def fail(*args):
        raise OSError("disk full")

    for target, name in ((os, "replace"), (os, "rename"), (explorer.io, "_exchange")):
        monkeypatch.setattr(target, name, fail)


@pytest.mark.slow
@pytest.mark.parametrize("name", [f"scene{s}" for s in SUFFIXES] + ["model_colmap"])
def test_a_failed_write_leaves_the_previous_file(metric, projective, tmp_path, monkeypatch, name):
    good = export(metric, tmp_path / name)
    before = {p.name: p.read_bytes() for p in ([good] if good.is_file() else sorted(good.iterdir()))}
    fail_renames(monkeypatch)
    with pytest.raises(OSError, match="disk full"):
        export(dataclasses.replace(metric, points=metric.points * 2), tmp_path / name)
    after = {p.name: p.read_bytes() for p in ([good] if good.is_file() else sorted(good.iterdir()))}
    assert after == before and sorted(p.name for p in tmp_path.iterdir()) == [name]  # no temporaries left


@pytest.mark.slow
def test_a_colmap_model_keeps_the_folders_other_files_and_fails_whole(metric, tmp_path, monkeypatch):
    folder = export(metric, tmp_path / "model", format="colmap")
    (folder / "notes.txt").write_text("mine")
    export(dataclasses.replace(metric, points=metric.points * 3), folder, format="colmap")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert before["notes.txt"] == b"mine" and len(before) == 4
    fail_renames(monkeypatch)
    with pytest.raises(OSError):
        export(dataclasses.replace(metric, points=metric.points * 2), folder, format="colmap")
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]
    with pytest.raises(OSError):  # a new folder: nothing appears
        export(metric, tmp_path / "new", format="colmap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


def test_an_empty_reconstruction_raises_but_its_matrices_are_written(metric, tmp_path):
    empty = dataclasses.replace(metric, valid=np.zeros_like(metric.valid))
    for name in [f"scene{s}" for s in SUFFIXES if s != ".json"] + ["model_colmap"]:
        with pytest.raises(ValueError, match="recon has no valid point"):
            export(empty, tmp_path / name)
    d = json.loads(export(empty, tmp_path / "m.json").read_text())
    assert d["valid_points"] == 0 and d["covariances"]["matrices"] == [] and d["kind"] == "metric"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
