"""The pair of ``explorer lab`` and ``explorer app`` from their command line words.

``[]`` is the bundled corridor pair; ``[PAIR]`` a bundled pair's name, a pair folder (with a
manifest.json) or a folder holding exactly two images (taken in the order of their names);
``[IMG1, IMG2]`` two image files. What :func:`pair_spec` returns is what
``ExplorerApp(pair)`` and ``explorer.load_pair`` take: a name, a folder path, or a tuple of
two absolute image paths.
"""

from __future__ import annotations

from pathlib import Path

import explorer

DEFAULT_PAIR = "corridor"
#: The suffixes (lower case) of the image files a folder of two images may hold.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".ppm", ".pgm", ".webp")


def folder_images(folder: Path) -> list[Path]:
    """The image files directly in ``folder`` (by suffix), sorted by name."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _image_file(text: str, which: str) -> str:
    p = Path(text).expanduser()
    if not p.is_file():
        raise ValueError(f"{which}: no such image file: {text}")
    return str(p.resolve())


def _one(word: str):
    folder = Path(word).expanduser()
    if (folder / "manifest.json").is_file():
        return str(folder.resolve())
    if word in explorer.list_pairs():
        return word
    if folder.is_dir():
        images = folder_images(folder)
        if len(images) != 2:
            names = ", ".join(p.name for p in images[:5]) or "none"
            raise ValueError(
                f"pair: folder {word} has no manifest.json and {len(images)} images ({names}); "
                "give a folder with exactly two images, or two image files"
            )
        return tuple(str(p.resolve()) for p in images)
    if folder.is_file():
        raise ValueError(f"pair: {word} is one image; give two image files (IMG1 IMG2)")
    raise ValueError(f"pair: no pair {word!r}: not a bundled pair ({', '.join(explorer.list_pairs())}) nor a folder")


def pair_spec(words) -> str | tuple:
    """The pair named by ``words`` (a list of 0, 1 or 2 strings; see the module docstring).
    ``ValueError`` naming the argument when a file is missing or a folder holds no pair."""
    words = list(words or [])
    if not words:
        return DEFAULT_PAIR
    if len(words) == 1:
        return _one(words[0])
    if len(words) == 2:
        return (_image_file(words[0], "image1"), _image_file(words[1], "image2"))
    raise ValueError(f"pair: give a pair, a folder or two images, got {len(words)} arguments")


def checked_pair_spec(words) -> str | tuple:
    """:func:`pair_spec`, then loaded once with ``explorer.load_pair`` (a file that is not an
    image, or a malformed manifest, is refused here, before any server starts)."""
    spec = pair_spec(words)
    explorer.load_pair(spec)
    return spec
