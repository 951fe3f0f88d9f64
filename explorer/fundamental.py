"""The public ``estimate_fundamental``: the review's methods (numpy core) and, by name,
the anchor libraries (``opencv_*``, ``kornia_ransac``) for side-by-side comparisons."""

from __future__ import annotations

from explorer import _validate as v
from explorer.adapters.fundamental import ANCHOR_METHODS, estimate_fundamental_anchor
from explorer.failure import estimator_of
from explorer.geometry import epipolar as _epi
from explorer.geometry.fundamental.estimate import FUNDAMENTAL_METHODS
from explorer.geometry.fundamental.estimate import estimate_fundamental as _core_estimate
from explorer.threads import one_blas_thread

ALL_METHODS = FUNDAMENTAL_METHODS + ANCHOR_METHODS


@estimator_of("fundamental")
@one_blas_thread
def estimate_fundamental(x1, x2, method: str = "usac", *, rng=None, **options):  # noqa: D103 (set below)
    if method in ANCHOR_METHODS:
        return estimate_fundamental_anchor(x1, x2, method, rng=rng, **options)
    return _core_estimate(x1, x2, method, rng=rng, **options)


_ANCHORS_NOTE = """Notes
    -----
    The names in ``explorer.ANCHOR_METHODS`` run OpenCV or kornia instead (see
    :func:`explorer.adapters.estimate_fundamental_anchor`). The call runs with one BLAS
    thread (:mod:`explorer.threads`).

    """
_CORE_DOC = (_core_estimate.__doc__ or "").rstrip() + "\n"
# the core's docstring with the note on the anchors before its Examples (numpy order)
estimate_fundamental.__doc__ = (
    _CORE_DOC.replace("Examples\n", _ANCHORS_NOTE + "Examples\n", 1)
    if "Examples\n" in _CORE_DOC
    else _CORE_DOC + "\n    " + _ANCHORS_NOTE
)


def epipolar_lines(F, x, *, from_image: int = 1):
    """Epipolar lines of pixel points, normalized so that a^2 + b^2 = 1.

    Parameters
    ----------
    F : (3, 3) array
        Fundamental matrix, x2^T F x1 = 0 (docs/conventions.md).
    x : (N, 2) array
        Pixels of image ``from_image`` (origin at the top-left pixel).
    from_image
        1 for the lines F x1 in image 2 of points of image 1; 2 for the lines
        F^T x2 in image 1 of points of image 2.

    Returns
    -------
    (N, 3) lines (a, b, c), a x + b y + c = 0 in the other image's pixels; then a x + b y + c
    is the signed distance in pixels of a point (x, y) to the line.

    Examples
    --------
    A pure sideways translation: the epipolar line of a point is its own row.

    >>> import numpy as np, explorer
    >>> F = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    >>> explorer.epipolar_lines(F, np.array([[100.0, 40.0]])).round(6).tolist()
    [[0.0, -1.0, 40.0]]
    """
    v.choice(from_image, "from_image", (1, 2))
    return _epi.epipolar_lines(v.as_matrix3(F, "F"), v.as_points(x, "x"), from_image=from_image)


def epipoles(F):
    """The epipoles of F, homogeneous and of unit norm.

    Parameters
    ----------
    F : (3, 3) array
        Fundamental matrix of rank 2, x2^T F x1 = 0.

    Returns
    -------
    (e1, e2), each (3,): F e1 = 0 (e1 in image 1), F^T e2 = 0 (e2 in image 2). An epipole at
    infinity has a third coordinate of 0; ``FundamentalResult.epipole_pixels`` gives pixels.

    Examples
    --------
    >>> import numpy as np, explorer
    >>> F = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    >>> e1, e2 = explorer.epipoles(F)
    >>> np.abs(e1).round(6).tolist(), np.abs(e2).round(6).tolist()  # at infinity along x
    ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    """
    return _epi.epipoles(v.as_matrix3(F, "F"))


def symmetric_residuals(F, x1, x2):
    """Per-match RMS of the two point-to-epipolar-line distances (the review's Table 1 RMS).

    Parameters
    ----------
    F : (3, 3) array
        Fundamental matrix, x2^T F x1 = 0.
    x1, x2 : (N, 2) array
        Matched pixels in image 1 and image 2.

    Returns
    -------
    (N,) sqrt((d(x2, F x1)^2 + d(x1, F^T x2)^2) / 2), pixels.

    Examples
    --------
    >>> import numpy as np, explorer
    >>> F = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    >>> x1 = np.array([[100.0, 40.0], [10.0, 10.0]])
    >>> x2 = np.array([[150.0, 40.0], [60.0, 13.0]])  # the second one 3 px off its row
    >>> explorer.symmetric_residuals(F, x1, x2).round(6).tolist()
    [0.0, 3.0]
    """
    x1, x2 = v.as_matches(x1, x2)
    return _epi.symmetric_residuals(v.as_matrix3(F, "F"), x1, x2)


def sampson_residuals(F, x1, x2):
    """Signed gradient-weighted (Sampson) residuals (review section 3.5, eq. 14).

    Parameters
    ----------
    F, x1, x2
        As for :func:`symmetric_residuals`.

    Returns
    -------
    (N,) x2^T F x1 / sqrt((F x1)_1^2 + (F x1)_2^2 + (F^T x2)_1^2 + (F^T x2)_2^2), pixels: to
    first order, the distance of the match (x1, x2) in R^4 to the variety x2^T F x1 = 0.

    Examples
    --------
    >>> import numpy as np, explorer
    >>> F = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    >>> float(explorer.sampson_residuals(F, [[10.0, 10.0]], [[60.0, 13.0]])[0].round(6))
    -2.12132
    """
    x1, x2 = v.as_matches(x1, x2)
    return _epi.sampson_residuals(v.as_matrix3(F, "F"), x1, x2)
