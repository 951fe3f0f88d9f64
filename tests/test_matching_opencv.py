"""OpenCV matchers on pairs with ground truth: precision and recall on the rendered corridor,
robust F and H from the matches scored on the real pairs' hand-annotated correspondences."""

import cv2
import numpy as np
import pytest

import explorer
from explorer.matching.evaluate import homography_truth, planar_truth, score_matches
from explorer.matching.points_opencv import match_opencv


@pytest.fixture(scope="module")
def corridor_truth():
    p = explorer.load_pair("synthetic_corridor")
    i1, i2 = p.load_images()
    l1, l2 = p.load_label_maps()
    Hs = p.plane_homographies()
    return i1.pixels, i2.pixels, planar_truth(l1, l2, Hs)


# measured on the rendered corridor (seed 1988): precision 0.96-0.97, recall 0.41-0.80;
# the bounds leave a margin for other OpenCV builds
BOUNDS = {"sift": (0.93, 0.6, 400), "orb": (0.92, 0.3, 800), "akaze": (0.92, 0.4, 400)}


@pytest.mark.slow
@pytest.mark.parametrize("method", ["sift", "orb", "akaze"])
def test_precision_and_recall_on_the_rendered_corridor(method, corridor_truth):
    a, b, truth = corridor_truth
    m = match_opencv(a, b, method)
    s = score_matches(m, truth)
    prec, rec, count = BOUNDS[method]
    assert s.precision >= prec and s.recall >= rec and s.n_correct >= count
    assert m.elapsed > 0 and m.n_keypoints[0] >= len(m) and np.all(m.scores >= 0) and np.all(m.scores <= 1)


@pytest.mark.parametrize("method", ["sift", "orb", "akaze"])
def test_robust_F_from_matches_fits_the_corridor_ground_truth(method):
    p = explorer.load_pair("corridor")
    a, b = (im.pixels for im in p.load_images())
    m = match_opencv(a, b, method)
    r = explorer.estimate_fundamental(m.x1, m.x2, "lmeds", rng=0)
    g1, g2 = p.matches(1)
    assert r and explorer.epipolar_rms(r.F, g1, g2) < 0.6  # measured 0.17-0.21 px


@pytest.mark.slow
def test_homography_from_sift_fits_the_whiteboard_validation():
    p = explorer.load_pair("whiteboard")
    a, b = (im.pixels for im in p.load_images())
    m = match_opencv(a, b, "sift")
    H, _ = cv2.findHomography(m.x1, m.x2, cv2.RANSAC, 3.0)
    v1, v2 = p.validation
    q = np.c_[v1, np.ones(len(v1))] @ H.T
    assert np.median(np.linalg.norm(q[:, :2] / q[:, 2:] - v2, axis=1)) < 3.0
    s = score_matches(m, homography_truth(p.reference["H"], p.image_sizes[1]), tolerance=5.0)
    assert s.n_correct >= 30


@pytest.mark.slow
def test_deterministic_and_options(corridor_truth):
    a, b, _ = corridor_truth
    m1, m2 = match_opencv(a, b, "orb", max_features=500), match_opencv(a, b, "orb", max_features=500)
    assert np.array_equal(m1.x1, m2.x1) and np.array_equal(m1.scores, m2.scores)
    assert m1.n_keypoints[0] <= 500
    loose = match_opencv(a, b, "sift", ratio=1.0, mutual=False)
    strict = match_opencv(a, b, "sift", ratio=0.6)
    assert len(loose) > len(strict)


def test_bad_input(corridor_truth):
    a, b, _ = corridor_truth
    with pytest.raises(ValueError, match="method"):
        match_opencv(a, b, "surf")
    with pytest.raises(ValueError, match="ratio"):
        match_opencv(a, b, ratio=1.5)
    with pytest.raises(ValueError, match="image2"):
        match_opencv(a, np.zeros((3, 3, 3, 3)))
    with pytest.raises(ValueError, match="max_features"):
        match_opencv(a, b, max_features=0)
