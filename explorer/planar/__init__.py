"""The piecewise-planar engine of Faugeras & Lustman (1988), numpy only.

- :func:`estimate_homography` (points, lines, segments; a33, DLT, Kalman, RANSAC, LMedS);
- :func:`decompose_homography`, :func:`decompose_pixel_homography`, :func:`prune`
  (the eight candidates and their pruning, sections 4-5);
- :mod:`~explorer.planar.disambiguation` (section 6);
- :func:`grow_planes` (hypothesis, prediction and verification, section 9; its two modes
  :func:`group_planes` and :func:`match_planes` on one :class:`GrowthOptions`);
- :func:`calibrate_from_grid` (section 11).
"""

from explorer.planar.calibration import calibrate_from_grid
from explorer.planar.decomposition import (
    compose_homography,
    decompose_homography,
    decompose_pixel_homography,
    prune,
)
from explorer.planar.disambiguation import by_known_angle, by_second_plane, by_third_view
from explorer.planar.epipolar_transfer import fundamental_from_plane_motion, points_from_line_match
from explorer.planar.growing import PlaneGrowth, group_planes, grow_planes, match_planes
from explorer.planar.growth_options import GrowthOptions
from explorer.planar.homography import HOMOGRAPHY_METHODS, HomographyResult, estimate_homography

__all__ = [
    "HOMOGRAPHY_METHODS",
    "GrowthOptions",
    "HomographyResult",
    "PlaneGrowth",
    "by_known_angle",
    "by_second_plane",
    "by_third_view",
    "calibrate_from_grid",
    "compose_homography",
    "decompose_homography",
    "decompose_pixel_homography",
    "estimate_homography",
    "fundamental_from_plane_motion",
    "group_planes",
    "grow_planes",
    "match_planes",
    "points_from_line_match",
    "prune",
]
