"""``.glb`` and ``.gltf``: glTF 2.0 scenes written with numpy and json (no glTF library).

The scene's world is camera 1's frame, unchanged (X right, Y down, Z forward), so a
viewer with +Y up shows it upside down; every node matrix is in that frame.

* ``points``: the valid points, one POINTS primitive with POSITION (float32) and COLOR_0
  (RGBA, normalized uint8, alpha 255).
* ``camera1``, ``camera2`` (metric reconstructions only): a perspective camera each, with
  ``yfov = 2 atan(h / (2 fy))`` and ``aspectRatio = (w fy) / (h fx)`` from K and the image size
  (w, h) (the image's when known, else (2 cx + 1, 2 cy + 1)), and a child ``<name>_frustum``,
  a LINES mesh of the frustum. **Axes**: a glTF camera looks down its -Z axis with +Y up,
  ours look down +Z with +Y down (pixels), so a camera node's matrix is its camera-to-world
  pose times diag(1, -1, -1, 1); the frustum's vertices are in that node's (glTF) axes.
  A projective reconstruction has no meaningful camera pose or frustum: it gets points and
  planes only (its P1, P2 are in the ``.json`` export).
* ``plane_<label>``: a triangle fan of the plane's polygon with its normal at every vertex
  and a semi-transparent, double-sided material (alphaMode BLEND).

``.glb`` is the binary container (JSON chunk, BIN chunk); ``.gltf`` is the JSON with the
buffer embedded as a base64 ``data:`` URI.
"""

from __future__ import annotations

import base64
import functools
import json
import struct
from pathlib import Path

import numpy as np

from explorer.export._scene import FRUSTUM_EDGES, Scene, as_float32, fan_triangles, plane_color, scene
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_bytes, atomic_write_text

FLOAT, UNSIGNED_BYTE, UNSIGNED_INT = 5126, 5121, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
POINTS, LINES, TRIANGLES = 0, 1, 4
GL_FROM_OURS = np.diag([1.0, -1.0, -1.0, 1.0])
_TYPES = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}


class _Document:
    """A glTF document under construction: one buffer, a view and an accessor per array."""

    def __init__(self):
        self.blob = bytearray()
        self.gltf = {"asset": {"version": "2.0", "generator": "explorer"}, "scene": 0, "scenes": [{"nodes": []}]}

    def add(self, key: str, item: dict) -> int:
        self.gltf.setdefault(key, []).append(item)
        return len(self.gltf[key]) - 1

    def accessor(self, a: np.ndarray, target: int, *, bounds: bool = False) -> int:
        """Add (N,) or (N, C) ``a`` (float32, uint8 taken as normalized, or uint32 indices)."""
        component = {np.float32: FLOAT, np.uint8: UNSIGNED_BYTE, np.uint32: UNSIGNED_INT}[a.dtype.type]
        self.blob += b"\0" * (-len(self.blob) % 4)
        view = self.add(
            "bufferViews", {"buffer": 0, "byteOffset": len(self.blob), "byteLength": a.nbytes, "target": target}
        )
        self.blob += np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<")).tobytes()
        acc = {
            "bufferView": view,
            "componentType": component,
            "count": len(a),
            "type": _TYPES[a.reshape(len(a), -1).shape[1]],
        }
        if component == UNSIGNED_BYTE:
            acc["normalized"] = True
        if bounds:
            acc["min"], acc["max"] = a.min(axis=0).tolist(), a.max(axis=0).tolist()
        return self.add("accessors", acc)

    def mesh(self, name: str, mode: int, positions, *, indices=None, material=None, **attributes) -> int:
        """Add a one-primitive mesh; ``attributes`` name further (N, C) vertex arrays."""
        attrs = {"POSITION": self.accessor(as_float32(positions), ARRAY_BUFFER, bounds=True)}
        attrs.update({k: self.accessor(a, ARRAY_BUFFER) for k, a in attributes.items()})
        prim = {"attributes": attrs, "mode": mode}
        if indices is not None:
            prim["indices"] = self.accessor(np.asarray(indices, np.uint32).ravel(), ELEMENT_ARRAY_BUFFER)
        if material is not None:
            prim["material"] = material
        return self.add("meshes", {"name": name, "primitives": [prim]})

    def node(self, node: dict, *, root: bool = True) -> int:
        index = self.add("nodes", node)
        if root:
            self.gltf["scenes"][0]["nodes"].append(index)
        return index

    def finish(self, uri: str | None = None) -> dict:
        """The JSON with its one buffer (``uri`` for an embedded one)."""
        self.blob += b"\0" * (-len(self.blob) % 4)
        buffer = {"byteLength": len(self.blob)}
        if uri is not None:
            buffer["uri"] = uri
        self.gltf["buffers"] = [buffer]
        return self.gltf


def _column_major(M: np.ndarray) -> list:
    return np.asarray(M, float).flatten(order="F").tolist()


def _add_camera(doc: _Document, cam, depth: float) -> None:
    (w, h), K = cam.size, cam.K
    perspective = {
        "yfov": float(2 * np.arctan(h / (2 * K[1, 1]))),
        "aspectRatio": float(w * K[1, 1] / (h * K[0, 0])),
        "znear": float(depth * 1e-3),
    }
    camera = doc.add("cameras", {"name": cam.name, "type": "perspective", "perspective": perspective})
    vertices = cam.frustum_cam @ GL_FROM_OURS[:3, :3]  # our camera axes to glTF's (a diagonal: its own transpose)
    mesh = doc.mesh(f"{cam.name}_frustum", LINES, vertices, indices=FRUSTUM_EDGES)
    child = doc.node({"name": f"{cam.name}_frustum", "mesh": mesh}, root=False)
    matrix = _column_major(cam.cam_to_world @ GL_FROM_OURS)
    doc.node({"name": cam.name, "camera": camera, "matrix": matrix, "children": [child]})


