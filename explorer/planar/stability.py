"""Stability experiments: Fig. 5 of Faugeras & Lustman (1988, section 8.2) and grid calibration under noise.

Fig. 5. A frontal plane Z1 = 1 (n = (0, 0, -1) pointing towards camera 1, so n^T X1 = d with
d = -1: the paper's orientation makes d negative), camera 2 rotated 30 degrees about the
vertical (y) axis and translated by |t| = 0.5 in the horizontal (x, z) plane in direction
phi: t = 0.5 (cos phi, 0, sin phi) (camera 2's frame, X2 = R X1 + t). For each phi,
A = d R + t n^T (eq. 3) is scaled to unit Frobenius norm, uniform noise in [-noise, noise]
is added to each entry, A is decomposed (section 4) and pruned with 6 plane points
(Propositions 4 and 5), and the remaining candidate closest to the truth gives the error
on the rotation angle |angle(R) - 30 deg|, averaged over the draws. The error peaks where
t is parallel to R n (Proposition 6: a double singular value), at two directions of phi
in [0, 360) (t = +-|t| R n / |R n|).

:func:`calibration_noise_sweep` measures the errors of :func:`calibrate_from_grid`
(section 11) against pixel noise on the grid corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer._validate import as_rng, positive
from explorer.geometry.homogeneous import normalize_matrix
from explorer.geometry.rotations import rotation
from explorer.planar.calibration import calibrate_from_grid
from explorer.planar.decomposition import compose_homography, decompose_homography, prune, rotation_angle_deg

ANGLE_DEG = 30.0
T_NORM = 0.5
NORMAL = np.array([0.0, 0.0, -1.0])
OFFSET = -1.0
_AXIS = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True, eq=False)
class Fig5Result:
    """The sweep of :func:`fig5_sweep`.

    Attributes
    ----------
    phis : (P,) directions of translation phi, degrees.
    errors : (P, 2) mean errors in degrees per phi: column 0 the error on the rotation angle
        |angle(R_est) - 30|, column 1 the angle of R_est^T R (geodesic error).
    peaks : [(phi, error), (phi, error)] the two peaks of column 0, sorted by phi.
    predicted : [phi, phi] (degrees, sorted) where t is parallel to R n (Proposition 6).
    noise, draws : the settings.
    tolerance : degrees within which a peak must fall of its prediction (two steps).
    ok : both peaks within ``tolerance`` of the predictions.
    """

    phis: np.ndarray
    errors: np.ndarray
    peaks: list
    predicted: list
    noise: float
    draws: int
    tolerance: float
    ok: bool

    def far_median(self, min_distance_deg: float = 45.0) -> float:
        """Median angle error (degrees) over the phis at least ``min_distance_deg`` from both predictions."""
        far = np.all(np.abs(_circular(self.phis[:, None] - np.asarray(self.predicted))) >= min_distance_deg, axis=1)
        return float(np.median(self.errors[far, 0]))


def _circular(delta):
    """Differences of angles in degrees wrapped to [-180, 180)."""
    return (np.asarray(delta) + 180.0) % 360.0 - 180.0


def fig5_homography(phi_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(A (3, 3) at unit Frobenius norm, R (3, 3)) of the Fig. 5 setup for the direction of
    translation ``phi_deg`` (degrees): A = d R + t n^T in normalized camera coordinates."""
    R = rotation(_AXIS, np.radians(ANGLE_DEG))
    p = np.radians(float(phi_deg))
    t = T_NORM * np.array([np.cos(p), 0.0, np.sin(p)])
    return normalize_matrix(compose_homography(R, t, NORMAL, OFFSET)), R


def fig5_errors_at(phi_deg: float, *, noise: float, draws: int, rng, m1) -> np.ndarray:
    """Mean errors (2,) in degrees (angle error, geodesic error) over ``draws`` noisy A at
    ``phi_deg``; ``m1`` (K, 2) normalized coordinates of plane points in image 1 used by the
    pruning; ``rng`` a numpy Generator (consumed: 9 uniforms per draw)."""
    A, R = fig5_homography(phi_deg)
    out = []
    for _ in range(draws):
        dec = decompose_homography(A + rng.uniform(-noise, noise, (3, 3)))
        cands = prune(dec, m1).remaining or dec.candidates
        best = min(cands, key=lambda c: rotation_angle_deg(c.R.T @ R))
        out.append((abs(rotation_angle_deg(best.R) - ANGLE_DEG), rotation_angle_deg(best.R.T @ R)))
    return np.mean(out, axis=0)


def fig5_predicted_peaks() -> list:
    """The two phi (degrees in [0, 360), sorted) where t is parallel to R n (Proposition 6)."""
    Rn = rotation(_AXIS, np.radians(ANGLE_DEG)) @ NORMAL
    a = float(np.degrees(np.arctan2(Rn[2], Rn[0])) % 360.0)
    return sorted([a, (a + 180.0) % 360.0])


def find_peaks(phis, err) -> list:
    """The global maximum of ``err`` (P,) over ``phis`` (P,) degrees and the largest value
    more than 90 degrees (circularly) away: [(phi, err), (phi, err)] sorted by phi."""
    phis, err = np.asarray(phis, float), np.asarray(err, float)
    i = int(np.argmax(err))
    far = np.abs(_circular(phis - phis[i])) > 90.0
    if not np.any(far):
        raise ValueError("phis must span more than 90 degrees to hold two peaks")
    j = int(np.flatnonzero(far)[np.argmax(err[far])])
    return sorted([(float(phis[i]), float(err[i])), (float(phis[j]), float(err[j]))])


