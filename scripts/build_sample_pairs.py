"""Build the real sample pairs of sample_pairs/ from the team's copy of the published data
sets (../shared/datasets, see its README), with their attribution beside each pair.

    python scripts/build_sample_pairs.py [--datasets ../shared/datasets]

Images are copied unchanged, except fountain's 3072 x 2048 images, which are downscaled to
1024 x 683 with area averaging; its intrinsics and matches are mapped with the same
resize (pixel-centre origin: x' = (x + 0.5) s - 0.5). Rerunning reproduces the folders.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from explorer.images import load_image, resize_to, scale_matrix, scale_points  # noqa: E402
from explorer.io import atomic_write_bytes, atomic_write_text  # noqa: E402
from explorer.manifest import label_entry as _label  # noqa: E402

KUSVOD = (
    'K. Lebeda, J. Matas, O. Chum, "Fixing the Locally Optimized RANSAC", BMVC 2012 '
    "(kusvod2 / homogr / EVD sets of CMP Prague); images from Oxford VGG, KU Leuven and others."
)
ADELAIDE = (
    'H. S. Wong, T.-J. Chin, J. Yu, D. Suter, "Dynamic and hierarchical multi-structure geometric '
    'model fitting", ICCV 2011 (AdelaideRMF).'
)
STRECHA = (
    'C. Strecha, W. von Hansen, L. Van Gool, P. Fua, U. Thoennessen, "On benchmarking camera calibration '
    'and multi-view stereo for high resolution imagery", CVPR 2008 (fountain-P11, via the MAGSAC repository).'
)
LICENSE = "published for research and teaching"
PLANE_LABELS = {"0": "outlier (wrong match)", "k": "the match lies on plane k (k >= 1)"}


def _write_manifest(folder: Path, man: dict, readme: str):
    atomic_write_text(folder / "manifest.json", json.dumps(man, indent=2) + "\n")
    atomic_write_text(folder / "README.md", readme)


def _copy(src: Path, dst: Path, names):
    dst.mkdir(parents=True, exist_ok=True)
    for n in names:
        shutil.copyfile(src / n, dst / n)


def _readme(name, what, files, source, citation):
    lines = [
        f"# {name}",
        "",
        what,
        "",
        *[f"- `{f}`: {d}" for f, d in files],
        "",
        f"Source: {source}. Cite: {citation} License: {LICENSE}.",
        "",
    ]
    return "\n".join(lines)


def plane_pair(ds, out, name, stem, size, what):
    _copy(ds / name, out / name, [f"{stem}A.png", f"{stem}B.png", f"{stem}_pts.txt"])
    labels = {
        "0": _label(PLANE_LABELS["0"], "outlier"),
        **{str(k): _label(f"plane {k}", "plane") for k in range(1, 10)},
    }
    n_planes = int(np.loadtxt(out / name / f"{stem}_pts.txt")[:, 6].max())
    labels = {k: v for k, v in labels.items() if int(k) <= n_planes}
    man = {
        "name": name,
        "description": what,
        "images": [f"{stem}A.png", f"{stem}B.png"],
        "image_sizes": [size, size],
        "matches": {"file": f"{stem}_pts.txt", "format": "x1 y1 1 x2 y2 1 label", "labels": labels},
        "source": "AdelaideRMF, multi-homography part",
        "citation": ADELAIDE,
        "license": LICENSE,
    }
    _write_manifest(
        out / name,
        man,
        _readme(
            name,
            what,
            [
                (f"{stem}A.png, {stem}B.png", "image 1 and image 2"),
                (
                    f"{stem}_pts.txt",
                    "one match a row, `x1 y1 1 x2 y2 1 label`: label 0 = outlier, k = on plane k; "
                    "score plane grouping by the misclassification error after the best one-to-one "
                    "assignment of planes",
                ),
            ],
            "AdelaideRMF (Wong et al. 2011), multi-homography part",
            ADELAIDE,
        ),
    )


def corridor(ds, out):
    _copy(ds / "corridor", out / "corridor", ["corrA.png", "corrB.png", "corr_pts.txt"])
    what = (
        "Two frames of the Oxford corridor sequence (512 x 512, grey): floor and two walls, the "
        "piecewise-planar scene of Faugeras and Lustman; forward motion."
    )
    man = {
        "name": "corridor",
        "description": what,
        "images": ["corrA.png", "corrB.png"],
        "image_sizes": [[512, 512], [512, 512]],
        "matches": {
            "file": "corr_pts.txt",
            "format": "x1 y1 1 x2 y2 1 label",
            "labels": {
                "0": _label("tentative match from a feature matcher (may be wrong): estimate from these", "tentative"),
                "1": _label(
                    "correspondence annotated by hand on zoomed images (ground truth): score on these", "ground_truth"
                ),
            },
        },
        "source": "Oxford VGG multi-view data, via the kusvod2 set of CMP Prague",
        "citation": KUSVOD,
        "license": LICENSE,
    }
    _write_manifest(
        out / "corridor",
        man,
        _readme(
            "corridor",
            what,
            [
                ("corrA.png, corrB.png", "image 1 and image 2"),
                (
                    "corr_pts.txt",
                    "`x1 y1 1 x2 y2 1 label`; label 0: tentative (estimate from these), "
                    "label 1: annotated by hand (score on these, 13 rows)",
                ),
            ],
            "Oxford VGG multi-view data, via the kusvod2 set of CMP Prague",
            KUSVOD,
        ),
    )


def whiteboard(ds, out):
    src, dst = ds / "whiteboard", out / "whiteboard"
    _copy(src, dst, ["WhiteBoardA.jpg", "WhiteBoardB.jpg", "WhiteBoard_pts.txt", "WhiteBoard_validation.txt"])
    H = np.loadtxt(src / "WhiteBoard_H_AtoB.txt", comments="#")
    what = "One planar scene (a whiteboard) from two very different views; image 2 is in portrait orientation."
    man = {
        "name": "whiteboard",
        "description": what,
        "images": ["WhiteBoardA.jpg", "WhiteBoardB.jpg"],
        "image_sizes": [[1504, 1000], [1000, 1504]],
        "reference": {"H": H.tolist()},
        "matches": {
            "file": "WhiteBoard_pts.txt",
            "format": "x1 y1 1 x2 y2 1 label",
            "labels": {
                "0": _label("tentative match from a feature matcher (may be wrong)", "tentative"),
                "1": _label("correspondence annotated by hand", "ground_truth"),
            },
        },
        "validation": {"file": "WhiteBoard_validation.txt", "format": "x1 y1 w1 x2 y2 w2"},
        "source": "EVD / homogr set of CMP Prague",
        "citation": KUSVOD,
        "license": LICENSE,
    }
    _write_manifest(
        dst,
        man,
        _readme(
            "whiteboard",
            what,
            [
                ("WhiteBoardA.jpg, WhiteBoardB.jpg", "image 1 (1504 x 1000) and image 2 (1000 x 1504)"),
                ("WhiteBoard_pts.txt", "`x1 y1 1 x2 y2 1 label`; 0: tentative, 1: annotated by hand"),
                ("WhiteBoard_validation.txt", "hand-annotated correspondences, homogeneous, image 1 then image 2"),
                ("manifest.json", "reference homography x2 ~ H x1 (the data set's WhiteBoard_H_AtoB.txt)"),
            ],
            "EVD / homogr set of CMP Prague",
            KUSVOD,
        ),
    )


def fountain(ds, out, width=1024):
    src, dst = ds / "fountain", out / "fountain"
    dst.mkdir(parents=True, exist_ok=True)
    import cv2

    scales = []
    for k, name in enumerate(["fountain1.jpg", "fountain2.jpg"]):
        im = load_image(src / name)
        w, h = im.size
        size = (width, round(h * width / w))
        small = resize_to(im.pixels, size)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
        atomic_write_bytes(dst / f"fountain{k + 1}.png", buf.tobytes())
        scales.append((size[0] / w, size[1] / h))
    K = [np.loadtxt(src / f"fountain{k}.K") for k in (1, 2)]
    K = [scale_matrix(s) @ Kk for s, Kk in zip(scales, K, strict=True)]
    m = np.loadtxt(src / "fountain_pts.txt", skiprows=1)  # its first line is the count
    x1, x2 = scale_points(m[:, 0:2], scales[0]), scale_points(m[:, 2:4], scales[1])
    atomic_write_text(
        dst / "fountain_pts.txt",
        "".join(f"{a:.4f} {b:.4f} {c:.4f} {d:.4f}\n" for (a, b), (c, d) in zip(x1, x2, strict=True)),
    )
    what = (
        "Strecha's fountain-P11, two calibrated views, downscaled from 3072 x 2048 to "
        f"{width} x {size[1]} (intrinsics and matches scaled with the images)."
    )
    man = {
        "name": "fountain",
        "description": what,
        "images": ["fountain1.png", "fountain2.png"],
        "image_sizes": [list(size), list(size)],
        "intrinsics": {"K1": K[0].tolist(), "K2": K[1].tolist()},
        "matches": {
            "file": "fountain_pts.txt",
            "format": "x1 y1 x2 y2",
            "labels": {"0": _label("tentative match (outliers included)", "tentative")},
        },
        "source": "Strecha et al. 2008, via the MAGSAC repository",
        "citation": STRECHA,
        "license": LICENSE,
        "derived": f"downscaled by scripts/build_sample_pairs.py, scale {scales[0][0]:.6f}",
    }
    _write_manifest(
        dst,
        man,
        _readme(
            "fountain",
            what,
            [
                ("fountain1.png, fountain2.png", "image 1 and image 2, downscaled"),
                ("fountain_pts.txt", "tentative matches `x1 y1 x2 y2` (outliers included), in the downscaled pixels"),
                ("manifest.json", "the intrinsics K1, K2 of the downscaled images"),
            ],
            "Strecha et al. 2008, via the MAGSAC repository",
            STRECHA,
        ),
    )


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--datasets", default=str(ROOT.parent / "shared" / "datasets"))
    ap.add_argument("--out", default=str(ROOT / "sample_pairs"))
    a = ap.parse_args(argv)
    ds, out = Path(a.datasets), Path(a.out)
    corridor(ds, out)
    plane_pair(ds, out, "unihouse", "unihouse", [980, 735], "A building with 5 planar facades (980 x 735).")
    plane_pair(ds, out, "elderhalla", "elderhalla", [682, 512], "A building with 2 planar facades (682 x 512).")
    whiteboard(ds, out)
    fountain(ds, out)
    print("built", sorted(p.name for p in out.iterdir() if (p / "manifest.json").exists()))


if __name__ == "__main__":
    main()
