"""Line segments: LSD detection with merging, and model-free candidate matching."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from explorer.matching.lines import SegmentCandidates, detect_segments, match_segments, segment_candidates
from explorer.matching.result import SegmentMatches, segments_to_lines

CORRIDOR = Path(__file__).resolve().parents[1] / "sample_pairs" / "corridor"


# ----------------------------------------------------------------------------- fixtures


def _polygon_scene(rng, shape=(480, 640), n_shapes=40):
    """Filled polygons and rotated rectangles of random grey levels on a smooth texture."""
    h, w = shape
    bg = cv2.GaussianBlur(rng.normal(0.0, 1.0, shape), (0, 0), 4.0)
    img = np.clip(128 + 25 * bg / bg.std(), 0, 255).astype(np.uint8)
    for _ in range(n_shapes):
        c = rng.uniform([40, 40], [w - 40, h - 40])
        n = int(rng.integers(3, 6))
        if n == 4:
            size, angle = rng.uniform([30, 20], [140, 100]), rng.uniform(0, 180)
            pts = cv2.boxPoints(((c[0], c[1]), (size[0], size[1]), angle))
        else:
            ang, r = np.sort(rng.uniform(0, 2 * np.pi, n)), rng.uniform(25, 70, n)
            pts = c + np.c_[r * np.cos(ang), r * np.sin(ang)]
        cv2.fillPoly(img, [np.rint(pts * 16).astype(np.int32)], int(rng.integers(0, 256)), cv2.LINE_AA, 4)
    return img


def _mild_homography(shape=(480, 640)):
    """3 degrees of rotation and scale 1.03 about the centre, (15, -10) px, some perspective."""
    h, w = shape
    th, s = np.radians(3.0), 1.03
    c = np.array([[1, 0, w / 2], [0, 1, h / 2], [0, 0, 1.0]])
    a = np.array([[s * np.cos(th), -s * np.sin(th), 15], [s * np.sin(th), s * np.cos(th), -10], [2e-5, -1e-5, 1]])
    return c @ a @ np.linalg.inv(c)


@pytest.fixture(scope="module")
def synthetic_pair():
    rng = np.random.default_rng(20240611)
    img1 = _polygon_scene(rng)
    H = _mild_homography(img1.shape)
    img2 = cv2.warpPerspective(img1, H, img1.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return img1, img2, H


@pytest.fixture(scope="module")
def corridor():
    a = cv2.imread(str(CORRIDOR / "corrA.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(CORRIDOR / "corrB.png"), cv2.IMREAD_GRAYSCALE)
    assert a is not None and b is not None
    return a, b


def _interrupted_bar(gap=3.0):
    """A bright bar 8 px wide and 560 px long, tilted, cut every 60 px by ``gap`` px."""
    img = np.full((480, 640), 90, np.uint8)
    p, d = np.array([40.0, 200.0]), np.array([np.cos(0.05), np.sin(0.05)])
    n = np.array([-d[1], d[0]])
    for t0 in np.arange(0.0, 560.0, 60.0 + gap):
        a, b = p + t0 * d, p + (t0 + 60.0) * d
        poly = np.array([a + 4 * n, b + 4 * n, b - 4 * n, a - 4 * n])
        cv2.fillPoly(img, [np.rint(poly * 16).astype(np.int32)], 200, cv2.LINE_AA, 4)
    return img


# ----------------------------------------------------------------------------- ground truth


def _map(H, pts):
    q = np.c_[pts, np.ones(len(pts))] @ H.T
    return q[:, :2] / q[:, 2:]


def _correct(H, s1, s2, tol=2.0, min_overlap=0.5):
    """(K,) bool: s1[k] mapped by H has both endpoints within ``tol`` px of the line of s2[k]
    and overlaps s2[k] (both projected onto that line) by ``min_overlap`` of the shorter."""
    m = np.c_[_map(H, s1[:, :2]), _map(H, s1[:, 2:])]
    lines = segments_to_lines(s2)
    dist = [np.abs(np.sum(lines[:, :2] * m[:, k : k + 2], 1) + lines[:, 2]) for k in (0, 2)]
    u = s2[:, 2:] - s2[:, :2]
    u /= np.linalg.norm(u, axis=1, keepdims=True)

    def interval(s):
        t = np.c_[np.sum((s[:, :2] - s2[:, :2]) * u, 1), np.sum((s[:, 2:] - s2[:, :2]) * u, 1)]
        return t.min(1), t.max(1)

    (lo1, hi1), (lo2, hi2) = interval(m), interval(s2)
    inter = np.maximum(np.minimum(hi1, hi2) - np.maximum(lo1, lo2), 0.0)
    shorter = np.minimum(np.hypot(*(m[:, 2:] - m[:, :2]).T), np.hypot(*(s2[:, 2:] - s2[:, :2]).T))
    return (np.maximum(*dist) <= tol) & (inter >= min_overlap * shorter)


# ----------------------------------------------------------------------------- detection


def test_merging_joins_an_interrupted_edge():
    img = _interrupted_bar()
    raw, info_raw = detect_segments(img, merge=False, min_length=0)
    merged, info = detect_segments(img, min_length=0)
    assert info["n_detected"] == info_raw["n_detected"] == len(raw)
    assert len(merged) < len(raw) and info["n_merged"] == len(merged)
    # both long sides of the bar become one segment each, spanning its whole length
    lengths = np.hypot(*(merged[:, 2:] - merged[:, :2]).T)
    assert np.all(lengths[:2] > 550) and np.all(np.hypot(*(raw[:, 2:] - raw[:, :2]).T) < 70)
    # opposite sides (opposite gradient polarity) never merge into one
    d = merged[:2, 2:] - merged[:2, :2]
    assert np.dot(d[0], d[1]) < 0


def test_min_length_sorting_and_determinism(synthetic_pair):
    img = synthetic_pair[0]
    s, info = detect_segments(img, min_length=30.0)
    lengths = np.hypot(*(s[:, 2:] - s[:, :2]).T)
    assert s.shape == (info["n_segments"], 4) and s.dtype == np.float64 and len(s) > 20
    assert np.all(lengths >= 30.0) and np.all(np.diff(lengths) <= 0)
    assert info["n_merged"] <= info["n_detected"] and info["elapsed"] > 0
    s_again, _ = detect_segments(img.copy(), min_length=30.0)
    np.testing.assert_array_equal(s, s_again)
    short, _ = detect_segments(img, min_length=10.0)
    assert len(short) > len(s)


def test_corridor_detection(corridor):
    s, info = detect_segments(corridor[0])
    assert 30 <= len(s) <= 2000
    assert np.all(np.isfinite(s)) and np.all(s >= -0.5) and np.all(s <= 511.5)
    assert info["elapsed"] < 2.0


def test_colour_and_float_images_give_the_same_segments(corridor):
    g = corridor[0]
    s, _ = detect_segments(g)
    np.testing.assert_array_equal(detect_segments(np.dstack([g, g, g]))[0], s)
    np.testing.assert_array_equal(detect_segments(g / 255.0)[0], s)


# ----------------------------------------------------------------------------- matching


def test_synthetic_pair_precision_and_recall(synthetic_pair):
    img1, img2, H = synthetic_pair
    s1, _ = detect_segments(img1)
    s2, _ = detect_segments(img2)
    m = match_segments(img1, img2, s1, s2)
    assert isinstance(m, SegmentMatches) and m.method == "lsd" and m.n_segments == (len(s1), len(s2))
    assert len(m) > 50
    ok = _correct(H, m.s1, m.s2)
    precision = ok.mean()
    # recall over the segments of image 1 that have a true counterpart among those of image 2
    i, j = np.meshgrid(np.arange(len(s1)), np.arange(len(s2)), indexing="ij")
    matchable = _correct(H, s1[i.ravel()], s2[j.ravel()]).reshape(i.shape).any(1)
    recall = ok.sum() / matchable.sum()
    # measured on this scene: 92 matches, precision 0.95, recall 0.78 (87 of 112); seeds
    # 0..9 of the same scene give precision 0.92..0.98 and recall 0.76..0.88, hence the
    # bound 0.7. The misses are mostly short segments whose counterpart lies beyond
    # max_displacement or is cut differently by LSD; the wrong ones are mostly short
    # segments taken for a nearby parallel edge of the same polarity, or for another
    # piece of the same line.
    assert precision >= 0.9, precision
    assert recall >= 0.7, recall
    assert np.all((m.scores >= 0.5) & (m.scores <= 1))
    for k in ("position", "orientation", "overlap", "profile"):
        assert m.info[k].shape == (len(m),) and np.all((m.info[k] >= 0) & (m.info[k] <= 1))
    np.testing.assert_array_equal(m.s1, s1[m.info["i1"]])
    # each segment in at most one match
    assert len(np.unique(m.info["i1"])) == len(np.unique(m.info["i2"])) == len(m)


def test_candidates_ignore_the_order_of_endpoints(synthetic_pair):
    img1, img2, _ = synthetic_pair
    s1, _ = detect_segments(img1)
    s2, _ = detect_segments(img2)
    c = segment_candidates(img1, img2, s1, s2)
    swapped = segment_candidates(img1, img2, s1, s2[:, [2, 3, 0, 1]])
    assert isinstance(c, SegmentCandidates) and len(c) > len(s1) // 2
    np.testing.assert_array_equal(c.i, swapped.i)
    np.testing.assert_array_equal(c.j, swapped.j)
    np.testing.assert_allclose(c.scores, swapped.scores, atol=1e-12)
    w = np.array(c.options["weights"])
    parts = np.c_[c.position, c.orientation, c.overlap, c.profile]
    np.testing.assert_allclose(c.scores, parts @ w, atol=1e-12)
    assert np.all(c.overlap >= 0.3) and np.all(np.isfinite(c.scores))


def test_identical_images_match_every_segment_to_itself(synthetic_pair):
    img = synthetic_pair[0]
    s, _ = detect_segments(img, min_length=40.0)
    m = match_segments(img, img, s, s)
    assert len(m) >= 0.95 * len(s)
    np.testing.assert_array_equal(m.info["i1"], m.info["i2"])


def test_corridor_matches(corridor):
    a, b = corridor
    m = match_segments(a, b, max_displacement=40.0)
    assert len(m) >= 50 and m.n_segments[0] >= 30
    mid1, mid2 = 0.5 * (m.s1[:, :2] + m.s1[:, 2:]), 0.5 * (m.s2[:, :2] + m.s2[:, 2:])
    assert np.all(np.hypot(*(mid1 - mid2).T) < 40.0)
    assert m.options["max_displacement"] == 40.0 and m.elapsed > 0
    again = match_segments(a, b, max_displacement=40.0)
    np.testing.assert_array_equal(m.s1, again.s1)
    np.testing.assert_array_equal(m.s2, again.s2)
    np.testing.assert_array_equal(m.scores, again.scores)


def test_empty_inputs_give_empty_results():
    flat = np.full((60, 80), 128, np.uint8)
    s, info = detect_segments(flat)
    assert s.shape == (0, 4) and info["n_detected"] == 0
    m = match_segments(flat, flat)
    assert len(m) == 0 and m.s1.shape == (0, 4)
    assert len(segment_candidates(flat, flat, np.zeros((0, 4)), [[1.0, 2.0, 30.0, 2.0]])) == 0


# ----------------------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def small():
    img = np.full((64, 64), 80, np.uint8)
    img[:, 32:] = 200
    return img, np.array([[31.5, 5.0, 31.5, 58.0]])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda img, s: detect_segments(np.zeros(10, np.uint8)), "image"),
        (lambda img, s: detect_segments(img, min_length=-1.0), "min_length"),
        (lambda img, s: detect_segments(img, max_gap=-1.0), "max_gap"),
        (lambda img, s: detect_segments(img, angle_tol_deg=120.0), "angle_tol_deg"),
        (lambda img, s: detect_segments(img, merge="yes"), "merge"),
        (lambda img, s: segment_candidates(img, img, np.zeros((3, 3)), s), "s1"),
        (lambda img, s: segment_candidates(img, img, s, [[0.0, np.nan, 1.0, 1.0]]), "s2 contains NaN"),
        (lambda img, s: segment_candidates(img, img, s, s, weights=(0.5, 0.5, 0.5, 0.5)), "weights must sum to 1"),
        (lambda img, s: segment_candidates(img, img, s, s, weights=(1.0, 0.0)), "weights"),
        (lambda img, s: segment_candidates(img, img, s, s, max_displacement=-5.0), "max_displacement"),
        (lambda img, s: segment_candidates(img, img, s, s, min_overlap=1.5), "min_overlap"),
        (lambda img, s: segment_candidates(img, img, s, s, profile_samples=1), "profile_samples"),
        (lambda img, s: segment_candidates(img, np.zeros((4, 4, 4)), s, s), "image2"),
        (lambda img, s: match_segments(np.zeros((5, 64)), img), "image1"),
        (lambda img, s: match_segments(img, img, min_score=2.0), "min_score"),
        (lambda img, s: match_segments(img, img, s, s, max_angel_deg=10.0), "max_angel_deg"),
    ],
)
def test_bad_input_names_the_parameter(small, call, match):
    with pytest.raises(ValueError, match=match):
        call(*small)
