"""kornia point matchers on the torch CPU path.

- :func:`match_kornia_sift`: kornia's hand-made local features, which need no weights: a DoG
  scale-space detector (``ScaleSpaceDetector`` on ``BlobDoG``, with sub-pixel refinement and
  ``LAFOrienter``) and the SIFT descriptor (``SIFTDescriptor``), bundled by kornia as
  ``SIFTFeatureScaleSpace``; matched by nearest neighbours with Lowe's ratio test
  (``match_smnn``: mutual, ratio test both ways, or ``match_snn``: one way).
- :func:`match_learned`: LoFTR, DISK and LightGlue on DISK with pretrained weights. The
  weights are **never downloaded**: they are read from disk if present
  (:func:`learned_matcher_status` says where it looks and what is missing), else
  ``FileNotFoundError``.

Pixels have their origin at the centre of the top-left pixel, x right, y down
(docs/conventions.md), which is also kornia's frame for LAF centres (LoFTR's output, half a
pixel off, is converted).
"""

from __future__ import annotations

import numbers
import os
import time
from pathlib import Path

import numpy as np

from explorer import _validate as v
from explorer.matching._image import to_gray_uint8
from explorer.matching.result import PointMatches

LEARNED_MATCHERS = ("loftr", "lightglue_disk", "disk")
WEIGHTS_ENV = "EXPLORER_WEIGHTS_DIR"

# The files kornia 0.9.2 caches in <torch.hub.get_dir()>/checkpoints (the base name of the first
# URL, or the file_name it passes), then the names the files have at their download address.
# (what, accepted file names, where kornia gets it)
_LOFTR = (
    "LoFTR outdoor weights",
    ("loftr_outdoor.ckpt",),
    "https://huggingface.co/kornia/loftr/resolve/main/loftr_outdoor.ckpt",
)
_DISK = ("DISK depth weights", ("depth-save.pth",), "https://huggingface.co/kornia/disk/resolve/main/depth-save.pth")
_LIGHTGLUE_DISK = (
    "LightGlue weights for DISK",
    ("disk_lightglue_v0-1_arxiv-pth", "disk_lightglue.pth"),
    "https://github.com/cvg/LightGlue/releases/download/v0.1_arxiv/disk_lightglue.pth",
)
WEIGHT_FILES = {"loftr": (_LOFTR,), "disk": (_DISK,), "lightglue_disk": (_DISK, _LIGHTGLUE_DISK)}


def _check_ratio(ratio, name="ratio"):
    if isinstance(ratio, bool) or not isinstance(ratio, numbers.Real) or not 0 < ratio <= 1:
        raise ValueError(f"{name} must be a number in (0, 1], got {ratio!r}")
    return float(ratio)


def _gray_tensor(gray: np.ndarray, channels: int = 1):
    """(1, C, H, W) float32 tensor in [0, 1] from a (H, W) uint8 image."""
    import torch

    t = torch.from_numpy(gray.astype(np.float32) / 255.0)[None, None]
    return t.expand(1, channels, *gray.shape).contiguous()


def _sift_features(sift, gray: np.ndarray):
    """Centres (N, 2) float64 (pixels, origin at the centre of the top-left pixel) and
    descriptors (N, 128) of one image."""
    import kornia.feature as KF

    lafs, _, descs = sift(_gray_tensor(gray))
    filled = KF.laf_is_filled(lafs)[0]
    return KF.get_laf_center(lafs)[0][filled].double().numpy(), descs[0][filled]


def kornia_sift_detector(num_features: int):
    """kornia's DoG + RootSIFT feature module (``SIFTFeatureScaleSpace``) keeping the
    ``num_features`` strongest keypoints, in eval mode."""
    import kornia.feature as KF

    return KF.SIFTFeatureScaleSpace(int(num_features), upright=False, rootsift=True).eval()


