"""Point and line matches as the planar engine uses them, and their linear equations in A.

Conventions (docs/conventions.md): x2 ~ A x1; lines (a, b, c) with a x + b y + c = 0 map as
n1 ~ A^T n2 (Faugeras & Lustman eq. 6). A line match comes either as two homogeneous lines
(N, 3) or as two segments (N, 4) (x_a, y_a, x_b, y_b) whose endpoints need not correspond:
then each endpoint q of the image-1 segment must map onto the image-2 line l2 through the
other segment, l2^T A q = 0 -- one linear equation per endpoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import hartley_transform
from explorer.geometry.homography_dlt import homography_rows


@dataclass
class Primitives:
    """Validated matches: points x1, x2 (N, 2); lines l1, l2 (M, 3) unit-normal homogeneous;
    for segment matches also s1, s2 (M, 4) (the endpoints of s1 give the equations), else None."""

    x1: np.ndarray
    x2: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    s1: np.ndarray | None
    s2: np.ndarray | None = None

    @property
    def n_points(self) -> int:
        """The number of point matches."""
        return len(self.x1)

    @property
    def n_lines(self) -> int:
        """The number of line (or segment) matches."""
        return len(self.l1)

    def __len__(self) -> int:
        return self.n_points + self.n_lines


def _unit_lines(lines):
    n = np.hypot(lines[:, 0], lines[:, 1])
    return lines / np.where(n > 0, n, 1.0)[:, None]


def as_lines(a, name: str, *, columns=(3, 4)) -> np.ndarray:
    """``a`` as :func:`explorer._validate.as_lines` checks it for the estimators (finite
    (M, 3) homogeneous lines or (M, 4) segments, endpoints within
    :data:`~explorer._validate.MAX_COORDINATE` px), with ``columns`` the widths allowed and
    every line (a, b, c) passing within that distance of the origin (|c| / hypot(a, b): never
    the line at infinity a = b = 0). ``ValueError`` naming ``name`` otherwise."""
    arr = v.as_lines(a, name, max_abs=v.MAX_COORDINATE)
    if arr.shape[1] not in columns:
        raise ValueError(f"{name} must be (M, {columns[0]}), got shape {arr.shape}")
    if arr.shape[1] == 3 and np.any(
        ~(np.abs(arr[:, 2]) / v.MAX_COORDINATE <= np.hypot(arr[:, 0], arr[:, 1])) | ~np.any(arr[:, :2], 1)
    ):
        raise ValueError(f"{name} contains a line at infinity or beyond {v.MAX_COORDINATE:.0e} px from the origin")
    return arr


def segment_lines(s: np.ndarray) -> np.ndarray:
    """Unit-normal lines (M, 3) through segments (M, 4)."""
    p = np.c_[s[:, :2], np.ones(len(s))]
    q = np.c_[s[:, 2:], np.ones(len(s))]
    return _unit_lines(np.cross(p, q))


def as_primitives(x1=None, x2=None, lines1=None, lines2=None) -> Primitives:
    """Validate matches; a caller's mistake raises ValueError naming the parameter."""
    if (x1 is None) != (x2 is None):
        raise ValueError("x1 and x2 must be given together")
    if (lines1 is None) != (lines2 is None):
        raise ValueError("lines1 and lines2 must be given together")
    p1, p2 = v.as_matches(x1, x2, max_abs=v.MAX_COORDINATE) if x1 is not None else (np.zeros((0, 2)), np.zeros((0, 2)))
    if lines1 is None:
        return Primitives(p1, p2, np.zeros((0, 3)), np.zeros((0, 3)), None, None)
    a, b = as_lines(lines1, "lines1"), as_lines(lines2, "lines2")
    if len(a) != len(b):
        raise ValueError(f"lines1 and lines2 must have the same length, got {len(a)} and {len(b)}")
    if a.shape[1] != b.shape[1]:
        raise ValueError("lines1 and lines2 must both be lines (M, 3) or both segments (M, 4)")
    if a.shape[1] == 4:
        return Primitives(p1, p2, segment_lines(a), segment_lines(b), a, b)
    return Primitives(p1, p2, _unit_lines(a), _unit_lines(b), None, None)


