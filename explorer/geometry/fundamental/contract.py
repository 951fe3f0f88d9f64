"""The result contract every estimator of F obeys, the review's methods and the anchors alike.

:func:`run_estimator` is the one path from a call to a result:

1. the call is validated (method, points, options, ``rng``): a caller's mistake raises
   ``ValueError`` naming the parameter;
2. points that cannot determine F (all coincident, collinear) give a failure;
3. the method runs (a dict with ``F``, or a str: the reason it could not);
4. :func:`check_fundamental` post-checks its answer: a non-finite F, F = 0, a rank below 2,
   or a rank of 3 the caller did not ask for (``rank2=False``) are failures with the reason;
   a homography that explains the inliers (a plane, a pure rotation: review 5.2) is a failure
   at 95 % of them and a warning at 60 % (:mod:`~explorer.geometry.fundamental.configuration`),
   and GRIC chooses between F and that homography (:mod:`~explorer.geometry.model_selection`).

A success is a :class:`FundamentalResult` with F of unit Frobenius norm and the sign rule.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure, undetermined_reason
from explorer.geometry.epipolar import symmetric_residuals
from explorer.geometry.fundamental.configuration import configuration_problem, dominant_plane, planar_degeneracy
from explorer.geometry.fundamental.design import Normalization, normalization, sharing_normalization, svd3
from explorer.geometry.fundamental.options import boolean
from explorer.geometry.fundamental.result import FundamentalResult
from explorer.geometry.homogeneous import normalize_matrix
from explorer.geometry.model_selection import select_model
from explorer.progress import Cancelled, Control

#: Singular values s2 / s1 at or below this: F has rank below 2.
RANK2_TOL = 1e-12
#: s3 / s1 above this: F has rank 3. At or below, s3 is the rounding of a rank-2 solver and
#: is zeroed (the closest rank-2 matrix, a change of at most this relative size).
RANK3_TOL = 1e-6
#: Methods that draw no random numbers: without the degeneracy check (which samples
#: homographies) their ``rng`` is validated but no Generator is built (tens of microseconds).
DETERMINISTIC = frozenset({"seven_point", "linear", "eigen", "normalized", "analytic_rank2", "iterative_linear"})
#: Options every method takes, besides its own.
COMMON_OPTIONS = ("degeneracy_check", "progress", "cancel")


@dataclass(frozen=True)
class MethodSpec:
    """An estimator: the fewest matches it needs, its options ({name: validator(value,
    name)}) and ``run(x1, x2, rng, control, **options) -> dict | str`` (see
    :mod:`~explorer.geometry.fundamental.methods`)."""

    min_count: int
    options: dict
    run: Callable


def check_options(method: str, allowed: dict, options: dict) -> dict:
    """The validated method options (the common ones left out); ``ValueError`` naming an
    unknown or bad one."""
    out = {}
    for name, value in options.items():
        if name in COMMON_OPTIONS:
            continue
        if name not in allowed:
            raise ValueError(f"unknown option {name!r} for method {method!r}; allowed: {sorted(allowed)}")
        out[name] = allowed[name](value, name)
    return out


def run_estimator(method: str, spec: MethodSpec, x1, x2, rng, options: dict):
    """Validate, pre-check, run ``spec`` and post-check: a :class:`FundamentalResult` or a
    falsy :class:`EstimationFailure` (the module docstring gives the steps)."""
    t0 = time.perf_counter()
    x1, x2 = v.as_matches(x1, x2, min_count=spec.min_count, max_abs=v.MAX_COORDINATE)
    opts = check_options(method, spec.options, options)
    check = boolean(options.get("degeneracy_check", True), "degeneracy_check")
    control = Control(options.get("progress"), options.get("cancel"))
    v.check_rng(rng)
    gen = None if method in DETERMINISTIC and not check else v.as_rng(rng)

    def fail(reason, warnings=()):
        return EstimationFailure(method, reason, time.perf_counter() - t0, tuple(warnings))

    try:
        # the answer is checked for finiteness below; the matches are normalized once
        with np.errstate(all="ignore"), sharing_normalization(x1, x2) as norm:
            problem = configuration_problem(x1, x2, norm)
            if problem:
                return fail(problem)
            out = spec.run(x1, x2, gen, control, **opts)
            reason = undetermined_reason(method, out)
            if reason is not None:
                return fail(reason)
            return check_fundamental(method, out, x1, x2, gen, check, opts, t0)
    except Cancelled as exc:
        return fail(str(exc))
    except np.linalg.LinAlgError as exc:
        return fail(f"the linear algebra failed on these data ({exc})")


def _svd_of_scaled(F):
    """(U, s, Vt) of F / max|F| (3, 3); zeros and identities for F = 0."""
    big = np.abs(F).max()
    if not big > 0:
        return np.eye(3), np.zeros(3), np.eye(3)
    return svd3(F / big) if np.isfinite(big) else np.linalg.svd(F / big)


def _singular_values(F) -> np.ndarray:
    return _svd_of_scaled(F)[1]


def rank_problem(F, *, allow_rank3: bool, s=None) -> str | None:
    """Why F (3, 3) cannot be a fundamental matrix (non-finite, zero, rank < 2, or rank 3
    unless ``allow_rank3``), or None. Judge F in a well-conditioned frame (the Hartley frame
    of the matches), where the singular values mean the same at any image size. ``s``: the
    singular values of F / max|F| when already computed."""
    F = np.asarray(F, dtype=np.float64)
    if F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return "the estimate is not finite: the matches do not determine F"
    s = _singular_values(F) if s is None else s
    if not s[0] > 0 or s[1] <= RANK2_TOL * s[0]:
        return "the estimate has rank below 2 (F = 0 or rank 1): the matches do not determine F"
    if s[2] > RANK3_TOL * s[0] and not allow_rank3:
        return f"the estimate has rank 3 (s3 / s1 = {s[2] / s[0]:.2g}), not a fundamental matrix"
    return None


def as_fundamental(F, norm: Normalization, *, allow_rank3: bool = False):
    """(pixel F of unit norm with the sign rule, a warning or None) for a method's pixel F,
    judged in the Hartley frame ``norm`` of the matches; or (None, the reason F is not a
    fundamental matrix). Rank 2 is made exact there unless ``allow_rank3``."""
    F = np.asarray(F, dtype=np.float64)
    finite = F.shape == (3, 3) and bool(np.isfinite(F).all())
    Fn = norm.normalize(F) if finite else F
    U, s, Vt = _svd_of_scaled(Fn) if finite and np.isfinite(Fn).all() else (None, None, None)
    problem = rank_problem(Fn, allow_rank3=allow_rank3, s=s)
    if problem:
        return None, problem
    if not allow_rank3:  # the closest rank-2 matrix (review 3.2.3), from the same SVD
        return normalize_matrix(norm.denormalize((U[:, :2] * s[:2]) @ Vt[:2])), None
    return normalize_matrix(F), ("F is not of rank 2 (rank2=False)" if s[2] > 1e-9 * s[0] else None)


def check_fundamental(method, out, x1, x2, gen, check, opts, t0):
    """The post-check of every method's answer ``out`` (a dict with ``F`` and optionally
    ``inliers``, ``iterations``, ``solutions``, ``warnings``, ``info``, and ``plane``: the
    (N,) mask and tolerance in px of a dominant plane the method found already, as
    :func:`~explorer.geometry.fundamental.configuration.dominant_plane` gives): a result or a
    failure."""
    warnings = list(out.get("warnings", ()))

    def fail(reason):
        return EstimationFailure(method, reason, time.perf_counter() - t0, tuple(warnings))

    allow_rank3 = opts.get("rank2") is False
    norm = normalization(x1, x2)
    F, problem = as_fundamental(out.get("F"), norm, allow_rank3=allow_rank3)
    if F is None:
        return fail(problem)
    if problem:
        warnings.append(problem)
    inliers = np.asarray(out.get("inliers", np.ones(len(x1), bool)), bool).reshape(len(x1))
    selection = None
    if check:
        plane = out.get("plane") or dominant_plane(x1, x2, inliers, gen)  # a method may have found it
        reason, warning, _ = planar_degeneracy(x1, x2, inliers, gen, plane)
        if reason:
            return fail(reason)
        if warning:
            warnings.append(warning)
        selection = select_model(x1, x2, F, inliers, gen, plane=plane[0], tolerance=plane[1] or None)
    sols = [as_fundamental(G, norm, allow_rank3=allow_rank3)[0] for G in out["solutions"]] if "solutions" in out else ()
    return FundamentalResult(
        F=F,
        inliers=inliers,
        residuals=symmetric_residuals(F, x1, x2),
        method=method,
        iterations=int(out.get("iterations", 1)),
        elapsed=time.perf_counter() - t0,
        warnings=tuple(warnings),
        solutions=tuple(G for G in sols if G is not None) or (F,),
        options=opts,
        info=dict(out.get("info", {})),
        model_selection=selection,
    )
