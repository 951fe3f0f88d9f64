"""The extended Kalman filter for implicit measurement equations f(x, a) = 0.

Faugeras & Lustman (1988), appendix A.1-A.5. A parameter a (n,) is estimated from
measurements x_i (m,) that are only known through a noisy estimate x̂_i = x_i + v_i with
covariance Λ_i (eq. 19), and that satisfy p equations f_i(x_i, a) = 0 (eq. 18). Each
equation is linearized around (x̂_i, â_{i-1}) (eq. 21) into the linear measurement
y_i = M_i a + u_i (eq. 22) with

    y_i = -f_i(x̂_i, â_{i-1}) + (∂f_i/∂a) â_{i-1},   M_i = ∂f_i/∂a,   W_i = (∂f_i/∂x) Λ_i (∂f_i/∂x)^T,

and the recursive Kalman filter (eqs. 23-25) updates (â, S). Its final estimate minimizes
criterion (27); :func:`batch_weighted_least_squares` minimizes (27) directly, relinearizing
until convergence, to check the equivalence. Measurements are gated with the generalized
Mahalanobis distance (eq. 28) and its chi-square threshold (eq. 29).

Two starts are supported: a prior (â_0, S_0) (:class:`ImplicitEKF`), and no prior at all,
S_0^-1 = 0 (:meth:`ImplicitEKF.from_information`). Either way the filter runs in the
information form (eq. 26), kept as a square root of S^-1 (:mod:`explorer.kalman.square_root`),
which stays accurate with a vague prior (S_0 = 1e8 I) where the covariance form (25) loses
its digits; until the information has full rank the state is the minimizer of (27) nearest
to â_0. Only a singular covariance (a prior with exactly known directions, or an exact
measurement) has no information form: the filter then runs in the covariance form, eq. (25)
in Joseph's form. Only numpy and scipy are used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from explorer._validate import probability, real_array
from explorer.kalman.batch_filter import chi2_quantile
from explorer.kalman.square_root import information_root, noise_root, root_covariance, root_update

RANK_TOL = 1e-12


class UndefinedAtEstimate(ValueError):
    """A measurement equation is undefined at the state it is linearized at.

    Raised by :meth:`Measurement.linearize` when f or its Jacobians are NaN or inf there, or
    when an equation cannot be evaluated at that state (the endpoint equation needs A^-1).
    The data and the running estimate caused it, not the caller: an estimator that runs the
    filter (:func:`explorer.kalman.homography.kalman_homography`) turns it into a falsy
    :class:`explorer.failure.EstimationFailure`. A ``ValueError``, for callers of the filter.
    """


# ----------------------------------------------------------------------------- checks


def as_vector(v, name: str, size: int | None = None) -> np.ndarray:
    """A finite float64 vector, or ``ValueError`` naming it.

    Parameters
    ----------
    v : array_like
        The value.
    name : str
        Its name, for the error.
    size : int, optional
        The required length.

    Returns
    -------
    (size,) ndarray
        float64, finite.
    """
    arr = real_array(v, name, "a vector")
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"({size},)" if size is not None else "(m,)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def as_covariance(C, name: str, size: int) -> np.ndarray:
    """A symmetric positive semi-definite matrix, or ``ValueError`` naming it.

    Covariances may be singular (Λ >= 0 and S >= 0 in the paper); a negative eigenvalue
    beyond rounding (1e-9 of the largest entry), asymmetry, NaN or a wrong shape is the
    caller's mistake.

    Parameters
    ----------
    C : array_like
        The value.
    name : str
        Its name, for the error.
    size : int
        The required side.

    Returns
    -------
    (size, size) ndarray
        C symmetrized, (C + C^T) / 2.
    """
    arr = real_array(C, name, f"a ({size}, {size}) matrix")
    if arr.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    scale = np.abs(arr).max() if arr.size else 0.0
    if np.abs(arr - arr.T).max(initial=0.0) > 1e-9 * scale:
        raise ValueError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    if size and np.linalg.eigvalsh(arr)[0] < -1e-9 * scale:
        raise ValueError(f"{name} must be positive semi-definite (it has a negative eigenvalue)")
    return arr


def _psd_pinv(Q: np.ndarray, tol: float = RANK_TOL) -> tuple[np.ndarray, int]:
    """Pseudo-inverse (p, p) and numerical rank of a symmetric PSD matrix (eigenvalues
    below ``tol`` times the largest count as zero)."""
    if Q.size == 0:
        return Q.copy(), 0
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    keep = w > tol * max(w[-1], 0.0)
    if w[-1] <= 0.0:
        keep[:] = False
    Vk = V[:, keep]
    return (Vk / w[keep]) @ Vk.T, int(keep.sum())


def chi2_threshold(confidence: float, dof: int) -> float:
    """The chi-square quantile of the gate (eq. 29).

    :func:`explorer.kalman.batch_filter.chi2_quantile`, without scipy.stats.

    Parameters
    ----------
    confidence : float
        In (0, 1).
    dof : int
        The degrees of freedom.

    Returns
    -------
    float
        chi2.ppf(confidence, dof); +inf for dof = 0 (a measurement that carries no testable
        information is always accepted).
    """
    return chi2_quantile(float(confidence), int(dof))


# ----------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class Measurement:
    """One implicit measurement equation f(x, a) = 0 (eq. 18) and its noisy measurement.

    Attributes
    ----------
    f : callable (x (m,), a (n,)) -> (p,)
        The measurement equation.
    jac_x : callable (x, a) -> (p, m)
        ∂f/∂x.
    jac_a : callable (x, a) -> (p, n)
        ∂f/∂a.
    x : (m,) array
        The measured x̂ (eq. 19).
    cov : (m, m) array
        Its covariance Λ (symmetric, positive semi-definite).
    kind : str
        A label for records ("point", "line", ...).
    """

    f: Callable
    jac_x: Callable
    jac_a: Callable
    x: np.ndarray
    cov: np.ndarray
    kind: str = "measurement"

    def __post_init__(self):
        for name in ("f", "jac_x", "jac_a"):
            if not callable(getattr(self, name)):
                raise ValueError(f"{name} must be callable")
        x = as_vector(self.x, "x")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "cov", as_covariance(self.cov, "cov", x.size))

    def linearize(self, a: np.ndarray):
        """The measurement equation and its Jacobians at (x̂, a), checked.

        Parameters
        ----------
        a : (n,) ndarray
            The state to linearize at (eq. 21).

        Returns
        -------
        f : (p,) ndarray
            f(x̂, a).
        fx : (p, m) ndarray
            ∂f/∂x.
        fa : (p, n) ndarray
            ∂f/∂a.

        Raises
        ------
        ValueError
            For shapes that do not match x and a; :class:`UndefinedAtEstimate` (a ValueError)
            where f or its Jacobians are NaN or inf at a.
        """
        try:
            f = np.atleast_1d(np.asarray(self.f(self.x, a), dtype=np.float64))
            fx = np.asarray(self.jac_x(self.x, a), dtype=np.float64)
            fa = np.asarray(self.jac_a(self.x, a), dtype=np.float64)
        except UndefinedAtEstimate:
            raise
        except (ValueError, IndexError, TypeError) as exc:
            raise ValueError(f"meas: its equation failed for a state of shape {a.shape}: {exc}") from None
        p = f.shape[0]
        if f.ndim != 1 or fx.shape != (p, self.x.size) or fa.shape != (p, a.size):
            raise ValueError(
                f"meas: f, jac_x, jac_a must return ({p},), ({p}, {self.x.size}), ({p}, {a.size}); "
                f"got {f.shape}, {fx.shape}, {fa.shape}"
            )
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(fx)) and np.all(np.isfinite(fa))):
            raise UndefinedAtEstimate("meas: f or its Jacobians are NaN or inf at this estimate")
        return f, fx, fa


@dataclass(frozen=True, eq=False)
class Innovation:
    """The prediction test of one measurement (appendix A.5).

    Attributes
    ----------
    residual : (p,)  f(x̂, â) (its first-order prediction when linearized elsewhere).
    Q : (p, p)  its covariance ∂f/∂x Λ ∂f/∂x^T + ∂f/∂a S ∂f/∂a^T.
    W : (p, p)  the measurement part ∂f/∂x Λ ∂f/∂x^T alone.
    distance : float  generalized Mahalanobis distance f^T Q^+ f (eq. 28).
    dof : int  q = rank(Q), the degrees of freedom of its chi-square law.
    threshold : float  chi2.ppf(confidence, q) (eq. 29; +inf when q = 0).
    accept : bool  distance < threshold.
    confidence : float
    """

    residual: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    distance: float
    dof: int
    threshold: float
    accept: bool
    confidence: float


@dataclass(frozen=True, eq=False)
class UpdateRecord:
    """What one step of the filter did, enough to replay or undo it.

    Attributes
    ----------
    innovation : Innovation  the test before the update.
    accepted : bool  whether the measurement was used.
    a_before, a_after : (n,)  the state before and after.
    S_before, S_after : (n, n) or None  the covariances (None while the information-form
        start has not yet determined every parameter).
    gain : (n, p) or None  the Kalman gain K (eq. 24); None when rejected.
    """

    innovation: Innovation
    accepted: bool
    a_before: np.ndarray
    a_after: np.ndarray
    S_before: np.ndarray | None
    S_after: np.ndarray | None
    gain: np.ndarray | None

    @property
    def distance(self) -> float:
        """The Mahalanobis distance (eq. 28) of the measurement before the update."""
        return self.innovation.distance

    @property
    def dof(self) -> int:
        """The degrees of freedom of that distance (0 while the state was undetermined)."""
        return self.innovation.dof

    @property
    def gain_norm(self) -> float:
        """Frobenius norm of the gain (0 when rejected)."""
        return 0.0 if self.gain is None else float(np.linalg.norm(self.gain))


@dataclass(frozen=True, eq=False)
class BatchResult:
    """A minimizer of criterion (27), by :func:`batch_weighted_least_squares`.

    Attributes
    ----------
    a : (n,) ndarray
        The minimizer.
    S : (n, n) ndarray
        The inverse of its normal matrix (its covariance to first order).
    iterations : int
        Relinearizations (or filter passes) run.
    converged : bool
        Whether the last step was below the tolerance.
    criterion : float
        The value of (27) at ``a``, linearized there.
    determined : bool
        Whether the normal matrix is regular.
    """

    a: np.ndarray
    S: np.ndarray
    iterations: int
    converged: bool
    criterion: float
    determined: bool = True


# ----------------------------------------------------------------------------- filter


class ImplicitEKF:
    """Extended Kalman filter for implicit equations f(x, a) = 0 (appendix A.2-A.5).

    A regular S_0 starts the information form (eq. 26, as the square root R of S^-1,
    :mod:`explorer.kalman.square_root`); a singular one (smallest eigenvalue at most
    ``rank_tol`` times the largest) the covariance form (eq. 25, Joseph's form).

    Parameters
    ----------
    a0 : (n,) array_like
        The prior estimate â_0 (eq. 20).
    S0 : (n, n) array_like
        Its covariance S_0 (symmetric PSD; singular directions stay fixed, a huge S_0
        approximates "no prior" -- :meth:`from_information` gives it exactly).
    rank_tol : float
        Relative eigenvalue tolerance for ranks and pseudo-inverses.
    """

    def __init__(self, a0, S0, *, rank_tol: float = RANK_TOL):
        a = as_vector(a0, "a0")
        self._a = a.copy()
        self._S = as_covariance(S0, "S0", a.size).copy()
        self.rank_tol = float(rank_tol)
        self._R = information_root(self._S, self.rank_tol)  # S^-1 = R^T R; None: covariance form
        self._z = None  # information vector (P0 a0 + sum M^T W^-1 y), only while undetermined
        self._a_ref = None

    @classmethod
    def from_information(cls, a0, information=None, *, rank_tol: float = RANK_TOL) -> ImplicitEKF:
        """A filter started from the information matrix S_0^-1 (default 0: no prior).

        With S_0^-1 = 0 the initial â_0 only serves as the first linearization point and the
        filter yields the classical least squares of the measurements (eq. 27). Until the
        information P = S_0^-1 + sum M^T W^-1 M (eq. 26) has full rank, the state is the minimizer
        of (27) nearest to â_0 and ``S`` is None; from then on S = P^-1, from P's square root
        (the filter stays in the information form).

        Parameters
        ----------
        a0 : (n,) array_like
            The start (and first linearization point).
        information : (n, n) array_like, optional
            S_0^-1, symmetric positive semi-definite; None for 0.
        rank_tol : float
            Relative eigenvalue tolerance for ranks and pseudo-inverses.

        Returns
        -------
        ImplicitEKF
        """
        a = as_vector(a0, "a0")
        P = np.zeros((a.size, a.size)) if information is None else as_covariance(information, "information", a.size)
        w, V = np.linalg.eigh(P)
        obj = cls.__new__(cls)
        obj._a, obj._S = a.copy(), None
        obj._R = np.linalg.qr(V.T * np.sqrt(np.maximum(w, 0.0))[:, None], mode="r")
        obj._z = obj._info() @ a  # the information vector of R itself: â_0 is its minimizer
        obj._a_ref, obj.rank_tol = a.copy(), float(rank_tol)
        obj._maybe_switch()
        return obj

    # -- state
    @property
    def a(self) -> np.ndarray:
        """The current estimate â (n,) (a copy)."""
        return self._a.copy()

    @property
    def S(self) -> np.ndarray | None:
        """Its covariance (n, n), or None while the information form is rank deficient."""
        return None if self._S is None else self._S.copy()

    @property
    def information(self) -> np.ndarray:
        """The information matrix S^-1 (n, n) (a pseudo-inverse if S is singular)."""
        return self._info() if self._R is not None else _psd_pinv(self._S, self.rank_tol)[0]

    @property
    def n(self) -> int:
        """The number of parameters."""
        return self._a.size

    @property
    def determined(self) -> bool:
        """True once every parameter has finite variance (covariance form)."""
        return self._S is not None

    def copy(self) -> ImplicitEKF:
        """An independent copy of the filter."""
        obj = type(self).__new__(type(self))
        obj.__dict__ = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        return obj

    # -- internals
    def _info(self) -> np.ndarray:
        """The information P = R^T R (n, n) of the information form."""
        return self._R.T @ self._R

    def _maybe_switch(self):
        """Once the information P has full rank: S = P^-1 and â = argmin (27)."""
        P = self._info()
        w, _ = np.linalg.eigh(P)
        if w[-1] > 0 and w[0] > self.rank_tol * w[-1]:
            self._S = root_covariance(self._R)
            self._a = self._a_ref + self._S @ (self._z - P @ self._a_ref)
            self._z = self._a_ref = None
        else:
            Pp, _ = _psd_pinv(P, self.rank_tol)
            self._a = self._a_ref + Pp @ (self._z - P @ self._a_ref)

    def _linearize(self, meas: Measurement, linearize_at):
        """Residual r (prediction of f at â), ∂f/∂x, ∂f/∂a, W, and the linear y (eq. 22)."""
        if not isinstance(meas, Measurement):
            raise ValueError(f"meas must be a Measurement, got {type(meas).__name__}")
        if linearize_at is not None:
            a_lin = as_vector(linearize_at, "linearize_at", self.n)
        else:  # while undetermined, the state's free components are arbitrary: stay at â_0
            a_lin = self._a if self._S is not None else self._a_ref
        f, fx, fa = meas.linearize(a_lin)
        W = fx @ meas.cov @ fx.T
        y = -f + fa @ a_lin  # eq. 22
        r = f + fa @ (self._a - a_lin)  # = -(y - M â): minus the innovation of eq. 23
        return r, fa, 0.5 * (W + W.T), y

    def _test(self, r, fa, W, confidence) -> Innovation:
        if self._S is not None:
            Q = 0.5 * (W + fa @ self._S @ fa.T + (W + fa @ self._S @ fa.T).T)
            Qp, q = _psd_pinv(Q, self.rank_tol)
            d = max(float(r @ Qp @ r), 0.0)
        else:  # information form: project out what undetermined parameters can absorb
            P = self._info()
            w, V = np.linalg.eigh(P)
            null = V[:, w <= self.rank_tol * w[-1]] if w[-1] > 0 else V
            Uc = np.eye(r.size)  # basis of the components of f that the data so far can test
            if null.shape[1]:
                U, s, _ = np.linalg.svd(fa @ null)
                k = int(np.sum(s > self.rank_tol * max(s[0], np.abs(fa).max(initial=0.0))))
                Uc = U[:, k:]
            Pp, _ = _psd_pinv(P, self.rank_tol)
            Qr = Uc.T @ (W + fa @ Pp @ fa.T) @ Uc
            Qrp, q = _psd_pinv(0.5 * (Qr + Qr.T), self.rank_tol)
            rr = Uc.T @ r
            d = max(float(rr @ Qrp @ rr), 0.0)
            Q = Uc @ Qr @ Uc.T
        thr = chi2_threshold(confidence, q)
        return Innovation(r, Q, W, d, q, thr, bool(d < thr), confidence)

    # -- public steps
    def innovation(self, meas: Measurement, *, confidence: float = 0.95, linearize_at=None) -> Innovation:
        """Test a measurement against the current estimate (appendix A.5, eqs. 28-29).

        In the information form, the components of f that still-undetermined parameters can
        absorb are projected out (they have infinite variance), which lowers q accordingly.

        Parameters
        ----------
        meas : Measurement
            The measurement f(x, a) = 0 with its x̂ and Λ.
        confidence : float
            The gate's confidence, in (0, 1).
        linearize_at : (n,) array_like, optional
            Linearize f there instead of at the estimate.

        Returns
        -------
        Innovation
            The residual f(x̂, â) (p,), its covariance Q = ∂f/∂x Λ ∂f/∂x^T + ∂f/∂a S ∂f/∂a^T
            (p, p), the generalized Mahalanobis distance d = f^T Q^+ f (eq. 28), the degrees of
            freedom q = rank(Q) (pseudo-inverse when q < p, footnote b), and the gate
            ``accept = d < chi2.ppf(confidence, q)`` (eq. 29). The state is not changed.
        """
        confidence = probability(confidence, "confidence")
        r, fa, W, _ = self._linearize(meas, linearize_at)
        return self._test(r, fa, W, confidence)

    def update(self, meas: Measurement, *, linearize_at=None, confidence: float = 0.95) -> UpdateRecord:
        """Use a measurement unconditionally: linearization (21)-(22), gain (24), update (23).

        The information form updates the square root of S^-1 (eq. 26) and the estimate by
        â_i = â_{i-1} + S_i M^T W^-1 (y - M â_{i-1}), eq. (23) with the gain of (24) in its
        equivalent form K = S_i M^T W^-1 (:mod:`explorer.kalman.square_root`): accurate whatever
        the prior's scale. While the information is rank deficient, the estimate is the minimizer
        of (27) nearest to â_0, from the information vector, and f is linearized at â_0 (the
        state's undetermined components are arbitrary). In the covariance form (a singular S),
        (25), S_i = (I - K M) S_{i-1}, is computed in the equivalent Joseph form
        (I - K M) S (I - K M)^T + K W K^T, which stays symmetric positive semi-definite under
        rounding; a measurement with an exact component (W singular where M is not) moves a
        determined filter to that form.

        Parameters
        ----------
        meas : Measurement
            The measurement.
        linearize_at : (n,) array_like, optional
            Linearize f there instead of at â_{i-1} (an iterated filter; its fixed point is the
            batch minimizer of (27)).
        confidence : float
            Only fills the record's gate fields.

        Returns
        -------
        UpdateRecord
            The test before, the states and covariances before and after, the gain.
        """
        confidence = probability(confidence, "confidence")
        r, fa, W, y = self._linearize(meas, linearize_at)
        return self._apply(self._test(r, fa, W, confidence), fa, W, y)

    def gate_and_update(self, meas: Measurement, confidence: float = 0.95, *, linearize_at=None) -> UpdateRecord:
        """Update only when a measurement passes the chi-square gate (eq. 29).

        Parameters
        ----------
        meas : Measurement
            The measurement.
        confidence : float
            The gate's confidence, in (0, 1).
        linearize_at : (n,) array_like, optional
            As for :meth:`update`.

        Returns
        -------
        UpdateRecord
            ``accepted`` True or False; a rejected measurement leaves the state as it was.
        """
        confidence = probability(confidence, "confidence")
        r, fa, W, y = self._linearize(meas, linearize_at)
        inn = self._test(r, fa, W, confidence)
        if not inn.accept:
            S = self.S
            return UpdateRecord(inn, False, self.a, self.a, S, S, None)
        return self._apply(inn, fa, W, y)

    def _apply(self, inn: Innovation, M, W, y) -> UpdateRecord:
        a_before, S_before = self.a, self.S
        L = None if self._R is None else noise_root(W, M, self.rank_tol)
        if L is None and self._S is not None:
            self._R = None  # a singular S from here on (an exact measurement): covariance form
            K = self._covariance_update(M, W, y)
        elif self._S is not None:
            K = self._root_update(M, L, y)
        else:
            K = self._undetermined_update(M, W, y)
        return UpdateRecord(inn, True, a_before, self.a, S_before, self.S, K)

    def _covariance_update(self, M, W, y):
        """Eqs. (23)-(25), the covariance in Joseph's form; the gain K (n, p)."""
        S = self._S
        Qp, _ = _psd_pinv(W + M @ S @ M.T, self.rank_tol)
        K = S @ M.T @ Qp  # eq. 24
        self._a = self._a + K @ (y - M @ self._a)  # eq. 23
        IKM = np.eye(self.n) - K @ M
        S = IKM @ S @ IKM.T + K @ W @ K.T  # eq. 25, Joseph form
        self._S = 0.5 * (S + S.T)
        return K

    def _root_update(self, M, L, y):
        """Eq. (26) on the square root R of S^-1, and eq. (23) with K = S_i M^T W^-1 (n, p),
        from L = W^-1/2 (q, p)."""
        self._R, d = root_update(self._R, L @ M, L @ (y - M @ self._a))
        self._S, step = root_covariance(self._R, d)
        self._a = self._a + step
        return self._S @ M.T @ (L.T @ L)

    def _undetermined_update(self, M, W, y):
        """Eq. (26) while the information is rank deficient: its square root and the
        information vector; the gain K = S_i M^T W^-1 (n, p) with the pseudo-inverse S_i."""
        Wp, _ = _psd_pinv(W, self.rank_tol)
        L = noise_root(W, None, self.rank_tol)
        self._R = root_update(self._R, L @ M, np.zeros(len(L)))[0]
        self._z = self._z + M.T @ Wp @ y
        K = _psd_pinv(self._info(), self.rank_tol)[0] @ M.T @ Wp
        self._maybe_switch()
        return K

    def run(self, measurements: Sequence[Measurement], *, confidence=None, linearize_at=None) -> list[UpdateRecord]:
        """Process measurements in order.

        Parameters
        ----------
        measurements : sequence of Measurement
            The measurements.
        confidence : float, optional
            Gate each at this confidence (:meth:`gate_and_update`); None uses them all.
        linearize_at : (n,) array_like, optional
            As for :meth:`update`.

        Returns
        -------
        list of UpdateRecord
            One per measurement.
        """
        if confidence is None:
            return [self.update(m, linearize_at=linearize_at) for m in measurements]
        return [self.gate_and_update(m, confidence, linearize_at=linearize_at) for m in measurements]


# ----------------------------------------------------------------------------- batch


def _prior_information(a0, S0):
    a0 = as_vector(a0, "a0")
    if S0 is None:
        return a0, np.zeros((a0.size, a0.size))
    S0 = as_covariance(S0, "S0", a0.size)
    w = np.linalg.eigvalsh(S0)
    if w[0] <= 1e-14 * max(w[-1], 0.0) or w[-1] <= 0:
        raise ValueError("S0 must be positive definite for the batch criterion (27) (or None: S0^-1 = 0)")
    return a0, np.linalg.inv(S0)


def batch_weighted_least_squares(
    a0, S0, measurements: Sequence[Measurement], *, iterations: int = 50, tol: float = 1e-12
) -> BatchResult:
    """Minimize criterion (27) directly, relinearizing the equations until convergence.

    C(a) = (a - â_0)^T S_0^-1 (a - â_0) + sum_i (y_i - M_i a)^T W_i^-1 (y_i - M_i a)   (27)

    with y_i, M_i, W_i of eqs. (21)-(22) evaluated at the current estimate (Gauss-Newton on
    the linearized equations; W_i^+ when W_i is singular). For equations linear in a, one
    iteration is the exact minimizer.

    Parameters
    ----------
    a0 : (n,) array_like
        Prior estimate (also the first linearization point).
    S0 : (n, n) array_like or None
        Its covariance, positive definite; None for S_0^-1 = 0 (no prior).
    measurements : sequence of Measurement
        The equations (:class:`Measurement`).
    iterations : int
        Maximum number of relinearizations.
    tol : float
        The relative step at which to stop.

    Returns
    -------
    BatchResult
        a, S = normal matrix^-1, iterations, converged, criterion, determined.
    """
    a0, P0 = _prior_information(a0, S0)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations must be a positive integer, got {iterations!r}")
    a, converged, it = a0.copy(), False, 0
    for it in range(1, iterations + 1):
        N, b, _ = _normal_equations(a, measurements, P0, a0)
        Np, rank = _psd_pinv(N, RANK_TOL)
        a_new = Np @ b
        step = np.linalg.norm(a_new - a)
        a = a_new
        if step <= tol * (1.0 + np.linalg.norm(a)):
            converged = True
            break
    N, _, crit = _normal_equations(a, measurements, P0, a0)
    Np, rank = _psd_pinv(N, RANK_TOL)
    return BatchResult(a, Np, it, converged, crit, rank == a.size)


def _normal_equations(a, measurements, P0, a0):
    """Normal matrix, right-hand side and value of (27), linearized at ``a``."""
    N, b = P0.copy(), P0 @ a0
    crit = float((a - a0) @ P0 @ (a - a0))
    for m in measurements:
        if not isinstance(m, Measurement):
            raise ValueError(f"measurements must hold Measurement objects, got {type(m).__name__}")
        f, fx, fa = m.linearize(a)
        Wp, _ = _psd_pinv(fx @ m.cov @ fx.T, RANK_TOL)
        y = -f + fa @ a
        N += fa.T @ Wp @ fa
        b += fa.T @ Wp @ y
        crit += float(f @ Wp @ f)
    return 0.5 * (N + N.T), b, crit


def relinearized_filter(
    a0, S0, measurements: Sequence[Measurement], *, passes: int = 20, tol: float = 1e-12
) -> BatchResult:
    """Run the recursive filter repeatedly, each pass linearizing at the previous pass's end.

    The first pass is the ordinary EKF. A pass with fixed linearization points is a linear
    Kalman filter, hence exactly the minimizer of (27) for those linearizations: the passes
    are Gauss-Newton steps and their fixed point is :func:`batch_weighted_least_squares`'
    solution.

    Parameters
    ----------
    a0 : (n,) array_like
        The prior estimate.
    S0 : (n, n) array_like or None
        Its covariance; None starts from S_0^-1 = 0 (information form).
    measurements : sequence of Measurement
        The equations.
    passes : int
        The most passes.
    tol : float
        The relative change of the estimate at which to stop.

    Returns
    -------
    BatchResult
        The last pass's estimate, its covariance (its information while undetermined),
        passes run, convergence, the criterion (27) there.
    """
    a_prev, it, converged = None, 0, False
    for it in range(1, passes + 1):
        ekf = ImplicitEKF.from_information(a0) if S0 is None else ImplicitEKF(a0, S0)
        ekf.run(measurements, linearize_at=a_prev)
        if a_prev is not None and np.linalg.norm(ekf.a - a_prev) <= tol * (1.0 + np.linalg.norm(a_prev)):
            converged = True
            break
        a_prev = ekf.a
    S = ekf.S if ekf.determined else ekf.information
    P0 = np.zeros((ekf.n, ekf.n)) if S0 is None else _psd_pinv(as_covariance(S0, "S0", ekf.n))[0]
    crit = _normal_equations(ekf.a, measurements, P0, as_vector(a0, "a0"))[2]
    return BatchResult(ekf.a, S, it, converged, crit, ekf.determined)
