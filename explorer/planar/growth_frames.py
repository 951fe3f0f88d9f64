"""The frames a plane growing works in: Hartley-normalized coordinates of both images,
the pixel noise in them, and the map of a Kalman state back to a pixel homography.

The state is the paper's (section 7): a (8,) = (a11 ... a32) of A with a33 = 1, here for
the collineation A' = T2 A T1^-1 of the normalized frames x' = T x (which keeps the eight
parameters of comparable size), with information P = S^-1 (appendix, eq. 26).
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.homogeneous import hartley_transform, normalize_matrix, unit_norm_jacobian
from explorer.kalman.batch_equations import params_to_matrix
from explorer.kalman.batch_filter import state_covariance
from explorer.planar.growth_result import Plane


class Frames:
    """Hartley frames T1, T2 (3, 3) of pixels ``pts1``, ``pts2`` (N, 2) and ``lam`` (4,),
    the variances of (x1, y1, x2, y2) in them for pixel noise ``sigma`` (std), and
    ``segment_lam`` (8,) those of a segment match's endpoints (two of image 1, two of image 2)."""

    def __init__(self, pts1, pts2, sigma):
        self.T1, self.T2 = hartley_transform(pts1), hartley_transform(pts2)
        s1, s2 = self.T1[0, 0], self.T2[0, 0]
        self.lam = np.array([s1, s1, s2, s2]) ** 2 * sigma**2
        self.segment_lam = np.repeat(self.lam[[0, 2]], 4)  # (q_a, q_b) of image 1, (p_a, p_b) of image 2

    def n1(self, x):
        """Pixels (K, 2) of image 1 in its normalized frame."""
        return x @ self.T1[:2, :2].T + self.T1[:2, 2]

    def n2(self, x):
        """Pixels (K, 2) of image 2 in its normalized frame."""
        return x @ self.T2[:2, :2].T + self.T2[:2, 2]

    def pixel_H(self, a):
        """H (3, 3) in pixels (unit norm, sign rule) of the state a (8,): T2^-1 A' T1."""
        return normalize_matrix(np.linalg.inv(self.T2) @ params_to_matrix(a) @ self.T1)

    def pixel_H_cov(self, a, S):
        """(9, 9) covariance of :meth:`pixel_H` (row-major, unit norm, sign rule) from the
        state's (8, 8) covariance S, to first order: vec(T2^-1 A T1) = (T2^-1 kron T1^T) vec(A)."""
        T2i = np.linalg.inv(self.T2)
        J = (unit_norm_jacobian(T2i @ params_to_matrix(a) @ self.T1) @ np.kron(T2i, self.T1.T))[:, :8]
        return J @ S @ J.T

    def plane(self, label, a, P, members) -> Plane:
        """The :class:`Plane` of state (a, P) with its pixel homography and covariances."""
        S = state_covariance(P)
        return Plane(label, self.pixel_H(a), S, members, H_cov=self.pixel_H_cov(a, S))


def prior_in_frames(prior, frames) -> tuple:
    """A prior on A in pixels as (a, P) in the Hartley frames of the growth.

    Parameters
    ----------
    prior : tuple or HomographyPrior
        (a (8,), S (8, 8)) with a33 = 1, in pixels (``x2 ~ A x1``), or an
        :class:`explorer.kalman.homography.HomographyPrior`.
    frames : Frames
        The growth's frames T1, T2.

    Returns
    -------
    a : ndarray, shape (8,)
        The parameters of A' = T2 A T1^-1 scaled to a'33 = 1.
    P : ndarray, shape (8, 8)
        Their information (eq. 26's S^-1), to first order: J^-T S^-1 J^-1 with J = d a' / d a
        in closed form (:func:`explorer.kalman.parameters.reparameterize_information`), never
        inverting the moved covariance, which a vague prior makes too ill-conditioned to
        invert (1e8 I in pixels: a condition number of about 1e13 in the frames); the
        pseudo-inverse of S, so directions of zero variance carry no information as before.
    """
    from explorer.kalman.homography import parse_prior
    from explorer.kalman.parameters import reparameterize_information

    a_pix, S_pix = parse_prior(prior)
    moved = reparameterize_information(
        a_pix, np.linalg.pinv(S_pix, hermitian=True), frames.T2, np.linalg.inv(frames.T1)
    )
    if moved is None:
        raise ValueError(
            "prior: its homography sends the centroid of image 1's matches to infinity"
            " (a'33 = 0 in the growth's frames)"
        )
    if not all(np.all(np.isfinite(m)) for m in moved):  # e.g. entries near the float range's end
        raise ValueError("prior: its parameters or information are not finite once moved into the growth's frames")
    return moved
