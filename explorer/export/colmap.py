"""COLMAP text model: ``cameras.txt``, ``images.txt`` and ``points3D.txt`` in one folder.

* ``cameras.txt``: ``CAMERA_ID PINHOLE WIDTH HEIGHT fx fy cx cy``, one camera per image.
* ``images.txt``: ``IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME`` (the world-to-camera pose,
  X_cam = R X_world + t, R as a unit quaternion with QW >= 0: camera 1 is the identity,
  camera 2 is (R, t)), then the line of its POINTS2D ``X Y POINT3D_ID``: the valid points'
  pixels in that image, in the order of their ids. NAME is the basename of the image path,
  or ``image1.png`` / ``image2.png``.
* ``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR TRACK[]``, ids 1 .. M over the valid
  points, ERROR the mean of its two reprojection errors (pixels), TRACK the pairs
  ``IMAGE_ID POINT2D_IDX`` (0-based index into that image's POINTS2D).

**Pixels**: COLMAP puts the origin at the top-left *corner* of the top-left pixel, so that
pixel's centre is (0.5, 0.5); explorer puts the centre at (0, 0). cx, cy and every 2D
point therefore get +0.5 here (a reader's principal point minus 0.5 is ours).

Only a metric reconstruction is a COLMAP model (a projective one raises a ValueError).
The model is written whole into a hidden sibling folder, each file read back and the three
parsed together (as many points as observations per image), then swapped in for the old
folder (:func:`~explorer.io.atomic_write_folder`): a failure or a kill leaves the complete
previous model or the complete new one, never a mix. Other files of the folder are kept.
"""

from __future__ import annotations

import functools
import io
import os
from pathlib import Path

import numpy as np

from explorer.export._scene import scene
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_folder

#: COLMAP's pixel coordinates minus explorer's.
PIXEL_OFFSET = 0.5


def _num(*values) -> str:
    """The shortest decimal that reads back as the same float, space-separated."""
    return " ".join(repr(float(a)) for a in values)


def quaternion(R) -> np.ndarray:
    """The unit quaternion of a rotation, COLMAP's QW QX QY QZ.

    Parameters
    ----------
    R : (3, 3) ndarray
        A rotation matrix (X_cam = R X_world + t).

    Returns
    -------
    (4,) ndarray
        (w, x, y, z), unit norm, with w >= 0.

    Examples
    --------
    >>> quaternion(np.eye(3))
    array([1., 0., 0., 0.])
    """
    R = np.asarray(R, float)
    m = [1 + R[0, 0] + R[1, 1] + R[2, 2], 1 + R[0, 0] - R[1, 1] - R[2, 2]]
    m += [1 - R[0, 0] + R[1, 1] - R[2, 2], 1 - R[0, 0] - R[1, 1] + R[2, 2]]
    k = int(np.argmax(m))  # the best-conditioned of Shepperd's four branches
    s = 2 * np.sqrt(max(m[k], 1e-300))
    d = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / s
    o = np.array([R[1, 0] + R[0, 1], R[0, 2] + R[2, 0], R[2, 1] + R[1, 2]]) / s
    q = {
        0: [s / 4, *d],
        1: [d[0], s / 4, o[0], o[1]],
        2: [d[1], o[0], s / 4, o[2]],
        3: [d[2], o[1], o[2], s / 4],
    }[k]
    q = np.array(q) / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _cameras(s) -> str:
    out = ["# Camera list with one line of data per camera:", "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]"]
    out.append(f"# Number of cameras: {len(s.cameras)}")
    for i, cam in enumerate(s.cameras, 1):
        K = cam.K
        if abs(K[0, 1]) > 1e-9 * abs(K[0, 0]):
            raise ValueError(f"recon: {cam.name}'s K has a skew of {K[0, 1]:g}, which a COLMAP PINHOLE cannot hold")
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2] + PIXEL_OFFSET, K[1, 2] + PIXEL_OFFSET
        out.append(f"{i} PINHOLE {cam.size[0]} {cam.size[1]} {_num(fx, fy, cx, cy)}")
    return "\n".join(out) + "\n"


