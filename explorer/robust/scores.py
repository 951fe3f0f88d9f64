"""Scores of a model by its squared residuals: MSAC's truncated quadratic and MAGSAC++'s
loss marginalised over the noise scale.

A score maps squared residuals r^2 (pixels^2) to per-match losses in [0, 1] (an outlier
costs 1) and to IRLS weights in [0, 1]; a model's cost is the sum of the losses of all
matches, so that costs of different models on the same matches compare.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import special  # not scipy.stats: importing it costs ~0.5 s (the kalman filter's import test)

_TABLE = 4096  # entries of the MAGSAC++ look-up tables over [0, threshold^2]


class MsacScore:
    """MSAC (Torr and Zisserman 2000): rho(r) = min(r^2, t^2) / t^2 for the threshold t
    (pixels); the weights are 1 within t (plain least squares on the inliers), 0 beyond."""

    name = "msac"

    def __init__(self, threshold: float):
        self.threshold = float(threshold)
        self.t2 = self.threshold**2

    def loss(self, r2: np.ndarray) -> np.ndarray:
        """Per-match losses of squared residuals ``r2`` (any shape); NaN and inf cost 1."""
        return np.fmin(r2 * (1.0 / self.t2), 1.0)

    def weights(self, r2: np.ndarray) -> np.ndarray:
        """IRLS weights (same shape as ``r2``)."""
        return (r2 <= self.t2).astype(float)


class MagsacScore:
    """MAGSAC++ (Barath, Noskova, Ivashechkin and Matas, CVPR 2020).

    The noise sigma is unknown, uniform on [0, sigma_max], sigma_max = threshold / k with
    k the 0.99 quantile of the chi distribution with ``dof`` degrees of freedom (the
    residual of a match in its 4-dimensional joint space has 4). The IRLS weight of a
    residual r is its likelihood as an inlier integrated over sigma,
    ``w(r) = G((dof-1)/2, r^2 / (2 sigma_max^2)) - G((dof-1)/2, k^2 / 2)`` for r below the
    threshold (G the upper incomplete gamma function), 0 beyond, and the loss is
    ``rho(r) = int_0^r s w(s) ds`` (so that ``rho'(r) / r = w``), scaled so that
    ``rho(threshold) = 1``. Both are functions of r / threshold alone: tabulated once
    (:func:`_magsac_tables`)."""

    name = "magsac"

    def __init__(self, threshold: float, dof: int = 4):
        self.threshold = float(threshold)
        self.t2 = self.threshold**2
        self._w, self._rho = _magsac_tables(dof)
        self._scale = _TABLE / self.t2

    def _index(self, r2):
        return np.fmin(r2 * self._scale, _TABLE).astype(np.int32)  # fmin: NaN and inf cost as outliers

    def loss(self, r2: np.ndarray) -> np.ndarray:
        """Per-match losses of squared residuals ``r2`` (any shape), in [0, 1]."""
        return self._rho[self._index(r2)]

    def weights(self, r2: np.ndarray) -> np.ndarray:
        """IRLS weights (same shape as ``r2``), 1 at r = 0, 0 from the threshold on."""
        return self._w[self._index(r2)].astype(float)


@functools.lru_cache(maxsize=8)
def _magsac_tables(dof: int):
    """(w, rho) (TABLE + 1,) float32, read-only: MagsacScore's weights and losses on the grid
    r^2 = u t^2, u = 0, 1 / TABLE, ..., 1. Both are functions of u alone (r^2 / (2 sigma_max^2)
    = u k^2 / 2, and both are normalised: w by w(0), rho by rho(t)), so one pair of tables
    serves every threshold: built once per ``dof`` (the gamma functions cost ~0.5 ms, which
    the sigma-consensus of the robust defaults paid on every call at its measured threshold)."""
    k = float(np.sqrt(special.chdtri(dof, 0.01)))  # the 0.99 quantile of chi^2_dof
    a = (dof - 1) / 2.0
    u = np.linspace(0.0, 1.0, _TABLE + 1)
    w = np.maximum(special.gammaincc(a, u * (k * k / 2.0)) - special.gammaincc(a, k * k / 2.0), 0.0)
    # rho = int s w(s) ds = 1/2 int w d(s^2): the trapezoid rule on the grid
    rho = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(u))])
    w[-1] = 0.0  # the threshold itself: exactly 0 whatever the rounding of the two gammas
    tables = (w / w[0]).astype(np.float32), (rho / rho[-1]).astype(np.float32)
    for t in tables:
        t.flags.writeable = False
    return tables


SCORES = {"msac": MsacScore, "magsac": MagsacScore}


@functools.lru_cache(maxsize=64)
def make_score(name: str, threshold: float):
    """The score ``name`` ('msac' or 'magsac') at ``threshold`` pixels (cached: the
    MAGSAC++ tables are built once per threshold)."""
    if name not in SCORES:
        raise ValueError(f"score must be one of {sorted(SCORES)}, got {name!r}")
    return SCORES[name](float(threshold))
