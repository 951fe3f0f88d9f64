"""Image pairs: the bundled sample pairs of sample_pairs/, a user's pair folder, or any two
image files.

A pair folder holds ``manifest.json`` beside its files:

- ``images``: the two image files; ``image_sizes``: [[w1, h1], [w2, h2]] (or ``image_size``
  for both);
- ``intrinsics``: {"K1": 3x3, "K2": 3x3} when the cameras are calibrated;
- ``reference``: ground truth when known: "F" (x2^T F x1 = 0), "H" (x2 ~ H x1), "R", "t"
  (X2 = R X1 + t), "planes" ([{"label": k, "n": [3], "d": d}] with n . X1 = d in camera 1);
- ``matches``: {"file", "format", "labels": {label: meaning}}; formats
  "x1 y1 1 x2 y2 1 label" and "x1 y1 x2 y2";
- ``validation``: {"file", "format"}: hand-annotated correspondences kept apart;
- ``label_maps``: per-pixel plane labels of each image (synthetic pairs);
- ``source``, ``citation``, ``license``, and for rendered pairs ``generator``.

Matches are (N, 2) pixel arrays with the origin at the centre of the top-left pixel, row i
of ``x1`` matching row i of ``x2``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from explorer.images import load_image, scale_matrix, scale_points

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "sample_pairs"
FORMATS = {"x1 y1 1 x2 y2 1 label": 7, "x1 y1 x2 y2": 4, "x1 y1 w1 x2 y2 w2": 6}


@dataclass
class Pair:
    """A two-view pair. ``images``: two paths; ``image_sizes``: ((w1, h1), (w2, h2));
    ``x1``, ``x2`` (N, 2) and ``labels`` (N,) int; ``K1``, ``K2`` (3, 3) or None;
    ``reference``: dict of ground-truth arrays (see the module docstring);
    ``validation``: (x1, x2) hand-annotated correspondences or None."""

    name: str
    folder: Path | None
    images: tuple
    image_sizes: tuple
    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    label_meaning: dict = field(default_factory=dict)
    K1: np.ndarray | None = None
    K2: np.ndarray | None = None
    reference: dict = field(default_factory=dict)
    validation: tuple | None = None
    label_maps: tuple = ()
    manifest: dict = field(default_factory=dict)

    @property
    def image_size(self) -> tuple:
        """(w, h) of image 1."""
        return self.image_sizes[0]

    def matches(self, label: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x1, x2) of the matches with this label (all when None)."""
        if label is None:
            return self.x1, self.x2
        m = self.labels == label
        return self.x1[m], self.x2[m]

    def load_images(self, *, max_size: int | None = None):
        """The two images as :class:`explorer.images.LoadedImage` (downscaled when asked;
        then use :meth:`scaled` for coordinates and intrinsics that match them). Raises
        ``ValueError`` when a file's size is not the one the pair's matches refer to."""
        out = tuple(load_image(p, max_size=max_size) for p in self.images)
        for k, (im, size) in enumerate(zip(out, self.image_sizes, strict=True)):
            if tuple(im.original_size) != tuple(size):
                raise ValueError(
                    f"image {k + 1} ({im.path.name}) is {im.original_size[0]} x {im.original_size[1]} but the pair "
                    f"expects {size[0]} x {size[1]}: its matches and intrinsics would not fit it"
                )
        return out

    def plane_homographies(self) -> dict:
        """{label: H (3, 3)}, x2 ~ H x1, of the reference planes (pairs with K1, K2, R, t and
        planes n . X1 = d): H = K2 (R + t n^T / d) K1^-1."""
        if self.K1 is None or self.K2 is None or not {"R", "t", "planes"} <= set(self.reference):
            return {}
        R, t = self.reference["R"], self.reference["t"]
        Ki = np.linalg.inv(self.K1)
        return {pl["label"]: self.K2 @ (R + np.outer(t, pl["n"]) / pl["d"]) @ Ki for pl in self.reference["planes"]}

    def load_label_maps(self):
        """Per-pixel plane labels (H, W) uint8 of both images (0: no plane), or ()."""
        return tuple(load_image(p).pixels for p in self.label_maps)

    def scaled(self, scales) -> Pair:
        """This pair with matches, validation and intrinsics mapped into images resized by
        ``scales`` ((sx1, sy1), (sx2, sy2)), e.g. from the ``scale`` of the loaded images."""
        s1, s2 = scales
        S1, S2 = scale_matrix(s1), scale_matrix(s2)
        sizes = tuple((round(w * s[0]), round(h * s[1])) for (w, h), s in zip(self.image_sizes, (s1, s2), strict=True))
        val = None
        if self.validation is not None:
            val = (scale_points(self.validation[0], s1), scale_points(self.validation[1], s2))
        ref = dict(self.reference)
        if "F" in ref:
            ref["F"] = np.linalg.inv(S2).T @ ref["F"] @ np.linalg.inv(S1)
        if "H" in ref:
            ref["H"] = S2 @ ref["H"] @ np.linalg.inv(S1)
        return Pair(
            self.name,
            self.folder,
            self.images,
            sizes,
            scale_points(self.x1, s1),
            scale_points(self.x2, s2),
            self.labels,
            self.label_meaning,
            None if self.K1 is None else S1 @ self.K1,
            None if self.K2 is None else S2 @ self.K2,
            ref,
            val,
            self.label_maps,
            self.manifest,
        )


