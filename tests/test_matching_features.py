"""Harris + ZNCC and kornia matchers: accuracy on a synthetic pair with an exact homography
and on the corridor pair, determinism, bad input, and learned matchers without weights."""

import importlib
import os
import socket
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

import explorer
from explorer.matching.harris import harris_corners, match_harris, zncc_windows
from explorer.matching.kornia_features import (
    LEARNED_MATCHERS,
    WEIGHT_FILES,
    learned_matcher_status,
    match_kornia_sift,
    match_learned,
)

ROOT = Path(__file__).resolve().parent.parent
CORRIDOR = ROOT / "sample_pairs" / "corridor"
H_SHAPE = (480, 640)


def textured_image(rng, shape=H_SHAPE) -> np.ndarray:
    """Grey uint8 image of random rectangles and ellipses over smoothed noise: corners and texture."""
    h, w = shape
    img = np.full((h, w), rng.uniform(60, 190))
    for _ in range(400):
        x0, y0 = rng.uniform(-20, w), rng.uniform(-20, h)
        a, b = rng.uniform(4, 40, 2)
        val = float(rng.uniform(0, 255))
        if rng.random() < 0.5:
            cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + a), int(y0 + b)), val, -1)
        else:
            cv2.ellipse(img, (int(x0), int(y0)), (int(a / 2), int(b / 2)), float(rng.uniform(0, 180)), 0, 360, val, -1)
    noise = cv2.GaussianBlur(rng.normal(0, 60, (h, w)), (0, 0), 3.0)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 1.0) + noise, 0, 255).astype(np.uint8)


def mild_homography(shape=H_SHAPE) -> np.ndarray:
    """3 degrees of rotation and scale 1.03 about the centre, (15, -10) px of translation, slight perspective."""
    h, w = shape
    c, s = 1.03 * np.cos(np.deg2rad(3)), 1.03 * np.sin(np.deg2rad(3))
    to_centre = np.array([[1, 0, -w / 2], [0, 1, -h / 2], [0, 0, 1.0]])
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    persp = np.array([[1, 0, 0], [0, 1, 0], [2e-5, -1.5e-5, 1]])
    back = np.array([[1, 0, w / 2 + 15], [0, 1, h / 2 - 10], [0, 0, 1.0]])
    return back @ rot @ persp @ to_centre


def correct(m, H, shape):
    """Boolean (N,): x1 maps inside image 2 and |x2 - H x1| < 3 px."""
    p = np.c_[m.x1, np.ones(len(m))] @ H.T
    p = p[:, :2] / p[:, 2:]
    inside = (p[:, 0] >= 0) & (p[:, 0] <= shape[1] - 1) & (p[:, 1] >= 0) & (p[:, 1] <= shape[0] - 1)
    return inside & (np.linalg.norm(m.x2 - p, axis=1) < 3)


@pytest.fixture(scope="module")
def synthetic():
    g1 = textured_image(np.random.default_rng(2024))
    H = mild_homography()
    return g1, cv2.warpPerspective(g1, H, (g1.shape[1], g1.shape[0])), H


