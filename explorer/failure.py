"""Failures are data: a falsy object that carries why an estimate could not be made.

Data that cannot determine a model (coincident or collinear points, a pure rotation, a
sample that is all outliers) is reported with an :class:`EstimationFailure` instead of
NaNs or an exception, so an application can show the reason. A caller's mistake (bad
shapes, NaN input, bad options) raises ``ValueError`` instead.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import ClassVar

#: The attribute holding the model of each kind of result (``result.model`` reads it).
MODEL_ATTRIBUTES = {"fundamental": "F", "homography": "H"}
#: Arguments of an estimator that are not options of the method (never recorded as such).
NOT_OPTIONS = ("x1", "x2", "lines1", "lines2", "method", "rng", "progress", "cancel")


class FailedEstimationError(RuntimeError, AttributeError):
    """Raised when a caller reads a model (F, H, ...) from a failed estimation.

    Also an ``AttributeError``: a failure has no model, so ``hasattr(failure, "F")`` is False
    and ``getattr(failure, "F", None)`` gives the default, while reading ``failure.F``
    directly still raises with the reason."""


@dataclass(frozen=True)
class EstimationFailure:
    """A falsy estimation result: ``reason`` says what in the data prevented a model.

    Attributes: ``method`` (the estimator asked for), ``reason`` (a sentence for the user),
    ``elapsed`` (seconds spent), ``warnings`` (tuple of str), ``model_kind`` ("fundamental",
    "homography", or "" where the estimator is not one of those). Reading ``F``, ``H`` or ``model`` raises
    :class:`FailedEstimationError` with the reason (an ``AttributeError`` as well, so that
    ``hasattr`` and ``getattr`` with a default work).
    """

    method: str
    reason: str
    elapsed: float = 0.0
    warnings: tuple = field(default_factory=tuple)
    model_kind: str = ""

    def __bool__(self) -> bool:
        return False

    @property
    def success(self) -> bool:
        """False: a failure (also falsy)."""
        return False

    def _no_model(self, name):
        raise FailedEstimationError(f"{self.method} gave no {name}: {self.reason}")

    @property
    def F(self):
        """Raises :class:`FailedEstimationError` (there is no F)."""
        self._no_model("F")

    @property
    def H(self):
        """Raises :class:`FailedEstimationError` (there is no H)."""
        self._no_model("H")

    @property
    def model(self):
        """Raises :class:`FailedEstimationError` (there is no model)."""
        self._no_model("model")

    def __str__(self) -> str:
        return f"{self.method} failed: {self.reason}"


@dataclass(frozen=True)
class Undetermined:
    """What a method's inner step returns when the data do not determine its model: the
    ``reason`` (a sentence for the user), falsy. Typed, so that no other return value is
    taken for a failure; the public call turns it into an :class:`EstimationFailure` with
    the method's name, elapsed time and warnings (issue 14: no bare-string failures)."""

    reason: str

    def __bool__(self) -> bool:
        return False


def undetermined_reason(method: str, out) -> str | None:
    """The reason of a method step's :class:`Undetermined` output, None for its result dict;
    TypeError for anything else (a method's bug, never a user's data)."""
    if isinstance(out, Undetermined):
        return out.reason
    if not isinstance(out, dict):
        raise TypeError(f"{method}: its step returned a {type(out).__name__}, not a dict or Undetermined")
    return None


class EstimationSuccess:
    """Base of every successful result: truthy, ``success`` True (the counterpart of
    :class:`EstimationFailure`, so callers test ``if result:``).

    The estimators of F and H share this interface (issue 14): ``method``, ``model_kind``
    ("fundamental" or "homography": a class attribute), ``model`` (the (3, 3) F or H),
    ``elapsed`` (s), ``warnings`` (tuple of str), ``options`` (dict: the options the method
    ran with) and ``info`` (dict: method-specific diagnostics)."""

    model_kind: ClassVar[str] = ""

    def __bool__(self) -> bool:
        return True

    @property
    def success(self) -> bool:
        """True: a success (also truthy)."""
        return True

    @property
    def model(self):
        """The estimated (3, 3) matrix (``F`` or ``H``); None for results of other kinds."""
        name = MODEL_ATTRIBUTES.get(self.model_kind)
        return getattr(self, name) if name else None


def estimator_of(kind: str):
    """Decorate a public estimator of ``kind`` (a key of :data:`MODEL_ATTRIBUTES`): its
    failures carry ``model_kind``, and a success without recorded options records the
    keyword options of the call (those of :data:`NOT_OPTIONS` left out)."""
    if kind not in MODEL_ATTRIBUTES:
        raise ValueError(f"kind: one of {sorted(MODEL_ATTRIBUTES)}, got {kind!r}")

    def decorate(fn):
        @functools.wraps(fn)
        def estimate(*args, **kwargs):
            result = fn(*args, **kwargs)
            if isinstance(result, EstimationFailure) and not result.model_kind:
                return dataclasses.replace(result, model_kind=kind)
            if getattr(result, "options", None) == {}:  # a mutable result that recorded none
                result.options = {k: v for k, v in kwargs.items() if k not in NOT_OPTIONS and v is not None}
            return result

        return estimate

    return decorate