def match_kornia_sift(
    image1, image2, *, num_features: int = 2000, ratio: float = 0.8, mutual: bool = True
) -> PointMatches:
    """Detect DoG scale-space keypoints with SIFT descriptors in kornia and match them.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3|4) ndarray
        The two images, uint8, uint16 or float in [0, 1] (colour is turned grey).
    num_features : int
        Keypoints kept per image (the strongest absolute DoG responses), > 0.
    ratio : float
        Lowe's ratio threshold in (0, 1]: the nearest descriptor must be at most ``ratio``
        times as far as the second nearest.
    mutual : bool
        ``True``: mutual nearest neighbours passing the ratio test both ways
        (``kornia.feature.match_smnn``); ``False``: the ratio test from image 1 only
        (``match_snn``).

    Returns
    -------
    PointMatches
        ``x1``, ``x2`` (N, 2) LAF centres in pixels (origin at the centre of the top-left
        pixel), ``scores`` (N,) = 1 - d1/d2 with d1/d2 the distance ratio (the larger of
        the two directions when ``mutual``), method ``"kornia_sift"``. Deterministic: the
        pipeline has no random step.

    Raises
    ------
    ValueError
        For a bad image or option, naming the parameter.
    """
    v.positive(num_features, "num_features", integer=True)
    ratio = _check_ratio(ratio)
    if not isinstance(mutual, bool):
        raise ValueError(f"mutual must be True or False, got {mutual!r}")
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    import kornia.feature as KF
    import torch

    t0 = time.perf_counter()
    with torch.inference_mode():
        sift = kornia_sift_detector(num_features)
        k1, d1 = _sift_features(sift, g1)
        k2, d2 = _sift_features(sift, g2)
        ratios, idx = (KF.match_smnn if mutual else KF.match_snn)(d1, d2, ratio)
    idx, ratios = idx.numpy().reshape(-1, 2), ratios.double().numpy().reshape(-1)
    return PointMatches(
        k1[idx[:, 0]],
        k2[idx[:, 1]],
        1.0 - ratios,
        "kornia_sift",
        time.perf_counter() - t0,
        (len(k1), len(k2)),
        {"num_features": num_features, "ratio": ratio, "mutual": mutual},
        {
            "score": "1 - d1/d2, d1/d2 the nearest-to-second-nearest RootSIFT distance ratio",
            "keypoints1": k1,
            "keypoints2": k2,
        },
    )


# ---------------------------------------------------------------------------------------------
# learned matchers: weights from disk only


def weight_dirs() -> list[Path]:
    """The folders searched for pretrained weights, in order: ``$EXPLORER_WEIGHTS_DIR`` (if
    set), then torch.hub's cache ``<torch.hub.get_dir()>/checkpoints``, where kornia keeps
    the files it downloads."""
    import torch

    dirs = [Path(os.environ[WEIGHTS_ENV]).expanduser()] if os.environ.get(WEIGHTS_ENV) else []
    return [*dirs, Path(torch.hub.get_dir()) / "checkpoints"]


def _find_weights(name: str) -> tuple[list[Path], list[str], list[Path]]:
    """(found paths, descriptions of the missing files, folders searched) for a learned matcher."""
    dirs = weight_dirs()
    found, missing = [], []
    for what, names, url in WEIGHT_FILES[name]:
        hit = next((d / n for d in dirs for n in names if (d / n).is_file()), None)
        if hit is None:
            missing.append(f"{what}: {' or '.join(repr(n) for n in names)} (published at {url})")
        else:
            found.append(hit)
    return found, missing, dirs


