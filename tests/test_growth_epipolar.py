"""Later planes under the first two planes' epipole, H = H1 + e' v^T (section 9, issue 12
finding 6): the epipole of a homology and the 3-match constrained state."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import explorer
from explorer.planar.growth_epipolar import constrained_state, epipole

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _motion(rng):
    w = rng.normal(size=3) * 0.1
    c, s = np.cos(np.linalg.norm(w)), np.sin(np.linalg.norm(w))
    k = w / np.linalg.norm(w)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx, rng.normal(size=3)


def _state(R, t, normal, d):
    """The a33 = 1 state (8,) of the pixel homography K (R + t n^T / d) K^-1 of a plane."""
    H = K @ (R + np.outer(t, normal) / d) @ np.linalg.inv(K)
    return (H / H[2, 2]).ravel()[:8]


def _points(R, t, normal, d, rng, n=3):
    x = np.c_[rng.uniform(50, 600, n), rng.uniform(50, 450, n), np.ones(n)]
    r = x @ np.linalg.inv(K).T
    X = r * (d / (r @ normal))[:, None]
    q = (X @ R.T + t) @ K.T
    return x[:, :2], q[:, :2] / q[:, 2:]


def _unit(v):
    return v / np.linalg.norm(v)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_epipole_and_three_matches_give_a_third_plane_exactly(seed):
    rng = np.random.default_rng(seed)
    R, t = _motion(rng)
    normals = [_unit(np.r_[rng.normal(size=2) * 0.5, 1.0]) for _ in range(3)]
    depths = rng.uniform(3, 8, 3)
    a = [_state(R, t, n, d) for n, d in zip(normals, depths, strict=True)]
    e2 = epipole(a[0], a[1])
    assert e2 is not None
    assert abs(_unit(K @ t) @ e2) > 1 - 1e-6  # e' ~ K t
    x1, x2 = _points(R, t, normals[2], depths[2], rng)
    a3 = constrained_state(a[0], e2, x1, x2)
    assert a3 is not None
    H3, H = np.append(a3, 1).reshape(3, 3), np.append(a[2], 1).reshape(3, 3)
    assert np.allclose(H3 / np.linalg.norm(H3), H / np.linalg.norm(H), atol=1e-6)


def test_two_states_of_no_common_motion_have_no_epipole():
    a1 = np.array([1.0, 0.1, 5.0, -0.1, 1.0, 2.0, 1e-4, 0.0])
    A2 = np.diag([1.0, 2.0, 3.0]) @ np.append(a1, 1.0).reshape(3, 3)  # H2 H1^-1 = diag(1, 2, 3): not a homology
    assert epipole(a1, (A2 / A2[2, 2]).ravel()[:8]) is None
    x = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])  # collinear matches do not fix v
    assert constrained_state(a1, np.array([1.0, 0.0, 0.0]), x, x) is None


@pytest.mark.slow
def test_the_epipolar_rounds_are_an_option_of_the_energy_grouping():
    p = explorer.load_pair("elderhalla")
    g = explorer.grow_planes(p.x1, p.x2, rng=0, epipolar=True)
    assert len(g.planes) >= 2 and g.labels.shape == (len(p.x1),)
    stages = [ev.data["stage"] for ev in g.events if ev.kind == "assignment"]
    assert stages[-1].startswith("refit")  # the refit and re-assignment still end the run
