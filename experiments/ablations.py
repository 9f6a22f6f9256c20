"""Ablations: one setting varied at a time, every other setting as in the main run.

=============  ==========================================================  ===================
kind           varied                                                      default methods
=============  ==========================================================  ===================
weights        every constraint weight w = 1e-2 … 1e4 (log steps; the       constrained,
               weight is relative to the pixel block, SiteConstraint)      paper-constrained
noise          image noise σ = 0, 2, 5, 10 grey levels                     gradient, constrained
shading        Lambertian shading on / off                                 gradient, constrained
speed          frame stride 1, 2, 3 of the same rendered motion            gradient, constrained
components     each default-tracker component off in turn (iterations,     gradient, constrained
               pyramid, reference, robust loss)
rounds         the section-3 surface estimation, per round                 estimated
robustness     resolution × shading × speed × noise, three tracker          gradient, constrained
               variants (:mod:`experiments.robustness`)
=============  ==========================================================  ===================

A setting with image noise is run with ``seeds`` render seeds; the tables report the
median and the min–max over seeds (``<metric>``, ``<metric>_min``, ``<metric>_max``) and
the lost runs. Outputs: ``<kind>_<scene>.csv`` (aggregated), ``<kind>_<scene>_runs.csv``
(one row per run), ``<kind>_<scene>.png``. Every (setting, seed, method) is one task of
:func:`experiments.executor.run_tasks` (in this process, on a LocalCluster or on a Dask
scheduler; finished tasks are kept for a rerun).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import geotrack
from experiments import figures as F
from experiments.executor import Render, Track, run_tasks
from experiments.io import save_figure, staged_dir, write_csv, write_json
from geotrack.errors import GeoTrackError

__all__ = [
    "WEIGHTS",
    "NOISE_SIGMAS",
    "STRIDES",
    "COMPONENTS",
    "METRICS",
    "run_ablation",
    "aggregate",
    "component_overrides",
]

WEIGHTS = tuple(float(w) for w in np.logspace(-2, 4, 13))
NOISE_SIGMAS = (0.0, 2.0, 5.0, 10.0)
STRIDES = (1, 2, 3)
#: Summary columns every ablation reports.
METRICS = (
    "joint_rmse_deg",
    "mpjpe_mm",
    "pa_mpjpe_mm",
    "site_err_mm",
    "site_parallel_mm",
    "site_violation_mm",
    "time_ms_median",
)

#: Component → the TrackerOptions override that switches it off.
COMPONENTS = {
    "iterations": {"iterations": 1},
    "pyramid": {"pyramid_levels": 1},
    "reference": {"reference": False, "template_refresh": False},
    "robust loss": {"robust": False},
}

_DEFAULT_METHODS = {
    "weights": ("constrained", "paper-constrained"),
    "noise": ("gradient", "constrained"),
    "shading": ("gradient", "constrained"),
    "speed": ("gradient", "constrained"),
    "components": ("gradient", "constrained"),
    "rounds": ("estimated",),
}


def component_overrides(options=None) -> dict[str, dict]:
    """:data:`COMPONENTS`, checked against the fields of ``options`` (default options)."""
    fields = {f.name for f in dataclasses.fields(options or geotrack.TrackerOptions())}
    for name, override in COMPONENTS.items():
        missing = sorted(set(override) - fields)
        if missing:
            raise GeoTrackError(
                f"ablate components: TrackerOptions has no field(s) {missing} to switch off "
                f"{name!r}; its fields are {sorted(fields)}"
            )
    return dict(COMPONENTS)


def aggregate(runs: pd.DataFrame, keys, metrics=METRICS) -> pd.DataFrame:
    """Median and min–max over seeds of ``metrics``, per ``keys``; ``lost_runs`` counts
    the runs with a lost frame (``lost_frame >= 0``)."""
    keys = list(keys)
    cols = [c for c in metrics if c in runs]
    g = runs.groupby(keys, sort=False)
    med, lo, hi = g[cols].median(), g[cols].min(), g[cols].max()
    out = med.join(lo.add_suffix("_min")).join(hi.add_suffix("_max"))
    out["n_seeds"] = g.size()
    if "lost_frame" in runs:
        out["lost_runs"] = g["lost_frame"].apply(lambda v: int((v >= 0).sum()))
    return out.reset_index()


def _seeds(seed: int, seeds, noise: float) -> list[int]:
    """Render seeds of one setting: noisy settings run every seed of ``seeds`` (default
    ``seed, seed+1, seed+2``), noise-free ones the first (the render seed varies the scene
    as well as the noise)."""
    seeds = list(seeds) if seeds else list(range(seed, seed + 3))
    return seeds if noise > 0 else seeds[:1]


def _tasks(kind, scene, *, seed, seeds, methods, n_frames, width, height, noise_sigma, shading):
    """The sweep's tasks and its parameter column name."""
    render = dict(n_frames=n_frames, width=width, height=height, shading=shading)

    def tasks(r: Render, **kw):
        tags = kw.pop("tags")
        return [Track(r, m, tags={**tags, "seed": r.seed}, **kw) for m in methods]

    out: list[Track] = []
    if kind == "weights":
        for s in _seeds(seed, seeds, noise_sigma):
            r = Render(scene, s, noise_sigma=noise_sigma, **render)
            for w in WEIGHTS:
                out += tasks(r, weight=w, tags={"weight": w})
        return out, "weight"
    if kind == "noise":
        for sigma in NOISE_SIGMAS:
            for s in _seeds(seed, seeds, sigma):
                out += tasks(
                    Render(scene, s, noise_sigma=sigma, **render), tags={"noise_sigma": sigma}
                )
        return out, "noise_sigma"
    if kind == "shading":
        for shade in (True, False):
            for s in _seeds(seed, seeds, noise_sigma):
                r = Render(scene, s, noise_sigma=noise_sigma, **{**render, "shading": shade})
                out += tasks(r, tags={"shading": shade})
        return out, "shading"
    if kind == "speed":
        for s in _seeds(seed, seeds, noise_sigma):
            r = Render(scene, s, noise_sigma=noise_sigma, **render)
            for stride in STRIDES:
                out += tasks(r, stride=stride, tags={"stride": stride})
        return out, "stride"
    if kind == "components":
        overrides = {"none (default)": {}, **component_overrides()}
        for s in _seeds(seed, seeds, noise_sigma):
            r = Render(scene, s, noise_sigma=noise_sigma, **render)
            for name, ov in overrides.items():
                out += tasks(
                    r, options_overrides=ov, tags={"component_off": name, "override": repr(ov)}
                )
        return out, "component_off"
    if kind == "rounds":
        return tasks(Render(scene, seed, noise_sigma=noise_sigma, **render), tags={}), "round"
    raise GeoTrackError(f"unknown ablation {kind!r}")


