"""Line segments: detection (OpenCV's LSD plus merging of collinear pieces) and matching
without a geometric model (position, orientation, overlap and intensity profiles).

Pixels have the origin at the centre of the top-left pixel, x to the right, y down
(docs/conventions.md). Segments are (N, 4) float64 arrays (x_a, y_a, x_b, y_b); their
endpoints need not correspond between images. Matching guided by a homography or by F
lives elsewhere and starts from :func:`segment_candidates`.
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from explorer._validate import positive
from explorer.matching._image import to_gray_uint8
from explorer.matching.result import SegmentMatches

_LSD_SCALE = 0.8  # OpenCV's default: LSD runs on the image resized by this factor
_PROFILE_OFFSET = 2.0  # px, distance of the two profiles from the segment
_BLOCK = 512  # rows of the (rows, N2) distance tables computed at once for the candidates
_CANDIDATE_KEYS = ("max_displacement", "max_angle_deg", "min_overlap", "profile_samples", "weights")


@dataclass
class SegmentCandidates:
    """Candidate pairs ``(i[k], j[k])``: segment i of image 1 with segment j of image 2,
    sorted by (i, j). ``scores`` (K,) in [0, 1] is the weighted sum of the four parts
    ``position``, ``orientation``, ``overlap`` and ``profile`` (K,) each, all in [0, 1]."""

    i: np.ndarray
    j: np.ndarray
    scores: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    overlap: np.ndarray
    profile: np.ndarray
    options: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.i.shape[0])

    def parts(self, keep=slice(None)) -> dict:
        """The four partial scores (indexed by ``keep``) as a dict of (K,) arrays."""
        return {k: getattr(self, k)[keep] for k in ("position", "orientation", "overlap", "profile")}


# ----------------------------------------------------------------------------- checks


def as_segments(s, name: str) -> np.ndarray:
    """``s`` as a finite (N, 4) float64 array of segments; ``ValueError`` naming ``name``."""
    try:
        arr = np.asarray(s, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 4) array of numbers: {exc}") from None
    if arr.size == 0:
        return np.zeros((0, 4))
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name} must have shape (N, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr.copy()


def _number(value, name: str, lo: float, hi: float) -> float:
    """A real number in [lo, hi], or ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not lo <= value <= hi:
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _weights(weights) -> np.ndarray:
    """Four finite non-negative weights summing to 1, as a (4,) array."""
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"weights must be 4 numbers, got {weights!r}") from None
    if w.shape != (4,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be 4 finite numbers >= 0, got {weights!r}")
    if abs(w.sum() - 1.0) > 1e-6:
        raise ValueError(f"weights must sum to 1, got {weights!r} (sum {w.sum():.6g})")
    return w


# ----------------------------------------------------------------------------- geometry


def _frames(s: np.ndarray):
    """Lengths (N,), unit directions a -> b (N, 2) and left normals (N, 2) of segments.
    Zero-length segments get direction (1, 0)."""
    d = s[:, 2:] - s[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length > 1e-12
    u = np.where(ok[:, None], d / np.where(ok, length, 1.0)[:, None], [1.0, 0.0])
    return length, u, np.c_[u[:, 1], -u[:, 0]]


def _lengths(s: np.ndarray) -> np.ndarray:
    return np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])


def _sort_by_length(s: np.ndarray) -> np.ndarray:
    """Segments by decreasing length; ties keep their order (stable sort)."""
    return s[np.argsort(-_lengths(s), kind="stable")]


# ----------------------------------------------------------------------------- detection


