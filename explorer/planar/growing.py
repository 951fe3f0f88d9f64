"""Growing planes by hypothesis, prediction and verification (Faugeras & Lustman, section 9).

Two modes:

* ``grouping``: tentative point (and segment) matches from a feature matcher, outliers
  included, are split into planes. As the paper writes it (``grouping="greedy"``): a
  hypothesis takes four nearby matches (the paper's "n >= 4 primitives supposed
  coplanar"), A is estimated from them, and the Kalman filter of the appendix then
  predicts every other match: a match inside the Mahalanobis gate (eq. 28-29,
  chi-square at ``confidence``) is accepted and refines A (eq. 26, the
  information form of 23-25), nearest first, pass after pass until none is added. A
  hypothesis that stops below ``min_support`` matches is abandoned; of ``hypotheses`` tries
  the best becomes a plane, its matches are removed, and the search goes on for the next
  plane. The default, ``grouping="energy"`` (issue 12), re-estimates each grown hypothesis
  robustly and grows it again, keeps every one as a proposal and chooses the planes by a
  global energy (``growth_pool``, ``growth_energy``, ``growth_regrow``).
* ``matching``: detected but unmatched keypoints of both images. Hypotheses are formed
  from a few seed matches (``seeds``); A predicts where each keypoint of image 1 must be in
  image 2 and the keypoint of image 2 inside the gate (the only one, or clearly the nearest)
  becomes a match and refines A.

Every step is recorded as an :class:`Event` (hypothesis formed, prediction pass, match
accepted or rejected with its Mahalanobis distance, plane accepted or abandoned) so that
the whole run can be replayed step by step (:meth:`PlaneGrowth.replay`).

This module is the front door; the steps live beside it, one concept a file: the Kalman
equations in :mod:`explorer.kalman.batch_equations` and :mod:`explorer.kalman.batch_filter`
(the appendix, batched over matches), the frames (``growth_frames``), the matches as
measurements (``growth_store``), seeding (``growth_seeds``), growing and verifying one
hypothesis (``growth_hypothesis``), grouping mode (``growth_grouping``), matching mode
(``growth_matching``, ``growth_segments``), the planes' motion (``growth_motion``), the
events and their replay (``growth_events``) and the result (``growth_result``).
"""

from __future__ import annotations

import time

import numpy as np

from explorer import _validate as v
from explorer.kalman.batch_filter import chi2_quantile
from explorer.kalman.batch_filter import point_information_update as information_update
from explorer.kalman.batch_filter import point_mahalanobis as mahalanobis
from explorer.planar.growth_energy import LABEL_COST
from explorer.planar.growth_events import Event
from explorer.planar.growth_frames import Frames, prior_in_frames
from explorer.planar.growth_grouping import group
from explorer.planar.growth_hypothesis import GrowthRun
from explorer.planar.growth_matching import match
from explorer.planar.growth_motion import common_motion, decompose
from explorer.planar.growth_noise import noise_model
from explorer.planar.growth_options import GrowthOptions
from explorer.planar.growth_pool import group_energy
from explorer.planar.growth_result import Plane, PlaneGrowth
from explorer.planar.growth_segments import line_point_matches, match_segments
from explorer.planar.growth_store import MatchStore
from explorer.planar.primitives import as_lines, as_primitives
from explorer.progress import Cancelled, Control
from explorer.reconstruction.cameras import as_intrinsics

MODES = ("grouping", "matching")
_Frames = Frames  # the name it had here (tests use it)

__all__ = [
    "MODES",
    "Event",
    "GrowthOptions",
    "Plane",
    "PlaneGrowth",
    "group_planes",
    "grow_planes",
    "information_update",
    "mahalanobis",
    "match_planes",
]


