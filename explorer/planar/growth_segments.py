"""Segments in matching mode (Faugeras & Lustman, section 9): detected, unmatched segments
matched plane by plane once the planes are found, each match refining its plane's state by
the endpoint equations; with the motion known, each segment match gives two point matches
through the epipolar lines."""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_equations import SegmentBatch, params_to_matrix
from explorer.kalman.batch_filter import batch_distances, batch_update, state_covariance
from explorer.planar.growth_events import Event
from explorer.planar.growth_matching import nearest_unique


def _overlapping(a, G1, G2, i1, i2, min_overlap):
    """Pairs (pi, pj) of segments i1[pi] of image 1 carried by A and i2[pj] of image 2 whose
    overlap along the image-2 segment is at least ``min_overlap`` of the shorter."""
    A = params_to_matrix(a)
    ends = [np.c_[G1[i1, 2 * e : 2 * e + 2], np.ones(len(i1))] @ A.T for e in (0, 1)]
    ca, cb = (q[:, :2] / q[:, 2:3] for q in ends)  # carried endpoints (K1, 2)
    pi, pj = np.repeat(np.arange(len(i1)), len(i2)), np.tile(np.arange(len(i2)), len(i1))
    sa, sb = G2[i2[pj], :2], G2[i2[pj], 2:]
    u = sb - sa
    length = np.maximum(np.linalg.norm(u, axis=1), 1e-12)
    u = u / length[:, None]
    ta, tb = np.einsum("ij,ij->i", ca[pi] - sa, u), np.einsum("ij,ij->i", cb[pi] - sa, u)
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    overlap = np.clip(np.minimum(hi, length) - np.maximum(lo, 0), 0, None)
    ok = overlap >= min_overlap * np.maximum(np.minimum(hi - lo, length), 1e-12)
    return pi[ok], pj[ok]


def segment_pass(a, P, G1, G2, free1, free2, lam, gate, ambiguity, min_overlap=0.3):
    """Segments of image 1 predicted by the plane (a, P) and verified among the segments of
    image 2 (normalized frames, (M, 4)): the endpoint equations inside the gate, the carried
    segment overlapping the candidate by ``min_overlap`` of the shorter, the nearest unique
    (ambiguity rule as for points), one claim per segment of image 2. ``lam`` (8,) the
    endpoint variances. (i, j, d) rows."""
    i1, i2 = np.flatnonzero(free1), np.flatnonzero(free2)
    if len(i1) == 0 or len(i2) == 0:
        return np.zeros((0, 3))
    pi, pj = _overlapping(a, G1, G2, i1, i2, min_overlap)
    if len(pi) == 0:
        return np.zeros((0, 3))
    d = batch_distances(SegmentBatch(G1[i1[pi]], G2[i2[pj]], lam), a, state_covariance(P))
    out = nearest_unique(pi, pj, d, gate, ambiguity)
    if len(out):
        out[:, 0], out[:, 1] = i1[out[:, 0].astype(int)], i2[out[:, 1].astype(int)]
    return out


def match_segments(planes_state, seg1, seg2, frames, run, events):
    """Match detected segments seg1 (M1, 4), seg2 (M2, 4) (pixels) plane by plane (in the
    order of ``planes_state``: (label, hypothesis, (a, P))), each accepted match refining its
    plane's state. Returns (M, 3) rows (segment of image 1, segment of image 2, label)."""
    G1 = np.c_[frames.n1(seg1[:, :2]), frames.n1(seg1[:, 2:])]
    G2 = np.c_[frames.n2(seg2[:, :2]), frames.n2(seg2[:, 2:])]
    free1, free2 = np.ones(len(seg1), bool), np.ones(len(seg2), bool)
    rows = []
    for label, hyp, (a, P) in planes_state:
        for _ in range(run.max_passes):
            acc = segment_pass(a, P, G1, G2, free1, free2, frames.segment_lam, run.gate, run.ambiguity)
            if len(acc) == 0:
                break
            i, j = acc[:, 0].astype(int), acc[:, 1].astype(int)
            events.extend(
                Event(
                    "accept",
                    hyp,
                    label,
                    {"segment": int(ii), "match": int(jj), "distance": float(dd), "kind": "segment"},
                )
                for ii, jj, dd in acc
            )
            free1[i], free2[j] = False, False
            rows.append(np.c_[i, j, np.full(len(i), label)])
            a, P = batch_update(SegmentBatch(G1[i], G2[j], frames.segment_lam), a, P)
    return np.concatenate(rows).astype(int) if rows else np.zeros((0, 3), int)


def line_point_matches(g, seg1, seg2, K1, K2):
    """Section 9: with the motion known, each matched segment gives two point matches, the
    endpoints of its image-1 segment and the intersections of their epipolar lines with the
    matched line of image 2. Returns (x1 (2M, 2), x2 (2M, 2)) or None."""
    from explorer.planar.epipolar_transfer import fundamental_from_plane_motion, points_from_line_match
    from explorer.planar.primitives import segment_lines

    motion = g.info.get("motion")
    if motion is None or g.info.get("segment_matches") is None or not len(g.info["segment_matches"]):
        return None
    c = motion["choice"].chosen[0]
    if not np.linalg.norm(c.t_over_d) > 1e-12:  # a pure rotation: no epipolar geometry
        return None
    F = fundamental_from_plane_motion(c.R, c.t_over_d, K1, K2)
    m = g.info["segment_matches"]
    l2 = segment_lines(seg2[m[:, 1]])
    pairs = [points_from_line_match(F, seg1[i], line) for i, line in zip(m[:, 0], l2, strict=True)]
    pairs = [q for q in pairs if q is not None and np.all(np.isfinite(q[1]))]
    if not pairs:
        return None
    return np.concatenate([q[0] for q in pairs]), np.concatenate([q[1] for q in pairs])
