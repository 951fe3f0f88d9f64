"""The projective and the metric frame of one reconstruction, side by side.

X_proj = T X_metric with T = ``Reconstruction.to_metric`` (X_metric ~ T^-1 X_proj); cameras map
as P_proj = P_metric T^-1, so both frames project every point to the same pixels.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from explorer.view3d.scene import (
    TEXT_COLOR,
    Frame,
    add_frame,
    image_textures,
    new_plotter,
    reconstruction_frame,
    robust_extent,
)

#: a normalized frame (unit median distance) keeps the points and plane patches within this radius
NEAR_LIMIT = 10.0


def transform_points(M, points) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points mapped by a 4 x 4 ``M`` and Euclideanized, with the (N,) mask of those
    that stay finite (w not ~0); the others are NaN."""
    Xh = np.c_[np.asarray(points, float), np.ones(len(points))] @ np.asarray(M, float).T
    w = Xh[:, 3]
    ok = np.abs(w) > 1e-12 * np.linalg.norm(Xh, axis=1)
    out = np.full((len(Xh), 3), np.nan)
    out[ok] = Xh[ok, :3] / w[ok, None]
    return out, ok & np.isfinite(out).all(axis=1)


def frame_normalizer(points, *, per_axis: bool = False, limit: float = NEAR_LIMIT) -> tuple[np.ndarray, np.ndarray]:
    """The 4 x 4 map S that centres (N, 3) points on their median and scales their median
    distance to 1 -- a similarity, or with ``per_axis`` a diagonal affine map scaling each
    axis's median absolute deviation to 1 (still a change of projective frame) -- and the (N,)
    mask of the points within ``limit`` of the centre after it (the others are far outliers,
    e.g. near the plane at infinity of a projective frame)."""
    c = np.median(points, axis=0)
    if per_axis:
        mad = np.median(np.abs(points - c), axis=0)
        s = 1.0 / np.where(mad > 0, mad, 1.0)
    else:
        s = np.full(3, 1.0 / robust_extent(points, c))
    S = np.eye(4)
    S[:3, :3] = np.diag(s)
    S[:3, 3] = -s * c
    return S, np.linalg.norm(s * (points - c), axis=1) <= limit


def mapped_frame(frame: Frame, M, title: str, *, per_axis: bool = False) -> Frame:
    """``frame`` under the 4 x 4 (projective) map M, X' ~ M X: points Euclideanized (those that
    stay finite), cameras P' = P M^-1, plane polygons mapped (a plane crossing the plane at
    infinity, or reaching beyond :data:`NEAR_LIMIT`, is dropped); then centred and scaled by
    :func:`frame_normalizer` (``per_axis`` passed on)."""
    pts, ok = transform_points(M, frame.points)
    S, near = frame_normalizer(pts[ok], per_axis=per_axis)
    keep = np.flatnonzero(ok)[near]
    MS = S @ np.asarray(M, float)
    MS_inv = np.linalg.inv(MS)
    planes = []
    for patch in frame.planes:
        poly, pok = transform_points(MS, patch.polygon)
        if pok.all() and np.linalg.norm(poly, axis=1).max() <= NEAR_LIMIT:
            planes.append(replace(patch, polygon=poly))
    return Frame(
        transform_points(S, pts[keep])[0],
        frame.colors[keep],
        frame.P1 @ MS_inv,
        frame.P2 @ MS_inv,
        frame.image_sizes,
        planes,
        None,
        f"{title} ({len(keep)} points)",
    )


def side_by_side(
    recon,
    *,
    textures: bool = True,
    off_screen: bool | None = None,
    point_size: float = 5.0,
    window_size=(1200, 500),
    scale_axes: bool = False,
):
    """The projective frame (left) next to the metric frame (right) of one reconstruction.

    The projective frame is X_proj = T X_metric with T = ``recon.to_metric`` (X_metric ~ T^-1
    X_proj): points Euclideanized (only those that stay finite), cameras P_proj = P_metric T^-1
    (so they project every point to the same pixels), planes mapped. Each frame is centred on
    its points' median and scaled to a unit median distance (a similarity: the shapes are the
    frames' own), so that both are readable at the same zoom; far outliers, beyond 10 such
    units, are left out. With ``scale_axes`` the projective frame is scaled axis by axis to unit
    median deviations instead (an affine map, itself a change of projective frame), which fills
    the view when the canonical frame is much flatter along one axis. A reconstruction without a
    metric frame (``to_metric`` None, a projective pair) shows its projective frame alone with
    a note on the right.

    Returns
    -------
    pyvista.Plotter with shape (1, 2): renderer (0, 0) the projective frame, (0, 1) the metric
    frame, each with the actors of :func:`reconstruction_plotter` and a "title" text.
    """
    p = new_plotter(None, off_screen, window_size, shape=(1, 2))
    tex = image_textures(recon, textures)
    frame = reconstruction_frame(recon)
    suffix = ", axes scaled" if scale_axes else ""
    identity = np.eye(4)
    if recon.to_metric is None:
        p.subplot(0, 0)
        add_frame(
            p,
            mapped_frame(frame, identity, "projective frame" + suffix, per_axis=scale_axes),
            textures=tex,
            point_size=point_size,
            zoom=1.0,
            margin=0.0,
        )
        p.subplot(0, 1)
        p.add_text(
            "no metric frame:\nthe pair has no intrinsics", position="upper_edge", font_size=10, color=TEXT_COLOR
        )
        return p
    p.subplot(0, 0)
    proj = mapped_frame(frame, recon.to_metric, "projective frame: X = T X_metric" + suffix, per_axis=scale_axes)
    add_frame(p, proj, textures=tex, point_size=point_size, zoom=1.0, margin=0.0)
    p.subplot(0, 1)
    add_frame(
        p, mapped_frame(frame, identity, "metric frame (camera 1)"), textures=tex, point_size=point_size, zoom=1.2
    )
    return p
