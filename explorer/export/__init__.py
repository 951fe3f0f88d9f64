"""Exports of a reconstruction, chosen by the suffix (or ``format``), written atomically.

Every format writes the valid points only (finite, in front of both cameras), in camera 1's
frame (docs/conventions.md); see each module for its layout:

* ``.ply`` (:mod:`~explorer.export.ply`): binary point cloud with colours;
* ``.json`` (:mod:`~explorer.export.matrices_json`): K1, K2, R, t, F, E, P1, P2, the
  projective-to-metric 4 x 4, the planes and the valid points' covariances;
* ``.glb``, ``.gltf`` (:mod:`~explorer.export.gltf`): glTF 2.0 with points, cameras, frusta, planes;
* ``.obj`` (:mod:`~explorer.export.obj`): planes, frusta and points;
* ``.vtp``, ``.vtk`` (:mod:`~explorer.export.vtk`): the points with colours and covariances (pyvista);
* ``.html`` (:mod:`~explorer.export.html`): a standalone offline WebGL scene;
* ``colmap`` (:mod:`~explorer.export.colmap`): a COLMAP text model in a folder (metric only;
  COLMAP's pixels are ours + 0.5).

Every file is verified before it replaces the previous one: written, fsynced, read back
(size and bytes) and parsed by the format's own check; a COLMAP model is swapped in as a
whole folder (:mod:`explorer.io`). A failure (a full disk included) raises and leaves the
previous file or model as it was.

Camera-carrying formats write no camera for a projective reconstruction (its frame has no
meaningful pose or frustum), except COLMAP, which raises. A reconstruction with no valid
point raises a ValueError naming ``recon`` for every format but ``.json`` (its matrices
still exist, and are written).
"""

from __future__ import annotations

import sys
import types
from pathlib import Path

from explorer.export import colmap, gltf, html, matrices_json, obj, ply, vtk
from explorer.export.matrices_json import matrices
from explorer.export.ply import ply_bytes
from explorer.io import named_path

WRITERS = {
    ".ply": ply.write,
    ".json": matrices_json.write,
    ".glb": gltf.write_glb,
    ".gltf": gltf.write_gltf,
    ".obj": obj.write,
    ".vtp": vtk.write_vtp,
    ".vtk": vtk.write_vtk,
    ".html": html.write,
    "colmap": colmap.write,
}
#: The file suffixes :func:`export` knows (a COLMAP model is a folder instead).
SUFFIXES = tuple(k for k in WRITERS if k.startswith("."))
#: The names ``format`` takes.
FORMATS = tuple(k.lstrip(".") for k in WRITERS)


def _writer(path: Path, format):
    if format is not None:
        name = str(format).lower().lstrip(".")
        if name not in FORMATS:
            raise ValueError(f"format must be one of {list(FORMATS)}, got {format!r}")
        return WRITERS[name if name == "colmap" else "." + name]
    if path.is_dir() or path.name.lower().endswith("colmap"):
        return WRITERS["colmap"]
    suffix = path.suffix.lower()
    if suffix not in WRITERS:
        raise ValueError(
            f"path suffix must be one of {list(SUFFIXES)} (or path a folder, or a name ending in 'colmap', "
            f"for a COLMAP model), got path {str(path)!r}"
        )
    return WRITERS[suffix]


def export(recon, path, *, format: str | None = None) -> Path:
    """Write a reconstruction to a file (or a COLMAP model folder), atomically.

    Parameters
    ----------
    recon : Reconstruction
        A :class:`~explorer.reconstruction.model.Reconstruction`; its valid points are
        written in camera 1's frame (docs/conventions.md).
    path : str or pathlib.Path
        Where to write. Without ``format``: a COLMAP model when ``path`` is a folder or its
        name ends in 'colmap', else the format of its suffix (one of ``SUFFIXES``).
    format : str, optional
        One of ``FORMATS`` (``"ply"``, ``"json"``, ``"glb"``, ``"gltf"``, ``"obj"``,
        ``"vtp"``, ``"vtk"``, ``"html"``, ``"colmap"``), overriding the suffix.

    Returns
    -------
    pathlib.Path
        The path written, after it was read back and checked.

    Raises
    ------
    ValueError
        For an unknown format or suffix, a ``path`` naming no file of its own (``""``,
        ``"."``), or a reconstruction the format cannot hold (no valid point; a projective
        one for COLMAP). A failure leaves what was at ``path`` before in place.

    Examples
    --------
    Three points seen by two cameras with K = I, camera 2 moved along x (X2 = X1 + t):

    >>> import pathlib, tempfile
    >>> import numpy as np, explorer
    >>> from explorer.reconstruction.model import reconstruct
    >>> F = np.array([[0.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # [t]x with t = (1, 0, 0)
    >>> X = np.array([[0.0, 0.0, 5.0], [1.0, -0.5, 4.0], [-1.0, 0.5, 6.0]])
    >>> x1, x2 = X[:, :2] / X[:, 2:], (X + [1.0, 0, 0])[:, :2] / X[:, 2:]
    >>> recon = reconstruct(F, x1, x2, K1=np.eye(3), K2=np.eye(3))
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = explorer.export(recon, pathlib.Path(folder) / "scene.ply")
    ...     path.name, path.read_bytes().splitlines()[3]
    ('scene.ply', b'element vertex 3')
    """
    path = named_path(path)
    return _writer(path, format)(recon, path)


__all__ = ["FORMATS", "SUFFIXES", "WRITERS", "export", "matrices", "ply_bytes"]


class _CallableModule(types.ModuleType):
    """``explorer.export(recon, path)`` calls :func:`export`, while ``explorer.export.gltf``
    and the other format modules stay reachable as attributes (a module subclass, PEP 549's
    supported pattern of assigning ``__class__``)."""

    def __call__(self, recon, path, *, format: str | None = None) -> Path:
        return export(recon, path, format=format)


sys.modules[__name__].__class__ = _CallableModule
