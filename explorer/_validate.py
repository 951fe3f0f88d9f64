"""Input checks shared by every public function.

A caller's mistake (wrong shape, NaN or inf, too few matches, a bad option) raises
``ValueError`` whose message names the parameter and says what was expected.
"""

from __future__ import annotations

import numbers

import numpy as np


def as_points(x, name: str, *, min_count: int = 0) -> np.ndarray:
    """Return ``x`` as a finite float64 array of shape (N, 2) pixel points.

    Raises ``ValueError`` naming ``name`` when the shape is not (N, 2), when values are
    NaN/inf or not numeric, or when N < ``min_count``.
    """
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 2) array of numbers: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if arr.shape[0] < min_count:
        raise ValueError(f"{name} needs at least {min_count} points, got {arr.shape[0]}")
    return arr


def as_matches(x1, x2, *, min_count: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Validate a pair of (N, 2) point arrays of equal length (image 1, image 2)."""
    a = as_points(x1, "x1")
    b = as_points(x2, "x2")
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"x1 and x2 must have the same length, got {a.shape[0]} and {b.shape[0]}")
    if a.shape[0] < min_count:
        raise ValueError(f"x1, x2: need at least {min_count} matches, got {a.shape[0]}")
    return a, b


def as_matrix(m, name: str, shape: tuple) -> np.ndarray:
    """Return ``m`` as a finite float64 array of ``shape`` (``None`` in ``shape`` matches any
    length), or raise ``ValueError`` naming it."""
    want = "x".join("N" if s is None else str(s) for s in shape)
    try:
        arr = np.asarray(m, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a {want} array of numbers: {exc}") from None
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{name} must have shape ({want.replace('x', ', ')}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def as_matrix3(m, name: str) -> np.ndarray:
    """Return ``m`` as a finite float64 (3, 3) array, or raise ``ValueError`` naming it."""
    return as_matrix(m, name, (3, 3))


def positive(value, name: str, *, allow_zero: bool = False, integer: bool = False):
    """Check that ``value`` is a finite positive number (an int when ``integer``)."""
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        raise ValueError(f"{name} must be a {'whole' if integer else 'real'} number, got {value!r}")
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value!r}")
    return value


def probability(value, name: str):
    """Check that ``value`` lies strictly between 0 and 1."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 < value < 1:
        raise ValueError(f"{name} must be a number strictly between 0 and 1, got {value!r}")
    return float(value)


def choice(value, name: str, allowed) -> str:
    """Check that ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}, got {value!r}")
    return value


def image_size(size, name: str = "image_size") -> tuple[float, float]:
    """Validate a (width, height) pair of positive numbers."""
    try:
        w, h = (float(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height), got {size!r}") from None
    if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
        raise ValueError(f"{name} must be positive and finite, got {size!r}")
    return w, h
