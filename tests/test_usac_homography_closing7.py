"""The robust H on few matches: the closing local optimisations (explorer.robust.usac._closing,
``CLOSING`` of explorer.planar.usac_homography), LO from the run's least-cost minimal models
after the loop.

On 30 matches with 70 % outliers (9 inliers of a plane), an all-inlier minimal model seldom
beats a locally optimised wrong consensus, so LO in the loop never sees one. The bound comes
from the noise: with the right consensus, the noise-free inliers lie within about
sigma sqrt(2 * 8 / 9) ~ 1.3 sigma (RMS transfer error; 8 parameters fitted to 9 matches with
noise sigma in both images) of the estimate; more than 3 sigma is a wrong consensus. The code
before the closing had 14 such scenes of these 60, it has 8.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import explorer
import explorer.planar.usac_homography as uh
from explorer.synthetic import plane_scene

SIGMA = 1.0


def _inlier_rms(H, sc) -> float:
    """RMS transfer error (px) of the noise-free inliers of ``sc`` under H (inf for none)."""
    if H is None:
        return np.inf
    inl = ~sc.outliers
    y = np.c_[sc.x1_true[inl], np.ones(inl.sum())] @ H.T
    return float(np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - sc.x2_true[inl]) ** 2, axis=1))))


def test_the_default_closes_local_optimisations():
    assert uh.CLOSING > 0


def test_tiny_sets_find_the_plane():
    wrong = 0
    for k in range(60):
        sc = plane_scene(30, rng=np.random.default_rng((11, 30, k)), noise=SIGMA, outlier_fraction=0.7)
        r = explorer.estimate_homography(sc.x1, sc.x2, rng=k)
        wrong += _inlier_rms(r.H if r else None, sc) > 3 * SIGMA
    assert wrong <= 10


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([200, 400]), st.sampled_from([0.3, 0.5]))
def test_the_closing_leaves_hundreds_of_matches_alone(seed, n, outliers):
    """On hundreds of matches a minimal model's cost is many outliers' loss above the locally
    optimised best's, beyond the closing's margin: the same H, to the bit, with and without."""
    sc = plane_scene(n, rng=np.random.default_rng(seed), noise=SIGMA, outlier_fraction=outliers)
    got = []
    for closing in (0, uh.CLOSING):
        saved, uh.CLOSING = uh.CLOSING, closing
        try:
            got.append(explorer.estimate_homography(sc.x1, sc.x2, rng=seed))
        finally:
            uh.CLOSING = saved
    assert got[0].info["local_optimizations"] == got[1].info["local_optimizations"]
    assert np.array_equal(got[0].H, got[1].H)
