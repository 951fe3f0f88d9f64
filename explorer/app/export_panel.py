"""The export view of the app: a folder and one button per format of
:data:`explorer.export.FORMATS`, writing the last reconstruction of the 3D view into that
folder under a name made of the pair's name by :func:`explorer.pairs.safe_name`, never
outside it (:func:`explorer.app.scene3d.export_path`). CSS classes: ``ex-export-panel``, ``ex-export-folder``,
``ex-export-<format>`` (each button), ``ex-export-status``.
"""

from __future__ import annotations

from pathlib import Path

import ipywidgets as w

from explorer.app.panels import button, observe, with_class
from explorer.export import FORMATS

DESCRIPTIONS = {
    "ply": "binary point cloud with colours",
    "json": "K, R, t, F, E, cameras, planes, covariances",
    "glb": "glTF 2.0, binary",
    "gltf": "glTF 2.0, buffer embedded",
    "obj": "planes, frusta and points",
    "vtp": "VTK PolyData (XML) with covariances",
    "vtk": "legacy VTK",
    "html": "a standalone WebGL page",
    "colmap": "a COLMAP text model (metric only)",
}


def default_folder() -> Path:
    """``exports/`` in the working directory (the notebook's folder in JupyterLab: the user's
    workspace under ``explorer lab`` and ``explorer app``), never in the installed package:
    there (a notebook opened from the package's own folder), ``exports/`` of the user's
    workspace (:func:`explorer.app.workspace.default_workspace`)."""
    from explorer.app.workspace import default_workspace, inside_package

    cwd = Path.cwd()
    return (default_workspace(cwd) if inside_package(cwd) else cwd) / "exports"


class ExportPanel(w.VBox):
    """Export buttons of a :class:`~explorer.app.scene3d.Scene3D`."""

    def __init__(self, scene):
        self.scene = scene
        self.folder = with_class(
            w.Text(value=str(default_folder()), description="folder", layout=w.Layout(width="520px")),
            "ex-export-folder",
        )
        self.buttons = {
            fmt: button(fmt, f"ex-export-{fmt}", lambda f=fmt: self.export(f), DESCRIPTIONS[fmt], scene.state)
            for fmt in FORMATS
        }
        self.status = with_class(w.HTML(), "ex-export-status")
        super().__init__(
            [
                w.HTML("<b>Export the last reconstruction</b> (press Reconstruct in the 3D view first)"),
                self.folder,
                w.HBox(list(self.buttons.values()), layout=w.Layout(flex_flow="row wrap")),
                self.status,
            ]
        )
        with_class(self, "ex-export-panel")
        observe(scene, self._show, "export_status", "Export status", scene.state)
        self._show()

    def export(self, fmt: str) -> Path | None:
        """Write the 3D view's last reconstruction as ``fmt`` to
        :func:`~explorer.app.scene3d.export_path` of the folder box; the path written (or why
        nothing was) goes to ``scene.export_status``."""
        return self.scene.export(fmt, self.folder.value)

    def _show(self, _change=None):
        self.status.value = f'<div class="ex-export-status-text">{self.scene.export_status}</div>'
