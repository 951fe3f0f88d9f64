"""The parts plane growing is split into (explorer/planar/growth_*.py), one at a time."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.kalman.batch_equations import PointBatch, SegmentBatch
from explorer.kalman.batch_filter import batch_distances, batch_update, point_information_update
from explorer.planar.growth_events import Event, replay
from explorer.planar.growth_frames import Frames
from explorer.planar.growth_seeds import by_distance, chunks, seed_state
from explorer.planar.growth_store import MatchStore


def _scene(rng, n=30, m=6):
    H = np.array([[1.1, 0.05, 20.0], [-0.03, 0.95, 10.0], [1e-4, -2e-4, 1.0]])
    x1 = rng.uniform(0, 640, (n, 2))
    q = np.c_[x1, np.ones(n)] @ H.T
    x2 = q[:, :2] / q[:, 2:] + rng.normal(0, 0.5, (n, 2))
    s1 = rng.uniform(0, 640, (m, 4))
    s2 = s1[:, [2, 3, 0, 1]] + rng.normal(0, 0.5, (m, 4))
    return x1, x2, s1, s2


def test_the_store_gives_each_match_its_own_equations_in_any_order(rng):
    """Points then segments in one index space: distances and updates of a mixed, shuffled
    index set are those of the point and segment batches, row for row."""
    x1, x2, s1, s2 = _scene(rng)
    frames = Frames(np.r_[x1, s1[:, :2]], np.r_[x2, s2[:, :2]], 1.0)
    st_ = MatchStore(frames, x1, x2, s1, s2)
    assert len(st_) == 36 and st_.kind.tolist() == [0] * 30 + [1] * 6
    a, P = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.01, 0.0]), np.eye(8) * 1e2
    idx = rng.permutation(36)[:20]
    pts = PointBatch(frames.n1(x1), frames.n2(x2), frames.lam)
    segs = SegmentBatch(
        np.c_[frames.n1(s1[:, :2]), frames.n1(s1[:, 2:])],
        np.c_[frames.n2(s2[:, :2]), frames.n2(s2[:, 2:])],
        frames.segment_lam,
    )
    want = np.where(
        idx < 30,
        batch_distances(pts, a, np.linalg.inv(P))[np.minimum(idx, 29)],
        batch_distances(segs, a, np.linalg.inv(P))[np.maximum(idx - 30, 0)],
    )
    assert np.allclose(st_.distances(a, P, idx), want, rtol=1e-12)
    a_pts, P_pts = batch_update(pts, a, P, idx[idx < 30])
    a_all, P_all = st_.update(a, P, idx)
    a_seg, P_seg = batch_update(segs, a, np.zeros((8, 8)), idx[idx >= 30] - 30)
    assert np.allclose(P_all, P_pts + P_seg, rtol=1e-10)  # information adds up (eq. 26)
    assert not np.allclose(a_all, a_pts)  # the segments count


@given(st.lists(st.integers(0, 4), min_size=2, max_size=40), st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_a_pass_may_keep_what_is_left_of_the_first_order(xs, seed):
    """grow() sorts the pool once and filters it pass after pass: with ties (a stable sort),
    that is the order by_distance gives the remaining candidates themselves."""
    rng = np.random.default_rng(seed)
    pos = np.c_[np.array(xs, float), np.zeros(len(xs))]
    pool = rng.permutation(len(xs))
    keep = rng.random(len(xs)) < 0.5
    order = by_distance(pos, pool, np.zeros(2))
    assert np.array_equal(order[keep[order]], by_distance(pos, pool[keep[pool]], np.zeros(2)))


def test_chunks_double_and_cover_everything():
    sl = list(chunks(100))
    assert [s.stop - s.start for s in sl] == [8, 16, 32, 64]
    assert np.array_equal(np.concatenate([np.arange(100)[s] for s in sl]), np.arange(100))


def test_a_seed_updates_the_prior_when_there_is_one(rng):
    x1, x2, _, _ = _scene(rng, n=4)
    frames = Frames(x1, x2, 1.0)
    X1, X2 = frames.n1(x1), frames.n2(x2)
    prior = (np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), np.eye(8) * 1e3)
    a, P = seed_state(X1, X2, frames.lam, prior)
    ref = point_information_update(*prior, X1, X2, frames.lam)
    assert np.allclose(a, ref[0]) and np.allclose(P, ref[1])
    assert seed_state(X1[[0, 0, 0, 0]], X2[[0, 0, 0, 0]], frames.lam) is None  # one point four times


def test_replay_follows_accepts_rejections_and_planes():
    ev = [
        Event("hypothesis", 1, 1, {"A": np.eye(3)}),
        Event("accept", 1, 1, {"index": 3}),
        Event("accept", 1, 1, {"index": 5}),
        Event("accept", 1, 1, {"index": 7}),
        Event("reject", 1, 1, {"index": 5, "stage": "verification"}),
    ]
    mid = replay(ev, 6, 2)
    assert mid["support"].tolist() == [3, 7] and mid["hypothesis"] == 1 and mid["planes"] == []
    done = replay([*ev, Event("plane", 1, 1, {"members": np.array([3, 7])})], 6, 2)
    assert done["labels"].tolist() == [0, 0, 0, 1, 0, 0] and done["line_labels"].tolist() == [0, 1]
    assert done["hypothesis"] is None and done["planes"] == [1]