def _images(recon, s) -> str:
    names = [os.path.basename(str(p)) for p in recon.image_paths] if recon.image_paths else []
    names = names or ["image1.png", "image2.png"]
    out = io.StringIO()
    out.write("# Image list with two lines of data per image:\n")
    out.write("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n")
    out.write(f"# Number of images: 2, mean observations per image: {len(s.points)}\n")
    ids = np.arange(1, len(s.points) + 1)
    for i, (cam, x) in enumerate(zip(s.cameras, (recon.x1, recon.x2)), 1):
        world_to_cam = np.linalg.inv(cam.cam_to_world)
        q, t = quaternion(world_to_cam[:3, :3]), world_to_cam[:3, 3]
        out.write(f"{i} {_num(*q, *t)} {i} {names[i - 1]}\n")
        xy = np.asarray(x, float)[s.index] + PIXEL_OFFSET
        out.write(" ".join(f"{_num(a, b)} {k}" for (a, b), k in zip(xy, ids)) + "\n")
    return out.getvalue()


def _points(recon, s) -> str:
    err = np.asarray(recon.reprojection_errors, float)[s.index].reshape(len(s.index), -1).mean(axis=1)
    out = io.StringIO()
    out.write("# 3D point list with one line of data per point:\n")
    out.write("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n")
    out.write(f"# Number of points: {len(s.points)}, mean track length: 2\n")
    for k, (X, c, e) in enumerate(zip(s.points, s.colors, err)):
        out.write(f"{k + 1} {_num(*X)} {c[0]} {c[1]} {c[2]} {_num(e)} 1 {k} 2 {k}\n")
    return out.getvalue()


def model_files(recon) -> dict:
    """The three files of a reconstruction's COLMAP text model.

    Parameters
    ----------
    recon : Reconstruction
        A metric :class:`~explorer.reconstruction.model.Reconstruction` (K1, K2, R, t).

    Returns
    -------
    dict of str to bytes
        ``cameras.txt``, ``images.txt`` and ``points3D.txt`` (layouts in the module's
        docstring; COLMAP's pixels are ours + 0.5). ``ValueError`` naming ``recon`` for a
        projective reconstruction or one with no valid point.
    """
    s = scene(recon)
    if not s.metric:
        raise ValueError(
            "recon must be a metric reconstruction (K1, K2, R, t) to be a COLMAP model, got a projective one"
        )
    texts = {"cameras.txt": _cameras(s), "images.txt": _images(recon, s), "points3D.txt": _points(recon, s)}
    return {name: text.encode("utf-8") for name, text in texts.items()}


def _rows(data: bytes) -> list:
    return [line for line in data.decode("utf-8").splitlines() if line and not line.startswith("#")]


@parse_check
def check_model(files: dict, n: int) -> None:
    """Verify a model of :func:`model_files` before it replaces the old one.

    Parameters
    ----------
    files : dict of str to bytes
        The model's files, as read back from the disk.
    n : int
        The number of valid points it must hold.

    Raises
    ------
    ValueError
        Unless the model is whole: two cameras, two images with ``n`` observations each,
        ``n`` points, every file ending with a newline.
    """
    for name, data in files.items():
        expect(data.endswith(b"\n"), f"{name} does not end with a newline (truncated)")
    expect(len(_rows(files["cameras.txt"])) == 2, "cameras.txt does not hold two cameras")
    images = _rows(files["images.txt"])
    expect(len(images) == 4, "images.txt does not hold two images")
    for line in images[1::2]:
        expect_count(len(line.split()) // 3, n, "an image's observations")
    expect_count(len(_rows(files["points3D.txt"])), n, "points3D.txt")


def write(recon, folder) -> Path:
    """Write a reconstruction's COLMAP text model into a folder, atomically as a whole.

    Parameters
    ----------
    recon : Reconstruction
        A metric reconstruction (see :func:`model_files`).
    folder : str or Path
        The model's folder, created when missing; a previous model there is replaced only
        once the new one is verified (:func:`explorer.io.atomic_write_folder`).

    Returns
    -------
    Path
        The folder.
    """
    files = model_files(recon)
    n = len(scene(recon).points)
    return atomic_write_folder(folder, files, check=functools.partial(check_model, n=n))
