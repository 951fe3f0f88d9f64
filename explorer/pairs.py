"""Image pairs: the bundled sample pairs of sample_pairs/, a user's pair folder, or any two
image files.

A pair folder holds ``manifest.json`` beside its files; its schema (images and their sizes,
intrinsics, reference ground truth, matches with the meaning and role of each label,
validation, label maps) is checked by :mod:`explorer.manifest`, and every path in it must
lie inside the folder.

Labels mean one thing per pair, by their role (:data:`explorer.manifest.ROLES`):
:meth:`Pair.tentative` are the matches an estimator sees (everything but hand-annotated
ground truth: outliers included, as in a user's tentative matches),
:meth:`Pair.ground_truth_matches` those scored on, :meth:`Pair.inlier_mask` which tentative
matches are known to be right or wrong.

Matches are (N, 2) pixel arrays with the origin at the centre of the top-left pixel, row i
of ``x1`` matching row i of ``x2``.
"""

from __future__ import annotations

import io
import re
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from explorer.images import load_image, scale_matrix, scale_points
from explorer.manifest import FORMATS, MAX_DATA_BYTES, MAX_LABEL, read_limited, read_manifest

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "sample_pairs"
__all__ = ["FORMATS", "Pair", "SAMPLE_DIR", "list_pairs", "load_pair", "read_matches", "safe_name"]
_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(name, default: str = "pair") -> str:
    """``name`` made safe as one file name: runs of characters other than ASCII letters,
    digits, ``_``, ``.`` and ``-`` become ``_``; no leading dots or underscores, at most 100
    characters; ``default`` when nothing is left. ``"../../outside/owned"`` gives
    ``"outside_owned"``."""
    out = _UNSAFE.sub("_", str(name)).lstrip("._")[:100].rstrip("._")
    return out or default


@dataclass
class Pair:
    """A two-view pair. ``images``: two paths; ``image_sizes``: ((w1, h1), (w2, h2));
    ``x1``, ``x2`` (N, 2) and ``labels`` (N,) int; ``label_meaning`` {label: meaning};
    ``label_roles`` {label: role of :data:`explorer.manifest.ROLES`} (a label without one is
    "tentative"); ``K1``, ``K2`` (3, 3) or None; ``reference``: dict of ground-truth arrays
    (see :mod:`explorer.manifest`); ``validation``: (x1, x2) hand-annotated correspondences
    or None."""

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
    label_roles: dict = field(default_factory=dict)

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

    def roles(self) -> np.ndarray:
        """(N,) the role of each match's label (str; "tentative" for a label without one)."""
        return np.array([self.label_roles.get(int(k), "tentative") for k in self.labels], dtype=object)

    def tentative_mask(self) -> np.ndarray:
        """(N,) bool: the matches an estimator sees, all but the hand-annotated ground truth."""
        return self.roles() != "ground_truth"

    def tentative(self) -> tuple[np.ndarray, np.ndarray]:
        """(x1, x2) (n, 2): the matches to estimate from, outliers included."""
        m = self.tentative_mask()
        return self.x1[m], self.x2[m]

    def ground_truth_matches(self) -> tuple[np.ndarray, np.ndarray]:
        """(x1, x2) (g, 2) to score on: the matches of "ground_truth" labels, else the
        validation correspondences, else two (0, 2) arrays."""
        m = self.roles() == "ground_truth"
        if m.any() or self.validation is None:
            return self.x1[m], self.x2[m]
        return self.validation

    def inlier_mask(self) -> np.ndarray | None:
        """(n,) bool over :meth:`tentative`: True for a match known right ("inlier", "plane"),
        False for an "outlier"; None when some tentative match's correctness is unknown."""
        r = self.roles()[self.tentative_mask()]
        if np.any(r == "tentative"):
            return None
        return r != "outlier"

    def score_matches(self) -> tuple | None:
        """(x1, x2, what) to score an estimate on: :meth:`ground_truth_matches` when there
        are any, else the tentative matches labelled right (when every match's correctness
        is known); None when the pair has neither. ``what`` describes them ("the 13
        hand-annotated matches")."""
        g1, g2 = self.ground_truth_matches()
        if len(g1):
            return g1, g2, f"the {len(g1)} hand-annotated matches"
        known = self.inlier_mask()
        if known is None or not known.any():
            return None
        x1, x2 = self.tentative()
        return x1[known], x2[known], f"the {int(known.sum())} labelled inliers"

    def select(self, mask) -> Pair:
        """This pair with only the matches where ``mask`` (N,) bool is True."""
        m = np.asarray(mask, bool)
        if m.shape != self.labels.shape:
            raise ValueError(f"mask must have shape {self.labels.shape}, got {m.shape}")
        return replace(self, x1=self.x1[m], x2=self.x2[m], labels=self.labels[m])

    def load_images(self, *, max_size: int | None = None):
        """The two images as :class:`explorer.images.LoadedImage` (downscaled when asked;
        then use :meth:`scaled` for coordinates and intrinsics that match them). Raises
        ``ValueError`` when a file is unreadable or too large, or its size is not the one the
        pair's matches refer to."""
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
        return replace(
            self,
            image_sizes=sizes,
            x1=scale_points(self.x1, s1),
            x2=scale_points(self.x2, s2),
            K1=None if self.K1 is None else S1 @ self.K1,
            K2=None if self.K2 is None else S2 @ self.K2,
            reference=ref,
            validation=val,
        )


