"""The fast nonlinear refinement (review 3.4.2) computes what its literal definitions do.

Each fast piece is checked against the review's formulas written out plainly here: eq. 19's
F = L B R and its derivatives, the map criterion and the switching rule of nonlinear.py,
the epipolar (eq. 15) and gradient (eq. 21) criteria with their derivatives by F, the
normal matrix and damped step of the LM, and the whole refinement against an LM driven by
those literal pieces.
"""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from explorer.geometry.fundamental import nonlinear, parameterization
from explorer.geometry.fundamental.criteria import (
    epipolar_criterion,
    epipolar_normal_equations,
    gradient_criterion,
    gradient_normal_equations,
    stacked_points,
)
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.nonlinear import SWITCH_FACTOR, refine
from explorer.geometry.fundamental.parameterization import (
    Map,
    block,
    chart,
    choose_map,
    from_params,
    map_criterion,
    to_params,
)
from explorer.geometry.homogeneous import to_homogeneous
from explorer.geometry.levenberg_marquardt import _damped_step, levenberg_marquardt, normal_matrix
from explorer.synthetic import fundamental_from_motion, intrinsics, make_scene, random_scene, rotation
from tests.conftest import f_error

ALL_MAPS = [Map(i, j, k) for i, j, k in itertools.product(range(3), range(3), range(4))]
OTHERS = {0: [1, 2], 1: [0, 2], 2: [0, 1]}


def literal_from_params(p, m):
    """Eq. (19) transposed: rows (i1, i2, i0), columns (j1, j2, j0) of F = L B R, and the
    derivatives of that product by each parameter."""
    b = np.ones(4)
    b[list(m.free)] = p[4:]
    L = lambda xp, yp: np.array([[1.0, 0.0], [0.0, 1.0], [-xp, -yp]])  # noqa: E731
    R = lambda x, y: np.array([[1.0, 0.0, -x], [0.0, 1.0, -y]])  # noqa: E731
    rows, cols = OTHERS[m.i0] + [m.i0], OTHERS[m.j0] + [m.j0]

    def F_of(q):
        bq = b.copy()
        bq[list(m.free)] = q[4:]
        G = np.empty((3, 3))
        G[np.ix_(rows, cols)] = L(q[2], q[3]) @ bq.reshape(2, 2) @ R(q[0], q[1])
        return G

    # the product is linear in each parameter: exact derivatives by unit differences
    J = np.stack([(F_of(p + e) - F_of(p)).ravel() for e in np.eye(7)], 1)
    return F_of(p), J


def literal_switch(Fn, current):
    """The switching rule as the module docstring states it, from the 36 criteria."""
    crit = map_criterion(Fn)
    best = choose_map(Fn, crit)
    entries = np.abs(block(Fn, current.i0, current.j0)).ravel()
    worse_map = crit[best.i0, best.j0] > SWITCH_FACTOR * crit[current.i0, current.j0]
    worse_k = entries.max() > SWITCH_FACTOR * entries[current.k]
    return best if (worse_map or worse_k) and best != current else None


def literal_criterion(F, dF, x1h, x2h, gradient):
    """d1, d2 (or f / g) and their derivatives through d/dF (N, 9) formed entry by entry."""
    l2, l1 = x1h @ F.T, x2h @ F
    r = np.einsum("ij,ij->i", l2, x2h)
    dr = (x2h[:, :, None] * x1h[:, None, :]).reshape(-1, 9)
    dn2 = np.zeros((len(r), 3, 3))
    dn2[:, :2, :] = 2.0 * l2[:, :2, None] * x1h[:, None, :]
    dn1 = np.zeros((len(r), 3, 3))
    dn1[:, :, :2] = 2.0 * x2h[:, :, None] * l1[:, None, :2]
    n1, n2 = l1[:, 0] ** 2 + l1[:, 1] ** 2, l2[:, 0] ** 2 + l2[:, 1] ** 2
    parts = (
        [(n1 + n2, (dn1 + dn2).reshape(-1, 9))] if gradient else [(n1, dn1.reshape(-1, 9)), (n2, dn2.reshape(-1, 9))]
    )
    vals, ders = [], []
    for q, dq in parts:
        ok = q > 0
        s = np.sqrt(np.where(ok, q, 1.0))
        vals.append(np.where(ok, r / s, 0.0))
        ders.append(np.where(ok[:, None], dr / s[:, None] - (r / (2 * s**3))[:, None] * dq, 0.0))
    return np.concatenate(vals), np.concatenate(ders) @ dF


