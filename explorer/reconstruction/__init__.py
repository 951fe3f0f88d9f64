"""Projective and metric reconstruction from two views (Zhang's review, appendix A), numpy only.

- :mod:`~explorer.reconstruction.cameras`: the canonical projective pair of F (A.2.1), the
  metric pair from E with the cheirality choice, the projective-to-metric upgrade;
- :mod:`~explorer.reconstruction.triangulation`: linear (eigen, t = 1), iterative linear,
  nonlinear and Hartley-Sturm optimal triangulation (A.3), with points behind a camera or at
  infinity flagged.
"""

from explorer.reconstruction.cameras import (
    CameraPair,
    cameras_from_fundamental,
    choose_motion,
    metric_cameras,
    metric_upgrade,
    motions_from_essential,
)
from explorer.reconstruction.triangulation import (
    TRIANGULATION_METHODS,
    Triangulation,
    fundamental_from_cameras,
    triangulate,
)

__all__ = [
    "TRIANGULATION_METHODS",
    "CameraPair",
    "Triangulation",
    "cameras_from_fundamental",
    "choose_motion",
    "fundamental_from_cameras",
    "metric_cameras",
    "metric_upgrade",
    "motions_from_essential",
    "triangulate",
]
