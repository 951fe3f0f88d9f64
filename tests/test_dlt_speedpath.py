"""The fast paths of the homography DLT (explorer.geometry.homography_dlt) give the bits of
the plain formulas they replace: the preallocated DLT rows those of concatenating the rows,
the null vectors of one contiguous copy those of the strided stack (with np.linalg.norm's
bound and the finiteness test), the normalized DLT by LAPACK's dsyevd numpy's eigh -- and so
the estimators that use them give the very same F, H, inliers and GRIC."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_usac import _plane_scene as dominant_plane_scene

import explorer
import explorer.geometry.homography_dlt as dlt
from explorer.geometry.fundamental.design import EIGH_GAP, Normalization
from explorer.geometry.model_selection import ModelSelection, select_model
from explorer.synthetic import plane_scene, random_scene


def _rows_reference(x1, x2):
    """The DLT rows by concatenation (the code before the preallocated rows)."""
    h1 = np.concatenate([x1, np.ones(x1.shape[:-1] + (1,))], axis=-1)
    z = np.zeros_like(h1)
    u, v = x2[..., 0:1], x2[..., 1:2]
    r1 = np.concatenate([z, -h1, v * h1], axis=-1)
    r2 = np.concatenate([h1, z, -u * h1], axis=-1)
    return np.stack([r1, r2], axis=-2).reshape(x1.shape[:-2] + (-1, 9))


def _null_vectors_reference(A):
    """null_vectors_8x9 on the strided stack, with np.linalg.norm and np.isfinite (before)."""
    B = len(A)
    h, ok = np.zeros((B, 9)), np.ones(B, bool)
    try:
        h[:, :8] = np.linalg.solve(A[:, :, :8], -A[:, :, 8:])[:, :, 0]
    except np.linalg.LinAlgError:
        for i in range(B):
            try:
                h[i, :8] = np.linalg.solve(A[i, :, :8], -A[i, :, 8])
            except np.linalg.LinAlgError:
                ok[i] = False
    h[:, 8] = 1.0
    ok &= np.all(np.isfinite(h), axis=1) & (np.abs(h).max(axis=1) < 1e8)
    bound = np.prod(np.linalg.norm(A[:, :, :8], axis=2), axis=1)
    ok &= np.abs(np.linalg.det(A[:, :, :8])) > 1e-10 * bound
    h = np.where(ok[:, None], h, 0.0)
    h[~ok, 8] = 1.0
    return h / np.linalg.norm(h, axis=1, keepdims=True), ok


def _normalized_dlt_reference(x1, x2):
    """normalized_dlt by np.linalg.eigh of the concatenated rows (before)."""
    norm = Normalization(x1, x2)
    A = _rows_reference(norm.x1, norm.x2)
    ev, vec = np.linalg.eigh(A.T @ A)
    if ev[1] - ev[0] > EIGH_GAP * ev[-1]:
        H = vec[:, 0].reshape(3, 3)
    else:
        Hs, ok = dlt.dlt_homographies(norm.x1[None], norm.x2[None])
        if not ok[0]:
            return None
        H = Hs[0]
    return norm.inverse_T2() @ H @ norm.T1


def _same(a, b):
    """Bitwise equality of two arrays (shape, dtype and every bit, -0.0 and NaN included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _points(rng, shape, scale, zeros):
    x = rng.normal(size=shape) * scale
    x[rng.random(shape) < zeros] = 0.0  # exact zeros: signed products and negations of 0
    return x


@settings(max_examples=120, deadline=None)
@given(
    st.lists(st.integers(1, 4), max_size=2),
    st.integers(0, 12),
    st.sampled_from([1e-6, 1.0, 1e3, 1e12]),
    st.sampled_from([0.0, 0.3]),
    st.sampled_from([np.float64, np.float32, np.int64]),
    st.integers(0, 2**32 - 1),
)
def test_preallocated_rows_are_the_concatenated_rows(batch, n, scale, zeros, dtype, seed):
    rng = np.random.default_rng(seed)
    shape = (*batch, n, 2)
    x1 = _points(rng, shape, scale, zeros).astype(dtype)
    x2 = _points(rng, shape, scale, zeros).astype(dtype)
    assert _same(dlt.homography_rows(x1, x2), _rows_reference(x1, x2))


def _stack(rng, B, noise, degenerate):
    """B 4-point samples (B, 4, 2) x 2 in a normalized frame; ``degenerate`` of them with
    three points collinear in both images, a repeated match or all points at one place."""
    x1 = rng.normal(size=(B, 4, 2))
    x2 = x1 + noise * rng.normal(size=(B, 4, 2))
    kind = rng.integers(0, 3, B)
    pick = rng.random(B) < degenerate
    for i in np.flatnonzero(pick):
        if kind[i] == 0:
            x1[i, 2], x2[i, 2] = 0.5 * (x1[i, 0] + x1[i, 1]), 0.5 * (x2[i, 0] + x2[i, 1])  # rank 7
        elif kind[i] == 1:
            x1[i, 3], x2[i, 3] = x1[i, 0], x2[i, 0]  # a repeated match
        else:
            x1[i] = 0.0  # every point at the origin: exactly singular, solved one by one
    return x1, x2


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 300),
    st.sampled_from([1e-3, 0.1, 1.0]),
    st.sampled_from([0.0, 0.2, 1.0]),
    st.booleans(),
    st.integers(0, 2**32 - 1),
)
def test_null_vectors_of_the_contiguous_copy_are_those_of_the_stack(B, noise, degenerate, nan, seed):
    rng = np.random.default_rng(seed)
    x1, x2 = _stack(rng, B, noise, degenerate)
    if nan:
        x1[rng.integers(B), 0, 0] = np.nan
    A = dlt.homography_rows(x1, x2)
    with np.errstate(all="ignore"):  # NaN rows: LAPACK's own warnings, as before
        h, ok = dlt.null_vectors_8x9(A)
        h_ref, ok_ref = _null_vectors_reference(A)
    assert _same(h, h_ref) and _same(ok, ok_ref)
    if nan or degenerate == 1.0:
        assert not ok.all()  # the rejected systems were exercised


