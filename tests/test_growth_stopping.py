"""Adaptive stopping of a round of hypotheses (explorer/planar/growth_stopping.py, issue 12
finding 5): the probability that the local sampler seeds a set, and rounds that stop early on an
easy scene and keep going on a hard one."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_growth_energy import multi_plane_scene

import explorer
from explorer.matching.evaluate import misclassification
from explorer.planar.growth_seeds import seed_indices
from explorer.planar.growth_stopping import STOP_CONFIDENCE, SeedingOdds, trials_needed


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["compact", "scattered"])
def test_the_seeding_probability_is_that_of_the_sampler(layout):
    """p(S) against the frequency with which seed_indices (a random match and 3 of its 6
    nearest) draws a seed inside S: a compact patch (p near |S| / n) and a scattered set (far
    below |S| / n: local sampling rarely stays inside it)."""
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 100, (150, 2))
    S = np.flatnonzero(pos[:, 0] < 40) if layout == "compact" else rng.choice(150, 60, replace=False)
    odds = SeedingOdds(pos, np.arange(150) + 5, 160)  # pool rows are store indices 5 .. 154
    p = odds.probability(S + 5)
    inside = np.zeros(150, bool)
    inside[S] = True
    draws = 20000
    hits = sum(bool(inside[seed_indices(rng, pos)].all()) for _ in range(draws))
    assert abs(hits / draws - p) < 4 * np.sqrt(p * (1 - p) / draws) + 1e-3
    ratio = len(S) / 150
    assert (p > 0.6 * ratio) if layout == "compact" else (p < 0.3 * ratio)
    ways, count = odds.purity(S + 5)
    assert count == len(S) and ways / count == pytest.approx(p / ratio)
    assert odds.probability([0, 1, 2, 3]) == 0.0  # store indices outside the pool are never seeded


@given(st.floats(1e-4, 0.999), st.floats(0.5, 0.9999))
@settings(max_examples=80, deadline=None)
def test_trials_needed_is_the_first_count_that_misses_with_less_than_one_minus_confidence(p, confidence):
    T = trials_needed(p, confidence)
    assert (1 - p) ** T < 1 - confidence + 1e-12
    assert T == 1 or (1 - p) ** (T - 1) >= 1 - confidence - 1e-12
    assert trials_needed(0.0) == float("inf") and trials_needed(1.0) == 1.0


def _stops(g):
    return [e.data for e in g.events if e.kind == "stop"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_a_round_stops_early_on_an_easy_scene_and_keeps_going_on_a_hard_one(seed):
    """One plane of 60 matches: with 10 % outliers (67 matches, a coherent pool) the first round
    has seeded a plane of the label cost's 10 matches with 99 % confidence long before the old
    fixed budget of 100 and still finds the plane; with 80 % outliers (300 matches, the plane's
    neighbourhoods mixed with outliers) the same confidence needs more than 100 hypotheses, and
    the round goes on to a cap of 300."""
    x1, x2, truth = multi_plane_scene(np.random.default_rng(seed), sizes=(60,), outlier_fraction=0.1)
    easy = explorer.grow_planes(x1, x2, rng=seed)
    first = _stops(easy)[0]
    assert first["tried"] < 60 and first["tried"] == first["needed"]
    assert (1 - first["probability"]) ** first["tried"] < 1 - STOP_CONFIDENCE
    assert len(easy.planes) == 1 and misclassification(easy.labels, truth) < 0.05
    x1, x2, truth = multi_plane_scene(np.random.default_rng(seed), sizes=(60,), outlier_fraction=0.8)
    hard = explorer.grow_planes(x1, x2, rng=seed, hypotheses=300)
    first = _stops(hard)[0]
    assert first["needed"] > 100 and first["tried"] > 100
    assert all(s["tried"] <= 300 for s in _stops(hard))
    assert hard.info["hypotheses"] == sum(s["tried"] for s in _stops(hard))


def test_a_stop_ends_the_round_in_the_replay_and_the_view():
    """After a round's ``stop`` event no hypothesis is alive: the replay and the view's
    context show none (the labels are those of the last assignment)."""
    from explorer.planar.growth_events import replay
    from explorer.planar.growth_view import growth_context

    x1, x2, _ = multi_plane_scene(np.random.default_rng(0), sizes=(60,), outlier_fraction=0.1)
    g = explorer.grow_planes(x1, x2, rng=0)
    k = next(i for i, e in enumerate(g.events) if e.kind == "stop") + 1
    assert g.events[k - 2].kind != "stop"
    state = replay(g.events[:k], len(x1))
    assert state["hypothesis"] is None and len(state["support"]) == 0
    assert growth_context(g, k) == (None, None)
