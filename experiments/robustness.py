"""The robustness matrix (``python -m experiments.run ablate robustness ski|door|all``).

Cells: resolution {320×240, 640×480, 1280×960} × shading {on, off} × speed {1×, 2×: frame
stride 2 of the same render} × image noise {0, 5 grey levels}, 24 cells; seeds 0–4; the
methods ``gradient`` and ``constrained``; each with the tracker variants of
:data:`VARIANTS` side by side. Every (cell, seed, method, variant) is one task on
:func:`experiments.executor.run_tasks` (finished ones are kept for a rerun).

Outputs in the output directory (``results/ablations/`` by default):

- ``robustness_<scene>.csv``: per (cell, variant, method) the median, min and max over
  seeds of :data:`METRICS` and the number of lost runs (``lost_frame >= 0``);
- ``robustness_<scene>_runs.csv``: one summary row per run;
- ``robustness_<scene>.png``: heat maps, cells × variants, of the median errors;
- ``robustness_<scene>_frames.csv.gz``: frame, status, site and MPJPE error of every frame
  of every run (regenerated, not committed);
- ``robustness_<scene>_detector.csv`` / ``.md``: the loss detector's confusion table from
  those frames (also ``robustness_all_detector.*`` over every scene of the command);
- ``robustness_<scene>_detector_groups.csv``: the same per scene, method and resolution
  (and variant, :func:`detector_groups`; also in the ``.md``);
- ``robustness_<scene>_detector_sweep.csv`` / ``.png``: the same frames re-scored with other
  bounds of ``weakly_determined`` (:func:`detector_sweep`), the trade-off a user makes when
  setting ``TrackerOptions.max_sensitivity_m``;
- ``robustness_<scene>_calibration.csv``: the sensitivity bound against the frames' true
  errors per variant, resolution and method (:func:`bound_calibration`): how often the
  error is within the bound, and whether the bound is larger on bad frames than on good.

The loss detector: a frame is *bad* when its constrained-site error exceeds
:data:`BAD_SITE_MM` or its MPJPE :data:`BAD_MPJPE_MM`, *good* when the site error is below
:data:`GOOD_SITE_MM` and the MPJPE below :data:`GOOD_MPJPE_MM` (frames in between are
neither); an alarm is a status other than ``OK``. Recall = alarms among bad frames
(target :data:`RECALL_TARGET`), false-alarm rate = alarms among good frames (target
:data:`FALSE_ALARM_TARGET`). Frame 0 (the given pose) is not scored. A frame without a
finite pose counts as bad.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import scipy.stats

import geotrack
from experiments.ablations import aggregate
from experiments.executor import Render, Track, run_tasks
from experiments.io import save_figure, staged_dir, write_csv, write_json, write_text
from geotrack.errors import GeoTrackError
from geotrack.tracker import RULE_ISSUES, FrameDiagnostics, FrameStatus, frame_issues, frame_status

__all__ = [
    "RESOLUTIONS",
    "SHADINGS",
    "SPEEDS",
    "NOISE_LEVELS",
    "SEEDS",
    "METHODS",
    "VARIANTS",
    "METRICS",
    "Cell",
    "cells",
    "detector_table",
    "detector_groups",
    "detector_sweep",
    "bound_calibration",
    "rescore",
    "run_robustness",
]

RESOLUTIONS = ((320, 240), (640, 480), (1280, 960))
SHADINGS = (True, False)
SPEEDS = (1, 2)  # frame strides of the same render
NOISE_LEVELS = (0.0, 5.0)  # grey levels of 255
SEEDS = (0, 1, 2, 3, 4)  # dev seeds (docs/protocol.md)
METHODS = ("gradient", "constrained")
#: Tracker variants side by side: name → TrackerOptions overrides (every field for a
#: variant that must not follow the default).
VARIANTS = {
    "default": {},
    "old-default": dataclasses.asdict(geotrack.TrackerOptions.legacy()),
    "reference-off": dataclasses.asdict(
        geotrack.TrackerOptions.legacy(reference=False, template_refresh=False)
    ),
}
#: Summary columns aggregated per cell.
METRICS = ("site_err_mm", "mpjpe_mm", "joint_rmse_deg")
#: Columns of the per-frame table (besides the tags and the tracker's ``diag_*`` evidence).
FRAME_COLUMNS = ("frame", "status", "site_err_mm", "mpjpe_mm")

#: Loss-detector frame classes (mm) and targets.
BAD_SITE_MM = 20.0
BAD_MPJPE_MM = 50.0
GOOD_SITE_MM = 5.0
GOOD_MPJPE_MM = 50.0
RECALL_TARGET = 0.95
FALSE_ALARM_TARGET = 0.05
OK_STATUS = "OK"
#: Bounds (metres) of ``weakly_determined`` the detector sweep re-scores the frames with,
#: ``max_sensitivity_m`` and ``max_site_sensitivity_m`` set alike (1 m: about off).
SWEEP_BOUNDS_M = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 1.0)


@dataclass(frozen=True)
class Cell:
    """One cell of the matrix."""

    width: int
    height: int
    shading: bool
    stride: int
    noise_sigma: float

    @property
    def name(self) -> str:
        shade = "shaded" if self.shading else "albedo"
        return f"{self.width}x{self.height}_{shade}_{self.stride}x_noise{self.noise_sigma:g}"

    def tags(self) -> dict:
        return {"cell": self.name, **dataclasses.asdict(self)}


def cells(patterns=None) -> list[Cell]:
    """The matrix's cells, optionally only those matching any of ``patterns`` (shell-style,
    e.g. ``"640x480_*"`` or ``"*_albedo_2x_*"``)."""
    every = [
        Cell(w, h, shade, stride, noise)
        for (w, h), shade, stride, noise in itertools.product(
            RESOLUTIONS, SHADINGS, SPEEDS, NOISE_LEVELS
        )
    ]
    if not patterns:
        return every
    chosen = [c for c in every if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(c.name, p) for c in every)]
    if unmatched:
        raise GeoTrackError(
            f"--cells {unmatched} match no cell; cells are named like {every[0].name!r} "
            f"(WIDTHxHEIGHT_shaded|albedo_1x|2x_noise0|5), shell patterns allowed"
        )
    return chosen


def tasks(scene: str, *, seeds, cell_list, methods, variants, n_frames=None) -> list[Track]:
    """One task per (cell, seed, method, variant), grouped by render."""
    out = []
    for cell, seed in itertools.product(cell_list, seeds):
        render = Render(
            scene,
            seed,
            n_frames=n_frames,
            width=cell.width,
            height=cell.height,
            noise_sigma=cell.noise_sigma,
            shading=cell.shading,
        )
        for method, (variant, overrides) in itertools.product(methods, variants.items()):
            tags = {"scene": scene, **cell.tags(), "seed": seed, "variant": variant}
            out.append(
                Track(render, method, stride=cell.stride, options_overrides=overrides, tags=tags)
            )
    return out


def _classes(frames: pd.DataFrame):
    site = frames["site_err_mm"].astype(float).fillna(np.inf)
    mpjpe = frames["mpjpe_mm"].astype(float).fillna(np.inf)
    bad = (site > BAD_SITE_MM) | (mpjpe > BAD_MPJPE_MM)
    good = (site < GOOD_SITE_MM) & (mpjpe < GOOD_MPJPE_MM)
    alarm = frames["status"].astype(str) != OK_STATUS
    return bad, good, alarm


def detector_table(frames: pd.DataFrame, by: str = "variant") -> pd.DataFrame:
    """Confusion table of the loss detector per ``by`` value and over all frames."""
    frames = frames[frames["frame"] > 0]
    groups = [(v, g) for v, g in frames.groupby(by, sort=False)] + [("all", frames)]
    rows = []
    for value, g in groups:
        bad, good, alarm = _classes(g)
        n_bad, n_good = int(bad.sum()), int(good.sum())
        hits, false = int((alarm & bad).sum()), int((alarm & good).sum())
        recall = hits / n_bad if n_bad else np.nan
        far = false / n_good if n_good else np.nan
        rows.append(
            {
                by: value,
                "frames": len(g),
                "bad": n_bad,
                "good": n_good,
                "alarms_on_bad": hits,
                "alarms_on_good": false,
                "recall": recall,
                "false_alarm_rate": far,
                "recall_met": bool(recall >= RECALL_TARGET) if n_bad else None,
                "false_alarm_met": bool(far <= FALSE_ALARM_TARGET) if n_good else None,
            }
        )
    return pd.DataFrame(rows)


#: FrameDiagnostics fields :func:`geotrack.tracker.frame_issues` reads, stored in the
#: per-frame table as ``diag_<name>``.
_RULE_FIELDS = (
    "visible_fraction",
    "texture",
    "ncc",
    "ncc_min",
    "ncc_fall",
    "constraint_distance_m",
    "check_distance_m",
    "image_pull_px",
    "sensitivity_m",
    "site_sensitivity_m",
    "check_sensitivity_m",
)
#: Of those, fields that tables written before they existed lack (read as NaN: not measured,
#: which raises no issue, as the tracker then did).
_LATER_FIELDS = ("check_sensitivity_m", "ncc_fall")


def _split(column: pd.Series) -> list[tuple[str, ...]]:
    return [tuple(x for x in str(v).split("|") if x) for v in column.fillna("").astype(str)]


def rescore(frames: pd.DataFrame, options) -> np.ndarray:
    """Whether each frame of the per-frame table would raise an alarm (status not OK) under
    ``options`` (a :class:`geotrack.TrackerOptions`): its evidence, the ``diag_*`` columns,
    goes through :func:`geotrack.tracker.frame_issues` again. The solver's own events
    (``diverged``, ``constraint_far_at_q0``, ...) are kept as recorded. The status does not
    feed back into the tracking, so with the run's own options this gives the recorded
    status (a test checks it)."""
    needed = (*_RULE_FIELDS, "issues", "active_limits")
    frames = frames.assign(
        **{f"diag_{k}": np.nan for k in _LATER_FIELDS if f"diag_{k}" not in frames}
    )
    if "diag_unconfirmed" not in frames:  # a later field too: no body in doubt
        frames = frames.assign(diag_unconfirmed="")
    missing = [f"diag_{k}" for k in needed if f"diag_{k}" not in frames]
    if missing:
        raise GeoTrackError(
            f"the per-frame table has no {missing}: re-score only frames of the tracker's "
            f"methods, written by this version (experiments.robustness)"
        )
    values = {k: frames[f"diag_{k}"].astype(float).to_numpy() for k in _RULE_FIELDS}
    events = [tuple(i for i in v if i not in RULE_ISSUES) for v in _split(frames["diag_issues"])]
    limits = _split(frames["diag_active_limits"])
    unconfirmed = _split(frames["diag_unconfirmed"])
    alarm = np.empty(len(frames), bool)
    for i in range(len(frames)):
        d = FrameDiagnostics(
            iterations=0,
            residual=float("nan"),
            n_points=0,
            constraint_distance_m=values["constraint_distance_m"][i],
            status=FrameStatus.OK,
            seconds=0.0,
            issues=events[i],
            active_limits=limits[i],
            unconfirmed=unconfirmed[i],
            **{k: values[k][i] for k in _RULE_FIELDS if k != "constraint_distance_m"},
        )
        alarm[i] = frame_status(frame_issues(d, options)) is not FrameStatus.OK
    return alarm


def _auc(score: np.ndarray, positive: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counted half (the area under the
    ROC curve, the Mann–Whitney U over n₁ n₀; 0.5: the score does not separate them); NaN
    without both classes."""
    pos, neg = score[positive], score[~positive]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    return float(scipy.stats.mannwhitneyu(pos, neg).statistic / (len(pos) * len(neg)))


