"""Rotations (3, 3) and their axis-angle vectors (3,), through scipy's ``Rotation``: the
one place the core turns one into the other (issue 14: no hand-written Rodrigues)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation(axis, angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` radians about ``axis`` (3,) (any non-zero length;
    right-handed: a positive angle turns x towards y about +z)."""
    a = np.asarray(axis, float)
    norm = float(np.linalg.norm(a))
    if a.shape != (3,) or not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f"axis must be a finite non-zero 3-vector, got {axis!r}")
    return Rotation.from_rotvec(a * (float(angle) / norm)).as_matrix()


def rotation_vector(R) -> np.ndarray:
    """The axis-angle vector (3,) of a rotation ``R`` (3, 3): its direction the axis, its
    length the angle in radians, in [0, pi] (scipy's log map)."""
    return Rotation.from_matrix(np.asarray(R, float)).as_rotvec()