@pytest.fixture(scope="module")
def corridor():
    a = cv2.imread(str(CORRIDOR / "corrA.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(CORRIDOR / "corrB.png"), cv2.IMREAD_GRAYSCALE)
    pts = np.loadtxt(CORRIDOR / "corr_pts.txt")
    gt = pts[pts[:, 6] == 1]
    assert len(gt) == 13
    return a, b, gt[:, :2], gt[:, 3:5]


@pytest.fixture(scope="module")
def sift_corridor(corridor):
    return match_kornia_sift(corridor[0], corridor[1])


# --- synthetic pair with an exact homography ---------------------------------------------------


def test_harris_on_synthetic_pair(synthetic):
    g1, g2, H = synthetic
    m = match_harris(g1, g2)
    ok = correct(m, H, g1.shape)
    # measured with this seed (2024): 349 correct of 350 matches (414 / 406 corners); with seeds 0, 1, 2, 11:
    # 290-385 correct, precision 0.986-0.994. The bounds leave room for other seeds and OpenCV versions
    assert ok.mean() >= 0.9
    assert ok.sum() >= 250
    assert m.method == "harris_zncc" and m.n_keypoints[0] >= len(m) and m.elapsed > 0
    assert np.all(m.scores >= 0.8) and np.all(m.scores <= 1 + 1e-9)
    assert "ZNCC" in m.info["score"]
    # each corner of image 2 is used at most once (mutual best), within the search window
    assert len(np.unique(m.x2, axis=0)) == len(m)
    assert np.all(np.abs(m.x2 - m.x1) <= m.options["max_disparity"])
    assert m.options["max_disparity"] == pytest.approx(np.hypot(480, 640) / 8)
    # sub-pixel accuracy of the correct matches: Harris + cornerSubPix, same pixel frame as warpPerspective
    p = np.c_[m.x1[ok], np.ones(ok.sum())] @ H.T
    assert np.median(np.linalg.norm(m.x2[ok] - p[:, :2] / p[:, 2:], axis=1)) < 0.3


@pytest.mark.slow
def test_kornia_sift_on_synthetic_pair(synthetic):
    g1, g2, H = synthetic
    m = match_kornia_sift(g1, g2)
    ok = correct(m, H, g1.shape)
    # measured with this seed (2024): 1517 correct of 1523 matches (2000 keypoints per image); with seeds 0, 1, 2,
    # 11: 1452-1495 correct, precision >= 0.996. The bounds leave room for other kornia / torch versions
    assert ok.mean() >= 0.9
    assert ok.sum() >= 1000
    assert m.method == "kornia_sift" and m.n_keypoints == (2000, 2000) and m.elapsed > 0
    assert np.all((m.scores >= 0.2 - 1e-6) & (m.scores <= 1))  # 1 - ratio, ratio <= 0.8
    # LAF centres are in our frame (pixel centres at integers): no half-pixel bias
    p = np.c_[m.x1[ok], np.ones(ok.sum())] @ H.T
    assert np.all(np.abs(np.mean(m.x2[ok] - p[:, :2] / p[:, 2:], axis=0)) < 0.1)


@pytest.mark.slow
def test_kornia_sift_frame_under_half_turn():
    """A 180-degree turn maps pixel (x, y) to (W-1-x, H-1-y) exactly in our frame: a half-pixel
    error in the keypoint convention would show as a 1 px bias."""
    g = textured_image(np.random.default_rng(5), (160, 200))
    m = match_kornia_sift(g, cv2.rotate(g, cv2.ROTATE_180), num_features=300)
    err = m.x2 - (np.array([199.0, 159.0]) - m.x1)
    ok = np.linalg.norm(err, axis=1) < 3
    assert ok.mean() >= 0.9 and ok.sum() >= 100
    assert np.all(np.abs(err[ok].mean(axis=0)) < 0.05)


def test_harris_identity_pair_gives_perfect_matches():
    g = textured_image(np.random.default_rng(7), (120, 160))
    m = match_harris(g, g)
    assert len(m) > 20
    np.testing.assert_array_equal(m.x1, m.x2)
    np.testing.assert_allclose(m.scores, 1.0, atol=1e-9)


def test_zncc_windows_are_unit_zero_mean_and_gain_invariant():
    g = textured_image(np.random.default_rng(3), (100, 120))
    pts = harris_corners(g, 50, 0.01, 5)
    f = zncc_windows(g, pts, 5)
    assert f.shape == (len(pts), 121)
    np.testing.assert_allclose(f.sum(axis=1), 0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1)
    darker = np.rint(0.5 * g.astype(float) + 60).astype(np.uint8)  # gain and offset: ZNCC unchanged
    assert np.min(np.sum(f * zncc_windows(darker, pts, 5), axis=1)) > 0.98
    flat = np.full((40, 40), 77, np.uint8)
    assert not zncc_windows(flat, np.array([[20.3, 19.6]]), 3).any()


def test_harris_options_change_the_result(synthetic):
    g1, g2, _ = synthetic
    base = match_harris(g1, g2)
    unique = match_harris(g1, g2, uniqueness=0.9)
    strict = match_harris(g1, g2, min_zncc=0.95)
    near = match_harris(g1, g2, max_disparity=5)  # the true motion is 10-40 px: almost nothing in reach
    assert len(unique) < len(base) and len(strict) < len(base) and len(near) < len(base) // 4
    assert np.all(strict.scores >= 0.95)
    assert np.all(np.abs(near.x2 - near.x1) <= 5)


# --- the corridor pair: F from the matches against 13 hand-annotated matches ------------------


def test_harris_corridor_fundamental(corridor):
    a, b, g1, g2 = corridor
    m = match_harris(a, b)
    r = explorer.estimate_fundamental(m.x1, m.x2, "lmeds", rng=0)
    # measured: 136 matches of 175 / 178 corners, RMS 0.14 px on the hand-annotated rows; bound with 7x margin
    assert len(m) >= 80
    assert explorer.epipolar_rms(r.F, g1, g2) < 1.0


@pytest.mark.slow
def test_kornia_sift_corridor_fundamental(corridor, sift_corridor):
    _, _, g1, g2 = corridor
    m = sift_corridor
    r = explorer.estimate_fundamental(m.x1, m.x2, "lmeds", rng=0)
    # measured: 977 matches, RMS 0.17 px on the hand-annotated rows; bound with 6x margin
    assert len(m) >= 500
    assert explorer.epipolar_rms(r.F, g1, g2) < 1.0


# --- determinism ---------------------------------------------------------------------------------


def _same(m, n):
    for attr in ("x1", "x2", "scores"):
        np.testing.assert_array_equal(getattr(m, attr), getattr(n, attr))
    assert m.n_keypoints == n.n_keypoints and m.options == n.options


def test_harris_is_deterministic(corridor):
    _same(match_harris(corridor[0], corridor[1]), match_harris(corridor[0], corridor[1]))


@pytest.mark.slow
def test_kornia_sift_is_deterministic_and_needs_no_network(corridor, sift_corridor, monkeypatch):
    _block_network(monkeypatch)
    _same(match_kornia_sift(corridor[0], corridor[1]), sift_corridor)


@pytest.mark.slow
def test_kornia_sift_options(corridor):
    a, b = corridor[0][:256, :256], corridor[1][:256, :256]
    mutual = match_kornia_sift(a, b, num_features=500)
    one_way = match_kornia_sift(a, b, num_features=500, mutual=False)
    strict = match_kornia_sift(a, b, num_features=500, ratio=0.6)
    assert len(strict) < len(mutual) <= len(one_way)
    assert np.all(strict.scores >= 0.4 - 1e-6)
    assert mutual.n_keypoints[0] <= 500


def test_colour_and_float_images_are_accepted(corridor):
    a, b = corridor[0][:200, :200], corridor[1][:200, :200]
    grey = match_harris(a, b)
    colour = match_harris(np.dstack([a] * 3), b.astype(np.float64) / 255.0)
    _same(grey, colour)


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
        ({"max_corners": 0}, "max_corners"),
        ({"quality": 0.0}, "quality"),
        ({"quality": 1.5}, "quality"),
        ({"min_distance": -1}, "min_distance"),
        ({"max_disparity": 0}, "max_disparity"),
        ({"max_disparity": float("nan")}, "max_disparity"),
        ({"min_zncc": 1.5}, "min_zncc"),
        ({"min_zncc": True}, "min_zncc"),
        ({"uniqueness": 0}, "uniqueness"),
        ({"uniqueness": 1.2}, "uniqueness"),
    ],
)
def test_harris_bad_options(kwargs, name):
    g = np.zeros((32, 32), np.uint8)
    with pytest.raises(ValueError, match=name):
        match_harris(g, g, **kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"ratio": 0}, "ratio"),
        ({"ratio": 1.01}, "ratio"),
        ({"ratio": float("nan")}, "ratio"),
        ({"num_features": 0}, "num_features"),
        ({"num_features": 10.5}, "num_features"),
        ({"mutual": "yes"}, "mutual"),
    ],
)
def test_kornia_sift_bad_options(kwargs, name):
    g = np.zeros((32, 32), np.uint8)
    with pytest.raises(ValueError, match=name):
        match_kornia_sift(g, g, **kwargs)


