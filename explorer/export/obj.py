"""``.obj``: Wavefront OBJ text of the planes, the camera frusta and the valid points.

Objects in this order, all in camera 1's frame, every vertex written as ``v x y z r g b``
(colours in [0, 1]) with one ``vn`` per vertex, so that each vertex has a normal and readers
that keep vertex arrays aligned (meshio) read it:

* ``o plane_<label>``: the plane's polygon as a triangle fan (``f a//a b//b c//c``), its
  normal at every vertex, its palette colour;
* ``o camera1``, ``o camera2`` (metric reconstructions only): the 5 vertices of the frustum
  (centre, image corners) joined by 8 ``l`` line elements; the normal is the viewing direction;
* ``o points``: the valid points with their colours as one ``p`` element; their normal
  points from the point towards camera 1's centre (they were seen from there).
"""

from __future__ import annotations

import functools
import io
from pathlib import Path

import numpy as np

from explorer.export._scene import FRUSTUM_EDGES, fan_triangles, plane_color, scene
from explorer.export._verify import expect, expect_count, last_line
from explorer.io import atomic_write_text

_CAMERA_COLOR = np.array([0.1, 0.1, 0.1])


def _vertices(out, xyz, rgb, normals) -> None:
    np.savetxt(out, np.c_[xyz, rgb], fmt="v %.9g %.9g %.9g %.6g %.6g %.6g")
    np.savetxt(out, normals, fmt="vn %.9g %.9g %.9g")


def _elements(out, keyword: str, rows, base: int, *, normals: bool = False) -> None:
    for r in np.atleast_2d(rows) + base:
        items = [f"{i}//{i}" for i in r] if normals else [str(i) for i in r]
        out.write(f"{keyword} {' '.join(items)}\n")


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """(N, 3) the rows of ``v`` scaled to unit length (zero rows stay zero), without overflow
    for huge coordinates."""
    m = np.abs(v).max(axis=1, keepdims=True)
    u = v / np.where(m > 0, m, 1.0)
    return u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)


def obj_text(recon) -> str:
    """The Wavefront OBJ text of a reconstruction.

    Parameters
    ----------
    recon : Reconstruction
        Its planes (triangle fans), camera frusta (metric only) and valid points, camera 1's
        frame.

    Returns
    -------
    str
        The OBJ, objects in the order of the module's docstring, the points last.
    """
    s = scene(recon)
    out = io.StringIO()
    out.write("# written by explorer: planes, camera frusta, points; camera 1's frame, X2 = R X1 + t\n")
    base = 1  # OBJ indices are 1-based
    for i, plane in enumerate(p for p in s.planes if len(p.polygon) >= 3):
        k = len(plane.polygon)
        out.write(f"o plane_{plane.label}\n")
        _vertices(out, plane.polygon, np.tile(plane_color(i) / 255.0, (k, 1)), np.tile(plane.normal, (k, 1)))
        _elements(out, "f", fan_triangles(k), base, normals=True)
        base += k
    for cam in s.cameras:
        out.write(f"o {cam.name}\n")
        _vertices(out, cam.frustum, np.tile(_CAMERA_COLOR, (5, 1)), np.tile(cam.cam_to_world[:3, 2], (5, 1)))
        _elements(out, "l", FRUSTUM_EDGES, base)
        base += 5
    out.write("o points\n")
    _vertices(out, s.points, s.colors / 255.0, _unit_rows(-s.points))
    _elements(out, "p", np.arange(len(s.points))[None], base)
    return out.getvalue()


def check(data: bytes, n: int) -> None:
    """Verify an OBJ read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    n : int
        The number of points of its last element.

    Raises
    ------
    ValueError
        Unless ``data`` ends with the ``p`` element of ``n`` points (not truncated).
    """
    last = last_line(data).split()
    expect(last[:1] == [b"p"], "the OBJ does not end with its points element (truncated)")
    expect_count(len(last) - 1, n, "the OBJ")


def write(recon, path) -> Path:
    """Write the OBJ of a reconstruction, atomically.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`obj_text`.
    path : str or Path
        The ``.obj`` file; replaced only once the new one is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    n = len(scene(recon).points)
    return atomic_write_text(path, obj_text(recon), check=functools.partial(check, n=n))
