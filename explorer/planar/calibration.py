"""Extrinsic calibration from a planar grid: Faugeras & Lustman (1988), section 11.

Cameras with known intrinsics look at a planar grid of known size. The homography between
two views (estimated from the matched grid corners) is decomposed (section 4), pruned by
visibility (Propositions 4 and 5), the two-fold ambiguity is removed by a third camera or
by the grid's right angles (section 6), and the scale is recovered from the known size of
the grid's squares. Frames: X2 = R X1 + t, camera 1 is the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer._validate import MAX_COORDINATE, as_matches, as_points, positive
from explorer.failure import EstimationFailure
from explorer.geometry.homogeneous import normalize_matrix, to_homogeneous
from explorer.geometry.homography_dlt import normalized_dlt
from explorer.planar.decomposition import decompose_homography, prune
from explorer.planar.disambiguation import Choice, Score, by_third_view, line_angle_deg, line_direction
from explorer.reconstruction.cameras import as_intrinsics, normalized_coordinates

METHOD = "calibrate_from_grid"


@dataclass(frozen=True, eq=False)
class GridCalibration:
    """The motion of camera 2 (and 3) relative to camera 1 from a grid (section 11).

    Attributes
    ----------
    R : (3, 3) rotation, X2 = R X1 + t.
    t : (3,) translation in camera 2's frame, in the grid's units.
    n : (3,) unit normal of the grid plane in camera 1's frame, pointing towards camera 1.
    d : the plane's offset, n^T X1 = d (negative: minus the distance from camera 1 to the
        grid plane, grid units).
    H : (3, 3) the pixel homography x2 ~ H x1 (normalized DLT, unit norm).
    pruning : the :class:`~explorer.planar.decomposition.Pruning` of the (1, 2) candidates:
        every candidate with its verdict.
    choice : the :class:`~explorer.planar.disambiguation.Choice` that removed the
        ambiguity, or None when pruning left one candidate.
    method : "unique after pruning" (Proposition 4 left one), "third view", "right angles",
        or "visibility" (the criterion could not tell and Proposition 5 left one).
    residuals : (M,) transfer errors |x2 - H x1| in pixels of image 2.
    grid_rms : RMS distance (grid units) between the reconstructed corners and the grid
        after the best rigid motion in the plane.
    points : (M, 3) the corners reconstructed in camera 1's frame, grid units.
    R3, t3 : camera 3's motion (X3 = R3 X1 + t3, grid units) when a third view is given.
    pruning3 : the Pruning of the (1, 3) candidates, or None.
    reason : a sentence saying how the solution was chosen.
    """

    R: np.ndarray
    t: np.ndarray
    n: np.ndarray
    d: float
    H: np.ndarray
    pruning: object
    choice: Choice | None
    method: str
    residuals: np.ndarray
    grid_rms: float
    points: np.ndarray
    R3: np.ndarray | None
    t3: np.ndarray | None
    pruning3: object
    reason: str

    @property
    def success(self) -> bool:
        """Always True: a calibration that failed is an :class:`explorer.failure.EstimationFailure`."""
        return True


def _checked(corners1, corners2, grid_points, K1, K2, corners3, K3) -> tuple:
    """The inputs of :func:`calibrate_from_grid` as arrays (x1, x2, grid, K1, K2, corners3,
    K3); ValueError naming the first bad one."""
    x1, x2 = as_matches(corners1, corners2, min_count=4, max_abs=MAX_COORDINATE)
    g = as_points(grid_points, "grid_points", max_abs=MAX_COORDINATE)
    if g.shape[0] != x1.shape[0]:
        raise ValueError(f"grid_points must have one row per corner ({x1.shape[0]}), got {g.shape[0]}")
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    if (corners3 is None) != (K3 is None):
        raise ValueError("corners3 and K3 must be given together")
    if corners3 is not None:
        corners3, K3 = as_points(corners3, "corners3", max_abs=MAX_COORDINATE), as_intrinsics(K3, "K3")
        if corners3.shape[0] != x1.shape[0]:
            raise ValueError(f"corners3 must have one row per corner ({x1.shape[0]}), got {corners3.shape[0]}")
    return x1, x2, g, K1, K2, corners3, K3


def calibrate_from_grid(corners1, corners2, grid_points, K1, K2, *, square=None, corners3=None, K3=None):
    """Relative pose of two (or three) calibrated cameras from a planar grid (section 11).

    Parameters
    ----------
    corners1, corners2 : (M >= 4, 2) pixels of the grid corners in images 1 and 2 (row k
        of each is the same corner).
    grid_points : (M, 2) the corners' coordinates in the grid plane, grid units (e.g.
        (i * square, j * square)); the lines of constant first or second coordinate are the
        grid lines used by the right-angle criterion.
    K1, K2 : (3, 3) intrinsics of cameras 1 and 2, upper triangular and invertible (else
        ValueError naming them).
    square : the distance between neighbouring corners (grid units); by default the
        smallest distance between two grid points.
    corners3, K3 : (M, 2) pixels in a third image and its intrinsics: the ambiguity is then
        removed by the third view (section 6); otherwise by the grid's right angles.

    Returns
    -------
    :class:`GridCalibration`, or a falsy EstimationFailure saying why the data do not
    determine the motion (collinear corners, a pure rotation, no visible solution, ...).
    """
    x1, x2, g, K1, K2, corners3, K3 = _checked(corners1, corners2, grid_points, K1, K2, corners3, K3)
    square = _square(g, square)
    if isinstance(square, EstimationFailure):
        return square
    m1, m2 = normalized_coordinates(K1, x1), normalized_coordinates(K2, x2)
    H = normalized_dlt(x1, x2)
    if H is None:
        return EstimationFailure(METHOD, "the corners do not determine a homography (collinear or coincident)")
    dec = decompose_homography(np.linalg.inv(K2) @ H @ K1)
    if not dec:
        return EstimationFailure(METHOD, f"views 1 and 2: {dec.reason}")
    if dec.case == "triple":
        return EstimationFailure(METHOD, "views 1 and 2 differ by a pure rotation: no baseline, translation or scale")
    pr = prune(dec, m1, m2)
    two = pr.after_proposition4  # the paper's "two solutions for each pair of cameras"
    if not two:
        return EstimationFailure(METHOD, f"views 1 and 2: {pr.reason}")
    R3 = t3 = pr3 = c13 = None
    if corners3 is not None:
        third = _third_view(two, x1, corners3, K1, K3)
        if isinstance(third, EstimationFailure):
            return third
        choice, pr3 = third
        method = "third view"
    elif len(two) > 1:
        choice = _right_angles(two, m1, m2, g)
        if isinstance(choice, EstimationFailure):
            return choice
        method = "right angles"
    else:
        choice, method = None, "unique after pruning"
    best, method, reason = _settle(choice, pr, method)
    if isinstance(best, EstimationFailure):
        return best
    if corners3 is not None:
        c13 = _partner(choice, best, pr3.after_proposition4)
    r1 = to_homogeneous(m1)
    depth = r1 @ best.n
    if not np.all(depth < 0):  # n^T X = -1 meets every ray in front of camera 1 iff n . m1 < 0
        return EstimationFailure(METHOD, f"{reason}; but some corners are not in front of camera 1 on that plane")
    X = r1 * (-1.0 / depth)[:, None]  # rays meet the plane n^T X = -1
    k = square / _neighbour_distance(X, g, square)
    if corners3 is not None:
        R3, t3 = c13.R, -k * c13.t_over_d
    Hx = to_homogeneous(x1) @ H.T
    residuals = np.linalg.norm(Hx[:, :2] / Hx[:, 2:3] - x2, axis=1)
    return GridCalibration(
        best.R, -k * best.t_over_d, best.n, -k, normalize_matrix(H), pr, choice, method,
        residuals, _grid_rms(k * X, g), k * X, R3, t3, pr3, reason,
    )  # fmt: skip


def _square(g, square):
    if square is not None:
        return float(positive(square, "square"))
    dist = np.linalg.norm(g[:, None] - g[None], axis=2)
    dist = dist[dist > 1e-9 * max(dist.max(), 1e-300)]
    if dist.size == 0:
        return EstimationFailure(METHOD, "the grid points coincide: no scale")
    return float(dist.min())


def _neighbour_distance(X, g, square):
    """Mean 3D distance between the corners whose grid points are ``square`` apart."""
    dist = np.linalg.norm(g[:, None] - g[None], axis=2)
    i, j = np.nonzero(np.triu(np.abs(dist - square) <= 1e-6 * square, 1))
    if i.size == 0:  # no neighbours at that spacing: use every pair, in proportion
        i, j = np.nonzero(np.triu(dist > 0, 1))
        return float(np.mean(np.linalg.norm(X[i] - X[j], axis=1) / dist[i, j]) * square)
    return float(np.mean(np.linalg.norm(X[i] - X[j], axis=1)))


def _settle(choice, pr, method):
    """(candidate, method, sentence): the section-6 criterion decides among the candidates
    left by Proposition 4; when it cannot tell, Proposition 5's survivor (if unique) does.
    The sentence says whether Proposition 5 agrees."""
    if choice is None:  # Proposition 4 left one (a double singular value)
        (only,) = pr.after_proposition4
        return only, method, f"{method}: Proposition 4 leaves {only.label()} ({pr.reason})"
    best = choice.chosen[0]
    if choice.ambiguous:
        if len(pr.remaining) == 1:
            return pr.remaining[0], "visibility", f"{choice.reason}; decided by Proposition 5 ({pr.reason})"
        fail = EstimationFailure(METHOD, f"{choice.reason}, and Proposition 5 leaves {len(pr.remaining)}")
        return fail, method, ""
    verdict = next(v for v in pr.verdicts if v.candidate is best)
    agree = "Proposition 5 agrees" if verdict.kept else f"although {verdict.reason}"
    return best, method, f"{choice.reason}; {agree}"


def _partner(choice, best, cands13):
    """The (1, 3) candidate that best agrees with the chosen (1, 2) candidate ``best``."""
    idx = next(s.indices[1] for s in choice.scores if s.indices[0] == best.index)
    return next(c for c in cands13 if c.index == idx)


def _third_view(two, x1, corners3, K1, K3):
    x1, x3 = as_matches(x1, corners3, min_count=4)
    H13 = normalized_dlt(x1, x3)
    if H13 is None:
        return EstimationFailure(METHOD, "views 1 and 3: the corners do not determine a homography")
    dec3 = decompose_homography(np.linalg.inv(K3) @ H13 @ K1)
    if not dec3 or dec3.case == "triple":
        return EstimationFailure(METHOD, f"views 1 and 3: {dec3.reason}")
    pr3 = prune(dec3, normalized_coordinates(K1, x1), normalized_coordinates(K3, x3))
    if not pr3.after_proposition4:
        return EstimationFailure(METHOD, f"views 1 and 3: {pr3.reason}")
    choice = by_third_view(two, pr3.after_proposition4)
    if not choice:
        return EstimationFailure(METHOD, choice.reason)
    return choice, pr3


def grid_lines(m1, m2, g):
    """Lines of the grid (constant first, then constant second grid coordinate) fitted to
    the corners in both images: two lists of ((3,) line in image 1, (3,) line in image 2),
    normalized camera coordinates; only lines through >= 3 corners."""
    span = np.ptp(g, axis=0).max()
    out = []
    for axis in (0, 1):
        keys = np.round(g[:, axis] / (1e-6 * span)).astype(np.int64) if span > 0 else np.zeros(len(g), np.int64)
        fam = []
        for key in np.unique(keys):
            sel = keys == key
            if sel.sum() >= 3:
                fam.append((_fit_line(m1[sel]), _fit_line(m2[sel])))
        out.append(fam)
    return out


def _fit_line(x):
    c = x.mean(axis=0)
    direction = np.linalg.svd(x - c)[2][0]
    normal = np.array([-direction[1], direction[0]])
    return np.array([normal[0], normal[1], -normal @ c])


def _right_angles(cands, m1, m2, g):
    """Section 6 with the grid's right angles: for each rotation, the mean |angle - 90 deg|
    between the reconstructed directions of every (row, column) pair of grid lines."""
    rows, cols = grid_lines(m1, m2, g)
    if not rows or not cols:
        return EstimationFailure(METHOD, "ambiguous, and the grid has no two crossing lines of >= 3 corners")
    scores = []
    for c in cands:
        du = [line_direction(c.R, a, b) for a, b in rows]
        dv = [line_direction(c.R, a, b) for a, b in cols]
        errs = [abs(line_angle_deg(u, v) - 90.0) for u in du if u is not None for v in dv if v is not None]
        if errs:
            scores.append(Score((c.index,), float(np.mean(errs)), {"mean_error_deg": float(np.mean(errs))}))
    if not scores:
        return EstimationFailure(METHOD, "ambiguous, and no grid line could be reconstructed")
    scores.sort(key=lambda s: s.total)
    best = next(c for c in cands if c.index == scores[0].indices[0])
    margin = scores[1].total - scores[0].total if len(scores) > 1 else float("inf")
    reason = (
        f"right angles: {best.label()} reconstructs the grid lines {scores[0].total:.3g} deg from perpendicular"
        + (f", the other {scores[1].total:.3g} deg" if len(scores) > 1 else "")
    )
    return Choice("right angles", (best,), scores, margin, margin < 0.5, reason)


def _grid_rms(X, g) -> float:
    """RMS residual of the best rigid fit (rotation, possibly improper, and translation)
    of the grid points (z = 0) onto the reconstructed corners X (M, 3)."""
    G = np.c_[g, np.zeros(len(g))]
    Gc, Xc = G - G.mean(axis=0), X - X.mean(axis=0)
    U, _, Vt = np.linalg.svd(Gc.T @ Xc)
    Q = U @ Vt
    return float(np.sqrt(np.mean(np.sum((Gc @ Q - Xc) ** 2, axis=1))))
