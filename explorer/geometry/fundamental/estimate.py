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
    x1, x2 : (N, 2) array_like
        Pixel coordinates (origin at the centre of the top-left pixel, docs/conventions.md)
        in image 1 and image 2; row i of x1 matches row i of x2. At least the method's
        minimum of matches (7 or 8; more for the robust methods).
    method : str
        One of :data:`FUNDAMENTAL_METHODS` (see docs/estimators.md for the review section
        each implements); the default ``usac`` is the USAC-class robust estimator of
        :mod:`explorer.geometry.fundamental.usac`.
    rng : None, int or numpy.random.Generator
        The robust methods sample with it (docs/conventions.md, "Randomness").
    **options
        Method options (validated; an unknown one raises ``ValueError``), plus
        ``degeneracy_check`` (default True: a homography explaining the inliers gives a
        warning, or a failure when it explains >= 95 % of them), ``progress``
        (``callable(done, total)``) and ``cancel`` (callable or ``threading.Event``).

    Returns
    -------
    FundamentalResult or EstimationFailure
        :class:`~explorer.geometry.fundamental.result.FundamentalResult` (truthy) with
        ``F`` (3, 3) of unit Frobenius norm (sign rule of docs/conventions.md), ``inliers``
        (N,) bool, ``residuals`` (N,) pixels (RMS of the two point-to-epipolar-line
        distances), ``iterations``, ``elapsed``, ``warnings``, ``solutions``,
        ``model_selection`` (GRIC between F and the homography of the dominant plane,
        :class:`explorer.geometry.model_selection.ModelSelection`; None without the
        degeneracy check); or a falsy :class:`explorer.failure.EstimationFailure` with the
        ``reason`` when the data do not determine F. A caller's mistake (shapes, NaN, too
        few matches, a bad option) raises ``ValueError`` naming it.

    Examples
    --------
    Sixty points seen by two cameras (camera 2 turned 10 degrees about the vertical and
    moved sideways, X2 = R X1 + t), the first ten matches moved off their epipolar lines:

    >>> import numpy as np, explorer
    >>> from explorer.geometry.rotations import rotation
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform([-1, -1, 4], [1, 1, 6], (60, 3))  # camera 1's frame
    >>> K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    >>> R, t = rotation([0, 1, 0], np.deg2rad(10)), np.array([-0.5, 0.0, 0.1])
    >>> x1, x2 = (X / X[:, 2:]) @ K[:2].T, ((X @ R.T + t) / (X @ R.T + t)[:, 2:]) @ K[:2].T
    >>> x2[:10] += rng.uniform(-80, 80, (10, 2))  # ten outliers
    >>> res = explorer.estimate_fundamental(x1, x2, rng=0)
    >>> bool(res), res.F.shape, bool(res.inliers[:10].any()), bool(res.inliers[10:].all())
    (True, (3, 3), False, True)
    >>> bool(np.abs(res.residuals[10:]).max() < 1e-6)  # pixels: exact data
    True
    """
    v.choice(method, "method", FUNDAMENTAL_METHODS)
    return run_estimator(method, SPECS[method], x1, x2, rng, options)
