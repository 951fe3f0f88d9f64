"""The 3D view of the app: a thin ipywidgets view of :class:`explorer.app.scene3d.Scene3D`.

Reconstruct (a job of the app's runner: progress and Cancel in the job bar), the frame
(metric / projective / side by side), ellipsoids and textures on or off, the interactive
vtk.js page in an iframe or a static image, and the gallery of the eight candidates of a plane
with their verdicts. CSS classes: ``ex-3d-panel``, ``ex-reconstruct``, ``ex-3d-mode``,
``ex-3d-display``, ``ex-3d-ellipsoids``, ``ex-3d-textures``, ``ex-3d-status``, ``ex-3d-view``
(its iframe ``ex-3d-iframe``), ``ex-3d-image``, ``ex-plane``, ``ex-gallery-show``,
``ex-gallery-image``, ``ex-gallery-verdicts``, ``ex-gallery-status``.
"""

from __future__ import annotations

import html

import ipywidgets as w

from explorer.app.panels import button, observe, with_class
from explorer.app.scene3d import DISPLAYS, MODES, SIDE_WINDOW, WINDOW, iframe_html

VERDICT_COLOURS = {"chosen": "#b8860b", "kept": "#23a050", "rejected": "#888"}


def verdicts_html(verdicts) -> str:
    """The candidates' verdicts as a small table (one row per candidate)."""
    rows = "".join(
        f'<tr class="ex-verdict" data-verdict="{html.escape(v["verdict"])}">'
        f"<td>{html.escape(v['label'])}</td>"
        f'<td style="color:{VERDICT_COLOURS.get(v["verdict"], "#000")}"><b>{html.escape(v["verdict"])}</b></td>'
        f"<td>{html.escape(v['reason'])}</td></tr>"
        for v in verdicts
    )
    return f'<table class="ex-verdicts" style="font-size:12px">{rows}</table>' if rows else ""


class View3DPanel(w.VBox):
    """The 3D view of a :class:`~explorer.app.scene3d.Scene3D`."""

    def __init__(self, scene):
        self.scene = scene
        st = scene.state  # errors of the callbacks go to this app's log
        go = button("Reconstruct", "ex-reconstruct", scene.reconstruct, "triangulate the inliers of the current F", st)
        go.layout.width, go.button_style = "130px", "primary"
        self._settings(scene)
        self.status = with_class(w.HTML(), "ex-3d-status")
        self.view = with_class(w.HTML(), "ex-3d-view")
        self.image = with_class(w.Image(format="png", layout=w.Layout(max_width="100%")), "ex-3d-image")
        show = self._gallery_controls(st)
        super().__init__(
            [
                w.HBox([go, self.mode, self.display], layout=w.Layout(flex_flow="row wrap")),
                w.HBox([self.ellipsoids, self.textures]),
                self.status,
                self.view,
                self.image,
                w.HTML("<b>The eight (R, t/d, n) candidates of a plane</b> (Faugeras &amp; Lustman, section 4)"),
                w.HBox([self.plane, show, self.angle]),
                self.gallery_status,
                self.gallery_image,
                self.verdicts,
            ]
        )
        with_class(self, "ex-3d-panel")
        self._observe(scene, st)

    def _settings(self, scene) -> None:
        """The frame, display, ellipsoids and textures controls, linked to the scene's traits."""
        self.mode = with_class(w.ToggleButtons(options=MODES, value=scene.mode), "ex-3d-mode")
        self.display = with_class(w.ToggleButtons(options=DISPLAYS, value=scene.display), "ex-3d-display")
        self.ellipsoids = with_class(
            w.Checkbox(value=scene.ellipsoids, description="ellipsoids", indent=False), "ex-3d-ellipsoids"
        )
        self.textures = with_class(
            w.Checkbox(value=scene.textures, description="textures", indent=False), "ex-3d-textures"
        )
        for widget, name in ((self.mode, "mode"), (self.display, "display")):
            widget.style.button_width = "105px"
            w.link((widget, "value"), (scene, name))
        for widget, name in ((self.ellipsoids, "ellipsoids"), (self.textures, "textures")):
            w.link((widget, "value"), (scene, name))

    def _gallery_controls(self, st):
        """The candidates' gallery: plane list, known angle, image, verdicts; returns its Show button."""
        self.plane = with_class(w.Dropdown(description="plane", options=[]), "ex-plane")
        show = button("Show candidates", "ex-gallery-show", self._gallery, "", st)
        self.angle = with_class(
            w.Text(
                placeholder="e.g. 90",
                description="known angle",
                tooltip="the angle in space (degrees) of the first two segment matches, on the plane (section 6)",
            ),
            "ex-known-angle",
        )
        observe(self.angle, self._angle_changed, "value", "Known angle", st)
        self.gallery_status = with_class(w.HTML(), "ex-gallery-status")
        self.gallery_image = with_class(w.Image(format="png", layout=w.Layout(max_width="100%")), "ex-gallery-image")
        self.verdicts = with_class(w.HTML(), "ex-gallery-verdicts")
        return show

    def _observe(self, scene, st) -> None:
        """Redraw on the scene's and the state's changes, and draw once now."""
        observe(scene, self._show_status, "status", "3D status", st)
        observe(scene, self._show_view, ["html", "png"], "3D view", st)
        observe(scene, self._show_gallery, ["gallery_png", "verdicts", "gallery_status"], "Candidates", st)
        observe(scene, self._choices, "recon", "Plane list", st)
        observe(st, self._choices, ["result", "model"], "Plane list", st)
        self._show_status()
        self._show_view()
        self._show_gallery()  # hides the empty image (a broken-image icon otherwise)
        self._choices()

    def _angle_changed(self, change):
        text = change["new"].strip()
        try:
            self.scene.known_angle_deg = float(text) if text else None
        except ValueError:
            self.scene.gallery_status = f"known angle: not a number of degrees: {text!r}"

    def _show_status(self, _change=None):
        self.status.value = f'<div class="ex-3d-status-text">{html.escape(self.scene.status)}</div>'

    def _show_view(self, _change=None):
        s = self.scene
        height = (SIDE_WINDOW if s.mode == "side by side" else WINDOW)[1]
        self.view.value = iframe_html(s.html, height) if s.html else ""
        self.view.layout.display = "" if s.html else "none"
        self.image.value = s.png
        self.image.layout.display = "" if s.png else "none"

    def _choices(self, _change=None):
        opts = self.scene.plane_choices()
        self.plane.options = opts
        if opts and self.plane.value is None:
            self.plane.value = opts[0][1]

    def _gallery(self):
        self._choices()  # the planes view may have grown planes since
        self.scene.gallery(self.plane.value)

    def _show_gallery(self, _change=None):
        s = self.scene
        self.gallery_status.value = f'<div class="ex-gallery-status-text">{html.escape(s.gallery_status)}</div>'
        self.gallery_image.value = s.gallery_png
        self.gallery_image.layout.display = "" if s.gallery_png else "none"
        self.verdicts.value = verdicts_html(s.verdicts)