@pytest.mark.parametrize("matcher", [match_harris, match_kornia_sift, lambda a, b: match_learned(a, b, "loftr")])
@pytest.mark.parametrize(
    "bad, which",
    [
        (np.zeros(100, np.uint8), "image1"),
        (np.zeros((4, 4), np.uint8), "image1"),
        (np.zeros((32, 32, 2), np.uint8), "image1"),
        (np.zeros((32, 32), np.int32), "image1"),
        (np.full((32, 32), np.nan), "image1"),
    ],
)
def test_bad_images(matcher, bad, which):
    good = np.zeros((32, 32), np.uint8)
    with pytest.raises(ValueError, match=which):
        matcher(bad, good)
    with pytest.raises(ValueError, match="image2"):
        matcher(good, bad)


@pytest.mark.slow
def test_featureless_images_give_no_matches():
    flat = np.full((64, 64), 100, np.uint8)
    for m in (match_harris(flat, flat), match_kornia_sift(flat, flat, num_features=50)):
        assert len(m) == 0 and m.x1.shape == (0, 2) and m.scores.shape == (0,)


# --- learned matchers: weights from disk only ----------------------------------------------------


def _block_network(monkeypatch):
    """Make every way to fetch a file raise, so an attempted download fails the test."""
    import kornia.core.download as kd
    import torch

    def no_network(*args, **kwargs):
        raise AssertionError("network access attempted")

    monkeypatch.setattr(torch.hub, "download_url_to_file", no_network)
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", no_network)
    monkeypatch.setattr(urllib.request, "urlopen", no_network)
    monkeypatch.setattr(kd, "urlopen", no_network)
    monkeypatch.setattr(kd, "load_state_dict_from_url", no_network)
    monkeypatch.setattr(socket.socket, "connect", no_network)