def fig5_sweep(phis_deg=None, *, noise: float = 1e-3, draws: int = 200, rng=None) -> Fig5Result:
    """Reproduce Fig. 5 (section 8.2): the error of the decomposition of a noisy A against the
    direction of translation phi.

    Parameters
    ----------
    phis_deg : (P,) array_like, optional
        Directions phi in degrees (default 0, 2, ..., 358); they must span more than 90
        degrees and be evenly spaced for the peak tolerance (two steps) to mean much.
    noise : float
        Half-width of the uniform noise added to each entry of A (unit Frobenius norm).
    draws : int
        Noisy A per phi.
    rng : None, int or numpy.random.Generator
        It first draws the 6 plane points (normalized coordinates in [-0.3, 0.3]^2 of
        image 1, in front of both cameras for every phi), then the noise, phi after phi.

    Returns
    -------
    Fig5Result
        :class:`Fig5Result`.
    """
    phis = np.arange(0.0, 360.0, 2.0) if phis_deg is None else np.asarray(phis_deg, dtype=np.float64).reshape(-1)
    if phis.size < 3 or not np.all(np.isfinite(phis)):
        raise ValueError("phis_deg must hold at least 3 finite angles in degrees")
    noise = positive(noise, "noise", allow_zero=True)
    draws = positive(draws, "draws", integer=True)
    gen = as_rng(rng)
    m1 = gen.uniform(-0.3, 0.3, (6, 2))
    err = np.array([fig5_errors_at(phi, noise=noise, draws=draws, rng=gen, m1=m1) for phi in phis])
    peaks, pred = find_peaks(phis, err[:, 0]), fig5_predicted_peaks()
    step = float(np.median(np.abs(np.diff(phis))))
    ok = all(abs(_circular(p - q)) <= 2 * step for (p, _), q in zip(peaks, pred, strict=True))
    return Fig5Result(phis, err, peaks, pred, float(noise), int(draws), 2 * step, bool(ok))


# --------------------------------------------------------------------------- grid calibration under noise


def pose_errors(R_est, t_est, R, t) -> dict:
    """Errors of an estimated motion against the truth (X2 = R X1 + t): ``rotation_deg`` the
    angle of R_est^T R, ``translation`` |t_est - t| (the units of t), ``direction_deg`` the
    angle between t_est and t. R_est, R (3, 3); t_est, t (3,)."""
    t_est, t = np.asarray(t_est, float), np.asarray(t, float)
    cos = float(t_est @ t / max(np.linalg.norm(t_est) * np.linalg.norm(t), 1e-300))
    return {
        "rotation_deg": rotation_angle_deg(np.asarray(R_est).T @ np.asarray(R)),
        "translation": float(np.linalg.norm(t_est - t)),
        "direction_deg": float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))),
    }


def calibration_noise_sweep(corners, grid_points, K, R, t, sigmas, *, draws: int = 10, square=None, rng=None):
    """Errors of :func:`calibrate_from_grid` (section 11) against Gaussian pixel noise.

    Parameters
    ----------
    corners : sequence of 2 or 3 (M, 2) array_like
        Exact pixel corners, one per view (views 1, 2[, 3]).
    grid_points : (M, 2) array_like
        The corners in the grid plane (grid units).
    K : sequence of (3, 3) array_like
        Intrinsics, one per view.
    R, t : (3, 3), (3,) array_like
        The true motion of camera 2 (X2 = R X1 + t, grid units).
    sigmas : (S,) array_like
        Noise standard deviations in pixels.
    draws : int
        Noisy draws per sigma.
    square : float, optional
        As in :func:`calibrate_from_grid`.
    rng : None, int or numpy.random.Generator
        Draws the noise.

    Returns
    -------
    list of dict
        Rows, one per sigma: ``sigma``, ``rotation_deg`` and ``translation`` (mean over the
        draws), ``rotation_deg_max``, ``translation_max``, ``failures`` (draws that gave no
        calibration) and ``methods`` (how each solution was chosen, with counts).
    """
    if len(corners) not in (2, 3) or len(K) != len(corners):
        raise ValueError("corners and K must give 2 or 3 views, one K per view")
    sig = np.asarray(sigmas, dtype=np.float64).reshape(-1)
    if sig.size == 0 or not np.all(np.isfinite(sig)) or np.any(sig < 0):
        raise ValueError("sigmas must be a nonempty list of finite noise levels >= 0 (pixels)")
    draws = positive(draws, "draws", integer=True)
    gen = as_rng(rng)
    corners = [np.asarray(c, float) for c in corners]
    return [_calibration_row(corners, grid_points, K, R, t, s, draws, square, gen) for s in sig]


def _calibration_row(corners, grid_points, K, R, t, sigma, draws, square, gen):
    errs, methods, failures = [], {}, 0
    for _ in range(draws):
        p = [c + gen.normal(0.0, sigma, c.shape) for c in corners]
        third = {"corners3": p[2], "K3": K[2]} if len(p) == 3 else {}
        cal = calibrate_from_grid(p[0], p[1], grid_points, K[0], K[1], square=square, **third)
        if not cal:
            failures += 1
            continue
        methods[cal.method] = methods.get(cal.method, 0) + 1
        e = pose_errors(cal.R, cal.t, R, t)
        errs.append((e["rotation_deg"], e["translation"]))
    e = np.array(errs).reshape(-1, 2)
    stat = (lambda f, k: float(f(e[:, k]))) if len(e) else (lambda f, k: float("nan"))
    return {
        "sigma": float(sigma),
        "rotation_deg": stat(np.mean, 0),
        "rotation_deg_max": stat(np.max, 0),
        "translation": stat(np.mean, 1),
        "translation_max": stat(np.max, 1),
        "failures": failures,
        "methods": methods,
    }
