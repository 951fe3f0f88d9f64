"""A reconstruction's settings as one validated object (issue 14): ReconstructionOptions in
reconstruct_pair and reconstruct_matches, the keywords kept as the front door."""

import numpy as np
import pytest

from explorer.pipeline import reconstruct_matches, reconstruct_pair
from explorer.pipeline_options import ReconstructionOptions
from explorer.planar import GrowthOptions
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def scene():
    return random_scene(120, rng=np.random.default_rng(4), noise=0.5)


def test_options_give_the_reconstruction_of_their_keywords(scene):
    s = scene
    a = reconstruct_matches(s.x1, s.x2, K1=s.K1, K2=s.K2, triangulation="linear_eigen", planes=False)
    o = ReconstructionOptions(triangulation="linear_eigen", planes=False)
    b = reconstruct_matches(s.x1, s.x2, K1=s.K1, K2=s.K2, options=o)
    assert a and b and a.cameras.kind == "metric"
    np.testing.assert_array_equal(a.points, b.points)
    assert b.source["triangulation"] == "linear_eigen" and b.planes == a.planes == []
    # the other triangulation gives other points: the option reached the triangulation
    c = reconstruct_matches(s.x1, s.x2, K1=s.K1, K2=s.K2, options=o.replace(triangulation="optimal"))
    assert not np.array_equal(c.points, b.points)


def test_pair_options_reach_the_planes():
    kw = {"planes": True, "plane_sigma": 1.0}
    o = ReconstructionOptions(plane_options=GrowthOptions(sigma=1.0, hypotheses=30))
    a = reconstruct_pair("corridor", **kw, options=o)  # plane_sigma agrees with the options
    b = reconstruct_pair("corridor", options=o)
    assert a.source["plane_labels"] == b.source["plane_labels"]
    assert len(a.planes) >= 1


def test_no_planes_by_none_or_false_and_clashes_refused(scene):
    s = scene
    for planes in (None, False):
        r = reconstruct_matches(s.x1, s.x2, planes=planes)
        assert r and r.planes == [] and "plane_labels" not in r.source
    with pytest.raises(ValueError, match="triangulation: given both"):
        reconstruct_matches(s.x1, s.x2, triangulation="nonlinear", options=ReconstructionOptions())
    with pytest.raises(ValueError, match="options: a ReconstructionOptions"):
        reconstruct_pair("corridor", options={"planes": False})


@pytest.mark.parametrize(
    ("field", "value"),
    [("triangulation", "magic"), ("planes", 1), ("metric", "yes"), ("plane_options", {"sigma": 1.0})],
)
def test_a_bad_setting_is_named(field, value):
    with pytest.raises(ValueError, match=field):
        ReconstructionOptions(**{field: value})
    with pytest.raises(ValueError, match=field):
        ReconstructionOptions().replace(**{field: value})
    with pytest.raises(ValueError, match="not a setting"):
        ReconstructionOptions().replace(estimator="usac")


def test_plane_sigma_must_agree_with_the_options_plane_sigma():
    with pytest.raises(ValueError, match="plane_sigma: given both"):
        reconstruct_pair("corridor", plane_sigma=2.0, options=ReconstructionOptions())
