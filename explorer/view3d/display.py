"""Getting a scene out of a plotter: a screenshot array, or a notebook display.

Recommended notebook backends: ``"static"`` (a PNG of an offscreen render: works everywhere,
in exported notebooks too) and ``"html"`` (pyvista's self-contained vtk.js page, interactive in
the browser without a running Python server; it needs the ``trame`` and ``trame-vtk``
packages). The trame server backends ("trame", "server", "client") are never the default.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

BACKENDS = ("static", "html", "trame", "server", "client", "none")


def screenshot(plotter, path=None, *, window_size=None) -> np.ndarray:
    """Render ``plotter`` (offscreen when it was created with ``off_screen=True``) and return
    the image, (H, W, 3) uint8 RGB; also written as a PNG to ``path`` when given. The plotter
    stays open (it can be rendered again)."""
    if window_size is not None:
        plotter.window_size = list(window_size)
    img = plotter.screenshot(filename=None, return_img=True)
    img = np.ascontiguousarray(np.asarray(img)[:, :, :3], dtype=np.uint8)
    if path is not None:
        from PIL import Image

        Image.fromarray(img).save(path)
    return img


def _no_wasm_download() -> None:
    """trame-vtklocal downloads its WebAssembly bundle at run time unless this points to a
    folder; an empty one keeps it offline."""
    if "VTK_WASM_DIR_OVERRIDE" not in os.environ:
        os.environ["VTK_WASM_DIR_OVERRIDE"] = tempfile.mkdtemp(prefix="explorer-vtk-wasm-")


def html_page(plotter) -> str:
    """A self-contained interactive page of ``plotter`` (vtk.js with the scene embedded: no
    server, no network; pyvista's trame exporter, ``pip install "pyvista[jupyter]"``). The app
    shows it in an iframe (``srcdoc``), which also works in Voila."""
    _no_wasm_download()
    return plotter.trame.export_html(None).getvalue()


def show(plotter, backend: str = "static", **kwargs):
    """Display a plotter in a notebook.

    Parameters
    ----------
    plotter : pyvista.Plotter
        The plotter to show (e.g. from :func:`reconstruction_plotter`).
    backend : str
        "static" (default): an ``IPython.display.Image`` of an offscreen screenshot, the
        plotter left open; "html": pyvista's self-contained vtk.js page (needs ``trame`` and
        ``trame-vtk``); "trame", "server", "client", "none": pyvista's backends of those names,
        only when asked for.
    **kwargs
        Passed to :meth:`pyvista.Plotter.show` for the pyvista backends.

    Returns
    -------
    What the backend returns for the notebook to display (the Image, or pyvista's widget).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "static":
        import io

        from IPython.display import Image
        from PIL import Image as PILImage

        buf = io.BytesIO()
        PILImage.fromarray(screenshot(plotter)).save(buf, format="PNG")
        return Image(data=buf.getvalue(), format="png")
    _no_wasm_download()
    return plotter.show(jupyter_backend=backend, return_viewer=backend != "none", **kwargs)
