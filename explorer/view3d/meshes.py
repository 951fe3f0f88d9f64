"""Pure mesh builders: numpy arrays in, pyvista datasets out (no plotter, no rendering).

Frames and units are the caller's: a reconstruction's frame (camera 1's for a metric pair,
the projective frame otherwise). Pixels follow docs/conventions.md (top-left pixel centre at
(0, 0), y down); texture coordinates (s, t) put the image's top-left corner at (0, 1), which is
how :class:`pyvista.Texture` maps an (H, W, 3) array (row 0 at the top).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyvista as pv

from explorer.reconstruction.cameras import image_corners
from explorer.reconstruction.uncertainty import ellipsoid_axes


class Frustum(NamedTuple):
    """A camera drawn in 3D: ``lines`` (PolyData: the four edges from the centre to the image
    corners and the image rectangle), ``image`` (PolyData: the image rectangle as one quad with
    texture coordinates, corners in the order top-left, top-right, bottom-right, bottom-left)
    and ``centre`` (3,) the camera centre, in the frame of the projection matrix."""

    lines: pv.PolyData
    image: pv.PolyData
    centre: np.ndarray


def _finite_rows(a: np.ndarray) -> np.ndarray:
    return np.isfinite(a.reshape(len(a), -1)).all(axis=1)


def point_cloud(points, colors=None) -> pv.PolyData:
    """A point cloud with per-point colours.

    Parameters
    ----------
    points : (N, 3) array_like
        Points in any frame; rows with a non-finite coordinate are dropped.
    colors : (N, 3) array_like of uint8, optional
        RGB per point, or None for a uniform light grey.

    Returns
    -------
    pyvista.PolyData
        One vertex per kept point, point arrays "rgb" (M, 3) uint8 and "index" (M,) the kept
        rows' indices into ``points``.
    """
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    rgb = np.full((len(pts), 3), 180, np.uint8) if colors is None else np.asarray(colors)
    if rgb.shape != (len(pts), 3):
        raise ValueError(f"colors must have shape ({len(pts)}, 3), got {rgb.shape}")
    keep = np.flatnonzero(_finite_rows(pts))
    cloud = pv.PolyData(pts[keep]) if len(keep) else pv.PolyData()
    if len(keep):
        cloud.point_data["rgb"] = np.clip(rgb[keep], 0, 255).astype(np.uint8)
        cloud.point_data["index"] = keep
    return cloud


def normalized_projection(P) -> np.ndarray:
    """P (3, 4) scaled so that its left 3 x 3 block M has det > 0 and a unit third row: then
    the third coordinate of P X is the depth of X along the principal axis (Hartley & Zisserman
    6.2.3) and M^-1 x has depth 1 for every image point x."""
    P = np.asarray(P, float)
    if P.shape != (3, 4) or not np.isfinite(P).all():
        raise ValueError(f"P must be a finite (3, 4) matrix, got shape {P.shape}")
    if not has_finite_centre(P):
        raise ValueError("P must have a non-singular left 3 x 3 block (a finite camera centre)")
    M = P[:, :3]
    return P * (np.sign(np.linalg.det(M)) / np.linalg.norm(M[2]))


def has_finite_centre(P, rtol: float = 1e-9) -> bool:
    """Whether the camera P (3, 4) has a finite centre: its left 3 x 3 block is non-singular
    (singular values s3 > rtol s1). The canonical projective camera P2 = [M | e2] of A.2.1 has
    M = -[e2]x F of rank 2: its centre is on the plane at infinity."""
    s = np.linalg.svd(np.asarray(P, float)[:, :3], compute_uv=False)
    return bool(s[2] > rtol * s[0])


def texture_coordinates(x, image_size) -> np.ndarray:
    """(N, 2) texture coordinates (s, t) of (N, 2) pixels x of an image (w, h):
    s = (x + 0.5) / w, t = 1 - (y + 0.5) / h (the image's top-left corner at (0, 1))."""
    w, h = (float(s) for s in image_size)
    x = np.asarray(x, float)
    return np.c_[(x[:, 0] + 0.5) / w, 1.0 - (x[:, 1] + 0.5) / h]


def frustum_from_projection(P, image_size, depth: float = 1.0) -> Frustum:
    """The frustum of a finite camera ``P`` (3, 4), metric or projective: its centre C (the
    null vector of P) and the image corners back-projected to C + depth M^-1 x (``depth`` along
    the principal axis, in the frame's units, with P normalized by :func:`normalized_projection`).
    ``image_size`` (w, h) pixels."""
    P = normalized_projection(P)
    M_inv = np.linalg.inv(P[:, :3])
    centre = -M_inv @ P[:, 3]
    corners = np.c_[image_corners(image_size), np.ones(4)]
    far = centre + depth * corners @ M_inv.T  # (4, 3)
    pts = np.vstack([centre, far])
    edges = [(0, 1), (0, 2), (0, 3), (0, 4), (1, 2), (2, 3), (3, 4), (4, 1)]
    lines = pv.PolyData(pts, lines=np.array([(2, a, b) for a, b in edges]).ravel())
    image = pv.PolyData(far.copy(), faces=np.array([4, 0, 1, 2, 3]))
    image.active_texture_coordinates = texture_coordinates(image_corners(image_size), image_size)
    return Frustum(lines, image, centre)


def frustum(K, R, t, image_size, depth: float = 1.0) -> Frustum:
    """The frustum of the metric camera P = K [R | t] (X_cam = R X + t, looking down +Z, image
    y down): centre -R^T t and the four image corners (-0.5, -0.5) .. (w - 0.5, h - 0.5)
    back-projected at Z_cam = ``depth``. K (3, 3) pixels, R (3, 3), t (3,), image_size (w, h)."""
    K, R = np.asarray(K, float), np.asarray(R, float)
    t = np.asarray(t, float).reshape(3, 1)
    return frustum_from_projection(K @ np.hstack([R, t]), image_size, depth)


def plane_patch_mesh(patch, P1=None, image_size=None, *, subdivisions: int = 3) -> pv.PolyData:
    """A plane patch as triangles (a fan over its convex polygon, each triangle split into
    4^``subdivisions`` smaller ones: image 1 sees the plane through a homography, which linear
    interpolation of texture coordinates only follows over small triangles).

    Parameters
    ----------
    patch : PlanePatch or (K, 3) array_like
        A :class:`~explorer.reconstruction.model.PlanePatch` (its ``polygon`` (K, 3) in the
        reconstruction's frame is used) or a (K, 3) array of polygon vertices.
    P1 : (3, 4) array_like, optional
        Camera 1 in the same frame. With ``image_size``, texture coordinates come from
        projecting the vertices into image 1 (:func:`texture_coordinates`, clipped to [0, 1]).
    image_size : tuple, optional
        Image 1's (w, h) in pixels.
    subdivisions : int
        Each triangle of the fan is split into 4^``subdivisions``.

    Returns
    -------
    pyvista.PolyData
        The triangles, with texture coordinates when ``P1`` and ``image_size`` are given.
    """
    poly = np.asarray(getattr(patch, "polygon", patch), float)
    if poly.ndim != 2 or poly.shape[1] != 3 or len(poly) < 3:
        raise ValueError(f"the polygon must have shape (K >= 3, 3), got {poly.shape}")
    k = len(poly)
    faces = np.array([(3, 0, i, i + 1) for i in range(1, k - 1)]).ravel()
    mesh = pv.PolyData(poly.copy(), faces=faces)
    if subdivisions > 0:
        mesh = mesh.subdivide(int(subdivisions), "linear")
    if P1 is not None and image_size is not None:
        x = np.c_[mesh.points, np.ones(mesh.n_points)] @ np.asarray(P1, float).T
        mesh.active_texture_coordinates = np.clip(texture_coordinates(x[:, :2] / x[:, 2:], image_size), 0.0, 1.0)
    return mesh


def unit_sphere(resolution: int = 16) -> pv.PolyData:
    """A triangulated unit sphere whose vertices include the six axis points (+-1 on each
    axis), so that a scaled copy's bounds are exactly its semi-axes."""
    resolution = max(4, 4 * (int(resolution) // 4))
    return pv.Sphere(radius=1.0, theta_resolution=resolution, phi_resolution=resolution // 2 + 1).triangulate()


def ellipsoids(points, covariances, confidence: float = 0.95, *, max_count: int = 300, resolution: int = 16):
    """The confidence ellipsoids of points, merged into one mesh.

    Parameters
    ----------
    points : (N, 3) array_like
        Centres, in a reconstruction's frame.
    covariances : (N, 3, 3) array_like
        Their covariances (same frame and units); rows with a non-finite entry (or a
        non-finite point) are skipped.
    confidence : float
        Probability inside each ellipsoid; the semi-axes are sqrt(chi2_3(confidence)) times
        the square roots of the eigenvalues (2.80 sigma at 0.95), from
        :func:`~explorer.reconstruction.uncertainty.ellipsoid_axes`.
    max_count : int
        At most this many ellipsoids: every k-th usable row, k = ceil(usable / max_count).
    resolution : int
        Sphere tessellation (a multiple of 4).

    Returns
    -------
    pyvista.PolyData
        Triangles with the point array "index" (the row of ``points`` each vertex belongs
        to); empty when no row is usable.
    """
    pts = np.asarray(points, float)
    cov = np.asarray(covariances, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or cov.shape != (len(pts), 3, 3):
        raise ValueError(f"points (N, 3) and covariances (N, 3, 3) expected, got {pts.shape} and {cov.shape}")
    if max_count < 1:
        raise ValueError(f"max_count must be >= 1, got {max_count}")
    usable = np.flatnonzero(_finite_rows(pts) & _finite_rows(cov))
    if len(usable) == 0:
        return pv.PolyData()
    rows = usable[:: int(np.ceil(len(usable) / max_count))]
    lengths, dirs = ellipsoid_axes(cov[rows], confidence=confidence)
    sphere = unit_sphere(resolution)
    s = np.asarray(sphere.points, float)  # (m, 3)
    verts = pts[rows, None, :] + np.einsum("nab,nb,mb->nma", dirs, lengths, s)
    tri = sphere.faces.reshape(-1, 4)
    offsets = (np.arange(len(rows)) * len(s))[:, None, None]
    faces = np.concatenate([tri[None, :, :1].repeat(len(rows), 0), tri[None, :, 1:] + offsets], axis=2)
    mesh = pv.PolyData(verts.reshape(-1, 3), faces=faces.ravel())
    mesh.point_data["index"] = np.repeat(rows, len(s))
    return mesh
