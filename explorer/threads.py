"""One BLAS thread for the estimators' small matrices.

OpenBLAS's threads cost 10-60x on the 9 x 9 and N x 9 products of the estimators (their
start-up dwarfs the work): the public estimators run with one BLAS thread, through
threadpoolctl, for the duration of the call only (the caller's setting is restored after;
nothing global is changed). The core (numpy and scipy only) knows nothing of this: the
limit is set by the public front doors, :func:`explorer.estimate_fundamental` and
:func:`explorer.estimate_homography`.
"""

from __future__ import annotations

import functools

import numpy as np  # noqa: F401  (loaded first: the controller finds the BLAS numpy uses)
from threadpoolctl import ThreadpoolController

_CONTROLLER = None


def _controller() -> ThreadpoolController:
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def one_blas_thread(fn):
    """``fn`` run with one BLAS thread (about 10 microseconds a call), its docstring kept."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _controller().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
