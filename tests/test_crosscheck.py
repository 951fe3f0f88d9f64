"""Cross-checks against OpenCV and kornia, which implement some of the same methods."""

import cv2
import kornia
import numpy as np
import pytest
import torch

import explorer
from explorer.synthetic import random_scene
from tests.conftest import f_error


def test_normalized_eight_point_equals_opencv(scene):
    F = explorer.estimate_fundamental(scene.x1, scene.x2, "normalized", degeneracy_check=False).F
    G, _ = cv2.findFundamentalMat(scene.x1, scene.x2, cv2.FM_8POINT)
    # OpenCV scales by the mean distance sqrt(2) too, but solves in its own way
    assert f_error(F, G) < 1e-6


def test_seven_point_solutions_equal_opencv(rng):
    for _ in range(10):
        s = random_scene(7, rng=rng, noise=0.0)
        ours = explorer.estimate_fundamental(s.x1, s.x2, "seven_point").solutions
        G, _ = cv2.findFundamentalMat(s.x1, s.x2, cv2.FM_7POINT)
        theirs = [G[3 * k : 3 * k + 3] for k in range(G.shape[0] // 3)]
        assert len(ours) == len(theirs)
        # OpenCV's 7-point leaves residuals of about 1e-5 px on exact data, ours about 1e-13
        for T in theirs:
            assert min(f_error(T, F) for F in ours) < 1e-4
        worst = [np.abs(explorer.sampson_residuals(F, s.x1, s.x2)).max() for F in ours]
        assert max(worst) < 1e-9


def test_lmeds_agrees_with_opencv_lmeds():
    s = random_scene(400, rng=np.random.default_rng(9), noise=0.5, outlier_fraction=0.3)
    ours = explorer.estimate_fundamental(s.x1, s.x2, "lmeds", rng=0)
    theirs = explorer.estimate_fundamental(s.x1, s.x2, "opencv_lmeds", rng=0)
    assert ours and theirs
    d = explorer.fundamental_distance(ours.F, theirs.F, s.image_size, 5000, rng=0)
    assert d < 1.0
    assert np.mean(ours.inliers == theirs.inliers) > 0.95


def test_sampson_residuals_equal_opencv(scene):
    r = explorer.sampson_residuals(scene.F, scene.x1, scene.x2)
    h1 = np.c_[scene.x1, np.ones(len(scene.x1))]
    h2 = np.c_[scene.x2, np.ones(len(scene.x2))]
    theirs = [cv2.sampsonDistance(a[:, None], b[:, None], scene.F) for a, b in zip(h1, h2)]
    assert np.allclose(r**2, theirs, rtol=1e-9)


def test_epipolar_lines_equal_opencv(scene):
    ours = explorer.epipolar_lines(scene.F, scene.x1, from_image=1)
    theirs = cv2.computeCorrespondEpilines(scene.x1.reshape(-1, 1, 2), 1, scene.F).reshape(-1, 3)
    # both scale lines to a^2 + b^2 = 1; the sign may differ
    sign = np.sign(np.einsum("ij,ij->i", ours, theirs))[:, None]
    assert np.allclose(ours, sign * theirs, atol=1e-6)


def test_normalized_eight_point_equals_kornia(scene):
    F = explorer.estimate_fundamental(scene.x1, scene.x2, "normalized", degeneracy_check=False).F
    G = kornia.geometry.epipolar.find_fundamental(
        torch.from_numpy(scene.x1)[None], torch.from_numpy(scene.x2)[None], method="8POINT"
    )[0].numpy()
    assert f_error(F, G) < 1e-6


@pytest.mark.slow
def test_anchor_adapters_return_our_result_type(scene):
    for m in explorer.ANCHOR_METHODS:
        r = explorer.estimate_fundamental(scene.x1, scene.x2, m, rng=0)
        assert r and r.method == m and r.F.shape == (3, 3) and r.residuals.shape == (len(scene.x1),)
        assert r.rms < 1.0
    with pytest.raises(ValueError, match="bogus"):
        explorer.estimate_fundamental(scene.x1, scene.x2, "opencv_ransac", bogus=1)
