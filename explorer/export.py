"""Exports of a reconstruction, chosen by the suffix, written atomically.

``.ply`` (binary little-endian: x, y, z float32, red, green, blue uint8; valid points only)
and ``.json`` (the matrices: K1, K2, R, t, F, E, P1, P2 and the projective-to-metric 4 x 4).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from explorer import _validate as v
from explorer.io import atomic_write_bytes, atomic_write_text

SUFFIXES = (".ply", ".json")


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


def matrices(recon) -> dict:
    """The reconstruction's matrices as JSON-able lists."""
    c = recon.cameras
    out = {
        "kind": c.kind,
        "F": recon.F.tolist(),
        "P1": c.P1.tolist(),
        "P2": c.P2.tolist(),
        "convention": "x2^T F x1 = 0; X2 = R X1 + t; pixels with the origin at the centre of the top-left pixel",
    }
    if c.kind == "metric":
        E = c.K2.T @ recon.F @ c.K1
        out.update(
            K1=c.K1.tolist(), K2=c.K2.tolist(), R=c.R.tolist(), t=c.t.tolist(), E=(E / np.linalg.norm(E)).tolist()
        )
    if recon.to_metric is not None:
        out["projective_to_metric"] = recon.to_metric.tolist()
    out["source"] = recon.source
    return out


def export(recon, path) -> Path:
    """Write ``recon`` to ``path``; the format follows the suffix (``SUFFIXES``)."""
    path = Path(path)
    v.choice(path.suffix.lower(), "path suffix", SUFFIXES)
    if path.suffix.lower() == ".ply":
        return atomic_write_bytes(path, ply_bytes(recon.points[recon.valid], recon.colors[recon.valid]))
    return atomic_write_text(path, json.dumps(matrices(recon), indent=1) + "\n")