def _lsd(gray: np.ndarray) -> np.ndarray:
    """Raw LSD segments (N, 4) in our pixel frame.

    OpenCV's LSD works on the image resized by 0.8 and divides its coordinates by 0.8,
    which maps the centre of the top-left pixel of the small image to 0 instead of
    0.5 / 0.8 - 0.5; we add that 0.125 px back (measured: it removes a 0.17 px bias
    across a synthetic edge). Endpoints are clipped to the image, [-0.5, W - 0.5] x
    [-0.5, H - 0.5] (LSD may overshoot it by a few hundredths of a pixel)."""
    lines = cv2.createLineSegmentDetector().detect(gray)[0]
    if lines is None:
        return np.zeros((0, 4))
    s = lines.reshape(-1, 4).astype(np.float64) + (0.5 / _LSD_SCALE - 0.5)
    h, w = gray.shape
    return np.clip(s, -0.5, np.array([w, h, w, h]) - 0.5)


def _similar_directions(u: np.ndarray, cos_tol: float):
    """Pairs (i < j), sorted, of unit directions u (N, 2) with u_i . u_j >= cos_tol
    (cos_tol > 0): windows in the sorted angles instead of an N x N table."""
    n = len(u)
    theta = np.arctan2(u[:, 1], u[:, 0])
    order = np.argsort(theta, kind="stable")
    ext = np.r_[theta[order] - 2 * np.pi, theta[order], theta[order] + 2 * np.pi]
    ext_idx = np.tile(order, 3)
    tol = np.arccos(np.clip(cos_tol, -1.0, 1.0)) + 1e-9
    lo, hi = np.searchsorted(ext, theta - tol, "left"), np.searchsorted(ext, theta + tol, "right")
    counts = hi - lo
    rows = np.repeat(np.arange(n), counts)
    cols = ext_idx[np.repeat(lo - np.r_[0, np.cumsum(counts)[:-1]], counts) + np.arange(counts.sum())]
    ok = (rows < cols) & (np.sum(u[rows] * u[cols], 1) >= cos_tol)
    i, j = rows[ok], cols[ok]
    order = np.lexsort((j, i))
    return i[order], j[order]


def _merge_pairs(s: np.ndarray, cos_tol: float, max_gap: float, max_offset: float):
    """Pairs (i < j) of segments that may merge, with a cost (gap + offset, px).

    Directions (a -> b, which for LSD encodes the gradient's polarity) within the angle
    tolerance, every endpoint of each within ``max_offset`` of the other's line, and a gap
    along the line (negative for overlaps) at most ``max_gap`` in the frames of both."""
    length, u, nrm = _frames(s)
    i, j = _similar_directions(u, cos_tol)
    mid = 0.5 * (s[:, :2] + s[:, 2:])
    reach = 0.5 * (length[i] + length[j]) + max_gap + 2 * max_offset
    near = np.hypot(*(mid[i] - mid[j]).T) <= reach
    i, j = i[near], j[near]
    cost = np.zeros(len(i))
    ok = np.ones(len(i), bool)
    for p, q in ((i, j), (j, i)):  # q's endpoints in p's frame, both ways
        ta, tb = np.sum((s[q, :2] - s[p, :2]) * u[p], 1), np.sum((s[q, 2:] - s[p, :2]) * u[p], 1)
        oa, ob = np.sum((s[q, :2] - s[p, :2]) * nrm[p], 1), np.sum((s[q, 2:] - s[p, :2]) * nrm[p], 1)
        off = np.maximum(np.abs(oa), np.abs(ob))
        gap = np.maximum(np.minimum(ta, tb) - length[p], -np.maximum(ta, tb))
        ok &= (off <= max_offset) & (gap <= max_gap)
        cost = np.maximum(cost, np.maximum(gap, 0.0) + off)
    return i[ok], j[ok], cost[ok]


def _mutual_best(i: np.ndarray, j: np.ndarray, cost: np.ndarray, n: int):
    """Pairs (i, j) that are each other's lowest-cost partner (ties: lowest index).

    The pair of globally lowest cost is always kept, so a non-empty input gives at least
    one pair."""
    a, b, c = np.r_[i, j], np.r_[j, i], np.r_[cost, cost]
    order = np.lexsort((b, c, a))  # by segment, then cost, then partner index
    a, b = a[order], b[order]
    first = np.r_[True, a[1:] != a[:-1]]
    best = np.full(n, -1)
    best[a[first]] = b[first]
    keep = (best[i] == j) & (best[j] == i)
    return i[keep], j[keep]