def literal_refine(x1, x2, F0, criterion, norm, max_iter=100, sqrt_w=None):
    """refine driven by the literal pieces: the map chosen and switched from the 36 criteria
    after every accepted step, residuals and J in pixels."""
    x1h, x2h = to_homogeneous(x1), to_homogeneous(x2)
    K = norm.jacobian()
    Fn0 = norm.normalize(F0)
    Fn0 = Fn0 / np.linalg.norm(Fn0)
    state = {"map": choose_map(Fn0)}

    def make_fun(m):
        def fun(p):
            Fn, dFn = literal_from_params(p, m)
            r, J = literal_criterion(norm.denormalize(Fn), K @ dFn, x1h, x2h, criterion is gradient_criterion)
            return (r, J) if sqrt_w is None else (r * sqrt_w, J * sqrt_w[:, None])

        return fun

    def on_accept(p):
        Fn = literal_from_params(p, state["map"])[0]
        new = literal_switch(Fn, state["map"])
        if new is None:
            return None
        state["map"] = new
        return to_params(Fn, new), make_fun(new)

    m0 = state["map"]
    lm = levenberg_marquardt(make_fun(m0), to_params(Fn0, m0), max_iter=max_iter, on_accept=on_accept)
    return norm.denormalize(literal_from_params(lm.p, state["map"])[0]), lm, state["map"]


def _rank2(rng):
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
    return U @ np.diag([1.0, rng.uniform(0.2, 1.0), 0.0]) @ Vt


params = st.lists(st.floats(-50.0, 50.0, allow_nan=False), min_size=7, max_size=7).map(np.array)


@settings(max_examples=60, deadline=None)
@given(p=params, index=st.integers(0, 35))
def test_closed_form_map_is_eq19(p, index):
    m = ALL_MAPS[index]
    F, J = from_params(p, m, jacobian=True)
    F_lit, J_lit = literal_from_params(p, m)
    scale = max(1.0, np.abs(F_lit).max())
    assert np.allclose(F, F_lit, rtol=0, atol=1e-13 * scale)
    assert np.allclose(J, J_lit, rtol=0, atol=1e-11 * max(1.0, np.abs(J_lit).max()))
    assert np.array_equal(F, from_params(p, m))


@pytest.mark.parametrize("m", ALL_MAPS)
def test_closed_form_jacobian_zero_pattern(m, rng):
    """Exactly the 24 entries of eq. 19's derivatives that can be nonzero are filled."""
    p = rng.normal(size=7)
    _, J = from_params(p, m, jacobian=True)
    _, J_lit = literal_from_params(p, m)
    assert np.array_equal(J != 0, J_lit != 0) and np.count_nonzero(J) == 24


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), index=st.integers(0, 35), spread=st.floats(0.1, 20.0))
def test_switch_test_in_closed_form_is_the_rule(seed, index, spread):
    """The closed-form test fires exactly when the 36 criteria (or the block's entries) call
    for another map; ratios within 1e-9 of the factor are left out (rounding decides them)."""
    rng = np.random.default_rng(seed)
    m = ALL_MAPS[index]
    p = rng.normal(size=7) * spread
    Fn = from_params(p, m)
    Fn = Fn / np.linalg.norm(Fn)
    crit = map_criterion(Fn)
    a = np.abs(p)
    ratios = [crit.max() / crit[m.i0, m.j0], max(1.0, a[0], a[1]) * max(1.0, a[2], a[3]), a[4:].max()]
    if any(abs(q / SWITCH_FACTOR - 1.0) < 1e-9 for q in ratios):
        return
    switch = nonlinear._should_switch(p, m)
    expected = literal_switch(Fn, m)
    assert (switch[0] if switch else None) == expected


@pytest.mark.parametrize("criterion", [epipolar_criterion, gradient_criterion])
def test_criteria_equal_their_entrywise_form(criterion, rng):
    s = random_scene(200, rng=rng, noise=0.5, outlier_fraction=0.2)
    norm = Normalization(s.x1, s.x2)
    Fn = norm.normalize(s.F)
    m, p = chart(Fn / np.linalg.norm(Fn))
    Fq, dFn = from_params(p + rng.normal(0, 1e-3, 7), m, jacobian=True)
    F, dF = norm.denormalize(Fq), norm.jacobian() @ dFn
    x1h, x2h = to_homogeneous(s.x1), to_homogeneous(s.x2)
    r, J = criterion(F, dF, x1h, x2h)
    r_lit, J_lit = literal_criterion(F, dF, x1h, x2h, criterion is gradient_criterion)
    assert r.shape == r_lit.shape and J.shape == J_lit.shape
    assert np.allclose(r, r_lit, rtol=1e-9, atol=1e-9 * np.abs(r_lit).max())
    assert np.allclose(J, J_lit, rtol=1e-9, atol=1e-9 * np.abs(J_lit).max())


