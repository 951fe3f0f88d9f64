"""The controller side of the app's comparison view (no widgets here).

:class:`MethodComparison` runs a chosen set of estimators of F (``explorer.FUNDAMENTAL_METHODS``
and ``explorer.ANCHOR_METHODS``) on the app's current matches through its
:class:`~explorer.app.jobs.JobRunner` (progress over the methods and Laveau's distances,
cancel), with :func:`explorer.comparison.compare_methods`, and keeps the review's Table 1 and
Table 2 as Markdown. When the pair has a reference F (ground truth, in the shown images' pixel
frame), its row comes first ("ground truth"): Delta F and the distances to it.

Table 1's RMS is over *all* the matches, outliers included (its column says so): for a
robust method it is far larger than the RMS over the method's inliers that the estimator
panel gives first (LMedS on the corridor: 0.2 px over its inliers, tens of pixels over all);
the estimator panel gives the RMS over all too, and the two agree (same matches, ``rng=0``,
the methods' default options).
"""

from __future__ import annotations

import traitlets

import explorer
from explorer.comparison import compare_methods, table1_markdown, table2_markdown
from explorer.failure import EstimationFailure

DEFAULT_METHODS = ("normalized", "nonlinear", "lmeds", "usac", "opencv_lmeds")
DEFAULT_SAMPLES = 50000
REFERENCE_NAME = "ground truth"
RMS_COLUMN = "RMS, all matches"  # Table 1's RMS column: over every match, outliers included


def comparable_methods() -> tuple:
    """The names a comparison can run: the review's methods, then the anchor libraries."""
    return tuple(explorer.FUNDAMENTAL_METHODS) + tuple(explorer.ANCHOR_METHODS)


def start_job(owner, name: str, work, on_done, running: str, wait: bool) -> bool:
    """Start ``work`` on ``owner.jobs`` with ``owner.status`` saying ``running`` (or why it
    could not start: another job runs); ``wait`` joins it (scripts, tests)."""
    owner.status = running
    ok = owner.jobs.start(name, work, on_done)
    if not ok:
        owner.status = owner.jobs.message
    elif wait:
        owner.jobs.wait()
    return ok


def rms_labelled(table1: str) -> str:
    """Table 1 (Markdown) with its RMS column named for the set it is over (:data:`RMS_COLUMN`)."""
    head, sep, rest = table1.partition("\n")
    return head.replace("| RMS |", f"| {RMS_COLUMN} |") + sep + rest


class MethodComparison(traitlets.HasTraits):
    """Traits: ``methods`` (the chosen names), ``n_samples`` (Laveau's N), ``result`` (a
    :class:`~explorer.comparison.Comparison` or None), ``table1``, ``table2`` (Markdown),
    ``status`` (what happened, or why not)."""

    methods = traitlets.List(list(DEFAULT_METHODS))
    n_samples = traitlets.Int(DEFAULT_SAMPLES)
    result = traitlets.Any(None)
    table1 = traitlets.Unicode("")
    table2 = traitlets.Unicode("")
    status = traitlets.Unicode("choose methods and press Compare")

    def __init__(self, controller, jobs, **kwargs):
        super().__init__(**kwargs)
        self.controller, self.jobs = controller, jobs

    def reference(self):
        """The pair's ground-truth F in the shown pixel frame, or None."""
        pair = self.controller.pair
        ref = getattr(pair, "reference", None) or {}
        return ref.get("F")

    def run(self, methods=None, *, n_samples=None, wait: bool = False) -> bool:
        """Compare ``methods`` (default: the chosen ones) on the current matches in a job;
        False (and a status) when it cannot start."""
        methods = list(self.methods if methods is None else methods)
        if n_samples is not None:
            self.n_samples = int(n_samples)
        known = comparable_methods()
        bad = [m for m in methods if m not in known]
        st = self.controller.state
        if bad:
            self.status = f"unknown methods {bad}; known: {list(known)}"
            return False
        if not methods:
            self.status = "choose at least one method"
            return False
        if st.n_matches < 8:
            self.status = f"{st.n_matches} matches: at least 8 are needed to compare estimators of F"
            return False
        if self.n_samples < 1:
            self.status = f"Laveau's samples must be >= 1, got {self.n_samples}"
            return False
        self.methods = methods
        x1, x2, size, ref, n = st.x1, st.x2, st.image_sizes, self.reference(), self.n_samples

        def work(progress, cancel):
            return compare_methods(
                x1,
                x2,
                methods,
                size,
                reference=ref,
                reference_name=REFERENCE_NAME,
                n_samples=n,
                rng=0,
                progress=progress,
                cancel=cancel,
            )

        return start_job(self, "compare", work, self._done, f"comparing {len(methods)} methods ...", wait)

    def _done(self, result) -> None:
        if isinstance(result, EstimationFailure):
            self.status = f"comparison stopped: {result.reason}; the tables are those of the last finished run"
            return
        with self.hold_trait_notifications():
            self.result = result
            self.table1, self.table2 = rms_labelled(table1_markdown(result)), table2_markdown(result)
        failed = [r.name for r in result.rows if r.F is None]
        gt = "against the pair's ground truth F" if result.reference else "no ground truth F for this pair"
        self.status = f"{len(result.rows)} rows ({gt}), Laveau's distance with {self.n_samples} samples" + (
            f"; failed: {', '.join(failed)}" if failed else ""
        )