def _endpoint_stats(s: np.ndarray):
    """Length-weighted sums over the endpoints: W (N,), S (N, 2), M (N, 2, 2)."""
    w = np.maximum(_lengths(s), 1e-6)  # a zero-length piece still has a position
    a, b = s[:, :2], s[:, 2:]
    m = np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b)
    return 2.0 * w, w[:, None] * (a + b), w[:, None, None] * m


def _fit_merged(s, i, j, stats):
    """Merged segments (P, 4) of pairs (i, j) and their endpoint statistics.

    The line is the total-least-squares fit to all endpoints merged so far, each weighted
    by the length of its original segment (so that a short piece does not tilt a long
    one); the segment spans the extreme projections of the four endpoints onto it and
    keeps the direction of the longer piece."""
    w, sm, m = (x[i] + x[j] for x in stats)
    mean = sm / np.maximum(w, 1e-12)[:, None]
    cov = m / np.maximum(w, 1e-12)[:, None, None] - np.einsum("ni,nj->nij", mean, mean)
    theta = 0.5 * np.arctan2(2.0 * cov[:, 0, 1], cov[:, 0, 0] - cov[:, 1, 1])
    d = np.c_[np.cos(theta), np.sin(theta)]
    longer = np.where(_lengths(s[i]) >= _lengths(s[j]), i, j)
    ref = s[longer, 2:] - s[longer, :2]
    d *= np.where(np.sum(d * ref, 1) < 0, -1.0, 1.0)[:, None]
    pts = np.stack([s[i, :2], s[i, 2:], s[j, :2], s[j, 2:]], 1)  # (P, 4, 2)
    t = np.einsum("pki,pi->pk", pts - mean[:, None], d)
    seg = np.c_[mean + t.min(1)[:, None] * d, mean + t.max(1)[:, None] * d]
    return seg, (w, sm, m)


def _merge_options(angle_tol_deg, max_gap, max_offset) -> float:
    """Validate the merging options; returns the cosine of the angle tolerance."""
    _number(angle_tol_deg, "angle_tol_deg", 0.0, 90.0)
    positive(max_gap, "max_gap", allow_zero=True)
    positive(max_offset, "max_offset", allow_zero=True)
    return float(np.cos(np.radians(angle_tol_deg)) - 1e-12)


def merge_collinear(segments, *, angle_tol_deg=2.0, max_gap=5.0, max_offset=1.5):
    """Merge collinear pieces of directed segments until nothing merges.

    Parameters
    ----------
    segments : (N, 4) array_like
        Directed segments (x_a, y_a, x_b, y_b) in pixels; the direction a -> b matters
        (LSD's gradient polarity).
    angle_tol_deg, max_gap, max_offset : float
        The merging tolerances of :func:`detect_segments` (degrees, pixels, pixels).

    Returns
    -------
    (M, 4) ndarray of float64
        The merged segments, M <= N, in no particular order.
    """
    s = as_segments(segments, "segments")
    cos_tol = _merge_options(angle_tol_deg, max_gap, max_offset)
    stats = _endpoint_stats(s)
    while len(s) > 1:  # each round merges at least one pair, so this ends
        i, j, cost = _merge_pairs(s, cos_tol, max_gap, max_offset)
        if len(i) == 0:
            break
        i, j = _mutual_best(i, j, cost, len(s))
        merged, new_stats = _fit_merged(s, i, j, stats)
        s = s.copy()
        s[i] = merged
        for x, y in zip(stats, new_stats):
            x[i] = y
        keep = np.ones(len(s), bool)
        keep[j] = False
        s, stats = s[keep], tuple(x[keep] for x in stats)
    return s


