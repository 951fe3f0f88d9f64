"""grow_planes with the noise scale marginalised over sigma (issue 12, finding 4): the
default (sigma=None) of the energy grouping; a number forces the old fixed sigma."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_growth_energy import multi_plane_scene

import explorer
from explorer.kalman.batch_filter import chi2_quantile
from explorer.matching.evaluate import misclassification
from explorer.planar.growth_energy import data_costs
from explorer.planar.growth_noise import FIXED_SIGMA, SIGMA_MAX, NoiseModel, noise_model

GATE = chi2_quantile(0.99, 2)


@pytest.fixture(scope="module")
def noisy_scene():
    """Two planes (200 and 150 matches, 60 degrees apart, adjacent) and a 10-match patch,
    3 px of noise on every coordinate, 50 % outliers: the planes' transfer residuals (median
    about 5 px) are beyond the 4.3 px gate of a fixed 1 px sigma."""
    return multi_plane_scene(np.random.default_rng(0), sizes=(200, 150, 10), tilt=60.0, noise=3.0)


@pytest.mark.slow
def test_a_fixed_one_pixel_sigma_loses_the_planes_that_the_marginalised_default_finds(noisy_scene):
    x1, x2, truth = noisy_scene
    forced = explorer.grow_planes(x1, x2, sigma=1.0, rng=0)
    assert len(forced.planes) == 0 and misclassification(forced.labels, truth) == pytest.approx(0.5, abs=0.01)
    g = explorer.grow_planes(x1, x2, rng=0)
    assert g.info["sigma_marginalised"] and g.info["sigma"] == FIXED_SIGMA
    assert misclassification(g.labels, truth) < 0.15
    found = set()
    for pl in g.planes[:2]:  # the two largest: each one true plane, and both of them
        lab = truth[pl.members]
        top = np.bincount(lab, minlength=3)[1:].argmax() + 1
        assert np.mean(lab == top) > 0.85
        found.add(int(top))
    assert found == {1, 2}


@pytest.mark.slow
def test_a_forced_sigma_keeps_the_fixed_noise_labels():
    """Pinned from the code before the marginalisation (sigma=1.0, rng=0): bitwise the same."""
    p = explorer.load_pair("elderhalla")
    g = explorer.grow_planes(p.x1, p.x2, sigma=1.0, rng=0)
    assert not g.info["sigma_marginalised"]
    assert np.bincount(g.labels).tolist() == [136, 44, 34]
    assert np.flatnonzero(g.labels == 1)[:8].tolist() == [47, 48, 49, 50, 52, 53, 55, 56]
    assert np.flatnonzero(g.labels == 2)[:8].tolist() == [27, 28, 37, 38, 42, 44, 57, 77]


def test_sigma_none_means_the_fixed_sigma_where_nothing_is_marginalised():
    p = explorer.load_pair("elderhalla")
    default = explorer.grow_planes(p.x1, p.x2, grouping="greedy", rng=0, hypotheses=20)
    forced = explorer.grow_planes(p.x1, p.x2, grouping="greedy", rng=0, hypotheses=20, sigma=FIXED_SIGMA)
    assert not default.info["sigma_marginalised"]
    assert np.array_equal(default.labels, forced.labels)
    with pytest.raises(ValueError, match="sigma"):
        explorer.grow_planes(p.x1, p.x2, sigma=0.0)


def test_the_marginalised_cost_reaches_the_outlier_cost_at_sigma_max_gate_only():
    m = noise_model(None, True, GATE)
    assert m.marginalised and m.sigma == FIXED_SIGMA and m.sigma_max == SIGMA_MAX
    at_max = GATE * (SIGMA_MAX / FIXED_SIGMA) ** 2  # sigma_max's gate in units of the filter's sigma
    c = m.costs(np.array([0.0, GATE, 0.99 * at_max, at_max, 10 * at_max, np.nan, np.inf]))
    assert c[0] == 0.0 and np.all(c[3:] == 1.0)
    assert 0.0 < c[1] < c[2] < 1.0  # a match at the fixed gate is still partly on the plane
    fixed = NoiseModel(FIXED_SIGMA, GATE)
    assert not fixed.marginalised
    d = np.linspace(0, 3 * GATE, 50)
    assert np.array_equal(fixed.costs(d), data_costs(d, GATE))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1e6), min_size=2, max_size=30), st.floats(0.1, 5.0), st.floats(0.5, 0.999))
def test_marginalised_costs_are_in_the_unit_interval_and_grow_with_the_distance(d, sigma, confidence):
    d = np.sort(np.array(d))
    m = NoiseModel(sigma, chi2_quantile(confidence, 2), sigma_max=max(sigma, SIGMA_MAX))
    c = m.costs(d)
    assert np.all((c >= 0) & (c <= 1)) and np.all(np.diff(c) >= 0)