#: (error column, bound column) pairs :func:`bound_calibration` compares: the sites' error
#: with the constrained sites' bound and (gradient-only runs, whose sites are checks) with
#: the checked sites' bound (each the largest over the sites), the MPJPE with the body
#: origins' bound (mean over the moving bodies).
CALIBRATION_PAIRS = {
    "site": ("site_err_mm", "diag_site_sensitivity_m"),
    "check": ("site_err_mm", "diag_check_sensitivity_m"),
    "body": ("mpjpe_mm", "diag_sensitivity_m"),
}


def bound_calibration(frames: pd.DataFrame) -> pd.DataFrame:
    """The sensitivity bound (``FrameDiagnostics.site_sensitivity_m``, ``sensitivity_m``)
    against the true error of the same frames, per (scene, variant, resolution, method)
    group present in ``frames`` (frame 0 not counted). For each pair of
    :data:`CALIBRATION_PAIRS` (frames with a finite bound): ``<pair>_covered``, the share
    of frames whose error is within the bound; ``<pair>_ratio_p10/p50/p90``, quantiles of
    error / bound; ``<pair>_bound_good_mm`` / ``_bad_mm``, the median bound on the good and
    the bad frames (as the detector classes them); ``<pair>_auc``, the probability that a
    bad frame has the larger bound than a good one (0.5: the bound does not tell them
    apart, below 0.5: it is larger on the good ones). ``good_in_first_10`` is the share of
    the good frames that are among frames 1–10."""
    frames = frames[frames["frame"] > 0]
    keys = [k for k in ("scene", "variant", "width", "height", "method") if k in frames]
    rows = []
    for key, g in frames.groupby(keys, sort=False) if keys else [((), frames)]:
        bad, good, _ = _classes(g)
        row = dict(zip(keys, key if isinstance(key, tuple) else (key,), strict=True))
        row.update(frames=len(g), good=int(good.sum()), bad=int(bad.sum()))
        row["good_in_first_10"] = (
            float((good & (g["frame"] <= 10)).sum() / good.sum()) if good.any() else np.nan
        )
        for name, (err_col, bound_col) in CALIBRATION_PAIRS.items():
            if bound_col not in g:  # a table written before the field existed
                g = g.assign(**{bound_col: np.nan})
            bound = 1e3 * g[bound_col].astype(float)
            err = g[err_col].astype(float)
            ok = np.isfinite(bound.to_numpy()) & np.isfinite(err.to_numpy())
            ratio = (err / bound)[ok]
            row[f"{name}_frames"] = int(ok.sum())
            row[f"{name}_covered"] = float((ratio <= 1.0).mean()) if ok.any() else np.nan
            for q in (10, 50, 90):
                row[f"{name}_ratio_p{q}"] = float(ratio.quantile(q / 100)) if ok.any() else np.nan
            row[f"{name}_bound_good_mm"] = float(bound[ok & good].median())
            row[f"{name}_bound_bad_mm"] = float(bound[ok & bad].median())
            scored = ok & (good | bad).to_numpy()
            row[f"{name}_auc"] = _auc(bound[scored].to_numpy(), bad[scored].to_numpy())
        rows.append(row)
    return pd.DataFrame(rows)


