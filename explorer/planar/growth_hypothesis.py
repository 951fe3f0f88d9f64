"""Growing one hypothesis by prediction and verification (Faugeras & Lustman, section 9).

A hypothesis' Kalman state predicts every match of the pool, nearest first: a match
inside the Mahalanobis gate (eqs. 28-29) is accepted and refines the state (eq. 26), pass
after pass until none is added; the matches accepted while the gate was wide are then
re-tested against the final state (verification). Each step is recorded as an event.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.kalman.batch_filter import information_update, state_covariance
from explorer.planar.growth_events import Event
from explorer.planar.growth_regrow import robust_state
from explorer.planar.growth_seeds import by_distance, chunks, seed_indices, seed_state
from explorer.progress import Control


@dataclass
class GrowthRun:
    """The settings and the event log shared by the steps of one run: ``gate`` the
    chi-square threshold of eq. (29), ``min_support`` matches a plane needs, ``max_planes``,
    ``hypotheses`` tries per plane, ``max_passes`` per hypothesis, ``ambiguity`` (matching
    mode), ``record`` (keep rejected candidates), ``rng``, ``control`` (progress, cancel),
    ``events``, the grown ``states`` (label, hypothesis, (a, P)), the first plane's
    ``prior`` (a, P) in the normalized frames, and ``regrow``: re-estimate each grown
    hypothesis robustly and grow it again before its verification, and ``label_cost`` of the
    energy (both for grouping="energy"; None for the greedy extraction), and ``noise`` the
    :class:`~explorer.planar.growth_noise.NoiseModel` of the energy's data costs, and
    ``epipolar``: the energy's rounds under the first two planes' epipole."""

    gate: float
    min_support: int
    max_planes: int
    hypotheses: int
    max_passes: int
    ambiguity: float
    record: bool
    rng: np.random.Generator
    control: Control
    events: list
    states: list = field(default_factory=list)
    prior: tuple | None = None
    regrow: bool = False
    label_cost: float | None = None
    noise: object = None
    epipolar: bool = False


def _accept_event(st, i, d, hyp, plane):
    return Event(
        "accept", hyp, plane, {"index": int(i), "distance": float(d), "kind": "segment" if st.kind[i] else "point"}
    )


def _pixel_state(st, a, P) -> dict:
    """The state that gates a pass's first chunk, in pixels: ``H_start`` (3, 3, unit norm) and
    ``H_cov_start`` (9, 9), so that a view can draw the filter's own gates (eq. 28)."""
    return {"H_start": st.frames.pixel_H(a), "H_cov_start": st.frames.pixel_H_cov(a, state_covariance(P))}


def grow(a, P, st, pool, run: GrowthRun, hyp, plane, centre):
    """Grow one hypothesis (a, P) over the matches ``pool`` (indices into the
    :class:`~explorer.planar.growth_store.MatchStore` ``st``), nearest to ``centre`` (2,)
    first: each chunk of candidates is gated with the current state (eqs. 28-29) and the
    accepted ones update it (eq. 26) before the next, farther chunk. Passes repeat over what
    is left until one adds nothing. With ``run.regrow`` the accepted set is then re-estimated
    robustly (:func:`explorer.planar.growth_regrow.robust_state`) and grown again from that
    clean state (a ``regrow`` event). Then :func:`verify`. Returns (a, P, support indices)."""
    support = np.zeros(len(st), bool)
    order = by_distance(st.pos, pool, centre)  # a stable order: each pass keeps what is left of it
    a, P = _passes(a, P, st, order, support, run, hyp, plane)
    if run.regrow:
        accepted = np.flatnonzero(support)
        clean = robust_state(st, accepted, run.gate, run.rng)
        if clean is not None:
            a, P, inl = clean
            support[:] = False
            support[inl] = True
            data = {"accepted": len(accepted), "inliers": len(inl), "dropped": np.setdiff1d(accepted, inl)}
            run.events.append(Event("regrow", hyp, plane, {**data, "A": st.frames.pixel_H(a)}))
            a, P = _passes(a, P, st, order, support, run, hyp, plane)
    return verify(a, P, st, support, run, hyp, plane)


