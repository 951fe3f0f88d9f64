"""One result contract for every estimation method, ours and the anchors (OpenCV, kornia).

On any input, an estimator either raises ValueError naming the parameter (a caller's
mistake), or returns a truthy result whose model is finite, of unit Frobenius norm (and of
rank 2 for F), or a falsy failure with a reason. Never another exception, never a warning.
"""

import warnings

import numpy as np
import pytest

import explorer
from explorer.synthetic import intrinsics, make_scene, project, random_scene, rotation

F_METHODS = tuple(explorer.FUNDAMENTAL_METHODS) + tuple(explorer.ANCHOR_METHODS)
H_METHODS = tuple(explorer.HOMOGRAPHY_METHODS)
K = intrinsics(600.0, (640, 480))


@pytest.fixture(scope="module", autouse=True)
def _libraries_imported():
    """Import the anchor libraries once, so that their import-time warnings are not taken
    for the estimators' own."""
    import cv2  # noqa: F401  (hard dependencies: a broken install fails, not skips)
    import kornia  # noqa: F401


def _general(rng, n=40):
    s = random_scene(n, rng=rng, noise=0.3)
    return s.x1, s.x2


def _planar(rng, n=150):
    R, t = rotation([0.1, 1, 0.2], 0.15), np.array([0.5, 0.1, 0.05])
    s = make_scene(K, K, R, t, n, rng=rng)
    X = s.X * (5.0 / s.X[:, 2])[:, None]
    x1, x2 = project(K, X), project(K, X @ R.T + t)
    return x1 + rng.normal(0, 0.3, x1.shape), x2 + rng.normal(0, 0.3, x2.shape)


def _rotation(rng, n=150):
    s = make_scene(K, K, rotation([0.2, 1, 0], 0.2), np.zeros(3), n, rng=rng, noise=0.3)
    return s.x1, s.x2


def _collinear(rng, n=40):
    t = rng.uniform(0, 400, n)
    return np.c_[t, 0.5 * t + 3], rng.uniform(0, 400, (n, 2))


def _duplicated(rng):
    x1, x2 = _general(rng, 20)
    return np.r_[x1, x1], np.r_[x2, x2]


def _coincident(rng):
    return np.tile([[10.0, 20.0]], (20, 1)), np.tile([[30.0, 5.0]], (20, 1))


def _scaled(factor):
    def make(rng):
        x1, x2 = _general(rng)
        return x1 * factor, x2 * factor

    return make


def _integer(rng):
    x1, x2 = _general(rng)
    return np.round(x1).astype(np.int64), np.round(x2).astype(np.int32)


HOSTILE = {
    "planar": _planar,
    "pure_rotation": _rotation,
    "collinear": _collinear,
    "duplicated": _duplicated,
    "eight_points": lambda rng: _general(rng, 8),
    "coincident": _coincident,
    "large_image": _scaled(1e4),
    "tiny": _scaled(1e-150),
    "integer": _integer,
}
BAD = {
    "complex": lambda rng: (_general(rng)[0] + 1j, _general(rng)[1]),
    "huge": lambda rng: _scaled(1e150)(rng),
    "nan": lambda rng: (np.where(np.eye(40, 2, dtype=bool), np.nan, _general(rng)[0]), _general(rng)[1]),
}


def _check_matrix(M, *, rank2):
    assert M.shape == (3, 3) and np.all(np.isfinite(M))
    assert abs(np.linalg.norm(M) - 1.0) < 1e-9
    s = np.linalg.svd(M, compute_uv=False)
    if rank2:  # s2 / s1 shrinks with the image size (1e-13 at 6e6 px): s3 is judged against s2
        assert s[1] > 0 and s[2] <= 1e-9 * s[1], s
    else:
        assert s[2] > 0, s


def _obeys_contract(call, model):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        r = call()
    assert not seen, [str(w.message) for w in seen]
    if r:
        _check_matrix(r.F if model == "F" else r.H, rank2=model == "F")
        assert r.success
    else:
        assert not r.success and isinstance(r.reason, str) and r.reason.strip()
    return r


