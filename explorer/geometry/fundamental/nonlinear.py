"""Nonlinear minimization in the 7-parameter space of rank-2 matrices (review 3.4.2).

Levenberg-Marquardt over the epipole-based parameterization; the map is chosen at the
start by maximizing (ad - bc)^2 sqrt(x^2+y^2+1) sqrt(x'^2+y'^2+1) and re-chosen after every
accepted step, switching when another map is better by a factor ``SWITCH_FACTOR`` (the
hysteresis avoids ping-pong at a tie). The parameters live in Hartley-normalized
coordinates for conditioning; residuals are in pixels.

The test for a switch after each step is in closed form from the parameters (see
:func:`_switch_due`); the 36 criteria are evaluated only when it fires. The epipolar and
gradient criteria are evaluated in the Hartley frame too, as the Gauss-Newton normal
equations of the pixel residuals (``criterion.normal_equations``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.geometry.fundamental.criteria import epipolar_normal_equations, point_moments, stacked_points
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.parameterization import (
    Map,
    chart,
    choose_map,
    from_params,
    to_params,
)
from explorer.geometry.levenberg_marquardt import GTOL, LMResult, levenberg_marquardt

SWITCH_FACTOR = 2.0
#: The LM's relative cost decrease at which the review's nonlinear methods stop (the
#: default of :func:`explorer.geometry.levenberg_marquardt.levenberg_marquardt`).
FTOL = 1e-12


@dataclass
class Refined:
    """The result of :func:`refine`: the pixel F, the optimizer's report, the final map."""

    F: np.ndarray  # pixel F, unnormalized scale
    lm: LMResult
    map: Map  # final map (normalized frame)
    dF: np.ndarray  # d vec(F_pixel) / dp at the solution, (9, 7)


def _switch_due(p: np.ndarray) -> bool:
    """Whether another map beats the current one, whose parameters are p, by SWITCH_FACTOR.

    For a rank-2 F the cofactor matrix is proportional to e2 e1^T, so the map criterion of
    (i0, j0) is proportional to |e2[i0]| |e1[j0]| (unit epipoles): the best map's criterion
    over the current one's is max(1, |x|, |y|) max(1, |x'|, |y'|), the epipoles having 1 at
    the current j0 and i0. The current block is divided by its entry k, so a better k is a
    free block entry above SWITCH_FACTOR in absolute value.
    """
    x, y, xp, yp, *free = np.abs(p).tolist()
    return max(1.0, x, y) * max(1.0, xp, yp) > SWITCH_FACTOR or max(free) > SWITCH_FACTOR


def _should_switch(p: np.ndarray, current: Map) -> tuple[Map, np.ndarray] | None:
    """The better map and the normalized F of p (in map ``current``) when a switch is due."""
    if not _switch_due(p):
        return None
    Fn = from_params(p, current)
    best = choose_map(Fn)
    return (best, Fn) if best != current else None


def _columns(x: np.ndarray) -> np.ndarray:
    """Homogeneous points (N, 3) as a view of contiguous (3, N) columns (the criteria's layout)."""
    X = np.ones((3, x.shape[0]))
    X[:2] = x.T
    return X.T


def _residual_function(x1, x2, criterion, norm: Normalization, sqrt_w):
    """``make(m)``: the LM's function of the parameters in map m, and whether it gives the
    normal equations. Criteria that have them (``criterion.normal_equations``) are evaluated
    in the (isotropic) Hartley frame of ``norm`` (the same pixel residuals, J never formed);
    the others on the pixel F and its derivative K dFn."""
    normal = getattr(criterion, "normal_equations", None)
    isotropic = norm.T1[0, 0] == norm.T1[1, 1] and norm.T2[0, 0] == norm.T2[1, 1]  # line scales s1, s2
    if normal is not None and isotropic:
        X = stacked_points(_columns(x1), _columns(x2))
        Xn = np.matmul(np.stack((norm.T1, norm.T2)), X)
        scales = np.array([norm.T1[0, 0], norm.T2[0, 0]])
        extra = {"moments": point_moments(Xn)} if normal is epipolar_normal_equations else {}

        def make(m: Map):
            def fun(p):
                Fn, dFn = from_params(p, m, jacobian=True)
                return normal(Fn, dFn, Xn, scales, sqrt_w, **extra)

            return fun

        return make, True
    x1h, x2h = _columns(x1), _columns(x2)
    K = norm.jacobian()  # d vec(F) / d vec(Fn)

    def make(m: Map):
        def fun(p):
            Fn, dFn = from_params(p, m, jacobian=True)
            r, J = criterion(norm.denormalize(Fn), K @ dFn, x1h, x2h)
            if sqrt_w is not None:
                r, J = r * sqrt_w, J * sqrt_w[:, None]
            return r, J

        return fun

    return make, False


def refine(
    x1, x2, F0, criterion, *, norm: Normalization, sqrt_w=None, max_iter=100, ftol=FTOL, predicted=False, gtol=GTOL
) -> Refined:
    """Minimize ``criterion`` from the initial pixel estimate F0 (rank 2 or nearly).

    x1, x2 (N, 2) pixels, ``norm`` their Hartley normalization; ``sqrt_w`` (M,) multiplies
    the residuals (robust or inlier weights); ``ftol``: the LM stops when a step lowers the
    cost by at most this share of it (``predicted``: also when the next Gauss-Newton step
    would, :func:`~explorer.geometry.levenberg_marquardt.levenberg_marquardt`); ``gtol``: the
    gradient test of every stop.
    """
    make_fun, normal = _residual_function(x1, x2, criterion, norm, sqrt_w)
    Fn0 = norm.normalize(F0)
    Fn0 = Fn0 / np.linalg.norm(Fn0)
    m0, p0 = chart(Fn0)
    state = {"map": m0}

    def on_accept(p):
        switch = _should_switch(p, state["map"])
        if switch is None:
            return None
        new, Fn = switch
        state["map"] = new
        return to_params(Fn, new), make_fun(new)

    lm = levenberg_marquardt(
        make_fun(m0),
        p0,
        max_iter=max_iter,
        ftol=ftol,
        on_accept=on_accept,
        normal=normal,
        predicted=predicted,
        gtol=gtol,
    )
    m = state["map"]
    Fn, dFn = from_params(lm.p, m, jacobian=True)
    return Refined(norm.denormalize(Fn), lm, m, norm.jacobian() @ dFn)
