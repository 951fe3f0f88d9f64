"""The epipolar uncertainty bands of the app (no widgets).

:class:`Bands` draws the 95 % band (:func:`explorer.epipolar_band`) around the epipolar
line of the hovered or selected point, from the analytic covariance of the current F
(:func:`explorer.covariance_analytic` on its inliers, computed once per result) or, when
chosen, its Monte Carlo covariance (:func:`explorer.covariance_monte_carlo`, a job with
progress and Cancel, kept per result). It draws as a layer of the canvas overlay
(:meth:`explorer.app.controller.Controller.attach_layer`).
"""

from __future__ import annotations

import numpy as np
import traitlets

import explorer
from explorer.app import overlay as ov
from explorer.failure import EstimationFailure

BAND_RGB = {"hover": ov.HOVER_RGB, "selected": ov.SELECTED_RGB}
COVARIANCE_SOURCES = ("analytic", "monte_carlo")  # of the bands' covariance of F
MC_JOB = "Monte Carlo covariance"
#: Band polylines kept per covariance (:meth:`Bands.polylines`).
POLYLINE_CACHE = 16


class Bands(traitlets.HasTraits):
    """The uncertainty band of the epipolar line of the hovered point (and of the selected
    match's two points) by the current F. Traits: ``enabled``, ``confidence``, ``source``
    (the covariance of F: one of :data:`COVARIANCE_SOURCES`), ``n_trials`` (of the Monte
    Carlo covariance), ``drawn`` (bands in the last overlay, for tests), ``status`` (which
    covariance the bands use, or why there is none).

    The analytic covariance (:func:`explorer.covariance_analytic`) is computed once per
    result. The Monte Carlo one (:func:`explorer.covariance_monte_carlo` of the current
    method on the result's inliers) runs as a job of ``jobs`` (progress, Cancel), started by
    :meth:`compute_monte_carlo` (and when ``source`` becomes ``"monte_carlo"``, or the result
    changes while it is); it is kept for its result and trials, and until it is there (or
    when it was cancelled or failed) the bands use the analytic one, as ``status`` says.
    ``on_change()`` is called when it arrives (the panel redraws)."""

    enabled = traitlets.Bool(True)
    confidence = traitlets.Float(0.95)
    source = traitlets.Enum(COVARIANCE_SOURCES, default_value="analytic")
    n_trials = traitlets.Int(100)
    drawn = traitlets.Int(0)
    status = traitlets.Unicode("")

    def __init__(self, controller, jobs=None, on_change=None, **kwargs):
        super().__init__(**kwargs)
        self.controller, self.on_change = controller, on_change
        self.jobs = jobs if jobs is not None else getattr(controller, "jobs", None)
        self._key = None
        self._cov = None
        self._note = ""
        self._mc = None  # (result, n_trials, FundamentalCovariance, method) of the last Monte Carlo run
        self._mc_note = ""  # why the bands do not use a Monte Carlo covariance
        self._rerun = False
        self._polys = (None, {})  # (covariance, {point key: polylines})
        controller.attach_layer(self.layer)
        self.observe(self._choice_changed, ["source", "n_trials"])
        controller.state.observe(self._result_changed, "result")

    def _analytic(self):
        """The analytic covariance of the current F on its inliers, once per result."""
        result = self.controller.state.result
        if self._key is result:
            return self._cov
        self._key, self._cov = result, None
        if not result or result.model_kind != "fundamental":
            self._note = "no band: estimate F first"
            return None
        _, inl = self.controller.point_residuals()
        st = self.controller.state
        if inl is None:
            self._note = "no band: the estimate no longer fits the matches"
            return None
        try:
            cov = explorer.covariance_analytic(result.F, st.x1[inl], st.x2[inl])
        except (ValueError, np.linalg.LinAlgError) as exc:
            self._note = f"no band: {exc}"
            return None
        if not np.all(np.isfinite(cov.cov_F)):
            self._note = "no band: the covariance of F is not finite"
            return None
        self._cov = cov
        self._note = f"bands from the analytic covariance of F on {int(inl.sum())} inliers"
        return cov

    def covariance(self):
        """The covariance the bands use for the current F: the Monte Carlo one when chosen
        and computed for this result, else the analytic one (None, with ``status`` saying
        why, when there is none)."""
        cov = self._analytic()
        if cov is None or self.source == "analytic":
            self.status = self._note
            return cov
        mc = self.monte_carlo()
        if mc is not None:
            self.status = f"bands from the Monte Carlo covariance of F ({mc.n_trials} trials of {self._mc[3]})"
            return mc
        self.status = f"{self._mc_note or 'no Monte Carlo covariance yet'}: {self._note}"
        return cov

    def monte_carlo(self):
        """The finished Monte Carlo covariance of the current result and ``n_trials``, or None."""
        if self._mc is not None and self._mc[0] is self.controller.state.result and self._mc[1] == self.n_trials:
            return self._mc[2]
        return None

    def _choice_changed(self, _change=None) -> None:
        if self.source == "monte_carlo":
            self.compute_monte_carlo()
        self._redraw()

    def _result_changed(self, _change=None) -> None:
        if self.source == "monte_carlo":  # the controller redraws the new result itself
            self.compute_monte_carlo()

    def _redraw(self) -> None:
        if self.on_change is not None:
            self.on_change()

    def compute_monte_carlo(self) -> bool:
        """Start the Monte Carlo covariance of the current F (the current method re-run on
        ``n_trials`` noisy copies of its inliers) as a job; False, with the reason in
        ``status``, when it cannot start (or is not needed: already computed)."""
        if self.monte_carlo() is not None:
            return False
        st = self.controller.state
        if self._analytic() is None:
            self._mc_note = ""
            self.status = self._note
            return False
        jobs = self.jobs
        if jobs is None:
            self._mc_note = "no Monte Carlo covariance (no job runner)"
            self.status = f"{self._mc_note}: {self._note}"
            return False
        if jobs.running:
            if jobs.name == MC_JOB:  # for an older result or trial count: stop it, start again after
                self._rerun = True
                jobs.cancel()
                return True
            self._mc_note = f"Monte Carlo covariance waits ({jobs.message}), press Compute"
            self.status = f"{self._mc_note}: {self._note}"
            return False
        result, n_trials = st.result, int(self.n_trials)
        _, inl = self.controller.point_residuals()
        x1, x2 = st.x1[inl], st.x2[inl]
        method, options = st.method, dict(st.options)
        self._rerun = False

        def estimator(a, b):
            return explorer.estimate_fundamental(a, b, method, rng=0, **options).F

        def work(progress, cancel):
            return explorer.covariance_monte_carlo(
                result.F, x1, x2, estimator, n_trials=n_trials, rng=0, progress=progress, cancel=cancel
            )

        def done(cov):
            self._mc_finished(cov, result, n_trials, method)

        if not jobs.start(MC_JOB, work, done):
            self._mc_note = f"Monte Carlo covariance did not start ({jobs.message})"
            self.status = f"{self._mc_note}: {self._note}"
            return False
        self._mc_note = f"Monte Carlo covariance running ({n_trials} trials of {method})"
        self.status = f"{self._mc_note}: {self._note}"
        return True

    def _mc_finished(self, cov, result, n_trials, method) -> None:
        if self._rerun:
            self._rerun = False
            self.compute_monte_carlo()
            return
        if isinstance(cov, EstimationFailure) or not np.all(np.isfinite(cov.cov_F)):
            why = cov.reason if isinstance(cov, EstimationFailure) else "not finite"
            self._mc_note = f"Monte Carlo covariance stopped ({why}), the analytic one is used"
        else:
            self._mc, self._mc_note = (result, n_trials, cov, method), ""
        self.covariance()  # the status
        self._redraw()

    def band(self, side: int, x: float, y: float):
        """The :class:`~explorer.geometry.fundamental.uncertainty.EpipolarBand` in the other
        image of pixel (x, y) of image ``side``, or None."""
        cov = self.covariance()
        if cov is None:
            return None
        return explorer.epipolar_band(cov.F, cov.cov_F, (x, y), from_image=int(side), confidence=self.confidence)

    def polylines(self, side: int, x: float, y: float, n: int = 120) -> list:
        """The band's two boundaries in the other image, clipped to it: (n', 2) arrays with
        NaN where a boundary leaves the image (an empty list without a band). Kept for the
        last :data:`POLYLINE_CACHE` points of the same covariance and confidence: every
        overlay (a click, a hover) draws the selected match's bands again, ~1.7 ms each."""
        cov = self.covariance()
        if cov is None:
            return []
        key = (side, x, y, n, self.confidence, tuple(self.controller.state.image_sizes[2 - side]))
        if self._polys[0] is not cov:
            self._polys = (cov, {})
        cache = self._polys[1]
        if key not in cache:
            if len(cache) >= POLYLINE_CACHE:
                cache.pop(next(iter(cache)))
            cache[key] = self._clipped(cov, side, x, y, n)
        return cache[key]

    def _clipped(self, cov, side, x, y, n):
        b = explorer.epipolar_band(cov.F, cov.cov_F, (x, y), from_image=int(side), confidence=self.confidence)
        w, h = self.controller.state.image_sizes[2 - side]
        out = []
        for q in b.boundary((w, h), n=n):
            inside = (q[:, 0] >= -0.5) & (q[:, 0] <= w - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= h - 0.5)
            if inside.sum() > 1:
                out.append(np.where(inside[:, None], q, np.nan))
        return out

    def layer(self, _controller=None) -> dict:
        """The canvas rows (``band_lines``) of the bands of the hovered and the selected points; none when off."""
        st = self.controller.state
        points = []
        if st.hover is not None:
            points.append((st.hover, BAND_RGB["hover"]))
        sel = st.selection
        if sel is not None and sel[0] == "match" and 0 <= sel[1] < st.n_matches:
            i = sel[1]
            points += [((1, *st.x1[i]), BAND_RGB["selected"]), ((2, *st.x2[i]), BAND_RGB["selected"])]
        rows, drawn = [], 0
        if self.enabled:
            for (side, x, y), rgb in points:
                polys = self.polylines(int(side), float(x), float(y))
                if polys:
                    drawn += 1
                    rows.append(ov.polyline_rows(3 - int(side), polys, rgb, ov.DASHED))
        self.drawn = drawn
        return {"band_lines": np.vstack(rows)} if rows else {}
