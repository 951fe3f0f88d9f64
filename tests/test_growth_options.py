"""Plane growing's settings as one validated object (issue 14): GrowthOptions, the two entry
points of the two modes on it, and grow_planes' keywords as the front door."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_growth_energy import multi_plane_scene

import explorer
from explorer.planar import GrowthOptions, group_planes, match_planes


@pytest.fixture(scope="module")
def scene():
    return multi_plane_scene(np.random.default_rng(3), sizes=(120, 60, 10), outlier_fraction=0.3)


def _same(a, b):
    assert np.array_equal(a.labels, b.labels)
    assert [len(p.members) for p in a.planes] == [len(p.members) for p in b.planes]
    for p, q in zip(a.planes, b.planes):
        np.testing.assert_array_equal(p.H, q.H)


@pytest.mark.slow
def test_an_options_object_gives_the_run_of_its_keywords(scene):
    x1, x2, _ = scene
    kw = {"sigma": 0.5, "hypotheses": 20, "max_planes": 3, "record": True}
    by_keywords = explorer.grow_planes(x1, x2, rng=1, **kw)
    options = GrowthOptions(**kw)
    _same(by_keywords, explorer.grow_planes(x1, x2, rng=1, options=options))
    _same(by_keywords, group_planes(x1, x2, options=options, rng=1))
    # a keyword equal to the options' value is no clash
    _same(by_keywords, explorer.grow_planes(x1, x2, rng=1, sigma=0.5, options=options))
    assert len(by_keywords.planes) >= 2  # the run found something, so equality says something


def test_greedy_grouping_through_options(scene):
    x1, x2, _ = scene
    kw = {"grouping": "greedy", "sigma": 0.5, "hypotheses": 10, "min_support": 15}
    _same(explorer.grow_planes(x1, x2, rng=2, **kw), group_planes(x1, x2, options=GrowthOptions(**kw), rng=2))


def test_matching_mode_entry_point(scene):
    x1, x2, labels = scene
    k1, k2 = x1[labels == 1], x2[labels == 1]  # one plane's keypoints, unmatched in image 2
    k2 = k2[np.random.default_rng(0).permutation(len(k2))]
    seeds = (x1[labels == 1][:12], x2[labels == 1][:12])
    kw = {"sigma": 0.5, "hypotheses": 5, "ambiguity": 0.5}
    a = explorer.grow_planes(*seeds, mode="matching", keypoints1=k1, keypoints2=k2, rng=0, **kw)
    b = match_planes(*seeds, k1, k2, options=GrowthOptions(**kw), rng=0)
    assert np.array_equal(a.matches, b.matches) and np.array_equal(a.labels, b.labels)
    assert len(a.matches) > len(k1) // 2  # most of the plane's keypoints matched: equality says something


def test_settings_given_both_ways_differently_are_refused(scene):
    x1, x2, _ = scene
    with pytest.raises(ValueError, match="hypotheses: given both"):
        explorer.grow_planes(x1, x2, hypotheses=7, options=GrowthOptions(hypotheses=20))
    with pytest.raises(ValueError, match="options: a GrowthOptions"):
        group_planes(x1, x2, options={"sigma": 1.0})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("grouping", "magic"),
        ("label_cost", 0),
        ("sigma", -1.0),
        ("confidence", 1.0),
        ("min_support", 2.5),
        ("max_planes", 0),
        ("hypotheses", True),
        ("max_passes", -3),
        ("ambiguity", 0.0),
    ],
)
def test_a_bad_setting_is_named_when_the_object_is_made(field, value):
    with pytest.raises(ValueError, match=field):
        GrowthOptions(**{field: value})
    with pytest.raises(ValueError, match=field):
        GrowthOptions().replace(**{field: value})


def test_replace_names_an_unknown_setting_and_the_object_is_frozen():
    with pytest.raises(ValueError, match="hypothesis: not a setting"):
        GrowthOptions().replace(hypothesis=3)
    o = GrowthOptions()
    with pytest.raises(AttributeError):
        o.sigma = 2.0  # frozen: validated once, never changed behind the check
    assert o.replace(sigma=2.0).sigma == 2.0 and o.sigma is None


@settings(max_examples=60, deadline=None)
@given(
    hypotheses=st.integers(1, 500),
    confidence=st.floats(0.001, 0.999),
    sigma=st.one_of(st.none(), st.floats(0.01, 20)),
    grouping=st.sampled_from(["energy", "greedy"]),
)
def test_merged_keeps_the_options_and_accepts_agreeing_keywords(hypotheses, confidence, sigma, grouping):
    o = GrowthOptions(hypotheses=hypotheses, confidence=confidence, sigma=sigma, grouping=grouping)
    assert GrowthOptions.merged(o, {}) is o
    assert GrowthOptions.merged(o, {"hypotheses": hypotheses, "sigma": sigma}) is o
    assert GrowthOptions.merged(None, {"hypotheses": hypotheses}) == GrowthOptions(hypotheses=hypotheses)
