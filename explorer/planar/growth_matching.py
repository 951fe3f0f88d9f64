"""Matching mode (Faugeras & Lustman, section 9): detected but unmatched keypoints of both
images matched plane by plane. Hypotheses are formed from a few seed matches; the state
predicts where each keypoint of image 1 must be in image 2, and the keypoint of image 2
inside the gate (the only one, or clearly the nearest) becomes a match and refines A."""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_equations import PointBatch, params_to_matrix
from explorer.kalman.batch_filter import innovation_cov, point_information_update, point_mahalanobis, state_covariance
from explorer.planar.growth_events import Event
from explorer.planar.growth_hypothesis import GrowthRun
from explorer.planar.growth_seeds import by_distance, chunks, seed_indices, seed_state


def predict(a, S, X1, lam):
    """Predicted points A x1 (K, 2) of image 2 and their covariance (K, 2, 2) (state and
    both images' noise, eq. 28): the innovation covariance of eq. (17) at x2 = the
    prediction, divided by w^2 (w = a3 . m1)."""
    A = params_to_matrix(a)
    h = X1 @ A[:, :2].T + A[:, 2]
    w = h[:, 2]
    p = h[:, :2] / w[:, None]
    b = PointBatch(X1, p, lam)
    return p, innovation_cov(b.M, b.noise_cov(a), S) / (w**2)[:, None, None]


def nearest_unique(pk, pj, d, gate, ambiguity):
    """Of candidate pairs (pk, pj) with distances d, per pk the nearest pj inside the gate
    and below ``ambiguity`` times the second's distance: (K, 3) rows (pk, pj, d), then one
    claim per pj (the nearest)."""
    order = np.lexsort((d, pk))
    pk, pj, d = pk[order], pj[order], d[order]
    first = np.flatnonzero(np.r_[True, pk[1:] != pk[:-1]])
    nxt = np.minimum(first + 1, len(pk) - 1)
    d2 = np.where((first + 1 < len(pk)) & (pk[nxt] == pk[first]), d[nxt], np.inf)
    good = (d[first] < gate) & (d[first] < ambiguity * d2)
    out = np.c_[pk[first[good]], pj[first[good]], d[first[good]]]
    if len(out) == 0:
        return out
    out = out[np.lexsort((out[:, 2], out[:, 1]))]
    return out[np.r_[True, out[1:, 1] != out[:-1, 1]]]


def match_pass(a, P, K1n, K2n, cand1, free2, lam, gate, ambiguity, tree):
    """Prediction and verification for the keypoints ``cand1`` of image 1: (i, j, d) rows of
    the accepted pairs: the keypoint j of image 2 inside the gate of i's prediction that is
    the only one, or nearer than ``ambiguity`` times the second; one claim per j."""
    S = state_covariance(P)
    if len(cand1) == 0:
        return np.zeros((0, 3))
    p, Q = predict(a, S, K1n[cand1], lam)
    radius = np.sqrt(gate * np.linalg.eigvalsh(Q)[:, -1])
    ok = np.isfinite(radius) & np.all(np.isfinite(p), axis=1) & (radius < 1.0)  # < half the normalized image
    if not np.any(ok):
        return np.zeros((0, 3))
    lists = tree.query_ball_point(p[ok], radius[ok])
    counts = np.array([len(x) for x in lists])
    if counts.sum() == 0:
        return np.zeros((0, 3))
    pk = np.repeat(np.flatnonzero(ok), counts)
    pj = np.concatenate([np.asarray(x, int) for x in lists if len(x)])
    keep = free2[pj]
    pk, pj = pk[keep], pj[keep]
    if len(pk) == 0:
        return np.zeros((0, 3))
    d = point_mahalanobis(a, S, K1n[cand1[pk]], K2n[pj], lam)
    out = nearest_unique(pk, pj, d, gate, ambiguity)
    if len(out):
        out[:, 0] = cand1[out[:, 0].astype(int)]
    return out


