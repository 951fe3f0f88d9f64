"""The OpenCV USAC anchors, configured once for every benchmark (robust.py, speed.py)."""

from __future__ import annotations

import cv2


def usac_params(kind: str, seed: int, threshold: float) -> cv2.UsacParams:
    """``cv2.UsacParams`` of OpenCV's USAC_MAGSAC (``"magsac"``), USAC_ACCURATE
    (``"accurate"``) or USAC_DEFAULT (anything else), seeded through ``randomGeneratorState``,
    confidence 0.999, at most 10,000 iterations, uniform sampling, ``threshold`` in pixels."""
    p = cv2.UsacParams()
    p.randomGeneratorState = int(seed)
    p.confidence, p.maxIterations, p.threshold = 0.999, 10000, threshold
    p.sampler = cv2.SAMPLING_UNIFORM
    if kind == "magsac":
        p.score, p.loMethod, p.loIterations, p.loSampleSize = cv2.SCORE_METHOD_MAGSAC, cv2.LOCAL_OPTIM_SIGMA, 10, 50
        p.final_polisher, p.final_polisher_iterations = cv2.MAGSAC, 10
    elif kind == "accurate":
        p.score, p.loMethod, p.loIterations, p.loSampleSize = cv2.SCORE_METHOD_MSAC, cv2.LOCAL_OPTIM_GC, 10, 14
        p.final_polisher, p.final_polisher_iterations = cv2.LSQ_POLISHER, 3
    else:
        p.score, p.loMethod, p.loIterations, p.loSampleSize = cv2.SCORE_METHOD_MSAC, cv2.LOCAL_OPTIM_INNER_LO, 14, 14
        p.final_polisher = cv2.NONE_POLISHER
    return p
