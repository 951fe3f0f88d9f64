"""``.ply``: binary little-endian, x, y, z float32 and red, green, blue uint8, valid points only."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np

from explorer.export._scene import as_float32, scene
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_bytes

_RECORD = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
_END = b"end_header\n"


def ply_bytes(points: np.ndarray, colors: np.ndarray) -> bytes:
    """A binary little-endian PLY of coloured points.

    Parameters
    ----------
    points : (N, 3) ndarray
        The points, in the frame they are to be shown in (camera 1's for an export).
    colors : (N, 3) ndarray of uint8
        RGB per point.

    Returns
    -------
    bytes
        The header, then N records of three float32 and three uint8.

    Raises
    ------
    ValueError
        Naming ``recon``, for a coordinate beyond float32's range.

    Examples
    --------
    >>> import numpy as np
    >>> from explorer.export import ply_bytes
    >>> data = ply_bytes(np.zeros((2, 3)), np.zeros((2, 3), np.uint8))
    >>> records = data.partition(b"end_header")[2][1:]  # after the header's last newline
    >>> data.splitlines()[3], len(records)  # 2 x (3 float32 + 3 uint8)
    (b'element vertex 2', 30)
    """
    points, n = as_float32(points), len(points)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by explorer\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    rec = np.zeros(n, dtype=_RECORD)
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["r"], rec["g"], rec["b"] = colors[:, 0], colors[:, 1], colors[:, 2]
    return header.encode("ascii") + rec.tobytes()


@parse_check
def check(data: bytes, n: int) -> None:
    """Verify a PLY read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    n : int
        The number of points its header and body must hold.

    Raises
    ------
    ValueError
        Unless ``data`` is a PLY of :func:`ply_bytes`'s layout with ``n`` finite points.
    """
    end = data.find(_END)
    expect(data.startswith(b"ply\n") and end > 0, "no PLY header")
    body = end + len(_END)
    count = re.search(rb"^element vertex (\d+)$", data[:body], re.M)
    expect(count is not None, "the PLY header has no vertex element")
    expect_count(int(count.group(1)), n, "the PLY header")
    expect(len(data) - body == n * _RECORD.itemsize, f"the PLY body holds {len(data) - body} bytes, not {n} points")
    rec = np.frombuffer(data, _RECORD, n, body)
    expect(np.isfinite([rec["x"], rec["y"], rec["z"]]).all(), "a PLY point is not finite")


def write(recon, path) -> Path:
    """Write the valid points of a reconstruction with their colours as a binary PLY, atomically.

    Parameters
    ----------
    recon : Reconstruction
        Its valid points (finite, in front of both cameras), camera 1's frame.
    path : str or Path
        The ``.ply`` file; replaced only once the new one is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    s = scene(recon)
    data = ply_bytes(s.points, s.colors)
    return atomic_write_bytes(path, data, check=functools.partial(check, n=len(s.points)))
