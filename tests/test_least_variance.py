"""The last step of the robust H default: the weights chosen by the least asymptotic variance
(explorer.robust.least_variance; issue 11)."""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_strategies import fuzz
from hypothesis import given
from hypothesis import strategies as st

import explorer
import explorer.planar.usac_homography as uh
from explorer.robust import least_variance as lv
from explorer.robust.sigma_consensus import MagsacScore
from explorer.synthetic import plane_scene


def _gaussian_norms(rng, n, s, dof):
    return np.linalg.norm(rng.normal(0.0, s, (n, dof)), axis=1)


@pytest.mark.parametrize("dof", [1, 2])
def test_the_least_squares_factor_is_the_variance_of_a_coordinate(dof):
    r = _gaussian_norms(np.random.default_rng(0), 100_000, 0.7, dof)
    f = lv.factor(lv.variance_terms(lambda x: np.ones_like(x), r, dof))
    assert f == pytest.approx(0.49, rel=0.02)


@pytest.mark.parametrize("kind", ["huber", "cauchy"])
def test_the_constants_give_95_percent_efficiency_at_a_gaussian(kind):
    # the textbook constants (1.345, 2.385) are the 95 % efficient ones for one degree of
    # freedom: factor(M) = factor(least squares) / 0.95
    rng = np.random.default_rng(1)
    r = _gaussian_norms(rng, 400_000, 1.0, 1)
    ls = lv.factor(lv.variance_terms(lambda x: np.ones_like(x), r, 1))
    m = lv.factor(lv.variance_terms(lv.m_weights(kind, lv.M_CONSTANTS[kind], np.inf), r, 1))
    assert m / ls == pytest.approx(1 / 0.95, rel=0.01)


def test_the_derivative_term_matches_the_closed_form_of_huber():
    # Huber: w = min(1, c / r), r w' = -w beyond c, 0 within
    r = np.array([0.2, 0.5, 0.9, 1.1, 2.0, 4.0])  # away from the kink at c = 1
    a, b = lv.variance_terms(lv.m_weights("huber", 1.0, np.inf), r, 2)
    w = np.minimum(1, 1 / r)
    assert np.allclose(a, w**2 * r**2 / 2)
    assert np.allclose(b, np.where(r > 1, w / 2, 1.0), atol=1e-6)


@pytest.mark.parametrize("dof", [1, 2])
def test_chi_scale_recovers_the_noise_through_the_cut(dof):
    rng = np.random.default_rng(2)
    r = _gaussian_norms(rng, 50_000, 0.8, dof)
    for T in (1.6, 3.0, np.inf):
        assert lv.chi_scale(r[r <= T], T, dof) == pytest.approx(0.8, rel=0.02)


def test_gaussian_noise_keeps_sigma_consensus_and_a_heavy_tail_takes_an_m_estimator():
    T, picks_gauss, picks_tail = 3.0 * 3**0.5, [], []
    for s in range(60):
        rng = np.random.default_rng(100 + s)
        g = _gaussian_norms(rng, 1000, 0.6, 2)
        tail = np.r_[_gaussian_norms(rng, 900, 0.3, 2), _gaussian_norms(rng, 100, 1.5, 2)]
        for r, picks in ((g, picks_gauss), (tail, picks_tail)):
            t = lv.adaptive_threshold(r * r, T, 8)
            picks.append(lv.choose(r, T, t, 2)[0])
    # at a Gaussian sigma-consensus is the tighter (Huber's factor about 7 % above it), and the
    # one-sided 5 % test seldom takes the other
    assert picks_gauss.count("sigma-consensus") >= 57, picks_gauss
    assert sum(p != "sigma-consensus" for p in picks_tail) >= 57, picks_tail


def test_tighter_needs_the_difference_to_be_significant():
    rng = np.random.default_rng(3)
    ls_w, huber = (lambda x: np.ones_like(x)), lv.m_weights("huber", 1.345, np.inf)
    g = _gaussian_norms(rng, 2_000, 1.0, 2)
    # at a Gaussian Huber is the less efficient: never significantly tighter
    assert not lv.tighter(lv.variance_terms(huber, g, 2), lv.variance_terms(ls_w, g, 2))
    assert not lv.tighter(lv.variance_terms(ls_w, g, 2), lv.variance_terms(ls_w, g, 2))
    # a 10 % tail at 5 sigma: Huber's factor is well below least squares'
    tail = np.r_[_gaussian_norms(rng, 1_800, 1.0, 2), _gaussian_norms(rng, 200, 5.0, 2)]
    assert lv.tighter(lv.variance_terms(huber, tail, 2), lv.variance_terms(ls_w, tail, 2))
    # a difference far smaller than the noise of the sample is not enough
    few = tail[::100]
    assert not lv.tighter(
        lv.variance_terms(lv.m_weights("huber", 50.0, np.inf), few, 2), lv.variance_terms(ls_w, few, 2)
    )


def test_m_weights_names_an_unknown_kind():
    with pytest.raises(ValueError, match="kind"):
        lv.m_weights("tukey", 1.0, 3.0)


