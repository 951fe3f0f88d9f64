"""Metric cameras from a plane: the motion of Faugeras & Lustman's decomposition (sections 4-6).

A plane homography x2 ~ H x1 seen by calibrated cameras (K1, K2) gives A = K2^-1 H K1 =
d R + t n^T (eq. 3); :func:`~explorer.planar.decomposition.decompose_pixel_homography` lists
its eight (R, t/d, n), :func:`~explorer.planar.decomposition.prune` keeps those that make the
plane's points visible (Propositions 4 and 5), and a second plane settles a remaining pair
(section 6, :func:`~explorer.planar.disambiguation.by_second_plane`). The chosen candidate
places camera 2 with X2 = R X1 + t, t in units of the plane's distance to camera 1 (the plane
is n . X1 = -1, n towards camera 1): unlike E, a plane fixes the scale of the reconstruction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure, EstimationSuccess
from explorer.geometry.homogeneous import normalize_matrix, skew
from explorer.planar.decomposition import Candidate, Pruning, decompose_pixel_homography, prune
from explorer.planar.disambiguation import by_second_plane
from explorer.reconstruction.cameras import CameraPair, as_intrinsics, normalized_coordinates


@dataclass
class PlaneMotion(EstimationSuccess):
    """The motion chosen from a plane's homography (truthy).

    Attributes
    ----------
    cameras : CameraPair
        A metric pair, |t| in units of the plane's distance to camera 1.
    candidate : Candidate
        The chosen decomposition.
    pruning : Pruning
        All eight verdicts (Propositions 4 and 5).
    choice : Choice or None
        The section-6 :class:`~explorer.planar.disambiguation.Choice`, or None when the
        pruning left one candidate.
    F : (3, 3) ndarray
        x2^T F x1 = 0 of that motion.
    reason : str
        Why this candidate.
    """

    cameras: CameraPair
    candidate: Candidate
    pruning: Pruning
    choice: object
    F: np.ndarray
    reason: str


def prune_pixel_homography(H, K1, K2, x1, x2) -> Pruning:
    """The pruned decomposition of a pixel homography (Propositions 4 and 5).

    Parameters
    ----------
    H : (3, 3) array_like
        x2 ~ H x1, pixels.
    K1, K2 : (3, 3) array_like
        The intrinsics of camera 1 and camera 2.
    x1, x2 : (N, 2) array_like
        The plane's matches (N >= 1), pixels.

    Returns
    -------
    Pruning
        The eight candidates (R, t, n) with their verdicts; ``ValueError`` for singular
        intrinsics or an H of rank <= 1.
    """
    x1, x2 = v.as_matches(x1, x2, min_count=1, max_abs=v.MAX_COORDINATE)
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    dec = decompose_pixel_homography(H, K1, K2)
    if not dec:
        raise ValueError(f"H is not the homography of a plane: {dec.reason}")
    return prune(dec, normalized_coordinates(K1, x1), normalized_coordinates(K2, x2))


def cameras_from_plane(H, K1, K2, x1, x2, *, second=None) -> PlaneMotion | EstimationFailure:
    """Metric cameras from the homography of a plane (Faugeras & Lustman, sections 4-6).

    Parameters
    ----------
    H : (3, 3) array_like
        Pixel homography of the plane, x2 ~ H x1.
    K1, K2 : (3, 3) array_like
        Intrinsics of cameras 1 and 2, upper triangular, in pixels.
    x1, x2 : (N, 2) array_like
        The plane's matches in pixels, N >= 1 (for the visibility tests).
    second : tuple, optional
        ``(H2, x1b, x2b)`` of a second plane, used when the pruning leaves two candidates
        (section 6).

    Returns
    -------
    PlaneMotion or EstimationFailure
        The chosen motion: a metric :class:`CameraPair` with X2 = R X1 + t, t in units of the
        plane's distance to camera 1, and F (3, 3) of that motion. The failure says why no
        single motion follows (a pure rotation, two candidates and no second plane, an
        ambiguous second plane).

    Raises
    ------
    ValueError
        For singular intrinsics, an H of rank <= 1 or malformed matches.
    """
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    pr = prune_pixel_homography(v.as_matrix3(H, "H"), K1, K2, x1, x2)
    choice = None
    if not pr.remaining:
        return EstimationFailure("plane", f"no candidate survives the visibility tests: {pr.reason}")
    if pr.ambiguous:
        if second is None:
            return EstimationFailure(
                "plane", f"{len(pr.remaining)} candidates remain ({pr.reason}); give a second plane (section 6)"
            )
        H2, x1b, x2b = second
        choice = by_second_plane(pr, prune_pixel_homography(v.as_matrix3(H2, "second H"), K1, K2, x1b, x2b))
        if not choice or choice.ambiguous or not choice.consistent:
            return EstimationFailure("plane", f"the second plane does not settle it: {choice.reason}")
    c = choice.candidate if choice is not None else pr.remaining[0]
    if c.n is None or np.linalg.norm(c.t) < 1e-12:
        return EstimationFailure("plane", "a pure rotation: the plane gives no translation, so no structure")
    R, t = c.R, c.t
    P1 = K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K2 @ np.hstack([R, t[:, None]])
    F = normalize_matrix(np.linalg.inv(K2).T @ skew(t) @ R @ np.linalg.inv(K1))
    reason = f"candidate {c.label()}: " + (choice.reason if choice is not None else pr.reason)
    return PlaneMotion(CameraPair(P1, P2, "metric", K1, K2, R, t), c, pr, choice, F, reason)
