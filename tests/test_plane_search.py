"""The one dominant-plane search (explorer.geometry.plane_search): with a fixed sample count
it is the search the callers ran before (same rng, same mask, against a slow reference of
that algorithm: SVDs and divisions); its adaptive stop draws what eq. 30 asks for a plane of
min_share and less once a larger plane is seen; a 60 % plane is found, a 95 % plane still
fails the degeneracy check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_usac import _plane_scene as plane_scene

import explorer
from explorer.geometry.fundamental.configuration import WARN_SHARE, dominant_plane, planar_degeneracy
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.homogeneous import to_homogeneous
from explorer.geometry.homography_dlt import dlt_homographies
from explorer.geometry.plane_search import FIRST_BATCH, plane_support
from explorer.robust.sampling import distinct_subsets, trials_needed
from explorer.synthetic.scenes import random_scene


def _svd_dlt(x1, x2):
    """The normalized DLT by the SVD (the fit the search used before), or None."""
    nm = Normalization(x1, x2)
    H, ok = dlt_homographies(nm.x1[None], nm.x2[None])
    return np.linalg.inv(nm.T2) @ H[0] @ nm.T1 if ok[0] else None


def _inside(H, x1, x2, t):
    with np.errstate(all="ignore"):
        y = to_homogeneous(x1) @ H.T
        e = np.sum((y[:, :2] / y[:, 2:] - x2) ** 2, axis=1)
    return np.isfinite(e) & (e <= t * t)


def _reference_search(x1, x2, t, rng, n_samples=100):
    """The algorithm of the former homography_support, written plainly: the best of
    ``n_samples`` 4-point homographies (SVD, transfer errors by division, first on ties),
    refitted by the SVD DLT while its support grows (at most 5 times)."""
    nm = Normalization(x1, x2)
    idx = distinct_subsets(rng, len(x1), 4, n_samples)
    Hs, ok = dlt_homographies(nm.x1[idx], nm.x2[idx])
    if not ok.any():
        return np.zeros(len(x1), bool)
    Hs = np.linalg.inv(nm.T2) @ Hs[ok] @ nm.T1
    best = max((_inside(H, x1, x2, t) for H in Hs), key=np.count_nonzero)
    for _ in range(5):
        H = _svd_dlt(x1[best], x2[best]) if best.sum() >= 4 else None
        new = None if H is None else _inside(H, x1, x2, t)
        if new is None or new.sum() <= best.sum():
            break
        best = new
    return best


@pytest.mark.parametrize("outliers", [0.0, 0.3, 0.5])
@pytest.mark.parametrize("threshold", [0.5, 2.0, 20.0])
def test_a_fixed_count_gives_the_masks_of_the_former_search(outliers, threshold):
    s = random_scene(400, rng=np.random.default_rng(4), noise=0.5, outlier_fraction=outliers)
    for seed in range(3):
        want = _reference_search(s.x1, s.x2, threshold, np.random.default_rng(seed))
        got = plane_support(s.x1, s.x2, threshold, np.random.default_rng(seed), n_samples=100)
        assert got.samples == 100 and np.array_equal(got.mask, want)


def _plane_scene(rng, share):
    """(x1, x2, on): 300 matches of a general scene without outliers, ``share`` on one plane."""
    x1, x2, labels, _ = plane_scene(rng, share_plane=share, outliers=0.0)
    return x1, x2, labels == 1


def test_a_general_scene_draws_what_eq_30_asks_for_the_smallest_plane():
    s = random_scene(500, rng=np.random.default_rng(1), noise=0.5)
    for share in (0.5, 0.6):
        got = plane_support(s.x1, s.x2, 1.5, np.random.default_rng(0), min_share=share)
        assert got.samples == trials_needed(1 - share, 0.999, 4, 500)  # 107, 50
        assert got.mask.mean() < share


@pytest.mark.parametrize("share", [0.8, 0.95])
def test_a_large_plane_stops_the_search_after_the_first_batch(share):
    x1, x2, on = _plane_scene(np.random.default_rng(2), share)
    got = plane_support(x1, x2, 2.0, np.random.default_rng(0))
    assert trials_needed(1 - share, 0.999, 4, 300) <= FIRST_BATCH
    assert got.samples == FIRST_BATCH
    assert got.mask[on].mean() > 0.97 and got.mask[~on].mean() < 0.1


@pytest.mark.slow
def test_a_60_percent_plane_is_found_in_99_percent_of_200_runs():
    found = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        x1, x2, on = _plane_scene(rng, 0.6)
        plane, _ = dominant_plane(x1, x2, np.ones(len(x1), bool), rng)
        # the plane's matches (off-plane ones of little parallax within the tolerance too)
        found += plane[on].mean() >= 0.95 and plane[~on].mean() < 0.3
    assert found >= 198


def test_a_65_percent_plane_warns_and_a_95_percent_plane_fails_the_check():
    rng = np.random.default_rng(7)
    x1, x2, _ = _plane_scene(rng, 0.65)
    reason, warning, share = planar_degeneracy(x1, x2, np.ones(len(x1), bool), rng)
    assert reason is None and warning and WARN_SHARE <= share < 0.95
    x1, x2, _ = _plane_scene(rng, 0.95)
    r = explorer.estimate_fundamental(x1, x2, "normalized", rng=0)
    assert not r and "not determined" in r.reason


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(4, 60), st.floats(0.1, 0.9))
def test_the_search_is_bounded_and_the_mask_is_its_homographys_support(seed, n, min_share):
    rng = np.random.default_rng(seed)
    x1, x2 = rng.uniform(0, 100, (2, n, 2))
    x2[: n // 2] = x1[: n // 2] * 1.1 + 3.0  # half of them on a similarity
    got = plane_support(x1, x2, 1.0, rng, min_share=min_share)
    assert 1 <= got.samples <= trials_needed(1 - min_share, 0.999, 4, n)
    if got.H is None:
        assert not got.mask.any()
    else:
        assert np.isclose(np.linalg.norm(got.H), 1.0)
        assert got.mask.sum() >= 4 and np.mean(got.mask == _inside(got.H, x1, x2, 1.0)) > 0.95
