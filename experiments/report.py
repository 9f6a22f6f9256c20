"""Write a scene's results directory: tables, markdown summary, trajectories, figures.

Layout of ``results/<scene>/``::

    metrics.csv       one row per frame × method (units in the column names)
    summary.csv/.md   one row per method
    surfaces.csv      per-round errors of estimated surfaces (if any method estimated one)
    run.json          config, seed, package versions, git commit, machine, wall time
    trajectories/<method>_qpos.csv, trajectories/truth_qpos.csv
    trajectories/tum/<method>/<body>.txt, site_<site>.txt (and tum/truth/)
    fig_overlays.png (default tracker), fig_overlays_paper.png (the literal method),
    fig_chronophotograph.png, fig_error_vs_frame.png, fig_site.png
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from experiments import figures as F
from experiments.evaluate import body_trajectory, truth_of
from experiments.export import write_qpos_csv, write_tum
from experiments.io import save_figure, write_csv, write_text
from experiments.methods import site_groups
from geotrack.surfaces import Curve, Cylinder, Plane

__all__ = [
    "markdown_table",
    "write_tables",
    "write_trajectories",
    "write_figures",
    "SUMMARY_COLUMNS",
]

#: The columns of summary.md (summary.csv has them all).
SUMMARY_COLUMNS = [
    "method",
    "joint_rmse_deg",
    "mpjpe_mm",
    "mpjpe_root_rel_mm",
    "pa_mpjpe_mm",
    "accel_err_mm_per_frame2",
    "reproj_px",
    "site_err_mm",
    "site_normal_mm",
    "site_parallel_mm",
    "site_violation_mm",
    "lost_frame",
    "time_ms_median",
]


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "–"
        return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def markdown_table(df: pd.DataFrame, columns=None) -> str:
    """A GitHub markdown table of ``df`` (3 significant digits)."""
    cols = [c for c in (columns or list(df.columns)) if c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df[cols].iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def write_tables(out: Path, scene: str, results: Mapping, config: dict) -> pd.DataFrame:
    """metrics.csv, summary.csv, summary.md, surfaces.csv; returns the summary table."""
    metrics = pd.concat([r.frames for r in results.values()], ignore_index=True)
    write_csv(out / "metrics.csv", metrics, float_format="%.6g")
    summary = pd.DataFrame([r.summary for r in results.values()])
    write_csv(out / "summary.csv", summary, float_format="%.6g")
    surfaces = [r.surfaces for r in results.values() if len(r.surfaces)]
    md = [
        f"# {scene}: summary\n",
        f"{config.get('n_frames')} frames, {config.get('width')}x{config.get('height')}, "
        f"noise σ = {config.get('noise_sigma')}, shading = {config.get('shading')}, "
        f"seed = {config.get('seed')}"
        + (
            f", {config['n_cameras']} cameras (all views tracked; scores, figures and videos "
            "of the first)"
            if config.get("n_cameras", 1) > 1
            else ""
        )
        + ". Means over frames; lost_frame = first frame with "
        f"MPJPE > {summary['lost_threshold_mm'].iloc[0]:g} mm (−1: never). Definitions: "
        "results/METRICS.md.\n",
        markdown_table(summary, SUMMARY_COLUMNS),
    ]
    if surfaces:
        table = pd.concat(surfaces, ignore_index=True)
        write_csv(out / "surfaces.csv", table, float_format="%.6g")
        md += ["\n## Estimated surfaces per round (section 3)\n", markdown_table(table)]
    md += ["\n## Methods\n"] + [
        f"- `{r.name}`: {r.description}" + (f" — {r.output.note}" if r.output.note else "")
        for r in results.values()
    ]
    write_text(out / "summary.md", "\n".join(md) + "\n")
    return summary


def write_trajectories(out: Path, seq, model, results: Mapping) -> None:
    """qpos CSVs and TUM files (bodies and constrained sites) of the truth and every method."""
    d = out / "trajectories"
    sites = list(site_groups(seq.constraints))
    write_qpos_csv(d / "truth_qpos.csv", model, seq.qpos, seq.fps)
    write_tum(d / "tum" / "truth", model, seq.qpos, seq.fps, sites)
    for name, r in results.items():
        write_qpos_csv(d / f"{name}_qpos.csv", model, r.output.qpos, seq.fps)
        write_tum(d / "tum" / name, model, r.output.qpos, seq.fps, sites)


def _pick(results: Mapping, preferred) -> list[str]:
    names = [n for n in preferred if n in results]
    return names or list(results)[:2]


def _best_surface(result, site):
    rows = [r for r in result.output.surfaces if site in r["site"].split("+") and r.get("best")]
    return rows[0]["surface"] if rows else None


def _split(locus) -> list:
    return [locus.a, locus.b] if isinstance(locus, Curve) else [locus]


def plot_site_panels(axes, scene_truth, results: Mapping, site: str, colors) -> None:
    """Two panels for a constrained site: door-like (cylinder) → top + side view;
    plane-only (ski) → distance to the true plane and along-plane drift vs frame."""
    loci = scene_truth.loci[site]
    surfaces = [s for locus in loci for s in _split(locus)]
    sites_est = {
        n: r.frames[[f"site_{site}_{k}_m" for k in "xyz"]].to_numpy() for n, r in results.items()
    }
    cyl = next((s for s in surfaces if isinstance(s, Cylinder)), None)
    if cyl is not None:
        plane = next((s for s in surfaces if isinstance(s, Plane)), None)
        est_circles, est_heights = {}, {}
        for n, r in results.items():
            best = _best_surface(r, site)
            for s in _split(best) if best is not None else []:
                if isinstance(s, Cylinder):
                    est_circles[n] = (s.point[:2], s.radius)
                elif isinstance(s, Plane):  # height of the plane below the true path
                    xy = scene_truth.sites[site][:, :2]
                    est_heights[n] = (s.offset - xy @ s.normal[:2]) / s.normal[2]
        F.plot_site_top_view(
            axes[0],
            scene_truth.sites[site],
            sites_est,
            circle_true=(cyl.point[:2], cyl.radius),
            circles_est=est_circles,
            colors=colors,
            title=f"{site}: from above (hinge cylinder)",
        )
        F.plot_site_side_view(
            axes[1],
            scene_truth.sites[site],
            sites_est,
            height_true=None if plane is None else plane.offset / plane.normal[2],
            heights_est=est_heights,
            colors=colors,
            title=f"{site}: from the side (handle plane)",
        )
        return
    F.plot_series_vs_frame(
        axes[0],
        {n: r.frames[f"site_{site}_violation_mm"].to_numpy() for n, r in results.items()},
        ylabel="distance to true surface (mm)",
        colors=colors,
        logy=True,
        title=f"{site}: distance to the slope",
    )
    F.plot_series_vs_frame(
        axes[1],
        {n: r.frames[f"site_{site}_parallel_mm"].to_numpy() for n, r in results.items()},
        ylabel="error parallel to surface (mm)",
        colors=colors,
        title=f"{site}: drift along the slope",
    )


def _shared_legend(fig, axes) -> None:
    """One legend under the panels instead of one per panel (nine methods hide the data)."""
    handles, labels = {}, []
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in handles:
                handles[label] = h
                labels.append(label)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(
        [handles[k] for k in labels],
        labels,
        loc="lower center",
        ncol=min(len(labels), 6),
        fontsize=7,
        frameon=False,
    )


def write_figures(out: Path, seq, model, results: Mapping, *, every=None) -> list[Path]:
    """The scene's standard figures (see the module docstring)."""
    colors = F.method_colors(list(results))
    bones = F.bones_from_parents(model.model.body_parentid)
    truth = truth_of(seq, model)
    t = len(seq.frames)
    every = every or max(1, t // 5)
    cam = seq.camera
    n_b = truth.bodies.shape[1]

    def uv(bodies):
        return cam.project(bodies.reshape(-1, 3)).reshape(len(bodies), n_b, 2)

    est_bodies = {n: body_trajectory(model, r.output.qpos) for n, r in results.items()}
    paths = []
    pair = _pick(results, ["gradient", "constrained", "estimated"])
    fig = F.figure_overlays(
        np.asarray(seq.frames),
        uv(truth.bodies),
        {n: uv(est_bodies[n]) for n in pair},
        bones,
        every=every,
    )
    paths.append(save_figure(fig, out / "fig_overlays.png"))
    plt.close(fig)
    literal = [n for n in ("paper-gradient", "paper-constrained") if n in results]
    if literal:  # the paper's own method, gradient-only beside constrained (Figs. 1-4)
        fig = F.figure_overlays(
            np.asarray(seq.frames),
            uv(truth.bodies),
            {n: uv(est_bodies[n]) for n in literal},
            bones,
            every=every,
        )
        paths.append(save_figure(fig, out / "fig_overlays_paper.png"))
        plt.close(fig)

    pair = _pick(results, ["gradient", "constrained"])
    travel = np.linalg.norm(truth.bodies[-1, truth.root] - truth.bodies[0, truth.root])
    spread = None if travel > 0.5 else np.array([0.35, 0.0, 0.0])  # door opener barely walks
    fig = F.figure_chronophotograph(
        truth.bodies,
        {n: est_bodies[n] for n in pair},
        bones,
        every=max(1, -(-t // 6)),
        spread=spread,
    )
    paths.append(save_figure(fig, out / "fig_chronophotograph.png"))
    plt.close(fig)

    panels = [("mpjpe_mm", "MPJPE (mm)"), ("joint_err_rms_deg", "joint-angle error, RMS (deg)")]
    if truth.sites:
        panels.append(("site_err_mm", "constrained-site error (mm)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), squeeze=False)
    for ax, (col, label) in zip(axes[0], panels, strict=True):
        F.plot_error_vs_frame(
            ax,
            {n: r.frames[col].to_numpy() for n, r in results.items()},
            ylabel=label,
            colors=colors,
            logy=True,
        )
    _shared_legend(fig, axes[0])
    paths.append(save_figure(fig, out / "fig_error_vs_frame.png"))
    plt.close(fig)

    sites = list(truth.sites)
    if sites:
        fig, axes = plt.subplots(len(sites), 2, figsize=(10, 3.8 * len(sites)), squeeze=False)
        for row, site in zip(axes, sites, strict=True):
            plot_site_panels(row, truth, results, site, colors)
        _shared_legend(fig, axes.ravel())
        paths.append(save_figure(fig, out / "fig_site.png"))
        plt.close(fig)
    return paths