def test_too_few_residuals_fall_back_on_sigma_consensus():
    model = np.eye(3)
    r2 = np.full(5, 0.25)
    out = lv.final_reweighting(model, lambda m: r2, lambda m, w: m, 5.0, 8, 2)
    assert out.weights == "sigma-consensus" and out.factors == {} and np.array_equal(out.model, model)


def _heavy_scene(seed, n=400):
    """A plane at 30 % outliers whose inliers' noise is a real detector's kind: 0.3 px on most
    coordinates, 1.5 px on a fifth of the matches."""
    rng = np.random.default_rng(seed)
    sc = plane_scene(n, rng=rng, noise=0.0, outlier_fraction=0.3)
    s = np.where(rng.random(n) < 0.2, 1.5, 0.3)[:, None]
    inl = ~sc.outliers[:, None]
    x1 = sc.x1 + inl * rng.normal(0, 1, (n, 2)) * s
    x2 = sc.x2 + inl * rng.normal(0, 1, (n, 2)) * s
    return sc, x1, x2


def _error(H, sc):
    g1, g2 = sc.x1_true[~sc.outliers], sc.x2_true[~sc.outliers]
    y = np.c_[g1, np.ones(len(g1))] @ H.T
    return float(np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:] - g2) ** 2, axis=1))))


def _sigma_alone(monkeypatch):
    def sigma_only(model, residuals_sq, fit, lo_threshold, n_params, dof):
        last = lv.sigma_consensus(model, residuals_sq, fit, lo_threshold, n_params)
        return lv.FinalReweighting(last.model, "sigma-consensus", last.threshold, last.rounds, {})

    monkeypatch.setattr(uh, "final_reweighting", sigma_only)


def test_a_heavy_tailed_noise_takes_an_m_estimator_and_gains(monkeypatch):
    scenes = [_heavy_scene(900 + s) for s in range(12)]
    runs = [explorer.estimate_homography(x1, x2, rng=s) for s, (_, x1, x2) in enumerate(scenes)]
    chosen = [r.info["final_weights"] for r in runs]
    assert sum(c in ("huber", "cauchy") for c in chosen) >= 10, chosen
    for r in runs:
        f = r.info["variance_factors"]
        if r.info["final_weights"] != "sigma-consensus":
            assert f[r.info["final_weights"]] < f["sigma-consensus"]
            assert r.info["sigma_consensus_threshold"] is None
    err = np.mean([_error(r.H, sc) for r, (sc, *_) in zip(runs, scenes)])
    _sigma_alone(monkeypatch)
    before = np.mean(
        [_error(explorer.estimate_homography(x1, x2, rng=s).H, sc) for s, (sc, x1, x2) in enumerate(scenes)]
    )
    assert err < 0.9 * before, (err, before)  # measured: 0.069 against 0.090 px


def test_gaussian_noise_gives_the_sigma_consensus_result_to_the_bit(monkeypatch):
    scenes = [plane_scene(300, rng=np.random.default_rng(950 + s), noise=0.8, outlier_fraction=0.5) for s in range(6)]
    runs = [explorer.estimate_homography(sc.x1, sc.x2, rng=s) for s, sc in enumerate(scenes)]
    assert all(r.info["final_weights"] == "sigma-consensus" for r in runs)
    assert all(r.info["sigma_consensus_threshold"] > 0 for r in runs)
    _sigma_alone(monkeypatch)
    for s, (sc, r) in enumerate(zip(scenes, runs)):
        assert np.array_equal(explorer.estimate_homography(sc.x1, sc.x2, rng=s).H, r.H)


def test_sigma_consensus_weights_are_the_ones_its_step_uses():
    # choose() scores sigma-consensus by MagsacScore's weights at the step's own threshold
    r = _gaussian_norms(np.random.default_rng(4), 500, 0.5, 2)
    t = lv.adaptive_threshold(r * r, 5.0, 8)
    _, f = lv.choose(r, 5.0, t, 2)
    a, b = lv.variance_terms(lambda x: MagsacScore(t).weights(x * x), r[r <= 5.0], 2)
    assert f["sigma-consensus"] == pytest.approx(a.mean() / b.mean() ** 2)


@fuzz(60)
@given(
    values=st.lists(st.one_of(st.floats(-1e3, 1e3), st.just(0.0), st.just(np.inf)), min_size=0, max_size=60),
    lo=st.floats(1e-3, 1e3),
)
def test_final_reweighting_of_any_residuals_is_a_finite_model(values, lo):
    # a location problem: the model is one number, its residuals the distances to it
    x = np.array(values, float)

    def residuals_sq(m):
        with np.errstate(invalid="ignore"):
            r2 = (x - m[0]) ** 2
        return np.where(np.isfinite(r2), r2, np.inf)

    def fit(m, w):
        w = np.where(np.isfinite(x), w, 0.0)
        return np.array([np.sum(w * np.where(np.isfinite(x), x, 0.0)) / w.sum()]) if w.sum() > 0 else m

    out = lv.final_reweighting(np.array([0.0]), residuals_sq, fit, lo, 1, 1)
    assert out.weights in ("sigma-consensus", "huber", "cauchy")
    assert np.all(np.isfinite(out.model)) and out.rounds >= 0
