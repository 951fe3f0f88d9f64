"""Fuzzing the matchers on small random images (noise, constant, tiny, 16-bit, colour):
point matches, segment detection and matching, and the ground-truth scores. A matcher
returns matches inside the images with finite numbers, or raises ValueError. See the
coverage table in tests/test_fuzz.py."""

import numpy as np
import pytest
from fuzz_strategies import assert_finite, coords, fuzz, hostile, matrix3, refuses
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from explorer.matching import (
    available_matchers,
    detect_segments,
    homography_truth,
    match_points,
    match_segments,
    score_matches,
    segment_candidates,
    segments_to_lines,
)

AVAILABLE = [m for m, (ok, _) in available_matchers().items() if ok]


@st.composite
def images(draw, max_side=48):
    """A small image: noise, a constant, stripes or a blob; grey or colour; 8 or 16 bits."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    kind = draw(st.sampled_from(["noise", "constant", "stripes", "blob"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    if kind == "noise":
        a = rng.integers(0, 256, (h, w))
    elif kind == "constant":
        a = np.full((h, w), draw(st.integers(0, 255)))
    elif kind == "stripes":
        a = (np.arange(w)[None, :] // max(1, w // 4) % 2 * 255).repeat(h, 0)
    else:
        y, x = np.mgrid[:h, :w]
        a = 255 * ((x - w / 2) ** 2 + (y - h / 2) ** 2 < (min(h, w) / 3) ** 2)
    a = a.astype(np.uint8)
    if draw(st.booleans()):
        a = np.stack([a, a[::-1], a[:, ::-1]], axis=2)
    if draw(st.booleans()):
        a = a.astype(np.uint16) * 257
    return a


def _inside(x, image):
    h, w = image.shape[:2]
    return np.all((x >= -0.5) & (x <= [w - 0.5, h - 0.5]))


def _check_point_matcher(method, a, b):
    m = refuses(lambda: match_points(a, b, method))
    if m is None:
        return
    assert m.x1.shape == m.x2.shape and m.x1.shape[1:] == (2,)
    assert m.scores.shape == (len(m.x1),)
    assert_finite(m.x1, m.x2, m.scores)
    assert _inside(m.x1, a) and _inside(m.x2, b)


@pytest.mark.parametrize("method", [m for m in AVAILABLE if not m.startswith("kornia")])
@fuzz(15)
@given(a=images(), b=images())
def test_point_matchers_on_small_images(method, a, b):
    _check_point_matcher(method, a, b)


@pytest.mark.slow
@pytest.mark.skipif("kornia_sift" not in AVAILABLE, reason="kornia is not installed")
@fuzz(2)  # about 5 s a call whatever the image size on this CPU
@given(a=images(), b=images())
def test_kornia_sift_on_small_images(a, b):
    _check_point_matcher("kornia_sift", a, b)


@fuzz(25)
@given(a=images(), b=images())
def test_segments_on_small_images(a, b):
    out = refuses(lambda: detect_segments(a))
    if out is not None:
        seg, info = out
        assert seg.ndim == 2 and seg.shape[1] == 4
        assert_finite(seg)
        assert isinstance(info, dict)
    m = refuses(lambda: match_segments(a, b))
    if m is None:
        return
    assert m.s1.shape == m.s2.shape and m.s1.shape[1:] == (4,)
    assert_finite(m.s1, m.s2, m.scores)
    assert np.all((m.scores >= 0) & (m.scores <= 1))


@fuzz(25)
@given(
    a=images(),
    b=images(),
    s1=arrays(np.float64, st.tuples(st.integers(0, 5), st.just(4)), elements=coords),
    s2=arrays(np.float64, st.tuples(st.integers(0, 5), st.just(4)), elements=coords),
)
def test_segment_candidates_of_any_segments(a, b, s1, s2):
    c = refuses(lambda: segment_candidates(a, b, s1, s2))
    if c is None:
        return
    for value in vars(c).values() if hasattr(c, "__dict__") else ():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            assert not np.any(np.isnan(value))


@fuzz(40)
@given(s=st.one_of(hostile, arrays(np.float64, st.tuples(st.integers(0, 5), st.just(4)), elements=coords)))
@example(s=np.ones((2, 4)) * (1 + 1j))
def test_segments_to_lines_are_unit_or_refused(s):
    lines = refuses(lambda: segments_to_lines(s))
    if lines is None:
        return
    assert_finite(lines)
    n = np.hypot(lines[:, 0], lines[:, 1])
    assert np.all(np.isclose(n, 1.0) | (n == 0))


@fuzz(25)
@given(H=matrix3(), a=images(), b=images(), tol=st.sampled_from([0.5, 3.0, 1e9]))
def test_scores_against_a_homography(H, a, b, tol):
    m = refuses(lambda: match_points(a, b, "orb"))
    truth = refuses(lambda: homography_truth(H, (b.shape[1], b.shape[0])))
    if m is None or truth is None:
        return
    s = refuses(lambda: score_matches(m, truth, tolerance=tol))
    if s is None:
        return
    for value in vars(s).values():
        if isinstance(value, float):
            assert not np.isnan(value) or len(m.x1) == 0
