"""Grouping by a proposal pool and a global energy (issue 12, findings 1-3).

Rounds of ``hypotheses`` grown hypotheses, each seeded among the matches the current
labelling leaves on no plane and grown over all the matches (with the robust re-growth of
:mod:`explorer.planar.growth_regrow`), feed a pool of proposals; after each round the
planes are the labelling of least energy (:mod:`explorer.planar.growth_energy`) over the
whole pool, and the rounds stop when two in a row lower it no further. Then re-assignment and
refit alternate: each chosen plane's filter is refitted on its matches (a new proposal)
and the labelling minimised again, until it is stable. Every residual is the measurement
noise's alone (finding 3), and a proposal whose information matrix is ill-conditioned is
rejected (a ``degenerate`` event): a state fitted to outliers spread at random can be
nearly singular, and then predicts nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.planar import growth_noise
from explorer.planar.growth_energy import POTTS_WEIGHT, minimise, neighbour_graph
from explorer.planar.growth_epipolar import epipolar_proposal, epipole
from explorer.planar.growth_events import Event
from explorer.planar.growth_hypothesis import GrowthRun, try_hypothesis
from explorer.planar.growth_stopping import SeedingOdds, trials_needed

# A normal-equations matrix whose condition exceeds 1 / sqrt(machine epsilon) has lost half
# the digits of its solution (its design matrix's condition being the square root): the
# state is then fixed by rounding as much as by the data.
MAX_CONDITION = 1.0 / np.sqrt(np.finfo(float).eps)
_REFITS = 3
# Rounds in a row that lower the energy no further before the search stops: a round of
# ``hypotheses`` can miss a small plane seeded among many outliers (the finding 5: a
# fixed budget), and the next round draws again from what is left unexplained.
_PATIENCE = 2


@dataclass
class Pool:
    """The proposals: states (a, P), their hypotheses' ids and D (L, K), their data costs
    (rows of a buffer that doubles when full: adding a proposal does not copy the others)."""

    k: int
    states: list = field(default_factory=list)
    ids: list = field(default_factory=list)
    _buf: np.ndarray = None

    def __post_init__(self):
        self._buf = np.zeros((16, self.k))

    @property
    def D(self) -> np.ndarray:
        """(L, K) the data costs of the L proposals (a view)."""
        return self._buf[: len(self.states)]

    def add(self, st, a, P, hyp, noise):
        """Add the proposal (a, P) of hypothesis ``hyp``, its data costs by the
        :class:`~explorer.planar.growth_noise.NoiseModel` ``noise``; returns its index."""
        row = len(self.states)
        if row == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[row] = noise.costs(st.noise_distances(a, np.arange(self.k)))
        self.states.append((a, P))
        self.ids.append(hyp)
        return row


def well_conditioned(P) -> tuple:
    """(ok, condition number) of an information matrix P (8, 8)."""
    cond = float(np.linalg.cond(P))
    return bool(np.isfinite(cond) and cond < MAX_CONDITION), cond


def group_energy(st, frames, run: GrowthRun, label_cost: float, potts: float = POTTS_WEIGHT, wide=None):
    """Planes of the matches of the :class:`~explorer.planar.growth_store.MatchStore` ``st``
    by the energy with label cost ``label_cost`` and Potts weight ``potts``. ``wide``: the
    same matches at the noise sigma_max (a marginalised run), which grows the hypotheses of
    a round that follows one that lowered the energy no further (a plane noisier than the
    filter's sigma cannot grow under its gate). Returns (labels (K,) over points then
    segments, 0 = no plane; planes; hypotheses tried)."""
    k = len(st)
    pool, graph, everything = Pool(k), neighbour_graph(st.pos), np.arange(k)
    chosen, labels, best, hyp, idle = [], np.zeros(k, int), (float(k), float(k), 0.0, 0.0), 0, 0
    grower, purity = st, (0.0, 0)
    for r in range(run.max_planes + _PATIENCE - 1):
        seeds = everything[labels == 0]
        if np.count_nonzero(st.kind[seeds] == 0) < 4:
            break
        if idle and wide is not None and not (chosen and growth_noise.RESCUE_WITHOUT_PLANES_ONLY):
            grower = wide if grower is st else st  # the other noise after a round that lowered nothing
        added, hyp, purity = _round(st, grower, pool, run, hyp, r + 1, seeds, purity)
        out = minimise(pool.D, graph, potts, label_cost, run.max_planes) if added else None
        if out is not None:
            _assignment_event(run, hyp, f"round {r + 1}", out, pool)
        if out is None or out[2][0] >= best[0] - 1e-9:
            idle += 1
            if idle == _PATIENCE:
                break
            continue
        chosen, labels, best, idle = *out, 0
    if run.epipolar:
        chosen, labels, best, hyp = _epipolar_rounds(st, pool, graph, run, hyp, chosen, labels, best, potts, label_cost)
    chosen, labels = _alternate(st, pool, graph, run, hyp, chosen, labels, potts, label_cost)
    return (*_planes(frames, pool, run, chosen, labels), hyp)


def _round(st, grower, pool, run, hyp, label, seeds, purity):
    """One round: hypotheses seeded in ``seeds`` until a plane of ``run.min_support`` matches
    not yet found would have been seeded with probability ``STOP_CONFIDENCE``, at most
    ``run.hypotheses`` (:mod:`explorer.planar.growth_stopping`: the local purity of the round's
    supports, ``purity`` the previous round's, (sum, count)); a ``stop`` event says when and
    why. Returns (proposals added to the pool, hypotheses tried so far, the round's purity)."""
    points = seeds[st.kind[seeds] == 0]
    odds, measured = SeedingOdds(st.pos[points], points, len(st)), (0.0, 0)
    added, p, needed = 0, 0.0, float("inf")
    for t in range(run.hypotheses):
        run.control.step(min(hyp, run.control.total))
        hyp += 1
        sup = _propose(st, grower, pool, run, hyp, label, seeds)
        if sup is not None:
            added += 1
            measured = tuple(np.add(measured, odds.purity(sup)))
        ways, count = measured if measured[1] else purity
        if count:
            p = min(1.0, run.min_support / max(odds.n, 1) * ways / count)
            needed = trials_needed(p)
        if t + 1 >= needed:
            break
    data = {"round": label, "tried": t + 1, "cap": run.hypotheses, "probability": p, "needed": needed}
    data["purity"] = measured[0] / measured[1] if measured[1] else None
    run.events.append(Event("stop", hyp, 0, data))
    return added, hyp, (measured if measured[1] else purity)


def _propose(st, grower, pool, run, hyp, label, seeds):
    """Grow one hypothesis seeded in ``seeds`` over every match of the store ``grower`` (``st``
    or its copy at another noise); its support (indices) if it joined the pool (its costs from
    ``st``), else None."""
    out = try_hypothesis(grower, np.arange(len(st)), run, hyp, label, seed_pool=seeds)
    if out is None:
        return None
    a, P, sup = out
    ok, cond = well_conditioned(P)
    if not ok:
        run.events.append(Event("degenerate", hyp, 0, {"condition": cond, "support": len(sup)}))
        return None
    pool.add(st, a, P, hyp, run.noise)
    return sup


def _epipolar_rounds(st, pool, graph, run, hyp, chosen, labels, best, potts, label_cost):
    """Rounds of ``hypotheses`` 3-match proposals under the epipole of the two largest planes
    (:mod:`explorer.planar.growth_epipolar`), seeded among the matches on no plane, while a
    round lowers the energy. Returns (chosen, labels, energy terms, hypotheses tried)."""
    while len(chosen) >= 2:
        sizes = np.bincount(labels, minlength=len(chosen) + 1)[1:]
        j1, j2 = np.argsort(sizes, kind="stable")[::-1][:2]
        a1 = pool.states[chosen[j1]][0]
        e2 = epipole(a1, pool.states[chosen[j2]][0])
        seeds = np.flatnonzero(labels == 0)
        if e2 is None or np.count_nonzero(st.kind[seeds] == 0) < 3:
            break
        added = 0
        for _ in range(run.hypotheses):
            hyp += 1
            out = epipolar_proposal(st, a1, e2, seeds, run.gate, run.rng)
            if out is not None and well_conditioned(out[1])[0]:
                pool.add(st, out[0], out[1], hyp, run.noise)
                added += 1
        out = minimise(pool.D, graph, potts, label_cost, run.max_planes) if added else None
        if out is None or out[2][0] >= best[0] - 1e-9:
            break
        _assignment_event(run, hyp, "epipolar", out, pool)
        chosen, labels, best = out
    return chosen, labels, best, hyp


def _alternate(st, pool, graph, run, hyp, chosen, labels, potts, label_cost):
    """Refit each chosen plane on its matches and minimise again, until the labels settle."""
    for it in range(_REFITS):
        chosen = list(chosen)
        for j, p in enumerate(chosen):
            members = _members(pool, chosen, labels, j)
            if np.count_nonzero(st.kind[members] == 0) < 4:
                continue
            a, P = st.refit(pool.states[p][0], members)
            ok, cond = well_conditioned(P)
            if not ok:
                run.events.append(Event("degenerate", pool.ids[p], j + 1, {"condition": cond, "support": len(members)}))
                continue
            chosen[j] = pool.add(st, a, P, pool.ids[p], run.noise)
            run.events.append(Event("refit", pool.ids[p], j + 1, {"members": members, "A": st.frames.pixel_H(a)}))
        out = minimise(pool.D, graph, potts, label_cost, run.max_planes, chosen=chosen, labels=labels)
        _assignment_event(run, hyp, f"refit {it + 1}", out, pool)
        settled = np.array_equal(out[1], labels)
        chosen, labels = out[0], out[1]
        if settled:
            break
    return chosen, labels


def _members(pool, chosen, labels, j):
    """The matches labelled with column j + 1 that are inside the gate of its proposal (the
    Potts term may label a match off every plane like its neighbours: the truncated cost
    does not tell the labels apart there, and the verification keeps it on no plane)."""
    return np.flatnonzero((labels == j + 1) & (pool.D[chosen[j]] < 1.0))


def _assignment_event(run, hyp, stage, out, pool):
    chosen, labels, (total, data, smooth, planes) = out
    run.events.append(
        Event(
            "assignment",
            hyp,
            0,
            {
                "stage": stage,
                "labels": labels.copy(),
                "proposals": [pool.ids[c] for c in chosen],
                "energy": total,
                "data": data,
                "smoothness": smooth,
                "label_cost": planes,
            },
        )
    )


def _planes(frames, pool, run, chosen, labels):
    """(labels, planes) with the chosen proposals as planes 1, 2, ... by size (their matches
    inside the gate; a plane left with fewer than 4 is dropped)."""
    kept = [_members(pool, chosen, labels, j) for j in range(len(chosen))]
    sizes = [len(m) for m in kept]
    order = [j for j in np.argsort(sizes, kind="stable")[::-1] if sizes[j] >= 4]
    out, planes = np.zeros(len(labels), int), []
    for new, j in enumerate(order, start=1):
        members = kept[j]
        out[members] = new
        a, P = pool.states[chosen[j]]
        planes.append(frames.plane(new, a, P, members))
        run.events.append(Event("plane", pool.ids[chosen[j]], new, {"members": members, "A": planes[-1].H}))
    return out, planes