@pytest.fixture
def no_weights(tmp_path, monkeypatch):
    """Empty weight folders: $EXPLORER_WEIGHTS_DIR and torch.hub's cache."""
    import torch

    explicit, hub = tmp_path / "weights", tmp_path / "hub"
    explicit.mkdir()
    monkeypatch.setenv("EXPLORER_WEIGHTS_DIR", str(explicit))
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(hub))
    return explicit, hub / "checkpoints"


@pytest.mark.parametrize("name", LEARNED_MATCHERS)
def test_learned_status_says_what_is_missing_and_where(name, no_weights):
    available, message = learned_matcher_status(name)
    assert available is False
    for _, files, _ in WEIGHT_FILES[name]:
        assert files[0] in message
    for folder in no_weights:
        assert str(folder) in message
    assert "Nothing is downloaded" in message and "EXPLORER_WEIGHTS_DIR" in message


@pytest.mark.parametrize("name", LEARNED_MATCHERS)
def test_learned_matcher_without_weights_raises_and_downloads_nothing(name, no_weights, monkeypatch):
    _block_network(monkeypatch)
    g = textured_image(np.random.default_rng(1), (64, 64))
    with pytest.raises(FileNotFoundError) as info:
        match_learned(g, g, name)
    assert str(info.value) == learned_matcher_status(name)[1]
    assert not any(p.exists() and any(p.iterdir()) for p in no_weights)  # nothing was written either


def test_learned_matcher_bad_name_and_options(no_weights):
    g = np.zeros((32, 32), np.uint8)
    with pytest.raises(ValueError, match="name"):
        match_learned(g, g, "superglue")
    with pytest.raises(ValueError, match="name"):
        learned_matcher_status("superglue")
    with pytest.raises(ValueError, match="ratio"):  # options are checked before the weights are looked for
        match_learned(g, g, "disk", ratio=0)
    with pytest.raises(ValueError, match="num_features"):
        match_learned(g, g, "lightglue_disk", num_features=-5)
    with pytest.raises(ValueError, match="min_confidence"):
        match_learned(g, g, "loftr", min_confidence=2)
    with pytest.raises(ValueError, match="unknown option"):
        match_learned(g, g, "loftr", num_features=100)


def test_weight_file_names_are_the_ones_kornia_caches():
    """The names looked for are those kornia's loaders would cache under torch.hub (read from its source)."""
    from kornia.feature import LightGlue

    loftr = importlib.import_module("kornia.feature.loftr.loftr")
    disk = importlib.import_module("kornia.feature.disk.disk")

    def cached(urls):
        return os.path.basename(urls[0] if isinstance(urls, list) else urls)

    names = {what: files for what, files, _ in (f for fs in WEIGHT_FILES.values() for f in fs)}
    assert cached(loftr.urls["outdoor"]) in names["LoFTR outdoor weights"]
    assert cached(disk.urls["depth"]) in names["DISK depth weights"]
    lightglue = f"{LightGlue.features['disk']['weights']}_{LightGlue.version}.pth".replace(".", "-")
    assert lightglue in names["LightGlue weights for DISK"]
