"""The dominant-plane search's fast paths against the plain ones: the closed-form 4-point
homographies against the DLT's null vectors (one 8 x 8 solve a sample), the normalized DLT
of a subset from the matches' moments against the normalized DLT of the gathered subset,
the float32 counts of one 9-row product against transfer errors computed by division, and
the search against the same algorithm written with those plain pieces."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.dlt_moments import DltMoments
from explorer.geometry.four_point_homography import four_point_homographies
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.homogeneous import to_homogeneous
from explorer.geometry.homography_dlt import homography_rows, normalized_dlt, null_vectors_8x9
from explorer.geometry.plane_search import _counts, plane_support, transfer_basis
from explorer.robust.sampling import distinct_subsets, trials_needed
from explorer.synthetic.scenes import plane_scene, random_scene


def _same_up_to_sign(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@pytest.mark.parametrize("seed", range(3))
def test_four_point_homographies_are_the_dlt_null_vectors(seed):
    rng = np.random.default_rng(seed)
    x1 = rng.normal(size=(2000, 4, 2))
    x2 = x1 + 0.3 * rng.normal(size=(2000, 4, 2))
    h, ok = four_point_homographies(x1, x2)
    ref, ref_ok = null_vectors_8x9(homography_rows(x1, x2))
    assert np.array_equal(ok, ref_ok) and ok.all()
    assert np.abs(h - ref).max() < 1e-10  # the same sign too: h_22 > 0
    H = h.reshape(-1, 3, 3)
    y = np.einsum("bij,bkj->bki", H, np.concatenate([x1, np.ones((2000, 4, 1))], axis=2))
    assert np.abs(y[..., :2] / y[..., 2:] - x2).max() < 1e-8  # each maps its four points


def test_four_point_homographies_refuse_three_collinear_or_repeated_points():
    rng = np.random.default_rng(3)
    x1, x2 = rng.normal(size=(2, 6, 4, 2))
    x1[0, 1] = x1[0, 0]  # a point twice
    x2[1, 2] = 0.5 * (x2[1, 0] + x2[1, 1])  # three collinear points in image 2
    x1[2, 3] = 0.3 * x1[2, 0] + 0.7 * x1[2, 1]  # ... in image 1
    x2[3, :, 1] = 2.0 * x2[3, :, 0]  # all four on a line
    h, ok = four_point_homographies(x1, x2)
    assert not ok[:4].any() and ok[4:].all()
    assert np.array_equal(h[:4], np.tile(np.eye(9)[8], (4, 1)))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(4, 300), st.floats(0.0, 3.0))
def test_the_dlt_from_moments_is_the_normalized_dlt_of_the_subset(seed, k, shift):
    rng = np.random.default_rng(seed)
    n = 300
    x1 = rng.normal(size=(n, 2))
    H = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
    y = to_homogeneous(x1) @ H.T
    x2 = y[:, :2] / y[:, 2:] + 0.01 * rng.normal(size=(n, 2))
    mask = np.zeros(n, bool)
    mask[rng.choice(n, k, replace=False)] = True
    x1s = x1 + shift  # a subset away from the frame's origin
    ref = normalized_dlt(x1s[mask], x2[mask])
    got = DltMoments(x1s, x2).homography(mask)
    assert (ref is None) == (got is None)
    if ref is not None:
        assert _same_up_to_sign(got, ref) < 1e-9
        assert np.isclose(np.linalg.norm(got), np.linalg.norm(ref), rtol=1e-9)  # the same scale


def test_the_counts_are_those_of_the_transfer_errors():
    rng = np.random.default_rng(5)
    s = plane_scene(500, rng=rng, noise=0.5, outlier_fraction=0.4)
    nm = Normalization(s.x1, s.x2)
    idx = distinct_subsets(rng, 500, 4, 200)
    h, ok = four_point_homographies(nm.x1[idx], nm.x2[idx])
    Hs = h[ok].reshape(-1, 3, 3)
    t = 2.0 * nm.T2[0, 0]
    got = _counts(Hs, transfer_basis(nm.x1, nm.x2), t)
    y = np.einsum("kij,nj->kni", Hs, to_homogeneous(nm.x1))
    with np.errstate(all="ignore"):
        e = np.sum((y[..., :2] / y[..., 2:] - nm.x2) ** 2, axis=2)
    want = np.count_nonzero(e <= t * t, axis=1)
    assert np.abs(got - want).max() <= 1  # float32 against float64: at most a match at the boundary
    assert np.mean(got == want) > 0.95 and got.max() > 250


def _plain_search(x1, x2, t, rng, min_share):
    """The adaptive search (module docstring of plane_search) with the plain pieces: DLT
    null vectors, transfer errors by division, normalized_dlt of gathered subsets."""
    n = len(x1)
    nm = Normalization(x1, x2)
    needed = trials_needed(1.0 - min_share, 0.999, 4, n)
    idx = distinct_subsets(rng, n, 4, needed)
    h, ok = null_vectors_8x9(homography_rows(nm.x1[idx], nm.x2[idx]))

    def within(H):
        y = to_homogeneous(x1) @ H.T
        with np.errstate(all="ignore"):
            e = np.sum((y[:, :2] / y[:, 2:] - x2) ** 2, axis=1)
        return e <= t * t

    def refit(H):
        support = within(H)
        for _ in range(5):
            Hn = normalized_dlt(x1[support], x2[support]) if support.sum() >= 4 else None
            grown = None if Hn is None else within(Hn)
            if grown is None or grown.sum() <= support.sum():
                break
            support = grown
        return support

    best, best_count, found, done = None, 0, None, 0
    while done < needed:
        size = min(needed, 16) if not done else needed - done
        Hs = np.linalg.inv(nm.T2) @ h[done : done + size].reshape(-1, 3, 3) @ nm.T1
        counts = np.array([within(H).sum() if o else -1 for H, o in zip(Hs, ok[done : done + size])])
        done += size
        j = int(np.argmax(counts))
        if counts[j] <= best_count:
            continue
        best, best_count, found = Hs[j], counts[j], None
        if counts[j] >= 0.5 * min_share * n:
            found = refit(best)
            needed = min(needed, max(done, trials_needed(1.0 - max(min_share, found.mean()), 0.999, 4, n)))
    return (found if found is not None else refit(best)), done


@pytest.mark.parametrize("share", [0.0, 0.55, 0.8])
@pytest.mark.parametrize("min_share", [0.5, 0.6])
def test_the_search_gives_the_plain_searchs_mask(share, min_share):
    for seed in range(3):
        rng = np.random.default_rng(seed)
        s = random_scene(400, rng=rng, noise=0.5, outlier_fraction=0.2)
        x1, x2 = s.x1.copy(), s.x2.copy()
        if share:
            p = plane_scene(int(share * 400), rng=rng, noise=0.5, outlier_fraction=0.0)
            x1[: len(p.x1)], x2[: len(p.x1)] = p.x1, p.x2
        got = plane_support(x1, x2, 2.0, np.random.default_rng(seed), min_share=min_share)
        want, drawn = _plain_search(x1, x2, 2.0, np.random.default_rng(seed), min_share)
        assert got.samples == drawn and np.array_equal(got.mask, want)