def learned_matcher_status(name: str) -> tuple[bool, str]:
    """Whether the pretrained weights of a learned matcher are on disk, without downloading.

    Parameters
    ----------
    name : str
        One of ``"loftr"``, ``"lightglue_disk"``, ``"disk"``.

    Returns
    -------
    available : bool
        True when every file it needs was found.
    message : str
        The files found, or each missing file, the folders searched and how to provide
        them. Nothing is downloaded, here or in :func:`match_learned`.
    """
    v.choice(name, "name", LEARNED_MATCHERS)
    found, missing, dirs = _find_weights(name)
    where = ", ".join(str(d) for d in dirs)
    if not missing:
        return True, f"{name}: weights found: {', '.join(str(p) for p in found)}"
    return False, (
        f"{name}: pretrained weights missing: {'; '.join(missing)}. Looked in: {where}. "
        f"Nothing is downloaded at run time: copy the file(s) into one of these folders, or point the environment "
        f"variable {WEIGHTS_ENV} at a folder that holds them."
    )


def _load(path: Path):
    import torch

    return torch.load(str(path), map_location="cpu", weights_only=True)


# options of each learned matcher and their defaults; all but num_features lie in (0, 1]
_OPTIONS = {
    "loftr": {"min_confidence": 0.2},
    "disk": {"num_features": 2048, "ratio": 0.95},
    "lightglue_disk": {"num_features": 2048, "filter_threshold": 0.1},
}


def _learned_options(name: str, opts: dict) -> dict:
    unknown = sorted(set(opts) - set(_OPTIONS[name]))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} for {name}; allowed: {sorted(_OPTIONS[name])}")
    out = {**_OPTIONS[name], **opts}
    for key, value in out.items():
        if key == "num_features":
            v.positive(value, key, integer=True)
        else:
            out[key] = _check_ratio(value, key)
    return out


def _cells(gray: np.ndarray) -> int:
    """Number of LoFTR coarse cells (8 x 8 pixels) of an image."""
    return int(np.ceil(gray.shape[0] / 8) * np.ceil(gray.shape[1] / 8))


def _run_loftr(g1, g2, paths, min_confidence):
    from kornia.feature import LoFTR

    model = LoFTR(pretrained=None)  # built without weights: no download
    model.load_state_dict(_load(paths[0])["state_dict"])
    out = model.eval()({"image0": _gray_tensor(g1), "image1": _gray_tensor(g2)})
    keep = (out["confidence"] >= min_confidence).numpy()
    # LoFTR puts the centre of pixel (x, y) at (x + 0.5, y + 0.5): shift to ours
    k1 = out["keypoints0"].double().numpy()[keep] - 0.5
    k2 = out["keypoints1"].double().numpy()[keep] - 0.5
    return (
        k1,
        k2,
        out["confidence"].double().numpy()[keep],
        (_cells(g1), _cells(g2)),
        "LoFTR coarse matching confidence (dual softmax), in [0, 1]; n_keypoints counts coarse cells",
    )


def _disk_model(path):
    from kornia.feature import DISK

    model = DISK()  # built without weights: no download
    model.load_state_dict(_load(path)["extractor"])
    return model.eval()


def _disk_features(model, gray, num_features):
    """DISK keypoints (N, 2) (integer pixels, our frame) and descriptors (N, 128) of one image."""
    f = model(_gray_tensor(gray, 3), n=int(num_features), pad_if_not_divisible=True)[0]
    return f.keypoints, f.descriptors


def _run_disk(g1, g2, paths, num_features, ratio):
    import kornia.feature as KF

    model = _disk_model(paths[0])
    k1, d1 = _disk_features(model, g1, num_features)
    k2, d2 = _disk_features(model, g2, num_features)
    ratios, idx = KF.match_smnn(d1, d2, ratio)
    idx = idx.numpy().reshape(-1, 2)
    return (
        k1.double().numpy()[idx[:, 0]],
        k2.double().numpy()[idx[:, 1]],
        1.0 - ratios.double().numpy().ravel(),
        (len(k1), len(k2)),
        "1 - d1/d2 of DISK descriptors (mutual nearest neighbours, ratio test both ways)",
    )


