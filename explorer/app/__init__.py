"""The JupyterLab app: ``ExplorerApp("corridor")`` in a notebook cell (see docs/app.md).

Layers: :mod:`explorer.app.state` (evented state, no widgets), :mod:`explorer.app.controller`
(actions calling the package), :mod:`explorer.app.canvas` (the two-image anywidget) and
:mod:`explorer.app.panels` (thin ipywidgets). ``explorer.app.launch.lab()`` starts JupyterLab
on the app's notebook.
"""

from __future__ import annotations

import ipywidgets as w

from explorer.app.bands import Bands
from explorer.app.controller import Controller
from explorer.app.drop import DropZone
from explorer.app.inspector import MatchInspector
from explorer.app.inspector_panel import InspectorPanel, canvas_focus
from explorer.app.job_bar import JobBar
from explorer.app.jobs import JobRunner
from explorer.app.panels import CanvasPanel, EditPanel, EstimatorPanel, MatchPanel, StatusLine, with_class
from explorer.app.planes import PlanesController
from explorer.app.planes_panel import PlanesPanel
from explorer.app.state import AppState

CONTROLS_HEIGHT = "calc(100vh - 200px)"  # the controls' column scrolls on its own below this
# side by side when the images get at least IMAGES_WIDTH and the controls CONTROLS_WIDTH (the
# images take most of the rest); in a narrower notebook the controls wrap below the images
IMAGES_WIDTH, CONTROLS_WIDTH = "720px", "400px"


def collapsible(title: str, panel, *, open_: bool = True) -> w.Accordion:
    """``panel`` in an Accordion of its own titled ``title`` (open unless ``open_`` is False),
    so that each panel opens and closes independently."""
    acc = w.Accordion(children=[panel], titles=(title,), selected_index=0 if open_ else None)
    panel.layout.margin = "0"
    return with_class(acc, "ex-collapsible")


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
        # the views of the later steps, one tab each: (title, panel) pairs
        views = []
        # every view is given its controllers (no panel builds its own)
        refresh = self.canvas_panel.refresh
        self.planes = PlanesController(self.controller, self.jobs, on_change=refresh)
        self.bands = Bands(self.controller, self.jobs, on_change=refresh)
        self.planes_panel = PlanesPanel(self.planes, self.bands, self.canvas_panel.options_row)
        views.append(("Planes", self.planes_panel))  # plane growing replayed, epipolar bands
        views += self._geometry_views()  # 3D, Compare, Export (explorer.app.scene3d, compare)
        self.views = w.Tab(children=[p for _, p in views])
        for i, (title, _) in enumerate(views):
            self.views.set_title(i, title)
        self.views.add_class("ex-views")
        self.inspector = MatchInspector(self.controller, focus=canvas_focus(self.canvas))
        self.inspector_panel = InspectorPanel(self.inspector)
        self.drop_zone = DropZone(self.controller)  # two images dropped here open as an own pair
        super().__init__(self._layout())
        self.add_class("ex-app")

    def _layout(self) -> list:
        """The images, the planes playback, the status and the job bar in one column, the
        controls in collapsible panels in a column beside it that scrolls on its own (at most
        the window's height), so the images stay in view while the controls are worked (in a
        notebook too narrow for both, the controls wrap below the images); the views (Planes,
        3D, Compare, Export) below."""
        images = w.VBox(
            [self.canvas_panel, self.planes_panel.player, self.status_line, self.job_bar, self.drop_zone],
            layout=w.Layout(flex=f"3 1 {IMAGES_WIDTH}", min_width="0"),
        )
        self.controls = with_class(
            w.VBox(
                [
                    collapsible("Edit", self.edit_panel),
                    collapsible("Estimator", self.estimator_panel),
                    collapsible("Auto-match", self.match_panel),
                    collapsible("Match inspector", self.inspector_panel),
                ],
                layout=w.Layout(flex=f"1 0 {CONTROLS_WIDTH}", max_height=CONTROLS_HEIGHT, overflow="auto"),
            ),
            "ex-controls",
        )
        with_class(images, "ex-images")
        row = w.Layout(align_items="flex-start", flex_flow="row wrap")
        top = with_class(w.HBox([images, self.controls], layout=row), "ex-workspace")
        return [top, self.views]

    @property
    def growth(self):
        """The planes view's last growth (:class:`~explorer.planar.growth_result.PlaneGrowth`),
        or None; the 3D view reads it (:func:`explorer.app.scene3d.planes_growth`)."""
        return self.planes.growth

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