def grow_planes(
    x1=None,
    x2=None,
    *,
    mode: str = "grouping",
    grouping: str = "energy",
    label_cost: float = LABEL_COST,
    epipolar: bool = False,
    lines1=None,
    lines2=None,
    keypoints1=None,
    keypoints2=None,
    segments1=None,
    segments2=None,
    sigma: float | None = None,
    confidence: float = 0.99,
    min_support: int = 20,
    max_planes: int = 8,
    hypotheses: int = 100,
    max_passes: int = 20,
    ambiguity: float = 0.25,
    K1=None,
    K2=None,
    prior=None,
    rng=None,
    record: bool = False,
    progress=None,
    cancel=None,
    options: GrowthOptions | None = None,
) -> PlaneGrowth:
    """Find planes by hypothesis, prediction and verification (section 9).

    Two modes share the options. Grouping mode sorts tentative matches into planes;
    matching mode finds the matches themselves among detected, unmatched keypoints (and
    segments), plane by plane, from a few seed matches.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Pixel points of image 1 and image 2 (docs/conventions.md). Grouping mode: the
        tentative matches (outliers allowed, at least 4). Matching mode: a few seed matches
        from which hypotheses are formed.
    mode : {"grouping", "matching"}
        See above.
    grouping : {"energy", "greedy"}
        How grouping mode chooses the planes among the grown hypotheses: "energy"
        (default; :mod:`explorer.planar.growth_pool`: robust re-growth, every hypothesis a
        proposal, the planes the labelling of least truncated cost + Potts term +
        ``label_cost`` per plane, refit and re-assignment) or "greedy" (section 9 as
        written: of each plane's ``hypotheses`` the largest is extracted, its matches leave
        the pool).
    label_cost : float
        The cost of a plane in "energy", in matches' worth of an outlier's cost (the model
        selection: it replaces ``min_support``, which only "greedy" uses).
    epipolar : bool
        In "energy", once two planes are chosen, further rounds of 3-match proposals under
        their shared epipole, H = H1 + e' v^T (section 9; ``growth_epipolar``). Off by
        default: it measured no better over the 11 development scenes.
    lines1, lines2 : (M, 4) array_like, optional
        Grouping mode: tentative segment matches (pixels) whose endpoints need not
        correspond; their labels are ``line_labels`` (hypotheses are formed from points).
    keypoints1, keypoints2 : (N1, 2), (N2, 2) array_like, optional
        Matching mode: the detected, unmatched pixel points of image 1 and image 2.
    segments1, segments2 : (M1, 4), (M2, 4) array_like, optional
        Matching mode: detected, unmatched segments (pixels), matched plane by plane once
        the planes are found (``info['segment_matches']``: rows (segment of image 1,
        segment of image 2, plane)); with K1, K2 each segment match then gives two point
        matches through the epipolar lines of the common motion (section 9;
        ``info['line_point_matches']``).
    sigma : float, optional
        Pixel noise (standard deviation) of every coordinate. None (default): in the energy
        grouping marginalised over sigma uniform on [0, ``SIGMA_MAX``] = [0, 3 px]
        (MAGSAC++'s loss as the data cost, sigma_max's gate for the growth;
        :mod:`explorer.planar.growth_noise`), elsewhere 1 px; a number forces that sigma
        everywhere.
    confidence : float
        Of the Mahalanobis gate (chi-square, 2 dof), in (0, 1).
    min_support : int
        Matches a hypothesis needs to become a plane ("greedy" and matching mode).
    max_planes : int
        The most planes found.
    hypotheses : int
        Tries per plane (the best is kept; "greedy" and matching mode), or the most a round
        of "energy" grows (each round stops once a plane of ``label_cost`` matches would
        have been seeded with 99 % probability; :mod:`explorer.planar.growth_stopping`).
    max_passes : int
        The most prediction passes of one hypothesis's growth (each pass gates the
        remaining candidates, nearest first; the growth stops at a pass that adds nothing).
    ambiguity : float
        In matching mode, the nearest candidate must be below this fraction of the
        second's distance.
    K1, K2 : (3, 3) array_like, optional
        Intrinsics of image 1 and image 2, upper triangular and invertible (else
        ValueError); when given, each plane carries its decomposition into the eight
        candidates and their pruning, and ``info['motion']`` the motion on which the two
        largest planes agree (section 6, disambiguation by a second plane).
    prior : HomographyPrior or tuple, optional
        A priori knowledge on the first plane's A (section 9.1), in pixels: (a (8,),
        S (8, 8)) with a33 = 1, or a ``HomographyPrior`` of
        :func:`explorer.kalman.homography.prior_from_motion` (grouping mode).
    rng : None, int or numpy.random.Generator
        Draws the hypotheses (docs/conventions.md, "Randomness").
    record : bool
        Keep the rejected candidates of every pass in the events (for the app's display;
        more memory).
    progress : callable, optional
        ``progress(done, total)`` over the hypotheses.
    cancel : callable or threading.Event, optional
        When set, the growth stops and the call returns a falsy
        :class:`explorer.failure.EstimationFailure` saying how far it got.
    options : GrowthOptions, optional
        The settings above (grouping ... record, :class:`~explorer.planar.growth_options.GrowthOptions`)
        as one validated object instead of the keywords; a keyword that differs from its
        default must then agree with it (else ValueError). The two modes have entry points
        of their own on one options object: :func:`group_planes` and :func:`match_planes`.

    Returns
    -------
    PlaneGrowth
        :class:`~explorer.planar.growth_result.PlaneGrowth`: ``labels`` per tentative match
        (grouping) or per found match (matching), 0 for no plane; ``planes`` (each with
        ``H`` (3, 3), x2 ~ H x1 in pixels, and its ``members``); ``events``, the history
        that :meth:`PlaneGrowth.replay` steps through; ``matches`` (K, 2) index pairs of
        keypoints (matching mode); ``info``. A caller's mistake raises ``ValueError``.

    Examples
    --------
    A floor (y = 1) and a wall (z = 7) seen by two cameras (camera 2 turned 10 degrees
    about the vertical, X2 = R X1 + t), with half a pixel of noise:

    >>> import numpy as np, explorer
    >>> from explorer.geometry.rotations import rotation
    >>> rng = np.random.default_rng(0)
    >>> K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    >>> R, t = rotation([0, 1, 0], np.deg2rad(10)), np.array([-0.5, 0.0, 0.1])
    >>> floor = np.c_[rng.uniform(-2, 2, 60), np.full(60, 1.0), rng.uniform(4, 8, 60)]
    >>> wall = np.c_[rng.uniform(-2, 2, 60), rng.uniform(-1.5, 1, 60), np.full(60, 7.0)]
    >>> X = np.r_[floor, wall]  # camera 1's frame
    >>> x1, x2 = (X / X[:, 2:]) @ K[:2].T, ((X @ R.T + t) / (X @ R.T + t)[:, 2:]) @ K[:2].T
    >>> x1, x2 = x1 + rng.normal(0, 0.5, x1.shape), x2 + rng.normal(0, 0.5, x2.shape)
    >>> growth = explorer.grow_planes(x1, x2, K1=K, K2=K, rng=0)
    >>> on_floor, on_wall = growth.labels[:60], growth.labels[60:]
    >>> floor_label, wall_label = np.bincount(on_floor).argmax(), np.bincount(on_wall).argmax()
    >>> len(growth.planes), bool(floor_label != wall_label), 0 not in (floor_label, wall_label)
    (2, True, True)
    >>> bool(np.mean(on_floor == floor_label) > 0.9 and np.mean(on_wall == wall_label) > 0.9)
    True

    The two planes agree on the motion (section 6): a rotation of 10 degrees.

    >>> R_found = growth.info["motion"]["choice"].chosen[0].R
    >>> round(float(np.degrees(np.arccos((np.trace(R_found) - 1) / 2))))
    10
    """
    settings = {
        "grouping": grouping,
        "label_cost": label_cost,
        "epipolar": epipolar,
        "sigma": sigma,
        "confidence": confidence,
        "min_support": min_support,
        "max_planes": max_planes,
        "hypotheses": hypotheses,
        "max_passes": max_passes,
        "ambiguity": ambiguity,
        "record": record,
    }
    opts = GrowthOptions.merged(options, settings)
    v.choice(mode, "mode", MODES)
    common = {"K1": K1, "K2": K2, "options": opts, "rng": rng, "progress": progress, "cancel": cancel}
    if mode == "grouping":
        return group_planes(x1, x2, lines1=lines1, lines2=lines2, prior=prior, **common)
    return match_planes(x1, x2, keypoints1, keypoints2, segments1=segments1, segments2=segments2, **common)


