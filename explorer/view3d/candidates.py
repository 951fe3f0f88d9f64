"""The gallery of a homography's (R, t/d, n) candidates (Faugeras & Lustman, sections 4-6).

One subplot per candidate of a :class:`~explorer.planar.decomposition.Decomposition`, all in
camera 1's frame in units of the plane's distance to camera 1 (d = -1): camera 1 at the origin,
camera 2 at -R^T t with t = t_over_d * d, the plane n . X = d as a square centred at the foot
of the perpendicular from camera 1 (d n), its normal as an arrow, and the candidate's label with
its verdict, colour-coded: chosen gold, kept green, rejected grey.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pyvista as pv

from explorer.view3d import meshes
from explorer.view3d.scene import CAMERA_COLORS

BACKGROUND = "white"
STATUS_COLORS = {"chosen": "#c8930a", "kept": "#2e8b57", "rejected": "#8c8c8c", "not pruned": "#4c72b0"}
#: a generic camera for the gallery when no intrinsics are given: 400 x 300 pixels, 53 deg wide
GENERIC_K = np.array([[400.0, 0.0, 199.5], [0.0, 400.0, 149.5], [0.0, 0.0, 1.0]])
GENERIC_SIZE = (400, 300)
FAMILY_NOTE = (
    "d' < 0: the transparent-plane family (Proposition 6): for ANY unit normal n, "
    "R = R0 (2 n n^T - I) and t/d = -2 R n explain A; the normal is undefined, so it is not drawn."
)


def gallery_layout(n: int) -> tuple[int, int]:
    """(rows, columns) of a gallery of n candidates: 2 x 4 for 8, 1 x n up to 4."""
    if n <= 4:
        return 1, max(n, 1)
    return 2, math.ceil(n / 2)


def verdict_entries(pruning) -> tuple[list, object]:
    """[(candidate, status, reason)] and the decomposition of a Pruning, a Decomposition or a
    list of candidates."""
    if hasattr(pruning, "verdicts"):
        return [
            (v.candidate, "kept" if v.kept else "rejected", v.reason) for v in pruning.verdicts
        ], pruning.decomposition
    cands = list(getattr(pruning, "candidates", pruning))
    return [(c, "not pruned", "not pruned") for c in cands], pruning if hasattr(pruning, "candidates") else None


def is_chosen(candidate, chosen) -> bool:
    """Whether ``candidate`` is ``chosen`` (a Candidate, its index, or a section-6 Choice)."""
    if chosen is None:
        return False
    if isinstance(chosen, int | np.integer):
        return candidate.index == int(chosen)
    group = getattr(chosen, "chosen", chosen)  # a disambiguation Choice: one candidate per input
    group = group if isinstance(group, tuple | list) else (group,)
    return any(c is candidate for c in group)


def verdict_text(candidate, status: str, reason: str, width: int = 30) -> str:
    """The text of a candidate's subplot: its label and "CHOSEN", "kept" or "rejected: <reason>"."""
    line = {"chosen": "CHOSEN", "kept": "kept", "not pruned": "not pruned"}.get(status, f"rejected: {reason}")
    return candidate.label() + "\n" + "\n".join(textwrap.wrap(line, width))


def plane_square(n, d: float, size: float) -> pv.PolyData:
    """The plane n . X = d (n (3,) unit) as a square of side ``size`` centred at d n, the foot of
    the perpendicular from the origin (camera 1's centre)."""
    n = np.asarray(n, float)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    h = 0.5 * size
    c = d * n
    pts = np.array([c - h * u - h * w, c + h * u - h * w, c + h * u + h * w, c - h * u + h * w])
    return pv.PolyData(pts, faces=np.array([4, 0, 1, 2, 3]))


def candidate_meshes(candidate, K, image_size, *, depth: float = 0.4, plane_size: float = 1.5) -> dict:
    """The meshes of one candidate, camera 1's frame, units of the plane's distance: "camera1",
    "camera2" (:class:`~explorer.view3d.meshes.Frustum`), and when the normal is defined
    "plane" (the square), "normal" (an arrow from its centre) and "perpendicular" (the segment
    from camera 1 to the foot)."""
    out = {
        "camera1": meshes.frustum(K, np.eye(3), np.zeros(3), image_size, depth),
        "camera2": meshes.frustum(K, candidate.R, candidate.t, image_size, depth),
    }
    if candidate.n is not None:
        d = float(candidate.d)
        foot = d * np.asarray(candidate.n, float)
        out["plane"] = plane_square(candidate.n, d, plane_size)
        out["normal"] = pv.Arrow(start=foot, direction=candidate.n, scale=0.4)
        out["perpendicular"] = pv.Line(np.zeros(3), foot)
    return out


