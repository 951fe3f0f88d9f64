"""Piecewise-planar synthetic worlds with exact ground truth.

- :func:`corridor_world`: floor, two walls, ceiling and an end wall, textured, seen by two
  cameras moving down the corridor (in the spirit of Faugeras & Lustman, Fig. 7).
- :func:`grid_world`: a planar calibration grid (a chequerboard) seen by two or three
  cameras (their Fig. 9), with the exact grid corners.
Frames: world = camera 1 (x right, y down, z forward); X_k = R_k X + t_k for camera k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.synthetic.render import Camera, Patch, cast, render, texture
from explorer.synthetic.scenes import fundamental_from_motion, intrinsics, rotation


@dataclass
class PlanarWorld:
    """Cameras (camera 1 at the origin), textured patches, and what they define."""

    cameras: list
    patches: list

    def plane(self, label: int) -> tuple[np.ndarray, float]:
        """(n, d) of the plane of ``label``: n . X = d in camera 1's frame, |n| = 1."""
        p = next(p for p in self.patches if p.label == label)
        return p.normal, p.d

    def homography(self, label: int, k: int = 1) -> np.ndarray:
        """x_k ~ H x_1 induced by plane ``label`` between camera 1 and camera k+1:
        H = K2 (R + t n^T / d) K1^-1 (with n . X = d), unit norm."""
        c1, c2 = self.cameras[0], self.cameras[k]
        n, d = self.plane(label)
        H = c2.K @ (c2.R + np.outer(c2.t, n) / d) @ np.linalg.inv(c1.K)
        return H / np.linalg.norm(H)

    def fundamental(self, k: int = 1) -> np.ndarray:
        """The true F between camera 1 and camera k+1 (x_k^T F x_1 = 0)."""
        c1, c2 = self.cameras[0], self.cameras[k]
        return fundamental_from_motion(c1.K, c2.K, c2.R, c2.t)

    def render(self, k: int, supersample: int = 2):
        """(image (H, W) float, labels (H, W) uint8, depth (H, W)) seen by camera k."""
        return render(self.cameras[k], self.patches, supersample=supersample)

    def true_matches(self, n: int, rng, k: int = 1, margin: float = 2.0):
        """Up to n exact matches (x1, x2, labels) between camera 1 and camera k+1: random
        pixels of image 1 on a plane, kept when the same plane point is visible (not
        occluded, inside the image by ``margin`` px) in image k+1."""
        c1, c2 = self.cameras[0], self.cameras[k]
        w, h = c1.image_size
        pix = rng.uniform([margin, margin], [w - 1 - margin, h - 1 - margin], (4 * n, 2))
        lab, depth, _ = cast(c1, self.patches, pix)
        ok = lab > 0
        pix, lab, depth = pix[ok], lab[ok], depth[ok]
        X = (np.concatenate([pix, np.ones((len(pix), 1))], axis=1) @ np.linalg.inv(c1.K).T) * depth[:, None]
        x2, z2 = c2.project(X)
        w2, h2 = c2.image_size
        inside = (z2 > 0) & (x2[:, 0] >= margin) & (x2[:, 0] <= w2 - 1 - margin)
        inside &= (x2[:, 1] >= margin) & (x2[:, 1] <= h2 - 1 - margin)
        lab2, depth2, _ = cast(c2, self.patches, np.where(inside[:, None], x2, 0.0))
        seen = inside & (lab2 == lab) & (np.abs(depth2 - z2) <= 1e-6 * np.maximum(z2, 1.0))
        return pix[seen][:n], x2[seen][:n], lab[seen][:n]


def _patch(label, origin, u, v, size, rng, texels_per_unit):
    shape = (max(32, int(size[1] * texels_per_unit)), max(32, int(size[0] * texels_per_unit)))
    return Patch(
        label,
        np.asarray(origin, float),
        np.asarray(u, float),
        np.asarray(v, float),
        size,
        texture(rng, shape, rectangles=int(0.02 * shape[0] * shape[1] ** 0.5)),
    )


