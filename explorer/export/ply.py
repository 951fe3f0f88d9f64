"""``.ply``: binary little-endian, x, y, z float32 and red, green, blue uint8, valid points only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from explorer.export._scene import scene
from explorer.io import atomic_write_bytes


def ply_bytes(points: np.ndarray, colors: np.ndarray) -> bytes:
    """A binary little-endian PLY of (N, 3) points with (N, 3) uint8 colours."""
    n = len(points)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by explorer\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colors[:, 0], colors[:, 1], colors[:, 2]
    return header.encode("ascii") + rec.tobytes()


def write(recon, path) -> Path:
    """Write the valid points of ``recon`` (camera 1's frame) with their colours to ``path``."""
    s = scene(recon)
    return atomic_write_bytes(path, ply_bytes(s.points, s.colors))
