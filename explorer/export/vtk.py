"""``.vtp`` (VTK XML PolyData) and ``.vtk`` (legacy VTK): the valid points as a PolyData.

Written by pyvista's (VTK's) own writers rather than by hand: VTK's formats have many
versions and encodings, and the library that defines them is better kept than a copy here.
The PolyData holds the valid points (camera 1's frame) as vertices with point data ``rgb``
(N, 3) uint8 and, when the reconstruction has them, ``covariance`` (N, 9) float64, each
point's (3, 3) covariance flattened row by row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from explorer.export._atomic import atomic_path
from explorer.export._scene import scene


def polydata(recon):
    """The pyvista.PolyData of ``recon``'s valid points (see the module's docstring)."""
    import pyvista as pv

    s = scene(recon)
    cloud = pv.PolyData(s.points)
    cloud.point_data["rgb"] = s.colors
    if recon.covariances is not None:
        cloud.point_data["covariance"] = np.asarray(recon.covariances, float)[s.index].reshape(-1, 9)
    return cloud


def _write(recon, path, suffix: str, binary: bool) -> Path:
    cloud = polydata(recon)
    with atomic_path(path, suffix) as tmp:
        cloud.save(tmp, binary=binary)
    return Path(path)


def write_vtp(recon, path) -> Path:
    """Write :func:`polydata` of ``recon`` to ``path`` as VTK XML (binary, appended)."""
    return _write(recon, path, ".vtp", True)


def write_vtk(recon, path) -> Path:
    """Write :func:`polydata` of ``recon`` to ``path`` as legacy VTK (binary)."""
    return _write(recon, path, ".vtk", True)