def detector_sweep(frames: pd.DataFrame, bounds=SWEEP_BOUNDS_M, by: str = "scene") -> pd.DataFrame:
    """Recall and false-alarm rate per ``by`` value (and over all frames) with the bound of
    ``weakly_determined`` (``max_sensitivity_m`` = ``max_site_sensitivity_m``) at each of
    ``bounds``, the other rules at their defaults; the frames as :func:`detector_table`
    scores them."""
    frames = frames[frames["frame"] > 0].reset_index(drop=True)
    bad, good, _ = _classes(frames)
    groups = [(v, (frames[by] == v).to_numpy()) for v in dict.fromkeys(frames[by])]
    groups.append(("all", np.ones(len(frames), bool)))
    rows = []
    for bound in bounds:
        options = geotrack.TrackerOptions(max_sensitivity_m=bound, max_site_sensitivity_m=bound)
        alarm = rescore(frames, options)
        for value, m in groups:
            b, g = bad.to_numpy() & m, good.to_numpy() & m
            rows.append(
                {
                    "bound_mm": 1000.0 * bound,
                    by: value,
                    "bad": int(b.sum()),
                    "good": int(g.sum()),
                    "recall": (alarm & b).sum() / b.sum() if b.any() else np.nan,
                    "false_alarm_rate": (alarm & g).sum() / g.sum() if g.any() else np.nan,
                }
            )
    return pd.DataFrame(rows)


