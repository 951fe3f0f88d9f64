"""OpenCV's cv2.findFundamentalMat and kornia's RANSAC behind our result contract.

Both libraries use our convention x2^T F x1 = 0 with (points1, points2) in pixels. Every
anchor runs through :func:`explorer.geometry.fundamental.contract.run_estimator`, like the
review's methods: the same validation of points and options, the same checks of coincident,
collinear and planar data, and the same post-check of the library's answer (a non-finite F,
F = 0 or a rank-3 F is a failure with the reason, never a success).
"""

from __future__ import annotations

from functools import partial

import numpy as np

from explorer import _validate as v
from explorer.failure import Undetermined
from explorer.geometry.fundamental import options as o
from explorer.geometry.fundamental.contract import MethodSpec, run_estimator

_CV2_FLAGS = {
    "opencv_8point": "FM_8POINT",
    "opencv_lmeds": "FM_LMEDS",
    "opencv_ransac": "FM_RANSAC",
    "opencv_magsac": "USAC_MAGSAC",
}
#: kornia draws its subsamples in batches of this many: its ``max_iter`` counts batches.
KORNIA_BATCH = 2048


def _kornia_batches(x, name):
    return v.count(x, name, cap=v.MAX_SAMPLES // KORNIA_BATCH, what=f"batches of {KORNIA_BATCH} subsamples")


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(2**31))


def _library_failure(library: str, exc: Exception) -> Undetermined:
    return Undetermined(f"{library} gave no fundamental matrix ({type(exc).__name__}: {exc})")


def _opencv(name, x1, x2, rng, control, *, threshold=1.0, confidence=0.99, max_iter=10000):
    import cv2

    flag = getattr(cv2, _CV2_FLAGS[name])
    cv2.setRNGSeed(_seed(rng))
    try:
        if name == "opencv_8point":
            F, mask = cv2.findFundamentalMat(x1, x2, flag)
        else:
            F, mask = cv2.findFundamentalMat(x1, x2, flag, threshold, confidence, max_iter)
    except cv2.error as exc:  # the library's own error on degenerate data
        return _library_failure("OpenCV", exc)
    if F is None:
        return Undetermined("OpenCV gave no fundamental matrix")
    inliers = np.ones(len(x1), bool) if mask is None else mask.ravel().astype(bool)
    return {"F": F[:3] if F.shape != (3, 3) else F, "inliers": inliers}  # several stacked: the first


def _kornia_ransac(x1, x2, rng, control, *, threshold=1.0, confidence=0.99, max_iter=10):
    import torch
    from kornia.geometry.ransac import RANSAC

    est = RANSAC("fundamental", inl_th=threshold, max_iter=max_iter, confidence=confidence, seed=_seed(rng))
    try:
        with torch.no_grad():
            # torch.tensor copies: from_numpy warns on the read-only arrays the app holds
            F, inl = est(torch.tensor(x1), torch.tensor(x2))
    except (RuntimeError, ValueError, IndexError) as exc:  # torch's errors on degenerate data
        return _library_failure("kornia", exc)
    return {"F": F.double().numpy(), "inliers": inl.numpy().astype(bool)}


def _reported(run):
    """``run`` as one step of progress; a cancel set before it starts is honoured."""

    def step(x1, x2, rng, control, **options):
        control.total = 1
        control.step(0)
        out = run(x1, x2, rng, control, **options)
        control.step(1)
        return out

    return step


#: anchor -> MethodSpec(minimum matches, {option: validator}, run)
ANCHOR_SPECS = {
    "opencv_8point": MethodSpec(8, {}, _reported(partial(_opencv, "opencv_8point"))),
    **{name: MethodSpec(8, o.SAMPLING_OPTIONS, _reported(partial(_opencv, name))) for name in list(_CV2_FLAGS)[1:]},
    "kornia_ransac": MethodSpec(8, {**o.SAMPLING_OPTIONS, "max_iter": _kornia_batches}, _reported(_kornia_ransac)),
}
ANCHOR_METHODS = tuple(ANCHOR_SPECS)


def estimate_fundamental_anchor(x1, x2, method: str, *, rng=None, **options):
    """Estimate F with an anchor library (OpenCV or kornia) under explorer's result contract.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Matches in pixels of images 1 and 2 (origin at the centre of the top-left pixel).
    method : str
        One of ``ANCHOR_METHODS``: ``"opencv_8point"``, ``"opencv_lmeds"``,
        ``"opencv_ransac"``, ``"opencv_magsac"``, ``"kornia_ransac"``.
    rng : None, int or numpy.random.Generator
        Seeds OpenCV's global RNG or kornia's sampler.
    **options
        Of the robust anchors: ``threshold`` (pixels, > 0, the library's own residual:
        OpenCV's epipolar distance, kornia's Sampson error), ``confidence`` (in (0, 1)),
        ``max_iter`` (OpenCV: subsamples, at most ``MAX_SAMPLES``; kornia: batches of 2048
        subsamples, at most ``MAX_SAMPLES // 2048``); ``opencv_8point`` takes none. Every
        anchor also takes ``degeneracy_check``, ``progress`` and ``cancel`` as the review's
        methods do.

    Returns
    -------
    FundamentalResult or EstimationFailure
        F (3, 3) with x2^T F x1 = 0, unit Frobenius norm and the sign rule, with inliers (N,)
        and residuals (N,) in pixels, as :func:`explorer.estimate_fundamental` gives; or a
        falsy :class:`~explorer.EstimationFailure` with the reason (degenerate data, or a
        non-finite, zero or rank-3 answer of the library), under the contract of
        :mod:`explorer.geometry.fundamental.contract`.

    Raises
    ------
    ValueError
        For malformed matches, an unknown method or a bad option, naming it.

    Examples
    --------
    >>> import explorer
    >>> from explorer.adapters import estimate_fundamental_anchor
    >>> x1, x2 = explorer.load_pair("corridor").tentative()
    >>> res = estimate_fundamental_anchor(x1, x2, "opencv_8point")  # no sampling: deterministic
    >>> bool(res), res.method, res.F.shape, res.n_inliers
    (True, 'opencv_8point', (3, 3), 93)
    """
    v.choice(method, "method", ANCHOR_METHODS)
    return run_estimator(method, ANCHOR_SPECS[method], x1, x2, rng, options)
