"""Synthetic two-view data with exact ground truth (numpy only), seeded by ``rng``.

- :mod:`~explorer.synthetic.scenes`: random point scenes (the review's experiments, a pair
  built like its section 4 example) and matches of one plane.
- :mod:`~explorer.synthetic.planar`: piecewise-planar worlds (a textured corridor in the
  spirit of Faugeras & Lustman's Fig. 7, a planar calibration grid as in their Fig. 9).
- :mod:`~explorer.synthetic.render`: a ray-casting renderer of textured planar patches that
  also gives per-pixel plane labels and depths.
"""

from explorer.synthetic.scenes import (
    TwoViewScene,
    fundamental_from_motion,
    intrinsics,
    make_scene,
    perturb_matches,
    plane_scene,
    project,
    random_scene,
    rotation,
    zhang_like_scene,
)

__all__ = [
    "TwoViewScene",
    "fundamental_from_motion",
    "intrinsics",
    "make_scene",
    "perturb_matches",
    "plane_scene",
    "project",
    "random_scene",
    "rotation",
    "zhang_like_scene",
]