def _grow_matches(a, P, K1n, K2n, free1, free2, centre, lam, run: GrowthRun, tree, hyp, label):
    """Grow one hypothesis (a, P) over the free keypoints (``free1``, ``free2`` (N1,), (N2,)
    bool, updated in place; ``lam`` (4,) the variances), nearest to ``centre`` first, pass after
    pass until one adds nothing, then re-test every pair against the final state. Returns
    (a, P, rows (M, 3) of (keypoint of image 1, keypoint of image 2, distance))."""
    events, got = run.events, []
    for p in range(run.max_passes):
        added = 0
        cand = by_distance(K1n, np.flatnonzero(free1), centre)
        for sl in chunks(len(cand)):
            c = cand[sl][free1[cand[sl]]]
            acc = match_pass(a, P, K1n, K2n, c, free2, lam, run.gate, run.ambiguity, tree)
            if len(acc) == 0:
                continue
            i, j = acc[:, 0].astype(int), acc[:, 1].astype(int)
            events.extend(
                Event("accept", hyp, label, {"index": int(ii), "match": int(jj), "distance": float(dd)})
                for ii, jj, dd in acc
            )
            free1[i], free2[j] = False, False
            got.append(acc)
            added += len(acc)
            a, P = point_information_update(a, P, K1n[i], K2n[j], lam)
        events.append(Event("pass", hyp, label, {"pass": p, "accepted": added, "gate": run.gate}))
        if added == 0:
            break
    got = np.concatenate(got) if got else np.zeros((0, 3))
    if len(got) >= 4:  # re-test every pair against the final state, as in grouping mode
        i, j = got[:, 0].astype(int), got[:, 1].astype(int)
        d = point_mahalanobis(a, state_covariance(P), K1n[i], K2n[j], lam)
        bad = d >= run.gate
        events.extend(
            Event(
                "reject",
                hyp,
                label,
                {"index": int(ii), "match": int(jj), "distance": float(dd), "stage": "verification"},
            )
            for ii, jj, dd in zip(i[bad], j[bad], d[bad], strict=True)
        )
        got = got[~bad]
    return a, P, got


def match(k1, k2, s1, s2, frames, run: GrowthRun):
    """Matching mode on keypoints k1 (N1, 2), k2 (N2, 2) with seed matches s1, s2 (S, 2), all
    in pixels. Returns (rows (M, 3) of (keypoint of image 1, keypoint of image 2, plane),
    planes, hypotheses tried); each plane's ``members`` index the rows."""
    from scipy.spatial import cKDTree

    K1n, K2n, S1n, S2n = frames.n1(k1), frames.n2(k2), frames.n1(s1), frames.n2(s2)
    tree = cKDTree(K2n)
    used1, used2 = np.zeros(len(k1), bool), np.zeros(len(k2), bool)
    found, planes, hyp = [], [], 0
    while len(planes) < run.max_planes:
        best, label = None, len(planes) + 1
        for _ in range(run.hypotheses):
            run.control.step(hyp)
            hyp += 1
            seed = seed_indices(run.rng, S1n)
            state = None if seed is None else seed_state(S1n[seed], S2n[seed], frames.lam)
            if state is None:
                continue
            run.events.append(Event("hypothesis", hyp, label, {"seed": seed, "A": frames.pixel_H(state[0])}))
            centre = S1n[seed].mean(axis=0)
            a, P, got = _grow_matches(*state, K1n, K2n, ~used1, ~used2, centre, frames.lam, run, tree, hyp, label)
            if len(got) < run.min_support:
                run.events.append(
                    Event("abandon", hyp, 0, {"reason": f"only {len(got)} matches (< {run.min_support})"})
                )
                continue
            if best is None or len(got) > len(best[2]):
                best = (a, P, got, hyp)
        if best is None:
            break
        a, P, got, h = best
        i, j = got[:, 0].astype(int), got[:, 1].astype(int)
        used1[i], used2[j] = True, True
        offset = sum(len(f) for f in found)
        rows = np.arange(offset, offset + len(i))
        found.append(np.c_[i, j, np.full(len(i), label)])
        planes.append(frames.plane(label, a, P, rows))
        run.states.append((label, h, (a, P)))
        run.events.append(
            Event("plane", h, label, {"members": rows, "keypoints1": i, "keypoints2": j, "A": planes[-1].H})
        )
    m = np.concatenate(found) if found else np.zeros((0, 3), int)
    return m, planes, hyp
