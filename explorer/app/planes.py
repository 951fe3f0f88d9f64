"""The planes view's controller (no widgets): plane growing run and replayed.

:class:`PlanesController` runs :func:`explorer.planar.group_planes` (grouping mode of
:func:`explorer.grow_planes`, on a :class:`~explorer.planar.GrowthOptions`) on the app's matches through
the app's :class:`~explorer.app.jobs.JobRunner` (progress, cancel, the UI never waits),
then replays its event history (:meth:`explorer.planar.growing.PlaneGrowth.replay`): seek,
step forward and back (by event, pass, hypothesis or plane), play and pause on a timer of
the kernel's event loop. Its :meth:`PlanesController.layer` gives the canvas what the step
shows (:mod:`explorer.app.overlay` rows): every finished plane's matches in its colour, the
current hypothesis' seed and support, the candidates its latest pass rejected, the
predictions H x1 in image 2 with their Mahalanobis gates, and a caption.

It draws as a layer of the canvas overlay (:meth:`explorer.app.controller.Controller.attach_layer`);
the epipolar uncertainty bands are :class:`explorer.app.bands.Bands`.
"""

from __future__ import annotations

import numpy as np
import traitlets

from explorer.app import overlay as ov
from explorer.failure import EstimationFailure
from explorer.planar import GrowthOptions, group_planes
from explorer.planar.growth_view import current_homography, gate_polygons, growth_context, transfer

STEP_KINDS = ("event", "pass", "hypothesis", "plane")
MAX_GATES = 50  # predictions (with their gates) drawn per step: the seed, then the nearest rejected
PLAY_INTERVAL = 0.05  # s: the shortest time between two redraws while playing
SEED_RGB, REJECTED_RGB, PREDICTED_RGB, GATE_RGB = (1.0, 0.92, 0.0), (1.0, 0.15, 0.2), (0.0, 1.0, 1.0), (1.0, 0.6, 0.1)
CURRENT_RGB = (1.0, 1.0, 1.0)


def _same(a, b) -> bool:
    return a is b or (a is not None and b is not None and a.shape == b.shape and np.array_equal(a, b))


def _plane_marks(g) -> list[dict]:
    """:meth:`PlanesController.plane_marks` of the growth ``g``."""
    began, ended, marks = {}, {}, []
    for i, ev in enumerate(g.events):
        if ev.kind == "hypothesis":
            began[ev.hypothesis] = i + 1
        elif ev.kind == "candidate":
            ended[ev.hypothesis] = i + 1
        elif ev.kind == "plane":
            rgb = tuple(float(c) for c in ov.plane_rgb([ev.plane])[0])
            start = began.get(ev.hypothesis, 0)
            grown = ended.get(ev.hypothesis, i + 1)
            marks.append({"label": int(ev.plane), "rgb": rgb, "start": start, "grown": grown, "accepted": i + 1})
    return sorted(marks, key=lambda m: m["start"])


