"""The controller side of the app's 3D and export views (no widgets here).

:class:`Scene3D` reconstructs the current matches under the current estimate of F (its
inliers; an LMedS estimate when there is none) through the app's
:class:`~explorer.app.jobs.JobRunner` (progress, cancel, the kernel stays free), in the shown
images' pixel frame (``state.K1``, ``state.K2`` are the pair's intrinsics mapped into it), with
the points' covariances and the plane patches (the planes view's growth when it fits the
matches, else :func:`explorer.grow_planes` in the job). It renders the scene with
:mod:`explorer.view3d` as a self-contained vtk.js page (``html``, for an iframe's ``srcdoc``)
or a PNG (``png``), in the "metric", "projective" or "side by side" frame; it builds the
gallery of the eight (R, t/d, n) candidates of a plane with their verdicts, and the choice by
a second plane; and it writes the last reconstruction in any format of
:data:`explorer.export.FORMATS`.
"""

from __future__ import annotations

import base64
import html as _html
import io
import tempfile
from pathlib import Path

import numpy as np
import traitlets

import explorer
from explorer.app.compare import start_job
from explorer.failure import EstimationFailure
from explorer.pairs import safe_name

MODES = ("metric", "projective", "side by side")
DISPLAYS = ("interactive", "static image")
WINDOW = (800, 560)
SIDE_WINDOW = (1100, 500)
DATA_URL_LIMIT = 20 * 2**20  # bytes: larger files get no download link (a data: URL in the page)
NO_K = (
    "no intrinsics (K1, K2): only a projective reconstruction is possible (up to a 4 x 4 homography); "
    "the metric frame and the candidates of a plane need K"
)


def _png(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


#: Appended to the vtk.js page: a resize event whenever the page's size changes, and a few
#: after it loads. vtk.js sizes its canvas on window resize events; a page that laid out at
#: 0 x 0 (its iframe shown while the notebook was still laying it out) kept a 0 x 0 canvas
#: and drew nothing (seen in the browser tests under load).
RESIZE_SCRIPT = (
    "<script>(function(){var n=function(){window.dispatchEvent(new Event('resize'));};"
    "if(window.ResizeObserver){new ResizeObserver(n).observe(document.documentElement);}"
    "window.addEventListener('load',function(){[50,250,1000,3000].forEach(function(t){setTimeout(n,t);});});"
    "})();</script>"
)


def iframe_html(page: str, height: int) -> str:
    """An iframe showing ``page`` (its ``srcdoc``, html-escaped, with :data:`RESIZE_SCRIPT`):
    no server, works in Voila."""
    end = page.rfind("</body>")
    page = page[:end] + RESIZE_SCRIPT + page[end:] if end >= 0 else page + RESIZE_SCRIPT
    return (
        f'<iframe class="ex-3d-iframe" srcdoc="{_html.escape(page, quote=True)}" '
        f'style="width:100%;height:{height}px;border:1px solid #ccc" sandbox="allow-scripts"></iframe>'
    )


def download_link(path: Path, limit: int = DATA_URL_LIMIT) -> str:
    """An anchor downloading ``path`` as a data: URL ("" for a folder or a file over ``limit``)."""
    if not path.is_file() or path.stat().st_size > limit:
        return ""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f'<a class="ex-download" style="color:#1a5fb4;text-decoration:underline" download="{_html.escape(path.name)}" '
        f'href="data:application/octet-stream;base64,{data}">download {_html.escape(path.name)}</a>'
    )


def planes_growth(app):
    """The planes view's last growth (:class:`~explorer.planar.growing.PlaneGrowth`) when it
    was grown on the app's current matches, else None."""
    st, planes = app.state, getattr(app, "planes", None)
    g = getattr(planes, "growth", None)
    if g is None or len(g.labels) != st.n_matches:
        return None
    inputs = getattr(planes, "_inputs", None)
    if inputs is None or (np.array_equal(inputs[0], st.x1) and np.array_equal(inputs[1], st.x2)):
        return g
    return None


