"""Nonlinear minimization in the 7-parameter space of rank-2 matrices (review 3.4.2).

Levenberg-Marquardt over the epipole-based parameterization; the map is chosen at the
start by maximizing (ad - bc)^2 sqrt(x^2+y^2+1) sqrt(x'^2+y'^2+1) and re-chosen after every
accepted step, switching when another map is better by a factor ``SWITCH_FACTOR`` (the
hysteresis avoids ping-pong at a tie). The parameters live in Hartley-normalized
coordinates for conditioning; residuals are in pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.parameterization import (
    Map,
    block,
    choose_map,
    from_params,
    map_criterion,
    to_params,
)
from explorer.geometry.homogeneous import to_homogeneous
from explorer.geometry.levenberg_marquardt import LMResult, levenberg_marquardt

SWITCH_FACTOR = 2.0


@dataclass
class Refined:
    F: np.ndarray  # pixel F, unnormalized scale
    lm: LMResult
    map: Map  # final map (normalized frame)
    dF: np.ndarray  # d vec(F_pixel) / dp at the solution, (9, 7)


def _should_switch(Fn: np.ndarray, current: Map) -> Map | None:
    crit = map_criterion(Fn)
    best = choose_map(Fn, crit)
    entries = np.abs(block(Fn, current.i0, current.j0)).ravel()
    worse_map = crit[best.i0, best.j0] > SWITCH_FACTOR * crit[current.i0, current.j0]
    worse_k = entries.max() > SWITCH_FACTOR * entries[current.k]
    return best if (worse_map or worse_k) and best != current else None


def refine(x1, x2, F0, criterion, *, norm: Normalization, sqrt_w=None, max_iter=100) -> Refined:
    """Minimize ``criterion`` from the initial pixel estimate F0 (rank 2 or nearly).

    ``sqrt_w`` (M,) multiplies the residuals (robust or inlier weights).
    """
    x1h, x2h = to_homogeneous(x1), to_homogeneous(x2)
    K = norm.jacobian()
    Fn0 = norm.normalize(F0)
    Fn0 = Fn0 / np.linalg.norm(Fn0)
    state = {"map": choose_map(Fn0)}

    def make_fun(m: Map):
        def fun(p):
            Fn, dFn = from_params(p, m, jacobian=True)
            F = norm.denormalize(Fn)
            dF = K @ dFn
            r, J = criterion(F, dF, x1h, x2h)
            if sqrt_w is not None:
                r, J = r * sqrt_w, J * sqrt_w[:, None]
            return r, J

        return fun

    def on_accept(p):
        m = state["map"]
        Fn = from_params(p, m)
        new = _should_switch(Fn, m)
        if new is None:
            return None
        state["map"] = new
        return to_params(Fn, new), make_fun(new)

    m0 = state["map"]
    lm = levenberg_marquardt(make_fun(m0), to_params(Fn0, m0), max_iter=max_iter, on_accept=on_accept)
    m = state["map"]
    Fn, dFn = from_params(lm.p, m, jacobian=True)
    return Refined(norm.denormalize(Fn), lm, m, K @ dFn)
