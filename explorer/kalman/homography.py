"""The implicit extended Kalman filter applied to the collineation A of a plane.

Faugeras & Lustman (1988), section 7 (eq. 17 for points, eq. 6 for lines), section 9.1
(a priori knowledge) and the appendix (eqs. 18-29). Conventions (docs/conventions.md):
x2 ~ A x1 (eq. 2), lines (a, b, c) with a x + b y + c = 0 map as n1 ~ A^T n2 (eq. 6),
motion X2 = R X1 + t, plane n^T X1 = d, A = d R + t n^T (eq. 3). State: the paper's
choice, the 8 coefficients a = (a11, a12, a13, a21, a22, a23, a31, a32) of A with a33 = 1.

The one import for all of it; the parts live in rooms of their own:

* :mod:`explorer.kalman.parameters` -- the state a and its changes of frame;
* :mod:`explorer.kalman.measurements` -- the measurement equations f(x, a) = 0 of points,
  lines and segments (eq. 18), with their analytic Jacobians;
* :mod:`explorer.kalman.filter_inputs` -- the primitives in the filter's normalized frames;
* :mod:`explorer.kalman.estimate` -- :func:`kalman_homography`, the filter run;
* :mod:`explorer.kalman.result` -- :class:`KalmanHomographyResult` and :class:`MatchRecord`;
* :mod:`explorer.kalman.priors` -- priors from motion (section 9.1).
"""

from explorer.kalman.batch_equations import params_to_matrix
from explorer.kalman.estimate import LINE_EQUATIONS, kalman_homography
from explorer.kalman.measurements import endpoint_measurement, line_from_segment, line_measurement, point_measurement
from explorer.kalman.parameters import matrix_to_params
from explorer.kalman.priors import (
    HomographyPrior,
    homography_from_motion,
    parse_prior,
    prior_from_motion,
    rotation_derivatives,
    vertical_axis_covariance,
)
from explorer.kalman.result import METHOD, KalmanHomographyResult, MatchRecord

__all__ = [
    "LINE_EQUATIONS",
    "METHOD",
    "HomographyPrior",
    "KalmanHomographyResult",
    "MatchRecord",
    "endpoint_measurement",
    "homography_from_motion",
    "kalman_homography",
    "line_from_segment",
    "line_measurement",
    "matrix_to_params",
    "params_to_matrix",
    "parse_prior",
    "point_measurement",
    "prior_from_motion",
    "rotation_derivatives",
    "vertical_axis_covariance",
]
