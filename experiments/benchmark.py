"""The benchmark: scenes × seeds × methods, medians over seeds with confidence intervals.

``python -m experiments.run benchmark [--scenes ski,door] [--seeds 100-109] [--methods ...]
[--frames N] [--cameras N] [--workers N | --scheduler tcp://HOST:PORT] --out DIR`` writes to
``DIR`` (with ``--cameras N`` every run tracks N cameras' views and is scored on the first):

- ``leaderboard.csv``: one row per (scene, method, metric) with ``median``, ``ci_low``,
  ``ci_high``, ``n`` (seeds with a finite value) and ``interval`` (how the interval was
  made, see :func:`median_interval`), for every numeric column of the summary rows;
- ``leaderboard.md``: the :data:`HEADLINE` metrics per scene as markdown tables;
- ``runs.csv``: one summary row per (scene, seed, method);
- ``surfaces.csv``: for the methods that estimate their surfaces (section 3), the error of
  every round's surface against the true locus, per (scene, seed, method, site, round);
  ``best`` marks the surface the track used, ``photometric``, ``newton_step_mm``,
  ``accepted`` and ``pull_px`` (:func:`geotrack.estimate.image_pull`) what the estimation
  saw at that round, ``both_directions`` whether it was a step in both directions
  (``EstimateOptions.refine_runs``) (written only when such a method ran);
- ``detector.csv``, ``detector.md``: the loss detector scored on every frame of every run,
  per scene and method (:func:`detector_rows`; bad, good and alarm as in
  :mod:`experiments.robustness`);
- ``run.json``: settings, seeds, worker count, wall time, commit, versions.

The protocol (dev seeds 0–9 for tuning, test seeds 100–109 for reporting) is written in
``docs/protocol.md``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from experiments.executor import Render, Track, run_tasks
from experiments.io import staged_dir, write_csv, write_json, write_text
from experiments.methods import get_methods
from experiments.robustness import detector_markdown, detector_note, detector_table

__all__ = [
    "DEV_SEEDS",
    "TEST_SEEDS",
    "HEADLINE",
    "median_interval",
    "leaderboard",
    "leaderboard_markdown",
    "run_benchmark",
]

DEV_SEEDS = tuple(range(10))  # tuning allowed
TEST_SEEDS = tuple(range(100, 110))  # never used to choose anything
#: The leaderboard's headline metrics (leaderboard.md); a missing one is noted, not fatal.
HEADLINE = (
    "mpjpe_mm",
    "mpjpe_root_rel_mm",
    "pa_mpjpe_mm",
    "accel_err_mm_per_frame2",
    "site_err_mm",
    "joint_rmse_deg",
)
#: Numeric summary columns that are settings or bookkeeping, not metrics.
NOT_METRICS = ("seed", "n_frames", "lost_threshold_mm", "lost_frame")
#: Bootstrap of the median: 95 % percentile interval, fixed resampling seed, and below
#: this many seeds the min–max range instead.
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
MIN_BOOTSTRAP_N = 5


def median_interval(values) -> dict:
    """Median of the finite ``values`` with an interval.

    Returns
    -------
    dict
        ``median``, ``ci_low``, ``ci_high``, ``n`` and ``interval``: ``"bootstrap95"``
        (scipy.stats.bootstrap percentile interval of the median, resampling seed
        :data:`BOOTSTRAP_SEED`, deterministic) when ``n >= MIN_BOOTSTRAP_N``, else
        ``"min-max"``; ``"none"`` when there is no finite value.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return {"median": np.nan, "ci_low": np.nan, "ci_high": np.nan, "n": 0, "interval": "none"}
    med = float(np.median(v))
    if n < MIN_BOOTSTRAP_N:
        return {"median": med, "ci_low": v.min(), "ci_high": v.max(), "n": n, "interval": "min-max"}
    if np.all(v == v[0]):  # every resample has the same median
        return {"median": med, "ci_low": med, "ci_high": med, "n": n, "interval": "bootstrap95"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        res = stats.bootstrap(
            (v,),
            np.median,
            confidence_level=CONFIDENCE,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method="percentile",
            vectorized=True,
            rng=np.random.default_rng(BOOTSTRAP_SEED),
        )
    ci = res.confidence_interval
    return {
        "median": med,
        "ci_low": float(ci.low),
        "ci_high": float(ci.high),
        "n": n,
        "interval": "bootstrap95",
    }


def metric_columns(runs: pd.DataFrame) -> list[str]:
    """Every numeric summary column that is a metric (new ones appear automatically)."""
    return [
        c
        for c in runs.columns
        if c not in NOT_METRICS
        and pd.api.types.is_numeric_dtype(runs[c])
        and not pd.api.types.is_bool_dtype(runs[c])
    ]


def leaderboard(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (scene, method, metric): the median over seeds with its interval."""
    rows = []
    metrics = metric_columns(runs)
    for (scene, method), g in runs.groupby(["scene", "method"], sort=False):
        for metric in metrics:
            rows.append({"scene": scene, "method": method, "metric": metric})
            rows[-1].update(median_interval(g[metric]))
    return pd.DataFrame(
        rows, columns=["scene", "method", "metric", "median", "ci_low", "ci_high", "n", "interval"]
    )


def _fmt(v: float) -> str:
    if not np.isfinite(v):
        return "–"
    return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"


def headline(board: pd.DataFrame) -> tuple[list[str], list[str]]:
    """(:data:`HEADLINE` metrics present in ``board``, those missing)."""
    present = set(board["metric"])
    return [m for m in HEADLINE if m in present], [m for m in HEADLINE if m not in present]


def scene_markdown(board: pd.DataFrame, runs: pd.DataFrame, scene: str) -> str:
    """The headline table of one scene: median [interval] per method, and lost runs."""
    shown, _ = headline(board)
    b = board[board["scene"] == scene]
    lines = [
        "| method | " + " | ".join(shown) + " | lost runs |",
        "|---|" + "---|" * (len(shown) + 1),
    ]
    for method in dict.fromkeys(b["method"]):
        cells = []
        for metric in shown:
            r = b[(b["method"] == method) & (b["metric"] == metric)].iloc[0]
            cells.append(f"{_fmt(r['median'])} [{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]")
        g = runs[(runs["scene"] == scene) & (runs["method"] == method)]
        lost = int((g["lost_frame"] >= 0).sum()) if "lost_frame" in g else 0
        lines.append(f"| {method} | " + " | ".join(cells) + f" | {lost}/{len(g)} |")
    return "\n".join(lines) + "\n"


def seed_set(seeds) -> str:
    """'test', 'dev' or 'custom' for a list of seeds (docs/protocol.md)."""
    s = set(seeds)
    return "test" if s <= set(TEST_SEEDS) else "dev" if s <= set(DEV_SEEDS) else "custom"


def leaderboard_markdown(board: pd.DataFrame, runs: pd.DataFrame, meta: dict) -> str:
    shown, missing = headline(board)
    kinds = sorted(set(board["interval"]) - {"none"})
    lines = [
        "# Leaderboard\n",
        f"Seeds {meta['seeds']} ({seed_set(meta['seeds'])} seeds, docs/protocol.md), "
        f"{meta['workers']} worker(s), wall time {meta['wall_time_s']:.0f} s. "
        + (
            f"{meta['n_cameras']} cameras (all views tracked; scored on the first). "
            if meta.get("n_cameras", 1) > 1
            else ""
        )
        + "Each cell: "
        "median over seeds [interval]; interval = "
        + ", ".join(
            {
                "bootstrap95": "95 % bootstrap CI of the median",
                "min-max": f"min–max (fewer than {MIN_BOOTSTRAP_N} seeds)",
            }[k]
            for k in kinds
        )
        + ". A run is lost when its MPJPE exceeds the lost threshold at some frame.\n",
    ]
    if missing:
        lines.append(f"Not in this run's summary rows (skipped): {', '.join(missing)}.\n")
    for scene in dict.fromkeys(board["scene"]):
        lines += [f"## {scene}\n", scene_markdown(board, runs, scene)]
    return "\n".join(lines)


def tasks(
    scenes, seeds, methods, *, n_frames=None, width=None, height=None, n_cameras=1
) -> list[Track]:
    return [
        Track(
            Render(scene, seed, n_frames=n_frames, width=width, height=height, n_cameras=n_cameras),
            method,
            tags={"scene": scene, "seed": seed},
        )
        for scene in scenes
        for seed in seeds
        for method in methods
    ]


def run_benchmark(
    scenes,
    *,
    out,
    seeds=TEST_SEEDS,
    methods,
    n_frames=None,
    width=None,
    height=None,
    n_cameras=1,
    workers=1,
    scheduler=None,
    progress=True,
    resume=True,
    metadata=None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run the benchmark and write ``out``; returns (leaderboard, runs).

    ``n_cameras`` > 1 renders that many cameras and the methods (all with
    ``Method.views``) track every view. ``metadata(config, wall_s, methods)`` makes the
    run.json record (experiments.run).
    """
    t0 = time.perf_counter()
    seeds = list(seeds)
    get_methods(methods, n_cameras=n_cameras)  # refused before any render
    results = run_tasks(
        tasks(
            scenes,
            seeds,
            methods,
            n_frames=n_frames,
            width=width,
            height=height,
            n_cameras=n_cameras,
        ),
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        progress=progress,
        desc="benchmark",
    )
    runs = pd.DataFrame([r.summary for r in results])
    surfaces = surface_rows(results)
    detector = detector_rows(results)
    board = leaderboard(runs)
    wall = time.perf_counter() - t0
    config = {
        "scenes": list(scenes),
        "seeds": seeds,
        "seed_set": seed_set(seeds),
        "methods": list(methods),
        "n_frames": n_frames,
        "width": width,
        "height": height,
        "n_cameras": n_cameras,
        "workers": "scheduler" if scheduler else workers,
        "scheduler": scheduler,
    }
    meta = {
        "seeds": seeds,
        "workers": config["workers"],
        "wall_time_s": wall,
        "n_cameras": n_cameras,
    }
    with staged_dir(out) as tmp:
        write_csv(tmp / "runs.csv", runs, float_format="%.6g")
        write_csv(tmp / "leaderboard.csv", board, float_format="%.6g")
        if len(surfaces):
            write_csv(tmp / "surfaces.csv", surfaces, float_format="%.6g")
        if len(detector):
            write_csv(tmp / "detector.csv", detector, float_format="%.6g")
            write_text(tmp / "detector.md", detector_note() + detector_markdown(detector, "run"))
        write_text(tmp / "leaderboard.md", leaderboard_markdown(board, runs, meta))
        record = metadata(config, wall, methods) if metadata else {"config": config}
        write_json(tmp / "run.json", record)
    return board, runs


def detector_rows(results) -> pd.DataFrame:
    """The loss detector's confusion table over the frames of ``results`` (one row per
    ``"<scene> <method>"``, then ``all``): bad frames flagged (recall), good frames
    flagged (false alarms), as :func:`experiments.robustness.detector_table` scores the
    matrix; empty when no run has per-frame statuses and site errors."""
    cols = ["scene", "method", "frame", "status", "site_err_mm", "mpjpe_mm"]
    parts = [r.frames[cols] for r in results if set(cols) <= set(r.frames)]
    if not parts:
        return pd.DataFrame()
    frames = pd.concat(parts, ignore_index=True)
    frames.insert(0, "run", frames["scene"].astype(str) + " " + frames["method"].astype(str))
    return detector_table(frames, by="run")


def surface_rows(results) -> pd.DataFrame:
    """The estimated surfaces' errors of ``results`` (:class:`experiments.runner.MethodResult`),
    one row per (scene, seed, method, site, round); empty when no method estimated one."""
    parts = []
    for r in results:
        if len(r.surfaces):
            tags = {k: r.summary[k] for k in ("scene", "seed")}
            parts.append(r.surfaces.assign(**tags))
    if not parts:
        return pd.DataFrame()
    table = pd.concat(parts, ignore_index=True)
    first = ["scene", "seed", "method"]
    return table[first + [c for c in table.columns if c not in first]]


def read(out) -> pd.DataFrame:
    """``leaderboard.csv`` of a benchmark directory."""
    return pd.read_csv(Path(out) / "leaderboard.csv")
