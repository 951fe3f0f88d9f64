"""``.json``: the matrices of a reconstruction, its planes and its points' covariances."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from explorer.export._scene import check_reconstruction, valid_index
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_text


def _list(a):
    return None if a is None else np.asarray(a, float).tolist()


def _plane(p) -> dict:
    return {
        "label": int(p.label),
        "normal": _list(p.normal),
        "offset": float(p.offset),
        "H": _list(p.H),
        "H_cov": _list(getattr(p, "H_cov", None)),
        "rms": float(p.rms),
        "polygon": _list(p.polygon),
    }


def _covariances(recon) -> dict | None:
    """The full (3, 3) covariance of every valid point (camera 1's frame), not a summary."""
    if recon.covariances is None:
        return None
    index = valid_index(recon)
    C = np.asarray(recon.covariances, float)[index]
    return {
        "frame": "the reconstruction's (camera 1's), units of points squared",
        "indices": index.tolist(),
        "matrices": [m.tolist() if np.isfinite(m).all() else None for m in C],
    }


def matrices(recon) -> dict:
    """The reconstruction's matrices as JSON-able lists.

    Parameters
    ----------
    recon : Reconstruction
        A :class:`~explorer.reconstruction.model.Reconstruction`.

    Returns
    -------
    dict
        kind, F (x2^T F x1 = 0), P1, P2 (3, 4); for a metric pair K1, K2, R, t (X2 = R X1 + t)
        and E = K2^T F K1 (unit Frobenius norm; a projective pair has no E); the
        projective-to-metric 4 x 4 when known; ``F_cov`` (9 x 9, F.ravel() row-major) when
        known; ``planes`` (label, normal, offset, H and its 9 x 9 ``H_cov``, rms, polygon);
        ``covariances`` of the valid points (their indices and full (3, 3) matrices) when
        the reconstruction has them; image sizes and paths; the source.

    Raises
    ------
    ValueError
        Naming ``recon`` when it is not a Reconstruction.
    """
    check_reconstruction(recon)
    c = recon.cameras
    out = {
        "kind": c.kind,
        "F": recon.F.tolist(),
        "P1": c.P1.tolist(),
        "P2": c.P2.tolist(),
        "convention": "x2^T F x1 = 0; X2 = R X1 + t; pixels with the origin at the centre of the top-left pixel",
    }
    if c.kind == "metric":
        E = c.K2.T @ recon.F @ c.K1
        out.update(
            K1=c.K1.tolist(), K2=c.K2.tolist(), R=c.R.tolist(), t=c.t.tolist(), E=(E / np.linalg.norm(E)).tolist()
        )
    if recon.to_metric is not None:
        out["projective_to_metric"] = recon.to_metric.tolist()
    if getattr(recon, "F_cov", None) is not None:
        out["F_cov"] = _list(recon.F_cov)
    if getattr(recon, "motion_cov", None) is not None:
        out["motion_cov"] = _list(recon.motion_cov)
        out["motion_cov_order"] = "rotation vector (rad) of R^T R_est, then t (unit norm)"
    out["valid_points"] = len(valid_index(recon))
    out["planes"] = [_plane(p) for p in recon.planes]
    covariances = _covariances(recon)
    if covariances is not None:
        out["covariances"] = covariances
    out["image_sizes"] = None if recon.image_sizes is None else [list(s) for s in recon.image_sizes]
    out["image_paths"] = None if recon.image_paths is None else [str(p) for p in recon.image_paths]
    out["source"] = recon.source
    return out


def _no_constant(name: str):
    raise ValueError(f"the JSON holds {name}")


@parse_check
def check(data: bytes, n: int) -> None:
    """Verify the JSON read back from the disk.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    n : int
        Its expected ``valid_points``.

    Raises
    ------
    ValueError
        Unless ``data`` is strict JSON (no NaN or Infinity) of a whole reconstruction with
        ``n`` valid points.
    """
    d = json.loads(data, parse_constant=_no_constant)
    expect(isinstance(d, dict) and "source" in d, "the JSON is not a whole reconstruction")
    expect_count(d["valid_points"], n, "the JSON")


def write(recon, path) -> Path:
    """Write the matrices of a reconstruction as JSON, atomically.

    Also for a reconstruction with no valid point: its matrices still exist.

    Parameters
    ----------
    recon : Reconstruction
        See :func:`matrices` for what is written (F with x2^T F x1 = 0, X2 = R X1 + t).
    path : str or Path
        The ``.json`` file; replaced only once the new one is read back and verified.

    Returns
    -------
    Path
        The file written.
    """
    d = matrices(recon)
    text = json.dumps(d, indent=1, allow_nan=False) + "\n"
    return atomic_write_text(path, text, check=functools.partial(check, n=d["valid_points"]))