def _lightglue_disk(path, filter_threshold):
    from kornia.feature import LightGlue

    conf = {k: val for k, val in LightGlue.features["disk"].items() if k != "weights"}
    model = LightGlue(features=None, **conf, filter_threshold=filter_threshold)  # no weights, no download
    state = {k.removeprefix("matcher."): val for k, val in _load(path).items()}
    for i in range(model.conf.n_layers):  # the renaming kornia applies to the published checkpoint
        state = {
            k.replace(f"self_attn.{i}", f"transformers.{i}.self_attn").replace(
                f"cross_attn.{i}", f"transformers.{i}.cross_attn"
            ): val
            for k, val in state.items()
        }
    missing = model.load_state_dict(state, strict=False).missing_keys
    if set(missing) & set(dict(model.named_parameters())):
        raise RuntimeError(f"{path} is not a LightGlue checkpoint for DISK: it lacks {missing[:3]}")
    return model.eval()


def _run_lightglue_disk(g1, g2, paths, num_features, filter_threshold):
    import torch

    disk = _disk_model(paths[0])
    k1, d1 = _disk_features(disk, g1, num_features)
    k2, d2 = _disk_features(disk, g2, num_features)
    model = _lightglue_disk(paths[1], filter_threshold)

    def side(k, d, g):
        size = torch.tensor([[g.shape[1], g.shape[0]]], dtype=k.dtype)  # (W, H)
        return {"keypoints": k[None], "descriptors": d[None], "image_size": size}

    out = model({"image0": side(k1, d1, g1), "image1": side(k2, d2, g2)})
    idx = out["matches"][0].numpy().reshape(-1, 2)
    return (
        k1.double().numpy()[idx[:, 0]],
        k2.double().numpy()[idx[:, 1]],
        out["scores"][0].double().numpy(),
        (len(k1), len(k2)),
        "LightGlue matching score (assignment probability), in [0, 1]",
    )


_RUNNERS = {"loftr": _run_loftr, "disk": _run_disk, "lightglue_disk": _run_lightglue_disk}


def match_learned(image1, image2, name: str, **opts) -> PointMatches:
    """Match two images with a learned matcher whose weights are on disk (never downloaded).

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3|4) ndarray
        The two images, uint8, uint16 or float in [0, 1] (colour is turned grey).
    name : str
        ``"loftr"`` (LoFTR outdoor), ``"disk"`` (DISK depth, mutual nearest neighbours with
        the ratio test) or ``"lightglue_disk"`` (DISK + LightGlue).
    **opts
        The matcher's options: for ``"loftr"`` ``min_confidence`` in (0, 1] (default 0.2,
        the model's own threshold); for ``"disk"`` ``num_features`` (2048) and ``ratio``
        (0.95); for ``"lightglue_disk"`` ``num_features`` (2048) and ``filter_threshold``
        (0.1).

    Returns
    -------
    PointMatches
        ``x1``, ``x2`` (N, 2) in pixels, origin at the centre of the top-left pixel;
        ``scores`` the model's confidences (see ``info['score']``); method ``name``. The
        model runs on the CPU without gradients; the weights are read with
        ``torch.load(weights_only=True)`` into a model built without pretrained weights.

    Raises
    ------
    ValueError
        For a bad image, name or option (checked before the weights are looked for).
    FileNotFoundError
        When the weights are not on disk, with the message of :func:`learned_matcher_status`.
    """
    v.choice(name, "name", LEARNED_MATCHERS)
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    options = _learned_options(name, opts)
    found, missing, _ = _find_weights(name)
    if missing:
        raise FileNotFoundError(learned_matcher_status(name)[1])
    import torch

    t0 = time.perf_counter()
    with torch.inference_mode():
        k1, k2, scores, n, meaning = _RUNNERS[name](g1, g2, found, **options)
    return PointMatches(
        k1,
        k2,
        scores,
        name,
        time.perf_counter() - t0,
        n,
        options,
        {"score": meaning, "weights": [str(p) for p in found]},
    )