def detect_segments(image, *, min_length=20.0, merge=True, angle_tol_deg=2.0, max_gap=5.0, max_offset=1.5):
    """Line segments of an image: OpenCV's LSD, then merging of collinear pieces.

    Two segments merge when their directions (a -> b; LSD orients a segment by its
    gradient, so opposite edges of a thin bar never merge) differ by at most
    ``angle_tol_deg``, every endpoint of each is within ``max_offset`` px of the other's
    line and the gap between them along the line is at most ``max_gap`` px (overlapping
    pieces merge too); this repeats until nothing merges. Then segments shorter than
    ``min_length`` px are dropped.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) ndarray
        uint8, uint16 or float in [0, 1].
    min_length : float
        Shortest segment kept, pixels, >= 0.
    merge : bool
        Whether to merge collinear pieces.
    angle_tol_deg : float
        Largest difference of direction of two merging pieces, degrees in [0, 90].
    max_gap : float
        Largest gap along the line between two merging pieces, pixels, >= 0.
    max_offset : float
        Largest distance of an endpoint of one piece to the other's line, pixels, >= 0.

    Returns
    -------
    segments : (N, 4) ndarray of float64
        (x_a, y_a, x_b, y_b) in pixels (origin at the centre of the top-left pixel),
        sorted by decreasing length.
    info : dict
        ``n_detected`` (LSD), ``n_merged`` (after merging), ``n_segments`` (returned) and
        ``elapsed`` (seconds).
    """
    t0 = time.perf_counter()
    gray = to_gray_uint8(image, "image")
    positive(min_length, "min_length", allow_zero=True)
    if not isinstance(merge, (bool, np.bool_)):
        raise ValueError(f"merge must be True or False, got {merge!r}")
    _merge_options(angle_tol_deg, max_gap, max_offset)
    raw = _lsd(gray)
    s = merge_collinear(raw, angle_tol_deg=angle_tol_deg, max_gap=max_gap, max_offset=max_offset) if merge else raw
    n_merged = len(s)
    s = _sort_by_length(s[_lengths(s) >= min_length])
    info = {"n_detected": len(raw), "n_merged": n_merged, "n_segments": len(s), "elapsed": time.perf_counter() - t0}
    return s, info


# ----------------------------------------------------------------------------- candidates


def _candidate_pairs(s1, s2, max_displacement, cos_angle):
    """Pairs (i, j), sorted, whose midpoints are within ``max_displacement`` and whose
    undirected angle is within the tolerance; with the midpoint distances (K,)."""
    l1, u1, _ = _frames(s1)
    l2, u2, _ = _frames(s2)
    m1, m2 = 0.5 * (s1[:, :2] + s1[:, 2:]), 0.5 * (s2[:, :2] + s2[:, 2:])
    out_i, out_j, out_d = [], [], []
    for start in range(0, len(s1), _BLOCK):
        r = np.arange(start, min(start + _BLOCK, len(s1)))
        d = np.hypot(m1[r, None, 0] - m2[None, :, 0], m1[r, None, 1] - m2[None, :, 1])
        ok = (d <= max_displacement) & (np.abs(u1[r] @ u2.T) >= cos_angle)
        ok &= (l1[r, None] > 1e-9) & (l2[None, :] > 1e-9)
        ii, jj = np.nonzero(ok)
        out_i.append(r[ii])
        out_j.append(jj)
        out_d.append(d[ii, jj])
    if not out_i:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    return np.concatenate(out_i), np.concatenate(out_j), np.concatenate(out_d)