class PlanesController(traitlets.HasTraits):
    """Plane growing on the app's matches, replayed step by step.

    Traits: ``growth`` (the last :class:`~explorer.planar.growing.PlaneGrowth`, or None),
    ``k`` (events replayed, 0..``n_events``), ``playing``, ``speed`` (steps per second),
    ``step_by`` (one of :data:`STEP_KINDS`), ``show`` (draw on the canvas), the run's
    ``marginalise`` (grow_planes' default: the noise marginalised over sigma; off: ``sigma``
    forces it), ``sigma``, ``min_support``, ``hypotheses``, the prior's ``use_prior``, ``prior_eps``
    (variance of the horizontal part of the rotation vector, rad^2) and ``prior_angle_var``
    (variance of the angle about the vertical, rad^2), and ``status``.

    ``on_change()`` is called whenever what the canvas shows changes (the panel redraws).
    """

    growth = traitlets.Any(None)
    k = traitlets.Int(0)
    n_events = traitlets.Int(0)
    playing = traitlets.Bool(False)
    speed = traitlets.Float(20.0)
    step_by = traitlets.Enum(STEP_KINDS, default_value="event")
    show = traitlets.Bool(True)
    marginalise = traitlets.Bool(True)
    sigma = traitlets.Float(1.0)
    min_support = traitlets.Int(20)
    hypotheses = traitlets.Int(100)
    use_prior = traitlets.Bool(False)
    prior_eps = traitlets.Float(1e-6)
    prior_angle_var = traitlets.Float(1e-2)
    status = traitlets.Unicode("")

    def __init__(self, controller, jobs, on_change=None, **kwargs):
        super().__init__(**kwargs)
        self.controller, self.jobs = controller, jobs
        self.on_change = on_change
        self._inputs = None  # (x1, x2, sigma) the growth ran on
        self._segments = None  # (s1, s2) the growth grouped too, or None
        self._cache: tuple | None = None
        self._timer = None
        self._loop = None
        self._marks = None  # (growth, its plane_marks())
        controller.attach_layer(self.layer)
        self.observe(self._changed, ["k", "show", "growth"])

    def _changed(self, _change=None) -> None:
        if self.on_change is not None:
            self.on_change()

    # ------------------------------------------------------------------ growing
    @property
    def has_intrinsics(self) -> bool:
        """Whether the state has K1 and K2 (then the planes carry their decompositions)."""
        st = self.controller.state
        return st.K1 is not None and st.K2 is not None

    def prior_note(self) -> str:
        """Why the prior can or cannot be set, for the panel."""
        if not self.has_intrinsics:
            return (
                "a vertical rotation axis prior needs the intrinsics K1, K2 (it is a prior on "
                "K A K^-1 from the motion); this pair has none"
            )
        ref = self._reference()
        where = "the pair's reference motion (R, t) and first plane" if ref else "R = I, t = 0 (translation free)"
        return f"prior on the first plane: rotation about the camera's vertical (y), nominal motion from {where}"

    def _reference(self):
        ref = getattr(self.controller.pair, "reference", None) or {}
        if "R" in ref and "t" in ref and ref.get("planes"):
            return ref
        return None

    def prior(self):
        """The vertical rotation axis prior (section 9.1) for the first plane, a
        :class:`~explorer.kalman.homography.HomographyPrior` in pixels; ``ValueError`` with
        the reason when it cannot be built (no intrinsics)."""
        from explorer.kalman.homography import prior_from_motion, vertical_axis_covariance

        if not self.has_intrinsics:
            raise ValueError(self.prior_note())
        cov_r = vertical_axis_covariance(self.prior_eps, self.prior_angle_var, vertical=(0, 1, 0))
        ref = self._reference()
        if ref is not None:
            plane = ref["planes"][0]
            R, t, n, d, ct = ref["R"], ref["t"], plane["n"], plane["d"], 1e-4
        else:
            R, t, n, d, ct = np.eye(3), np.zeros(3), (0.0, 0.0, 1.0), 1.0, 1e-2
        return prior_from_motion(R, t, n, d, cov_r, ct * np.eye(3), ct * np.eye(3), K=self.controller.state.K1)

    def grow(self) -> bool:
        """Start plane growing on the current matches (a job of the JobRunner); False, with
        the reason in ``status``, when it cannot start."""
        st = self.controller.state
        if st.n_matches < 4:
            self.status = f"plane growing needs at least 4 matches, there are {st.n_matches}"
            return False
        try:
            prior = self.prior() if self.use_prior else None
        except ValueError as exc:
            self.status = f"no prior: {exc}"
            return False
        self.pause()
        x1, x2, sigma = st.x1, st.x2, (None if self.marginalise else float(self.sigma))
        try:
            options = GrowthOptions(
                sigma=sigma, min_support=int(self.min_support), hypotheses=int(self.hypotheses), record=True
            )
        except ValueError as exc:
            self.status = f"plane growing: {exc}"
            return False
        kw = {}
        if self.has_intrinsics:
            kw.update(K1=st.K1, K2=st.K2)
        segments = (st.s1, st.s2) if st.n_segments else None
        if segments is not None:  # grouped too: each segment match is tested against each plane (section 7)
            kw.update(lines1=st.s1, lines2=st.s2)

        def work(progress, cancel):
            return group_planes(x1, x2, prior=prior, options=options, rng=0, progress=progress, cancel=cancel, **kw)

        def done(result):
            self._segments = segments
            self._finished(result, (x1, x2, sigma), prior is not None)

        if not self.jobs.start("grow planes", work, done):
            self.status = self.jobs.message
            return False
        self.status = f"growing planes on {len(x1)} matches ..."
        return True

    def _finished(self, result, inputs, with_prior: bool) -> None:
        if isinstance(result, EstimationFailure):
            kept = "the previous growth is kept" if self.growth is not None else "no growth is shown"
            self.status = f"plane growing stopped ({result.reason}): nothing changed, {kept}"
            return
        self._inputs, self._cache = inputs, None
        self.n_events = len(result.events)
        self.growth = result
        self.k = self.n_events  # the view shows the result: the end of the history
        sizes = ", ".join(str(len(p.members)) for p in result.planes) or "none"
        prior = " with the vertical axis prior" if with_prior else ""
        lines = result.line_labels
        if lines is not None and len(lines):
            prior += f", {int((np.asarray(lines) > 0).sum())} of {len(lines)} segment matches on them"
        self.status = (
            f"{len(result.planes)} plane{'' if len(result.planes) == 1 else 's'} ({sizes} matches){prior} in "
            f"{result.elapsed:.2f} s, "
            f"{self.n_events} events, shown at the end: |< and Play, or the plane marks, to watch them grow"
        )

    @property
    def stale(self) -> bool:
        """True when the matches (or the segments it grouped) changed since the growth ran (its
        indices no longer apply)."""
        if self._inputs is None:
            return False
        st = self.controller.state
        if self._segments is not None and not (_same(st.s1, self._segments[0]) and _same(st.s2, self._segments[1])):
            return True
        return not (_same(st.x1, self._inputs[0]) and _same(st.x2, self._inputs[1]))

    # ----------------------------------------------------------------- replay
    def seek(self, k: int) -> None:
        """Show the state after the first ``k`` events (clipped to 0..n_events)."""
        self.k = int(min(max(int(k), 0), self.n_events))

    def _next(self, k: int, direction: int) -> int:
        """The step after (direction 1) or before (-1) ``k`` by ``step_by``: just after the
        next (previous) event of that kind."""
        if self.step_by == "event" or self.growth is None:
            return k + direction
        ev = self.growth.events
        kinds = {"pass": ("pass",), "hypothesis": ("hypothesis",), "plane": ("plane", "abandon")}[self.step_by]
        j = k + direction
        while 0 < j < self.n_events and ev[j - 1].kind not in kinds:
            j += direction
        return j

    def step(self, count: int = 1) -> None:
        """Forward ``count`` steps (by ``step_by``)."""
        k = self.k
        for _ in range(max(1, int(count))):
            if k >= self.n_events:
                break
            k = self._next(k, 1)
        self.seek(k)

    def back(self, count: int = 1) -> None:
        """Back ``count`` steps (by ``step_by``)."""
        k = self.k
        for _ in range(max(1, int(count))):
            if k <= 0:
                break
            k = self._next(k, -1)
        self.seek(k)

    def to_start(self) -> None:
        """Seek to the first event."""
        self.pause()
        self.seek(0)

    def to_end(self) -> None:
        """Seek to the last event (the growth's result)."""
        self.pause()
        self.seek(self.n_events)

    def play(self, loop=None) -> bool:
        """Step forward ``speed`` times a second on the event loop (the kernel's by default)
        until the end or :meth:`pause`; False (and a status) without a growth or a loop."""
        import asyncio

        from explorer.app.jobs import kernel_loop

        if self.growth is None:
            self.status = "nothing to play: Grow planes first"
            return False
        if loop is None:
            loop = kernel_loop()
            if loop is None:
                try:
                    loop = asyncio.get_running_loop()
                except RuntimeError:
                    self.status = "play needs a running event loop (a Jupyter kernel); use Step"
                    return False
        if self.k >= self.n_events:
            self.seek(0)
        self._loop, self.playing = loop, True
        self._schedule()
        return True

    def _schedule(self) -> None:
        interval = max(1.0 / max(self.speed, 1e-3), PLAY_INTERVAL)
        self._timer = self._loop.call_later(interval, self._tick)

    def _tick(self) -> None:
        self._timer = None
        if not self.playing:
            return
        interval = max(1.0 / max(self.speed, 1e-3), PLAY_INTERVAL)
        self.step(max(1, round(self.speed * interval)))
        if self.k >= self.n_events:
            self.playing = False
            self.status = "end of the history"
            return
        self._schedule()

    def pause(self) -> None:
        """Stop playing (the step shown stays)."""
        self.playing = False
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    # ------------------------------------------------------- play by plane
    def plane_marks(self) -> list[dict]:
        """Where each plane of the history grew, in steps, sorted by ``start``: one dict per
        "plane" event with ``label``, ``rgb``, ``start`` (just after the event that began its
        hypothesis; 0 when none was recorded), ``grown`` (just after the hypothesis ended as
        a candidate, or = ``accepted`` when it was not one) and ``accepted`` (just after the
        plane's acceptance: in the energy grouping the planes are chosen at the end); []
        without a growth."""
        g = self.growth
        if g is None:
            return []
        if self._marks is None or self._marks[0] is not g:  # once per growth (55,000 events, say)
            self._marks = (g, _plane_marks(g))
        return self._marks[1]

    def next_plane(self) -> None:
        """Seek to the start of the next plane (after ``k``), or the end when none is left."""
        starts = [m["start"] for m in self.plane_marks() if m["start"] > self.k]
        self.pause()
        self.seek(starts[0] if starts else self.n_events)

    def previous_plane(self) -> None:
        """Seek to the start of the previous plane (before ``k``), or the start."""
        starts = [m["start"] for m in self.plane_marks() if m["start"] < self.k]
        self.pause()
        self.seek(starts[-1] if starts else 0)

    # ------------------------------------------------------------ what it shows
    def replayed(self) -> dict | None:
        """``growth.replay(k)`` (None without a growth)."""
        return None if self.growth is None else self.growth.replay(self.k)

    def describe(self, k: int | None = None) -> str:
        """A sentence on the event that led to step ``k`` (default: the current one)."""
        g = self.growth
        if g is None:
            return "no growth yet: Grow planes"
        k = self.k if k is None else int(k)
        head = f"event {k} of {len(g.events)}"
        if k == 0:
            return f"{head}: the start, {len(g.labels)} matches on no plane"
        ev = g.events[k - 1]
        d, h = ev.data, ev.hypothesis
        gate = g.info.get("gate", float("nan"))
        if ev.kind == "hypothesis":
            seed = ", ".join(str(int(i)) for i in d["seed"])
            text = f"hypothesis {h} for plane {ev.plane}: A from the seed matches {seed}"
        elif ev.kind == "pass":
            near = len(d.get("rejected", ()))
            text = f"hypothesis {h}, pass {d['pass'] + 1}: {d['accepted']} of {d['candidates']} candidates accepted"
            text += f", {near} near misses rejected (gate {d['gate']:.2f})" if near else f" (gate {d['gate']:.2f})"
        elif ev.kind == "accept":
            text = f"hypothesis {h}: match {d['index']} accepted, Mahalanobis distance {d['distance']:.2f} < {gate:.2f}"
        elif ev.kind == "reject":
            text = f"hypothesis {h}: match {d['index']} dropped at verification"
            text += f", distance {d['distance']:.2f} >= {gate:.2f}"
        elif ev.kind == "candidate":
            text = f"hypothesis {h} ends with {d['support']} matches (a candidate for plane {ev.plane})"
        elif ev.kind == "plane":
            text = f"plane {ev.plane} accepted: {len(d['members'])} matches, from hypothesis {h}"
        elif ev.kind == "abandon":
            text = f"hypothesis {h} abandoned: {d['reason']}"
        else:
            text = _describe_energy_step(ev.kind, d, h)
        return f"{head}: {text}"

    def planes_table(self) -> list[dict]:
        """One dict per found plane: label, rgb, size, verdict (the pruning's reason with K,
        else why there is none); the last item (label 0) the common motion when known."""
        g = self.growth
        if g is None:
            return []
        rows = []
        for p in g.planes:
            if p.pruning is not None:
                verdict = p.pruning.reason
            elif self.has_intrinsics:
                verdict = "no decomposition (the homography could not be decomposed)"
            else:
                verdict = "K unknown: no decomposition into (R, t/d, n)"
            rgb = tuple(float(c) for c in ov.plane_rgb([p.label])[0])
            rows.append({"label": p.label, "rgb": rgb, "size": len(p.members), "verdict": verdict})
        motion = g.info.get("motion")
        if motion is not None:
            a, b = motion["planes"]
            rows.append(
                {"label": 0, "rgb": None, "size": 0, "verdict": f"motion (planes {a}, {b}): {motion['choice'].reason}"}
            )
        elif self.has_intrinsics and len(g.planes) >= 2:
            rows.append({"label": 0, "rgb": None, "size": 0, "verdict": "no common motion of the two largest planes"})
        return rows

    def _segment_shapes(self, line_labels) -> list:
        """Thick polylines of the segment matches that the step has put on planes, in their colours."""
        segments = self._segments
        if segments is None or line_labels is None or not len(line_labels):
            return []
        out = []
        for label in np.unique(line_labels[line_labels > 0]):
            rgb = ov.plane_rgb([label])[0]
            for side, s in ((1, segments[0]), (2, segments[1])):
                out.append(ov.polyline_rows(side, s[line_labels == label].reshape(-1, 2, 2), rgb, ov.THICK))
        return out

    def layer(self, _controller=None) -> dict:
        """The overlay rows of the current step (:func:`explorer.app.overlay.build_overlay`)."""
        g = self.growth
        if g is None or not self.show:
            return {}
        if self.stale:
            return {"caption": "planes: the matches changed since the growth, Grow planes again"}
        key = (id(g), self.k)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self._draw())
        return self._cache[1]

    def _draw(self) -> dict:
        g, k = self.growth, self.k
        x1, x2, sigma = self._inputs
        sigma = float(g.info["sigma"]) if sigma is None else sigma  # marginalised: the growth's own
        n = len(x1)
        state = g.replay(k)
        lab = state["labels"]
        on = np.flatnonzero(lab > 0)
        on = on[np.argsort(lab[on], kind="stable")]  # one run per colour
        colours = ov.plane_rgb(lab[on])
        dots = [ov.dot_rows(1, x1[on], ov.DISC, colours), ov.dot_rows(2, x2[on], ov.DISC, colours)]
        shapes = self._segment_shapes(state["line_labels"])
        hyp, last_pass = growth_context(g, k)
        if hyp is not None:
            rgb = ov.plane_rgb([len(state["planes"]) + 1])[0]
            seed = np.asarray(hyp.data["seed"], int)
            seed = seed[seed < n]
            support = state["support"][state["support"] < n]
            rejected = np.zeros(0, int)
            if last_pass is not None:
                order = np.argsort(last_pass.data["rejected_distance"], kind="stable")
                rejected = np.asarray(last_pass.data["rejected"], int)[order]
                rejected = rejected[rejected < n]
            for side, x in ((1, x1), (2, x2)):
                dots += [
                    ov.dot_rows(side, x[support], ov.RING, rgb),
                    ov.dot_rows(side, x[rejected], ov.XCROSS, REJECTED_RGB),
                    ov.dot_rows(side, x[seed], ov.STAR, SEED_RGB),
                ]
            ev = g.events[k - 1] if k else None
            current = []
            if ev is not None and ev.kind in ("accept", "reject") and ev.data.get("index", n) < n:
                current = [int(ev.data["index"])]
                for side, x in ((1, x1), (2, x2)):
                    dots.append(ov.dot_rows(side, x[current], ov.DIAMOND, CURRENT_RGB))
            shown = np.r_[current, seed, rejected].astype(int)[:MAX_GATES]
            H, H_cov = current_homography(state, x1, x2), None
            if last_pass is not None and "H_start" in last_pass.data:  # the filter's own state and gates
                H, H_cov = last_pass.data["H_start"], last_pass.data["H_cov_start"]
            if len(shown) and np.all(np.isfinite(H)):
                p, _ = transfer(H, x1[shown])
                ok = np.all(np.isfinite(p), axis=1) & (np.abs(p) < 1e5).all(axis=1)
                shown, p = shown[ok], p[ok]
                gates = gate_polygons(H, x1[shown], sigma, float(g.info["gate"]), H_cov=H_cov)
                shapes.append(ov.polyline_rows(2, gates, GATE_RGB))
                shapes.append(ov.polyline_rows(2, list(np.stack([p, x2[shown]], 1)), PREDICTED_RGB, ov.DASHED))
                dots.append(ov.dot_rows(2, p, ov.SQUARE, PREDICTED_RGB))
        return {
            "dots": np.vstack(dots),
            "shapes": np.vstack(shapes) if shapes else np.zeros((0, ov.SHAPE_COLS)),
            "caption": self.describe(k),
            "fade_markers": True,
        }


