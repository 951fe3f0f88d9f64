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
    """Write ``recon`` (a :class:`~explorer.reconstruction.model.Reconstruction`) to ``path``.

    The format is ``format`` (one of ``FORMATS``) when given, else a COLMAP model when
    ``path`` is a folder or its name ends in 'colmap', else the suffix (``SUFFIXES``).
    Returns the path written. A failure leaves what was at ``path`` before in place; a
    ``path`` naming no file of its own (``""``, ``"."``) raises a ValueError naming it."""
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
