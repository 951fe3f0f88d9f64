"""3D scenes of two-view geometry with pyvista: point clouds, camera frusta, plane patches,
uncertainty ellipsoids, the projective and metric frames side by side, and the gallery of a
homography's (R, t/d, n) candidates (see docs/view3d.md).

This is the only package of explorer that imports pyvista (and vtk). Offscreen rendering uses
EGL unless the caller chose another VTK window before importing it.
"""

import os

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from explorer.view3d.display import _no_wasm_download  # noqa: E402

_no_wasm_download()  # before anything imports trame-vtklocal, which would download its wasm at run time

from explorer.view3d.candidates import candidate_gallery  # noqa: E402
from explorer.view3d.display import html_page, screenshot, show  # noqa: E402
from explorer.view3d.frames import side_by_side  # noqa: E402
from explorer.view3d.meshes import (  # noqa: E402
    Frustum,
    ellipsoids,
    frustum,
    frustum_from_projection,
    plane_patch_mesh,
    point_cloud,
)
from explorer.view3d.scene import reconstruction_plotter, view_from_camera  # noqa: E402

__all__ = [
    "Frustum",
    "candidate_gallery",
    "ellipsoids",
    "frustum",
    "frustum_from_projection",
    "html_page",
    "plane_patch_mesh",
    "point_cloud",
    "reconstruction_plotter",
    "screenshot",
    "show",
    "side_by_side",
    "view_from_camera",
]
