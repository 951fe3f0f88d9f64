"""The JupyterLab app: ``ExplorerApp("corridor")`` in a notebook cell (see docs/app.md).

Layers: :mod:`explorer.app.state` (evented state, no widgets), :mod:`explorer.app.controller`
(actions calling the package), :mod:`explorer.app.canvas` (the two-image anywidget) and
:mod:`explorer.app.panels` (thin ipywidgets). ``explorer.app.launch.lab()`` starts JupyterLab
on the app's notebook.
"""

from __future__ import annotations

import ipywidgets as w

from explorer.app.controller import Controller
from explorer.app.drop import DropZone
from explorer.app.job_bar import JobBar
from explorer.app.jobs import JobRunner
from explorer.app.panels import CanvasPanel, EditPanel, EstimatorPanel, MatchPanel, StatusLine
from explorer.app.planes_panel import PlanesPanel
from explorer.app.state import AppState


class ExplorerApp(w.VBox):
    """The explorer app on a pair: a bundled pair's name, a pair folder or two image paths.

    session_path : the file Save as and Open use when no path is typed (edits autosave to
    the pair's own folder of the session store, ``$EXPLORER_SESSION_DIR`` or
    ``~/.explorer/sessions``, with a history of versions; see docs/app.md);
    autosave : False to neither restore nor autosave; max_size : the longer side of the
    shown images in pixels (larger ones are downscaled, coordinates with them).

    Attributes: ``state`` (:class:`AppState`), ``controller`` (:class:`Controller`),
    ``canvas`` (:class:`explorer.app.canvas.PairCanvas`), ``jobs`` (the
    :class:`~explorer.app.jobs.JobRunner` of long work, shown by ``job_bar``), the panels and
    ``views`` (a Tab of the planes, 3D, comparison and export views).
    """

    def __init__(self, pair="corridor", *, session_path=None, autosave: bool = True, max_size: int = 1024):
        self.state = AppState()
        self.controller = Controller(self.state, session_path=session_path, autosave=autosave, max_size=max_size)
        self.controller.load_pair(pair)
        self.canvas_panel = CanvasPanel(self.controller)
        self.canvas = self.canvas_panel.canvas
        self.estimator_panel = EstimatorPanel(self.controller)
        self.match_panel = MatchPanel(self.controller)
        self.edit_panel = EditPanel(self.controller)
        self.status_line = StatusLine(self.state)
        self.jobs = JobRunner()  # long work (estimates, plane growing, reconstruction, comparisons): progress + cancel
        self.controller.jobs = self.jobs
        self.job_bar = JobBar(self.jobs)
        box = w.Layout(border="1px solid #ddd", padding="6px", margin="2px")
        for p in (self.edit_panel, self.estimator_panel, self.match_panel):
            p.layout = box
        self.estimator_panel.layout.width = "440px"
        panels = w.HBox(
            [self.edit_panel, self.estimator_panel, self.match_panel], layout=w.Layout(flex_flow="row wrap")
        )
        # the views of the later steps, one tab each: (title, panel) pairs
        views = []
        views.append(("Planes", PlanesPanel(self)))  # plane growing replayed, epipolar bands
        views += self._geometry_views()  # 3D, Compare, Export (explorer.app.scene3d, compare)
        self.views = w.Tab(children=[p for _, p in views])
        for i, (title, _) in enumerate(views):
            self.views.set_title(i, title)
        self.views.add_class("ex-views")
        super().__init__(
            [self.canvas_panel, self.status_line, DropZone(self.controller), panels, self.job_bar, self.views]
        )
        self.add_class("ex-app")

    def _geometry_views(self) -> list:
        """The 3D, comparison and export views: ``scene3d`` and ``comparison`` (controllers)."""
        from explorer.app.compare import MethodComparison
        from explorer.app.compare_panel import ComparePanel
        from explorer.app.export_panel import ExportPanel
        from explorer.app.scene3d import Scene3D, planes_growth
        from explorer.app.view3d_panel import View3DPanel

        self.scene3d = Scene3D(self.controller, self.jobs, growth=lambda: planes_growth(self))
        self.comparison = MethodComparison(self.controller, self.jobs)
        self.view3d_panel, self.export_panel = View3DPanel(self.scene3d), ExportPanel(self.scene3d)
        self.compare_panel = ComparePanel(self.comparison)
        return [("3D", self.view3d_panel), ("Compare", self.compare_panel), ("Export", self.export_panel)]


__all__ = ["AppState", "Controller", "ExplorerApp"]