def _orient_like(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b`` (K, 4) with endpoints swapped where its direction opposes that of ``a`` (K, 4)."""
    flip = np.sum((a[:, 2:] - a[:, :2]) * (b[:, 2:] - b[:, :2]), 1) < 0
    return np.where(flip[:, None], b[:, [2, 3, 0, 1]], b)


def _overlap(a: np.ndarray, b: np.ndarray):
    """Overlap of paired segments a, b (K, 4), b oriented like a.

    The shorter is projected onto the longer's line; returns the overlap's length over the
    shorter's length (K,) and the overlap's ends on the longer's line, (K, 2) each."""
    la, lb = _lengths(a), _lengths(b)
    long_ = np.where((la >= lb)[:, None], a, b)
    short = np.where((la >= lb)[:, None], b, a)
    length, u, _ = _frames(long_)
    t = np.c_[np.sum((short[:, :2] - long_[:, :2]) * u, 1), np.sum((short[:, 2:] - long_[:, :2]) * u, 1)]
    lo, hi = np.maximum(t.min(1), 0.0), np.minimum(t.max(1), length)
    frac = np.clip((hi - lo) / np.maximum(np.minimum(la, lb), 1e-12), 0.0, 1.0)
    return frac, long_[:, :2] + lo[:, None] * u, long_[:, :2] + hi[:, None] * u


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of (H, W) ``img`` at pixel coordinates x, y (same shapes);
    coordinates outside the image are clamped to its border."""
    h, w = img.shape
    x, y = np.clip(x, 0.0, w - 1.0), np.clip(y, 0.0, h - 1.0)
    x0, y0 = np.minimum(np.floor(x).astype(np.intp), w - 2), np.minimum(np.floor(y).astype(np.intp), h - 2)
    fx, fy = x - x0, y - y0
    top = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    bottom = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def _profiles(img, seg, p0, p1, n_samples):
    """Intensities (K, 2 n) on the left then the right of segments ``seg`` (K, 4), at
    ``_PROFILE_OFFSET`` px, sampled between the projections of p0 and p1 (K, 2) on them."""
    _, u, nrm = _frames(seg)
    q0 = seg[:, :2] + np.sum((p0 - seg[:, :2]) * u, 1)[:, None] * u
    q1 = seg[:, :2] + np.sum((p1 - seg[:, :2]) * u, 1)[:, None] * u
    t = (np.arange(n_samples) + 0.5) / n_samples
    pts = q0[:, None] + t[None, :, None] * (q1 - q0)[:, None]  # (K, n, 2)
    side = np.concatenate([pts + _PROFILE_OFFSET * nrm[:, None], pts - _PROFILE_OFFSET * nrm[:, None]], 1)
    return _bilinear(img, side[..., 0], side[..., 1])


def _zncc01(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Zero-normalized cross-correlation of the rows of a and b (K, n), mapped to [0, 1];
    0.5 where a row is flat."""
    a = a - a.mean(1, keepdims=True)
    b = b - b.mean(1, keepdims=True)
    na, nb = np.sqrt(np.sum(a * a, 1)), np.sqrt(np.sum(b * b, 1))
    ok = (na > 1e-9) & (nb > 1e-9)
    r = np.where(ok, np.sum(a * b, 1) / np.where(ok, na * nb, 1.0), 0.0)
    return np.clip(0.5 * (1.0 + r), 0.0, 1.0)


def _contrast_ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Agreement (K,) in [0, 1] of the edge contrasts (mean left minus mean right) of
    profiles a, b (K, 2 n): the smaller over the larger, 0 for opposite signs."""
    n = a.shape[1] // 2
    ca = a[:, :n].mean(1) - a[:, n:].mean(1)
    cb = b[:, :n].mean(1) - b[:, n:].mean(1)
    big = np.maximum(np.abs(ca), np.abs(cb))
    ratio = np.minimum(np.abs(ca), np.abs(cb)) / np.where(big > 1e-9, big, 1.0)
    return np.where(ca * cb > 0, ratio, 0.0)


def _profile_score(f1, f2, a, b, p0, p1, n_samples) -> np.ndarray:
    """Profile cue (K,) in [0, 1] of segment pairs a (image 1), b (image 2, oriented like a).

    The profiles are sampled twice: along the overlap (ends p0, p1 on the longer's line,
    right when the segments are shifted along the edge) and along each segment's own
    extent (right when their ends correspond, as for edges ending at corners); the better
    is kept. Score: ZNCC mapped to [0, 1] times the contrast agreement of the same
    profiles (ZNCC alone ignores the grey levels and, across a step edge, sees little
    more than the polarity)."""
    scores = []
    for q1a, q1b, q2a, q2b in ((p0, p1, p0, p1), (a[:, :2], a[:, 2:], b[:, :2], b[:, 2:])):
        pa, pb = _profiles(f1, a, q1a, q1b, n_samples), _profiles(f2, b, q2a, q2b, n_samples)
        scores.append(_zncc01(pa, pb) * _contrast_ratio(pa, pb))
    return np.maximum(*scores)


def _smooth(gray: np.ndarray) -> np.ndarray:
    """Float image lightly smoothed (sigma 1 px) against aliasing of the profiles."""
    return cv2.GaussianBlur(gray.astype(np.float32), (0, 0), 1.0).astype(np.float64)


def segment_candidates(
    image1,
    image2,
    s1,
    s2,
    *,
    max_displacement=60.0,
    max_angle_deg=15.0,
    min_overlap=0.3,
    profile_samples=32,
    weights=(0.25, 0.25, 0.2, 0.3),
) -> SegmentCandidates:
    """Candidate matches of segments without a geometric model, with their scores.

    Four cues, each in [0, 1]: position ``1 - d / max_displacement`` (d: distance of the
    midpoints; pairs beyond are dropped), orientation ``1 - angle / max_angle_deg``
    (undirected angle; beyond dropped), overlap (the shorter segment projected onto the
    longer's line, overlap over the shorter's length; below ``min_overlap`` dropped) and
    profile: zero-normalized cross-correlation, mapped to [0, 1], of the intensities
    sampled 2 px left and right of both segments (smoothed image, bilinear), with the
    segment of image 2 oriented like that of image 1 (so swapped endpoints do not matter),
    times the agreement of the two edge contrasts; sampled along the overlap and along
    each segment's own extent, the better kept. The total is
    ``weights @ (position, orientation, overlap, profile)``.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3|4) ndarray
        The two images, uint8, uint16 or float in [0, 1] (colour is turned grey).
    s1, s2 : (N1, 4), (N2, 4) array_like
        Segments (x_a, y_a, x_b, y_b) in pixels of image 1 and image 2.
    max_displacement : float
        Largest distance of the midpoints, pixels, > 0.
    max_angle_deg : float
        Largest undirected angle between the segments, degrees in (0, 90].
    min_overlap : float
        Smallest overlap, in [0, 1].
    profile_samples : int
        Samples along each side of a segment, >= 2.
    weights : sequence of 4 float
        Weights >= 0 of (position, orientation, overlap, profile), summing to 1.

    Returns
    -------
    SegmentCandidates
        The candidate pairs sorted by (i, j), with their total and partial scores.
    """
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    s1, s2 = as_segments(s1, "s1"), as_segments(s2, "s2")
    positive(max_displacement, "max_displacement")
    positive(max_angle_deg, "max_angle_deg")
    _number(max_angle_deg, "max_angle_deg", 0.0, 90.0)
    _number(min_overlap, "min_overlap", 0.0, 1.0)
    positive(profile_samples, "profile_samples", integer=True)
    if profile_samples < 2:
        raise ValueError(f"profile_samples must be >= 2, got {profile_samples!r}")
    w = _weights(weights)
    options = {
        "max_displacement": float(max_displacement),
        "max_angle_deg": float(max_angle_deg),
        "min_overlap": float(min_overlap),
        "profile_samples": int(profile_samples),
        "weights": tuple(float(v) for v in w),
    }
    cos_angle = np.cos(np.radians(max_angle_deg)) - 1e-12
    i, j, dist = _candidate_pairs(s1, s2, max_displacement, cos_angle)
    a, b = s1[i], _orient_like(s1[i], s2[j])
    frac, p0, p1 = _overlap(a, b)
    keep = frac >= min_overlap
    i, j, dist, a, b, frac, p0, p1 = (x[keep] for x in (i, j, dist, a, b, frac, p0, p1))
    _, ua, _ = _frames(a)
    _, ub, _ = _frames(b)
    angle = np.degrees(np.arccos(np.clip(np.sum(ua * ub, 1), -1.0, 1.0)))
    position = np.clip(1.0 - dist / max_displacement, 0.0, 1.0)
    orientation = np.clip(1.0 - angle / max_angle_deg, 0.0, 1.0)
    f1, f2 = _smooth(g1), _smooth(g2)
    profile = _profile_score(f1, f2, a, b, p0, p1, profile_samples)
    total = np.clip(np.c_[position, orientation, frac, profile] @ w, 0.0, 1.0)
    return SegmentCandidates(i, j, total, position, orientation, frac, profile, options)


# ----------------------------------------------------------------------------- matching


def _mutual_best_scores(i: np.ndarray, j: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Indices k of candidates that are the best of both i[k] and j[k] (ties: lowest
    partner index)."""
    if len(i) == 0:
        return np.zeros(0, int)
    k = np.arange(len(i))
    best1 = np.full(i.max() + 1, -1)
    order = np.lexsort((j, -score, i))
    first = np.r_[True, i[order][1:] != i[order][:-1]]
    best1[i[order][first]] = k[order][first]
    best2 = np.full(j.max() + 1, -1)
    order = np.lexsort((i, -score, j))
    first = np.r_[True, j[order][1:] != j[order][:-1]]
    best2[j[order][first]] = k[order][first]
    return k[(best1[i] == k) & (best2[j] == k)]