def _passes(a, P, st, order, support, run: GrowthRun, hyp, plane):
    """The prediction passes of :func:`grow` over ``order`` (candidates, nearest first) from
    the state (a, P), marking the accepted matches in ``support`` (K,) bool in place, until a
    pass adds nothing. Returns the final (a, P)."""
    for p in range(run.max_passes):
        cand = order[~support[order]]
        added, rej, rej_d, end, moved = 0, [], [], 0, True
        start = _pixel_state(st, a, P) if run.record else {}
        for sl in chunks(len(cand)):
            c = cand[sl]
            if sl.stop > end:  # at the state that gates the chunk (reused by its update) ...
                at, end = sl.start, (sl.stop if moved else len(cand))  # ... which holds for the rest until one accepts
                lin = st.predicted(a, P, cand[at:end])
            f, W, d = (x[sl.start - at : sl.stop - at] for x in lin)
            ok = d < run.gate
            moved = bool(np.any(ok))
            run.events.extend(_accept_event(st, i, di, hyp, plane) for i, di in zip(c[ok], d[ok], strict=True))
            if run.record:
                near = ~ok & (d < 4 * run.gate)
                rej.append(c[near])
                rej_d.append(d[near])
            if moved:
                support[c[ok]] = True
                added += int(ok.sum())
                a, P = information_update(a, P, f[ok], st.jacobian(c[ok]), W[ok])
                end = 0
        data = {"candidates": len(cand), "accepted": added, "gate": run.gate, "pass": p, **start}
        if run.record and rej:
            data.update(rejected=np.concatenate(rej), rejected_distance=np.concatenate(rej_d))
        run.events.append(Event("pass", hyp, plane, data))
        if added == 0:
            break
    return a, P


def verify(a, P, st, support, run: GrowthRun, hyp, plane, rounds=3):
    """Re-test every accepted match (``support`` (K,) bool) against the final state (matches
    accepted early, while the gate was wide, may not fit the plane the others define) and
    refit A from those that do, until none is dropped. Returns (a, P, support indices)."""
    sup = np.flatnonzero(support)
    for _ in range(rounds):
        if len(sup) < 4:
            break
        d = st.distances(a, P, sup)
        bad = d >= run.gate
        if not np.any(bad):
            break
        run.events.extend(
            Event("reject", hyp, plane, {"index": int(i), "distance": float(di), "stage": "verification"})
            for i, di in zip(sup[bad], d[bad], strict=True)
        )
        sup = sup[~bad]
        a, P = st.refit(a, sup)  # refit, then relinearized at the refit
    return a, P, sup


def try_hypothesis(st, pool, run: GrowthRun, hyp, label, seed_pool=None):
    """Form one hypothesis from four neighbouring point matches of ``seed_pool`` (the pool
    when None) and grow it over the pool; returns (a, P, support) or None (the events say why)."""
    seed_pool = pool if seed_pool is None else seed_pool
    points = seed_pool[st.kind[seed_pool] == 0]
    seed = seed_indices(run.rng, st.pos[points])
    if seed is None:
        return None
    seed = points[seed]
    prior = run.prior if label == 1 else None
    state = seed_state(st.points.X1[seed], st.points.X2[seed], st.frames.lam, prior)
    if state is None:
        run.events.append(Event("abandon", hyp, 0, {"reason": "degenerate seed", "seed": seed}))
        return None
    run.events.append(Event("hypothesis", hyp, label, {"seed": seed, "A": st.frames.pixel_H(state[0])}))
    try:
        a, P, sup = grow(*state, st, pool, run, hyp, label, st.pos[seed].mean(axis=0))
    except np.linalg.LinAlgError:
        run.events.append(Event("abandon", hyp, 0, {"reason": "numerically degenerate state"}))
        return None
    if len(sup) < run.min_support:
        run.events.append(Event("abandon", hyp, 0, {"reason": f"only {len(sup)} matches (< {run.min_support})"}))
        return None
    run.events.append(Event("candidate", hyp, label, {"support": len(sup)}))
    return a, P, sup
