"""Grouping mode (Faugeras & Lustman, section 9): tentative matches, outliers included,
split into planes by greedy extraction -- of ``hypotheses`` grown hypotheses the one with
the largest support becomes a plane, its matches leave the pool, and the search goes on for
the next plane."""

from __future__ import annotations

import numpy as np

from explorer.planar.growth_events import Event
from explorer.planar.growth_hypothesis import GrowthRun, try_hypothesis


def group(st, frames, run: GrowthRun):
    """Planes of the matches of the :class:`~explorer.planar.growth_store.MatchStore` ``st``.
    Returns (labels (K,) over points then segments, 0 = no plane; planes; hypotheses tried)."""
    labels = np.zeros(len(st), int)
    planes, hyp = [], 0
    while len(planes) < run.max_planes:
        pool = np.flatnonzero(labels == 0)
        if len(pool) < max(run.min_support, 4) or np.count_nonzero(st.kind[pool] == 0) < 4:
            break
        best = None
        for _ in range(run.hypotheses):
            run.control.step(hyp)
            hyp += 1
            out = try_hypothesis(st, pool, run, hyp, len(planes) + 1)
            if out is not None and (best is None or len(out[2]) > len(best[2])):
                best = (*out, hyp)
        if best is None:
            break
        a, P, sup, h = best
        label = len(planes) + 1
        labels[sup] = label
        planes.append(frames.plane(label, a, P, sup))
        run.events.append(Event("plane", h, label, {"members": sup, "A": planes[-1].H}))
    return labels, planes, hyp