def group_planes(
    x1,
    x2,
    *,
    lines1=None,
    lines2=None,
    prior=None,
    K1=None,
    K2=None,
    options=None,
    rng=None,
    progress=None,
    cancel=None,
) -> PlaneGrowth:
    """Grouping mode of :func:`grow_planes` on one :class:`GrowthOptions` (default: the
    defaults): tentative matches x1, x2 (N, 2) pixels, outliers allowed, and optionally
    segment matches lines1, lines2 (M, 4), split into planes; K1, K2 (3, 3) and ``prior`` as
    there. Returns :class:`PlaneGrowth` (or the falsy failure of a cancelled run)."""
    return _grow("grouping", (x1, x2, lines1, lines2, prior), options, K1, K2, rng, progress, cancel)


def match_planes(
    x1,
    x2,
    keypoints1,
    keypoints2,
    *,
    segments1=None,
    segments2=None,
    K1=None,
    K2=None,
    options=None,
    rng=None,
    progress=None,
    cancel=None,
) -> PlaneGrowth:
    """Matching mode of :func:`grow_planes` on one :class:`GrowthOptions`: a few seed matches
    x1, x2 (n >= 4, 2) pixels, detected unmatched keypoints1 (N1, 2), keypoints2 (N2, 2)
    matched plane by plane, and optionally segments1 (M1, 4), segments2 (M2, 4) matched once
    the planes are found; K1, K2 (3, 3) as there. Returns :class:`PlaneGrowth`."""
    return _grow(
        "matching", (x1, x2, keypoints1, keypoints2, segments1, segments2), options, K1, K2, rng, progress, cancel
    )


