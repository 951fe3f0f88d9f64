"""Covariance of F (review 3.8): analytic (39)-(40) against the statistical method (32)."""

import numpy as np
import pytest

import explorer
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def setup():
    s = random_scene(120, rng=np.random.default_rng(21), noise=0.5)
    r = explorer.estimate_fundamental(s.x1, s.x2, "nonlinear")
    return s, r


def test_analytic_matches_monte_carlo(setup):
    s, r = setup
    ca = explorer.covariance_analytic(r.F, s.x1, s.x2)
    cm = explorer.covariance_monte_carlo(
        r.F,
        s.x1,
        s.x2,
        lambda a, b: explorer.estimate_fundamental(a, b, "nonlinear", degeneracy_check=False).F,
        n_trials=150,
        rng=2,
    )
    assert cm.n_trials == 150
    # with 150 trials a variance is known to about +-12 % (sqrt(2/150)); allow 35 %
    sa, sm = np.sqrt(np.diag(ca.cov_params)), np.sqrt(np.diag(cm.cov_params))
    assert np.all(np.abs(sa / sm - 1) < 0.35)
    assert abs(np.trace(ca.cov_F) / np.trace(cm.cov_F) - 1) < 0.35
    # the noise estimate recovers the simulated 0.5 px
    assert abs(ca.sigma - 0.5) < 0.1


def test_covariance_shapes_and_rank(setup):
    s, r = setup
    c = explorer.covariance_analytic(r.F, s.x1, s.x2)
    assert c.cov_F.shape == (9, 9) and c.cov_params.shape == (7, 7)
    assert np.allclose(c.cov_F, c.cov_F.T)
    w = np.linalg.eigvalsh(c.cov_F)
    assert np.all(w > -1e-15) and np.sum(w > 1e-12 * w.max()) == 7  # scale and rank removed
    assert np.allclose(c.cov_F @ c.F.ravel(), 0, atol=1e-12)  # no variance along F itself


def test_covariance_scales_with_noise():
    sig = []
    for noise in (0.25, 1.0):
        s = random_scene(150, rng=np.random.default_rng(3), noise=noise)
        r = explorer.estimate_fundamental(s.x1, s.x2, "gradient")
        sig.append(np.trace(explorer.covariance_analytic(r.F, s.x1, s.x2).cov_F))
    assert 10 < sig[1] / sig[0] < 22  # variance scales with sigma^2 = 16


def test_epipolar_band_contains_the_true_match_at_the_right_rate(setup):
    s, r = setup
    c = explorer.covariance_analytic(r.F, s.x1, s.x2)
    inside = []
    for k in range(len(s.x1)):
        band = explorer.epipolar_band(r.F, c.cov_F, s.x1_true[k], confidence=0.95)
        inside.append(band.contains(s.x2_true[k][None])[0])
        up, lo = band.boundary(s.image_size, 20)
        assert np.all(np.isfinite(up)) and np.all(np.isfinite(lo))
    # the band is the uncertainty of F only: noise-free points of the true F lie inside it
    assert np.mean(inside) > 0.85


def test_epipolar_band_from_image_2_and_bad_input(setup):
    s, r = setup
    c = explorer.covariance_analytic(r.F, s.x1, s.x2)
    band = explorer.epipolar_band(r.F, c.cov_F, s.x2[0], from_image=2)
    assert np.isclose(band.line @ np.r_[s.x1_true[0], 1] / np.hypot(*band.line[:2]), 0, atol=2.0)
    with pytest.raises(ValueError, match="cov_F"):
        explorer.epipolar_band(r.F, np.eye(3), s.x1[0])
    with pytest.raises(ValueError, match="from_image"):
        explorer.epipolar_band(r.F, c.cov_F, s.x1[0], from_image=3)


def test_monte_carlo_progress_and_cancel(setup):
    s, r = setup
    seen = []
    explorer.covariance_monte_carlo(
        r.F,
        s.x1,
        s.x2,
        lambda a, b: explorer.estimate_fundamental(a, b, "normalized").F,
        n_trials=5,
        rng=0,
        progress=lambda d, t: seen.append(d),
    )
    assert seen == [1, 2, 3, 4, 5]
    from explorer.progress import Cancelled

    with pytest.raises(Cancelled):
        explorer.covariance_monte_carlo(r.F, s.x1, s.x2, lambda a, b: r.F, n_trials=5, cancel=lambda: True)
