"""``.vtp`` (VTK XML PolyData) and ``.vtk`` (legacy VTK): the valid points as a PolyData.

Written by VTK's own writers rather than by hand: VTK's formats have many versions and
encodings, and the library that defines them is better kept than a copy here. The PolyData
holds the valid points (camera 1's frame) as vertices with point data ``rgb`` (N, 3) uint8
and, when the reconstruction has them, ``covariance`` (N, 9) float64, each point's (3, 3)
covariance flattened row by row. ``.vtp`` is binary appended (raw, zlib-compressed),
``.vtk`` binary.

**VTK never writes to the disk here.** Its XML writer, when a write to its file fails (a
full disk, ENOSPC, or a file size limit, EFBIG), reports success over a truncated file or
corrupts its heap and dies (SIGSEGV, SIGABRT: a whole kernel of the app with it), whatever
the points. So the writers write into memory; the bytes are parsed back by VTK's reader
(point count, arrays) and written by :func:`explorer.io.atomic_write_bytes`, which reads
them back from the disk before the rename and raises on a full disk.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from explorer.export._scene import scene
from explorer.export._verify import expect, expect_count
from explorer.io import atomic_write_bytes


def polydata(recon):
    """The valid points of a reconstruction as a pyvista PolyData.

    Parameters
    ----------
    recon : Reconstruction
        Its valid points, camera 1's frame.

    Returns
    -------
    pyvista.PolyData
        The points as vertices, point data ``rgb`` (N, 3) uint8 and, when ``recon`` has
        covariances, ``covariance`` (N, 9) float64 (each (3, 3) row by row).
    """
    import pyvista as pv

    s = scene(recon)
    cloud = pv.PolyData(s.points)
    cloud.point_data["rgb"] = s.colors
    if recon.covariances is not None:
        cloud.point_data["covariance"] = np.asarray(recon.covariances, float)[s.index].reshape(-1, 9)
    return cloud


def _xml_writer():
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    w = vtkXMLPolyDataWriter()
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetCompressorTypeToZLib()
    w.SetHeaderTypeToUInt64()
    return w


def _legacy_writer():
    from vtkmodules.vtkIOLegacy import vtkPolyDataWriter

    w = vtkPolyDataWriter()
    w.SetFileTypeToBinary()
    return w


def _read_xml(data: bytes):
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    r = vtkXMLPolyDataReader()
    r.ReadFromInputStringOn()
    r.SetInputString(data)
    return r


def _read_legacy(data: bytes):
    from vtkmodules.vtkIOLegacy import vtkPolyDataReader

    r = vtkPolyDataReader()
    r.ReadFromInputStringOn()
    r.SetBinaryInputString(data, len(data))
    return r


#: suffix -> (its writer, the writer's method returning the bytes, its reader of bytes)
_KINDS = {
    ".vtp": (_xml_writer, "GetOutputString", _read_xml),
    ".vtk": (_legacy_writer, "GetOutputStdString", _read_legacy),
}


def vtk_bytes(recon, suffix: str) -> bytes:
    """The VTK file of :func:`polydata`, made in memory by VTK's own writer.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`polydata`.
    suffix : {".vtp", ".vtk"}
        XML PolyData (binary, appended, zlib) or legacy VTK (binary).

    Returns
    -------
    bytes
        The file; ``ValueError`` when VTK's writer fails.
    """
    make, output, _ = _KINDS[suffix]
    w = make()
    w.SetInputData(polydata(recon))
    w.WriteToOutputStringOn()
    expect(w.Write() == 1 and w.GetErrorCode() == 0, f"VTK's {suffix} writer failed (error code {w.GetErrorCode()})")
    return bytes(getattr(w, output)())


def check(data: bytes, suffix: str, n: int, arrays: tuple) -> None:
    """Verify a VTK file read back from the disk, by VTK's reader.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    suffix : {".vtp", ".vtk"}
        Its format.
    n : int
        The number of points it must hold.
    arrays : tuple of str
        The point-data arrays it must hold, ``n`` tuples each.

    Raises
    ------
    ValueError
        Unless VTK reads ``data`` back as such a PolyData.
    """
    r = _KINDS[suffix][2](data)
    r.Update()
    out = r.GetOutput()
    expect(r.GetErrorCode() == 0, f"VTK's {suffix} reader failed (error code {r.GetErrorCode()})")
    expect_count(out.GetNumberOfPoints(), n, f"the {suffix} file")
    for name in arrays:
        a = out.GetPointData().GetArray(name)
        expect(a is not None and a.GetNumberOfTuples() == n, f"the {suffix} file's {name!r} array is missing or short")


def _write(recon, path, suffix: str) -> Path:
    n = len(scene(recon).points)
    arrays = ("rgb",) if recon.covariances is None else ("rgb", "covariance")
    verify = functools.partial(check, suffix=suffix, n=n, arrays=arrays)
    return atomic_write_bytes(path, vtk_bytes(recon, suffix), check=verify)


def write_vtp(recon, path) -> Path:
    """Write :func:`polydata` of a reconstruction as VTK XML (binary, appended), atomically.

    Parameters
    ----------
    recon : Reconstruction
        As for :func:`polydata`.
    path : str or Path
        The ``.vtp`` file; replaced only once VTK reads the new one back whole.

    Returns
    -------
    Path
        The file written.
    """
    return _write(recon, path, ".vtp")


def write_vtk(recon, path) -> Path:
    """As :func:`write_vtp`, as legacy VTK (binary): ``path`` the ``.vtk`` file; returns it."""
    return _write(recon, path, ".vtk")