def _write_rounds(out: Path, scene: str, results) -> Path:
    table = pd.concat([r.surfaces for r in results if len(r.surfaces)], ignore_index=True)
    if table.empty:
        raise GeoTrackError(
            "ablate rounds: no method estimated a surface (use --methods estimated)"
        )
    table.insert(0, "scene", scene)
    path = write_csv(out / f"rounds_{scene}.csv", table, float_format="%.6g")
    err_cols = [
        c
        for c in table
        if c.endswith(("_deg", "_mm"))
        and c not in ("distance_mm", "max_distance_mm", "newton_step_mm")
    ]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    first = table[table["site"] == table["site"].iloc[0]]
    log = _spans_decades(table[err_cols].to_numpy().ravel())
    floor = 1e-3  # on a log axis, errors below this (a known direction: 0) are drawn at it
    for method, g in first.groupby("method", sort=False):
        axes[0].plot(g["round"], g["distance_mm"], marker="o", label=method)
        if "newton_step_mm" in g and g["newton_step_mm"].notna().any():  # the joint method
            axes[0].plot(
                g["round"], g["newton_step_mm"], marker="s", ls="--", label=f"{method}: Newton step"
            )
        chosen = g["best"].astype(bool).to_numpy()  # the round the method returned
        both = g["round"][g["both_directions"].astype(bool)] if "both_directions" in g else []
        if len(both):  # the steps in both directions (EstimateOptions.refine_runs)
            for ax in axes:
                ax.axvspan(both.min() - 0.5, both.max() + 0.5, color="0.92", zorder=0)
        for c in err_cols:
            v = np.maximum(g[c].to_numpy(), floor) if log else g[c].to_numpy()
            line = axes[1].plot(g["round"], v, marker="o", label=f"{method}: {c}")[0]
            axes[1].plot(g["round"][chosen], v[chosen], "*", ms=12, color=line.get_color())
    axes[0].set_ylabel("trajectory-to-surface distance, Newton step (mm)")
    axes[1].set_ylabel("surface error vs truth (deg, mm)")
    if log:
        axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("round (one constrained tracking run each)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle(
        f"{scene}: section-3 surface estimation per round (* = the returned surface; grey: "
        f"steps in both directions; errors < {floor:g} drawn at {floor:g})"
        if log
        else f"{scene}: section-3 surface estimation per round (* = the returned surface; "
        "grey: steps in both directions)",
        fontsize=9,
    )
    fig.tight_layout()
    save_figure(fig, out / f"rounds_{scene}.png")
    plt.close(fig)
    return path


