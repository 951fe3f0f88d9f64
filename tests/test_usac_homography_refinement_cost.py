"""The final refinement of the robust H (explorer.planar.usac_homography): Levenberg-Marquardt
on Sampson distances, the first-order geometric error of a match with noise in both images."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

import explorer
import explorer.planar.usac_homography as uh
from explorer.planar.primitives import as_primitives
from explorer.synthetic import plane_scene

H_TRUE = np.array([[1.4, 0.15, -60.0], [-0.05, 1.2, 30.0], [3e-4, -2e-4, 1.0]])


def _apply(H, x):
    y = np.c_[x, np.ones(len(x))] @ H.T
    return y[:, :2] / y[:, 2:]


def _geometric_sq(H, x1, x2):
    """The exact squared distance (px^2) of the match (x1, x2) (4-vector) to the variety
    x2 = H x1: the least |x1' - x1|^2 + |H x1' - x2|^2 over x1'."""
    sol = least_squares(lambda p: np.r_[p - x1, _apply(H, p[None])[0] - x2], x1, xtol=1e-14, ftol=1e-14)
    return float(np.sum(sol.fun**2))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.2, 2.0))
def test_sampson_distance_is_the_geometric_distance_to_first_order(seed, offset):
    rng = np.random.default_rng(seed)
    x1 = rng.uniform([50, 50], [590, 430], (30, 2))
    x2 = _apply(H_TRUE, x1) + offset * rng.normal(size=(30, 2))
    k = uh.UsacHomographyKernel(as_primitives(x1, x2, None, None))
    d2 = (k.sampson_vectors(k.from_pixels(H_TRUE), np.arange(30)) ** 2).sum(0)
    exact = np.array([_geometric_sq(H_TRUE, a, b) for a, b in zip(x1, x2, strict=True)])
    # first order: the relative gap is of the order of the distance over the scale of H's curvature
    assert d2 == pytest.approx(exact, rel=2e-2, abs=1e-9)


def test_the_polish_minimises_the_weighted_sampson_cost():
    rng = np.random.default_rng(11)
    sc = plane_scene(120, rng=rng, noise=1.0)
    k = uh.UsacHomographyKernel(as_primitives(sc.x1, sc.x2, None, None))
    w = rng.uniform(0.2, 1.0, 120)
    start = k.from_pixels(explorer.estimate_homography(sc.x1, sc.x2, method="dlt").H)
    best = k.polish(start, w)

    def cost(H):
        return float(np.sum(w * (k.sampson_vectors(H, np.arange(120)) ** 2).sum(0)))

    assert cost(best) < cost(start)
    for _ in range(20):  # no nearby H (a small random step) does better
        step = best + 1e-5 * rng.normal(size=(3, 3)) * np.abs(best).max()
        assert cost(step) >= cost(best) * (1 - 1e-9)


def test_the_default_reports_its_refinement_cost_and_finds_the_plane():
    sc = plane_scene(300, rng=np.random.default_rng(2), noise=1.0, outlier_fraction=0.5)
    r = explorer.estimate_homography(sc.x1, sc.x2, rng=0)
    assert r.info["refinement_cost"] == uh.POLISH_COST == "sampson" and r.info["refined"]
    g1, g2 = sc.x1_true[~sc.outliers], sc.x2_true[~sc.outliers]
    err = np.sqrt(np.mean(np.sum((_apply(r.H, g1) - g2) ** 2, axis=1)))
    # 150 inliers at 1 px of noise in both images: the fit's error at the points is about
    # sigma sqrt(2) sqrt(8 / 150) = 0.33 px; three times that bounds it
    assert err < 3 * np.sqrt(2) * np.sqrt(8 / 150)