def _add_plane(doc: _Document, plane, i: int) -> None:
    rgba = [*(plane_color(i) / 255.0).tolist(), 0.35]
    material = doc.add(
        "materials",
        {
            "name": f"plane_{plane.label}",
            "pbrMetallicRoughness": {"baseColorFactor": rgba, "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "alphaMode": "BLEND",
            "doubleSided": True,
        },
    )
    polygon = np.asarray(plane.polygon, np.float32)
    normals = np.repeat(np.asarray(plane.normal, np.float32)[None], len(polygon), axis=0)
    mesh = doc.mesh(
        f"plane_{plane.label}",
        TRIANGLES,
        polygon,
        indices=fan_triangles(len(polygon)),
        material=material,
        NORMAL=normals,
    )
    doc.node({"name": f"plane_{plane.label}", "mesh": mesh})


def document(s: Scene) -> _Document:
    """The glTF document of a scene.

    Parameters
    ----------
    s : Scene
        A :class:`~explorer.export._scene.Scene`: the valid points, cameras and planes in
        camera 1's frame.

    Returns
    -------
    _Document
        Its nodes, meshes and accessors (``finish()`` gives the JSON) and its binary blob.
    """
    doc = _Document()
    rgba = np.c_[s.colors, np.full(len(s.colors), 255, np.uint8)]
    doc.node({"name": "points", "mesh": doc.mesh("points", POINTS, s.points, COLOR_0=rgba)})
    for cam in s.cameras:
        _add_camera(doc, cam, s.depth)
    for i, plane in enumerate(s.planes):
        if len(plane.polygon) >= 3:
            _add_plane(doc, plane, i)
    return doc


def glb_bytes(recon) -> bytes:
    """The binary glTF (``.glb``) of a reconstruction.

    Parameters
    ----------
    recon : Reconstruction
        The reconstruction; its valid points, cameras (metric only) and planes, camera 1's
        frame.

    Returns
    -------
    bytes
        A 12-byte header, a JSON chunk, a BIN chunk (layout in the module's docstring).
    """
    doc = document(scene(recon))
    text = json.dumps(doc.finish()).encode("utf-8")
    text += b" " * (-len(text) % 4)
    blob = bytes(doc.blob)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def gltf_text(recon) -> str:
    """The JSON glTF (``.gltf``) of a reconstruction, self-contained.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`glb_bytes`.

    Returns
    -------
    str
        The glTF JSON, its buffer embedded as a base64 data URI.
    """
    doc = document(scene(recon))
    uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(doc.blob)).decode("ascii")
    return json.dumps(doc.finish(uri))


def _points_count(doc: dict) -> int:
    """The count of the ``points`` node's POSITION accessor."""
    node = next(n for n in doc["nodes"] if n["name"] == "points")
    return doc["accessors"][doc["meshes"][node["mesh"]]["primitives"][0]["attributes"]["POSITION"]]["count"]


@parse_check
def check_glb(data: bytes, n: int) -> None:
    """Verify a GLB read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    n : int
        The number of points it must hold.

    Raises
    ------
    ValueError
        Unless ``data`` is a whole GLB (its header's length, its JSON and BIN chunks) of
        ``n`` points.
    """
    expect(len(data) >= 28, f"a GLB of {len(data)} bytes is shorter than its headers")
    magic, version, length = struct.unpack_from("<4sII", data)
    expect((magic, version, length) == (b"glTF", 2, len(data)), f"the GLB header says {length} bytes, not {len(data)}")
    n_json, kind = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20 : 20 + n_json])
    n_bin, kind_bin = struct.unpack_from("<II", data, 20 + n_json)
    expect((kind, kind_bin) == (0x4E4F534A, 0x004E4942), "the GLB chunks are not JSON then BIN")
    expect(28 + n_json + n_bin == len(data) == 28 + n_json + doc["buffers"][0]["byteLength"], "a GLB chunk is cut")
    expect_count(_points_count(doc), n, "the GLB")


@parse_check
def check_gltf(data: bytes, n: int) -> None:
    """Verify a glTF JSON read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes (UTF-8 JSON).
    n : int
        The number of points it must hold.

    Raises
    ------
    ValueError
        Unless ``data`` is a glTF of ``n`` points whose embedded buffer is whole.
    """
    doc = json.loads(data)
    buffer = doc["buffers"][0]
    blob = base64.b64decode(buffer["uri"].split(",", 1)[1], validate=True)  # binascii.Error is a ValueError
    expect(len(blob) == buffer["byteLength"], f"the glTF buffer holds {len(blob)} of {buffer['byteLength']} bytes")
    expect_count(_points_count(doc), n, "the glTF")


def _count(recon) -> int:
    return len(scene(recon).points)


def write_glb(recon, path) -> Path:
    """Write the binary glTF of a reconstruction, atomically.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`glb_bytes`.
    path : str or Path
        The ``.glb`` file; replaced only once the new file is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    return atomic_write_bytes(path, glb_bytes(recon), check=functools.partial(check_glb, n=_count(recon)))


def write_gltf(recon, path) -> Path:
    """Write the JSON glTF of a reconstruction, atomically.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`gltf_text`.
    path : str or Path
        The ``.gltf`` file; replaced only once the new file is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    return atomic_write_text(path, gltf_text(recon), check=functools.partial(check_gltf, n=_count(recon)))
