"""Image arrays as the matchers want them."""

from __future__ import annotations

import numpy as np


def to_gray_uint8(image, name: str = "image") -> np.ndarray:
    """A (H, W) uint8 grey image from (H, W) or (H, W, 3|4) arrays of uint8, uint16 or
    float (floats in [0, 1]). Colour is converted with the Rec. 601 luma weights (RGB
    order). Raises ``ValueError`` naming ``name`` for anything else."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
        src_dtype = np.asarray(image).dtype
    elif a.ndim == 2:
        src_dtype = a.dtype
    else:
        raise ValueError(f"{name} must be (H, W) or (H, W, 3|4), got shape {a.shape}")
    if a.shape[0] < 8 or a.shape[1] < 8:
        raise ValueError(f"{name} is too small ({a.shape[1]} x {a.shape[0]} pixels)")
    if src_dtype == np.uint8:
        out = a
    elif src_dtype == np.uint16:
        out = a / 257.0
    elif np.issubdtype(src_dtype, np.floating):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf")
        out = np.clip(a, 0.0, 1.0) * 255.0
    else:
        raise ValueError(f"{name} must be uint8, uint16 or float, got {src_dtype}")
    return np.ascontiguousarray(np.clip(np.rint(out), 0, 255).astype(np.uint8))
