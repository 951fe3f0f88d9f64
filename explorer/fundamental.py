"""The public ``estimate_fundamental``: the review's methods (numpy core) and, by name,
the anchor libraries (``opencv_*``, ``kornia_ransac``) for side-by-side comparisons."""

from __future__ import annotations

from explorer.adapters.fundamental import ANCHOR_METHODS, estimate_fundamental_anchor
from explorer.geometry.fundamental.estimate import FUNDAMENTAL_METHODS
from explorer.geometry.fundamental.estimate import estimate_fundamental as _core_estimate

ALL_METHODS = FUNDAMENTAL_METHODS + ANCHOR_METHODS


def estimate_fundamental(x1, x2, method: str = "lmeds", *, rng=None, **options):
    if method in ANCHOR_METHODS:
        return estimate_fundamental_anchor(x1, x2, method, rng=rng, **options)
    return _core_estimate(x1, x2, method, rng=rng, **options)


estimate_fundamental.__doc__ = (
    (_core_estimate.__doc__ or "")
    + """
    The names in ``explorer.ANCHOR_METHODS`` run OpenCV or kornia instead (see
    :func:`explorer.adapters.estimate_fundamental_anchor`).
    """
)
