"""Matplotlib 2D figures for the notebooks: pairs with matches, plane growing, Fig. 5, grid calibration.

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot (no global
state, safe under the Agg backend): ``fig.savefig(path)`` writes it, and a notebook shows
it as the value of a cell (after ``%matplotlib inline``). Pixel coordinates follow
docs/conventions.md: the origin at the centre of the top-left pixel, y down, so an image
of width w spans x in [-0.5, w - 0.5]. :func:`candidates_table` needs no matplotlib.
"""

from __future__ import annotations

import numpy as np

from explorer.planar.decomposition import rotation_angle_deg
from explorer.planar.growth_view import current_homography, gate_ellipses
from explorer.planar.growth_view import growth_context as _context
from explorer.planar.growth_view import transfer as _transfer

NO_PLANE_COLOUR = (0.6, 0.6, 0.6, 1.0)
REJECTED_COLOUR = "red"


def _figure(figsize, ncols=1, nrows=1, **kw):
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, list(axes.ravel())


def label_colours(labels) -> np.ndarray:
    """RGBA colours (N, 4) for integer ``labels`` (N,): grey for 0 (no plane), plane k in
    the k-th colour of matplotlib's tab10 cycle."""
    from matplotlib import colormaps

    labels = np.asarray(labels, dtype=int).reshape(-1)
    cmap = colormaps["tab10"]
    out = np.array([cmap((k - 1) % 10) for k in labels]).reshape(-1, 4)
    out[labels <= 0] = NO_PLANE_COLOUR
    return out


def _pixels(image):
    """An (H, W) or (H, W, 3|4) array from an array or a LoadedImage (``.pixels``)."""
    a = np.asarray(getattr(image, "pixels", image))
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValueError(f"image must be (H, W) or (H, W, 3|4), got shape {a.shape}")
    return a


def _frame(ax, size):
    """Limit ``ax`` to an image of ``size`` (w, h), y down (what was drawn outside is clipped)."""
    ax.set_xlim(-0.5, size[0] - 0.5)
    ax.set_ylim(size[1] - 0.5, -0.5)


