"""Removing the two-fold ambiguity left by the visibility tests: Faugeras & Lustman, section 6.

After Proposition 4 two candidates (R, t/d, n) usually remain for one plane seen in two
views. Section 6 proposes three ways to choose:

- :func:`by_second_plane`: a second plane seen in the same two views; the compatible pair
  has a common motion;
- :func:`by_third_view`: the same plane seen from a third view; the pairs (1, 2) and (1, 3)
  have a common plane, i.e. the same normal n in camera 1's frame;
- :func:`by_known_angle`: two lines of the plane whose angle in space is known.

Every function returns a :class:`Choice` that says which candidate(s) it chose, the score
of every alternative and why, so that an application can show it. Candidates come from
:mod:`explorer.planar.decomposition`: their normals point towards camera 1 (d = -1), so
normals and translation directions of different candidates compare without sign flips.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from explorer._validate import positive
from explorer.failure import EstimationFailure
from explorer.planar.decomposition import Candidate, Decomposition, Pruning, rotation_angle_deg


@dataclass(frozen=True, eq=False)
class Score:
    """The score of one alternative: ``indices`` (the candidates' ``index``, one per input),
    ``total`` (degrees, smaller is better) and ``details`` (the terms, in degrees)."""

    indices: tuple
    total: float
    details: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Choice:
    """What a section-6 criterion chose.

    Attributes: ``method``; ``chosen`` (tuple of :class:`Candidate`, one per input set);
    ``scores`` (every alternative, best first); ``margin`` (second-best minus best total,
    degrees; inf with a single alternative); ``ambiguous`` (margin below the caller's
    ``min_margin_deg``: the criterion cannot tell); ``reason`` (a sentence for the user);
    ``consistent`` (False when even the best alternative disagrees by more than the caller's
    ``max_disagreement_deg``: the inputs do not look like one rigid motion / one plane, and
    the choice should not be trusted).
    """

    method: str
    chosen: tuple
    scores: list
    margin: float
    ambiguous: bool
    reason: str
    consistent: bool = True

    @property
    def candidate(self) -> Candidate:
        """The first chosen candidate (the one of the first input)."""
        return self.chosen[0]


def by_second_plane(pruned1, pruned2, *, translation_weight: float = 1.0, min_margin_deg: float = 0.5):
    """Choose the pair of candidates of two planes seen in the same two views that share
    one motion (section 6, "look at a second plane").

    Parameters
    ----------
    pruned1, pruned2 : Pruning, Decomposition or list of Candidate
        The candidates of plane 1 and plane 2 (a :class:`Pruning`, whose ``remaining``
        are used, a :class:`Decomposition`, or a list of :class:`Candidate`).
    translation_weight : float
        Weight of the translation term in the score.
    min_margin_deg : float
        Below this margin between the two best pairs the choice is flagged ``ambiguous``.

    Notes
    -----
    The score of a pair is rot + w * trans (degrees): rot is the angle of R1^T R2; trans
    the angle between t1/d1 and t2/d2, which differ only by the ratio of the planes'
    distances (both normals point towards camera 1, so the directions agree for the true
    pair). A pure-rotation candidate (t = 0) has no direction: its term is 0.
    """
    w = positive(translation_weight, "translation_weight", allow_zero=True)
    positive(min_margin_deg, "min_margin_deg", allow_zero=True)
    c1, c2 = _candidates(pruned1, "pruned1"), _candidates(pruned2, "pruned2")
    if not c1 or not c2:
        return EstimationFailure("by_second_plane", "no candidate left for one of the planes")
    scores = []
    for a in c1:
        for b in c2:
            rot = rotation_angle_deg(a.R.T @ b.R)
            trans = _direction_angle_deg(a.t_over_d, b.t_over_d)
            scores.append(Score((a.index, b.index), rot + w * trans, {"rotation_deg": rot, "translation_deg": trans}))
    return _choose(
        "second plane", scores, (c1, c2), min_margin_deg, "the two planes' candidates share the motion (R, t direction)"
    )


def by_third_view(pruned12, pruned13, *, min_margin_deg: float = 0.5):
    """Choose the pair of candidates of one plane seen from views (1, 2) and (1, 3) that
    share the plane (section 6, "use a third image").

    Parameters
    ----------
    pruned12, pruned13 : Pruning, Decomposition or list of Candidate
        The candidates of the homographies 1 -> 2 and 1 -> 3.
    min_margin_deg : float
        Below this margin the choice is flagged ``ambiguous``.

    Notes
    -----
    The normals n are in camera 1's frame in both pairs (t/d are in the frames of cameras 2
    and 3 and are not compared); the score is the angle between the two normals (degrees).
    """
    positive(min_margin_deg, "min_margin_deg", allow_zero=True)
    c12 = [c for c in _candidates(pruned12, "pruned12") if c.n is not None]
    c13 = [c for c in _candidates(pruned13, "pruned13") if c.n is not None]
    if not c12 or not c13:
        return EstimationFailure("by_third_view", "no candidate with a defined normal in one of the two pairs")
    scores = []
    for a in c12:
        for b in c13:
            ang = _direction_angle_deg(a.n, b.n)
            scores.append(Score((a.index, b.index), ang, {"normal_deg": ang}))
    return _choose(
        "third view", scores, (c12, c13), min_margin_deg, "views (1, 2) and (1, 3) agree on the plane's normal"
    )


def line_direction(R, line1, line2) -> np.ndarray | None:
    """Unit direction (3,), in camera 1's frame, of the 3D line seen as ``line1`` in image 1
    and ``line2`` in image 2 (normalized camera coordinates, (3,) each), for the rotation R
    of X2 = R X1 + t; None when the two back-projected planes are parallel.

    Derivation (section 6): the line l1 back-projects to the plane l1^T X1 = 0 through
    camera 1's centre; l2 to l2^T X2 = 0, i.e. (R^T l2)^T X1 + l2^T t = 0 in camera 1's
    frame. The 3D line lies in both planes, so its direction is l1 x R^T l2 (t plays no
    part), the paper's n1 ^ R^t n1'.
    """
    u = np.cross(line1, np.asarray(R).T @ line2)
    norm = np.linalg.norm(u)
    if norm <= 1e-12 * np.linalg.norm(line1) * np.linalg.norm(line2):
        return None
    return u / norm


def line_angle_deg(u, v) -> float:
    """Angle (degrees, in [0, 90]) between two undirected 3D lines of directions u, v."""
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v)), abs(float(np.dot(u, v))))))


def by_known_angle(candidates, lines1, lines2, angle_rad: float, *, min_margin_deg: float = 0.5):
    """Choose the candidate whose rotation reconstructs two lines of the plane at a known
    angle (section 6, "known geometric relationships between tokens in the plane").

    Parameters
    ----------
    candidates : Pruning, Decomposition or list of Candidate
        The candidates of the plane (:class:`Pruning`, :class:`Decomposition`,
        :class:`Candidate`).
    lines1 : (2, 3) array_like
        Two lines n1, n2 of image 1 (a x + b y + c = 0, normalized camera coordinates: a
        pixel line l becomes K^T l).
    lines2 : (2, 3) array_like
        The corresponding lines n1', n2' of image 2.
    angle_rad : float
        The known angle between the two lines in space (radians; lines are undirected, so
        it is folded into [0, pi/2]).
    min_margin_deg : float
        Below this margin the choice is flagged ``ambiguous``.

    Notes
    -----
    For each rotation R the lines' directions are n_k x R^T n_k' (:func:`line_direction`);
    the score is |reconstructed angle - known angle| in degrees.
    """
    positive(min_margin_deg, "min_margin_deg", allow_zero=True)
    cands = _candidates(candidates, "candidates")
    L1, L2 = _lines(lines1, "lines1"), _lines(lines2, "lines2")
    if isinstance(angle_rad, bool) or not isinstance(angle_rad, numbers.Real) or not np.isfinite(angle_rad):
        raise ValueError(f"angle_rad must be a finite number, got {angle_rad!r}")
    known = np.degrees(abs(float(angle_rad)) % np.pi)
    known = min(known, 180.0 - known)
    if not cands:
        return EstimationFailure("by_known_angle", "no candidate to choose from")
    scores = []
    for c in cands:
        u, v = line_direction(c.R, L1[0], L2[0]), line_direction(c.R, L1[1], L2[1])
        if u is None or v is None:
            continue
        ang = line_angle_deg(u, v)
        scores.append(Score((c.index,), abs(ang - known), {"angle_deg": ang, "known_deg": known}))
    if not scores:
        return EstimationFailure("by_known_angle", "a line's back-projected planes are parallel for every candidate")
    return _choose("known angle", scores, (cands,), min_margin_deg, f"the lines are reconstructed at {known:.3g} deg")


MAX_DISAGREEMENT_DEG = 10.0  # the best alternative of a trustworthy choice agrees better than this


def _choose(method, scores, sets, min_margin_deg, what, max_disagreement_deg=MAX_DISAGREEMENT_DEG):
    scores = sorted(scores, key=lambda s: s.total)
    best = scores[0]
    margin = scores[1].total - best.total if len(scores) > 1 else float("inf")
    by_index = [{c.index: c for c in cs} for cs in sets]
    chosen = tuple(m[i] for m, i in zip(by_index, best.indices, strict=True))
    names = " and ".join(c.label() for c in chosen)
    ambiguous = margin < min_margin_deg
    reason = f"{method}: {names} chosen, {what} within {best.total:.3g} deg"
    if len(scores) > 1:
        reason += f"; next best {scores[1].total:.3g} deg" + (" (too close to tell: ambiguous)" if ambiguous else "")
    consistent = best.total <= max_disagreement_deg
    if not consistent:
        reason += (
            f"; but even the best disagrees by more than {max_disagreement_deg:g} deg: the inputs do not look like"
            " one rigid motion (a wrong plane?), so the choice is not to be trusted"
        )
    return Choice(method, chosen, scores, margin, ambiguous, reason, consistent)


def _direction_angle_deg(a, b) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 0.0
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))))


def _candidates(obj, name: str) -> list:
    if isinstance(obj, Pruning):
        return list(obj.remaining)
    if isinstance(obj, Decomposition):
        return list(obj.candidates)
    if isinstance(obj, Candidate):
        return [obj]
    if isinstance(obj, (list, tuple)) and all(isinstance(c, Candidate) for c in obj):
        return list(obj)
    raise ValueError(f"{name} must be a Pruning, a Decomposition or a list of Candidate, got {type(obj).__name__}")


def _lines(L, name: str) -> np.ndarray:
    try:
        arr = np.asarray(L, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (2, 3) array of numbers") from None
    if arr.shape != (2, 3):
        raise ValueError(f"{name} must have shape (2, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(np.linalg.norm(arr, axis=1) == 0):
        raise ValueError(f"{name} must hold finite nonzero lines")
    return arr