def sweep_markdown(sweep: pd.DataFrame, by: str = "scene") -> str:
    """The sweep as markdown: one row per bound, recall / false alarms per ``by`` value."""

    def pct(v):
        return "–" if pd.isna(v) else f"{100 * v:.1f} %"

    values = list(dict.fromkeys(sweep[by]))
    lines = [
        "| bound (mm) | " + " | ".join(f"{v}: recall / false alarms" for v in values) + " |",
        "|---|" + "---|" * len(values),
    ]
    for bound, g in sweep.groupby("bound_mm", sort=False):
        g = g.set_index(by)
        cells = [f"{pct(g.loc[v, 'recall'])} / {pct(g.loc[v, 'false_alarm_rate'])}" for v in values]
        lines.append(f"| {bound:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def sweep_figure(sweep: pd.DataFrame, name: str, by: str = "scene"):
    """Recall against false-alarm rate, one curve per ``by`` value, a point per bound."""
    fig, ax = plt.subplots(figsize=(4.6, 3.6), layout="constrained")
    for value, g in sweep.groupby(by, sort=False):
        ax.plot(100 * g["false_alarm_rate"], 100 * g["recall"], "o-", ms=3, label=str(value))
        for _, r in g.iterrows():
            if np.isfinite(r["recall"]) and np.isfinite(r["false_alarm_rate"]):
                ax.annotate(
                    f"{r['bound_mm']:g}",
                    (100 * r["false_alarm_rate"], 100 * r["recall"]),
                    fontsize=6,
                    xytext=(2, 2),
                    textcoords="offset points",
                )
    ax.axhline(100 * RECALL_TARGET, color="0.6", lw=0.8, ls="--")
    ax.axvline(100 * FALSE_ALARM_TARGET, color="0.6", lw=0.8, ls="--")
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 101)
    ax.set_xlabel("false alarms on good frames (%)")
    ax.set_ylabel("recall on bad frames (%)")
    ax.set_title(f"{name}: loss detector, weakly_determined bound (mm) swept", fontsize=8)
    ax.legend(fontsize=7)
    return fig


