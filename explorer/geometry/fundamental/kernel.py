"""The fundamental-matrix kernel for the generic robust loops (7-point minimal solver).

Models live in the Hartley-normalized frame of all the matches (well conditioned, so that
many models can be ranked in float32); residuals are pixel distances; ``to_pixels`` maps a
model back to the pixel frame.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.epipolar import distance_basis, distances_from_basis
from explorer.geometry.fundamental.design import design_matrix, normalization
from explorer.geometry.fundamental.linear import eigen_solution
from explorer.geometry.fundamental.residual_forms import EpipolarForms
from explorer.geometry.fundamental.seven_point import has_repeated_matches, seven_point_batch
from explorer.geometry.homogeneous import to_homogeneous
from explorer.robust.lmeds import order_statistic


class FundamentalKernel:
    """``residual``: 'symmetric' (d1^2 + d2^2) or 'sampson'; both squared pixels."""

    sample_size = 7
    n_params = 7

    def __init__(self, x1: np.ndarray, x2: np.ndarray, residual: str = "symmetric"):
        self.norm = normalization(x1, x2)
        self.U = design_matrix(self.norm.x1, self.norm.x2)
        self.repeats = has_repeated_matches(self.norm.x1, self.norm.x2)  # a match twice in a sample
        self.x1h, self.x2h = to_homogeneous(self.norm.x1), to_homogeneous(self.norm.x2)
        # a pixel line (F x1) equals T2^T (Fn xn1): its gradient is s2 times the normalized one
        self.scales = (self.norm.T1[0, 0], self.norm.T2[0, 0])
        self.n = x1.shape[0]
        self.residual = residual
        self.forms = EpipolarForms(self.norm.x1, self.norm.x2, self.scales)
        self._bases = {}  # dtype -> the (15, N) basis of residuals_sq

    def fit_minimal(self, idx: np.ndarray):
        """Models (B, 3, 3, 3) and their validity (B, 3) of the 7-point subsamples ``idx`` (B, 7)."""
        return seven_point_batch(self.U[idx], repeats=self.repeats)

    def residuals_sq(self, models: np.ndarray) -> np.ndarray:
        """(M, N) squared residuals (pixels^2, this kernel's kind) of normalized models (M, 3, 3)."""
        dtype = np.float32 if models.shape[0] > 2 else np.float64
        basis = self._bases.get(dtype)
        if basis is None:  # built once per precision: the loops ask for one model at a time
            basis = self._bases[dtype] = distance_basis(self.x1h, self.x2h, dtype)
        return distances_from_basis(models, basis, self.residual, scales=self.scales)

    def ransac_costs(self, models: np.ndarray, t2: float, variant: str, best: int = 0) -> np.ndarray:
        """(M,) costs of many models on the Sampson distance, float32 ranking: minus the
        number of matches within t2 (px^2) ('ransac'), or sum min(d^2, t2) ('msac').

        ``best`` ('ransac'): the largest count so far. A model cannot beat it when its
        count among the first N - 3 best / 4 matches plus the 3 best / 4 others is at most
        ``best``; such models cost -best (no better than the best) without being counted
        on the others. The others' counts are the per-match tests of the full count."""
        if variant == "msac":
            return np.fmin(self.forms.sampson_sq(models), np.float32(t2)).sum(axis=1)
        rest = (3 * best) // 4
        coef = self.forms.count_coefficients(models, t2)  # once: the others' rows are taken from them
        if rest < 1:
            return -self.forms.counts(coef).astype(float)
        count = self.forms.counts(coef, slice(0, self.n - rest))
        win = count + rest > best
        if win.any():
            count[win] += self.forms.counts((coef[0][win], coef[1][win]), slice(self.n - rest, self.n))
        count[~win] = best
        return -count.astype(float)

    def median_sq(self, models: np.ndarray, h: int, bound: float = np.inf) -> np.ndarray:
        """(M,) order statistic h of each model's squared residuals (this kernel's kind); +inf
        for the models with at most h residuals below ``bound``
        (:func:`explorer.robust.lmeds.order_statistic`)."""
        r2 = self.forms.symmetric_sq(models) if self.residual == "symmetric" else self.forms.sampson_sq(models)
        return order_statistic(r2, h, bound)

    def fit(self, mask: np.ndarray):
        """The normalized 8-point fit (3, 3, rank 2) to the matches where ``mask`` (N,) is True, or None
        with fewer than 8."""
        if np.count_nonzero(mask) < 8:
            return None
        return eigen_solution(self.U[mask])

    def to_pixels(self, model: np.ndarray) -> np.ndarray:
        """The pixel F (3, 3), unit Frobenius norm, of a normalized-frame ``model`` (3, 3)."""
        F = self.norm.denormalize(model)
        return F / np.linalg.norm(F)

    def from_pixels(self, F: np.ndarray) -> np.ndarray:
        """The normalized-frame model (3, 3), unit Frobenius norm, of a pixel ``F`` (3, 3)."""
        Fn = self.norm.normalize(F)
        return Fn / np.linalg.norm(Fn)
