"""A two-view reconstruction: cameras, points, colours, and where they came from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer import _validate as v
from explorer.reconstruction.cameras import CameraPair, cameras_from_fundamental, metric_cameras, metric_upgrade
from explorer.reconstruction.triangulation import triangulate


@dataclass
class Reconstruction:
    """``cameras`` (a :class:`CameraPair`, 'projective' or 'metric'); ``points`` (N, 3)
    Euclidean in camera 1's frame (projective frame for a projective pair), ``X`` (N, 4)
    homogeneous; ``colors`` (N, 3) uint8 sampled from image 1 (grey repeated, or zeros);
    ``valid`` (N,) bool: finite and in front of both cameras; ``reprojection_errors`` (N, 2)
    pixels; ``x1``, ``x2`` the matches; ``source`` (pair name, matcher, estimator ...);
    ``to_metric`` the 4 x 4 T with X_metric ~ T^-1 X_projective when both frames exist;
    ``F`` (x2^T F x1 = 0)."""

    cameras: CameraPair
    X: np.ndarray
    points: np.ndarray
    colors: np.ndarray
    valid: np.ndarray
    reprojection_errors: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    F: np.ndarray
    method: str
    source: dict = field(default_factory=dict)
    to_metric: np.ndarray | None = None


def sample_colors(image, x) -> np.ndarray:
    """(N, 3) uint8 colours of an (H, W) or (H, W, 3) image at (N, 2) pixels (nearest)."""
    if image is None:
        return np.zeros((len(x), 3), np.uint8)
    a = np.asarray(image)
    r = np.clip(np.rint(x).astype(int), 0, [a.shape[1] - 1, a.shape[0] - 1])
    c = a[r[:, 1], r[:, 0]]
    if c.ndim == 1:
        c = np.repeat(c[:, None], 3, axis=1)
    c = c[:, :3].astype(float)
    if a.dtype == np.uint16:
        c = c / 257.0
    elif np.issubdtype(a.dtype, np.floating):
        c = c * 255.0
    return np.clip(np.rint(c), 0, 255).astype(np.uint8)


def reconstruct(F, x1, x2, *, K1=None, K2=None, method: str = "optimal", image1=None, source=None) -> Reconstruction:
    """Triangulate matches (N, 2) under F: the metric pair when K1, K2 are given (and the
    4 x 4 to the canonical projective frame), else the canonical projective pair (A.2.1)."""
    x1, x2 = v.as_matches(x1, x2, min_count=1)
    F = v.as_matrix3(F, "F")
    proj = cameras_from_fundamental(F)
    cams, T = proj, None
    if (K1 is None) != (K2 is None):
        raise ValueError("K1 and K2 must be given together")
    if K1 is not None:
        cams = metric_cameras(F, K1, K2, x1, x2)
        T = metric_upgrade(proj, cams)
    tri = triangulate(cams.P1, cams.P2, x1, x2, method)
    valid = ~tri.at_infinity & tri.in_front.all(axis=1)
    return Reconstruction(
        cams,
        tri.X,
        tri.points,
        sample_colors(image1, x1),
        valid,
        tri.reprojection_errors,
        x1,
        x2,
        F,
        method,
        dict(source or {}),
        T,
    )