def _call(model, method, x1, x2):
    if model == "H":
        return lambda: explorer.estimate_homography(x1, x2, method=method, rng=0)
    return lambda: explorer.estimate_fundamental(x1, x2, method, rng=0)


MODEL_METHODS = [("F", m) for m in F_METHODS] + [("H", m) for m in H_METHODS]


@pytest.mark.slow
@pytest.mark.parametrize("case", list(HOSTILE))
@pytest.mark.parametrize("model, method", MODEL_METHODS)
def test_every_method_obeys_the_contract(model, method, case):
    x1, x2 = HOSTILE[case](np.random.default_rng(7))
    r = _obeys_contract(_call(model, method, x1, x2), model)
    if case in ("coincident", "collinear"):
        assert not r
        assert model == "H" or "coincide" in r.reason or "collinear" in r.reason
    if case in ("planar", "pure_rotation"):  # F is not determined; H is
        assert (not r and "homography explains" in r.reason) if model == "F" else (r and r.rms < 3.0)
    if case == "large_image" and model == "F" and method not in explorer.ANCHOR_METHODS:
        assert r and r.rms < 1e4  # the geometry scales: 0.3 px of noise became 3000


@pytest.mark.parametrize("case", list(BAD))
@pytest.mark.parametrize("model, method", MODEL_METHODS)
def test_bad_points_raise_value_error_naming_x1(model, method, case):
    x1, x2 = BAD[case](np.random.default_rng(7))
    with pytest.raises(ValueError, match="x1"):
        _obeys_contract(_call(model, method, x1, x2), model)


OPTIONS = {"threshold": -1.0, "confidence": 2.0, "max_iter": -5}


def _takes(method, option):
    from explorer.adapters.fundamental import ANCHOR_SPECS
    from explorer.geometry.fundamental.estimate import SPECS

    return option in {**SPECS, **ANCHOR_SPECS}[method].options


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("method", F_METHODS)
def test_bad_options_raise_value_error_naming_them(method, option, rng):
    x1, x2 = _general(rng)
    kwargs = {option: OPTIONS[option]}
    with pytest.raises(ValueError, match=option):
        explorer.estimate_fundamental(x1, x2, method, **kwargs)


def test_every_robust_method_takes_the_options():
    robust = ("ransac", "msac", "lo_ransac", "opencv_lmeds", "opencv_ransac", "opencv_magsac", "kornia_ransac")
    assert all(_takes(m, o) for m in robust for o in OPTIONS)
    assert _takes("lmeds", "confidence") and _takes("lmeds", "n_samples")


@pytest.mark.parametrize(
    "options, match",
    [
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": -5}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"n_samples": 0}, "n_samples"),
        ({"n_samples": True}, "n_samples"),
        ({"threshold": -1.0}, "threshold"),
        ({"confidence": 2.0}, "confidence"),
    ],
)
@pytest.mark.parametrize("method", ["ransac", "lmeds"])
def test_robust_homography_options_are_validated(method, options, match, rng):
    x1, x2 = _planar(rng)
    with pytest.raises(ValueError, match=match):
        explorer.estimate_homography(x1, x2, method=method, **options)


@pytest.mark.parametrize("scale", [1e-2, 1.0, 1e3, 1e5])
@pytest.mark.parametrize("method", [m for m in H_METHODS if m != "a33"])
def test_homographies_of_any_image_size(method, scale, rng):
    """H is judged in the normalized frame: a plane seen in an image of 6e7 px is found (a33,
    the paper's unnormalized least squares, is singular there to working precision)."""
    x1, x2 = _planar(rng)
    r = explorer.estimate_homography(x1 * scale, x2 * scale, method=method, rng=0, threshold=2.0 * scale)
    assert r and r.rms < 2.0 * scale and r.n_inliers > 100
    S = np.diag([scale, scale, 1.0])
    unit = explorer.estimate_homography(x1, x2, method=method, rng=0, threshold=2.0).H
    expected = S @ unit @ np.linalg.inv(S)
    expected /= np.linalg.norm(expected) * np.sign(expected.ravel() @ r.H.ravel())
    assert np.linalg.norm(r.H - expected) < 1e-6


