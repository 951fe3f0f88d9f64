"""The public ``estimate_fundamental``: the review's methods (numpy core) and, by name,
the anchor libraries (``opencv_*``, ``kornia_ransac``) for side-by-side comparisons."""

from __future__ import annotations

from explorer import _validate as v
from explorer.adapters.fundamental import ANCHOR_METHODS, estimate_fundamental_anchor
from explorer.geometry import epipolar as _epi
from explorer.geometry.fundamental.estimate import FUNDAMENTAL_METHODS
from explorer.geometry.fundamental.estimate import estimate_fundamental as _core_estimate
from explorer.threads import one_blas_thread

ALL_METHODS = FUNDAMENTAL_METHODS + ANCHOR_METHODS


@one_blas_thread
def estimate_fundamental(x1, x2, method: str = "usac", *, rng=None, **options):
    if method in ANCHOR_METHODS:
        return estimate_fundamental_anchor(x1, x2, method, rng=rng, **options)
    return _core_estimate(x1, x2, method, rng=rng, **options)


estimate_fundamental.__doc__ = (
    (_core_estimate.__doc__ or "")
    + """
    The names in ``explorer.ANCHOR_METHODS`` run OpenCV or kornia instead (see
    :func:`explorer.adapters.estimate_fundamental_anchor`). The call runs with one BLAS
    thread (:mod:`explorer.threads`).
    """
)


def epipolar_lines(F, x, *, from_image: int = 1):
    """Epipolar lines (N, 3), a x + b y + c = 0 with a^2 + b^2 = 1, of (N, 2) pixel points:
    in image 2 of points of image 1 (F x1) when ``from_image=1``, in image 1 of points of
    image 2 (F^T x2) when 2."""
    v.choice(from_image, "from_image", (1, 2))
    return _epi.epipolar_lines(v.as_matrix3(F, "F"), v.as_points(x, "x"), from_image=from_image)


def epipoles(F):
    """Homogeneous unit epipoles (e1, e2), each (3,): F e1 = 0 (image 1), F^T e2 = 0 (image 2)."""
    return _epi.epipoles(v.as_matrix3(F, "F"))


def symmetric_residuals(F, x1, x2):
    """(N,) per-match RMS of the two point-to-epipolar-line distances, pixels."""
    x1, x2 = v.as_matches(x1, x2)
    return _epi.symmetric_residuals(v.as_matrix3(F, "F"), x1, x2)


def sampson_residuals(F, x1, x2):
    """(N,) signed gradient-weighted (Sampson) residuals, pixels (review section 3.5)."""
    x1, x2 = v.as_matches(x1, x2)
    return _epi.sampson_residuals(v.as_matrix3(F, "F"), x1, x2)
