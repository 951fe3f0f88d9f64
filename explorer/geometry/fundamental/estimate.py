"""``estimate_fundamental``: every estimator of the review behind one call.

Options are validated per method; a caller's mistake raises ``ValueError`` naming the
parameter. Data that cannot determine F returns an :class:`EstimationFailure`.
"""

from __future__ import annotations

import time

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure
from explorer.geometry.epipolar import symmetric_residuals
from explorer.geometry.fundamental.configuration import configuration_problem, planar_degeneracy
from explorer.geometry.fundamental.methods import METHOD_FUNCTIONS
from explorer.geometry.fundamental.result import FundamentalResult
from explorer.geometry.homogeneous import normalize_matrix
from explorer.progress import Cancelled, Control
from explorer.robust.losses import LOSSES

_NON_ROBUST_INITS = ("linear", "eigen", "normalized", "analytic_rank2", "iterative_linear", "nonlinear", "gradient")


def _bool(x, name):
    if not isinstance(x, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {x!r}")
    return bool(x)


def _int(x, name):
    return v.positive(x, name, integer=True)


def _pos(x, name):
    return float(v.positive(x, name))


def _prob(x, name):
    return v.probability(x, name)


def _init(x, name):
    return v.choice(x, name, _NON_ROBUST_INITS)


def _loss(x, name):
    return v.choice(x, name, tuple(LOSSES))


def _c(x, name):
    return None if x is None else _pos(x, name)


def _n_samples(x, name):
    return None if x is None else _int(x, name)


def _buckets(x, name):
    b = _int(x, name)
    if b < 1 or b > 64:
        raise ValueError(f"{name} must be between 1 and 64, got {b}")
    return b


def _outlier_fraction(x, name):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not 0 <= x < 1:
        raise ValueError(f"{name} must be in [0, 1), got {x!r}")
    return float(x)


_RANSAC_OPTIONS = {
    "threshold": _pos,
    "confidence": _prob,
    "max_iter": _int,
    "bucketing": _bool,
    "buckets": _buckets,
    "refine": _bool,
}

# method -> (minimum number of matches, {option: validator})
SPECS = {
    "seven_point": (7, {"normalize": _bool}),
    "linear": (8, {"rank2": _bool, "normalize": _bool}),
    "eigen": (8, {"rank2": _bool, "normalize": _bool}),
    "normalized": (8, {"rank2": _bool}),
    "analytic_rank2": (8, {"normalize": _bool}),
    "iterative_linear": (8, {"normalize": _bool, "max_iter": _int, "tol": _pos, "rank2": _bool}),
    "nonlinear": (8, {"init": _init, "max_iter": _int}),
    "gradient": (8, {"init": _init, "max_iter": _int}),
    "reprojection": (8, {"init": _init, "max_iter": _int}),
    "m_estimator": (8, {"loss": _loss, "c": _c, "init": _init, "max_iter": _int, "tol": _pos}),
    "lmeds": (
        8,
        {
            "n_samples": _n_samples,
            "outlier_fraction": _outlier_fraction,
            "confidence": _prob,
            "bucketing": _bool,
            "buckets": _buckets,
            "refine": _bool,
        },
    ),
    "ransac": (8, _RANSAC_OPTIONS),
    "msac": (8, _RANSAC_OPTIONS),
    "lo_ransac": (8, _RANSAC_OPTIONS),
}

FUNDAMENTAL_METHODS = tuple(METHOD_FUNCTIONS)
_COMMON = {"degeneracy_check": _bool, "progress": None, "cancel": None}


def _check_options(method, options):
    allowed = SPECS[method][1]
    out = {}
    for name, value in options.items():
        if name in _COMMON:
            continue
        if name not in allowed:
            raise ValueError(f"unknown option {name!r} for method {method!r}; allowed: {sorted(allowed)}")
        out[name] = allowed[name](value, name)
    return out


def _as_rng(rng):
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    if isinstance(rng, np.random.Generator):
        return rng
    raise ValueError(f"rng must be None, an int seed or a numpy Generator, got {type(rng).__name__}")


def estimate_fundamental(x1, x2, method: str = "lmeds", *, rng=None, **options):
    """Estimate F with x2^T F x1 = 0 from point matches.

    Parameters
    ----------
    x1, x2 : (N, 2) arrays of pixel coordinates (origin at the top-left pixel) in image 1
        and image 2; row i of x1 matches row i of x2.
    method : one of :data:`FUNDAMENTAL_METHODS` (see docs/estimators.md for the review
        section each implements).
    rng : None, an int seed or a ``numpy.random.Generator`` (robust methods sample with it).
    **options : method options (validated; an unknown one raises ``ValueError``), plus
        ``degeneracy_check`` (default True: a homography explaining the inliers gives a
        warning, or a failure when it explains >= 95 % of them), ``progress``
        (``callable(done, total)``) and ``cancel`` (callable or ``threading.Event``).

    Returns
    -------
    :class:`FundamentalResult` (truthy) with ``F`` (3, 3) of unit Frobenius norm (sign
    rule of docs/conventions.md), ``inliers`` (N,) bool, ``residuals`` (N,) pixels (RMS of
    the two point-to-epipolar-line distances), ``iterations``, ``elapsed``, ``warnings``,
    ``solutions``; or an :class:`EstimationFailure` (falsy) with the ``reason``.
    """
    t0 = time.perf_counter()
    v.choice(method, "method", FUNDAMENTAL_METHODS)
    min_n = SPECS[method][0]
    x1, x2 = v.as_matches(x1, x2, min_count=min_n)
    opts = _check_options(method, options)
    check = _bool(options.get("degeneracy_check", True), "degeneracy_check")
    control = Control(options.get("progress"), options.get("cancel"))
    gen = _as_rng(rng)

    def fail(reason, warnings=()):
        return EstimationFailure(method, reason, time.perf_counter() - t0, tuple(warnings))

    problem = configuration_problem(x1, x2)
    if problem:
        return fail(problem)
    try:
        with np.errstate(all="ignore"):  # results are checked for finiteness below
            out = METHOD_FUNCTIONS[method](x1, x2, gen, control, **opts)
            if isinstance(out, str):
                return fail(out)
            return _finish(method, out, x1, x2, gen, check, opts, t0, fail)
    except Cancelled as exc:
        return fail(str(exc))
    except np.linalg.LinAlgError as exc:
        return fail(f"the linear algebra failed on these data ({exc})")


def _finish(method, out, x1, x2, gen, check, opts, t0, fail):
    F = out["F"]
    warnings = list(out.get("warnings", ()))
    if not np.all(np.isfinite(F)):
        return fail("the estimate is not finite: the matches do not determine F", warnings)
    s = np.linalg.svd(F, compute_uv=False)
    if s[1] <= 1e-12 * s[0]:
        return fail("the estimate has rank below 2: the matches do not determine F", warnings)
    if s[2] > 1e-9 * s[0]:
        warnings.append("F is not of rank 2 (rank2=False)")
    F = normalize_matrix(F)
    residuals = symmetric_residuals(F, x1, x2)
    inliers = np.asarray(out.get("inliers", np.ones(len(x1), bool)), bool)
    if check:
        reason, warning, share = planar_degeneracy(x1, x2, inliers, gen)
        if reason:
            return fail(reason, warnings)
        if warning:
            warnings.append(warning)
    sols = tuple(normalize_matrix(G) for G in out.get("solutions", (F,)))
    return FundamentalResult(
        F=F,
        inliers=inliers,
        residuals=residuals,
        method=method,
        iterations=int(out.get("iterations", 1)),
        elapsed=time.perf_counter() - t0,
        warnings=tuple(warnings),
        solutions=sols,
        options=opts,
        info=dict(out.get("info", {})),
    )