@pytest.mark.parametrize("criterion", [epipolar_criterion, gradient_criterion])
def test_criteria_at_the_epipole(criterion, rng):
    """x1 = (2, 3) is exactly the epipole of F: its line F x1 vanishes, so does its distance
    in image 2 and that row of J (and, for the gradient, only both lines together would)."""
    F = np.array([[1.0, 0.0, -2.0], [0.0, 1.0, -3.0], [1.0, 2.0, 3.0]])
    x1 = np.vstack([rng.normal(0, 5, (5, 2)), [2.0, 3.0]])
    x2 = rng.normal(0, 5, (6, 2))
    dF = rng.normal(size=(9, 7))
    x1h, x2h = to_homogeneous(x1), to_homogeneous(x2)
    r, J = criterion(F, dF, x1h, x2h)
    r_lit, J_lit = literal_criterion(F, dF, x1h, x2h, criterion is gradient_criterion)
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(J))
    assert np.allclose(r, r_lit, rtol=1e-12, atol=1e-12) and np.allclose(J, J_lit, rtol=1e-12, atol=1e-12)
    if criterion is epipolar_criterion:
        assert r[-1] == 0.0 and np.all(J[-1] == 0.0)


def test_chart_is_choose_map_and_to_params(rng):
    for _ in range(30):
        F = _rank2(rng)
        m, p = chart(F)
        assert m == choose_map(F)
        assert np.allclose(p, to_params(F, m), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("order", ["C", "F", "strided"])
def test_normal_matrix_and_damped_step(order, rng):
    J = rng.normal(size=(120, 7))
    J = {"C": J, "F": np.asfortranarray(J), "strided": J[::2]}[order]
    A = normal_matrix(J)
    assert np.allclose(A, J.T @ J, rtol=1e-13, atol=1e-12) and np.array_equal(A, A.T)
    g, diag = rng.normal(size=7), np.diag(A).copy()
    step = _damped_step(A, diag, 0.1, g)
    assert np.allclose(step, np.linalg.solve(A + 0.1 * np.diag(diag), -g), rtol=1e-10)
    assert _damped_step(np.ones((7, 7)), np.zeros(7), 0.0, g) is None  # singular: no step


def _forward_scene(rng):
    K, R = intrinsics(500.0, (640, 480)), rotation([0, 1, 0], 0.05)
    s = make_scene(K, K, R, np.array([0.05, 0.02, 1.0]), 150, rng=rng, noise=0.3, depth=(3, 10))
    return s, fundamental_from_motion(K, K, R, np.array([1.0, 0.2, 0.5]))


@pytest.mark.parametrize("criterion", [epipolar_criterion, gradient_criterion])
@pytest.mark.parametrize("case", ["plain", "switching"])
def test_refine_is_the_literal_refinement(criterion, case, rng):
    """Same iterations, same map switches, same map, the same F to the LM's tolerance."""
    if case == "switching":
        s, F0 = _forward_scene(rng)
    else:
        s = random_scene(300, rng=rng, noise=0.5)
        F0 = s.F + rng.normal(0, 1e-3 * np.abs(s.F).max(), (3, 3))
    norm = Normalization(s.x1, s.x2)
    ref = refine(s.x1, s.x2, F0, criterion, norm=norm)
    F_lit, lm_lit, m_lit = literal_refine(s.x1, s.x2, F0, criterion, norm)
    assert ref.lm.iterations == lm_lit.iterations and ref.lm.switches == lm_lit.switches
    assert ref.map == m_lit and ref.lm.converged == lm_lit.converged
    assert f_error(ref.F, F_lit) < 1e-8
    assert abs(ref.lm.cost - lm_lit.cost) <= 1e-10 * lm_lit.cost
    if case == "switching":
        assert ref.lm.switches >= 1


def test_map_criteria_evaluated_only_when_a_switch_is_due(rng, monkeypatch):
    """Without a switch, the 36 criteria (and their SVD) are computed once, for the start."""
    calls = []
    real = parameterization.map_criterion
    counted = lambda *a, **k: calls.append(1) or real(*a, **k)  # noqa: E731
    monkeypatch.setattr(parameterization, "map_criterion", counted)
    monkeypatch.setattr(nonlinear, "map_criterion", counted, raising=False)  # where it was imported
    s = random_scene(300, rng=rng, noise=0.5)
    F0 = s.F * (1.0 + rng.normal(0, 1e-3, (3, 3)))
    ref = refine(s.x1, s.x2, F0, epipolar_criterion, norm=Normalization(s.x1, s.x2))
    assert ref.lm.switches == 0 and ref.lm.iterations >= 2
    assert len(calls) == 1


@pytest.mark.parametrize(
    "criterion, normal",
    [(epipolar_criterion, epipolar_normal_equations), (gradient_criterion, gradient_normal_equations)],
)
@pytest.mark.parametrize("weighted", [False, True])
def test_normal_equations_in_the_hartley_frame(criterion, normal, weighted, rng):
    """(r, J^T r, J^T J) from the normalized F, its derivative and the scales of T1, T2 are
    those of the pixel criterion (whose J is formed), weights included."""
    s = random_scene(150, rng=rng, noise=0.5, outlier_fraction=0.2)
    norm = Normalization(s.x1, s.x2)
    Fn = norm.normalize(s.F)
    m, p = chart(Fn / np.linalg.norm(Fn))
    Fn, dFn = from_params(p + rng.normal(0, 1e-3, 7), m, jacobian=True)
    x1h, x2h = to_homogeneous(s.x1), to_homogeneous(s.x2)
    r, J = literal_criterion(norm.denormalize(Fn), norm.jacobian() @ dFn, x1h, x2h, criterion is gradient_criterion)
    w = rng.uniform(0.0, 2.0, r.size) if weighted else None
    if weighted:
        r, J = r * w, J * w[:, None]
    Xn = stacked_points(to_homogeneous(norm.x1), to_homogeneous(norm.x2))
    rn, g, A = normal(Fn, dFn, Xn, (norm.T1[0, 0], norm.T2[0, 0]), w)
    assert np.allclose(rn, r, rtol=1e-9, atol=1e-9 * np.abs(r).max())
    assert np.allclose(g, J.T @ r, rtol=1e-8, atol=1e-9 * np.abs(J.T @ r).max())
    assert np.allclose(A, J.T @ J, rtol=1e-8, atol=1e-9 * np.abs(J.T @ J).max())
    assert np.array_equal(A, A.T)


def test_weighted_refinement_is_the_literal_one(rng):
    """The M-estimator's weighted gradient refinement (review 3.7.1) on the normal equations."""
    s = random_scene(300, rng=rng, noise=0.5, outlier_fraction=0.2)
    w = np.where(rng.uniform(size=300) < 0.2, 0.0, rng.uniform(0.5, 1.0, 300))
    F0 = s.F * (1.0 + rng.normal(0, 1e-3, (3, 3)))
    norm = Normalization(s.x1, s.x2)
    ref = refine(s.x1, s.x2, F0, gradient_criterion, norm=norm, sqrt_w=np.sqrt(w), max_iter=20)
    F_lit, lm_lit, m_lit = literal_refine(s.x1, s.x2, F0, gradient_criterion, norm, max_iter=20, sqrt_w=np.sqrt(w))
    assert ref.lm.iterations == lm_lit.iterations and ref.map == m_lit
    assert f_error(ref.F, F_lit) < 1e-8 and abs(ref.lm.cost - lm_lit.cost) <= 1e-10 * lm_lit.cost


def test_lm_on_normal_equations_is_the_lm_on_jacobians(rng):
    """The same iterates whether fun gives (r, J) or (r, J^T r, J^T J) (a curve fit)."""
    t = np.linspace(0.0, 3.0, 40)
    y = 2.0 * np.exp(-1.3 * t) + 0.5 + rng.normal(0, 0.01, t.size)

    def fun(q):
        e = np.exp(-q[1] * t)
        return q[0] * e + q[2] - y, np.stack([e, -q[0] * t * e, np.ones_like(t)], 1)

    def normal(q):
        r, J = fun(q)
        return r, J.T @ r, J.T @ J

    a = levenberg_marquardt(fun, np.array([1.0, 0.5, 0.0]))
    b = levenberg_marquardt(normal, np.array([1.0, 0.5, 0.0]), normal=True)
    assert a.iterations == b.iterations and a.converged and b.converged
    assert np.allclose(a.p, b.p, rtol=1e-10) and np.allclose(a.JtJ, b.JtJ, rtol=1e-10)
    assert np.allclose(a.p, [2.0, 1.3, 0.5], atol=0.05)


def test_anisotropic_frame_falls_back_to_pixel_residuals(rng):
    """A frame whose scales differ along x and y has no single line scale: the criterion is
    then evaluated on the pixel F, with the same answer as the literal refinement."""
    s = random_scene(200, rng=rng, noise=0.5)
    norm = Normalization(s.x1, s.x2)
    norm.T1 = np.diag([1.0, 1.7, 1.0]) @ norm.T1
    F0 = s.F * (1.0 + rng.normal(0, 1e-3, (3, 3)))
    ref = refine(s.x1, s.x2, F0, epipolar_criterion, norm=norm)
    F_lit, lm_lit, m_lit = literal_refine(s.x1, s.x2, F0, epipolar_criterion, norm)
    assert ref.lm.iterations == lm_lit.iterations and ref.map == m_lit
    assert f_error(ref.F, F_lit) < 1e-8 and f_error(ref.F, s.F) < 1e-2
