"""The planes view (thin ipywidgets over :mod:`explorer.app.planes`): Grow planes, the
playback of the Kalman hypothesize-and-verify (``player``: its buttons, the timeline marked
by plane and the event text, which the app places under the images), the list of found
planes, the prior; and the epipolar-band checkbox and its covariance (analytic or Monte Carlo, with its trials),
placed beside the canvas's own options."""

from __future__ import annotations

import html

import ipywidgets as w

from explorer.app.bands import Bands
from explorer.app.panels import button, with_class
from explorer.app.planes import STEP_KINDS, PlanesController

SPEEDS = [("1 step/s", 1.0), ("5 steps/s", 5.0), ("20 steps/s", 20.0), ("100 steps/s", 100.0), ("500 steps/s", 500.0)]
SPEEDS += [("2000 steps/s", 2000.0)]
BAND_SOURCES = [("analytic", "analytic"), ("Monte Carlo", "monte_carlo")]
LEGEND = (
    '<span style="color:#666;font-size:12px">discs: finished planes, each in its colour &middot; '
    "star: the hypothesis' seed &middot; rings: its support &middot; red x: candidates its last pass "
    "rejected &middot; white diamond: the match of this event &middot; image 2: cyan squares, the "
    "predictions H x1, joined to the observed match, in the filter's Mahalanobis gates at the start of "
    "the pass (orange: eq. 28, the state's and the pixel noise)</span>"
)


def _swatch(rgb) -> str:
    if rgb is None:
        return ""
    r, g, b = (int(255 * c) for c in rgb)
    return f'<span style="display:inline-block;width:12px;height:12px;background:rgb({r},{g},{b})"></span>'


def planes_html(rows) -> str:
    """The found planes as an HTML table (``.ex-planes-table``, one ``tr[data-label]`` each)."""
    if not rows:
        return '<div class="ex-planes-table" data-planes="0">no planes yet</div>'
    e = html.escape
    body = "".join(
        f'<tr data-label="{r["label"]}"><td>{_swatch(r["rgb"])} {r["label"] or ""}</td>'
        f"<td>{r['size'] or ''}</td><td>{e(r['verdict'])}</td></tr>"
        for r in rows
    )
    n = sum(1 for r in rows if r["label"])
    return (
        f'<table class="ex-planes-table" data-planes="{n}" style="font-size:12px">'
        f"<tr><th>plane</th><th>matches</th><th>pruning (section 5) / motion (section 6)</th></tr>{body}</table>"
    )


def timeline_html(marks, k: int, n: int) -> str:
    """The history as a bar (``.ex-timeline[data-k][data-n][data-marks]``): each plane's growth
    as a span in its colour (``.ex-mark[data-label][data-start]``, from its hypothesis to its
    candidate), a tick where it was accepted, and the cursor at step ``k`` of ``n``."""
    scale = 100.0 / max(n, 1)
    parts = []
    for m in marks:
        r, g, b = (int(255 * c) for c in m["rgb"])
        left, width = m["start"] * scale, max((m["grown"] - m["start"]) * scale, 0.4)
        tip = f"plane {m['label']}: grown from step {m['start']} to {m['grown']}, accepted at {m['accepted']}"
        parts.append(
            f'<span class="ex-mark" data-label="{m["label"]}" data-start="{m["start"]}" title="{tip}" '
            f'style="position:absolute;top:0;bottom:0;left:{left:.3f}%;width:{width:.3f}%;background:rgb({r},{g},{b})">'
            "</span>"
            f'<span style="position:absolute;top:0;bottom:0;left:{m["accepted"] * scale:.3f}%;width:2px;'
            f'background:rgb({r},{g},{b});border-left:1px solid #333"></span>'
        )
    parts.append(
        f'<span class="ex-cursor" style="position:absolute;top:-2px;bottom:-2px;left:{k * scale:.3f}%;width:2px;'
        'background:#d03050"></span>'
    )
    return (
        f'<div class="ex-timeline" data-k="{k}" data-n="{n}" data-marks="{len(marks)}" title="planes along the history"'
        ' style="position:relative;height:12px;margin:2px 0 4px 0;background:#e8e8e8;border-radius:2px">'
        + "".join(parts)
        + "</div>"
    )


