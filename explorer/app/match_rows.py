"""Row operations on the app's paired arrays (matches ``x1``, ``x2`` (N, 2), segment matches
``s1``, ``s2`` (M, 4)): appending without duplicates, and the rows a residual test keeps.
No geometry: the residuals are the current estimate's (see :mod:`explorer.app.controller`)."""

from __future__ import annotations

import numpy as np


def appended(old1, old2, new1, new2) -> tuple[np.ndarray, np.ndarray]:
    """(old1 + new1, old2 + new2): the new rows after the old ones, except those identical
    (in both images) to an old row or to an earlier new row. The old rows are kept as they
    are, duplicates among them included (they are the user's).

    old1, old2 : (N, c) paired rows; new1, new2 : (K, c); returns two (N + K', c) arrays."""
    old1, old2 = np.asarray(old1, float), np.asarray(old2, float)
    cols = old1.shape[1]
    new1, new2 = np.asarray(new1, float).reshape(-1, cols), np.asarray(new2, float).reshape(-1, cols)
    both = np.vstack([np.hstack([old1, old2]), np.hstack([new1, new2])])
    if not len(both):
        return old1, old2
    _, first, inverse = np.unique(both, axis=0, return_index=True, return_inverse=True)
    rows = np.arange(len(both))
    keep = (rows < len(old1)) | (first[inverse.reshape(-1)] == rows)
    return both[keep, :cols], both[keep, cols:]


def kept_rows(residuals, inliers, *, outliers: bool = False, above: float | None = None) -> np.ndarray:
    """(N,) bool: the rows that stay when the outliers (``outliers=True``) and/or the rows of
    residual > ``above`` (px) are deleted. residuals (N,) px, inliers (N,) bool."""
    r = np.asarray(residuals, float)
    keep = np.ones(len(r), bool)
    if outliers:
        keep &= np.asarray(inliers, bool)
    if above is not None:
        keep &= ~(r > float(above))
    return keep
