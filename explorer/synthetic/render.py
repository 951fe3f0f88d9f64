"""Ray casting of textured planar patches: images, per-pixel plane labels and depths.

World frame = camera 1. A camera is (K, R, t) with X_cam = R X + t and pixels x ~ K X_cam
(origin at the centre of the top-left pixel). Each pixel's ray is intersected with every
patch; the nearest hit in front of the camera gives the pixel its texture value, its plane
label (0: nothing) and its depth. Rendering is supersampled and box-filtered. Numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Patch:
    """A bounded textured rectangle of a plane.

    label : plane label (>= 1). origin : (3,) a corner, world frame. u, v : (3,) orthonormal
    in-plane axes; the patch is origin + a u + b v for 0 <= a <= size[0], 0 <= b <= size[1]
    (scene units). texture : (Ht, Wt) float array in [0, 1], stretched over the patch.
    The plane is n . X = d with n = u x v.
    """

    label: int
    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    size: tuple
    texture: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal n = u x v of the plane, world frame."""
        return np.cross(self.u, self.v)

    @property
    def d(self) -> float:
        """The plane's offset d in n . X = d, scene units."""
        return float(self.normal @ self.origin)


@dataclass
class Camera:
    """K (3, 3), R (3, 3), t (3,): X_cam = R X_world + t; image_size (width, height)."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    image_size: tuple

    @property
    def center(self) -> np.ndarray:
        """(3,) optical centre -R^T t, world frame."""
        return -self.R.T @ self.t

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) and depths (N,) of world points X (N, 3)."""
        Xc = X @ self.R.T + self.t
        p = Xc @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return p[:, :2] / p[:, 2:3], Xc[:, 2]


def sample_bilinear(tex: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of tex (H, W) at float pixel positions x, y (clamped to the edge)."""
    h, w = tex.shape
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(int), w - 2) if w > 1 else np.zeros_like(x, int)
    y0 = np.minimum(np.floor(y).astype(int), h - 2) if h > 1 else np.zeros_like(y, int)
    fx, fy = x - x0, y - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    top = tex[y0, x0] * (1 - fx) + tex[y0, x1] * fx
    bottom = tex[y1, x0] * (1 - fx) + tex[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def cast(camera: Camera, patches, pixels: np.ndarray):
    """Intersect the rays through (M, 2) pixels with the patches.

    Returns (label (M,) int, depth (M,) along the optical axis, value (M,) texture value
    in [0, 1]; label 0, depth inf, value 0 where no patch is hit)."""
    rays = np.concatenate([pixels, np.ones((len(pixels), 1))], axis=1) @ np.linalg.inv(camera.K).T
    dirs = rays @ camera.R  # world-frame directions (R^T applied to each row)
    C = camera.center
    best = np.full(len(pixels), np.inf)
    label = np.zeros(len(pixels), int)
    value = np.zeros(len(pixels))
    for p in patches:
        n = p.normal
        denom = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (p.d - n @ C) / denom
        X = C + lam[:, None] * dirs
        a = (X - p.origin) @ p.u
        b = (X - p.origin) @ p.v
        hit = (lam > 1e-9) & (a >= 0) & (a <= p.size[0]) & (b >= 0) & (b <= p.size[1]) & (lam < best)
        if not np.any(hit):
            continue
        th, tw = p.texture.shape
        value[hit] = sample_bilinear(p.texture, a[hit] / p.size[0] * (tw - 1), b[hit] / p.size[1] * (th - 1))
        best[hit] = lam[hit]
        label[hit] = p.label
    return label, best, value  # rays have unit z in the camera frame: lam is the depth


def render(camera: Camera, patches, *, supersample: int = 2, background: float = 0.0):
    """Render an image (H, W) float in [0, 1], its label map (H, W) uint8 and depth map
    (H, W) (inf where no patch). Labels and depths are those of the pixel centre."""
    w, h = camera.image_size
    s = supersample
    offs = (np.arange(s) + 0.5) / s - 0.5
    ys, xs = np.mgrid[0:h, 0:w]
    acc = np.zeros((h, w))
    for dy in offs:
        for dx in offs:
            pix = np.stack([xs.ravel() + dx, ys.ravel() + dy], axis=1).astype(float)
            lab, _, val = cast(camera, patches, pix)
            acc += np.where(lab > 0, val, background).reshape(h, w)
    centre = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float)
    lab, depth, _ = cast(camera, patches, centre)
    return acc / (s * s), lab.reshape(h, w).astype(np.uint8), depth.reshape(h, w)


def _upsample(grid: np.ndarray, shape) -> np.ndarray:
    gh, gw = grid.shape
    y = np.linspace(0, gh - 1, shape[0])
    x = np.linspace(0, gw - 1, shape[1])
    return sample_bilinear(grid, *np.meshgrid(x, y))


def texture(rng, shape=(256, 256), *, rectangles: int = 60, octaves=(4, 8, 16, 32, 64)) -> np.ndarray:
    """A procedural texture (H, W) in [0, 1]: fractal value noise (smooth shading) under
    ``rectangles`` random flat rectangles of random grey (corners and straight edges for
    point and line detectors). Seeded by ``rng``; no two draws alike."""
    h, w = shape
    t = np.zeros(shape)
    for k, cells in enumerate(octaves):
        t += _upsample(rng.random((cells + 1, cells + 1)), shape) / (1.6**k)
    t = (t - t.min()) / max(t.max() - t.min(), 1e-12)
    t = 0.25 + 0.5 * t
    for _ in range(rectangles):
        rw, rh = rng.integers(w // 40 + 2, w // 6 + 3), rng.integers(h // 40 + 2, h // 6 + 3)
        x0, y0 = rng.integers(0, w - rw), rng.integers(0, h - rh)
        t[y0 : y0 + rh, x0 : x0 + rw] = rng.random()
    return t
