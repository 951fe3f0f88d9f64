"""Image pairs: the bundled sample pairs of sample_pairs/ and a user's own folders.

A pair folder holds ``manifest.json`` (images, image size, matches file and the meaning of
its labels, source and citation) beside its files. Matches are (N, 2) pixel arrays with
the origin at the top-left pixel, row i of ``x1`` matching row i of ``x2``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "sample_pairs"


@dataclass
class Pair:
    """A two-view pair: image paths, image size (w, h), matches with labels."""

    name: str
    folder: Path
    images: tuple
    image_size: tuple
    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    label_meaning: dict = field(default_factory=dict)
    manifest: dict = field(default_factory=dict)

    def matches(self, label: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x1, x2) of the matches with this label (all when None)."""
        if label is None:
            return self.x1, self.x2
        m = self.labels == label
        return self.x1[m], self.x2[m]


def list_pairs() -> list[str]:
    """Names of the bundled sample pairs."""
    if not SAMPLE_DIR.is_dir():
        return []
    return sorted(p.name for p in SAMPLE_DIR.iterdir() if (p / "manifest.json").is_file())


def _read_matches(path: Path, fmt: str):
    data = np.loadtxt(path, ndmin=2)
    if fmt == "x1 y1 1 x2 y2 1 label":
        if data.shape[1] != 7:
            raise ValueError(f"{path}: expected 7 columns ({fmt}), got {data.shape[1]}")
        return data[:, 0:2], data[:, 3:5], data[:, 6].astype(int)
    if fmt == "x1 y1 x2 y2":
        if data.shape[1] != 4:
            raise ValueError(f"{path}: expected 4 columns ({fmt}), got {data.shape[1]}")
        return data[:, 0:2], data[:, 2:4], np.zeros(len(data), int)
    raise ValueError(f"{path}: unknown matches format {fmt!r}")


def load_pair(name_or_folder) -> Pair:
    """Load a bundled pair by name (see :func:`list_pairs`) or a pair folder with a
    manifest.json. Raises ``ValueError`` naming what is missing or malformed."""
    folder = Path(name_or_folder)
    if not (folder / "manifest.json").is_file():
        folder = SAMPLE_DIR / str(name_or_folder)
    manifest_path = folder / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"name_or_folder: no pair {name_or_folder!r} (bundled pairs: {list_pairs()})")
    try:
        man = json.loads(manifest_path.read_text())
        images = tuple(folder / p for p in man["images"])
        size = tuple(int(s) for s in man["image_size"])
        mfile = man["matches"]["file"]
        fmt = man["matches"]["format"]
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{manifest_path}: malformed manifest ({exc})") from None
    x1, x2, labels = _read_matches(folder / mfile, fmt)
    meaning = {int(k): v for k, v in man["matches"].get("labels", {}).items()}
    return Pair(man.get("name", folder.name), folder, images, size, x1, x2, labels, meaning, man)