def text_layout(subplot_width: float) -> tuple[int, int]:
    """(font size, characters per line) for a subplot ``subplot_width`` pixels wide (VTK's
    default font is about 1.15 font sizes per character)."""
    font = int(np.clip(round(subplot_width / 37), 6, 10))
    return font, max(12, int(0.92 * subplot_width / (1.15 * font)))


def _draw_candidate(plotter, parts: dict, text: str, color: str, index: int, font: int) -> None:
    for k, name in enumerate(("camera1", "camera2")):
        f = parts[name]
        plotter.add_mesh(f.lines, color=CAMERA_COLORS[k], line_width=2, name=name)
        plotter.add_mesh(f.image, color=CAMERA_COLORS[k], opacity=0.3, name=f"{name}_image")
    if "plane" in parts:
        plotter.add_mesh(parts["plane"], color=color, opacity=0.55, name="plane")
        plotter.add_mesh(parts["normal"], color=color, name="normal")
        plotter.add_mesh(parts["perpendicular"], color="#555555", line_width=1, name="perpendicular")
    actor = plotter.add_text(
        text, position=(0.03, 0.97), viewport=True, font_size=font, color=color, name=f"label{index}"
    )
    actor.prop.justification_vertical = "top"


def _fit_bounds(parts_list) -> tuple:
    pts = []
    for parts in parts_list:
        for key in ("camera1", "camera2", "plane"):
            if key in parts:
                mesh = parts[key].lines if key.startswith("camera") else parts[key]
                pts.append(np.asarray(mesh.points))
    pts = np.vstack([*pts, [[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]])  # at least the unit cube: the plane's distance
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return tuple(np.c_[lo, hi].ravel())


def candidate_gallery(
    pruning,
    *,
    chosen=None,
    K=None,
    image_size=None,
    off_screen: bool | None = None,
    window_size=None,
    plane_size: float = 1.5,
):
    """One subplot per candidate of a homography decomposition, with its verdict.

    Parameters
    ----------
    pruning : Pruning, Decomposition or list of Candidate
        A :class:`~explorer.planar.decomposition.Pruning` (verdicts shown), a
        :class:`~explorer.planar.decomposition.Decomposition` or a list of candidates ("not
        pruned").
    chosen : Candidate, int or Choice, optional
        The candidate to mark "CHOSEN": a Candidate, its ``index``, or a disambiguation
        :class:`~explorer.planar.disambiguation.Choice` (its candidate that belongs to
        ``pruning`` is marked).
    K : (3, 3) array_like, optional
        Intrinsics of both cameras, pixels, to draw the frusta; a generic 400 x 300 camera
        (:data:`GENERIC_K`) when not given.
    image_size : tuple, optional
        The image (w, h) in pixels, for the frusta.
    off_screen : bool, optional
        Passed to :class:`pyvista.Plotter`.
    window_size : tuple, optional
        (width, height) in pixels; 300 x 300 per subplot by default.
    plane_size : float
        Side of the plane squares, in units of the plane's distance to camera 1.

    Returns
    -------
    pyvista.Plotter
        Of shape :func:`gallery_layout` (2 x 4 for 8 candidates, 1 x 4 for 4, 1 x 1 for a
        triple singular value, with a "family_note" text about the transparent-plane
        family); subplot k holds candidate k's actors "camera1", "camera2", "plane",
        "normal", "perpendicular" and the text "label<index>". All views are linked and show
        the same region.
    """
    entries, decomposition = verdict_entries(pruning)
    if not entries:
        raise ValueError("pruning has no candidate to show")
    K = GENERIC_K if K is None else np.asarray(K, float)
    size = GENERIC_SIZE if image_size is None else tuple(image_size)
    rows, cols = gallery_layout(len(entries))
    window_size = tuple(window_size or (300 * cols, 300 * rows))
    p = pv.Plotter(shape=(rows, cols), off_screen=off_screen, window_size=list(window_size))
    font, width = text_layout(window_size[0] / cols)
    parts_list = [candidate_meshes(c, K, size, plane_size=plane_size) for c, _, _ in entries]
    for i, ((c, status, reason), parts) in enumerate(zip(entries, parts_list)):
        status = "chosen" if is_chosen(c, chosen) else status
        p.subplot(i // cols, i % cols)
        p.set_background(BACKGROUND)
        _draw_candidate(p, parts, verdict_text(c, status, reason, width), STATUS_COLORS[status], c.index, font)
    family = getattr(decomposition, "family", None)
    if family is not None:
        p.subplot(0, 0)
        note = "\n".join(textwrap.wrap(FAMILY_NOTE, width))
        p.add_text(note, position=(0.03, 0.03), viewport=True, font_size=font, color="black", name="family_note")
    p.link_views()
    p.camera.focal_point = (0.0, 0.0, 0.0)
    p.camera.position = (-4.0, -3.0, -5.0)
    p.camera.up = (0.0, -1.0, 0.0)
    p.reset_camera(bounds=_fit_bounds(parts_list))
    p.camera.zoom(1.4)
    return p
