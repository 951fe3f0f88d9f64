"""The event history of a plane growing (Faugeras & Lustman, section 9), and its replay.

Every step of :func:`explorer.planar.grow_planes` is an :class:`Event`: a hypothesis formed,
a prediction pass, a match accepted (or rejected in the verification) with its Mahalanobis
distance (eq. 28), a candidate, a plane accepted or a hypothesis abandoned. The app's planes
view and the notebook figures play the history back through :func:`replay`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Event:
    """One step: ``kind`` in {'hypothesis', 'pass', 'accept', 'reject', 'candidate', 'plane',
    'abandon'} and, with ``grouping="energy"``, 'regrow', 'degenerate', 'assignment' and
    'refit', 'stop'; ``hypothesis`` its id; ``plane`` the plane label when one is being grown or
    accepted; ``data``: the step's numbers (indices, Mahalanobis distances, A, predictions ...).

    The energy grouping's kinds (:mod:`explorer.planar.growth_pool`):

    * ``regrow``: the hypothesis' accepted set re-estimated robustly before its verification
      (``accepted`` and ``inliers`` counts, ``dropped`` indices, the clean ``A``); its growth
      then goes on from that state (more ``pass`` and ``accept`` events).
    * ``degenerate``: a grown state rejected for its ill-conditioned information matrix
      (``condition``, ``support``).
    * ``assignment``: a labelling of least energy over the proposals (``stage`` 'round k' or
      'refit k', ``labels`` (K,) into ``proposals`` -- the hypotheses' ids, label 0 none --,
      ``energy`` and its ``data``, ``smoothness`` and ``label_cost`` terms).
    * ``refit``: a chosen plane's filter refitted on its ``members`` (its new ``A``).
    * ``stop``: the end of a round of hypotheses (:mod:`explorer.planar.growth_stopping`):
      ``round``, hypotheses ``tried`` of the ``cap``, the ``probability`` that one seeds a plane
      of the label cost's matches, the count ``needed`` for 99 % and the ``purity`` measured.
    """

    kind: str
    hypothesis: int
    plane: int
    data: dict = field(default_factory=dict)


def replay(events, n_points: int, n_lines: int = 0) -> dict:
    """The state after ``events`` (a prefix of a run's history): current labels of the
    ``n_points`` point matches and the ``n_lines`` segment matches (indices in events run over
    the points, then the segments), the hypothesis being grown (id, support so far, its A)
    and the planes accepted so far (after an ``assignment``, its labelling's columns; the
    ``plane`` events that follow it number the planes afresh, by size)."""
    labels = np.zeros(n_points + n_lines, int)
    support, hyp, A, planes, assigned = [], None, None, [], False
    for ev in events:
        if ev.kind == "hypothesis":
            hyp, support, A = ev.hypothesis, [], ev.data["A"]
        elif ev.kind == "accept":
            support.append(ev.data["index"])
        elif ev.kind == "pass" and "A" in ev.data:
            A = ev.data["A"]
        elif ev.kind == "assignment":
            labels[:] = ev.data["labels"]
            planes, support, hyp, assigned = list(range(1, len(ev.data["proposals"]) + 1)), [], None, True
        elif ev.kind == "plane":
            if assigned:
                labels[:], planes, assigned = 0, [], False
            labels[np.asarray(ev.data["members"], int)] = ev.plane
            planes.append(ev.plane)
            support, hyp = [], None
        elif ev.kind == "regrow":
            drop = set(np.asarray(ev.data["dropped"], int).tolist())
            support, A = [i for i in support if i not in drop], ev.data["A"]
        elif ev.kind in ("abandon", "degenerate", "stop"):
            support, hyp = [], None
        elif ev.kind == "reject" and ev.data.get("stage") == "verification" and ev.data["index"] in support:
            support.remove(ev.data["index"])
    return {
        "labels": labels[:n_points],
        "line_labels": labels[n_points:],
        "hypothesis": hyp,
        "support": np.array(support, int),
        "A": A,
        "planes": planes,
    }