def detector_groups(frames: pd.DataFrame) -> pd.DataFrame:
    """:func:`detector_table` per scene, method and resolution, e.g. ``"ski constrained
    640x480"`` (prefixed by the variant, ``"default: ..."``, when the frames hold several);
    its last row is over all the frames."""
    group = (
        frames["scene"].astype(str)
        + " "
        + frames["method"].astype(str)
        + " "
        + frames["width"].astype(str)
        + "x"
        + frames["height"].astype(str)
    )
    keys = ["scene", "method", "width"]
    if "variant" in frames and frames["variant"].nunique() > 1:
        group = frames["variant"].astype(str) + ": " + group
        keys = ["variant", *keys]
    ordered = frames.assign(group=group).sort_values(keys, kind="stable")
    return detector_table(ordered, by="group")


def detector_markdown(table: pd.DataFrame, by: str = "variant") -> str:
    """The confusion table as markdown (the README includes it)."""

    def pct(v):
        return "–" if pd.isna(v) else f"{100 * v:.1f} %"

    lines = [
        f"| {by} | frames | bad | good | recall (target ≥ {100 * RECALL_TARGET:.0f} %) "
        f"| false alarms (target ≤ {100 * FALSE_ALARM_TARGET:.0f} %) |",
        "|---|---|---|---|---|---|",
    ]
    for _, r in table.iterrows():
        lines.append(
            f"| {r[by]} | {r['frames']} | {r['bad']} | {r['good']} | "
            f"{pct(r['recall'])} ({r['alarms_on_bad']}/{r['bad']}) | "
            f"{pct(r['false_alarm_rate'])} ({r['alarms_on_good']}/{r['good']}) |"
        )
    return "\n".join(lines) + "\n"


def detector_note() -> str:
    """What the detector tables count (their markdown's first paragraph)."""
    return (
        f"Bad frame: site error > {BAD_SITE_MM:g} mm or MPJPE > {BAD_MPJPE_MM:g} mm; good: "
        f"site error < {GOOD_SITE_MM:g} mm and MPJPE < {GOOD_MPJPE_MM:g} mm; alarm: status "
        f"!= {OK_STATUS}; frame 0 not scored.\n\n"
    )


def _write_detector(out: Path, name: str, frames: pd.DataFrame) -> None:
    table = detector_table(frames)
    write_csv(out / f"robustness_{name}_detector.csv", table, float_format="%.6g")
    text = detector_note() + detector_markdown(table)
    if {"scene", "method", "width", "height"} <= set(frames):
        groups = detector_groups(frames)
        write_csv(out / f"robustness_{name}_detector_groups.csv", groups, float_format="%.6g")
        text += "\nPer scene, method and resolution:\n\n" + detector_markdown(groups, "group")
    write_text(out / f"robustness_{name}_detector.md", text)
    mine = frames[frames["variant"] == DEFAULT_VARIANT] if "variant" in frames else frames
    if mine.empty or "diag_sensitivity_m" not in mine:
        return
    sweep = detector_sweep(mine)
    write_csv(out / f"robustness_{name}_detector_sweep.csv", sweep, float_format="%.6g")
    write_csv(
        out / f"robustness_{name}_calibration.csv", bound_calibration(frames), float_format="%.6g"
    )
    fig = sweep_figure(sweep, name)
    save_figure(fig, out / f"robustness_{name}_detector_sweep.png")
    plt.close(fig)


