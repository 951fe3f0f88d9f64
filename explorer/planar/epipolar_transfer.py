"""Once a plane gives the motion, the epipolar geometry helps matching (section 9): one
matched line yields two point matches, through the epipolar lines of two of its points."""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import skew
from explorer.reconstruction.cameras import as_intrinsics


def fundamental_from_plane_motion(R, t_over_d, K1, K2) -> np.ndarray:
    """Unit-norm F (3, 3, x2^T F x1 = 0) from the motion of a plane's decomposition: the
    rotation ``R`` (3, 3) and ``t_over_d`` (3,) from camera 1 to camera 2, K1, K2 (3, 3):
    F ~ K2^-T [t]x R K1^-1 (the scale of t does not matter). ``ValueError`` for t = 0 (a pure
    rotation has no epipolar geometry), [t]x R = 0 or singular intrinsics."""
    R = v.as_matrix3(R, "R")
    t = v.as_matrix(t_over_d, "t_over_d", (3,))
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    if not np.any(t):
        raise ValueError("t_over_d is zero: a pure rotation has no epipolar geometry")
    F = _unit_scale(np.linalg.inv(K2).T @ skew(_unit_scale(t)) @ _unit_scale(R) @ np.linalg.inv(K1))
    if not np.any(F):
        raise ValueError("R and t_over_d give [t]x R = 0: no epipolar geometry")
    return F / np.linalg.norm(F)


def _unit_scale(a: np.ndarray) -> np.ndarray:
    """``a`` divided by its largest |entry| (a homogeneous quantity: its scale is free)."""
    return a / (np.abs(a).max() or 1.0)


def points_from_line_match(F, segment1, line2):
    """Two point matches from one line match: the endpoints p of the image-1 segment
    ``segment1`` (4,) (x_a, y_a, x_b, y_b) pixels and, in image 2, the intersections of the
    matched line ``line2`` (3,) (a, b, c) with their epipolar lines F p (F (3, 3),
    x2^T F x1 = 0). Returns (x1 (2, 2), x2 (2, 2)), or None where an epipolar line is
    parallel to the line or either is zero (F p = 0 at an epipole, F = 0, line2 = 0: the
    point is then undetermined). Two points suffice: a third on the line would not be
    projectively independent."""
    F = _unit_scale(v.as_matrix3(F, "F"))
    s = v.as_matrix(segment1, "segment1", (4,))
    x1 = v.as_points(s.reshape(2, 2), "segment1", max_abs=v.MAX_COORDINATE)
    l2 = _unit_scale(v.as_matrix(line2, "line2", (3,)))
    ep = np.c_[x1, np.ones(2)] @ F.T  # epipolar lines in image 2
    q = np.cross(ep, l2)
    if not np.all(np.abs(q[:, 2]) > 1e-12 * np.linalg.norm(q, axis=1)):
        return None
    return x1, q[:, :2] / q[:, 2:]