def normalizing_transforms(prim: Primitives):
    """Hartley transforms (T1, T2) from the points and segment endpoints of each image
    (the identity for an image with fewer than two of them: homogeneous lines alone)."""
    out = []
    for pts, seg in ((prim.x1, prim.s1), (prim.x2, prim.s2)):
        p = pts if seg is None else np.concatenate([pts, seg[:, :2], seg[:, 2:]])
        out.append(hartley_transform(p) if len(p) >= 2 else np.eye(3))
    return out


def transform(prim: Primitives, T1, T2) -> Primitives:
    """The primitives in the frames x' = T x (lines l' = T^-T l)."""

    def pt(T, x):
        return x @ T[:2, :2].T + T[:2, 2]

    def seg(T, s):
        return None if s is None else np.c_[pt(T, s[:, :2]), pt(T, s[:, 2:])]

    l1 = _unit_lines(prim.l1 @ np.linalg.inv(T1))
    l2 = _unit_lines(prim.l2 @ np.linalg.inv(T2))
    return Primitives(pt(T1, prim.x1), pt(T2, prim.x2), l1, l2, seg(T1, prim.s1), seg(T2, prim.s2))


def line_rows(prim: Primitives) -> np.ndarray:
    """Rows (2M, 9) of the linear equations in h = A.ravel() given by the line matches:
    segments: l2^T A q = 0 at both endpoints q of s1; homogeneous lines: the first two
    components of l1 x (A^T l2) = 0 (two independent equations of n1 ~ A^T n2)."""
    m = prim.n_lines
    if m == 0:
        return np.zeros((0, 9))
    if prim.s1 is not None:
        rows = []
        for q in (prim.s1[:, :2], prim.s1[:, 2:]):
            qh = np.c_[q, np.ones(m)]
            rows.append((prim.l2[:, :, None] * qh[:, None, :]).reshape(m, 9))  # l2_i q_j
        return np.stack(rows, axis=1).reshape(2 * m, 9)
    # (A^T l2)_k = sum_i A_ik l2_i; (l1 x v)_r = eps_rjk l1_j v_k
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    # row r, entry (i, k): sum_j eps_rjk l1_j l2_i
    rows = np.einsum("rjk,mj,mi->mrik", eps, prim.l1, prim.l2).reshape(m, 3, 9)
    # keep the two rows of largest norm per match (the third is dependent)
    order = np.argsort(-np.linalg.norm(rows, axis=2), axis=1)[:, :2]
    return np.take_along_axis(rows, order[:, :, None], axis=1).reshape(2 * m, 9)


def design(prim: Primitives) -> np.ndarray:
    """All rows (2N + 2M, 9) of the linear system in h = A.ravel()."""
    pts = homography_rows(prim.x1, prim.x2) if prim.n_points else np.zeros((0, 9))
    return np.concatenate([pts, line_rows(prim)])


def residuals(H: np.ndarray, prim: Primitives) -> tuple[np.ndarray, np.ndarray]:
    """Pixel residuals: points |x2 - H x1| (N,); lines (M,): segments, the larger distance
    of the two carried endpoints of s1 to the line l2 in image 2; homogeneous lines, the
    larger distance of two points of l1 (its foot from the origin and 100 px along it) to
    the carried line H^T l2, in image 1."""
    p = np.c_[prim.x1, np.ones(prim.n_points)] @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        rp = np.linalg.norm(p[:, :2] / p[:, 2:3] - prim.x2, axis=1)
    if prim.s1 is not None:
        ends = []
        for q in (prim.s1[:, :2], prim.s1[:, 2:]):
            c = np.c_[q, np.ones(prim.n_lines)] @ H.T
            with np.errstate(divide="ignore", invalid="ignore"):
                c = c[:, :2] / c[:, 2:3]
            ends.append(np.abs(np.einsum("ij,ij->i", np.c_[c, np.ones(len(c))], prim.l2)))
        rl = np.maximum(*ends) if prim.n_lines else np.zeros(0)
    else:
        back = _unit_lines(prim.l2 @ H)  # H^T l2 as rows
        foot = -prim.l1[:, :2] * prim.l1[:, 2:3]
        along = np.c_[-prim.l1[:, 1], prim.l1[:, 0]]
        rl = np.zeros(prim.n_lines)
        for q in (foot, foot + 100.0 * along):
            rl = np.maximum(rl, np.abs(np.einsum("ij,ij->i", np.c_[q, np.ones(len(q))], back)))
    out = (rp, rl)
    return tuple(np.where(np.isfinite(r), r, np.inf) for r in out)