def list_pairs() -> list[str]:
    """Names of the bundled sample pairs."""
    if not SAMPLE_DIR.is_dir():
        return []
    return sorted(p.name for p in SAMPLE_DIR.iterdir() if (p / "manifest.json").is_file())


def read_matches(path, fmt: str):
    """(x1, x2, labels) from a text file of one of :data:`FORMATS`; ValueError if malformed."""
    if fmt not in FORMATS:
        raise ValueError(f"{path}: unknown matches format {fmt!r}; known: {sorted(FORMATS)}")
    try:
        data = np.loadtxt(path, ndmin=2, comments="#")
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read matches: {exc}") from None
    if data.shape[1] != FORMATS[fmt]:
        raise ValueError(f"{path}: expected {FORMATS[fmt]} columns ({fmt}), got {data.shape[1]}")
    if not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: matches contain NaN or inf")
    if fmt == "x1 y1 1 x2 y2 1 label":
        return data[:, 0:2], data[:, 3:5], data[:, 6].astype(int)
    if fmt == "x1 y1 w1 x2 y2 w2":
        return data[:, 0:2] / data[:, 2:3], data[:, 3:5] / data[:, 5:6], np.zeros(len(data), int)
    return data[:, 0:2], data[:, 2:4], np.zeros(len(data), int)


def _array(value, shape, what):
    a = np.asarray(value, float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a finite array of shape {shape}")
    return a


def _reference(man, where):
    ref = {}
    for key, shape in (("F", (3, 3)), ("H", (3, 3)), ("R", (3, 3)), ("t", (3,))):
        if key in man.get("reference", {}):
            ref[key] = _array(man["reference"][key], shape, f"{where}: reference.{key}")
    if "planes" in man.get("reference", {}):
        ref["planes"] = [
            {"label": int(p["label"]), "n": _array(p["n"], (3,), f"{where}: plane normal"), "d": float(p["d"])}
            for p in man["reference"]["planes"]
        ]
    return ref


def _from_folder(folder: Path) -> Pair:
    where = folder / "manifest.json"
    try:
        man = json.loads(where.read_text())
        images = tuple(folder / p for p in man["images"])
        sizes = man.get("image_sizes") or [man["image_size"]] * 2
        sizes = tuple(tuple(int(v) for v in s) for s in sizes)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{where}: malformed manifest ({exc})") from None
    if len(images) != 2 or len(sizes) != 2:
        raise ValueError(f"{where}: a pair needs exactly two images and two sizes")
    if "matches" in man:
        x1, x2, labels = read_matches(folder / man["matches"]["file"], man["matches"]["format"])
    else:
        x1, x2, labels = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)
    meaning = {int(k): v for k, v in man.get("matches", {}).get("labels", {}).items()}
    K = man.get("intrinsics", {})
    K1 = _array(K["K1"], (3, 3), f"{where}: K1") if "K1" in K else None
    K2 = _array(K["K2"], (3, 3), f"{where}: K2") if "K2" in K else None
    val = None
    if "validation" in man:
        v1, v2, _ = read_matches(folder / man["validation"]["file"], man["validation"]["format"])
        val = (v1, v2)
    maps = tuple(folder / p for p in man.get("label_maps", ()))
    return Pair(
        man.get("name", folder.name),
        folder,
        images,
        sizes,
        x1,
        x2,
        labels,
        meaning,
        K1,
        K2,
        _reference(man, where),
        val,
        maps,
        man,
    )


def _from_images(paths) -> Pair:
    loaded = [load_image(p) for p in paths]  # reads them: a clear error if unreadable
    return Pair(
        "user pair",
        None,
        tuple(Path(p) for p in paths),
        tuple(im.size for im in loaded),
        np.zeros((0, 2)),
        np.zeros((0, 2)),
        np.zeros(0, int),
    )


def load_pair(name_or_folder_or_two_paths) -> Pair:
    """Load a bundled pair by name (see :func:`list_pairs`), a pair folder with a
    manifest.json, or a (path1, path2) tuple of two image files (a pair with no matches).
    Raises ``ValueError`` naming what is missing or malformed."""
    arg = name_or_folder_or_two_paths
    if isinstance(arg, (list, tuple)):
        if len(arg) != 2:
            raise ValueError(f"name_or_folder_or_two_paths: give two image paths, got {len(arg)}")
        return _from_images(arg)
    folder = Path(arg)
    if not (folder / "manifest.json").is_file():
        folder = SAMPLE_DIR / str(arg)
    if not (folder / "manifest.json").is_file():
        raise ValueError(f"name_or_folder_or_two_paths: no pair {arg!r} (bundled pairs: {list_pairs()})")
    return _from_folder(folder)
