"""Reading images of any common format, with their orientation and scale kept right.

PNG, JPEG, TIFF, BMP, WebP ... through Pillow: 8- and 16-bit, grey or colour; the EXIF
orientation is applied (so the pixels are as a viewer shows them) and recorded. Images
larger than ``max_pixels`` are refused unless a downscale is asked for; a downscaled image
keeps its ``scale`` so that coordinates stay right: with the pixel-centre origin of
docs/conventions.md, a point x of the file is x' = (x + 0.5) * scale - 0.5 in the array.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_MAX_PIXELS = 50_000_000


def _pil_errors() -> tuple:
    from PIL import UnidentifiedImageError

    return (UnidentifiedImageError, OSError, SyntaxError, EOFError, struct.error, ValueError, IndexError)


@dataclass
class LoadedImage:
    """pixels: (H, W) or (H, W, 3) uint8 or uint16 (RGB order); path; original_size
    (width, height) after the EXIF rotation; scale (sx, sy) applied, new size / original
    size on each axis ((1.0, 1.0) when not downscaled); exif_orientation (1 = none)."""

    pixels: np.ndarray
    path: Path
    original_size: tuple
    scale: tuple = (1.0, 1.0)
    exif_orientation: int = 1

    @property
    def size(self) -> tuple:
        """(width, height) of ``pixels``."""
        return int(self.pixels.shape[1]), int(self.pixels.shape[0])


def scale_matrix(scale) -> np.ndarray:
    """The 3x3 map of pixel coordinates under a resize by ``scale`` (a number or (sx, sy)),
    pixel-centre origin: x' = (x + 0.5) sx - 0.5. K of a resized camera is S @ K."""
    sx, sy = np.broadcast_to(np.asarray(scale, float), (2,))
    return np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])


def scale_points(x: np.ndarray, scale) -> np.ndarray:
    """(N, 2) pixel points of the original image, in the image resized by ``scale``."""
    return (np.asarray(x, float) + 0.5) * np.broadcast_to(np.asarray(scale, float), (2,)) - 0.5


def _to_array(im) -> np.ndarray:
    mode = im.mode
    if mode in ("I;16", "I;16B", "I;16L"):
        return np.asarray(im, dtype=np.uint16)
    if mode == "I":
        return np.clip(np.asarray(im, dtype=np.int64), 0, 65535).astype(np.uint16)
    if mode == "F":
        a = np.asarray(im, dtype=np.float64)
        lo, hi = np.nanmin(a), np.nanmax(a)
        a = (a - lo) / (hi - lo) if hi > lo else np.zeros_like(a)
        return np.rint(np.nan_to_num(a) * 65535).astype(np.uint16)
    if mode in ("L", "1"):
        return np.asarray(im.convert("L"), dtype=np.uint8)
    if mode == "LA":
        return np.asarray(im.convert("L"), dtype=np.uint8)
    return np.asarray(im.convert("RGB"), dtype=np.uint8)


def resize_to(a: np.ndarray, size) -> np.ndarray:
    """Area-averaged resize of an image array to (width, height)."""
    import cv2

    return cv2.resize(a, (int(size[0]), int(size[1])), interpolation=cv2.INTER_AREA)


def _refuse_size(p: Path, w: int, h: int) -> ValueError:
    return ValueError(
        f"path: {p.name} is {w} x {h} = {w * h / 1e6:.0f} Mpixel, more than max_pixels; "
        "pass max_size= to downscale it (coordinates are scaled with it)"
    )


def load_image(path, *, max_size: int | None = None, max_pixels: int = DEFAULT_MAX_PIXELS) -> LoadedImage:
    """Read an image file, turned upright by its EXIF orientation.

    Parameters
    ----------
    path
        The file (any format Pillow reads: PNG, JPEG, TIFF, ...).
    max_size
        If given, downscale so that the longer side is at most this many pixels
        (never upscale); ``scale`` then says by how much, to map pixels back.
    max_pixels
        Refuse an image with more pixels when no ``max_size`` is given, rather than
        fill the memory of a notebook. An image beyond Pillow's decompression-bomb limit
        (``2 * PIL.Image.MAX_IMAGE_PIXELS``, about 179 Mpixel) is always refused, from its
        header, before it is decoded.

    Returns
    -------
    :class:`LoadedImage`: ``pixels`` (H, W) or (H, W, 3) uint8 or uint16, RGB, row 0 the
    top of the image; ``original_size`` (width, height); ``scale`` (sx, sy).

    Raises
    ------
    ValueError
        Naming the file when it is missing, unreadable or too large.

    Examples
    --------
    >>> import explorer
    >>> pair = explorer.load_pair("corridor")
    >>> img = explorer.load_image(pair.images[0], max_size=256)
    >>> img.pixels.shape[:2], img.original_size, img.scale
    ((256, 256), (512, 512), (0.5, 0.5))
    """
    from PIL import Image

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such image file: {p}")
    if max_size is not None:
        from explorer import _validate as v

        v.positive(max_size, "max_size", integer=True)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # max_pixels decides below
            decoded = _decode(p, None if max_size is not None else max_pixels)
    except Image.DecompressionBombError as exc:
        raise ValueError(
            f"path: {p.name} is too large to decode, refused as a possible decompression bomb "
            f"(limit {2 * Image.MAX_IMAGE_PIXELS} pixels): {exc}"
        ) from None
    except _pil_errors() as exc:
        raise ValueError(f"path: cannot read image {p}: {exc}") from None
    a, (w, h), orientation = decoded
    if a is None:
        raise _refuse_size(p, w, h)
    scale = (1.0, 1.0)
    if max_size is not None and max(w, h) > max_size:
        f = max_size / max(w, h)
        size = (max(1, round(w * f)), max(1, round(h * f)))
        a = resize_to(a, size)
        scale = (size[0] / w, size[1] / h)
    return LoadedImage(a, p, (w, h), scale, orientation)


def _decode(p: Path, max_pixels: int | None):
    """(pixels, (w, h) after the EXIF rotation, EXIF orientation); pixels None (not
    decoded) when the image has more than ``max_pixels``."""
    from PIL import Image, ImageOps

    with Image.open(p) as im:
        w, h = im.size
        if max_pixels is not None and w * h > max_pixels:
            return None, (w, h), 1
        orientation = int(im.getexif().get(274, 1) or 1)
        im = ImageOps.exif_transpose(im)
        return _to_array(im), im.size, orientation
