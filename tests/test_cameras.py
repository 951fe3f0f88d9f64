"""Cameras of a two-view reconstruction (review A.2.1, the metric paths)."""

import numpy as np
import pytest
from space_homography import fit_space_homography

import explorer
from explorer.reconstruction.cameras import (
    cameras_from_fundamental,
    choose_motion,
    metric_cameras,
    metric_upgrade,
    motions_from_essential,
)
from explorer.reconstruction.triangulation import fundamental_from_cameras
from explorer.synthetic import random_scene


def _aligned_max_diff(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return np.abs(A * np.sign(A.ravel() @ B.ravel()) - B).max()


@pytest.mark.parametrize("seed", range(5))
def test_canonical_pair_induces_F(seed):
    s = random_scene(30, rng=np.random.default_rng(seed))
    c = cameras_from_fundamental(s.F)
    assert explorer.frobenius_difference(fundamental_from_cameras(c.P1, c.P2), s.F) < 1e-10
    assert np.allclose(c.P1, np.hstack([np.eye(3), np.zeros((3, 1))]))


@pytest.mark.parametrize("seed", range(5))
def test_metric_pair_recovers_the_motion_and_upgrades_the_projective_one(seed):
    s = random_scene(40, rng=np.random.default_rng(seed))
    m = metric_cameras(s.F, s.K1, s.K2, s.x1, s.x2)
    assert np.allclose(m.R, s.R, atol=1e-9)
    assert np.allclose(m.t, s.t / np.linalg.norm(s.t), atol=1e-9)
    p = cameras_from_fundamental(s.F)
    T = metric_upgrade(p, m)
    assert _aligned_max_diff(p.P1 @ T, m.P1) < 1e-9 and _aligned_max_diff(p.P2 @ T, m.P2) < 1e-9


def test_four_motions_and_cheirality(rng):
    s = random_scene(40, rng=rng)
    E = s.K2.T @ s.F @ s.K1
    motions = motions_from_essential(E)
    assert len(motions) == 4
    for R, t in motions:
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1)
        Ex = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ R
        assert explorer.frobenius_difference(Ex, E) < 1e-9
    n1 = np.c_[s.x1, np.ones(40)] @ np.linalg.inv(s.K1).T
    n2 = np.c_[s.x2, np.ones(40)] @ np.linalg.inv(s.K2).T
    R, t, counts = choose_motion(E, n1[:, :2], n2[:, :2])
    assert sorted(counts)[-1] == 40 and sorted(counts)[-2] < 40
    assert np.allclose(R, s.R, atol=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="rank 2"):
        cameras_from_fundamental(np.eye(3))
    with pytest.raises(ValueError, match="F"):
        cameras_from_fundamental(np.zeros((2, 3)))


@pytest.mark.slow
def test_projective_reconstruction_is_the_truth_up_to_a_4x4_homography(rng):
    """A.1, Proposition 2: triangulating with the canonical pair of F gives the true
    points up to one projective transformation; fit it (DLT on the 15 parameters) and
    check the residual."""
    from explorer.reconstruction import triangulate

    s = random_scene(60, rng=rng)
    c = cameras_from_fundamental(s.F)
    X = triangulate(c.P1, c.P2, s.x1_true, s.x2_true, "optimal").X  # (N, 4) projective
    T = fit_space_homography(X, np.c_[s.X, np.ones(len(s.X))])
    Z = X @ T.T
    assert np.allclose(Z[:, :3] / Z[:, 3:], s.X, atol=1e-6 * np.abs(s.X).max())
