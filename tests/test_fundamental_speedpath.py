"""The fast paths of the normalized 8-point and of the result contract give what the exact
formulas give: the scatter pre-check agrees with the SVD tests, the normal-matrix eigenvector
with the SVD's, one Normalization shared by the contract, the method and its kernel."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import explorer
from explorer.geometry.epipolar import epipolar_distances
from explorer.geometry.fundamental import configuration as cfg
from explorer.geometry.fundamental.design import (
    Normalization,
    design_matrix,
    least_eigenvector,
    normalization,
    sharing_normalization,
)
from explorer.geometry.homogeneous import hartley_transform, normalize_matrix, to_homogeneous
from explorer.synthetic import random_scene


def _exact_problem(x1, x2):
    """configuration_problem by the SVD tests alone (the code before the scatter path)."""
    for name, x in (("image 1", x1), ("image 2", x2)):
        big, small = cfg._spread(x)
        if big <= 1e-9 * (1.0 + float(np.abs(x).max(initial=0.0))):
            return f"all points of {name} coincide"
        if small <= 1e-9 * big:
            return f"the points of {name} are collinear"
        if cfg._collinear_but_one(x, big):
            return f"the points of {name} are collinear but for one, which leaves F undetermined"
    return None


def _configuration(kind, n, offset, rng):
    t = rng.uniform(-300, 300, n)
    if kind == "line":
        x = np.c_[t, 0.3 * t + 7]
    elif kind == "one_off":
        x = np.c_[t, 0.3 * t + 7]
        x[rng.integers(n), 1] += offset
    elif kind == "coincident":
        x = np.tile([[12.0, -4.0]], (n, 1)) + offset * 1e-12
    else:
        x = rng.uniform(-300, 300, (n, 2))
    return x + rng.uniform(-1e3, 1e3, 2)


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from(["line", "one_off", "coincident", "spread"]),
    st.integers(4, 60),
    st.sampled_from([1e-9, 1e-6, 1e-3, 1.0, 50.0]),
    st.integers(0, 2**32 - 1),
)
def test_scatter_precheck_agrees_with_the_svd_tests(kind, n, offset, seed):
    rng = np.random.default_rng(seed)
    x1, x2 = _configuration(kind, n, offset, rng), rng.uniform(0, 500, (n, 2))
    want = _exact_problem(x1, x2)
    assert cfg.configuration_problem(x1, x2) == want
    assert cfg.configuration_problem(x1, x2, Normalization(x1, x2)) == want
    assert cfg.configuration_problem(x2, x1, Normalization(x2, x1)) == _exact_problem(x2, x1)


def _ill_conditioned(rng, n, spread):
    """Matches in a patch of ``spread`` px of a large image, a short baseline."""
    s = random_scene(n, rng=rng, noise=0.0)
    c = s.x1.mean(axis=0)
    return c + (s.x1 - c) * spread / 500, c + (s.x2 - c) * spread / 500 + 1e-3 * rng.normal(size=(n, 2))


@pytest.mark.parametrize("spread", [500.0, 5.0, 0.05])
@pytest.mark.parametrize("n", [8, 9, 50, 1000])
def test_eigenvector_of_the_normal_matrix_matches_the_svd(spread, n):
    rng = np.random.default_rng(n)
    x1, x2 = _ill_conditioned(rng, n, spread)
    norm = Normalization(x1, x2)
    U = design_matrix(norm.x1, norm.x2)
    f = least_eigenvector(U)
    g = np.linalg.svd(np.vstack([U, np.zeros((max(0, 9 - n), 9))]), full_matrices=False)[2][-1]
    assert abs(np.linalg.norm(f) - 1.0) < 1e-12
    assert min(np.linalg.norm(f - g), np.linalg.norm(f + g)) < 1e-9


def test_design_matrix_rows_are_kron_x2_x1():
    rng = np.random.default_rng(1)
    x1, x2 = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    U = design_matrix(x1, x2)
    h1, h2 = to_homogeneous(x1), to_homogeneous(x2)
    assert np.allclose(U, np.stack([np.kron(b, a) for a, b in zip(h1, h2)]), rtol=0, atol=1e-15)


def test_normalization_is_hartleys_and_shared_only_for_the_same_arrays():
    rng = np.random.default_rng(2)
    x1, x2 = rng.uniform(0, 640, (30, 2)), rng.uniform(0, 480, (30, 2))
    norm = Normalization(x1, x2)
    assert np.allclose(norm.T1, hartley_transform(x1)) and np.allclose(norm.x1, x1 @ norm.T1[:2, :2].T + norm.T1[:2, 2])
    assert np.allclose(np.mean(np.linalg.norm(norm.x2, axis=1)), np.sqrt(2.0))
    F = rng.normal(size=(3, 3))
    assert np.allclose(norm.denormalize(norm.normalize(F)), F)
    with sharing_normalization(x1, x2) as shared:
        assert normalization(x1, x2) is shared
        assert normalization(x1.copy(), x2) is not shared
        assert not np.array_equal(normalization(x1, x2, enabled=False).T1, shared.T1)
    assert normalization(x1, x2) is not shared


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-3, 1.0, 1e6, 1e200]))
def test_epipolar_distances_fast_path_equals_the_guarded_ratio(seed, scale):
    rng = np.random.default_rng(seed)
    x1, x2 = rng.uniform(0, 500, (20, 2)), rng.uniform(0, 500, (20, 2))
    F = rng.normal(size=(3, 3)) * scale
    if seed % 3 == 0:  # a point at the epipole of image 1: its line in image 2 is undefined
        e = np.linalg.svd(F)[2][-1]
        x1[0] = e[:2] / e[2]
    d1, d2 = epipolar_distances(F, x1, x2)
    h1, h2 = to_homogeneous(x1), to_homogeneous(x2)
    l2, l1 = h1 @ F.T, h2 @ F
    r = np.einsum("ij,ij->i", l2, h2)
    for d, lines in ((d1, l1), (d2, l2)):
        want = np.zeros_like(r)
        with np.errstate(all="ignore"):
            n = np.hypot(lines[:, 0], lines[:, 1])
            ok = n > 1e-12 * np.abs(lines).max(axis=1)
            want[ok] = r[ok] / n[ok]
        want[~np.isfinite(want)] = 0.0
        assert np.allclose(d, want, rtol=1e-9, atol=0)


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_normalize_matrix_of_one_matrix_equals_the_stacked_form(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-200, 200)
    if seed % 4 == 0:
        M[1, 1] = -np.abs(M).max()  # the largest entry negative
    assert np.allclose(normalize_matrix(M), normalize_matrix(M[None])[0], rtol=1e-15, atol=0)
    assert np.array_equal(normalize_matrix(np.zeros((3, 3))), np.zeros((3, 3)))


def test_normalized_needs_no_generator_but_validates_rng():
    s = random_scene(50, rng=np.random.default_rng(0), noise=0.5)
    r = explorer.estimate_fundamental(s.x1, s.x2, "normalized", degeneracy_check=False)
    assert r and np.isclose(np.linalg.norm(r.F), 1.0)
    with pytest.raises(ValueError, match="rng"):
        explorer.estimate_fundamental(s.x1, s.x2, "normalized", rng=-1, degeneracy_check=False)
    with pytest.raises(ValueError, match="rng"):
        explorer.estimate_fundamental(s.x1, s.x2, "normalized", rng="seed", degeneracy_check=False)


@pytest.mark.parametrize("method", ["ransac", "lmeds", "msac"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_final_fits_to_the_looser_tolerance_give_the_tight_tolerances_answer(method, seed, monkeypatch):
    """LMedS's and RANSAC's final refinement stops at methods.REFINE_FTOL: the same inliers
    and iterations as at the review methods' 1e-12, F equal to well below its noise."""
    from explorer.geometry.fundamental import methods
    from explorer.geometry.fundamental.nonlinear import FTOL

    s = random_scene(400, rng=np.random.default_rng(seed), noise=0.5, outlier_fraction=0.3)
    assert methods.REFINE_FTOL > FTOL
    fast = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    monkeypatch.setattr(methods, "REFINE_FTOL", FTOL)
    tight = explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed)
    assert fast and tight
    assert np.array_equal(fast.inliers, tight.inliers) and fast.iterations == tight.iterations
    assert min(np.abs(fast.F - tight.F).max(), np.abs(fast.F + tight.F).max()) < 1e-5
    assert abs(fast.rms - tight.rms) <= 1e-6 * tight.rms


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-6, 1e6))
def test_direct_lapack_calls_give_numpys_bits(seed, scale):
    from explorer.geometry.fundamental.design import rank2_projection, svd3, symmetric_eigh
    from explorer.geometry.homogeneous import enforce_rank2

    rng = np.random.default_rng(seed)
    U = scale * rng.normal(size=(20, 9))
    for got, ref in ((symmetric_eigh(U.T @ U), np.linalg.eigh(U.T @ U)), (svd3(U[:3, :3]), np.linalg.svd(U[:3, :3]))):
        assert all(np.array_equal(a, b) for a, b in zip(got, ref))
    assert np.array_equal(rank2_projection(U[:3, :3]), enforce_rank2(U[:3, :3]))
    bad = U[:3, :3].copy()
    bad[0, 0] = np.nan  # not finite: numpy's own calls, which raise as before
    for fn, arg in ((rank2_projection, bad), (enforce_rank2, bad), (symmetric_eigh, np.full((3, 3), np.inf))):
        with pytest.raises(np.linalg.LinAlgError):
            fn(arg)


@pytest.mark.parametrize("case", [(0, 0.3), (1, 0.5), (2, 0.7)])
def test_usac_scores_by_the_linear_forms_as_by_the_lines(case, monkeypatch):
    """usac ranks three or more models by the float32 linear forms (EpipolarForms); scored by
    the lines' formula (the kernel's _sampson, the path before) it gives the same answer."""
    from explorer.geometry.fundamental.usac_kernel import UsacFundamentalKernel

    seed, eps = case
    s = random_scene(500, rng=np.random.default_rng(seed), noise=0.7, outlier_fraction=eps)
    fast = explorer.estimate_fundamental(s.x1, s.x2, rng=seed)
    forms = UsacFundamentalKernel.residuals_sq

    def by_lines(self, F, subset=None):
        return self._sampson(F, subset)[0] if F.shape[0] > 2 else forms(self, F, subset)

    monkeypatch.setattr(UsacFundamentalKernel, "residuals_sq", by_lines)
    slow = explorer.estimate_fundamental(s.x1, s.x2, rng=seed)
    assert fast and slow and np.array_equal(fast.F, slow.F) and np.array_equal(fast.inliers, slow.inliers)
    assert fast.iterations == slow.iterations and fast.info == slow.info
