"""Subsample counts (eq. 30) and Zhang's bucketing (review 3.7.2, Figs. 2-3)."""

import numpy as np
import pytest

from explorer.robust.losses import LOSSES, robust_sigma
from explorer.robust.sampling import BucketSampler, trials_needed, uniform_subsets, weighted_subsets


def test_trials_needed_matches_the_review():
    assert trials_needed(0.4, 0.99, 7) == 163
    assert trials_needed(0.5, 0.99, 8) == 1177  # Hartley-Zisserman Table 4.3
    assert trials_needed(0.0, 0.99, 7) == 1


def test_subsets_are_distinct(rng):
    idx = uniform_subsets(rng, 30, 7, 500)
    assert idx.shape == (500, 7)
    assert all(len(set(r)) == 7 for r in idx)


def test_bucketing_evens_out_the_chance_of_each_match(rng):
    """Buckets holding 1 to 8 matches: choosing buckets with probability proportional to
    their size (Fig. 3) gives every match a more equal chance than choosing them uniformly."""
    pts = []
    for b in range(64):
        cx, cy = b % 8, b // 8
        pts.append(np.c_[cx + rng.uniform(0.1, 0.9, 1 + b % 8), cy + rng.uniform(0.1, 0.9, 1 + b % 8)])
    x = np.concatenate(pts)
    x = np.r_[x, [[0.0, 0.0], [8.0, 8.0]]]  # pin the bounding box to the 8 x 8 grid
    s = BucketSampler(x, 7, 8)
    assert s.bucketed and len(s.count) == 64
    idx = s.sample(rng, 30000)
    cells = np.minimum((x / 8.0 * 8).astype(int), 7)
    ids = cells[:, 1] * 8 + cells[:, 0]
    assert all(len(set(ids[r])) == 7 for r in idx[:500])  # 7 mutually different buckets
    freq = np.bincount(idx.ravel(), minlength=len(x)).astype(float)
    # the same but with buckets chosen uniformly
    b = weighted_subsets(rng, np.ones(len(s.count)), 7, 30000)
    pick = s.order[s.start[b] + (rng.random(b.shape) * s.count[b]).astype(int)]
    freq_u = np.bincount(pick.ravel(), minlength=len(x)).astype(float)
    cv = freq.std() / freq.mean()
    cv_u = freq_u.std() / freq_u.mean()
    assert cv < 0.6 * cv_u


def test_bucketing_needs_k_occupied_buckets_and_falls_back_to_uniform_otherwise(rng):
    # points on one row of the 8 x 8 grid occupy 8 buckets: enough for 7-subsets, not for 9
    x = np.c_[np.arange(40) / 39.0, np.zeros(40)]
    assert BucketSampler(x, 7, 8).bucketed and not BucketSampler(x, 9, 8).bucketed
    # six clusters occupy six buckets: a 7-subset of mutually different buckets cannot exist
    six = np.repeat(np.c_[np.arange(6) / 5.0, np.arange(6) / 5.0], 5, axis=0)
    fallback = BucketSampler(six, 7, 8)
    assert not fallback.bucketed
    subsets = fallback.sample(rng, 2000)  # uniform 7-subsets of the 30 points instead
    assert subsets.shape == (2000, 7) and all(len(set(r)) == 7 for r in subsets)
    assert set(np.unique(subsets)) == set(range(30))


@pytest.mark.parametrize("name", list(LOSSES))
def test_weights_are_one_at_zero_and_decrease(name):
    w, c = LOSSES[name]
    x = np.linspace(0, 10, 101)
    vals = w(x, c)
    assert vals[0] == 1 and np.all(np.diff(vals) <= 1e-15) and np.all(vals >= 0)


def test_tukey_weight_formula():
    w, c = LOSSES["tukey"]
    assert c == 4.6851
    assert np.isclose(w(np.array([c / 2]), c)[0], (1 - 0.25) ** 2)
    assert w(np.array([c * 1.01]), c)[0] == 0


def test_robust_sigma_of_gaussian(rng):
    r = rng.normal(0, 2.0, 100000)
    assert abs(robust_sigma(r, 7) / 2.0 - 1) < 0.02
