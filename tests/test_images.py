"""Image loading: formats, bit depths, EXIF orientation, errors, downscaling with the scale kept."""

import numpy as np
import pytest
from PIL import Image

from explorer.images import load_image, scale_matrix, scale_points


def _save(tmp_path, name, arr, **kw):
    p = tmp_path / name
    Image.fromarray(arr).save(p, **kw)
    return p


@pytest.fixture
def gradient():
    y, x = np.mgrid[0:40, 0:60]
    return (x * 4 + y).astype(np.uint8)


@pytest.mark.parametrize("name", ["a.png", "a.tif", "a.bmp", "a.webp"])
def test_lossless_formats_round_trip(tmp_path, gradient, name):
    kw = {"lossless": True} if name.endswith("webp") else {}
    im = load_image(_save(tmp_path, name, gradient, **kw))
    px = im.pixels
    if name.endswith("webp"):  # WebP has no grey mode: it stores three equal channels
        assert px.shape == (40, 60, 3) and np.array_equal(px[..., 0], px[..., 2])
        px = px[..., 0]
    assert px.dtype == np.uint8 and np.array_equal(px, gradient)
    assert im.size == (60, 40) and im.scale == (1.0, 1.0)


def test_jpeg_and_colour(tmp_path, gradient):
    rgb = np.stack([gradient, 255 - gradient, gradient // 2], axis=2)
    im = load_image(_save(tmp_path, "c.jpg", rgb, quality=95))
    assert im.pixels.shape == (40, 60, 3) and np.abs(im.pixels.astype(int) - rgb).mean() < 3


@pytest.mark.parametrize("name", ["d.png", "d.tif"])
def test_16_bit(tmp_path, name):
    a = (np.arange(40 * 60).reshape(40, 60) * 20).astype(np.uint16)
    im = load_image(_save(tmp_path, name, a))
    assert im.pixels.dtype == np.uint16 and np.array_equal(im.pixels, a)


def test_exif_orientation_is_honoured(tmp_path, gradient):
    p = tmp_path / "rot.jpg"
    exif = Image.Exif()
    exif[274] = 6  # rotate 90 degrees clockwise to display
    Image.fromarray(gradient).save(p, exif=exif, quality=100)
    im = load_image(p)
    assert im.exif_orientation == 6 and im.size == (40, 60)
    assert np.abs(im.pixels.astype(int) - np.rot90(gradient, -1)).mean() < 3


def test_unreadable_and_missing(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="cannot read image"):
        load_image(bad)
    with pytest.raises(ValueError, match="no such image"):
        load_image(tmp_path / "none.png")


def test_too_large_needs_downscale_and_keeps_the_scale(tmp_path):
    a = np.zeros((300, 500), np.uint8)
    a[100, 200] = 255
    p = _save(tmp_path, "big.png", a)
    with pytest.raises(ValueError, match="max_size"):
        load_image(p, max_pixels=100_000)
    im = load_image(p, max_size=250, max_pixels=100_000)
    assert im.size == (250, 150) and im.scale == (0.5, 0.5) and im.original_size == (500, 300)
    with pytest.raises(ValueError, match="max_size"):
        load_image(p, max_size=0)


def test_scale_of_coordinates_uses_pixel_centres():
    # resizing by 1/2: the centre of the first original pixel, 0, lands at -0.25
    assert np.allclose(scale_points([[0.0, 0.0], [1.0, 1.0]], 0.5), [[-0.25, -0.25], [0.25, 0.25]])
    S = scale_matrix((0.5, 0.25))
    assert np.allclose(S @ [3.0, 7.0, 1.0], [*scale_points([[3.0, 7.0]], (0.5, 0.25))[0], 1.0])
