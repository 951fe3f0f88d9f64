"""What every export writes, computed once: the valid points, the cameras, their frusta.

Frames (docs/conventions.md): the world is camera 1's frame; a camera looks down its +Z
axis with +X right and +Y down (pixels); X2 = R X1 + t, so camera 2's centre is -R^T t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.reconstruction.cameras import image_corners
from explorer.reconstruction.model import Reconstruction, finite_valid

#: Segments of a frustum over its 5 vertices (centre, then the 4 image corners).
FRUSTUM_EDGES = np.array([[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [2, 3], [3, 4], [4, 1]])
#: Depth of the drawn frusta, as a fraction of the scene's size (diagonal of its bounding box).
FRUSTUM_FRACTION = 0.15
_PALETTE = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75], [227, 119, 194]],
    np.uint8,
)


@dataclass
class SceneCamera:
    """``name`` ('camera1', 'camera2'); ``K`` (3, 3); ``size`` (w, h) pixels (the image's,
    or (2 cx + 1, 2 cy + 1) when unknown); ``cam_to_world`` (4, 4) with X_world = M X_cam;
    ``frustum_cam`` (5, 3) the centre and the image corners (-0.5, -0.5), (w - 0.5, -0.5),
    (w - 0.5, h - 0.5), (-0.5, h - 0.5) back-projected to the frustum depth, camera frame."""

    name: str
    K: np.ndarray
    size: tuple
    cam_to_world: np.ndarray
    frustum_cam: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """(3,) the centre in the world frame."""
        return self.cam_to_world[:3, 3].copy()

    @property
    def frustum(self) -> np.ndarray:
        """(5, 3) the frustum's vertices in the world frame."""
        return self.frustum_cam @ self.cam_to_world[:3, :3].T + self.cam_to_world[:3, 3]


@dataclass
class Scene:
    """``points`` (M, 3) the valid points (world frame), ``colors`` (M, 3) uint8, ``index``
    (M,) their rows in the reconstruction; ``cameras`` the :class:`SceneCamera` s (none for a
    projective reconstruction: a projective frame has no meaningful frustum); ``planes`` the
    reconstruction's PlanePatch list; ``metric`` whether the frame is metric; ``depth`` the
    frusta's depth (world units)."""

    points: np.ndarray
    colors: np.ndarray
    index: np.ndarray
    cameras: list
    planes: list
    metric: bool
    depth: float


def check_reconstruction(recon) -> Reconstruction:
    """``recon`` itself, or a ValueError naming it when it is not a Reconstruction."""
    if not isinstance(recon, Reconstruction):
        raise ValueError(f"recon must be an explorer.reconstruction.model.Reconstruction, got {type(recon).__name__}")
    return recon


def image_size(K, size) -> tuple:
    """(w, h) ints: ``size`` when known, else the size whose centre is K's principal point."""
    if size is not None:
        return int(size[0]), int(size[1])
    return int(round(2 * K[0, 2] + 1)), int(round(2 * K[1, 2] + 1))


def frustum(K, size, depth: float) -> np.ndarray:
    """(5, 3) a camera's centre (origin) and its image corners at ``depth`` (camera frame)."""
    rays = np.c_[image_corners(size), np.ones(4)] @ np.linalg.inv(K).T
    return np.vstack([np.zeros(3), depth * rays / rays[:, 2:3]])


def camera_to_world(R, t) -> np.ndarray:
    """(4, 4) [R^T | -R^T t], the pose of a camera with X_cam = R X_world + t."""
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R.T, -R.T @ t
    return M


def valid_index(recon) -> np.ndarray:
    """(M,) the rows of ``recon`` an export writes: valid, and finite even where a caller
    marked a NaN or inf point valid after the reconstruction was made."""
    return np.flatnonzero(finite_valid(check_reconstruction(recon).valid, recon.points))


def scene_size(ends: np.ndarray) -> float:
    """The diagonal of the bounding box of (M, 3) finite ``ends``, computed without overflow
    for huge coordinates and capped at 1e300, so that frusta drawn at a fraction of it stay
    finite."""
    scale = float(np.abs(ends).max())
    if not scale:
        return 0.0
    return min(scale * float(np.linalg.norm(ends.max(axis=0) / scale - ends.min(axis=0) / scale)), 1e300)


def scene(recon) -> Scene:
    """The :class:`Scene` of a reconstruction; a ValueError naming ``recon`` when it has no
    valid point (there is nothing to draw)."""
    index = valid_index(recon)
    if not len(index):
        raise ValueError("recon has no valid point (finite and in front of both cameras): nothing to export")
    points = np.asarray(recon.points, float)[index]
    c = recon.cameras
    metric = c.kind == "metric"
    poses = [np.eye(4), camera_to_world(c.R, c.t)] if metric else []
    depth = FRUSTUM_FRACTION * scene_size(np.vstack([points] + [p[:3, 3] for p in poses]))
    depth = depth if depth > 0 else 1.0
    sizes = recon.image_sizes or (None, None)
    cams = []
    for k, (K, pose) in enumerate(zip((c.K1, c.K2), poses)):
        size = image_size(K, sizes[k])
        cams.append(SceneCamera(f"camera{k + 1}", np.asarray(K, float), size, pose, frustum(K, size, depth)))
    colors = np.asarray(recon.colors, np.uint8)[index]
    return Scene(points, colors, index, cams, list(recon.planes), metric, depth)


def as_float32(a) -> np.ndarray:
    """``a`` as float32 (what PLY, glTF and the HTML page store); a ValueError naming
    ``recon`` when a value is beyond float32's range (it would be stored as inf)."""
    a = np.asarray(a, float)
    big = np.abs(a) > np.finfo(np.float32).max
    if big.any():
        top = np.abs(a[big]).max()
        raise ValueError(f"recon has a coordinate of {top:.3g}, beyond the float32 range of this format")
    return a.astype(np.float32)


def fan_triangles(k: int) -> np.ndarray:
    """(k - 2, 3) vertex indices of the triangle fan of a convex k-gon (counter-clockwise kept)."""
    i = np.arange(1, k - 1)
    return np.c_[np.zeros(k - 2, int), i, i + 1]


def plane_color(i: int) -> np.ndarray:
    """(3,) uint8 the colour of the i-th plane (a fixed palette, cycled)."""
    return _PALETTE[i % len(_PALETTE)]
