"""When and how the app re-estimates F or H (issue 14: the controller keeps the actions, this
keeps the estimate's bookkeeping): the key of the matches and settings the current result
was fitted to (no refit when nothing changed), the package's call, and, in a kernel, robust
estimates of F run as jobs (progress bar, Cancel; a newer edit cancels and starts again).
"""

from __future__ import annotations

import numpy as np

import explorer
from explorer.app import jobs as jobs_module
from explorer.failure import EstimationFailure
from explorer.progress import Cancelled

#: The robust F methods that can take seconds: run as a job in a kernel.
BACKGROUND_METHODS = frozenset({"lmeds", "ransac", "msac", "lo_ransac", "usac", "reprojection", "m_estimator"})
_FIT_KEYS = ("x1", "x2", "s1", "s2", "model", "method", "options")


class Estimation:
    """The estimate of one controller's state.

    controller : the :class:`~explorer.app.controller.Controller`; its ``state`` (read),
        ``jobs`` (the job runner, or None), ``report`` (unexpected exceptions),
        ``apply_result`` (shows a result) and ``_notify`` (redraws) are used.
    """

    def __init__(self, controller):
        self.controller = controller
        self.key = None  # the fitted key (see current_key); None: refit next time
        self._rerun = False

    def forget(self) -> None:
        """The next :meth:`run` fits again even if nothing changed (a new pair)."""
        self.key = None

    def current_key(self) -> tuple:
        """What a result depends on: the arrays by identity (they are read-only: a change is a
        new array; holding them here keeps their ids from being reused), settings by value."""
        st = self.controller.state
        keys = _FIT_KEYS if st.model == "homography" else tuple(k for k in _FIT_KEYS if k not in ("s1", "s2"))
        return tuple(getattr(st, k) if k in ("x1", "x2", "s1", "s2") else repr(getattr(st, k)) for k in keys)

    def is_current(self, key=None) -> bool:
        """Whether the fitted key is ``key`` (default: the state's current key)."""
        key = self.current_key() if key is None else key
        old = self.key
        return (
            old is not None
            and len(old) == len(key)
            and all(a is b if isinstance(b, np.ndarray) else a == b for a, b in zip(old, key))
        )

    def run(self, *, force: bool = True):
        """Fit now (unless ``force`` is False and nothing changed) and show the result; returns
        the state's result."""
        key = self.current_key()
        if not force and self.is_current(key):
            return self.controller.state.result
        self.key = key
        return self.controller.apply_result(self.fit())

    def fit(self, progress=None, cancel=None):
        """The estimate of the current matches and settings (the package's call, ``rng=0``),
        or the failure a caller's mistake (too few matches, a bad option) gives."""
        c = self.controller
        st = c.state
        try:
            if st.model == "homography":
                kw = {"lines1": st.s1, "lines2": st.s2} if st.n_segments else {}
                x1, x2 = (st.x1, st.x2) if st.n_matches else (None, None)
                return explorer.estimate_homography(x1, x2, method=st.method, rng=0, **kw, **st.options)
            extra = {} if progress is None else {"progress": progress, "cancel": cancel}
            return explorer.estimate_fundamental(st.x1, st.x2, st.method, rng=0, **st.options, **extra)
        except ValueError as exc:  # the caller's mistake: the estimators validate their options
            return EstimationFailure(st.method, str(exc))
        except Cancelled:
            raise  # the job runner says how far it got
        except Exception as exc:  # a bug: shown as an error with its traceback, not as quiet text
            return EstimationFailure(st.method, c.report(f"estimate ({st.method})", exc))

    def after_edit(self) -> None:
        """The re-estimate of an edit: as a job where :meth:`in_background` takes it, else here
        (the views redraw when the result changed)."""
        if self.in_background():
            return
        before = self.controller.state.result
        if self.run(force=False) is not before:
            self.controller._notify()

    def in_background(self) -> bool:
        """In a kernel, a robust estimate of F (LMedS, RANSAC, ... with many samples can take
        seconds) runs as a job of the controller's ``jobs``: progress bar, Cancel, the UI stays
        live. A newer edit cancels the running estimate and starts again when it has stopped.
        Returns False when the estimate should run here and now instead."""
        c = self.controller
        st, jobs = c.state, c.jobs
        if (
            jobs is None
            or st.model != "fundamental"
            or st.method not in BACKGROUND_METHODS
            or jobs_module.kernel_loop() is None
        ):
            return False
        if jobs.running:
            if jobs.name != "estimate":
                return False  # another long job holds the worker: estimate here
            self._rerun = True
            jobs.cancel()
            return True
        key = self.current_key()
        if self.is_current(key):
            return True
        self.key, self._rerun = key, False

        def done(result):
            if self._rerun:  # the matches changed while it ran: start again on the new ones
                self.key = None
                self.after_edit()
            elif self.is_current():
                c.apply_result(result)
                c._notify()

        return jobs.start("estimate", lambda progress, cancel: self.fit(progress, cancel), done)
