"""Minimizing the distances between observations and reprojections (review 3.6).

The structure is separated from F as in eq. (23): for each value of the 7 parameters of
F, every match is moved to the closest pair of points that satisfies the epipolar
constraint exactly (the reprojection of the best 3D point for that F, computed by
:func:`explorer.geometry.epipolar_correction.correct_matches`), and the outer
Levenberg-Marquardt works on the 7-D space only. Its Jacobian is a central difference
along each of the 7 parameter directions.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.epipolar_correction import correct_matches


def reprojection_residuals(F, x1, x2):
    """(4N,) residuals [x1 - x1c, x2 - x2c] (pixels) for the optimal correction under F."""
    c1, c2 = correct_matches(F, x1, x2)
    return np.concatenate([(x1 - c1).ravel(), (x2 - c2).ravel()])


def reprojection_criterion(F, dF, x1h, x2h):
    """The distances to the optimal correction (review 3.6) and their Jacobian.

    The Jacobian is a central difference along each of the 7 parameter directions.

    Same parameters as :func:`~explorer.geometry.fundamental.criteria.epipolar_criterion`;
    r (M,) with M = 4N: x1 - x1c then x2 - x2c of :func:`reprojection_residuals` (pixels),
    and J (M, 7).
    """
    x1, x2 = x1h[:, :2], x2h[:, :2]
    r = reprojection_residuals(F, x1, x2)
    J = np.empty((r.size, dF.shape[1]))
    scale = np.linalg.norm(F)
    for q in range(dF.shape[1]):
        d = dF[:, q].reshape(3, 3)
        h = 1e-6 * scale / max(np.linalg.norm(d), 1e-300)
        J[:, q] = (reprojection_residuals(F + h * d, x1, x2) - reprojection_residuals(F - h * d, x1, x2)) / (2 * h)
    return r, J