def _dlt_matches(rng, n, kind):
    x1 = rng.uniform(0, 640, (n, 2))
    if kind == "line":  # collinear: not determined (None by the SVD path)
        x1[:, 1] = 0.4 * x1[:, 0] + 3.0
    H = np.array([[1.1, 0.05, 12.0], [-0.03, 0.95, -7.0], [2e-4, -1e-4, 1.0]])
    y = np.c_[x1, np.ones(n)] @ H.T
    x2 = y[:, :2] / y[:, 2:]
    if kind == "noisy":
        x2 = x2 + rng.normal(size=(n, 2))
    elif kind == "random":
        x2 = rng.uniform(0, 640, (n, 2))
    elif kind == "line":
        x2 = x1 + 0.0
    return x1, x2


@pytest.mark.slow
@settings(max_examples=100, deadline=None)
@given(st.integers(4, 800), st.sampled_from(["exact", "noisy", "random", "line"]), st.integers(0, 2**32 - 1))
def test_normalized_dlt_by_dsyevd_is_numpys_eigh(n, kind, seed):
    x1, x2 = _dlt_matches(np.random.default_rng(seed), n, kind)
    H, H_ref = dlt.normalized_dlt(x1, x2), _normalized_dlt_reference(x1, x2)
    assert (H is None) == (H_ref is None)
    if kind == "line":
        assert H is None
    else:
        assert _same(H, H_ref)


def _key(v):
    """Every field of a result, bitwise, but its elapsed time."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return tuple((f.name, _key(getattr(v, f.name))) for f in dataclasses.fields(v) if f.name != "elapsed")
    if isinstance(v, np.ndarray):
        return (v.shape, str(v.dtype), v.tobytes())
    if isinstance(v, dict):
        return tuple(sorted((k, _key(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_key(x) for x in v)
    if isinstance(v, float):
        return np.float64(v).tobytes()
    return repr(v)


_SLOW = {"homography_rows": _rows_reference, "null_vectors_8x9": _null_vectors_reference}


def _use_slow(monkeypatch):
    """The reference DLT everywhere the estimators import it."""
    import explorer.geometry.dlt_moments as dlt_moments
    import explorer.geometry.fundamental.usac_kernel as usac_kernel
    import explorer.geometry.model_selection as model_selection
    import explorer.planar.usac_homography as usac_homography

    for name, fn in _SLOW.items():
        monkeypatch.setattr(dlt, name, fn)  # dlt_homographies looks homography_rows up here
    monkeypatch.setattr(usac_homography, "null_vectors_8x9", _null_vectors_reference)
    # the plane search has its own closed-form samples and moment refits (tested against the
    # plain pieces in tests/test_usac_speed8_plane.py); its moments fall back on normalized_dlt
    for mod in (dlt_moments, model_selection):
        monkeypatch.setattr(mod, "normalized_dlt", _normalized_dlt_reference)
    assert usac_kernel.dlt_homographies is dlt.dlt_homographies


@pytest.mark.slow
@pytest.mark.parametrize("method", ["usac", "ransac"])
def test_estimators_give_the_same_results_with_the_slow_dlt(method, monkeypatch):
    from explorer.planar.homography import estimate_homography

    scenes = []
    for seed in range(10):
        eps = (0.0, 0.3, 0.5, 0.7)[seed % 4]
        scenes.append(("F", random_scene(300, rng=np.random.default_rng(seed), noise=0.7, outlier_fraction=eps), seed))
        x1, x2, _, _ = dominant_plane_scene(np.random.default_rng(30 + seed), outliers=min(eps, 0.5))
        scenes.append(("F", SimpleNamespace(x1=x1, x2=x2), seed))  # 80 % of the inliers on a plane
        plane = plane_scene(200, rng=np.random.default_rng(90 + seed), noise=0.5, outlier_fraction=eps)
        scenes.append(("H", plane, seed))

    def run():
        out = []
        for kind, s, seed in scenes:
            if kind == "F":
                out.append(explorer.estimate_fundamental(s.x1, s.x2, method, rng=seed))
            else:  # the plane: its H, and GRIC against the true F (plane search, then the DLT)
                out.append(estimate_homography(s.x1, s.x2, method=method, rng=seed))
                out.append(select_model(s.x1, s.x2, s.F, ~s.outliers, np.random.default_rng(seed)))
        return out

    fast = run()
    _use_slow(monkeypatch)
    slow = run()
    assert [_key(r) for r in fast] == [_key(r) for r in slow]
    selections = [r if isinstance(r, ModelSelection) else getattr(r, "model_selection", None) for r in fast]
    selections = [m for m in selections if isinstance(m, ModelSelection)]
    assert {m.verdict for m in selections} == {"F", "H"}  # both branches of GRIC compared
    assert any(m.H is not None and m.verdict == "F" for m in selections)  # a dominant plane's DLT under F
