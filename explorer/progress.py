"""Progress reporting and cancellation for long computations, without dependencies.

Long loops in the core (LMedS with many subsamples, RANSAC, Monte Carlo covariance,
Laveau's distance) take ``progress`` -- a callable ``progress(done, total)`` -- and
``cancel`` -- a callable returning True, or any object with ``is_set()`` such as a
``threading.Event`` -- and check them between batches. The command line passes a tqdm
bar (:func:`explorer.cli.tqdm_progress`), the app a widget.
"""

from __future__ import annotations


class Cancelled(Exception):
    """Raised inside a loop when its ``cancel`` signal is set; callers turn it into a
    failure object saying how far the work got."""


class Control:
    """Bundles ``progress`` and ``cancel`` for a loop of ``total`` steps."""

    def __init__(self, progress=None, cancel=None, total: int = 0):
        if progress is not None and not callable(progress):
            raise ValueError(f"progress must be callable(done, total), got {progress!r}")
        if cancel is not None and not (callable(cancel) or hasattr(cancel, "is_set")):
            raise ValueError(f"cancel must be callable or have is_set(), got {cancel!r}")
        self.progress, self.cancel, self.total = progress, cancel, total

    def cancelled(self) -> bool:
        """Whether the caller asked to stop."""
        if self.cancel is None:
            return False
        return bool(self.cancel.is_set() if hasattr(self.cancel, "is_set") else self.cancel())

    def step(self, done: int) -> None:
        """Report ``done`` of ``total`` and raise :class:`Cancelled` if asked to stop."""
        if self.progress is not None:
            self.progress(done, self.total)
        if self.cancelled():
            raise Cancelled(f"cancelled after {done} of {self.total}")
