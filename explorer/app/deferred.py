"""Calls deferred to the kernel's event loop: how an edit made on the canvas is redrawn
before its re-estimate and autosave run (issue 14: the controller keeps the actions, this
keeps the timing).

Inside :meth:`Deferred.deferring` (the canvas's event handlers), :meth:`Deferred.later`
schedules a call on the kernel's event loop, once per key (a newer call of the same key
replaces the pending one); outside it, or outside a kernel, the call runs at once, so a
script sees the new result as soon as an action returns.
"""

from __future__ import annotations

import contextlib

from explorer.app import errors
from explorer.app import jobs as jobs_module


class Deferred:
    """The pending calls of one controller.

    state : the app's :class:`~explorer.app.state.AppState` (a failure of a deferred call
        is reported to it: status line and error log, never the kernel's log).
    report : ``report(where, exc)``, how an exception raised inside :meth:`deferring` is
        shown (the controller's :meth:`~explorer.app.controller.Controller.report`).
    """

    def __init__(self, state, report):
        self.state = state
        self.report = report
        self.active = False  # inside deferring()
        self._pending: dict = {}

    def later(self, key: str, fn, delay: float) -> None:
        """Run ``fn()`` after ``delay`` s on the kernel's event loop, once per ``key``, inside
        :meth:`deferring`; at once otherwise, or outside a kernel."""
        loop = jobs_module.kernel_loop() if self.active else None
        if loop is None:
            fn()
            return
        self.cancel(key)

        def run():
            self._pending.pop(key, None)
            errors.guarded(fn, key, self.state)()  # a failure here must reach the user, not the kernel's log

        self._pending[key] = loop.call_later(delay, run)

    def cancel(self, key: str) -> bool:
        """Drop the pending call of ``key``; whether there was one."""
        handle = self._pending.pop(key, None)
        if handle is not None:
            handle.cancel()
        return handle is not None

    def run_now(self, key: str, fn) -> None:
        """If a call of ``key`` is pending, run ``fn()`` now instead of it."""
        if self.cancel(key):
            fn()

    @contextlib.contextmanager
    def deferring(self):
        """Within it, :meth:`later` defers to the kernel's event loop. An exception raised
        inside is reported (status line and error log), never lost in the canvas's event
        dispatch."""
        old, self.active = self.active, True
        try:
            yield self
        except Exception as exc:
            self.report("canvas event", exc)
        finally:
            self.active = old
