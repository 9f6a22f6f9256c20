"""Plots of tracking results (matplotlib, Agg backend).

Every ``plot_*`` function draws into an ``ax`` it is given and returns it, so figures can
be composed freely and each plot tested on synthetic data; the ``figure_*`` functions
compose the standard figures that :mod:`experiments.run` saves. Positions are world-frame
metres, pixel coordinates (u, v) = (column, row) as in :mod:`geotrack.camera`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "TRUE_COLOR",
    "EST_COLOR",
    "bones_from_parents",
    "method_colors",
    "plot_stick_overlay",
    "plot_chronophotograph_3d",
    "plot_error_vs_frame",
    "plot_site_top_view",
    "plot_site_side_view",
    "plot_series_vs_frame",
    "plot_error_vs_parameter",
    "figure_overlays",
    "figure_chronophotograph",
]

TRUE_COLOR = "#00e5ff"  # cyan: ground truth
EST_COLOR = "#ff2d55"  # red-magenta: estimate, contrasts with cyan on any texture


def bones_from_parents(parentid) -> list[tuple[int, int]]:
    """Stick-figure bones (parent, child) as indices into the body list without the world.

    Parameters
    ----------
    parentid : array of int, shape (nbody,)
        ``model.body_parentid`` of the MuJoCo model (body 0 is the world).

    Returns
    -------
    list of (int, int)
        Pairs ``(parent − 1, child − 1)`` for every body whose parent is not the world,
        i.e. indices into ``BodyModel.body_names`` / ``body_positions`` rows.
    """
    pid = np.asarray(parentid, dtype=int)
    return [(int(p) - 1, b - 1) for b, p in enumerate(pid) if b > 0 and p > 0]


def method_colors(methods: Sequence[str]) -> dict[str, str]:
    """A stable, distinct colour per method name (tab10 in the order given)."""
    cmap = plt.get_cmap("tab10")
    return {name: matplotlib.colors.to_hex(cmap(i % 10)) for i, name in enumerate(methods)}


def _draw_sticks(ax, pts, bones, color, lw, label=None, **kw):
    for i, (a, b) in enumerate(bones):
        ax.plot(
            *np.stack([pts[a], pts[b]]).T,
            color=color,
            lw=lw,
            label=label if i == 0 else None,
            solid_capstyle="round",
            **kw,
        )


def plot_stick_overlay(ax, frame, uv_true, uv_est, bones, *, title=None, lw=1.6, box=None):
    """A video frame with the true and the estimated stick figure drawn over it.

    Parameters
    ----------
    ax : matplotlib Axes
    frame : ndarray of shape (H, W, 3) uint8
    uv_true, uv_est : ndarray of shape (J, 2)
        Projected joint centres, pixels (u, v).
    bones : list of (int, int)
        From :func:`bones_from_parents`.
    box : (u0, u1, v0, v1), optional
        Pixel window to show (default the whole frame).
    """
    ax.imshow(frame, interpolation="nearest")
    # truth wide underneath, estimate narrow on top: both stay visible where they agree
    _draw_sticks(ax, uv_true, bones, TRUE_COLOR, 2.2 * lw, "truth")
    _draw_sticks(ax, uv_est, bones, EST_COLOR, lw, "estimate")
    ax.scatter(*np.asarray(uv_est).T, s=6, color=EST_COLOR, zorder=3)
    h, w = frame.shape[:2]
    u0, u1, v0, v1 = box if box is not None else (-0.5, w - 0.5, -0.5, h - 0.5)
    ax.set_xlim(u0, u1)
    ax.set_ylim(v1, v0)
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=8)
    return ax


def plot_chronophotograph_3d(ax, pos_true, pos_est, bones, *, every=10, spread=None, lw=1.2):
    """Stick figures every ``every`` frames in 3D: truth and estimate (a chronophotograph).

    Parameters
    ----------
    ax : Axes3D (``projection="3d"``)
    pos_true, pos_est : ndarray of shape (T, J, 3)
        Joint centres, metres, world frame.
    every : int
        Frame step between figures.
    spread : ndarray of shape (3,), optional
        World offset (metres) added per drawn figure so figures of a body that barely
        travels (the door opener) do not pile up; the same offset for truth and estimate.
    """
    t = np.arange(0, len(pos_true), max(1, int(every)))
    shift = np.zeros(3) if spread is None else np.asarray(spread, dtype=float)
    for k, i in enumerate(t):
        off = k * shift
        _draw_sticks(
            ax, pos_true[i] + off, bones, TRUE_COLOR, 2.2 * lw, "truth" if k == 0 else None
        )
        _draw_sticks(ax, pos_est[i] + off, bones, EST_COLOR, lw, "estimate" if k == 0 else None)
    allpts = np.concatenate(
        [
            pos_true[t] + np.arange(len(t))[:, None, None] * shift,
            pos_est[t] + np.arange(len(t))[:, None, None] * shift,
        ]
    ).reshape(-1, 3)
    allpts = allpts[np.all(np.isfinite(allpts), axis=1)]
    lo, hi = allpts.min(0), allpts.max(0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=7)
    return ax


def plot_series_vs_frame(
    ax,
    curves: Mapping[str, np.ndarray],
    *,
    ylabel,
    title=None,
    colors=None,
    logy=False,
    threshold=None,
):
    """One line per method of a per-frame quantity.

    Parameters
    ----------
    curves : mapping of method name to ndarray of shape (T,)
    ylabel : str
        With its unit, e.g. ``"MPJPE (mm)"``.
    threshold : float, optional
        A horizontal dashed line (the lost-track threshold).
    """
    colors = colors or method_colors(list(curves))
    for name, y in curves.items():
        ax.plot(np.arange(len(y)), y, color=colors.get(name), lw=1.2, label=name)
    if threshold is not None:
        ax.axhline(threshold, color="0.4", ls="--", lw=0.8, label="lost-track threshold")
    if logy and any(
        np.nanmax(np.asarray(y, dtype=float), initial=0.0) > 0 for y in curves.values()
    ):
        ax.set_yscale("log")  # zeros (frame 0, the given pose) are simply not drawn
        # rounding noise (~1e-12 at frame 0) must not stretch the axis: floor at 1e-3
        positive = np.concatenate([np.asarray(y, dtype=float) for y in curves.values()])
        positive = positive[np.isfinite(positive) & (positive > 0)]
        ax.set_ylim(bottom=max(float(np.percentile(positive, 1)) * 0.5, 1e-3))
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return ax


plot_error_vs_frame = plot_series_vs_frame


def _circle(center, radius, n=200):
    a = np.linspace(0, 2 * np.pi, n)
    return center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)


def plot_site_top_view(
    ax,
    site_true,
    sites_est: Mapping[str, np.ndarray],
    *,
    circle_true=None,
    circles_est: Mapping[str, tuple] | None = None,
    colors=None,
    title=None,
):
    """A constrained site's path seen from above (x, y), with constraint circles.

    Parameters
    ----------
    site_true : ndarray of shape (T, 3)
        True site path, metres, world frame.
    sites_est : mapping of method to ndarray of shape (T, 3)
    circle_true : (center (2,), radius) in metres, optional
        The true cylinder's cross-section (door: the hinge axis and the handle radius).
    circles_est : mapping of label to (center (2,), radius), optional
        Estimated cylinders (drawn dotted).
    """
    colors = colors or method_colors(list(sites_est))
    if circle_true is not None:
        ax.plot(*_circle(*circle_true), color="k", lw=0.8, ls="-", label="true surface")
    for label, circ in (circles_est or {}).items():
        ax.plot(
            *_circle(*circ),
            color=colors.get(label, "0.5"),
            lw=0.8,
            ls=":",
            label=f"{label} surface",
        )
    ax.plot(site_true[:, 0], site_true[:, 1], color="k", lw=2.5, alpha=0.35, label="truth")
    for name, p in sites_est.items():
        ax.plot(p[:, 0], p[:, 1], color=colors.get(name), lw=1.1, label=name)
    # zoom on the paths (the full circle can be much larger than the arc walked)
    pts = np.concatenate([site_true[:, :2], *[p[:, :2] for p in sites_est.values()]])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) * 0.65, 0.05)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "constrained site, top view", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6)
    return ax


def plot_site_side_view(
    ax,
    site_true,
    sites_est: Mapping[str, np.ndarray],
    *,
    height_true=None,
    heights_est: Mapping[str, float] | None = None,
    colors=None,
    title=None,
):
    """A constrained site's height z (metres) vs frame, with the constraint plane heights
    (a float, or an array (T,) for a plane that is not horizontal)."""
    colors = colors or method_colors(list(sites_est))
    t = np.arange(len(site_true))
    if height_true is not None:
        ax.axhline(height_true, color="k", lw=0.8, label="true plane")
    for label, h in (heights_est or {}).items():
        if np.ndim(h) == 0:
            ax.axhline(h, color=colors.get(label, "0.5"), lw=0.8, ls=":", label=f"{label} plane")
        else:  # a tilted plane's height below the true site path
            ax.plot(t, h, color=colors.get(label, "0.5"), lw=0.8, ls=":", label=f"{label} plane")
    ax.plot(t, site_true[:, 2], color="k", lw=2.5, alpha=0.35, label="truth")
    for name, p in sites_est.items():
        ax.plot(t, p[:, 2], color=colors.get(name), lw=1.1, label=name)
    ax.set_xlabel("frame")
    ax.set_ylabel("site height z (m)")
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_title(title or "constrained site, side view", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6)
    return ax


def plot_error_vs_parameter(
    ax,
    x,
    median,
    lo=None,
    hi=None,
    *,
    label=None,
    xlabel,
    ylabel,
    logx=False,
    color=None,
    title=None,
):
    """A swept parameter vs an error: median line with a min–max band over seeds.

    Parameters
    ----------
    x : ndarray of shape (n,)
        Parameter values (e.g. the relative constraint weight w; ``logx=True``).
    median, lo, hi : ndarray of shape (n,)
        Median, min and max over seeds of the error (unit in ``ylabel``).
    """
    x = np.asarray(x, dtype=float)
    line = ax.plot(x, median, marker="o", ms=3, lw=1.2, label=label, color=color)[0]
    if lo is not None and hi is not None:
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3, which="both")
    if label:
        ax.legend(fontsize=7)
    return ax


def _crop_box(uvs, w: int, h: int, pad: float = 0.25):
    """The pixel window around all projected joints (plus ``pad`` of its size), in the image."""
    pts = np.concatenate([np.asarray(u).reshape(-1, 2) for u in uvs])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    inside = pts[(pts[:, 0] > -w) & (pts[:, 0] < 2 * w) & (pts[:, 1] > -h) & (pts[:, 1] < 2 * h)]
    if len(inside) == 0:
        return (-0.5, w - 0.5, -0.5, h - 0.5)
    lo, hi = inside.min(0), inside.max(0)
    size = max(float((hi - lo).max()), 20.0)
    mid = (lo + hi) / 2
    half = 0.5 * np.maximum(hi - lo, 0.6 * size) + pad * size
    u0, u1 = max(mid[0] - half[0], -0.5), min(mid[0] + half[0], w - 0.5)
    v0, v1 = max(mid[1] - half[1], -0.5), min(mid[1] + half[1], h - 0.5)
    return (u0, u1, v0, v1)


def figure_overlays(
    frames, uv_true, uv_by_method: Mapping[str, np.ndarray], bones, *, every=20, max_frames=6
):
    """Paper Figs. 1–4 analogue: columns = frames every ``every``, rows = methods.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) uint8
    uv_true : ndarray of shape (T, J, 2)
    uv_by_method : mapping of method to ndarray of shape (T, J, 2)
        Typically gradient-only beside constrained.
    """
    idx = np.arange(0, len(frames), max(1, int(every)))[:max_frames]
    if idx[-1] != len(frames) - 1 and len(idx) < max_frames:
        idx = np.append(idx, len(frames) - 1)
    h, w = frames.shape[1:3]
    box = _crop_box([uv_true[idx], *[uv[idx] for uv in uv_by_method.values()]], w, h)
    aspect = (box[3] - box[2]) / (box[1] - box[0])
    rows = len(uv_by_method)
    fig, axes = plt.subplots(
        rows, len(idx), figsize=(2.6 * len(idx) / aspect, 2.6 * rows + 0.3), squeeze=False
    )
    for r, (name, uv) in enumerate(uv_by_method.items()):
        for c, i in enumerate(idx):
            plot_stick_overlay(
                axes[r, c],
                frames[i],
                uv_true[i],
                uv[i],
                bones,
                title=f"{name}, frame {i}",
                box=box,
            )
    axes[0, 0].legend(loc="lower left", fontsize=6, framealpha=0.7)
    fig.tight_layout()
    return fig


def figure_chronophotograph(
    pos_true, pos_by_method: Mapping[str, np.ndarray], bones, *, every=10, spread=None
):
    """3D chronophotographs, one panel per method, truth vs estimate."""
    n = len(pos_by_method)
    fig = plt.figure(figsize=(4.2 * n, 4.2))
    for k, (name, pos) in enumerate(pos_by_method.items()):
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        plot_chronophotograph_3d(ax, pos_true, pos, bones, every=every, spread=spread)
        ax.set_title(name, fontsize=9)
    fig.tight_layout()
    return fig
