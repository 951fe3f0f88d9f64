"""The 3D scene of a reconstruction (its frames side by side: :mod:`explorer.view3d.frames`).

Actors are named so that applications and tests can find them: "points", "camera1",
"camera2" (frustum edges), "camera1_image", "camera2_image" (the image rectangles, textured
with the images when they are on disk), "plane_<label>" (one per plane patch, semi-transparent,
textured by image 1) and "ellipsoids" (the points' confidence ellipsoids, on request).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pyvista as pv

from explorer.view3d import meshes

BACKGROUND = "#1e2a38"  # dark blue-grey: grey image colours and semi-transparent planes stay readable
TEXT_COLOR = "white"
CAMERA_COLORS = ("#ff5a4e", "#4fb3ff")  # camera 1 red, camera 2 blue
PLANE_COLORS = ("#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#e377c2", "#8c564b", "#bcbd22")
PLANE_OPACITY = 0.4
#: the viewing direction of the default view, camera 1's frame: forward (+Z), to the right (+X)
#: and down (+Y, image y down): the scene recedes across the window, both frusta in front
VIEW_DIRECTION = np.array([0.9, 0.5, 1.0])
#: zoom applied after fitting the view to the points' central 90 %
VIEW_ZOOM = 1.6


@dataclass
class Frame:
    """What one view of a scene draws, all in one frame: ``points`` (N, 3) finite, ``colors``
    (N, 3) uint8, ``P1``, ``P2`` (3, 4), ``image_sizes`` ((w1, h1), (w2, h2)), ``planes`` (list
    of PlanePatch in this frame), ``covariances`` (N, 3, 3) or None, ``title``."""

    points: np.ndarray
    colors: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    image_sizes: tuple
    planes: list
    covariances: np.ndarray | None = None
    title: str = ""


def _image_sizes(recon) -> tuple:
    if recon.image_sizes is not None:
        return tuple(tuple(s) for s in recon.image_sizes)
    # no size recorded: the matches' extent stands in for the images
    return tuple(tuple(np.ceil(np.max(x, axis=0) + 1).astype(int)) for x in (recon.x1, recon.x2))


def reconstruction_frame(recon) -> Frame:
    """The :class:`Frame` of a reconstruction as it is (its own frame), valid points only."""
    ok = np.asarray(recon.valid, bool) & np.isfinite(recon.points).all(axis=1)
    cov = None if recon.covariances is None else np.asarray(recon.covariances)[ok]
    title = f"{recon.cameras.kind} frame ({int(ok.sum())} points)"
    return Frame(
        recon.points[ok],
        recon.colors[ok],
        recon.cameras.P1,
        recon.cameras.P2,
        _image_sizes(recon),
        list(recon.planes),
        cov,
        title,
    )


def load_texture(path) -> pv.Texture | None:
    """A :class:`pyvista.Texture` of an image file (grey repeated to RGB, 16 bits reduced to
    8), or None when ``path`` is None or missing."""
    if path is None or not os.path.exists(path):
        return None
    from explorer.images import load_image

    a = load_image(path, max_size=1024).pixels
    if a.dtype == np.uint16:
        a = (a // 257).astype(np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    return pv.Texture(np.ascontiguousarray(a[:, :, :3]))


def image_textures(recon, textures: bool) -> tuple:
    """The textures (image 1, image 2) of a reconstruction, (None, None) when not wanted or
    when it has no image files."""
    if not textures or recon.image_paths is None:
        return None, None
    return tuple(load_texture(p) for p in recon.image_paths)


def robust_extent(points, centre=None) -> float:
    """The median distance of (N, 3) points to ``centre`` (their median by default); 1.0 when
    there are none."""
    pts = np.asarray(points, float)
    if len(pts) == 0:
        return 1.0
    c = np.median(pts, axis=0) if centre is None else centre
    r = float(np.median(np.linalg.norm(pts - c, axis=1)))
    return r if r > 0 else 1.0


def sized_frustum(P, image_size, size: float) -> meshes.Frustum:
    """The frustum of ``P`` with its edges from the centre to the image corners ``size`` long
    (at most): the depth follows from the camera, metric or projective."""
    unit = meshes.frustum_from_projection(P, image_size, 1.0)
    reach = float(np.max(np.linalg.norm(unit.image.points - unit.centre, axis=1)))
    return meshes.frustum_from_projection(P, image_size, size / reach)


def add_camera(plotter, P, image_size, name: str, *, size: float, color, texture=None) -> meshes.Frustum:
    """Draw the frustum of ``P`` (3, 4) as actors ``name`` (edges) and ``name + "_image"`` (the
    image rectangle, textured when ``texture`` is given); returns the :class:`Frustum`."""
    f = sized_frustum(P, image_size, size)
    plotter.add_mesh(f.lines, color=color, line_width=2, name=name)
    if texture is not None:
        plotter.add_mesh(f.image, texture=texture, lighting=False, name=f"{name}_image")
    else:
        plotter.add_mesh(f.image, color=color, opacity=0.25, name=f"{name}_image")
    return f


def _centre_or_median(P, points) -> np.ndarray:
    if meshes.has_finite_centre(P):
        return meshes.frustum_from_projection(P, (1, 1)).centre
    return np.median(points, axis=0) if len(points) else np.zeros(3)


def add_frame(
    plotter,
    frame: Frame,
    *,
    textures=(None, None),
    point_size: float = 6.0,
    frustum_size: float | None = None,
    ellipsoids: bool = False,
    confidence: float = 0.95,
    max_ellipsoids: int = 300,
    zoom: float = VIEW_ZOOM,
    margin: float = 5.0,
) -> None:
    """Draw a :class:`Frame` into the plotter's active renderer with the named actors of this
    module and the default view; ``frustum_size`` (the frame's units) defaults to a quarter of
    the points' median distance to camera 1."""
    c1 = _centre_or_median(frame.P1, frame.points)
    size = frustum_size if frustum_size is not None else 0.25 * robust_extent(frame.points, c1)
    if len(frame.points):
        cloud = meshes.point_cloud(frame.points, frame.colors)
        plotter.add_mesh(
            cloud, scalars="rgb", rgb=True, point_size=point_size, render_points_as_spheres=True, name="points"
        )
    notes, centres = [], [c1]
    for k in range(2):
        P = (frame.P1, frame.P2)[k]
        if not meshes.has_finite_centre(P):
            notes.append(f"camera {k + 1}: centre at infinity (not drawn)")
            continue
        f = add_camera(
            plotter, P, frame.image_sizes[k], f"camera{k + 1}", size=size, color=CAMERA_COLORS[k], texture=textures[k]
        )
        centres.append(f.centre)
    for i, patch in enumerate(frame.planes):
        mesh = meshes.plane_patch_mesh(patch, frame.P1, frame.image_sizes[0])
        if textures[0] is not None:  # unlit: the image's own colours
            style = {"texture": textures[0], "lighting": False}
        else:
            style = {"color": PLANE_COLORS[i % len(PLANE_COLORS)]}
        plotter.add_mesh(mesh, opacity=PLANE_OPACITY, name=f"plane_{patch.label}", **style)
    if ellipsoids and frame.covariances is not None:
        mesh = meshes.ellipsoids(frame.points, frame.covariances, confidence, max_count=max_ellipsoids)
        if mesh.n_points:
            plotter.add_mesh(mesh, color="#ff7f0e", opacity=0.5, name="ellipsoids")
    title = "\n".join([frame.title, *notes]) if frame.title else "\n".join(notes)
    if title:
        plotter.add_text(title, position="upper_edge", font_size=9, color=TEXT_COLOR, name="title")
    set_default_view(plotter, frame.points, centres, zoom, margin)


def set_default_view(plotter, points, centres, zoom: float = VIEW_ZOOM, margin: float = 5.0) -> None:
    """Look at the cameras and the points from behind and above camera 1, along
    :data:`VIEW_DIRECTION` (camera 1's frame: +Z forward, image y down, so "up" is -Y), fitted
    to the camera ``centres`` (K, 3) and the points (N, 3) between the ``margin`` and
    100 - ``margin`` percentiles (on each axis), then zoomed by ``zoom``."""
    pts, centres = np.asarray(points, float), np.atleast_2d(np.asarray(centres, float))
    lo, hi = np.percentile(pts, [margin, 100 - margin], axis=0) if len(pts) else (centres[0] - 1, centres[0] + 1)
    lo, hi = np.minimum(lo, centres.min(axis=0)), np.maximum(hi, centres.max(axis=0))
    focal = 0.5 * (lo + hi)
    d = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    cam = plotter.camera
    cam.focal_point = focal
    cam.position = focal - d * np.linalg.norm(hi - lo)
    cam.up = (0.0, -1.0, 0.0)
    plotter.reset_camera(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    cam.zoom(zoom)
    plotter.reset_camera_clipping_range()


def view_from_camera(plotter, K, R, t, image_size) -> None:
    """Set the active renderer's camera to the metric camera K [R | t] (X_cam = R X + t, +Z
    forward, image y down): centre -R^T t, the vertical view angle 2 atan(h / (2 fy)) and the
    principal point by the window centre, so that a window of the image's size (w, h) shows
    what the camera saw (square pixels assumed: fx = fy, no skew)."""
    K, R = np.asarray(K, float), np.asarray(R, float)
    t = np.asarray(t, float).reshape(3)
    w, h = (float(s) for s in image_size)
    centre = -R.T @ t
    cam = plotter.camera
    cam.position = centre
    cam.focal_point = centre + R[2]  # R^T e_z: the optical axis in the world frame
    cam.up = -R[1]  # R^T (-e_y): image up
    cam.view_angle = float(np.degrees(2 * np.arctan(h / (2 * K[1, 1]))))
    cam.SetWindowCenter(-2 * (K[0, 2] - (w - 1) / 2) / w, 2 * (K[1, 2] - (h - 1) / 2) / h)
    plotter.reset_camera_clipping_range()


def new_plotter(plotter, off_screen, window_size, shape=(1, 1)):
    """``plotter`` itself, or a new :class:`pyvista.Plotter` of ``shape`` subplots on the scene's background."""
    if plotter is not None:
        return plotter
    p = pv.Plotter(off_screen=off_screen, window_size=list(window_size), shape=shape)
    p.set_background(BACKGROUND)
    return p


def reconstruction_plotter(
    recon,
    *,
    plotter=None,
    textures: bool = True,
    ellipsoids: bool = False,
    off_screen: bool | None = None,
    point_size: float = 6.0,
    frustum_size: float | None = None,
    confidence: float = 0.95,
    max_ellipsoids: int = 300,
    window_size=(800, 600),
):
    """A plotter showing a reconstruction in its own frame.

    Parameters
    ----------
    recon : Reconstruction
        A :class:`~explorer.reconstruction.model.Reconstruction` (metric: camera 1's frame;
        projective: the projective frame); its valid points are drawn.
    plotter : pyvista.Plotter, optional
        Draw into this plotter's active renderer instead of a new one.
    textures : bool
        Texture the image rectangles and the planes with the images (when
        ``recon.image_paths`` is set; otherwise flat colours).
    ellipsoids : bool
        Add the points' confidence ellipsoids (``recon.covariances``) at ``confidence``.
    off_screen : bool, optional
        Passed to :class:`pyvista.Plotter` (True for screenshots without a display).
    point_size : float
        Point size in screen pixels.
    frustum_size : float, optional
        Length of a frustum's edges (the frame's units); None: a quarter of the points'
        median distance to camera 1.
    confidence : float
        Probability inside each ellipsoid, in (0, 1).
    max_ellipsoids : int
        Most ellipsoids drawn.
    window_size : tuple
        (width, height) in pixels of a new plotter.

    Returns
    -------
    pyvista.Plotter
        With the actors "points", "camera1", "camera2", "camera1_image", "camera2_image",
        "plane_<label>" for each patch, "ellipsoids" when asked, viewed from behind and above
        camera 1 (looking along +Z, image y down).
    """
    p = new_plotter(plotter, off_screen, window_size)
    add_frame(
        p,
        reconstruction_frame(recon),
        textures=image_textures(recon, textures),
        point_size=point_size,
        frustum_size=frustum_size,
        ellipsoids=ellipsoids,
        confidence=confidence,
        max_ellipsoids=max_ellipsoids,
    )
    return p