def corridor_world(
    *,
    rng,
    image_size=(640, 480),
    focal=500.0,
    width=3.0,
    height=2.4,
    length=16.0,
    forward=0.6,
    sideways=0.1,
    yaw_deg=3.0,
    texels_per_unit=96,
) -> PlanarWorld:
    """A textured corridor seen by two cameras.

    The corridor spans x in [-width/2, width/2], y in [-height/2, height/2] (y down: the
    floor is y = +height/2), z in [0.5, length]. Camera 2 moves ``forward`` along z and
    ``sideways`` along x and turns by ``yaw_deg`` about the vertical axis. Labels: 1 floor,
    2 left wall, 3 right wall, 4 ceiling, 5 end wall.
    """
    W, Hh, z0 = width / 2, height / 2, 0.5
    L = length - z0
    ex, ey, ez = np.eye(3)
    patches = [
        _patch(1, [-W, Hh, z0], ex, ez, (width, L), rng, texels_per_unit),  # floor, normal -y
        _patch(2, [-W, -Hh, z0], ez, ey, (L, height), rng, texels_per_unit),  # left wall, normal -x
        _patch(3, [W, -Hh, z0], ey, ez, (height, L), rng, texels_per_unit),  # right wall
        _patch(4, [-W, -Hh, z0], ez, ex, (L, width), rng, texels_per_unit),  # ceiling
        _patch(5, [-W, -Hh, length], ex, ey, (width, height), rng, texels_per_unit),  # end wall
    ]
    K = intrinsics(focal, image_size)
    R2 = rotation([0, 1, 0], np.deg2rad(yaw_deg))
    C2 = np.array([sideways, 0.0, forward])
    cams = [Camera(K, np.eye(3), np.zeros(3), tuple(image_size)), Camera(K, R2, -R2 @ C2, tuple(image_size))]
    return PlanarWorld(cams, patches)


def chequerboard(rows: int, cols: int, texels: int = 24) -> np.ndarray:
    """A (rows x cols)-square chequerboard texture with a white border of one square."""
    sq = np.indices((rows + 2, cols + 2)).sum(axis=0) % 2 == 0
    sq[0, :] = sq[-1, :] = sq[:, 0] = sq[:, -1] = True
    img = np.where(sq, 0.9, 0.1)
    return np.kron(img, np.ones((texels, texels)))


def grid_world(
    *, rows=7, cols=9, square=0.03, n_cameras=2, image_size=(640, 480), focal=700.0, distance=0.6
) -> PlanarWorld:
    """A planar chequerboard of rows x cols squares of side ``square`` (with a one-square
    white border) at ``distance`` in front of camera 1, tilted, seen by ``n_cameras``
    (2 or 3) cameras placed around it, all looking at its centre. Label 1."""
    border = square
    size = (cols * square + 2 * border, rows * square + 2 * border)
    tilt = rotation([1.0, 0.3, 0.0], np.deg2rad(20.0))
    u, v = tilt @ np.array([1.0, 0, 0]), tilt @ np.array([0, 1.0, 0])
    centre = np.array([0.0, 0.0, distance])
    origin = centre - u * size[0] / 2 - v * size[1] / 2
    patch = Patch(1, origin, u, v, size, chequerboard(rows, cols))
    K = intrinsics(focal, image_size)
    cams = [Camera(K, np.eye(3), np.zeros(3), tuple(image_size))]
    for k, (dx, dy) in enumerate([(0.25, 0.05), (-0.2, -0.12)][: n_cameras - 1]):
        C = np.array([dx, dy, 0.03 * (k + 1)])
        cams.append(_look_at(K, C, centre, image_size))
    return PlanarWorld(cams, [patch])


def _look_at(K, C, target, image_size) -> Camera:
    z = (target - C) / np.linalg.norm(target - C)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in the world frame
    return Camera(K, R, -R @ C, tuple(image_size))


def grid_corners(world: PlanarWorld, rows=7, cols=9, square=0.03):
    """Inner corners of the chequerboard: (ij (M, 2) int grid indices, X (M, 3) world
    points, [pixels (M, 2) in each camera])."""
    p = world.patches[0]
    i, j = np.meshgrid(np.arange(rows + 1), np.arange(cols + 1), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], axis=1)
    border = (p.size[0] - cols * square) / 2
    X = p.origin + (border + ij[:, 1:2] * square) * p.u + (border + ij[:, 0:1] * square) * p.v
    return ij, X, [c.project(X)[0] for c in world.cameras]