def _show(ax, image, title=None):
    a = _pixels(image)
    ax.imshow(a, cmap="gray" if a.ndim == 2 else None, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    return a.shape[1], a.shape[0]


def _points(x, name, count=None):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2 or (count is not None and len(x) != count):
        need = f"({count}, 2)" if count is not None else "(N, 2)"
        raise ValueError(f"{name} must be an {need} array of pixels, got shape {x.shape}")
    return x


def _clip_lines(lines, size):
    """Segments (K, 2, 2) of lines (K, 3) (a x + b y + c = 0) across an image of ``size`` (w, h)."""
    w, h = size
    out = []
    for a, b, c in np.asarray(lines, dtype=np.float64).reshape(-1, 3):
        if abs(b) > abs(a):
            xs = np.array([-0.5, w - 0.5])
            out.append(np.c_[xs, -(a * xs + c) / b])
        elif abs(a) > 0:
            ys = np.array([-0.5, h - 0.5])
            out.append(np.c_[-(b * ys + c) / a, ys])
    return np.array(out).reshape(-1, 2, 2)


def _draw_lines(ax, lines, size, colours):
    from matplotlib.collections import LineCollection

    seg = _clip_lines(lines, size)
    ax.add_collection(LineCollection(seg, colors=colours[: len(seg)], linewidths=0.8, alpha=0.8))


def pair_figure(image1, image2, x1=None, x2=None, labels=None, lines=None, *, titles=None, figsize=(11, 4.4), size=12):
    """Two images side by side, the matches coloured by label, optional epipolar lines.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3) array, or LoadedImage
        The two images (:class:`explorer.images.LoadedImage` or pixels).
    x1, x2 : (N, 2) array, optional
        Pixels of the matches in images 1 and 2 (row i of x1 matches row i of x2); None for
        the images alone.
    labels : (N,) int array, optional
        Plane labels (0 = no plane, grey); None: all in one colour.
    lines : tuple, optional
        (lines1, lines2): lines (K, 3) a x + b y + c = 0 to draw on image 1 and on image 2
        (either may be None), e.g. F^T x2 and F x1 from :func:`explorer.epipolar_lines`;
        line k takes the colour of match k when labels are given.
    titles : tuple of str, optional
        The two axes' titles.
    figsize : tuple
        matplotlib's figure size (inches).
    size : float
        Marker area (points^2).

    Returns
    -------
    Figure with two axes; each holds one scatter (PathCollection) of N offsets when matches
    are given, and one LineCollection per image with lines.
    """
    fig, axes = _figure(figsize, ncols=2)
    titles = titles or ("image 1", "image 2")
    sizes = [_show(ax, im, tt) for ax, im, tt in zip(axes, (image1, image2), titles, strict=True)]
    n = 0 if x1 is None else len(_points(x1, "x1"))
    if labels is not None and len(np.asarray(labels).reshape(-1)) != n:
        raise ValueError(f"labels must have one entry per match ({n}), got {len(np.asarray(labels).reshape(-1))}")
    colours = label_colours(np.ones(n, int) if labels is None else labels)
    if x1 is not None:
        for ax, x in zip(axes, (x1, _points(x2, "x2", n)), strict=True):
            ax.scatter(x[:, 0], x[:, 1], s=size, c=colours, edgecolors="k", linewidths=0.3)
    if lines is not None:
        if len(lines) != 2:
            raise ValueError("lines must be a pair (lines1, lines2), either None")
        for ax, ln, sz in zip(axes, lines, sizes, strict=True):
            if ln is not None:
                k = len(np.asarray(ln).reshape(-1, 3))
                _draw_lines(ax, ln, sz, colours if labels is not None and k == n else label_colours(np.ones(k, int)))
    for ax, sz in zip(axes, sizes, strict=True):
        _frame(ax, sz)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- plane growing


def _draw_gates(ax, H, x1, sigma, gate):
    from matplotlib.collections import EllipseCollection

    c, w, h, ang = gate_ellipses(H, x1, sigma, gate)
    ax.add_collection(
        EllipseCollection(
            w,
            h,
            ang,
            units="xy",
            offsets=c,
            offset_transform=ax.transData,
            facecolors="none",
            edgecolors="orange",
            gid="gates",
        )
    )


def growth_steps(growth, kind: str, *, with_rejected: bool = False) -> list:
    """The values of k for :func:`growth_step_figure` just after each event of ``kind``
    ('hypothesis', 'pass', 'accept', 'reject', 'plane', 'abandon', 'candidate') of
    ``growth.events``; with ``with_rejected``, only the passes whose recorded rejected
    candidates are not empty."""
    kinds = {"hypothesis", "pass", "accept", "reject", "plane", "abandon", "candidate"}
    if kind not in kinds:
        raise ValueError(f"kind must be one of {sorted(kinds)}, got {kind!r}")
    return [
        k + 1
        for k, e in enumerate(growth.events)
        if e.kind == kind and (not with_rejected or len(e.data.get("rejected", ())))
    ]


def growth_step_figure(growth, k: int, image1, image2, x1, x2, *, sigma=None, figsize=(11, 4.4)):
    """The state of a plane growing after its first ``k`` events (section 9).

    Parameters
    ----------
    growth : PlaneGrowth
        The :class:`explorer.planar.growing.PlaneGrowth` of a grouping-mode
        :func:`explorer.grow_planes` run with ``record=True`` (rejected candidates kept).
    k : int
        Number of events replayed, 0 <= k <= len(growth.events).
    image1, image2 : (H, W) or (H, W, 3) array, or LoadedImage
        The two images.
    x1, x2 : (N, 2) array
        The pixel matches given to grow_planes.
    sigma : float, optional
        The pixel noise of the run; when given, the gates of the current predictions are
        drawn as ellipses (:func:`gate_ellipses`, noise only).
    figsize : tuple
        matplotlib's figure size (inches).

    Drawn: the matches of the planes finished so far, each plane in its colour (the others
    grey, small); the current hypothesis' seed (stars) and support (circles in the colour
    of the plane it would become); the candidates its latest pass rejected (red crosses);
    in image 2 the predicted positions H x1 of the seed and the rejected candidates (hollow
    squares) joined to the observed x2, H being the least-squares fit to the current support
    (:func:`current_homography`). Drawing outside the images is clipped.

    Returns
    -------
    Figure with two axes; the axes' ``gid``-tagged scatters: "planes", "seed", "support",
    "rejected", "predicted" (see the tests).
    """
    if getattr(growth, "mode", None) != "grouping":
        raise ValueError("growth must be the PlaneGrowth of a grouping-mode grow_planes run")
    x1 = _points(x1, "x1", len(growth.labels))
    x2 = _points(x2, "x2", len(growth.labels))
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= len(growth.events):
        raise ValueError(f"k must be an integer in [0, {len(growth.events)}], got {k!r}")
    state = growth.replay(int(k))
    hyp_event, last_pass = _context(growth, int(k))
    fig, axes = _figure(figsize, ncols=2)
    sizes = []
    for ax, im, x in zip(axes, (image1, image2), (x1, x2), strict=True):
        sizes.append(_show(ax, im))
        lab = state["labels"]
        ax.scatter(x[:, 0], x[:, 1], s=np.where(lab > 0, 14, 4), c=label_colours(lab), linewidths=0, gid="planes")
    title = f"after {k} of {len(growth.events)} events: planes {state['planes'] or 'none'}"
    if hyp_event is not None:
        _draw_hypothesis(axes, state, hyp_event, last_pass, x1, x2, sigma, growth.info.get("gate"))
        title += f"; hypothesis {hyp_event.hypothesis}, support {len(state['support'])}"
    for ax, sz in zip(axes, sizes, strict=True):
        _frame(ax, sz)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def _draw_hypothesis(axes, state, hyp_event, last_pass, x1, x2, sigma, gate):
    n = len(x1)
    colour = label_colours([len(state["planes"]) + 1])
    seed = np.asarray(hyp_event.data["seed"], int)
    support = state["support"][state["support"] < n]
    rejected = np.zeros(0, int) if last_pass is None else np.asarray(last_pass.data["rejected"], int)
    rejected = rejected[rejected < n]
    for ax, x in zip(axes, (x1, x2), strict=True):
        ax.scatter(*x[support].T, s=22, facecolors=colour, edgecolors="k", linewidths=0.4, gid="support")
        ax.scatter(*x[rejected].T, s=28, marker="x", c=REJECTED_COLOUR, linewidths=1.0, gid="rejected")
        ax.scatter(*x[seed].T, s=120, marker="*", c="yellow", edgecolors="k", linewidths=0.6, gid="seed")
    shown = np.r_[seed[seed < n], rejected]
    H = current_homography(state, x1, x2)
    p, _ = _transfer(H, x1[shown])
    ax2 = axes[1]
    ax2.scatter(*p.T, s=18, marker="s", facecolors="none", edgecolors="cyan", linewidths=0.7, gid="predicted")
    from matplotlib.collections import LineCollection

    ax2.add_collection(LineCollection(np.stack([p, x2[shown]], 1), colors="cyan", linewidths=0.6, gid="residuals"))
    if sigma is not None and gate is not None and len(shown):
        _draw_gates(ax2, H, x1[shown], float(sigma), float(gate))


# --------------------------------------------------------------------------- Fig. 5


def fig5_figure(result, *, figsize=(7, 3.6)):
    """Fig. 5 (section 8.2) from :func:`explorer.planar.stability.fig5_sweep`'s result: the
    mean rotation error against the direction of translation phi (degrees), solid for the
    angle error |angle(R) - 30|, dashed for the angle of R_est^T R, dotted verticals where
    t is parallel to R n (Proposition 6). Returns a Figure with one axes (two lines)."""
    fig, (ax,) = _figure(figsize)
    ax.plot(result.phis, result.errors[:, 0], label="|angle(R) - 30°|")
    ax.plot(result.phis, result.errors[:, 1], "--", label="angle of R_est^T R")
    for q in result.predicted:
        ax.axvline(q, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("direction of translation phi (degrees)")
    ax.set_ylabel("mean error (degrees)")
    ax.set_title(f"Fig. 5: noisy A (uniform ±{result.noise:g}), {result.draws} draws per phi; dotted: t ∥ R n")
    ax.legend()
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- grid calibration


def reproject_grid(cal, K, view: int = 2) -> np.ndarray:
    """The corners of a :class:`~explorer.planar.calibration.GridCalibration` (its ``points``,
    camera 1's frame) projected into view 2 (R, t) or 3 (R3, t3) with intrinsics K (3, 3):
    pixels (M, 2)."""
    if view not in (2, 3) or (view == 3 and cal.R3 is None):
        raise ValueError(f"view must be 2, or 3 for a calibration with a third view, got {view!r}")
    R, t = (cal.R, cal.t) if view == 2 else (cal.R3, cal.t3)
    q = (cal.points @ np.asarray(R).T + t) @ np.asarray(K, float).T
    return q[:, :2] / q[:, 2:3]


def calibration_figure(cal, corners, K, images=None, *, magnify: float = 20.0, figsize=None):
    """Grid corners observed against reprojected by a grid calibration (section 11).

    Parameters
    ----------
    cal : GridCalibration
        A :class:`~explorer.planar.calibration.GridCalibration`.
    corners : list of (M, 2) arrays
        [corners2] or [corners2, corners3]: observed pixels in views 2 (and 3).
    K : list of (3, 3) arrays
        [K2] or [K2, K3]: intrinsics of those views.
    images : list of arrays, optional
        [image2(, image3)] drawn under the corners.
    magnify : float
        The error vectors (reprojected - observed) are drawn this many times longer.
    figsize : tuple, optional
        matplotlib's figure size (inches); None: from the number of views.

    Returns
    -------
    Figure with one axes per view (observed corners as dots, reprojected as crosses: two
    scatters of M offsets each, and the magnified error vectors) and a last axes with the
    per-corner errors in pixels (one line per view).
    """
    if len(corners) not in (1, 2) or len(K) != len(corners) or (images is not None and len(images) != len(corners)):
        raise ValueError("corners, K (and images) must give the same 1 or 2 views (views 2 and 3)")
    from matplotlib.collections import LineCollection

    nv = len(corners)
    fig, axes = _figure(figsize or (4.6 * (nv + 1), 4.0), ncols=nv + 1)
    for v, (ax, obs, Kv) in enumerate(zip(axes, corners, K, strict=False)):
        obs = _points(obs, "corners", len(cal.points))
        rep = reproject_grid(cal, Kv, view=v + 2)
        if images is not None:
            size = _show(ax, images[v])
        else:
            ax.set_aspect("equal")
            ax.invert_yaxis()
        ax.scatter(*obs.T, s=14, facecolors="none", edgecolors="tab:blue", label="observed")
        ax.scatter(*rep.T, s=18, marker="+", c="tab:red", label="reprojected")
        ax.add_collection(LineCollection(np.stack([obs, obs + magnify * (rep - obs)], 1), colors="tab:red", lw=0.8))
        if images is not None:
            _frame(ax, size)
        ax.set_title(f"view {v + 2}: errors x{magnify:g}", fontsize=9)
        err = np.linalg.norm(rep - obs, axis=1)
        axes[-1].plot(
            np.arange(len(err)), err, marker=".", lw=0.8, label=f"view {v + 2} (RMS {np.sqrt(np.mean(err**2)):.3f})"
        )
    axes[0].legend(fontsize=8, loc="lower right")
    axes[-1].set_xlabel("corner index")
    axes[-1].set_ylabel("reprojection error (pixels)")
    axes[-1].legend(fontsize=8)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- the eight candidates


def _vec(v) -> str:
    return "—" if v is None else "(" + ", ".join(f"{x:+.3f}" for x in np.asarray(v, float)) + ")"


def candidates_table(pruning, *, markdown: bool = False):
    """The candidates of a :class:`~explorer.planar.decomposition.Pruning` and their verdicts.

    Returns
    -------
    list of dict rows (``index``, ``label``, ``R_angle_deg`` the rotation angle, ``t_over_d``
    (3,) in camera 2's frame, ``n`` (3,) in camera 1's frame or None, ``kept``, ``reason``),
    or with ``markdown`` a markdown table of them (str).
    """
    if not hasattr(pruning, "verdicts"):
        raise ValueError(f"pruning must be a Pruning from explorer.prune, got {type(pruning).__name__}")
    rows = [
        {
            "index": v.candidate.index,
            "label": v.candidate.label(),
            "R_angle_deg": rotation_angle_deg(v.candidate.R),
            "t_over_d": v.candidate.t_over_d,
            "n": v.candidate.n,
            "kept": v.kept,
            "reason": v.reason,
        }
        for v in pruning.verdicts
    ]
    if not markdown:
        return rows
    lines = ["| # | candidate | R angle (deg) | t/d | n | verdict |", "|---|---|---|---|---|---|"]
    lines += [
        f"| {r['index']} | {r['label']} | {r['R_angle_deg']:.3f} | {_vec(r['t_over_d'])} | {_vec(r['n'])} | "
        f"{'**kept**' if r['kept'] else r['reason']} |"
        for r in rows
    ]
    return "\n".join(lines)


def calibration_sweep_table(rows) -> str:
    """A markdown table of the rows of :func:`explorer.planar.stability.calibration_noise_sweep`:
    noise (px), rotation error mean / max (degrees), translation error mean / max (thousandths
    of the grid unit: mm for a grid in metres), failures and how each draw was settled."""
    lines = [
        "| sigma (px) | rotation mean / max (deg) | translation mean / max (x 1e-3) | failures | methods |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['sigma']:g} | {r['rotation_deg']:.3f} / {r['rotation_deg_max']:.3f} | "
        f"{1000 * r['translation']:.2f} / {1000 * r['translation_max']:.2f} | {r['failures']} | "
        + ", ".join(f"{k}: {n}" for k, n in r["methods"].items())
        + " |"
        for r in rows
    ]
    return "\n".join(lines)
