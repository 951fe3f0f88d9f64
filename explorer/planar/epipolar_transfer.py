"""Once a plane gives the motion, the epipolar geometry helps matching (section 9): one
matched line yields two point matches, through the epipolar lines of two of its points."""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import skew


def fundamental_from_plane_motion(R, t_over_d, K1, K2) -> np.ndarray:
    """F (x2^T F x1 = 0) from the motion of a plane's decomposition: F ~ K2^-T [t]x R K1^-1
    (the scale of t does not matter)."""
    F = np.linalg.inv(K2).T @ skew(np.asarray(t_over_d, float)) @ R @ np.linalg.inv(K1)
    return F / np.linalg.norm(F)


def points_from_line_match(F, segment1, line2):
    """Two point matches from one line match: the endpoints p of the image-1 segment
    (x_a, y_a, x_b, y_b) and, in image 2, the intersections of the matched line
    ``line2`` (a, b, c) with their epipolar lines F p. Returns (x1 (2, 2), x2 (2, 2)), or
    None where an epipolar line is parallel to the line (the point is then undetermined).
    Two points suffice: a third on the line would not be projectively independent."""
    F = v.as_matrix3(F, "F")
    s = np.asarray(segment1, float).reshape(4)
    l2 = np.asarray(line2, float).reshape(3)
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(l2))):
        raise ValueError("segment1 and line2 must be finite")
    x1 = s.reshape(2, 2)
    ep = np.c_[x1, np.ones(2)] @ F.T  # epipolar lines in image 2
    q = np.cross(ep, l2)
    if np.any(np.abs(q[:, 2]) < 1e-12 * np.linalg.norm(q, axis=1)):
        return None
    return x1, q[:, :2] / q[:, 2:]