def _grow(mode, inputs, options, K1, K2, rng, progress, cancel) -> PlaneGrowth:
    """One run of either mode on checked options: the run's settings, the mode's steps, the
    planes' decomposition and common motion with K1, K2."""
    t0 = time.perf_counter()
    o = GrowthOptions.merged(options, {})  # the defaults for None; ValueError for a non-options
    K1, K2 = _intrinsics(K1, K2)
    energy = mode == "grouping" and o.grouping == "energy"
    control, gate = Control(progress, cancel, total=o.hypotheses * o.max_planes), chi2_quantile(o.confidence, 2)
    support = max(4, int(np.ceil(o.label_cost))) if energy else o.min_support
    run = GrowthRun(
        gate, support, o.max_planes, o.hypotheses, o.max_passes, o.ambiguity, o.record, v.as_rng(rng), control, []
    )
    run.regrow, run.label_cost = energy, (o.label_cost if energy else None)
    run.noise, run.epipolar = noise_model(o.sigma, energy, gate), bool(o.epipolar)
    sigma = run.noise.sigma
    prim = as_primitives(*inputs[:2])
    try:
        with np.errstate(all="ignore"):
            if mode == "grouping":
                out = _grouping(prim, *inputs, sigma, run)
            else:
                out = _matching(prim, *inputs[2:], sigma, run)
    except Cancelled as exc:
        from explorer.failure import EstimationFailure

        return EstimationFailure("grow_planes", str(exc), time.perf_counter() - t0)
    labels, planes, matches, line_labels, pts, info, segments = out
    info = {"hypotheses": info.pop("hypotheses"), "gate": gate, "sigma": sigma, **info}
    info["sigma_marginalised"] = run.noise.marginalised
    if K1 is not None and planes:
        decompose(planes, K1, K2, *zip(*pts))
        info["motion"] = common_motion(planes)
    result = PlaneGrowth(mode, labels, planes, run.events, time.perf_counter() - t0, matches, info, line_labels)
    if mode == "matching" and inputs[4] is not None and K1 is not None:
        result.info["line_point_matches"] = line_point_matches(result, *segments, K1, K2)
    return result