def test_a33_says_why_it_fails_on_large_coordinates(rng):
    x1, x2 = _planar(rng)
    r = explorer.estimate_homography(x1 * 1e5, x2 * 1e5, method="a33")
    assert not r and "unnormalized" in r.reason
    assert explorer.estimate_homography(x1 * 1e5, x2 * 1e5, method="dlt")


def test_anchors_fail_like_ours_on_a_plane_and_warn_on_an_almost_plane(rng):
    x1, x2 = _planar(rng, 150)
    for m in ("lmeds", *explorer.ANCHOR_METHODS):
        r = explorer.estimate_fundamental(x1, x2, m, rng=0)
        assert not r and "planar" in r.reason, m
    s = make_scene(K, K, rotation([0.1, 1, 0.2], 0.15), np.array([0.5, 0.1, 0.05]), 150, rng=rng, noise=0.3)
    X = s.X.copy()
    X[40:] *= (5.0 / X[40:, 2])[:, None]
    R, t = rotation([0.1, 1, 0.2], 0.15), np.array([0.5, 0.1, 0.05])
    x1 = project(K, X) + rng.normal(0, 0.3, (150, 2))
    x2 = project(K, X @ R.T + t) + rng.normal(0, 0.3, (150, 2))
    for m in ("lmeds", "opencv_8point", "opencv_lmeds"):
        r = explorer.estimate_fundamental(x1, x2, m, rng=0)
        assert r and any("homography explains" in w for w in r.warnings), m
        assert not explorer.estimate_fundamental(x1, x2, m, rng=0, degeneracy_check=False).warnings


def test_a_zero_or_rank3_library_answer_is_a_failure(rng, monkeypatch):
    """The one post-check of every method turns a library's F = 0 or rank-3 F into a failure."""
    import cv2

    x1, x2 = _general(rng)
    for bad in (np.zeros((3, 3)), np.eye(3), np.full((3, 3), np.nan)):
        monkeypatch.setattr(cv2, "findFundamentalMat", lambda *a, _F=bad: (_F, None))
        r = explorer.estimate_fundamental(x1, x2, "opencv_8point")
        assert not r and ("rank" in r.reason or "finite" in r.reason), r.reason


def _one_off_a_line(rng, n=40):
    """Collinear points but one: not collinear for the pre-check, degenerate for a sampler."""
    x1, x2 = _collinear(rng, n)
    x1[0, 1] += 5.0
    return x1, x2


def test_kornia_never_succeeds_with_a_zero_matrix():
    """kornia's RANSAC returns F = 0 on points collinear but for one (on every seed): the
    pre-check now refuses such points, and the post-check refuses F = 0 from any method."""
    from explorer.geometry.fundamental.contract import check_fundamental

    x1, x2 = _one_off_a_line(np.random.default_rng(0))
    for seed in range(3):
        r = _obeys_contract(lambda s=seed: explorer.estimate_fundamental(x1, x2, "kornia_ransac", rng=s), "F")
        assert not r and ("rank below 2" in r.reason or "collinear but for one" in r.reason)
    g1, g2 = _general(np.random.default_rng(1))
    r = check_fundamental("kornia_ransac", {"F": np.zeros((3, 3))}, g1, g2, np.random.default_rng(0), True, {}, 0.0)
    assert not r and "rank below 2" in r.reason


@pytest.mark.parametrize("method", F_METHODS)
def test_every_method_on_points_one_off_a_line(method):
    x1, x2 = _one_off_a_line(np.random.default_rng(0))
    _obeys_contract(_call("F", method, x1, x2), "F")


@pytest.mark.parametrize("method", explorer.ANCHOR_METHODS)
def test_anchors_take_progress_and_cancel_like_ours(method, rng):
    x1, x2 = _general(rng)
    seen = []
    assert explorer.estimate_fundamental(x1, x2, method, rng=0, progress=lambda d, t: seen.append((d, t)))
    assert seen[-1] == (1, 1)
    r = explorer.estimate_fundamental(x1, x2, method, rng=0, cancel=lambda: True)
    assert not r and "cancelled" in r.reason