def _spans_decades(values) -> bool:
    """Log axis only for positive values that differ by more than 2x."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return v.size > 1 and v.max() > 2 * v.min()


def _plot(agg: pd.DataFrame, param: str, scene: str, kind: str):
    panels = [
        m for m in ("mpjpe_mm", "joint_rmse_deg", "site_err_mm", "site_violation_mm") if m in agg
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    col = agg[param]
    categorical = pd.api.types.is_bool_dtype(col) or not pd.api.types.is_numeric_dtype(col)
    labels = list(dict.fromkeys(agg[param]))
    units = {
        "mpjpe_mm": "MPJPE (mm)",
        "joint_rmse_deg": "joint-angle RMSE (deg)",
        "site_err_mm": "constrained-site error (mm)",
        "site_violation_mm": "distance to true surface (mm)",
    }
    for ax, metric in zip(axes[0], panels, strict=True):
        for method, g in agg.groupby("method", sort=False):
            x = [labels.index(v) for v in g[param]] if categorical else g[param].to_numpy()
            F.plot_error_vs_parameter(
                ax,
                x,
                g[metric].to_numpy(),
                g[f"{metric}_min"].to_numpy(),
                g[f"{metric}_max"].to_numpy(),
                label=method,
                xlabel=param,
                ylabel=units[metric],
                logx=kind == "weights",
            )
        if categorical:
            ax.set_xticks(range(len(labels)), [str(v) for v in labels], rotation=20, fontsize=7)
        if _spans_decades(agg[metric]):
            ax.set_yscale("log")
    fig.suptitle(f"{scene}: {kind} ablation (median, band = min–max over seeds)", fontsize=9)
    fig.tight_layout()
    return fig


def run_ablation(
    kind: str,
    scene: str,
    *,
    out,
    seed=0,
    seeds=None,
    methods=None,
    n_frames=None,
    width=None,
    height=None,
    noise_sigma=0.0,
    shading=True,
    progress=True,
    workers=1,
    scheduler=None,
    resume=True,
    cells=None,
    metadata=None,
) -> Path:
    """Run one ablation on one scene; returns the aggregated CSV's path.

    ``seeds`` (a list) are the render seeds of the noisy settings (default ``seed`` to
    ``seed + 2``); the tasks run on :func:`experiments.executor.run_tasks` with ``workers``
    or on ``scheduler``, finished ones kept for a rerun (``resume``).
    ``metadata(config, wall_s, methods)`` makes the record written as
    ``<kind>_<scene>_run.json`` (:func:`experiments.run.run_metadata`).
    """
    if kind == "robustness":
        from experiments.robustness import run_robustness

        return run_robustness(
            [scene],
            out=out,
            seeds=seeds,
            cells_patterns=cells,
            methods=methods,
            n_frames=n_frames,
            progress=progress,
            workers=workers,
            scheduler=scheduler,
            resume=resume,
            metadata=metadata,
        )[0]
    t0 = time.perf_counter()
    methods = list(methods or _DEFAULT_METHODS[kind])
    tasks, param = _tasks(
        kind,
        scene,
        seed=seed,
        seeds=seeds,
        methods=methods,
        n_frames=n_frames,
        width=width,
        height=height,
        noise_sigma=noise_sigma,
        shading=shading,
    )
    results = run_tasks(
        tasks,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=progress,
        desc=f"{kind} {scene}",
    )
    with staged_dir(out) as tmp:
        if kind == "rounds":
            _write_rounds(tmp, scene, results)
        else:
            runs = pd.DataFrame([r.summary for r in results])
            runs.insert(0, "scene", scene)
            write_csv(tmp / f"{kind}_{scene}_runs.csv", runs, float_format="%.6g")
            agg = aggregate(runs, [param, "method"])
            agg.insert(0, "scene", scene)
            write_csv(tmp / f"{kind}_{scene}.csv", agg, float_format="%.6g")
            fig = _plot(agg, param, scene, kind)
            save_figure(fig, tmp / f"{kind}_{scene}.png")
            plt.close(fig)
        if metadata is not None:
            config = {
                "kind": kind,
                "scene": scene,
                "seed": seed,
                "seeds": seeds,
                "methods": methods,
                "n_frames": n_frames,
                "width": width,
                "height": height,
                "noise_sigma": noise_sigma,
                "shading": shading,
                "workers": "scheduler" if scheduler else workers,
                "scheduler": scheduler,
            }
            record = metadata(config, time.perf_counter() - t0, methods)
            write_json(tmp / f"{kind}_{scene}_run.json", record)
    return Path(out) / f"{kind}_{scene}.csv"
