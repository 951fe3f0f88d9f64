"""Side-by-side adapters to the anchor libraries (OpenCV, kornia), outside the numpy core.

Each adapter takes (N, 2) pixel matches and returns the same
:class:`~explorer.FundamentalResult` as :func:`explorer.estimate_fundamental` (or an
:class:`~explorer.EstimationFailure`), so that every comparison table can put the anchors
beside the review's methods. The libraries are imported lazily.
"""

from explorer.adapters.fundamental import ANCHOR_METHODS, estimate_fundamental_anchor

__all__ = ["ANCHOR_METHODS", "estimate_fundamental_anchor"]
