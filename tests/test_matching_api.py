"""match_points / match_segments behind one API; evaluation helpers; hostile images."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import explorer
from explorer.cli import main
from explorer.matching import (
    POINT_MATCHERS,
    available_matchers,
    homography_truth,
    match_points,
    match_segments,
    score_matches,
)
from explorer.matching.evaluate import score_segment_matches, segment_homographies
from explorer.matching.result import PointMatches

CLASSIC = ["sift", "orb", "akaze", "kornia_sift", "harris_zncc"]


@pytest.fixture(scope="module")
def rendered():
    p = explorer.load_pair("synthetic_corridor")
    a, b = (im.pixels for im in p.load_images())
    l1, l2 = p.load_label_maps()
    Hs = p.plane_homographies()
    return a, b, l1, l2, Hs


@pytest.mark.slow
def test_every_classic_matcher_through_the_dispatcher(rendered):
    a, b, l1, l2, Hs = rendered
    from explorer.matching import planar_truth

    for m in CLASSIC:
        r = match_points(a, b, m)
        s = score_matches(r, planar_truth(l1, l2, Hs))
        assert r.method == m and s.precision > 0.9 and s.n_correct > 200 and s.recall > 0.3, (m, s)


def test_learned_matchers_report_missing_weights(rendered, monkeypatch, tmp_path):
    monkeypatch.setenv("EXPLORER_WEIGHTS_DIR", str(tmp_path))
    status = available_matchers()
    assert all(status[m][0] for m in CLASSIC)
    for m in ("loftr", "disk", "lightglue_disk"):
        ok, msg = status[m]
        if not ok:
            assert "Nothing is downloaded" in msg
            with pytest.raises(FileNotFoundError, match="weights missing"):
                match_points(rendered[0], rendered[1], m)
    assert set(POINT_MATCHERS) == set(status)


def test_dispatcher_rejects_bad_method_and_options(rendered):
    with pytest.raises(ValueError, match="method"):
        match_points(rendered[0], rendered[1], "surf")
    with pytest.raises(ValueError, match="bogus"):
        match_points(rendered[0], rendered[1], "sift", bogus=3)


def test_segments_on_the_rendered_corridor(rendered):
    """Model-free segment matching on a forward motion through a corridor of repeated
    rectangles: measured precision 0.58 (default) and 0.74 (min_score 0.8)."""
    a, b, l1, l2, Hs = rendered
    hom = segment_homographies(l1, l2, Hs)
    loose = score_segment_matches(match_segments(a, b), hom)
    strict = score_segment_matches(match_segments(a, b, min_score=0.8), hom)
    assert loose.precision > 0.45 and loose.n_correct > 80
    assert strict.precision > loose.precision and strict.precision > 0.6


def test_evaluation_helpers_against_known_answers():
    H = np.array([[1.0, 0, 10], [0, 1, -5], [0, 0, 1]])
    x1 = np.array([[0.0, 0.0], [50, 50], [5, 5]])
    x2 = np.array([[10.0, -5.0], [60, 45.5], [100, 100]])
    m = PointMatches(x1, x2, np.ones(3), "test")
    s = score_matches(m, homography_truth(H, (200, 200)))
    assert s.n_correct == 1  # the first point maps outside (y = -5): not valid
    assert s.precision == pytest.approx(1 / 3)


def test_cli_match_saves_what_it_found(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["match", "corridor", "--method", "orb", "--lines", "--out", str(out)]) == 0
    d = explorer.load_matches(out)
    assert len(d["x1"]) > 100 and len(d["s1"]) > 50 and d["meta"]["matcher"] == "orb"
    assert "hand-annotated" in capsys.readouterr().out


hostile_image = st.one_of(
    arrays(np.uint8, st.tuples(st.integers(8, 80), st.integers(8, 80)), elements=st.integers(0, 255)),
    st.integers(0, 255).map(lambda v: np.full((40, 50), v, np.uint8)),
    arrays(np.float64, (30, 30, 3), elements=st.floats(0, 1)),
    arrays(np.uint16, (32, 40), elements=st.integers(0, 65535)),
)


@settings(max_examples=15, deadline=None)
@given(a=hostile_image, b=hostile_image, method=st.sampled_from(["sift", "orb", "akaze", "harris_zncc"]))
def test_matchers_on_hostile_images_answer_or_refuse(a, b, method):
    try:
        r = match_points(a, b, method)
    except ValueError:
        return
    assert np.all(np.isfinite(r.x1)) and np.all(np.isfinite(r.x2)) and np.all(np.isfinite(r.scores))


@settings(max_examples=10, deadline=None)
@given(a=hostile_image, b=hostile_image)
def test_segments_on_hostile_images_answer_or_refuse(a, b):
    try:
        r = match_segments(a, b)
    except ValueError:
        return
    assert np.all(np.isfinite(r.s1)) and np.all(np.isfinite(r.scores))


# ------------------------------------------------------------ issue 13: what is listed runs
SMALL_OPTIONS = {"sift": {"max_features": 500}, "orb": {"max_features": 500}, "akaze": {}, "kornia_sift": {}}


@pytest.mark.slow
def test_every_listed_matcher_runs_on_a_bundled_pair():
    """Issue 13: AKAZE was listed by an OpenCV that could not build it. Every matcher that
    available_matchers() lists as available runs on the corridor (shown at 256 px)."""
    a, b = (im.pixels for im in explorer.load_pair("corridor").load_images(max_size=256))
    listed = [m for m, (ok, _msg) in available_matchers().items() if ok]
    assert set(CLASSIC) <= set(listed)  # this install has all of them
    for m in listed:
        r = match_points(a, b, m, **SMALL_OPTIONS.get(m, {}))
        assert r.method == m and len(r) >= 20, (m, len(r))
        assert np.all(np.isfinite(r.x1)) and np.all((r.x1 >= -0.5) & (r.x1 <= 255.5)), m


@pytest.fixture
def reprobe():
    yield
    available_matchers(refresh=True)  # the next tests see the real install again


@pytest.mark.parametrize(
    "method, module, factory",
    [
        ("akaze", "cv2", "AKAZE_create"),
        ("sift", "cv2", "SIFT_create"),
        ("orb", "cv2", "ORB_create"),
        ("kornia_sift", "kornia.feature", "SIFTFeatureScaleSpace"),
    ],
)
def test_a_matcher_whose_detector_cannot_be_built_is_not_available_and_says_why(
    monkeypatch, reprobe, method, module, factory
):
    import importlib

    mod = importlib.import_module(module)
    monkeypatch.delattr(mod, factory, raising=method != "akaze")
    if method == "akaze":  # OpenCV 5 has it in the contrib module only
        monkeypatch.delattr(mod, "xfeatures2d", raising=False)
    status = available_matchers(refresh=True)
    ok, why = status[method]
    assert not ok and f"{method} cannot run here" in why and "AttributeError" in why and factory[:4] in why
    assert all(status[m][0] for m in CLASSIC if m != method)


def test_probes_are_cached_and_refreshed(monkeypatch, reprobe):
    import explorer.matching.points as points

    calls = []
    monkeypatch.setattr(points, "_build", calls.append)
    available_matchers(refresh=True)
    available_matchers()
    assert sorted(calls) == sorted(CLASSIC)  # built once each, then cached


def test_a_type_error_inside_a_matcher_is_not_called_a_bad_option(monkeypatch, rendered):
    import explorer.matching.points_opencv as po

    def broken(*_a, **_k):
        raise TypeError("a bug inside the matcher")

    monkeypatch.setattr(po, "_ratio_best", broken)
    with pytest.raises(TypeError, match="a bug inside"):
        match_points(rendered[0], rendered[1], "orb")
    with pytest.raises(ValueError, match="bad option for 'orb'.*bogus"):
        match_points(rendered[0], rendered[1], "orb", bogus=1)
