"""Failures are data: a falsy object that carries why an estimate could not be made.

Data that cannot determine a model (coincident or collinear points, a pure rotation, a
sample that is all outliers) is reported with an :class:`EstimationFailure` instead of
NaNs or an exception, so an application can show the reason. A caller's mistake (bad
shapes, NaN input, bad options) raises ``ValueError`` instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field


class FailedEstimationError(RuntimeError, AttributeError):
    """Raised when a caller reads a model (F, H, ...) from a failed estimation.

    Also an ``AttributeError``: a failure has no model, so ``hasattr(failure, "F")`` is False
    and ``getattr(failure, "F", None)`` gives the default, while reading ``failure.F``
    directly still raises with the reason."""


@dataclass(frozen=True)
class EstimationFailure:
    """A falsy estimation result: ``reason`` says what in the data prevented a model.

    Attributes: ``method`` (the estimator asked for), ``reason`` (a sentence for the user),
    ``elapsed`` (seconds spent), ``warnings`` (tuple of str). Reading ``F`` or ``H`` raises
    :class:`FailedEstimationError` with the reason (an ``AttributeError`` as well, so that
    ``hasattr`` and ``getattr`` with a default work).
    """

    method: str
    reason: str
    elapsed: float = 0.0
    warnings: tuple = field(default_factory=tuple)

    def __bool__(self) -> bool:
        return False

    @property
    def success(self) -> bool:
        return False

    def _no_model(self, name):
        raise FailedEstimationError(f"{self.method} gave no {name}: {self.reason}")

    @property
    def F(self):
        self._no_model("F")

    @property
    def H(self):
        self._no_model("H")

    def __str__(self) -> str:
        return f"{self.method} failed: {self.reason}"


class EstimationSuccess:
    """Mixin of every successful result: truthy, ``success`` True (the counterpart of
    :class:`EstimationFailure`, so callers test ``if result:``)."""

    def __bool__(self) -> bool:
        return True

    @property
    def success(self) -> bool:
        return True