class Scene3D(traitlets.HasTraits):
    """The last reconstruction of the app and how it is shown.

    Traits: ``recon`` (a Reconstruction or None), ``status`` (a sentence), ``mode``
    (:data:`MODES`), ``display`` (:data:`DISPLAYS`), ``ellipsoids``, ``textures``, ``html``
    (the vtk.js page, "" when not rendered), ``png`` (PNG bytes of the static render),
    ``render_seconds``, ``gallery_png``, ``verdicts`` (one dict per candidate), ``gallery_status``.

    controller : the app's :class:`~explorer.app.controller.Controller`; jobs : its JobRunner;
    growth : a callable returning the planes view's ``PlaneGrowth`` (or None).
    """

    recon = traitlets.Any(None)
    status = traitlets.Unicode("not reconstructed yet: press Reconstruct")
    mode = traitlets.Enum(MODES, default_value="metric")
    display = traitlets.Enum(DISPLAYS, default_value="interactive")
    ellipsoids = traitlets.Bool(False)
    textures = traitlets.Bool(True)
    html = traitlets.Unicode("")
    png = traitlets.Bytes(b"")
    render_seconds = traitlets.Float(0.0)
    gallery_png = traitlets.Bytes(b"")
    verdicts = traitlets.List()
    gallery_status = traitlets.Unicode("")
    known_angle_deg = traitlets.Float(None, allow_none=True)  # the space angle of the first two segment matches
    export_status = traitlets.Unicode("")

    def __init__(self, controller, jobs, *, growth=None, **kwargs):
        super().__init__(**kwargs)
        self.controller, self.jobs, self.growth = controller, jobs, growth or (lambda: None)
        self._shown_dir: Path | None = None
        self.gallery_shape: tuple = ()  # (rows, cols) of the last gallery's subplots
        self.observe(lambda _c: self.render(), ["mode", "display", "ellipsoids", "textures"])
        controller.state.observe(self._new_pair, "pair_name")

    def _new_pair(self, _change=None) -> None:
        """Another pair: the last reconstruction and gallery are of the old one, forget them."""
        self._shown_dir = None
        with self.hold_trait_notifications():
            self.recon, self.html, self.png, self.gallery_png, self.verdicts = None, "", b"", b"", []
            self.status, self.gallery_status = "not reconstructed yet: press Reconstruct", ""

    # ---------------------------------------------------------------- inputs
    @property
    def state(self):
        """The app's :class:`~explorer.app.state.AppState` (the controller's)."""
        return self.controller.state

    @property
    def has_k(self) -> bool:
        """Whether the pair has intrinsics (a metric reconstruction is possible)."""
        return self.state.K1 is not None and self.state.K2 is not None

    def _estimate(self):
        """The current F estimate when it fits the matches, else a method name to run."""
        st = self.state
        r = st.result
        if r and r.model_kind == "fundamental" and len(np.asarray(r.inliers)) == st.n_matches:
            return r
        return st.method if st.model == "fundamental" else "usac"

    def _image_paths(self):
        """Image files in the shown pixel frame: the pair's files, or the shown (downscaled)
        images written once to a temporary folder."""
        st, pair = self.state, self.controller.pair
        if pair is not None and st.scales == ((1.0, 1.0), (1.0, 1.0)) and all(Path(p).is_file() for p in pair.images):
            return tuple(str(p) for p in pair.images)
        from PIL import Image

        if self._shown_dir is None:
            self._shown_dir = Path(tempfile.mkdtemp(prefix="explorer-shown-"))
        out = []
        for k, im in enumerate((st.image1, st.image2), 1):
            p = self._shown_dir / f"{safe_name(st.pair_name or 'pair')}_{k}.png"
            Image.fromarray(im).save(p)
            out.append(str(p))
        return tuple(out)

    def _planes(self):
        g = self.growth()
        if g is not None and len(getattr(g, "labels", ())) == self.state.n_matches and g.mode == "grouping":
            return g
        return True

    # ----------------------------------------------------------- reconstruct
    def reconstruct(self, *, wait: bool = False) -> bool:
        """Start the reconstruction job (False when another job runs); ``wait`` joins it."""
        from explorer.pipeline import reconstruct_matches

        st = self.state
        if st.n_matches < 8:
            self.status = f"reconstruct: {st.n_matches} matches; at least 8 are needed to estimate F"
            return False
        x1, x2, est = st.x1, st.x2, self._estimate()
        kw = dict(
            K1=st.K1 if self.has_k else None,
            K2=st.K2 if self.has_k else None,
            image1=st.image1,
            image_sizes=st.image_sizes,
            image_paths=self._image_paths(),
            planes=self._planes(),
            source={"pair": st.pair_name},
        )

        def work(progress, cancel):
            recon = reconstruct_matches(x1, x2, est, progress=progress, cancel=cancel, **kw)
            if not recon or cancel.is_set():
                return recon
            return recon, self._rendered(recon)

        return start_job(self, "reconstruct", work, self._reconstructed, "reconstructing ...", wait)

    def _reconstructed(self, result) -> None:
        if isinstance(result, EstimationFailure):
            self.status = f"reconstruction failed: {result.reason}"
            return
        recon, shown = result
        self.recon = recon
        self._show(shown)
        kind = recon.cameras.kind
        n = int(recon.valid.sum())
        head = f"{kind} reconstruction: {n} of {len(recon.valid)} points valid, {len(recon.planes)} planes"
        self.status = head + ("" if kind == "metric" else f"; {NO_K}")

    # ---------------------------------------------------------------- render
    def plotter(self, recon=None):
        """The pyvista plotter of ``recon`` (default: the last one) in the current mode. A
        projective reconstruction is drawn with its axes scaled (a change of projective
        frame that fills the view), its ellipsoids only when asked for (in the raw frame)."""
        from explorer import view3d

        recon = recon or self.recon
        metric = recon.to_metric is not None and recon.cameras.kind == "metric"
        if self.mode == "side by side":
            return view3d.side_by_side(
                recon, textures=self.textures, off_screen=True, window_size=SIDE_WINDOW, scale_axes=not metric
            )
        if self.mode == "projective" and metric:
            return self._frame_plotter(recon, recon.to_metric, "projective frame: X = T X_metric", False)
        if not metric and not self.ellipsoids:
            return self._frame_plotter(recon, np.eye(4), "projective frame, axes scaled", True)
        return view3d.reconstruction_plotter(
            recon, textures=self.textures, ellipsoids=self.ellipsoids, off_screen=True, window_size=WINDOW
        )

    def _frame_plotter(self, recon, M, title: str, per_axis: bool):
        from explorer.view3d.frames import mapped_frame
        from explorer.view3d.scene import add_frame, image_textures, new_plotter, reconstruction_frame

        p = new_plotter(None, True, WINDOW)
        frame = mapped_frame(reconstruction_frame(recon), M, title, per_axis=per_axis)
        add_frame(p, frame, textures=image_textures(recon, self.textures), zoom=1.0, margin=0.0)
        return p

    def _rendered(self, recon) -> dict:
        """The page (interactive) or the PNG (static image) of ``recon`` and how long it took."""
        import time

        from explorer import view3d

        t0 = time.perf_counter()
        p = self.plotter(recon)
        try:
            out = {"html": "", "png": b""}
            if self.display == "interactive":
                out["html"] = view3d.html_page(p)
            else:
                out["png"] = _png(view3d.screenshot(p))
        finally:
            p.close()
        out["seconds"] = time.perf_counter() - t0
        return out

    def _show(self, shown: dict) -> None:
        with self.hold_trait_notifications():
            self.html, self.png, self.render_seconds = shown["html"], shown["png"], shown["seconds"]

    def render(self) -> None:
        """Render the last reconstruction again (after a toggle), in the kernel's thread."""
        if self.recon is None:
            return
        note = ""
        metric = self.recon.cameras.kind == "metric"
        if not metric and self.mode != "projective":
            note = f"; {NO_K}"
        if not metric and self.ellipsoids:
            note += "; with ellipsoids the projective frame is drawn unscaled"
        if metric and self.mode != "metric" and self.ellipsoids:
            note += "; ellipsoids are drawn in the metric frame only"
        try:
            self._show(self._rendered(self.recon))
        except (ValueError, RuntimeError) as exc:
            self.status = f"3D view: {exc}"
            return
        self.status = f"{self.mode}, {self.display}: rendered in {self.render_seconds:.2f} s{note}"

    # --------------------------------------------------------------- gallery
    def plane_choices(self) -> list:
        """(label, key) of the planes whose candidates can be shown: ("plane k (n points)",
        ("growth", k)) of the growth result, ("current homography", ("H", 0)) in H mode."""
        out = []
        g = self._growth_for_gallery()
        if g is not None:
            out += [(f"plane {p.label} ({len(p.members)} points)", ("growth", int(p.label))) for p in g.planes]
        r = self.state.result
        if self.state.model == "homography" and r and r.model_kind == "homography":
            out.append(("current homography", ("H", 0)))
        return out

    def _growth_for_gallery(self):
        g = self.growth()
        if g is not None and len(getattr(g, "labels", ())) == self.state.n_matches:
            return g
        if self.recon is not None and "plane_labels" in self.recon.source:
            return _PatchesAsGrowth(self.recon)
        return None

    def _plane_points(self, key):
        st = self.state
        if key[0] == "H":
            r = st.result
            inl = np.asarray(r.inliers_points if hasattr(r, "inliers_points") else r.inliers, bool)
            return r.H, st.x1[inl], st.x2[inl]
        g = self._growth_for_gallery()
        plane = next(p for p in g.planes if p.label == key[1])
        x1, x2 = g.matches_xy(st) if isinstance(g, _PatchesAsGrowth) else (st.x1, st.x2)
        return plane.H, x1[plane.members], x2[plane.members]

    def gallery(self, key=None) -> bool:
        """The eight candidates of a plane (a key of :meth:`plane_choices`, default the first)
        with their verdicts, and the choice of a second plane when there is one; False (and
        ``gallery_status``) when it cannot be drawn."""
        from explorer import view3d
        from explorer.planar.disambiguation import by_second_plane
        from explorer.reconstruction.plane_cameras import prune_pixel_homography
        from explorer.view3d.candidates import is_chosen, verdict_entries

        st = self.state
        if not self.has_k:
            self.gallery_status = f"{NO_K}."
            return False
        choices = [k for _, k in self.plane_choices()]
        if not choices:
            self.gallery_status = (
                "no plane yet: reconstruct (planes are grown), grow planes, or estimate a homography (H)"
            )
            return False
        key = tuple(key) if key is not None else choices[0]
        try:
            H, a, b = self._plane_points(key)
            pruning = prune_pixel_homography(H, st.K1, st.K2, a, b)
            choice, note = None, ""
            others = [k for k in choices if k != key and k[0] == "growth"]
            if others:
                H2, a2, b2 = self._plane_points(others[0])
                choice = by_second_plane(pruning, prune_pixel_homography(H2, st.K1, st.K2, a2, b2))
                note = f" Second plane (plane {others[0][1]}): {choice.reason}"
            if (choice is None or not choice.consistent) and self.known_angle_deg is not None:
                choice, note = self._by_known_angle(pruning)
            p = view3d.candidate_gallery(
                pruning, chosen=choice, K=st.K1, image_size=st.image_sizes[0], off_screen=True, window_size=(1200, 600)
            )
            try:
                self.gallery_shape = tuple(p.shape)
                self.gallery_png = _png(view3d.screenshot(p))
            finally:
                p.close()
        except (ValueError, StopIteration, np.linalg.LinAlgError) as exc:
            self.gallery_status = f"candidates: {exc}"
            return False
        self.verdicts = [
            {
                "index": int(c.index),
                "label": c.label(),
                "verdict": "chosen" if is_chosen(c, choice) else status,
                "reason": reason,
            }
            for c, status, reason in verdict_entries(pruning)[0]
        ]
        self.gallery_status = f"{len(self.verdicts)} candidates: {pruning.reason}.{note}"
        return True

    def _by_known_angle(self, pruning):
        """Section 6's third way: the first two segment matches lie on the plane at the known
        angle ``known_angle_deg`` in space; the candidate whose R reconstructs them at it wins."""
        from explorer.matching.result import segments_to_lines
        from explorer.planar.disambiguation import by_known_angle

        st = self.state
        if st.n_segments < 2:
            return None, " Known angle: draw two segment matches on the plane first."
        lines1 = segments_to_lines(st.s1[:2]) @ st.K1  # a pixel line l becomes K^T l (rows: l^T K)
        lines2 = segments_to_lines(st.s2[:2]) @ st.K2
        choice = by_known_angle(pruning, lines1, lines2, np.radians(self.known_angle_deg))
        return (choice if choice else None), f" Known angle ({self.known_angle_deg:g} deg): {choice.reason}"

    # ---------------------------------------------------------------- export
    def export(self, fmt: str, folder) -> Path | None:
        """Write the last reconstruction as ``fmt`` (one of ``explorer.export.FORMATS``) into
        ``folder``; ``export_status`` says the path written (with a download link for a file
        under 20 MB) or why not."""
        if self.recon is None:
            self.export_status = "nothing to export yet: press Reconstruct in the 3D view"
            return None
        if fmt == "colmap" and self.recon.cameras.kind != "metric":
            self.export_status = (
                "COLMAP needs a metric reconstruction (cameras with intrinsics and a pose); this one is projective: "
                "the pair has no K1, K2"
            )
            return None
        try:
            path = export_path(folder, self.state.pair_name, fmt)
            path.parent.mkdir(parents=True, exist_ok=True)
            out = explorer.export(self.recon, path, format=fmt)
        except (ValueError, OSError) as exc:
            self.export_status = _html.escape(f"{fmt}: not written: {exc}")
            return None
        size = sum(f.stat().st_size for f in out.rglob("*")) if out.is_dir() else out.stat().st_size
        link = download_link(out)
        self.export_status = (
            f'{fmt}: wrote <code class="ex-export-path">{_html.escape(str(out))}</code> ({size / 1024:.1f} KiB) {link}'
        )
        return out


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


class _PatchesAsGrowth:
    """The planes of a reconstruction (its plane patches and labels over its inlier matches)
    seen as a growth result, for the gallery when the planes view has none."""

    mode = "grouping"

    def __init__(self, recon):
        self.recon = recon
        self.labels = np.asarray(recon.source["plane_labels"])
        self.planes = [p for p in recon.planes if p.H is not None]

    def matches_xy(self, _state):
        return self.recon.x1, self.recon.x2
