"""A small Levenberg-Marquardt least-squares solver (Marquardt's diagonal scaling).

It exists beside scipy.optimize.least_squares because the nonlinear estimators of F switch
between the 36 maps of their parameterization during the minimization (review 3.4.2),
which needs a hook between accepted steps, and because F refinement is on the hot path of
LMedS and RANSAC (a few 7x7 solves, no per-call set-up).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

#: A stall counts as convergence only where the gradient is this small: the largest cosine
#: between the residual vector and a column of J (MINPACK's gtol test, scale-free).
GTOL = 1e-6


@dataclass
class LMResult:
    """The end of :func:`levenberg_marquardt`.

    ``converged``: a step or a gain below ``xtol``/``ftol``, or a stall at a point whose
    gradient passes the :data:`GTOL` test (first-order optimal). ``stalled``: the damping
    reached 1e16 without a step that lowered the cost; with ``converged`` False that is a
    stop away from a minimum (an ill-conditioned or wrong Jacobian), which callers report.
    """

    p: np.ndarray
    cost: float  # sum of squared residuals at p
    iterations: int
    converged: bool
    JtJ: np.ndarray  # Gauss-Newton Hessian / 2 at p (in the final parameterization)
    n_residuals: int
    switches: int = 0  # parameterization changes made by the hook
    stalled: bool = False


def normal_matrix(J: np.ndarray) -> np.ndarray:
    """J^T J (k, k) of J (M, k) by one symmetric rank-M update, without copying J in either
    memory order."""
    U = blas.dsyrk(1.0, J, trans=1) if J.flags.f_contiguous else blas.dsyrk(1.0, J.T)
    A = U + U.T  # dsyrk fills the upper triangle only (the lower one is zero)
    A.flat[:: A.shape[0] + 1] = U.diagonal()
    return A


def _damped_step(A, diag, lam, g):
    """The solution of (A + lam diag(diag)) step = -g (LU, as numpy.linalg.solve); None when
    the matrix is singular."""
    M = A.copy()
    M.flat[:: A.shape[0] + 1] += lam * diag
    _, _, step, info = lapack.dgesv(M, -g)
    return step if info == 0 else None


def gradient_cosine(g: np.ndarray, A: np.ndarray, cost: float) -> float:
    """The largest |J_i . r| / (||J_i|| ||r||) over the columns i of J, from g = J^T r and
    A = J^T J (its diagonal holds ||J_i||^2); 0 at a zero residual."""
    norms = np.sqrt(np.maximum(A.diagonal(), 0.0)) * math.sqrt(max(cost, 0.0))
    if norms.min() > 0:  # the usual case: every column, no masking
        return float((np.abs(g) / norms).max())
    ok = norms > 0
    return float(np.max(np.abs(g[ok]) / norms[ok])) if np.any(ok) else 0.0


def predicted_gain(A: np.ndarray, g: np.ndarray) -> float:
    """g^T A^-1 g: how much the Gauss-Newton step lowers the linearized cost ||r + J d||^2
    from ||r||^2 (the most any step can lower that model; A = J^T J, g = J^T r); inf where
    A is singular."""
    _, _, x, info = lapack.dgesv(A.copy(), g)
    return float(g @ x) if info == 0 else math.inf


def _converged(g, A, cost, ftol, gtol=GTOL) -> bool:
    """Whether the next step cannot lower the cost measurably: its predicted gain at most
    ``ftol`` of the cost, at a point that passes the ``gtol`` gradient test."""
    return predicted_gain(A, g) <= ftol * max(cost, 1e-300) and gradient_cosine(g, A, cost) <= gtol


def _with_normal_equations(fun):
    """fun(p) -> (r, J) as fun(p) -> (r, J^T r, J^T J)."""

    def evaluate(p):
        r, J = fun(p)
        return r, J.T @ r, normal_matrix(J)

    return evaluate


def levenberg_marquardt(
    fun: Callable[[np.ndarray], tuple],
    p0: np.ndarray,
    *,
    max_iter: int = 100,
    ftol: float = 1e-12,
    xtol: float = 1e-12,
    on_accept: Callable | None = None,
    normal: bool = False,
    predicted: bool = False,
    gtol: float = GTOL,
) -> LMResult:
    """Minimize ||r(p)||^2 by Levenberg-Marquardt.

    Parameters
    ----------
    fun : callable
        ``fun(p) -> (r, J)`` with residuals r (M,) and their Jacobian J (M, k); with
        ``normal=True``, ``fun(p) -> (r, J^T r, J^T J)`` (the normal equations, for
        residuals whose J need not be formed).
    p0 : (k,) array_like
        The starting parameters.
    max_iter : int
        Most iterations (each ends with an accepted step, the damping raised as needed).
    ftol : float
        Stop when the relative gain of a step is below this.
    xtol : float
        Stop when the relative length of a step is below this.
    on_accept : callable, optional
        ``on_accept(p) -> (p_new, fun_new) | None`` may change the parameterization after
        an accepted step (it returns the same point in new coordinates and the new residual
        function, of the same kind); the damping is then reset.
    normal : bool
        Whether ``fun`` returns the normal equations.
    predicted : bool
        Also stop (before the step) where the Gauss-Newton step's predicted gain
        (:func:`predicted_gain`) is below ``ftol`` of the cost and the gradient passes the
        :data:`GTOL` test: near a minimum the step that the ``ftol`` test would take last,
        and then stop, changes the cost by less than ``ftol`` of it (one evaluation fewer;
        at a start that is already a minimum, none).
    gtol : float
        The gradient test of every stop (:func:`gradient_cosine` at most this; default
        :data:`GTOL`; ``inf`` for a fit that only needs to get within ``ftol``).

    Returns
    -------
    LMResult
        The parameters p (k,), the cost, J^T J (k, k) at p, and how it stopped.

    Examples
    --------
    Fit y = a exp(-b t) to four exact samples of a = 2, b = 0.5:

    >>> import numpy as np
    >>> from explorer.geometry.levenberg_marquardt import levenberg_marquardt
    >>> t = np.array([0.0, 1.0, 2.0, 3.0])
    >>> y = 2.0 * np.exp(-0.5 * t)
    >>> def fun(p):
    ...     e = np.exp(-p[1] * t)
    ...     return p[0] * e - y, np.c_[e, -p[0] * t * e]
    >>> res = levenberg_marquardt(fun, [1.0, 0.1])
    >>> res.p.round(6).tolist(), res.converged
    ([2.0, 0.5], True)
    """
    evaluate = fun if normal else _with_normal_equations(fun)
    p = np.asarray(p0, dtype=np.float64).copy()
    r, g, A = evaluate(p)
    cost = float(r @ r)
    lam = 1e-3
    switches = 0
    converged = stalled = False
    it = 0
    if predicted and _converged(g, A, cost, ftol, gtol):
        return LMResult(p, cost, 0, True, A, r.size, 0, False)
    for it in range(1, max_iter + 1):
        d = A.diagonal()
        diag = np.maximum(d, 1e-12 * max(1.0, d.max()))
        improved = False
        while lam < 1e16:
            step = _damped_step(A, diag, lam, g)
            if step is None:
                lam *= 10.0
                continue
            p_new = p + step
            r_new, g_new, A_new = evaluate(p_new)
            cost_new = float(r_new @ r_new)
            if math.isfinite(cost_new) and cost_new <= cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            stalled = True
            converged = gradient_cosine(g, A, cost) <= gtol
            break
        small_step = math.sqrt(step @ step) <= xtol * (math.sqrt(p @ p) + xtol)  # numpy.linalg.norm's sums
        small_gain = cost - cost_new <= ftol * max(cost, 1e-300)
        p, r, g, A, cost = p_new, r_new, g_new, A_new, cost_new
        lam = max(lam / 10.0, 1e-12)
        if on_accept is not None:
            switched = on_accept(p)
            if switched is not None:
                p, fun = switched
                evaluate = fun if normal else _with_normal_equations(fun)
                r, g, A = evaluate(p)
                cost = float(r @ r)
                lam = 1e-3
                switches += 1
        if (small_step or small_gain) and gradient_cosine(g, A, cost) <= gtol:
            converged = True  # a damped step can be small far from a minimum: the gradient decides
            break
        if predicted and _converged(g, A, cost, ftol, gtol):
            converged = True
            break
    return LMResult(p, cost, it, converged, A, r.size, switches, stalled)