#: Colour range of the heat maps (mm, log scale), the same in every panel and figure.
HEATMAP_RANGE_MM = (0.1, 300.0)


def heatmap(agg: pd.DataFrame, scene: str):
    """Median site error and MPJPE per cell (rows) × variant (columns), one panel per
    (metric, method), one log colour scale (:data:`HEATMAP_RANGE_MM`); lost runs are
    written under the value."""
    from matplotlib.colors import LogNorm

    methods = list(dict.fromkeys(agg["method"]))
    variants = list(dict.fromkeys(agg["variant"]))
    names = list(dict.fromkeys(agg["cell"]))
    metrics = [m for m in ("site_err_mm", "mpjpe_mm") if m in agg]
    panels = list(itertools.product(metrics, methods))
    norm = LogNorm(*HEATMAP_RANGE_MM, clip=True)
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(2.6 + 1.2 * len(variants) * len(panels), 1.6 + 0.34 * len(names)),
        squeeze=False,
        layout="constrained",
    )
    image = None
    for ax, (metric, method) in zip(axes[0], panels, strict=True):
        g = agg[agg["method"] == method].set_index(["cell", "variant"])
        value = np.full((len(names), len(variants)), np.nan)
        lost = np.zeros_like(value)
        for (i, c), (j, v) in itertools.product(enumerate(names), enumerate(variants)):
            if (c, v) in g.index:
                value[i, j] = g.loc[(c, v), metric]
                lost[i, j] = g.loc[(c, v), "lost_runs"] if "lost_runs" in g else 0
        image = ax.imshow(
            np.clip(value, *HEATMAP_RANGE_MM), cmap="viridis", norm=norm, aspect="auto"
        )
        for i, j in itertools.product(range(len(names)), range(len(variants))):
            if np.isfinite(value[i, j]):
                text = f"{value[i, j]:.3g}" + (f"\n{int(lost[i, j])} lost" if lost[i, j] else "")
                dark = norm(np.clip(value[i, j], *HEATMAP_RANGE_MM)) < 0.6
                ax.text(
                    j, i, text, ha="center", va="center", fontsize=6, color="w" if dark else "k"
                )
        ax.set_xticks(range(len(variants)), variants, rotation=30, fontsize=7)
        ax.set_yticks(range(len(names)), names if ax is axes[0][0] else [""] * len(names))
        ax.tick_params(axis="y", labelsize=6)
        ax.set_title(f"{method}: {metric}", fontsize=8)
    fig.colorbar(image, ax=list(axes[0]), fraction=0.02, pad=0.01, label="median (mm)")
    fig.suptitle(f"{scene}: robustness matrix, median over seeds, lost runs noted", fontsize=9)
    return fig


def run_robustness(
    scenes,
    *,
    out,
    seeds=None,
    cells_patterns=None,
    methods=None,
    variants=None,
    n_frames=None,
    progress=True,
    workers=1,
    scheduler=None,
    resume=True,
    metadata=None,
) -> list[Path]:
    """Run the matrix on ``scenes``; returns the aggregated CSV of each scene.

    Parameters
    ----------
    seeds : sequence of int, optional
        Default :data:`SEEDS`.
    cells_patterns : sequence of str, optional
        Shell patterns of the cells to run (default all, see :func:`cells`).
    methods : sequence of str, optional
        Default :data:`METHODS`.
    variants : dict, optional
        Default :data:`VARIANTS`.
    n_frames : int, optional
        Clip length (default the scene's); for quick checks.
    metadata : callable, optional
        ``metadata(config, wall_s, methods)`` makes the record written beside each scene's
        tables as ``robustness_<scene>_run.json`` (and ``robustness_all_run.json`` for
        several scenes; :func:`experiments.run.run_metadata`: commit, machine, versions).
    """
    t0 = time.perf_counter()
    cell_list = cells(cells_patterns)
    seeds = list(SEEDS if seeds is None else seeds)
    methods = list(methods or METHODS)
    variants = dict(VARIANTS if variants is None else variants)
    all_tasks = []
    for scene in scenes:
        all_tasks += tasks(
            scene,
            seeds=seeds,
            cell_list=cell_list,
            methods=methods,
            variants=variants,
            n_frames=n_frames,
        )
    results = run_tasks(
        all_tasks,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=progress,
        desc="robustness",
    )
    by_scene = {}
    for scene in scenes:
        mine = [r for r in results if r.summary["scene"] == scene]
        runs = pd.DataFrame([r.summary for r in mine])
        cols = [*TAG_COLUMNS, "method", *FRAME_COLUMNS]
        frames = pd.concat(
            [r.frames[[c for c in r.frames if c in cols or c.startswith("diag_")]] for r in mine],
            ignore_index=True,
        )
        by_scene[scene] = (runs, frames)
    config = {
        "kind": "robustness",
        "scenes": list(scenes),
        "seeds": seeds,
        "cells": [c.name for c in cell_list],
        "methods": methods,
        "variants": variants,
        "n_frames": n_frames,
        "workers": "scheduler" if scheduler else workers,
        "scheduler": scheduler,
    }
    record = metadata(config, time.perf_counter() - t0, methods) if metadata else None
    return write_outputs(out, by_scene, record)