def list_pairs() -> list[str]:
    """Names of the bundled sample pairs (the folders of ``sample_pairs/`` with a manifest).

    Returns
    -------
    list of str, sorted; each is a name :func:`load_pair` takes.

    Examples
    --------
    >>> import explorer
    >>> "corridor" in explorer.list_pairs()
    True
    """
    if not SAMPLE_DIR.is_dir():
        return []
    return sorted(p.name for p in SAMPLE_DIR.iterdir() if (p / "manifest.json").is_file())


def _table(path, fmt: str) -> np.ndarray:
    """The numbers of a matches file, (N, columns of ``fmt``); errors never quote the file."""
    data = read_limited(path, MAX_DATA_BYTES, "matches")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # an empty file: no matches
            table = np.loadtxt(io.StringIO(data.decode("utf-8")), ndmin=2, comments="#")
    except ValueError as exc:  # UnicodeDecodeError too
        at = re.search(r"at row \d+(, column \d+)?", str(exc))
        where = f" ({at.group(0)} of the data)" if at else ""
        raise ValueError(f"{path}: cannot read matches: not a table of numbers in the format {fmt!r}{where}") from None
    if table.size == 0:
        return np.zeros((0, FORMATS[fmt]))
    if table.shape[1] != FORMATS[fmt]:
        raise ValueError(f"{path}: expected {FORMATS[fmt]} columns ({fmt}), got {table.shape[1]}")
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{path}: matches contain NaN or inf")
    return table


def read_matches(path, fmt: str):
    """(x1, x2, labels) from a text file of one of :data:`FORMATS` (at most
    :data:`explorer.manifest.MAX_DATA_BYTES`); ValueError naming the file if malformed
    (the message never quotes the file's content)."""
    if fmt not in FORMATS:
        raise ValueError(f"{path}: unknown matches format {fmt!r}; known: {sorted(FORMATS)}")
    data = _table(path, fmt)
    labels = np.zeros(len(data), int)
    if fmt == "x1 y1 1 x2 y2 1 label":
        lab = data[:, 6]
        if np.any((lab != np.round(lab)) | (lab < 0) | (lab > MAX_LABEL)):
            raise ValueError(f"{path}: labels must be integers from 0 to {MAX_LABEL}")
        return data[:, 0:2], data[:, 3:5], lab.astype(int)
    if fmt == "x1 y1 w1 x2 y2 w2":
        w = data[:, [2, 5]]
        if np.any(np.abs(w) < 1e-12):
            raise ValueError(f"{path}: a homogeneous coordinate w is zero (a point at infinity)")
        x1, x2 = data[:, 0:2] / w[:, :1], data[:, 3:5] / w[:, 1:]
        if not (np.all(np.isfinite(x1)) and np.all(np.isfinite(x2))):
            raise ValueError(f"{path}: points beyond float64 after dividing by w")
        return x1, x2, labels
    return data[:, 0:2], data[:, 2:4], labels


def _from_folder(folder: Path) -> Pair:
    man = read_manifest(folder)
    x1, x2, labels = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)
    if man.matches is not None:
        x1, x2, labels = read_matches(man.matches.path, man.matches.format)
    val = None
    if man.validation is not None:
        v1, v2, _ = read_matches(man.validation.path, man.validation.format)
        val = (v1, v2)
    return Pair(
        man.name if man.name is not None else folder.name,
        folder,
        man.images,
        man.image_sizes,
        x1,
        x2,
        labels,
        {k: meaning for k, (meaning, _) in man.labels.items()},
        man.K1,
        man.K2,
        man.reference,
        val,
        man.label_maps,
        man.raw,
        {k: role for k, (_, role) in man.labels.items()},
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
    """Load a pair of images with its matches, intrinsics and ground truth where it has them.

    Parameters
    ----------
    name_or_folder_or_two_paths
        A bundled pair's name (see :func:`list_pairs`), a pair
        folder with a ``manifest.json`` (docs/data.md), or a (path1, path2) tuple of two image
        files (a pair with no matches).

    Returns
    -------
    :class:`Pair`: ``x1``, ``x2`` (N, 2) pixels of images 1 and 2 (origin at the top-left
    pixel), ``labels`` (N,) with the roles the manifest gives them (``tentative()`` selects
    the matches to estimate from, ``ground_truth_matches()`` those to score on), ``K1``, ``K2``
    (3, 3) or None, ``image_sizes`` ((w1, h1), (w2, h2)); images are read on demand
    (``load_images()``).

    Raises
    ------
    ValueError
        Naming what is missing or malformed (the file and the key); the manifest's schema is
        checked by :func:`explorer.manifest.check_manifest`, and no path may leave the folder.

    Examples
    --------
    >>> import explorer
    >>> pair = explorer.load_pair("corridor")
    >>> x1, x2 = pair.tentative()  # what a matcher proposed, outliers included
    >>> x1.shape, pair.image_sizes
    ((93, 2), ((512, 512), (512, 512)))
    """
    arg = name_or_folder_or_two_paths
    if isinstance(arg, (list, tuple)):
        if len(arg) != 2:
            raise ValueError(f"name_or_folder_or_two_paths: give two image paths, got {len(arg)}")
        return _from_images(arg)
    if not isinstance(arg, (str, Path)):
        raise ValueError(f"name_or_folder_or_two_paths: a name, a folder or two paths, got {type(arg).__name__}")
    folder = Path(arg)
    if not (folder / "manifest.json").is_file() and str(arg) in list_pairs():
        folder = SAMPLE_DIR / str(arg)
    if not (folder / "manifest.json").is_file():
        raise ValueError(f"name_or_folder_or_two_paths: no pair {str(arg)[:200]!r} (bundled pairs: {list_pairs()})")
    return _from_folder(folder)
