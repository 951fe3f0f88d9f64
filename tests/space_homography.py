"""A test helper: the 4 x 4 homography between two sets of space points."""

import numpy as np


def fit_space_homography(X, Y) -> np.ndarray:
    """The 4 x 4 T with Y ~ T X for homogeneous points X, Y (N, 4), by DLT on its 15
    parameters (the 6 cross-ratio equations of each point)."""
    rows = []
    for x, y in zip(X, Y, strict=True):  # y ~ T x: y_i (T x)_j - y_j (T x)_i = 0
        for i in range(4):
            for j in range(i + 1, 4):
                r = np.zeros(16)
                r[4 * j : 4 * j + 4] += y[i] * x
                r[4 * i : 4 * i + 4] -= y[j] * x
                rows.append(r)
    return np.linalg.svd(np.array(rows))[2][-1].reshape(4, 4)
