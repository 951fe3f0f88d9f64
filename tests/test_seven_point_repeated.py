"""A 7-point sample with a repeated match determines no F (seven_point_batch's docstring):
the batched LU used to round the zero pivot of such a system to a tiny one and return three
"valid" solutions, arbitrary members of its 3-D null space."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental.design import design_matrix, normalization
from explorer.geometry.fundamental.kernel import FundamentalKernel
from explorer.geometry.fundamental.seven_point import has_repeated_matches, seven_point_batch
from explorer.synthetic import random_scene


def _design(seed, n=40):
    s = random_scene(n, rng=np.random.default_rng(seed), noise=0.5)
    norm = normalization(s.x1, s.x2)
    return design_matrix(norm.x1, norm.x2)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 5), st.integers(1, 6))
def test_a_sample_with_a_repeated_match_has_no_valid_solution(seed, i, j):
    rng = np.random.default_rng(seed)
    U = _design(seed)
    idx = rng.choice(len(U), 7, replace=False)
    rep = idx.copy()
    rep[max(i, j) if i != j else 6] = idx[min(i, j) if i != j else 0]  # one row twice
    F, valid = seven_point_batch(U[np.stack([idx, rep])])
    assert valid[0].any() and not valid[1].any()
    # the distinct sample's solutions fit its seven matches
    for k in np.flatnonzero(valid[0]):
        assert np.abs(U[idx] @ F[0, k].ravel()).max() < 1e-9


def test_distinct_samples_keep_their_solutions():
    U = _design(3, n=200)
    idx = np.random.default_rng(4).permuted(np.tile(np.arange(200), (300, 1)), axis=1)[:, :7]
    F, valid = seven_point_batch(U[idx])
    assert valid.any(axis=1).all()  # every distinct 7-sample of a general scene has a real root


def test_the_review_kernels_test_samples_only_when_the_data_repeat_a_match():
    s = random_scene(60, rng=np.random.default_rng(5), noise=0.5)
    assert not has_repeated_matches(s.x1, s.x2)
    x1, x2 = np.r_[s.x1, s.x1[:3]], np.r_[s.x2, s.x2[:3]]
    assert has_repeated_matches(x1, x2)
    same_x = s.x1.copy()
    same_x[1, 0] = same_x[0, 0]  # equal x of image 1 only: not a repeated match
    assert not has_repeated_matches(same_x, s.x2)
    k = FundamentalKernel(x1, x2, "sampson")
    assert k.repeats and not FundamentalKernel(s.x1, s.x2).repeats
    _, valid = k.fit_minimal(np.array([[0, 1, 2, 3, 4, 5, 60], [0, 1, 2, 3, 4, 5, 6]]))  # 60 repeats 0
    assert not valid[0].any() and valid[1].any()
