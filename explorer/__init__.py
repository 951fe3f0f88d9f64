"""explorer: two-view geometry made visible, on a numpy core.

Conventions (docs/conventions.md): pixels with the origin at the top-left pixel; points
(N, 2); lines (N, 3) with a x + b y + c = 0; x2^T F x1 = 0; x2 ~ H x1; X2 = R X1 + t.
"""

from explorer import export  # a callable module: explorer.export(reconstruction, path)
from explorer.adapters.fundamental import ANCHOR_METHODS
from explorer.failure import EstimationFailure, FailedEstimationError
from explorer.fundamental import (
    ALL_METHODS,
    epipolar_lines,
    epipoles,
    estimate_fundamental,
    sampson_residuals,
    symmetric_residuals,
)
from explorer.geometry.fundamental.compare import epipolar_rms, frobenius_difference, fundamental_distance
from explorer.geometry.fundamental.estimate import FUNDAMENTAL_METHODS
from explorer.geometry.fundamental.result import FundamentalResult
from explorer.geometry.fundamental.uncertainty import (
    EpipolarBand,
    FundamentalCovariance,
    covariance_analytic,
    covariance_monte_carlo,
    epipolar_band,
)
from explorer.homography import estimate_homography
from explorer.images import LoadedImage, load_image
from explorer.matches_io import load_matches, save_matches
from explorer.pairs import Pair, list_pairs, load_pair
from explorer.planar import (
    HOMOGRAPHY_METHODS,
    calibrate_from_grid,
    decompose_homography,
    decompose_pixel_homography,
    grow_planes,
    prune,
)
from explorer.reconstruction import TRIANGULATION_METHODS, triangulate

__all__ = [
    "ALL_METHODS",
    "ANCHOR_METHODS",
    "FUNDAMENTAL_METHODS",
    "HOMOGRAPHY_METHODS",
    "TRIANGULATION_METHODS",
    "EpipolarBand",
    "EstimationFailure",
    "FailedEstimationError",
    "FundamentalCovariance",
    "FundamentalResult",
    "LoadedImage",
    "Pair",
    "calibrate_from_grid",
    "covariance_analytic",
    "covariance_monte_carlo",
    "decompose_homography",
    "decompose_pixel_homography",
    "epipolar_band",
    "export",
    "epipolar_lines",
    "epipolar_rms",
    "epipoles",
    "estimate_fundamental",
    "estimate_homography",
    "frobenius_difference",
    "fundamental_distance",
    "grow_planes",
    "list_pairs",
    "load_image",
    "load_matches",
    "load_pair",
    "prune",
    "sampson_residuals",
    "save_matches",
    "symmetric_residuals",
    "triangulate",
]
__version__ = "0.1.0"