#: Columns that say which run a row belongs to (besides ``method``).
KEYS = ["cell", "width", "height", "shading", "stride", "noise_sigma", "variant", "method"]
TAG_COLUMNS = ["scene", *KEYS[:-1], "seed"]
#: The issue's acceptance rule: in every cell the default's constrained error is at most
#: this factor times the better of the other variants, and it loses no run they keep.
CRITERION_FACTOR = 1.5
DEFAULT_VARIANT = "default"


def criterion_table(agg: pd.DataFrame, method: str = "constrained") -> pd.DataFrame:
    """Per cell: the default's median site error against the best other variant's, and
    lost runs; ``ratio <= CRITERION_FACTOR`` and no extra lost run pass."""
    g = agg[agg["method"] == method]
    rows = []
    for cell, c in g.groupby("cell", sort=False):
        mine = c[c["variant"] == DEFAULT_VARIANT]
        others = c[c["variant"] != DEFAULT_VARIANT]
        if mine.empty or others.empty:
            continue
        best = others.loc[others["site_err_mm"].idxmin()]
        err = float(mine["site_err_mm"].iloc[0])
        lost = int(mine["lost_runs"].iloc[0]) if "lost_runs" in mine else 0
        kept_by_other = int(others["lost_runs"].min()) if "lost_runs" in others else 0
        ratio = err / float(best["site_err_mm"]) if best["site_err_mm"] > 0 else np.nan
        rows.append(
            {
                "cell": cell,
                "default_site_err_mm": err,
                "best_other": best["variant"],
                "best_other_site_err_mm": float(best["site_err_mm"]),
                "ratio": ratio,
                "default_lost_runs": lost,
                "fewest_other_lost_runs": kept_by_other,
                "passed": bool(ratio <= CRITERION_FACTOR and lost <= kept_by_other),
            }
        )
    return pd.DataFrame(rows)


def write_outputs(out, by_scene: dict, record: dict | None = None) -> list[Path]:
    """Write the matrix's tables and figures for ``{scene: (runs, frames)}`` (one summary
    row per run; the per-frame rows with the tracker's ``diag_*`` evidence) into ``out``;
    ``record`` (the run's provenance) as each table set's ``_run.json``."""
    paths = []
    every_frame = []
    with staged_dir(out) as tmp:
        for scene, (runs, frames) in by_scene.items():
            write_csv(tmp / f"robustness_{scene}_runs.csv", runs, float_format="%.6g")
            agg = aggregate(runs, KEYS, METRICS)
            agg.insert(0, "scene", scene)
            write_csv(tmp / f"robustness_{scene}.csv", agg, float_format="%.6g")
            criterion = criterion_table(agg)
            if not criterion.empty:  # one variant alone: nothing to compare
                write_csv(tmp / f"robustness_{scene}_criterion.csv", criterion, float_format="%.6g")
            write_csv(
                tmp / f"robustness_{scene}_frames.csv.gz",
                frames,
                float_format="%.6g",
                compression={"method": "gzip", "mtime": 0},
            )
            _write_detector(tmp, scene, frames)
            every_frame.append(frames)
            fig = heatmap(agg, scene)
            save_figure(fig, tmp / f"robustness_{scene}.png")
            plt.close(fig)
            paths.append(Path(out) / f"robustness_{scene}.csv")
            if record is not None:
                write_json(tmp / f"robustness_{scene}_run.json", record)
        if len(by_scene) > 1:
            _write_detector(tmp, "all", pd.concat(every_frame, ignore_index=True))
            if record is not None:
                write_json(tmp / "robustness_all_run.json", record)
    return paths