def _intrinsics(K1, K2):
    """K1, K2 checked (both or neither; upper triangular, invertible), or (None, None)."""
    if (K1 is None) != (K2 is None):
        raise ValueError("K1 and K2 must be given together")
    if K1 is not None:
        return as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    return None, None


def _grouping(prim, x1, x2, lines1, lines2, prior, sigma, run):
    """Grouping mode: (labels, planes, None, line_labels, per-plane matches, info, None)."""
    if prim.n_points < 4:
        raise ValueError(f"x1, x2: grouping needs at least 4 matches, got {prim.n_points}")
    seg = as_primitives(x1, x2, lines1, lines2) if lines1 is not None else None
    s1 = None if seg is None else seg.s1
    s2 = None if seg is None else seg.s2
    if lines1 is not None and s1 is None:
        raise ValueError("lines1, lines2: grouping takes line matches as segments (M, 4)")
    ends1 = prim.x1 if s1 is None else np.r_[prim.x1, s1[:, :2], s1[:, 2:]]
    ends2 = prim.x2 if s2 is None else np.r_[prim.x2, s2[:, :2], s2[:, 2:]]
    frames = Frames(ends1, ends2, sigma)
    run.prior = None if prior is None else prior_in_frames(prior, frames)
    st = MatchStore(frames, prim.x1, prim.x2, s1, s2)
    if run.label_cost is None:
        all_labels, planes, nh = group(st, frames, run)
    else:
        wide = None
        if run.noise.marginalised:  # the same matches at sigma_max, for the rounds that grow wide
            wide = MatchStore(Frames(ends1, ends2, run.noise.sigma_max), prim.x1, prim.x2, s1, s2)
        all_labels, planes, nh = group_energy(st, frames, run, run.label_cost, wide=wide)
    n = prim.n_points
    for pl in planes:
        pl.segment_members = pl.members[pl.members >= n] - n
        pl.members = pl.members[pl.members < n]
    pts = [(prim.x1[p.members], prim.x2[p.members]) for p in planes]
    return all_labels[:n], planes, None, all_labels[n:], pts, {"hypotheses": nh}, None


def _matching(prim, keypoints1, keypoints2, segments1, segments2, sigma, run):
    """Matching mode: (labels, planes, matches, None, per-plane matches, info, the checked
    segments (g1, g2) or None)."""
    k1, k2 = (
        v.as_points(keypoints1, "keypoints1", min_count=4, max_abs=v.MAX_COORDINATE),
        v.as_points(keypoints2, "keypoints2", min_count=4, max_abs=v.MAX_COORDINATE),
    )
    if prim.n_points < 4:
        raise ValueError(f"x1, x2: matching needs at least 4 seed matches, got {prim.n_points}")
    frames = Frames(k1, k2, sigma)
    m, planes, nh = match(k1, k2, prim.x1, prim.x2, frames, run)
    labels, matches = m[:, 2].astype(int), m[:, :2].astype(int)
    pts = [(k1[matches[p.members, 0]], k2[matches[p.members, 1]]) for p in planes]
    info, segments = {"hypotheses": nh, "segment_matches": None}, None
    if segments1 is not None:
        g1, g2 = (as_lines(s, name, columns=(4,)) for s, name in ((segments1, "segments1"), (segments2, "segments2")))
        size = {p.label: len(p.members) for p in planes}
        order = sorted(run.states, key=lambda state: -size[state[0]])
        info["segment_matches"] = seg = match_segments(order, g1, g2, frames, run, run.events)
        for pl in planes:
            pl.segment_members = np.flatnonzero(seg[:, 2] == pl.label)
        segments = (g1, g2)
    return labels, planes, matches, None, pts, info, segments
