"""A pixel prior moved into the growth's Hartley frames keeps its digits (issue 14: a vague
prior lost them through the inverse of an ill-conditioned moved covariance)."""

import numpy as np
import pytest

from explorer.kalman.batch_equations import params_to_matrix
from explorer.kalman.parameters import reparameterize, reparameterize_information
from explorer.planar.growth_frames import Frames, prior_in_frames


def _frames(rng):
    x1 = rng.uniform([0, 0], [640, 480], (60, 2))
    return Frames(x1, x1 + rng.normal(20, 5, (60, 2)), 0.5)


def _prior(rng):
    A = np.eye(3) + np.diag([0.0, 0.0, 0.0])
    A[:2, 2] = rng.normal(20, 3, 2)
    A[:2, :2] += rng.normal(0, 0.02, (2, 2))
    A[2, :2] = rng.normal(0, 1e-5, 2)
    return (A / A[2, 2]).ravel()[:8]


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("scale", [1e-2, 1.0, 1e8])
def test_the_moved_prior_maps_back_to_the_pixel_information(seed, scale):
    rng = np.random.default_rng(seed)
    frames, a = _frames(rng), _prior(rng)
    L = rng.normal(size=(8, 8))
    S = scale * (L @ L.T + 8 * np.eye(8))
    a_n, P_n = prior_in_frames((a, S), frames)
    An = frames.T2 @ params_to_matrix(a) @ np.linalg.inv(frames.T1)
    np.testing.assert_allclose(a_n, (An / An[2, 2]).ravel()[:8], rtol=1e-12, atol=1e-15)
    back = reparameterize_information(a_n, P_n, np.linalg.inv(frames.T2), frames.T1)
    np.testing.assert_allclose(back[0], a, rtol=1e-12, atol=1e-12)
    # whitened by S: S^1/2 P S^1/2 = I; the change of frames J has a condition number of
    # ~1e5 (translations and the projective terms scale by the frames' 1/300 oppositely),
    # so float64 keeps about cond(J)^2 eps of it (the former finite-difference Jacobian and
    # pseudo-inverse of J S J^T: 2e-2 to 24 off on these seeds)
    w, V = np.linalg.eigh(S)
    half = (V * np.sqrt(w)) @ V.T
    cond_j2 = np.linalg.cond(reparameterize(a, np.eye(8), frames.T2, np.linalg.inv(frames.T1))[1])
    assert np.abs(half @ back[1] @ half - np.eye(8)).max() <= 1e3 * np.finfo(float).eps * cond_j2
    assert np.all(np.linalg.eigvalsh(P_n) > 0)


def test_an_ordinary_prior_moves_as_its_first_order_covariance():
    rng = np.random.default_rng(7)
    frames, a = _frames(rng), _prior(rng)
    S = np.diag([1e-4, 1e-4, 1.0, 1e-4, 1e-4, 1.0, 1e-10, 1e-10])

    def to_frame(p):
        An = frames.T2 @ params_to_matrix(p) @ np.linalg.inv(frames.T1)
        return (An / An[2, 2]).ravel()[:8]

    h = 1e-6 * np.maximum(np.abs(a), 1e-9)
    J = np.stack([(to_frame(a + hk * e) - to_frame(a - hk * e)) / (2 * hk) for hk, e in zip(h, np.eye(8))], 1)
    cov = J @ S @ J.T
    _, P_n = prior_in_frames((a, S), frames)
    np.testing.assert_allclose(np.linalg.inv(P_n), cov, rtol=1e-5, atol=1e-8 * np.abs(cov).max())


def test_a_prior_sending_the_centroid_to_infinity_is_a_value_error():
    rng = np.random.default_rng(3)
    frames = _frames(rng)
    c = np.linalg.inv(frames.T1) @ [0.0, 0.0, 1.0]  # the centroid of image 1's points
    A = np.eye(3)
    A[2] = [1.0, 1.0, -(c[0] + c[1]) / c[2]]  # its third row vanishes at the centroid
    with pytest.raises(ValueError, match="prior"):
        prior_in_frames(((A / A[2, 2]).ravel()[:8], np.eye(8)), frames)


def test_a_prior_at_the_end_of_the_float_range_is_a_value_error():
    """Entries near 1e300 (a finite prior) overflow once moved (the inverse of the frames'
    Jacobian): refused naming prior, not a NaN information handed to the filter (a
    hypothesis example of tests/test_fuzz_planar.py grew a NaN hypothesis from it)."""
    frames = _frames(np.random.default_rng(4))
    a = np.array([1.1, 0.02, 5.0, 0.01, 0.95, -3.0, 1e-5, 2e-5]) * 1e300
    with pytest.raises(ValueError, match="prior: its parameters or information are not finite"):
        prior_in_frames((a, np.eye(8) * 1e300), frames)
