"""The sample budget of the robust H (explorer.estimate_homography's ``usac``): at most
MAX_SAMPLES (100,000) samples, as for F. The old cap of 10,000 cut the stopping rule short at
90 % outliers: one all-inlier 4-sample among 20 inliers of 200 matches has probability
7.5e-5, so 10,000 samples miss the plane 47 % of the time, 100,000 samples 0.06 %."""

from __future__ import annotations

import numpy as np
import pytest

import explorer
from explorer._validate import MAX_SAMPLES
from explorer.synthetic import plane_scene


def _scene(seed):
    sc = plane_scene(200, rng=np.random.default_rng((7, seed)), noise=0.5, outlier_fraction=0.9)
    return sc, sc.x1_true[~sc.outliers], sc.x2_true[~sc.outliers]


def _transfer_rms(H, g1, g2):
    y = np.c_[g1, np.ones(len(g1))] @ H.T
    return float(np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - g2) ** 2, axis=1))))


@pytest.mark.slow
def test_ninety_percent_outliers_find_the_plane_on_every_seed():
    for seed in range(6):  # with the old cap, all six succeed with probability 0.53^6 = 2 %
        sc, g1, g2 = _scene(seed)
        r = explorer.estimate_homography(sc.x1, sc.x2, rng=seed)
        assert r, r
        # 20 inliers at 0.5 px in both images: the fit's error at the points is about
        # 0.5 sqrt(2) sqrt(8 / 20) = 0.45 px; three times that bounds it (a wrong plane: > 50 px)
        assert _transfer_rms(r.H, g1, g2) < 3 * 0.5 * np.sqrt(2) * np.sqrt(8 / len(g1)), seed
        assert 10_000 < r.iterations <= MAX_SAMPLES