class PlanesPanel(w.VBox):
    """The planes tab: a thin view of its controllers, given as every view of the app is
    given its own (issue 14: one way for all) — ``planes`` (:class:`PlanesController`) and
    ``bands`` (:class:`Bands`); ``options_row``: the canvas panel's row where the bands'
    toggle goes (None: in the tab)."""

    def __init__(self, planes: PlanesController, bands: Bands, options_row=None):
        c = planes.controller
        self.planes = pl = planes
        self.bands = bands
        self._build_growing(pl)
        self._build_prior(pl)
        self._build_player(pl)
        self.table = with_class(w.HTML(planes_html([])), "ex-planes-list")
        self.message = with_class(w.HTML(), "ex-planes-status")
        self._build_bands(options_row)
        super().__init__(self._rows())
        self.add_class("ex-planes-panel")
        self._syncing = False
        self._link_options(pl)
        self._observe(pl, c.state)
        self._show_prior()
        self._show_step()

    # -- builders (called once, by __init__)
    def _build_growing(self, pl):
        """The growth's options: noise marginalised, sigma, min support, hypotheses; the
        Grow planes button (``self.grow_button``)."""
        self.sigma = with_class(
            w.BoundedFloatText(value=pl.sigma, min=0.01, max=50, step=0.1, description="sigma (px)"), "ex-grow-sigma"
        )
        self.min_support = with_class(
            w.BoundedIntText(value=pl.min_support, min=4, max=100000, description="min support"), "ex-grow-min-support"
        )
        self.hypotheses = with_class(
            w.BoundedIntText(value=pl.hypotheses, min=1, max=10000, description="hypotheses"), "ex-grow-hypotheses"
        )
        self.marginalise = with_class(
            w.Checkbox(value=pl.marginalise, description="noise marginalised", indent=False), "ex-grow-marginalise"
        )
        self.marginalise.layout.width = "150px"
        for box in (self.sigma, self.min_support, self.hypotheses):
            box.layout.width = "190px"
        self.grow_button = button("Grow planes", "ex-grow", self._grow, "explorer.grow_planes on the current matches")

    def _build_prior(self, pl):
        """The vertical-axis prior: its checkbox, eps, angle variance and note."""
        self.use_prior = with_class(w.Checkbox(description="vertical rotation axis prior", indent=False), "ex-prior")
        self.prior_eps = with_class(w.FloatText(value=pl.prior_eps, description="eps (rad²)"), "ex-prior-eps")
        self.prior_angle = with_class(w.FloatText(value=pl.prior_angle_var, description="angle var"), "ex-prior-angle")
        for box in (self.prior_eps, self.prior_angle):
            box.layout.width = "190px"
        self.prior_note = with_class(w.HTML(), "ex-prior-note")

    def _build_player(self, pl):
        """The playback (``self.player``, which the app places under the images): its
        buttons, step kind and speed, the event slider, the timeline and the event text."""
        self.play = with_class(
            w.ToggleButton(description="Play", icon="play", layout=w.Layout(width="90px")), "ex-play"
        )
        self.play.observe(self._play, "value")
        start = button("|<", "ex-start", pl.to_start, "the start")
        prev_plane = button("< plane", "ex-prev-plane", pl.previous_plane, "the start of the previous plane")
        next_plane = button("plane >", "ex-next-plane", pl.next_plane, "the start of the next plane")
        back = button("< Back", "ex-back", pl.back, "one step back")
        step = button("Step >", "ex-step", pl.step, "one step forward")
        end = button(">|", "ex-end", pl.to_end, "the end")
        self.step_by = with_class(w.Dropdown(options=STEP_KINDS, value=pl.step_by, description="step by"), "ex-step-by")
        self.speed = with_class(w.Dropdown(options=SPEEDS, value=pl.speed, description="speed"), "ex-speed")
        for box in (self.step_by, self.speed):
            box.layout.width = "200px"
        self.show = with_class(
            w.Checkbox(value=pl.show, description="show on the images", indent=False), "ex-show-planes"
        )
        self.slider = with_class(
            w.IntSlider(
                value=0, min=0, max=0, description="event", layout=w.Layout(width="95%"), continuous_update=True
            ),
            "ex-event-slider",
        )
        self.event = with_class(w.HTML(), "ex-event")
        self.timeline = with_class(w.HTML(timeline_html([], 0, 0), layout=w.Layout(width="95%")), "ex-timeline-box")
        buttons = [
            self.grow_button,
            start,
            prev_plane,
            back,
            self.play,
            step,
            next_plane,
            end,
            self.step_by,
            self.speed,
        ]
        self.player = with_class(
            w.VBox([w.HBox(buttons, layout=w.Layout(flex_flow="row wrap")), self.slider, self.timeline, self.event]),
            "ex-player",
        )

    def _build_bands(self, row):
        """The epipolar band's checkbox, covariance source, trials, Compute and status, put
        first in the canvas's options ``row`` (an HBox, or None)."""
        self.band_box = with_class(
            w.Checkbox(value=self.bands.enabled, description="95 % uncertainty band", indent=False), "ex-bands"
        )
        self.band_box.observe(self._bands, "value")
        self.band_source = with_class(
            w.Dropdown(options=BAND_SOURCES, value=self.bands.source, description="covariance"), "ex-band-covariance"
        )
        self.band_trials = with_class(
            w.BoundedIntText(value=self.bands.n_trials, min=2, max=100000, description="trials"), "ex-band-trials"
        )
        for box, width in ((self.band_source, "190px"), (self.band_trials, "120px")):
            box.layout.width, box.style.description_width = width, "initial"
        self.band_source.observe(lambda ch: setattr(self.bands, "source", ch.new), "value")
        self.band_trials.observe(lambda ch: setattr(self.bands, "n_trials", int(ch.new)), "value")
        compute = button(
            "Compute", "ex-band-compute", self.bands.compute_monte_carlo, "the Monte Carlo covariance of this F (a job)"
        )
        self.band_status = with_class(w.HTML(), "ex-bands-status")
        self.bands.observe(self._show_band_status, "status")
        if row is not None:
            row.children = (self.band_box, self.band_source, self.band_trials, compute, self.band_status, *row.children)
            row.layout.flex_flow = "row wrap"

    def _rows(self) -> list:
        """The panel's own rows: the growth's options, the prior, the legend, status and table."""
        return [
            w.HBox(
                [self.marginalise, self.sigma, self.min_support, self.hypotheses, self.show],
                layout=w.Layout(flex_flow="row wrap"),
            ),
            w.HBox([self.use_prior, self.prior_eps, self.prior_angle], layout=w.Layout(flex_flow="row wrap")),
            self.prior_note,
            w.HTML(LEGEND),
            self.message,
            self.table,
        ]

    def _link_options(self, pl):
        """Each option widget sets its trait of the planes controller ``pl``."""
        for widget, name in (
            (self.marginalise, "marginalise"),
            (self.sigma, "sigma"),
            (self.min_support, "min_support"),
            (self.hypotheses, "hypotheses"),
            (self.use_prior, "use_prior"),
            (self.prior_eps, "prior_eps"),
            (self.prior_angle, "prior_angle_var"),
            (self.step_by, "step_by"),
            (self.speed, "speed"),
            (self.show, "show"),
        ):
            widget.observe(lambda ch, name=name: setattr(pl, name, ch.new), "value")
        self.sigma.disabled = pl.marginalise  # a forced sigma only when not marginalised
        self.marginalise.observe(lambda ch: setattr(self.sigma, "disabled", ch.new), "value")

    def _observe(self, pl, state):
        """The views follow the planes controller ``pl`` and the app's ``state`` (intrinsics, pair)."""
        self.slider.observe(self._slider, "value")
        pl.observe(self._show_step, ["k", "n_events", "growth"])
        pl.observe(self._show_status, "status")
        pl.observe(self._show_playing, "playing")
        pl.observe(self._show_table, "growth")
        state.observe(self._show_prior, ["K1", "K2", "pair_name"])

    def _grow(self):
        self.planes.grow()

    def _play(self, change):
        if self._syncing:
            return
        if change.new:
            if not self.planes.play():
                self._show_playing()
        else:
            self.planes.pause()

    def _show_band_status(self, _change=None):
        self.band_status.value = f'<span style="color:#666;font-size:12px">{html.escape(self.bands.status)}</span>'

    def _bands(self, change):
        self.bands.enabled = bool(change.new)
        if self.bands.on_change is not None:
            self.bands.on_change()  # the canvas redraws with or without the bands

    def _slider(self, change):
        if not self._syncing:
            self.planes.seek(change.new)

    def _show_step(self, _change=None):
        pl = self.planes
        self._syncing = True
        try:
            self.slider.max = max(pl.n_events, 0)
            self.slider.value = pl.k
        finally:
            self._syncing = False
        self.event.value = (
            f'<div class="ex-event-text" data-k="{pl.k}" data-n="{pl.n_events}">{html.escape(pl.describe())}</div>'
        )
        self.timeline.value = timeline_html(pl.plane_marks(), pl.k, pl.n_events)

    def _show_status(self, _change=None):
        self.message.value = f'<span class="ex-planes-message">{html.escape(self.planes.status)}</span>'

    def _show_playing(self, _change=None):
        self._syncing = True
        try:
            self.play.value = self.planes.playing
            self.play.description = "Pause" if self.planes.playing else "Play"
            self.play.icon = "pause" if self.planes.playing else "play"
        finally:
            self._syncing = False

    def _show_table(self, _change=None):
        self.table.value = planes_html(self.planes.planes_table())

    def _show_prior(self, _change=None):
        ok = self.planes.has_intrinsics
        self.use_prior.disabled = not ok
        if not ok:
            self.use_prior.value = False
        note = html.escape(self.planes.prior_note())
        self.prior_note.value = f'<span style="color:#666;font-size:12px" data-available="{int(ok)}">{note}</span>'
