"""Every failure shown: the app's error log and the one wrapper of its callbacks.

An exception raised in a widget callback, a canvas event or a job would otherwise end in the
kernel's log, which a user of the app never sees. :func:`guarded` wraps every callback: an
exception is reported (:func:`report`) to the app's :class:`ErrorLog` -- its message in the
status line (``state.status``: "<where> failed: <Type>: <message> ..."), its traceback in the
log that :class:`explorer.app.panels.StatusLine` shows as a collapsible list -- and the
callback returns None. A caller's mistake is not an exception here: the controller's
actions turn it into a status sentence themselves; what reaches this module is a bug or a
library that failed, and it is shown as an error with its traceback.

Each :class:`~explorer.app.state.AppState` has one log (:func:`log_of`). A callback that
knows its state reports there; one that does not (a button made by
:func:`explorer.app.panels.button`) reports to the log of every app alive in the kernel
(one, as a rule), and re-raises when there is none (a script without an app).
"""

from __future__ import annotations

import datetime as _dt
import functools
import threading
import traceback
import weakref

import traitlets

MAX_ENTRIES = 50  # the log keeps the newest ones
_saying = threading.local()  # set while a report updates a log and a status line


class ErrorLog(traitlets.HasTraits):
    """The errors of one app, oldest first. Trait ``entries``: a list of dicts with ``time``
    (HH:MM:SS), ``where`` (the action or job), ``message`` (the status sentence) and
    ``traceback`` (text). Thread-safe: a job's worker may report."""

    entries = traitlets.List()

    def __init__(self, state=None, **kwargs):
        super().__init__(**kwargs)
        self._state = None if state is None else weakref.ref(state)
        self._lock = threading.Lock()

    def report(self, where: str, exc: BaseException) -> str:
        """Add ``exc`` (raised by ``where``) to the log and say it in the state's status line;
        returns the sentence."""
        message = f"{where} failed: {type(exc).__name__}: {exc} (traceback in the error log)"
        text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        entry = {"time": _dt.datetime.now().strftime("%H:%M:%S"), "where": where, "message": message, "traceback": text}
        if getattr(_saying, "busy", False):
            # a view of the log or the status line failed while showing a report: reporting it
            # there again would loop, so this one goes to stderr, the last resort
            traceback.print_exception(type(exc), exc, exc.__traceback__)
            return message
        with self._lock:
            entries = [*self.entries, entry][-MAX_ENTRIES:]
        state = self._state() if self._state is not None else None
        _saying.busy = True
        try:
            self.entries = entries  # observers run outside the lock
            if state is not None:
                state.status = message
        finally:
            _saying.busy = False
        return message

    @property
    def latest(self) -> dict | None:
        """The newest entry, or None."""
        return self.entries[-1] if self.entries else None

    def clear(self) -> None:
        """Forget the logged errors."""
        self.entries = []


_LOGS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def log_of(state) -> ErrorLog:
    """The error log of an app state (made on first use; it lives as long as the state)."""
    log = _LOGS.get(state)
    if log is None:
        log = _LOGS[state] = ErrorLog(state)
    return log


def report(where: str, exc: BaseException, state=None) -> str | None:
    """Report ``exc`` to the log of ``state``, or (None) to the logs of every live app; the
    status sentence, or None when there is no app to tell."""
    logs = [log_of(state)] if state is not None else list(_LOGS.values())
    said = [log.report(where, exc) for log in logs]
    return said[0] if said else None


def guarded(fn, where: str, state=None):
    """``fn`` wrapped so that an exception it raises is reported (:func:`report`) instead of
    lost in a callback dispatcher; with no app to report to, it is raised as before."""

    @functools.wraps(fn)
    def call(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            if report(where, exc, state) is None:
                raise
            return None

    return call
