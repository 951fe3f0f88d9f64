"""``estimate_fundamental``: every estimator of the review behind one call.

Options are validated per method; a caller's mistake raises ``ValueError`` naming the
parameter. Data that cannot determine F returns an :class:`EstimationFailure`.
"""

from __future__ import annotations

from explorer import _validate as v
from explorer.geometry.fundamental import options as o
from explorer.geometry.fundamental.contract import MethodSpec, run_estimator
from explorer.geometry.fundamental.methods import METHOD_FUNCTIONS

_RANSAC_OPTIONS = {**o.SAMPLING_OPTIONS, "bucketing": o.boolean, "buckets": o.buckets, "refine": o.boolean}
_USAC_OPTIONS = {
    **o.SAMPLING_OPTIONS,
    "lo_threshold": o.optional_positive,
    "mask_threshold": o.optional_positive,
    "score": o.score,
    "min_iter": o.samples,
    "local_optimization": o.boolean,
    "degeneracy": o.boolean,
    "oriented": o.boolean,
    "refine": o.boolean,
}
_LMEDS_OPTIONS = {
    "n_samples": o.optional_samples,
    "outlier_fraction": o.outlier_fraction,
    "confidence": o.probability,
    "bucketing": o.boolean,
    "buckets": o.buckets,
    "refine": o.boolean,
}
_OPTIONS = {
    "seven_point": (7, {"normalize": o.boolean}),
    "linear": (8, {"rank2": o.boolean, "normalize": o.boolean}),
    "eigen": (8, {"rank2": o.boolean, "normalize": o.boolean}),
    "normalized": (8, {"rank2": o.boolean}),
    "analytic_rank2": (8, {"normalize": o.boolean}),
    "iterative_linear": (
        8,
        {"normalize": o.boolean, "max_iter": o.iterations, "tol": o.positive_real, "rank2": o.boolean},
    ),
    "nonlinear": (8, {"init": o.init, "max_iter": o.iterations}),
    "gradient": (8, {"init": o.init, "max_iter": o.iterations}),
    "reprojection": (8, {"init": o.init, "max_iter": o.iterations}),
    "m_estimator": (
        8,
        {"loss": o.loss, "c": o.optional_positive, "init": o.init, "max_iter": o.iterations, "tol": o.positive_real},
    ),
    "lmeds": (8, _LMEDS_OPTIONS),
    "ransac": (8, _RANSAC_OPTIONS),
    "msac": (8, _RANSAC_OPTIONS),
    "lo_ransac": (8, _RANSAC_OPTIONS),
    "usac": (8, _USAC_OPTIONS),
}
#: method -> MethodSpec(minimum number of matches, {option: validator}, method function)
SPECS = {name: MethodSpec(n, opts, METHOD_FUNCTIONS[name]) for name, (n, opts) in _OPTIONS.items()}
FUNDAMENTAL_METHODS = tuple(METHOD_FUNCTIONS)


def estimate_fundamental(x1, x2, method: str = "usac", *, rng=None, **options):
    """Estimate F with x2^T F x1 = 0 from point matches.

    Parameters
    ----------
    x1, x2 : (N, 2) arrays of pixel coordinates (origin at the top-left pixel) in image 1
        and image 2; row i of x1 matches row i of x2.
    method : one of :data:`FUNDAMENTAL_METHODS` (see docs/estimators.md for the review
        section each implements); the default ``usac`` is the USAC-class robust estimator
        of :mod:`explorer.geometry.fundamental.usac`.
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
    ``solutions``, ``model_selection`` (GRIC between F and the homography of the dominant
    plane, :class:`explorer.geometry.model_selection.ModelSelection`; None without the
    degeneracy check); or an :class:`EstimationFailure` (falsy) with the ``reason``.
    """
    v.choice(method, "method", FUNDAMENTAL_METHODS)
    return run_estimator(method, SPECS[method], x1, x2, rng, options)
