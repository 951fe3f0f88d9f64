"""Long work off the kernel's main thread, with progress and cancel (no widgets here).

LMedS with many samples, the Monte Carlo covariance, Laveau's distance with 50,000 samples,
plane growing on thousands of matches and a reconstruction take seconds; run in the kernel's
thread they would freeze the app. :class:`JobRunner` runs one job at a time in a worker
thread, passes it the package's ``progress(done, total)`` and ``cancel`` (a
``threading.Event``) conventions (:mod:`explorer.progress`), and hands the result to
``on_done`` on the kernel's event loop (in scripts and tests: in the worker, and
:meth:`JobRunner.wait` joins it). A panel shows the evented traits as a progress bar with a
Cancel button (:class:`explorer.app.job_bar.JobBar`). A job that raises, and an ``on_done``
that raises, are reported with their traceback (:attr:`JobRunner.report`: the app's error log,
:mod:`explorer.app.errors`), never lost in the worker thread or the event loop.
"""

from __future__ import annotations

import asyncio
import threading
import time
import traceback

import traitlets

from explorer.app import errors
from explorer.failure import EstimationFailure
from explorer.progress import Cancelled

PROGRESS_INTERVAL = 0.05  # s between two progress updates sent to the view


def kernel_loop():
    """The running event loop of an IPython kernel, or None (scripts, tests, other loops)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    ip = get_ipython()
    if ip is None or getattr(ip, "kernel", None) is None:
        return None
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


class JobRunner(traitlets.HasTraits):
    """One job at a time. Traits: ``name`` (the running job's, "" when idle), ``done`` and
    ``total`` (its progress), ``running`` (bool), ``message`` (how the last one ended)."""

    name = traitlets.Unicode("")
    done = traitlets.Int(0)
    total = traitlets.Int(0)
    running = traitlets.Bool(False)
    message = traitlets.Unicode("")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None
        self._last = 0.0
        self.report = None  # callable(where, exc): where exceptions are shown (the controller sets it)

    def start(self, name: str, work, on_done=None) -> bool:
        """Run ``work(progress, cancel)`` in a worker thread; ``on_done(result)`` gets its
        return value, or an :class:`~explorer.failure.EstimationFailure` when it was
        cancelled or raised. Returns False (and starts nothing) while another job runs."""
        if self.running:
            self.message = f"{self.name} is still running: cancel it first"
            return False
        loop = kernel_loop()
        self._cancel = threading.Event()
        self.name, self.done, self.total, self.running, self.message = name, 0, 0, True, f"{name} ..."

        def finish(result, error=None):
            self.running, self.name = False, ""
            if error is not None:
                self._report(name, error)
            if on_done is not None:
                try:
                    on_done(result)
                except Exception as exc:  # the view of a result must not fail silently either
                    self._report(f"{name} (showing its result)", exc)

        def run():
            t0, error = time.perf_counter(), None
            try:
                result = work(self._progress, self._cancel)
                if self._cancel.is_set() and not isinstance(result, EstimationFailure):
                    result = EstimationFailure(name, "cancelled")
                took = f"{time.perf_counter() - t0:.2f} s"
                self.message = f"{name}: cancelled after {took}" if self._cancel.is_set() else f"{name}: done in {took}"
            except Cancelled as exc:
                result = EstimationFailure(name, str(exc))
                self.message = f"{name}: {exc}"
            except Exception as exc:  # shown to the user, not lost in a thread
                result, error = EstimationFailure(name, f"{type(exc).__name__}: {exc}"), exc
                self.message = f"{name} failed: {type(exc).__name__}: {exc}"
            if loop is not None:
                loop.call_soon_threadsafe(finish, result, error)
            else:
                finish(result, error)

        self._thread = threading.Thread(target=run, name=f"explorer-{name}", daemon=True)
        self._thread.start()
        return True

    def _report(self, where: str, exc: BaseException) -> None:
        """Show ``exc`` through :attr:`report`, else in every live app's error log, else on
        stderr (a script without an app)."""
        if self.report is not None:
            self.report(where, exc)
        elif errors.report(where, exc) is None:
            traceback.print_exception(type(exc), exc, exc.__traceback__)

    def _progress(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if now - self._last >= PROGRESS_INTERVAL or done >= total:
            self._last = now
            self.total, self.done = int(total), int(done)

    def cancel(self) -> None:
        """Ask the running job to stop (it checks between batches)."""
        if self.running:
            self._cancel.set()
            self.message = f"cancelling {self.name} ..."

    def wait(self, timeout: float | None = None) -> None:
        """Join the worker (scripts and tests)."""
        if self._thread is not None:
            self._thread.join(timeout)