def match_segments(image1, image2, s1=None, s2=None, *, min_score=0.5, **candidate_options) -> SegmentMatches:
    """Match segments of two images without a geometric model (mutual best candidates).

    Segments are detected with :func:`detect_segments` (defaults) where not given;
    candidates and scores come from :func:`segment_candidates` (``candidate_options`` are
    its keyword options); a pair is kept when each segment is the other's best candidate
    and its score is at least ``min_score``, so each segment is in at most one match.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3|4) ndarray
        The two images, uint8, uint16 or float in [0, 1] (colour is turned grey).
    s1, s2 : (N1, 4), (N2, 4) array_like
        Segments (x_a, y_a, x_b, y_b) in pixels of image 1 and image 2, or None (detected).
    min_score : float
        Lowest total score of a kept match, in [0, 1].
    **candidate_options
        Keyword options of :func:`segment_candidates`.

    Returns
    -------
    SegmentMatches
        Method "lsd", ``n_segments`` (N1, N2), ``elapsed`` in seconds (detection included)
        and ``info``: ``i1``, ``i2`` (indices of the matches in s1, s2), the four partial
        scores of the matches, ``n_candidates`` and ``score``.
    """
    t0 = time.perf_counter()
    unknown = sorted(set(candidate_options) - set(_CANDIDATE_KEYS))
    if unknown:
        raise ValueError(f"candidate_options: unknown option(s) {unknown}; expected some of {list(_CANDIDATE_KEYS)}")
    _number(min_score, "min_score", 0.0, 1.0)
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    s1 = detect_segments(g1)[0] if s1 is None else as_segments(s1, "s1")
    s2 = detect_segments(g2)[0] if s2 is None else as_segments(s2, "s2")
    cand = segment_candidates(g1, g2, s1, s2, **candidate_options)
    k = _mutual_best_scores(cand.i, cand.j, cand.scores)
    k = k[cand.scores[k] >= min_score]
    info = {"i1": cand.i[k], "i2": cand.j[k], **cand.parts(k), "n_candidates": len(cand)}
    info["score"] = "weights @ (position, orientation, overlap, profile), each in [0, 1]"
    return SegmentMatches(
        s1[cand.i[k]],
        s2[cand.j[k]],
        cand.scores[k],
        "lsd",
        elapsed=time.perf_counter() - t0,
        n_segments=(len(s1), len(s2)),
        options={"min_score": float(min_score), **cand.options},
        info=info,
    )
