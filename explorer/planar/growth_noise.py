"""The noise scale of a grouping run: fixed, or marginalised over sigma (issue 12, finding 4).

Real planes' least-squares residual medians range 0.4-4.8 px, and the energy's data cost
truncated at a fixed sigma of 1 px (a 4.3 px transfer gate) leaves the matches of the
noisier planes on no plane; estimating sigma from gated residuals is biased low (the gate
cuts the tail it would be estimated from). MAGSAC++ (Barath et al., CVPR 2020) instead
integrates the inlier likelihood over sigma uniform on [0, sigma_max]. Here the energy's
data cost of a match -- which both chooses the planes and re-assigns the matches -- is
MAGSAC++'s loss of its noise-only residual (:class:`explorer.robust.scores.MagsacScore`,
reused with the 2 degrees of freedom of a point match's residual of eq. 17), and a plane's
matches are those inside sigma_max's gate.

The growth itself (the Kalman filter's gate of eqs. 28-29 and the robust re-growth) keeps
the filter's fixed noise ``FIXED_SIGMA``: it only proposes planes, and the energy then
recovers each plane's noisier matches. Grown under sigma_max's gate throughout, the grouping
measured worse (6.4 % against 3.4-4.0 % over the 11 scenes, 3 seeds) and slower. But a plane
whose noise is well above 1 px cannot grow under the 1 px gate at all, so while no plane is
chosen, a round that follows one that lowered the energy no further grows at sigma_max (the
noise toggles on each such round; :func:`explorer.planar.growth_pool.group_energy`). After
every such round, planes chosen or not (the rule before), these rounds cost accuracy and time
on the 11 development scenes (docs/benchmarks/planes.md): they rescue a noisy scene from
losing every plane, not a scene whose planes the 1 px rounds have found.

``SIGMA_MAX`` = 3 px, fixed before any measurement: the reprojection threshold that
OpenCV's findHomography defaults to and the sequential MAGSAC anchor uses
(benchmarks/anchors.py), the largest noise a feature matcher's inliers are commonly
granted; its 99 % transfer gate is 12.9 px. 2 and 4 px are measured beside it
(docs/benchmarks/planes.md), not to choose it.
"""

from __future__ import annotations

import numpy as np

from explorer.planar.growth_energy import data_costs
from explorer.robust.scores import MagsacScore

SIGMA_MAX = 3.0  # px: the upper noise marginalised over (module docstring)
FIXED_SIGMA = 1.0  # px: the filter's noise where sigma is not given (the growth; greedy and matching mode)
# Rounds grown at sigma_max only while no plane is chosen (False: after every round that lowered
# the energy no further, the rule before; kept for the benchmark's comparison).
RESCUE_WITHOUT_PLANES_ONLY = True
_DOF = 2  # a point match's residual of eq. (17): two equations


class NoiseModel:
    """How the data costs of a grouping run come from the squared noise-only Mahalanobis
    distances d (any shape; chi-square with 2 dof on the plane, in units of ``sigma``) and
    the ``gate`` (the chi-square quantile of eq. 29).

    ``sigma`` (px): the noise the frames and the filter are built with. ``sigma_max`` (px):
    the upper end of the marginalisation, or None for a fixed sigma. A cost is in [0, 1] (1
    off the plane): min(d, gate) / gate for a fixed sigma; for a marginalised one MAGSAC++'s
    loss of d rescaled to sigma_max, whose gate is then ``gate`` at sigma_max (at a 99 %
    confidence MagsacScore's own quantile: sigma uniform on [0, sigma_max] exactly)."""

    def __init__(self, sigma: float, gate: float, sigma_max: float | None = None):
        self.sigma, self.gate, self.sigma_max = float(sigma), float(gate), sigma_max
        self.marginalised = sigma_max is not None
        self._score = MagsacScore(np.sqrt(self.gate), dof=_DOF) if self.marginalised else None
        self._ratio = 1.0 if sigma_max is None else (self.sigma / float(sigma_max)) ** 2

    def costs(self, d) -> np.ndarray:
        """Data costs (same shape as d) in [0, 1]; NaN and inf cost 1."""
        if self._score is None:
            return data_costs(d, self.gate)
        return self._score.loss(np.asarray(d, dtype=float) * self._ratio).astype(float)


def noise_model(sigma, grouping_energy: bool, gate: float) -> NoiseModel:
    """The :class:`NoiseModel` of ``grow_planes``'s ``sigma``: None marginalises over
    [0, ``SIGMA_MAX``] in the energy grouping (the filter at ``FIXED_SIGMA``) and means
    ``FIXED_SIGMA`` elsewhere; a number forces that sigma everywhere (no marginalisation)."""
    if sigma is None:
        return NoiseModel(FIXED_SIGMA, gate, SIGMA_MAX if grouping_energy else None)
    return NoiseModel(sigma, gate)
