"""The result of an estimation of F."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from explorer.failure import EstimationSuccess
from explorer.geometry.epipolar import epipole_pixels, epipoles, rms


@dataclass
class FundamentalResult(EstimationSuccess):
    """A successful estimate of F (truthy).

    Attributes
    ----------
    F : (3, 3) rank-2 matrix with x2^T F x1 = 0, unit Frobenius norm, sign rule of
        docs/conventions.md.
    inliers : (N,) bool, the matches the method kept (all True for non-robust methods).
    residuals : (N,) per-match RMS of the two point-to-epipolar-line distances, pixels.
    method : the method name; ``options`` the options it ran with.
    iterations : subsamples drawn (robust), LM or reweighting iterations (iterative).
    elapsed : seconds of wall time.
    warnings : tuple of str (e.g. planar degeneracy).
    solutions : every candidate F (the 7-point method's 1 or 3; else just F).
    info : method-specific diagnostics (e.g. LMedS median, robust sigma, map switches).
    model_selection : :class:`explorer.geometry.model_selection.ModelSelection`, GRIC
        between F and the homography of the dominant plane of the inliers (its matches,
        its share of the inliers); None when the degeneracy check was off.
    """

    model_kind: ClassVar[str] = "fundamental"

    F: np.ndarray
    inliers: np.ndarray
    residuals: np.ndarray
    method: str
    iterations: int = 0
    elapsed: float = 0.0
    warnings: tuple = ()
    solutions: tuple = ()
    options: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    model_selection: object = None

    @property
    def epipoles(self) -> tuple[np.ndarray, np.ndarray]:
        """Homogeneous unit epipoles (e1 in image 1, e2 in image 2)."""
        return epipoles(self.F)

    @property
    def epipole_pixels(self) -> tuple[np.ndarray, np.ndarray]:
        """Epipoles in pixels (2,) each; +/-inf where an epipole is at infinity."""
        e1, e2 = self.epipoles
        return epipole_pixels(e1), epipole_pixels(e2)

    @property
    def rms(self) -> float:
        """RMS point-to-epipolar-line distance over the inliers, pixels (Table 1's RMS)."""
        return rms(self.residuals[self.inliers])

    @property
    def n_inliers(self) -> int:
        """The number of inliers (True entries of ``inliers``)."""
        return int(np.count_nonzero(self.inliers))

    def __str__(self) -> str:
        e1, e2 = self.epipole_pixels
        return (
            f"{self.method}: {self.n_inliers}/{self.inliers.size} inliers, RMS {self.rms:.3f} px, "
            f"e1 = ({e1[0]:.1f}, {e1[1]:.1f}), e2 = ({e2[0]:.1f}, {e2[1]:.1f}), "
            f"{self.iterations} iterations, {self.elapsed * 1e3:.1f} ms"
        )
