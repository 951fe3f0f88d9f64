"""``.html``: a standalone, fully offline WebGL scene in one file.

pyvista's ``Plotter.export_html`` needs trame (``trame-pyvista``, not a dependency here), so
this is a small viewer of its own: no ``src``, ``href`` or ``import`` of anything outside the
file, every byte embedded. The scene (camera 1's frame) sits in a
``<script type="application/json" id="explorer-scene">`` block as base64 arrays:
``points`` (M, 3) float32 little-endian, the valid points; ``colors`` (M, 3) uint8;
``lines`` (2 S, 3) float32, the end points of the camera frusta's segments (metric
reconstructions only); ``triangles`` (3 T, 3) float32 and ``triangle_colors`` (3 T, 3) uint8,
the planes' fans, drawn translucent. Drag to rotate, wheel to zoom; the first view is
an oblique one onto the scene. A lost WebGL context (a GPU reset, a loaded machine) is asked
back and the scene drawn again once it is restored. ``window.__drawn`` counts the frames
drawn (set after each), so that a test or a tool waits for a drawn frame, not a fixed delay.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import re
from pathlib import Path

import numpy as np

from explorer.export._scene import FRUSTUM_EDGES, Scene, as_float32, fan_triangles, plane_color, scene
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_text

#: The viewer script, embedded in every page: a file of its own, syntax-checked by the tests.
_VIEWER_FILE = Path(__file__).with_name("viewer.js")

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>html, body {{ margin: 0; height: 100%; font-family: sans-serif; }}
canvas {{ display: block; width: 100%; height: 100%; }}
#info {{ position: absolute; left: 8px; top: 6px; color: #333; }}</style>
</head>
<body>
<div id="info">{title}: {count} points, drag to rotate, wheel to zoom</div>
<canvas id="view"></canvas>
<script type="application/json" id="explorer-scene">{data}</script>
<script>{viewer}</script>
</body>
</html>
"""


_SCENE = re.compile(rb'<script type="application/json" id="explorer-scene">(.*?)</script>', re.S)


@functools.cache
def _viewer() -> str:
    """The text of :data:`_VIEWER_FILE`."""
    return _VIEWER_FILE.read_text(encoding="utf-8")


def _b64(a: np.ndarray, dtype) -> str:
    a = as_float32(a) if dtype == np.float32 else a
    return base64.b64encode(np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode("ascii")


def scene_arrays(s: Scene) -> dict:
    """The arrays the page embeds, before their base64 encoding.

    Parameters
    ----------
    s : Scene
        A :class:`~explorer.export._scene.Scene` (camera 1's frame).

    Returns
    -------
    dict of str to ndarray
        ``points`` (M, 3), ``colors`` (M, 3) uint8, ``lines`` (2 S, 3) the frusta's segment
        ends, ``triangles`` (3 T, 3) the planes' fans and ``triangle_colors`` (3 T, 3) uint8.
    """
    lines = [cam.frustum[FRUSTUM_EDGES].reshape(-1, 3) for cam in s.cameras]
    tris, tri_colors = [], []
    for i, plane in enumerate(p for p in s.planes if len(p.polygon) >= 3):
        t = np.asarray(plane.polygon, float)[fan_triangles(len(plane.polygon))].reshape(-1, 3)
        tris.append(t)
        tri_colors.append(np.tile(plane_color(i), (len(t), 1)))
    return {
        "points": s.points,
        "colors": s.colors,
        "lines": np.vstack(lines) if lines else np.zeros((0, 3)),
        "triangles": np.vstack(tris) if tris else np.zeros((0, 3)),
        "triangle_colors": np.vstack(tri_colors) if tri_colors else np.zeros((0, 3), np.uint8),
    }


def html_text(recon) -> str:
    """The standalone offline WebGL page of a reconstruction.

    Parameters
    ----------
    recon : Reconstruction
        Its valid points, frusta (metric only) and planes are drawn, camera 1's frame.

    Returns
    -------
    str
        The page (layout of its scene block in the module's docstring), titled by
        ``recon.source['pair']``.
    """
    s = scene(recon)
    arrays = scene_arrays(s)
    everything = np.vstack([arrays["points"], arrays["lines"], arrays["triangles"]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    data = {k: _b64(a, np.uint8 if "color" in k else np.float32) for k, a in arrays.items()}
    data.update(center=((lo + hi) / 2).tolist(), radius=max(float(np.linalg.norm(hi - lo)) / 2, 1e-9))
    title = html.escape(str(recon.source.get("pair", "reconstruction")))
    return _PAGE.format(title=title, count=len(s.points), data=json.dumps(data), viewer=_viewer())


@parse_check
def check(data: bytes, n: int) -> None:
    """Verify a page read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    n : int
        The number of points its scene block must embed.

    Raises
    ------
    ValueError
        Unless ``data`` is a whole page (it ends with ``</html>``) embedding ``n`` points.
    """
    expect(data.endswith(b"</html>\n"), "the page does not end with </html> (truncated)")
    block = _SCENE.search(data)
    expect(block is not None, "the page has no scene block")
    points = base64.b64decode(json.loads(block.group(1))["points"], validate=True)
    expect_count(len(points) // 12, n, "the page")


def write(recon, path) -> Path:
    """Write the standalone page of a reconstruction, atomically.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`html_text`.
    path : str or Path
        The ``.html`` file; replaced only once the new page is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    n = len(scene(recon).points)
    return atomic_write_text(path, html_text(recon), check=functools.partial(check, n=n))
