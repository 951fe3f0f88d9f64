"""Input checks shared by every public function.

A caller's mistake (wrong shape, NaN or inf, too few matches, a bad option) raises
``ValueError`` whose message names the parameter and says what was expected.
"""

from __future__ import annotations

import numbers

import numpy as np

#: Most subsamples a robust estimator (LMedS, RANSAC, MSAC, LO-RANSAC; of F or H) may draw.
MAX_SAMPLES = 100_000
#: Most iterations an iterative method (Levenberg-Marquardt, reweighting, IRLS) may run.
MAX_ITERATIONS = 10_000
#: Largest |coordinate| of a pixel point the estimators (F, H, triangulation, covariance)
#: accept: beyond any image (a gigapixel panorama is ~1e5 px wide), so larger values are a
#: caller's mistake (e.g. points divided by w ~ 0); within it, every product they form stays
#: far from overflow.
MAX_COORDINATE = 1e8


def real_array(x, name: str, what: str) -> np.ndarray:
    """``x`` as a float64 array (any shape), or ``ValueError`` naming ``name``: complex values
    (never silently truncated to their real part), text, objects or numbers beyond float64.
    ``what`` describes the expected array in the message (e.g. "an (N, 2) array")."""
    try:
        raw = np.asarray(x)
        complex_values = raw.dtype.kind == "c" or (
            raw.dtype.kind == "O" and any(isinstance(e, (complex, np.complexfloating)) for e in raw.flat)
        )
        arr = None if complex_values else raw.astype(np.float64, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be {what} of numbers: {exc}") from None
    if arr is None:
        raise ValueError(f"{name} must be {what} of real numbers, got complex values")
    return arr


def _in_range(arr: np.ndarray, name: str, max_abs) -> None:
    big = float(np.abs(arr).max(initial=0.0))
    if max_abs is not None and big > max_abs:
        raise ValueError(f"{name} has a coordinate of {big:.3g} px, beyond the {max_abs:.0e} px of any image")


def as_points(x, name: str, *, min_count: int = 0, max_abs: float | None = None) -> np.ndarray:
    """Return ``x`` as a finite float64 array of shape (N, 2) pixel points.

    Raises ``ValueError`` naming ``name`` when the shape is not (N, 2), when values are
    complex, NaN/inf, not numeric or beyond ``max_abs`` (the estimators pass
    :data:`MAX_COORDINATE`), or when N < ``min_count``.
    """
    arr = real_array(x, name, "an (N, 2) array")
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    _in_range(arr, name, max_abs)
    if arr.shape[0] < min_count:
        raise ValueError(f"{name} needs at least {min_count} points, got {arr.shape[0]}")
    return arr


def as_matches(x1, x2, *, min_count: int = 0, max_abs: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Validate a pair of (N, 2) point arrays of equal length (image 1, image 2), each within
    ``max_abs`` (see :func:`as_points`)."""
    a = as_points(x1, "x1", max_abs=max_abs)
    b = as_points(x2, "x2", max_abs=max_abs)
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"x1 and x2 must have the same length, got {a.shape[0]} and {b.shape[0]}")
    if a.shape[0] < min_count:
        raise ValueError(f"x1, x2: need at least {min_count} matches, got {a.shape[0]}")
    return a, b


def as_matrix(m, name: str, shape: tuple) -> np.ndarray:
    """Return ``m`` as a finite float64 array of ``shape`` (``None`` in ``shape`` matches any
    length), or raise ``ValueError`` naming it."""
    want = "x".join("N" if s is None else str(s) for s in shape)
    arr = real_array(m, name, f"a {want} array")
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{name} must have shape ({want.replace('x', ', ')}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def as_lines(lines, name: str, *, max_abs: float | None = None) -> np.ndarray:
    """``lines`` as finite float64 (M, 3) homogeneous lines (a, b, c) or (M, 4) segments
    (x_a, y_a, x_b, y_b) in pixels (endpoints within ``max_abs``), or ``ValueError`` naming
    ``name``."""
    arr = real_array(lines, name, "an (M, 3) or (M, 4) array")
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise ValueError(f"{name} must be (M, 3) homogeneous lines or (M, 4) segments, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if arr.shape[1] == 4:
        _in_range(arr, name, max_abs)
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


def count(value, name: str, *, cap: int, what: str = "") -> int:
    """Check that ``value`` is a whole number in [1, cap] (work bounded by ``cap``); ``what``
    says what is counted in the message."""
    positive(value, name, integer=True)
    if value > cap:
        raise ValueError(f"{name} must be at most {cap:,}{' ' + what if what else ''}, got {value:,}")
    return int(value)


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


def check_rng(rng) -> None:
    """``ValueError`` naming ``rng`` unless it is None, a non-negative int seed or a Generator."""
    if rng is None or isinstance(rng, np.random.Generator):
        return
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"rng must be a non-negative int seed, got {rng}")
        return
    raise ValueError(f"rng must be None, an int seed or a numpy Generator, got {type(rng).__name__}")


def as_rng(rng) -> np.random.Generator:
    """None, an int seed or a Generator; ``ValueError`` naming ``rng`` otherwise."""
    check_rng(rng)
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
