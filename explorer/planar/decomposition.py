"""Motion and plane from a planar collineation: Faugeras & Lustman (1988), sections 2, 4, 5.

A plane n^T X1 = d (eq. 5, camera 1's frame) seen by two cameras with X2 = R X1 + t (eq. 4)
induces the collineation m2 ~ A m1 in normalized camera coordinates with A = d R + t n^T
(eq. 3). :func:`decompose_homography` lists every (R, t/d, n) that explains A with the
paper's SVD construction (Proposition 3, eqs. 7-16, mapped back by eq. 8); :func:`prune`
applies the visibility constraints (Propositions 4 and 5) and says why each candidate is
kept or rejected. The degenerate cases of section 5 (Proposition 6) are recognized and
reported, never returned as noise.

Orientation of the normal. Section 2 orients n "so that it points towards the first
camera"; for a plane in front of camera 1 that makes its offset negative (the origin lies
on the side n points to: n^T 0 = 0 > d). Every candidate is returned in that orientation
with d = -1: its plane is n^T X1 = -1 in units of the plane's distance to camera 1, and
t = t_over_d * d = -t_over_d is the translation in the same units (camera 2's frame). The
signed factor of eq. 8 (the paper's d = s d', in the units of the A given) is kept as
``Candidate.scale``: A / scale = R + t_over_d n^T exactly, for every candidate.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from explorer._validate import as_matches, as_matrix3, as_points, positive
from explorer.failure import EstimationFailure
from explorer.geometry.homogeneous import normalize_matrix, to_homogeneous
from explorer.reconstruction.cameras import as_intrinsics

_SIGNS = ((1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True, eq=False)
class Candidate:
    """One solution (R, t/d, n) of eq. (3) for a given A.

    Attributes
    ----------
    R : (3, 3) rotation, camera 2 from camera 1 (X2 = R X1 + t).
    t_over_d : (3,) t/d in camera 2's frame, so that A / scale = R + t_over_d n^T.
    n : (3,) unit normal in camera 1's frame pointing towards camera 1 (section 2), or
        None for the pure rotation of a triple singular value (the normal is undefined).
    d : the plane's offset in its own units, -1.0 (plane n^T X1 = d), or None with n.
    scale : the signed factor d = s d' of eq. (8) in the units of the A decomposed.
    d_prime_sign : +1 or -1, the sign of d' in eq. (7).
    eps1, eps3 : the signs of eq. (12) (None where the case has no such choice).
    index : position in :attr:`Decomposition.candidates`.
    """

    R: np.ndarray
    t_over_d: np.ndarray
    n: np.ndarray | None
    d: float | None
    scale: float
    d_prime_sign: int
    eps1: int | None
    eps3: int | None
    index: int

    @property
    def t(self) -> np.ndarray:
        """(3,) translation in camera 2's frame, in units of the plane's distance to camera 1
        (t = t_over_d * d); zeros for a pure rotation."""
        return self.t_over_d * (self.d if self.d is not None else 1.0)

    def normalized_matrix(self) -> np.ndarray:
        """R + t_over_d n^T (3, 3), i.e. A / scale (eq. 3 divided by d)."""
        if self.n is None:
            return self.R.copy()
        return self.R + np.outer(self.t_over_d, self.n)

    def label(self) -> str:
        """A short description for display, e.g. "#3 d'>0 eps=(+1,-1)"."""
        e = ",".join("." if v is None else f"{v:+d}" for v in (self.eps1, self.eps3))
        return f"#{self.index} d'{'>' if self.d_prime_sign > 0 else '<'}0 eps=({e})"


@dataclass(frozen=True, eq=False)
class TransparentPlaneFamily:
    """The d' < 0 answer of a triple singular value (section 4, case 3; Proposition 6):
    for ANY unit normal n, R = R0 (2 n n^T - I) and t/d = -2 R n explain A (a transparent
    plane seen from both sides at the same distance, Fig. 4). R0 is the pure-rotation
    answer s U V^T. The normal is undefined, so the family is reported, not sampled."""

    R0: np.ndarray
    scale: float
    reason: str

    def member(self, n) -> Candidate:
        """The member of the family for the unit normal ``n`` (3,) (camera 1's frame)."""
        n = np.asarray(n, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise ValueError("n must be a finite nonzero 3-vector")
        n = n / np.linalg.norm(n)
        R = self.R0 @ (2.0 * np.outer(n, n) - np.eye(3))
        return Candidate(R, -2.0 * R @ n, n, -1.0, self.scale, -1, None, None, -1)


@dataclass(frozen=True, eq=False)
class Decomposition:
    """The solutions of eq. (3) for one A (normalized camera coordinates).

    Attributes
    ----------
    A : (3, 3) the matrix decomposed (as given: any scale, either sign).
    singular_values : (3,) d1 >= d2 >= d3 of A.
    U, V : (3, 3) orthogonal, A = U diag(d1, d2, d3) V^T; s = det U det V (eq. 8).
    case : "distinct" (8 candidates), "double" (4, Proposition 6: t parallel to R n) or
        "triple" (1 pure rotation, plus :attr:`family` for d' < 0).
    scale : d2, the |d| used: every candidate has |Candidate.scale| = d2.
    candidates : list of :class:`Candidate`.
    family : :class:`TransparentPlaneFamily` for a triple singular value, else None.
    reason : a sentence saying which case occurred.
    """

    A: np.ndarray
    singular_values: np.ndarray
    U: np.ndarray
    V: np.ndarray
    s: float
    case: str
    scale: float
    candidates: list = field(default_factory=list)
    family: TransparentPlaneFamily | None = None
    reason: str = ""

    def __len__(self) -> int:
        return len(self.candidates)


def compose_homography(R, t, n, d) -> np.ndarray:
    """A = d R + t n^T (eq. 3), (3, 3), exact (not rescaled), for X2 = R X1 + t and the plane
    n^T X1 = d in camera 1's frame; m2 ~ A m1 in normalized camera coordinates."""
    R = as_matrix3(R, "R")
    t = _vector3(t, "t")
    n = _vector3(n, "n")
    if isinstance(d, bool) or not isinstance(d, numbers.Real) or not np.isfinite(d):
        raise ValueError(f"d must be a finite real number, got {d!r}")
    return float(d) * R + np.outer(t, n)


def compose_pixel_homography(R, t, n, d, K1, K2) -> np.ndarray:
    """H = K2 (d R + t n^T) K1^-1 (3, 3) in pixels, x2 ~ H x1, unit Frobenius norm with the
    sign rule of docs/conventions.md. K1, K2 must be intrinsics (upper triangular and
    invertible: :func:`explorer.reconstruction.cameras.as_intrinsics`), else ``ValueError``."""
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    return normalize_matrix(K2 @ compose_homography(R, t, n, d) @ np.linalg.inv(K1))


def decompose_pixel_homography(H, K1, K2, *, rtol: float = 1e-6):
    """:func:`decompose_homography` of A = K2^-1 H K1, for H (3, 3) in pixels (x2 ~ H x1)
    and the intrinsics K1, K2 (3, 3) of cameras 1 and 2. H is scaled to a largest entry
    of 1 first (it is defined up to scale; entries near 1e300 would overflow the product).
    K1, K2 must be intrinsics (upper triangular and invertible), else ``ValueError``."""
    H = as_matrix3(H, "H")
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    big = np.abs(H).max()
    return decompose_homography(np.linalg.inv(K2) @ (H / big if big > 0 else H) @ K1, rtol=rtol)


def decompose_homography(A, *, rtol: float = 1e-6):
    """All solutions (R, t/d, n) of A ~ d R + t n^T (eq. 3), by the SVD of section 4.

    Parameters
    ----------
    A : (3, 3) array
        Collineation m2 ~ A m1 in normalized camera coordinates, any scale and sign.
    rtol
        Relative tolerance on the singular values: d_i and d_j count as equal when
        |d_i - d_j| <= rtol * d1.

    Returns
    -------
    Decomposition, or a falsy EstimationFailure when A has rank <= 1 (no plane and motion
    produce it). With A = U diag(d1, d2, d3) V^T and s = det U det V, each solution of
    diag(d1, d2, d3) = d' R' + t' n'^T (eq. 7) maps back by eq. (8): R = s U R' V^T,
    t = U t', n = V n', d = s d'. Proposition 3: 8 candidates for distinct singular values
    (d' = +-d2, eps1, eps3 = +-1, eqs. 12-16), 4 for a double one, and for a triple one the
    pure rotation (d' > 0) and the transparent-plane family (d' < 0).

    Examples
    --------
    The plane Z1 = 5 seen by a camera turned 10 degrees and moved: eight candidates, the
    truth among them (A at any scale).

    >>> import numpy as np, explorer
    >>> from explorer.geometry.rotations import rotation
    >>> from explorer.planar.decomposition import compose_homography
    >>> R, t, n = rotation([0, 1, 0], np.deg2rad(10)), np.array([0.5, 0.0, 0.1]), np.array([0.0, 0.0, -1.0])
    >>> A = 3.7 * compose_homography(R, t, n, -5.0)
    >>> dec = explorer.decompose_homography(A)
    >>> dec.case, len(dec.candidates)
    ('distinct', 8)
    >>> any(np.allclose(c.R, R) and np.allclose(c.t_over_d, t / -5.0) for c in dec.candidates)
    True
    """
    A = as_matrix3(A, "A")
    rtol = positive(rtol, "rtol")
    big = float(np.abs(A).max())
    if big == 0:
        return EstimationFailure("decompose_homography", "A = 0: no plane and motion produce it")
    dec = _decompose(A / big, rtol)  # any scale: 1e300 and 1e-300 included
    return _in_units_of(dec, A, big) if dec else dec


def _in_units_of(dec: Decomposition, A, big: float):
    """The decomposition ``dec`` of A / big, its scales (singular values, d) in the units of A."""
    with np.errstate(over="ignore"):
        sv = dec.singular_values * big
    if not np.all(np.isfinite(sv)):
        return EstimationFailure("decompose_homography", f"A is too large ({big:.3g}): its singular values overflow")
    cands = [replace(c, scale=c.scale * big) for c in dec.candidates]
    fam = None if dec.family is None else replace(dec.family, scale=dec.family.scale * big)
    return replace(dec, A=A, singular_values=sv, scale=dec.scale * big, candidates=cands, family=fam)


def _decompose(A, rtol):
    """:func:`decompose_homography` of A (3, 3) of largest entry 1."""
    U, sv, Vt = np.linalg.svd(A)
    V = Vt.T
    if not sv[0] > 0 or sv[1] <= 1e-12 * sv[0]:
        return EstimationFailure("decompose_homography", "A has rank <= 1: no plane and motion produce it")
    s = float(np.sign(np.linalg.det(U) * np.linalg.det(V)))
    d1, d2, d3 = sv
    tol = rtol * d1
    if d1 - d3 <= tol:
        return _triple(A, sv, U, V, s)
    if d1 - d2 <= tol or d2 - d3 <= tol:
        primed = _double_primed(sv, top=d1 - d2 <= tol)
        case = "double"
        reason = (
            f"double singular value ({'d1 = d2' if d1 - d2 <= tol else 'd2 = d3'}): the translation is "
            "parallel to R n (Proposition 6), 4 candidates"
        )
    else:
        primed = _distinct_primed(sv)
        case = "distinct"
        reason = "distinct singular values: 8 candidates (Proposition 3)"
    cands = [_map_back(U, V, s, d2, *p, index=k) for k, p in enumerate(primed)]
    return Decomposition(A, sv, U, V, s, case, float(d2), cands, None, reason)


def _distinct_primed(sv):
    """(d'_sign, R', t', n', eps1, eps3) of eqs. (12)-(16), d' = +-d2, distinct d_i."""
    d1, d2, d3 = sv
    den = d1 * d1 - d3 * d3
    x1 = np.sqrt(max(d1 * d1 - d2 * d2, 0.0) / den)
    x3 = np.sqrt(max(d2 * d2 - d3 * d3, 0.0) / den)
    out = []
    for dp in (1, -1):
        for e1, e3 in _SIGNS:
            a, c = e1 * x1, e3 * x3
            if dp > 0:  # eqs. (13), (14): rotation about e2
                sin, cos = (d1 - d3) * a * c / d2, (d1 * c * c + d3 * a * a) / d2
                Rp = np.array([[cos, 0.0, -sin], [0.0, 1.0, 0.0], [sin, 0.0, cos]])
                tp = (d1 - d3) * np.array([a, 0.0, -c])
            else:  # eqs. (15), (16): half-turn about an axis of the plane (e1, e3)
                sin, cos = (d1 + d3) * a * c / d2, (d3 * a * a - d1 * c * c) / d2
                Rp = np.array([[cos, 0.0, sin], [0.0, -1.0, 0.0], [sin, 0.0, -cos]])
                tp = (d1 + d3) * np.array([a, 0.0, c])
            out.append((dp, Rp, tp, np.array([a, 0.0, c]), e1, e3))
    return out


def _double_primed(sv, *, top: bool):
    """Section 4, case 2. d1 = d2 (``top``): n' = +-e3, R' = I, t' = (d3 - d1) n' for d' > 0;
    R' = diag(-1, -1, 1), t' = (d1 + d3) n' for d' < 0. d2 = d3 (the paper's "symmetrical"
    case, derived the same way): n' = +-e1, R' = I, t' = (d1 - d3) n' for d' > 0;
    R' = diag(1, -1, -1), t' = (d1 + d3) n' for d' < 0."""
    d1, _, d3 = sv
    k = 2 if top else 0
    half = np.diag([-1.0, -1.0, 1.0]) if top else np.diag([1.0, -1.0, -1.0])
    out = []
    for dp in (1, -1):
        for e in (1, -1):
            nprime = np.zeros(3)
            nprime[k] = e
            if dp > 0:
                Rp, tp = np.eye(3), ((d3 - d1) if top else (d1 - d3)) * nprime
            else:
                Rp, tp = half, (d1 + d3) * nprime
            out.append((dp, Rp, tp, nprime, None if top else e, e if top else None))
    return out


def _map_back(U, V, s, d2, dp, Rp, tp, nprime, e1, e3, *, index):
    """Eq. (8): R = s U R' V^T, t = U t', n = V n', d = s d'; oriented so that n points
    towards camera 1 (d < 0, section 2), then |d| = 1."""
    R = s * U @ Rp @ V.T
    n = V @ nprime
    d = s * dp * d2
    t_over_d = (U @ tp) / d
    if d > 0:  # same plane and motion, written (-n, -d): n towards camera 1
        n, t_over_d = -n, -t_over_d
    return Candidate(R, t_over_d, n / np.linalg.norm(n), -1.0, float(d), int(dp), e1, e3, index)


def _triple(A, sv, U, V, s):
    """Section 4, case 3: pure rotation R = s U V^T (d' > 0) and the family R' = -I + 2 n' n'^T,
    t' = -2 d' n' (d' < 0) for any n'."""
    d2 = float(sv[1])
    R0 = s * U @ V.T
    rot = Candidate(R0, np.zeros(3), None, None, s * d2, 1, None, None, 0)
    fam = TransparentPlaneFamily(
        R0,
        -s * d2,
        "d' < 0: a transparent plane seen from both sides at the same distance (t = -2 d R n, Proposition 6); "
        "every unit normal n fits, with R = R0 (2 n n^T - I), so the normal is undefined",
    )
    reason = (
        "triple singular value (Proposition 6): either a pure rotation (t = 0, d' > 0: the candidate; the normal "
        "is undefined) or a transparent plane seen from both sides (t = -2 d R n, d' < 0: a one-parameter family, "
        "the normal is undefined)"
    )
    return Decomposition(A, sv, U, V, s, "triple", d2, [rot], fam, reason)


# --------------------------------------------------------------------------- pruning


@dataclass(frozen=True, eq=False)
class Verdict:
    """``candidate`` kept (``kept`` True, ``reason`` "kept") or rejected (``reason`` names the
    test and the point index)."""

    candidate: Candidate
    kept: bool
    reason: str


@dataclass(frozen=True, eq=False)
class Pruning:
    """The candidates of a :class:`Decomposition` after the visibility tests.

    Attributes: ``decomposition``; ``verdicts`` (one :class:`Verdict` per candidate, in
    order); ``remaining`` (the kept candidates); ``ambiguous`` (more than one left: use
    :mod:`explorer.planar.disambiguation`, section 6); ``reason`` (a summary sentence);
    ``after_proposition4`` (the candidates that pass Proposition 4, the paper's "two
    physical solutions", before Proposition 5).
    """

    decomposition: Decomposition
    verdicts: list
    remaining: list
    ambiguous: bool
    reason: str
    after_proposition4: list = field(default_factory=list)


def prune(decomposition: Decomposition, x1, x2=None) -> Pruning:
    """Keep the candidates that make the observed plane points visible (section 4).

    Parameters
    ----------
    decomposition
        From :func:`decompose_homography`.
    x1 : (N >= 1, 2) array
        Normalized camera coordinates (image 1) of matched points on the plane.
    x2 : (N, 2) array, optional
        Normalized coordinates of their matches in image 2; when given, the
        depth Z2 of each point is measured along its observed ray m2 (Z2 = m2 . X2 / |m2|^2),
        otherwise along A m1 (the same for exact data).

    Notes
    -----
    Tests, in order (the first that fails is the candidate's reason):

    1. Proposition 4 with point 0: Z2/Z1 = (a31 x + a32 y + a33) / d > 0 fixes the sign of d
       (here d is ``Candidate.scale``, the paper's d for the A given);
    2. Proposition 4 with point 0: n^T m1 / d > 0 (Z1 > 0), leaving 2 candidates (1 with a
       double singular value);
    3. Proposition 5 (Longuet-Higgins) with every point: Z1 > 0 and Z2 > 0, leaving 1 when
       the points are not all closer to one camera than to the other.

    Returns
    -------
    :class:`Pruning`: ``verdicts`` (one per candidate, with its reason), ``remaining``,
    ``ambiguous`` (more than one left: section 6 decides, see
    :mod:`explorer.planar.disambiguation`), ``reason``.

    Examples
    --------
    Four points of the plane of :func:`decompose_homography`'s example, all closer to camera
    1 than to camera 2: the paper's two physical solutions remain.

    >>> import numpy as np, explorer
    >>> from explorer.geometry.rotations import rotation
    >>> from explorer.planar.decomposition import compose_homography
    >>> R, t, n = rotation([0, 1, 0], np.deg2rad(10)), np.array([0.5, 0.0, 0.1]), np.array([0.0, 0.0, -1.0])
    >>> dec = explorer.decompose_homography(compose_homography(R, t, n, -5.0))
    >>> X1 = np.array([[0.0, 0.0, 5.0], [1.0, 0.5, 5.0], [-1.0, 1.0, 5.0], [0.5, -1.0, 5.0]])
    >>> pruning = explorer.prune(dec, X1[:, :2] / X1[:, 2:])
    >>> len(pruning.remaining), pruning.ambiguous
    (2, True)
    """
    if not isinstance(decomposition, Decomposition):
        raise ValueError(f"decomposition must be a Decomposition, got {type(decomposition).__name__}")
    if x2 is None:
        x1 = as_points(x1, "x1", min_count=1)
        m2 = None
    else:
        x1, x2 = as_matches(x1, x2, min_count=1)
        m2 = to_homogeneous(x2)
    m1 = to_homogeneous(x1)
    verdicts, after4 = [], []
    for c in decomposition.candidates:
        why = _proposition4(decomposition.A, c, m1[0])
        if why is None:
            after4.append(c)
            why = _proposition5(c, m1, m2)
        verdicts.append(Verdict(c, why is None, why or "kept"))
    remaining = [v.candidate for v in verdicts if v.kept]
    summary = _summary(decomposition, remaining)
    return Pruning(decomposition, verdicts, remaining, len(remaining) > 1, summary, after4)


def _proposition4(A, c: Candidate, m):
    if not (A[2] @ m) / c.scale > 0:
        return "Proposition 4: Z2/Z1 < 0 at point 0 (sign of d)"
    if c.n is not None and not (c.n @ m) / c.d > 0:
        return "Proposition 4: n.m1/d < 0 at point 0 (behind camera 1)"
    return None


def _proposition5(c: Candidate, m1, m2):
    if c.n is None:  # pure rotation: only Z2/Z1 = (R m1)_3 is defined
        z1, z2 = np.ones(len(m1)), m1 @ c.R[2]
    else:
        with np.errstate(all="ignore"):  # a ray parallel to the plane: z1 = inf, rejected
            z1 = c.d / (m1 @ c.n)
            X2 = (z1[:, None] * m1) @ c.normalized_matrix().T
            z2 = X2[:, 2] if m2 is None else np.einsum("ij,ij->i", m2, X2) / np.einsum("ij,ij->i", m2, m2)
        z1 = np.where(np.isfinite(z1), z1, 0.0)
        z2 = np.where(np.isfinite(z2), z2, 0.0)
    for z, name in ((z1, "camera 1"), (z2, "camera 2")):
        bad = np.flatnonzero(~(z > 0))
        if bad.size:
            return f"Proposition 5: point {int(bad[0])} behind {name}"
    return None


def _summary(dec: Decomposition, remaining) -> str:
    n = len(remaining)
    if n == 0:
        return "no candidate makes every point visible: the points are not on this plane or A is wrong"
    if dec.case == "triple":
        return "pure rotation kept; " + (dec.family.reason if dec.family else "")
    if n == 1:
        return f"1 candidate left ({remaining[0].label()}): unique"
    return f"{n} candidates left: ambiguous (section 6: a second plane, a third view or a known angle decides)"


def _vector3(v, name: str) -> np.ndarray:
    try:
        arr = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3-vector of numbers") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite 3-vector, got shape {np.shape(v)}")
    return arr


def rotation_angle_deg(R) -> float:
    """The angle (degrees, [0, 180]) of the rotation R (3, 3): atan2(sin, cos) with
    cos = (trace - 1) / 2 and sin = |axial vector| (accurate near 0, unlike arccos)."""
    R = np.asarray(R, dtype=np.float64)
    axial = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.degrees(np.arctan2(np.linalg.norm(axial), (np.trace(R) - 1.0) / 2.0)))