def _describe_energy_step(kind: str, d: dict, h) -> str:
    """A sentence on a step of the robust re-growth, the proposal pool and the energy
    (docs/planar.md): regrow, degenerate, stop, assignment, refit."""
    if kind == "regrow":
        return (
            f"hypothesis {h} re-estimated robustly: {d['inliers']} of its {d['accepted']} accepted matches kept, "
            f"{len(d['dropped'])} dropped, then grown again from that state"
        )
    if kind == "degenerate":
        return f"hypothesis {h} rejected: its state is ill-conditioned (condition number {d['condition']:.1e})"
    if kind == "stop":
        cap, needed = d["cap"], d["needed"]
        at_cap = d["tried"] >= cap and needed > d["tried"]
        why = "the cap" if at_cap else "an unseen plane would have been seeded by now"
        return (
            f"round {d['round']} stops after {d['tried']} of at most {cap} hypotheses ({why}; {needed} needed for 99 %)"
        )
    if kind == "assignment":
        return (
            f"{d['stage']}: {len(d['proposals'])} planes chosen by the energy {d['energy']:.1f} "
            f"(data {d['data']:.1f}, smoothness {d['smoothness']:.1f}, label cost {d['label_cost']:.1f})"
        )
    if kind == "refit":
        return f"plane refitted on its {len(d['members'])} assigned matches (hypothesis {h})"
    return f"{kind} (hypothesis {h})"
