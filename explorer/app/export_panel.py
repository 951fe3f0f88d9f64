"""The export view of the app: a folder and one button per format of
:data:`explorer.export.FORMATS`, writing the last reconstruction of the 3D view into that
folder under a name made of the pair's name by :func:`explorer.pairs.safe_name`, never
outside it (:func:`export_path`). CSS classes: ``ex-export-panel``, ``ex-export-folder``,
``ex-export-<format>`` (each button), ``ex-export-status``.
"""

from __future__ import annotations

import html as _html
from pathlib import Path

import ipywidgets as w

import explorer
from explorer.app.panels import button, with_class
from explorer.app.scene3d import download_link
from explorer.export import FORMATS
from explorer.pairs import safe_name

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
    """``exports/`` in the working directory (the notebook's folder in JupyterLab)."""
    return Path.cwd() / "exports"


def export_path(folder, pair_name: str, fmt: str) -> Path:
    """The path an export of ``fmt`` writes: ``folder`` (blank: ``exports``; ``~`` expanded)
    / ``<safe_name(pair_name)>_reconstruction.<fmt>``, or ``..._colmap`` (a folder) for
    COLMAP. ValueError naming ``folder`` if that path, symlinks followed, would not lie
    directly inside ``folder``."""
    base = Path(str(folder).strip() or "exports").expanduser()
    stem = f"{safe_name(pair_name or 'pair')}_reconstruction"
    path = base / (f"{stem}_colmap" if fmt == "colmap" else f"{stem}.{fmt}")
    if path.resolve().parent != base.resolve():
        raise ValueError(f"folder: {path} would be written outside {base} (is it a symlink?)")
    return path


def _written(fmt: str, out: Path) -> str:
    """The status of a written export: its path, size and a download link."""
    size = sum(f.stat().st_size for f in out.rglob("*")) if out.is_dir() else out.stat().st_size
    code = f'<code class="ex-export-path">{_html.escape(str(out))}</code>'
    return f"{fmt}: wrote {code} ({size / 1024:.1f} KiB) {download_link(out)}"


class ExportPanel(w.VBox):
    """Export buttons of a :class:`~explorer.app.scene3d.Scene3D`."""

    def __init__(self, scene):
        self.scene = scene
        self.folder = with_class(
            w.Text(value=str(default_folder()), description="folder", layout=w.Layout(width="520px")),
            "ex-export-folder",
        )
        self.buttons = {
            fmt: button(fmt, f"ex-export-{fmt}", lambda f=fmt: self.export(f), DESCRIPTIONS[fmt]) for fmt in FORMATS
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
        scene.observe(self._show, "export_status")
        self._show()

    def export(self, fmt: str) -> Path | None:
        """Write the 3D view's last reconstruction as ``fmt`` to :func:`export_path` of the
        folder box; the path written (or why nothing was) goes to ``scene.export_status``."""
        scene = self.scene
        recon = scene.recon
        if recon is None or (fmt == "colmap" and recon.cameras.kind != "metric"):
            return scene.export(fmt, self.folder.value)  # it says why, and writes nothing
        try:
            path = export_path(self.folder.value, scene.state.pair_name, fmt)
            path.parent.mkdir(parents=True, exist_ok=True)
            out = explorer.export(recon, path, format=fmt)
        except (ValueError, OSError) as exc:
            scene.export_status = _html.escape(f"{fmt}: not written: {exc}")
            return None
        scene.export_status = _written(fmt, out)
        return out

    def _show(self, _change=None):
        self.status.value = f'<div class="ex-export-status-text">{self.scene.export_status}</div>'
