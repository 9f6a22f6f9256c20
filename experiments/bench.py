"""Benchmark: time per frame and accuracy of geotrack against flow-then-fit baselines.

Usage::

    python -m experiments.bench [--scene door] [--frames N] [--repeat K]
        [--width W --height H] [--methods a,b] [--no-scaling] [--scaling-frames N]
        [--out DIR] [--no-progress]

In one process, on the same rendered frames, every method tracks the clip ``--repeat``
times (methods interleaved inside each repeat, so slow phases of a shared machine hit all
methods alike):

- geotrack: ``paper-constrained`` (``TrackerOptions.paper()`` + the scene's constraints),
  ``gradient`` and ``constrained`` (``TrackerOptions()`` without / with constraints);
- each flow-then-fit baseline of :data:`geotrack.baselines.BASELINES`, without and with
  constraints (``<id>`` / ``<id>-constrained``); their flow time (dense flow, or KLT
  detection + tracking) and the rest (model rendering + fit) are reported separately;
- ``flow-only:<id>``: the optical flow alone on every consecutive pair (KLT: up to 600
  corners detected in the true body mask of frame t, tracked to t + 1 and back).

Per method: the median over frames (frame 0, the given pose, excluded) of ms/frame in
each repeat; the table shows the median of those over repeats and their min–max, the
ratio to geotrack ``constrained``, and the accuracy of the first repeat (all methods are
deterministic): constrained-site error and MPJPE, mm, from :mod:`experiments.evaluate`
(the definitions of results/METRICS.md). Written to ``results/bench/<scene>.csv``.

Scaling (unless ``--no-scaling``): geotrack ``constrained`` per frame at 320x240, 640x480
and 1280x960 (``--scaling-frames`` frames each, from the middle of the clip, where the body
moves — the door's first 20 frames are still), and at the default resolution with the
right arm's joints only, the scene's tracked joints, and every joint of the body →
``results/bench/scaling.csv`` and ``scaling.png``.

BLAS threads: the timed runs hold BLAS to one thread (``threadpoolctl``). The solves are
tiny (n_dofs ≤ 40), and on the shared 2-core machine waking OpenBLAS's thread pool for each
of them cost ~10 ms under load (measured 2026-12-12: one 4-iteration fit of 5,400 points,
110 ms with the default pool, 33 ms with one thread). OpenCV keeps its own threads
(``cv2.getNumThreads()``, recorded in the CSV), as a user's flow would.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from threadpoolctl import threadpool_info, threadpool_limits

import geotrack
from experiments.cli import Parser, UsageError, check_out, cli_main, positive_int, progress_bars
from experiments.evaluate import frame_table, summary_row, truth_of
from experiments.io import save_figure, write_csv
from experiments.methods import MethodOutput
from geotrack.baselines import BASELINES, DENSE_METHODS, KLTOptions
from geotrack.baselines.flow import dense_flow, to_gray
from geotrack.baselines.klt import detect_features, track_features

__all__ = [
    "BenchMethod",
    "bench_methods",
    "time_methods",
    "time_flow_only",
    "bench_table",
    "scaling_table",
    "plot_scaling",
    "parser",
    "run",
    "main",
]

log = logging.getLogger(__name__)

OUT = Path("results") / "bench"  # under the current directory, never inside the package
REFERENCE = "constrained"  # the ratio column is relative to geotrack's default + constraints
RESOLUTIONS = ((320, 240), (640, 480), (1280, 960))
ARM_BODIES = ("upper_arm_r", "lower_arm_r", "hand_r")


@dataclass(frozen=True)
class BenchMethod:
    """A timed method: ``fn(frames, camera, model, q0, constraints) -> TrackResult``."""

    name: str
    kind: str  # "geotrack" or "baseline"
    constrained: bool
    fn: Callable


def _geotrack(options: Callable[[], geotrack.TrackerOptions], constrained: bool):
    def fn(frames, camera, model, q0, constraints):
        return geotrack.track(
            frames,
            camera,
            model,
            q0,
            constraints=constraints if constrained else (),
            options=options(),
        )

    return fn


def _baseline(name: str, constrained: bool):
    def fn(frames, camera, model, q0, constraints):
        return BASELINES[name](
            frames, camera, model, q0, constraints=constraints if constrained else ()
        )

    return fn


def bench_methods() -> dict[str, BenchMethod]:
    """Every benchmarked method by name, in table order."""
    out = [
        BenchMethod(
            "paper-constrained", "geotrack", True, _geotrack(geotrack.TrackerOptions.paper, True)
        ),
        BenchMethod("gradient", "geotrack", False, _geotrack(geotrack.TrackerOptions, False)),
        BenchMethod("constrained", "geotrack", True, _geotrack(geotrack.TrackerOptions, True)),
    ]
    for name in BASELINES:
        out.append(BenchMethod(name, "baseline", False, _baseline(name, False)))
        out.append(BenchMethod(f"{name}-constrained", "baseline", True, _baseline(name, True)))
    return {m.name: m for m in out}


def time_methods(seq, model, methods, repeat: int) -> dict[str, list]:
    """Track ``seq`` with each method ``repeat`` times; TrackResults per method (each run's
    wall time logged at INFO level)."""
    results: dict[str, list] = {m.name: [] for m in methods}
    cons = tuple(seq.constraints)
    for k in range(repeat):
        for m in methods:
            t0 = time.perf_counter()
            res = m.fn(seq.frames, seq.camera, model, seq.qpos[0], cons)
            results[m.name].append(res)
            log.info(
                "  repeat %d/%d %-28s %6.1f s", k + 1, repeat, m.name, time.perf_counter() - t0
            )
    return results


def time_flow_only(seq, methods, repeat: int) -> dict[str, list[np.ndarray]]:
    """ms per frame pair of the optical flow alone, ``repeat`` arrays of (T − 1,) each."""
    grays = [to_gray(f) for f in seq.frames]
    masks = np.asarray(seq.segmentation) >= 0
    opt = KLTOptions()
    out: dict[str, list[np.ndarray]] = {m: [] for m in methods}
    for _ in range(repeat):
        for m in methods:
            flow = dense_flow(m) if m in DENSE_METHODS else None
            ms = []
            for t in range(1, len(grays)):
                t0 = time.perf_counter()
                if flow is not None:
                    flow(grays[t - 1], grays[t])
                else:
                    corners = detect_features(
                        grays[t - 1], masks[t - 1], np.zeros((0, 2)), opt, opt.max_features
                    )
                    track_features(grays[t - 1], grays[t], corners, opt)
                ms.append(1000 * (time.perf_counter() - t0))
            out[m].append(np.array(ms))
    return out


def _ms(result) -> tuple[np.ndarray, np.ndarray]:
    """(total, flow) ms per tracked frame (frame 0 excluded); flow NaN for geotrack."""
    d = result.diagnostics[1:]
    total = np.array([x.seconds for x in d]) * 1000
    flow = np.array([getattr(x, "flow_seconds", np.nan) for x in d]) * 1000
    return total, flow


def _accuracy(seq, model, truth, name, result) -> dict:
    diags = result.diagnostics
    out = MethodOutput(
        qpos=np.asarray(result.qpos, dtype=float),
        seconds=np.array([d.seconds for d in diags]),
        status=tuple(d.status.name for d in diags),
        iterations=np.array([d.iterations for d in diags]),
    )
    row = summary_row(name, "", frame_table(name, out, truth, model), truth, out)
    return {
        "site_err_mm": row.get("site_err_mm", np.nan),
        "mpjpe_mm": row["mpjpe_mm"],
        "lost_frame": row["lost_frame"],
        "status": result.status.name,
    }


def _spread(per_repeat: list[float]) -> dict:
    a = np.asarray(per_repeat, dtype=float)
    return {"ms_median": float(np.median(a)), "ms_min": float(a.min()), "ms_max": float(a.max())}


def bench_table(seq, model, methods, results, flow_only) -> pd.DataFrame:
    """One row per method (see the module docstring for the columns)."""
    truth = truth_of(seq, model)
    cfg = seq.config
    base = {
        "scene": cfg.get("scene"),
        "width": seq.camera.width,
        "height": seq.camera.height,
        "n_frames": len(seq.frames),
        "blas_threads": _blas_threads(),
        "opencv_threads": cv2.getNumThreads(),
    }
    rows = []
    for m in methods:
        runs = results[m.name]
        totals, flows = zip(*(_ms(r) for r in runs), strict=True)
        row = {
            **base,
            "method": m.name,
            "kind": m.kind,
            "constrained": m.constrained,
            "repeats": len(runs),
            **_spread([np.median(t) for t in totals]),
        }
        if m.kind == "baseline":
            row["flow_ms_median"] = float(np.median([np.median(f) for f in flows]))
            row["fit_ms_median"] = float(
                np.median([np.median(t - f) for t, f in zip(totals, flows, strict=True)])
            )
        row["n_points_median"] = float(np.median([d.n_points for d in runs[0].diagnostics[1:]]))
        row.update(_accuracy(seq, model, truth, m.name, runs[0]))
        rows.append(row)
    for name, per_repeat in flow_only.items():
        rows.append(
            {
                **base,
                "method": f"flow-only:{name}",
                "kind": "flow-only",
                "constrained": False,
                "repeats": len(per_repeat),
                **_spread([np.median(a) for a in per_repeat]),
                "flow_ms_median": float(np.median([np.median(a) for a in per_repeat])),
            }
        )
    df = pd.DataFrame(rows)
    ref = df.loc[df["method"] == REFERENCE, "ms_median"]
    df["ratio_to_constrained"] = df["ms_median"] / float(ref.iloc[0]) if len(ref) else np.nan
    cols = [
        "scene",
        "width",
        "height",
        "blas_threads",
        "opencv_threads",
        "n_frames",
        "method",
        "kind",
        "constrained",
        "repeats",
        "ms_median",
        "ms_min",
        "ms_max",
        "flow_ms_median",
        "fit_ms_median",
        "ratio_to_constrained",
        "site_err_mm",
        "mpjpe_mm",
        "lost_frame",
        "status",
        "n_points_median",
    ]
    return df.reindex(columns=cols)


def _arm_joints(model) -> tuple[str, ...]:
    m = model.model
    arm = {m.body(b).id for b in ARM_BODIES if b in model.body_names}
    return tuple(j for j in model.joint_names if int(m.joint(j).bodyid[0]) in arm)


def _window(seq, start: int):
    """``seq`` from frame ``start`` on (frames, qpos, depth, segmentation sliced)."""
    changes = {k: getattr(seq, k)[start:] for k in ("frames", "qpos", "depth", "segmentation")}
    return dataclasses.replace(seq, **changes)


def scaling_table(scene, *, start, n_frames, repeat, width, height, seed=0) -> pd.DataFrame:
    """geotrack ``constrained`` ms/frame vs resolution and vs tracked degrees of freedom,
    on frames ``start`` … ``start + n_frames − 1`` of the scene (mid-clip, where it moves)."""
    import sim_scenes

    def render(w, h):
        seq = sim_scenes.render(scene, n_frames=start + n_frames, width=w, height=h, seed=seed)
        return _window(seq, start)

    method = bench_methods()[REFERENCE]
    rows = []

    def measure(seq, tracked, study, dofs_label):
        model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=tracked)
        runs = time_methods(seq, model, [method], repeat)[REFERENCE]
        truth = truth_of(seq, model)
        rows.append(
            {
                "scene": scene,
                "study": study,
                "width": seq.camera.width,
                "height": seq.camera.height,
                "pixels": seq.camera.width * seq.camera.height,
                "joints": dofs_label,
                "n_dofs": model.n_dofs,
                "first_frame": start,
                "n_frames": len(seq.frames),
                "repeats": repeat,
                **_spread([np.median(_ms(r)[0]) for r in runs]),
                "n_points_median": float(np.median([d.n_points for d in runs[0].diagnostics[1:]])),
                **_accuracy(seq, model, truth, REFERENCE, runs[0]),
            }
        )

    for w, h in RESOLUTIONS:
        log.info("scaling: %s %dx%d", scene, w, h)
        seq = render(w, h)
        measure(seq, seq.tracked_joints, "resolution", "tracked")
    seq = render(width, height)
    full = geotrack.BodyModel.from_xml(seq.body_xml)
    variants = {
        "right arm": _arm_joints(full),
        "tracked": tuple(seq.tracked_joints),
        "whole body": tuple(full.joint_names),
    }
    seen = set()
    for label, joints in variants.items():
        if not joints or frozenset(joints) in seen:
            continue
        seen.add(frozenset(joints))
        log.info("scaling: %s %dx%d, %s (%d joints)", scene, width, height, label, len(joints))
        measure(seq, joints, "dofs", label)
    return pd.DataFrame(rows)


def plot_scaling(df: pd.DataFrame, ax_res, ax_dof):
    """ms/frame vs pixels (log–log) into ``ax_res`` and vs tracked DOF into ``ax_dof``."""
    res = df[df["study"] == "resolution"].sort_values("pixels")
    err = [res["ms_median"] - res["ms_min"], res["ms_max"] - res["ms_median"]]
    ax_res.errorbar(res["pixels"], res["ms_median"], yerr=err, marker="o", capsize=3)
    for _, r in res.iterrows():
        ax_res.annotate(
            f"{r.width}x{r.height}",
            (r.pixels, r.ms_median),
            textcoords="offset points",
            xytext=(4, -12),
            fontsize=8,
        )
    ax_res.set_xscale("log")
    ax_res.set_yscale("log")
    ax_res.set_xlabel("pixels per frame")
    ax_res.set_ylabel("ms / frame (median, min–max over repeats)")
    ax_res.set_title("geotrack default + constraints vs resolution")
    dof = df[df["study"] == "dofs"].sort_values("n_dofs")
    err = [dof["ms_median"] - dof["ms_min"], dof["ms_max"] - dof["ms_median"]]
    ax_dof.errorbar(dof["n_dofs"], dof["ms_median"], yerr=err, marker="s", capsize=3)
    for _, r in dof.iterrows():
        ax_dof.annotate(
            r.joints, (r.n_dofs, r.ms_median), textcoords="offset points", xytext=(4, 4), fontsize=8
        )
    ax_dof.set_xlabel("tracked degrees of freedom")
    ax_dof.set_ylabel("ms / frame")
    if len(dof):
        ax_dof.set_title(f"vs tracked DOF at {dof.iloc[0].width}x{dof.iloc[0].height}")
    return ax_res, ax_dof


def _format(df: pd.DataFrame) -> str:
    show = df[
        [
            "method",
            "ms_median",
            "ms_min",
            "ms_max",
            "flow_ms_median",
            "fit_ms_median",
            "ratio_to_constrained",
            "site_err_mm",
            "mpjpe_mm",
            "status",
        ]
    ].copy()
    show.columns = [
        "method",
        "ms/frame",
        "min",
        "max",
        "flow ms",
        "fit ms",
        "x constrained",
        "site err mm",
        "MPJPE mm",
        "status",
    ]
    return show.to_string(index=False, float_format=lambda x: f"{x:.2f}", na_rep="–")


# -- command line ------------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m experiments.bench",
        description="Time and score geotrack against flow-then-fit baselines.",
    )
    p.add_argument("--scene", default="door", help="scene name (default door)")
    p.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        help="frames to track (default: the scene's full length)",
    )
    p.add_argument("--repeat", type=positive_int, default=3, help="repeats (default 3)")
    p.add_argument("--width", type=positive_int, default=None, help="image width, px")
    p.add_argument("--height", type=positive_int, default=None, help="image height, px")
    p.add_argument("--seed", type=int, default=0, help="render seed (default 0)")
    p.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods (default all: "
        + ", ".join(bench_methods())
        + "; flow-only timings for the baselines among them)",
    )
    p.add_argument("--no-scaling", action="store_true", help="skip the scaling study")
    p.add_argument(
        "--scaling-frames",
        type=positive_int,
        default=20,
        help="frames per scaling measurement (default 20)",
    )
    p.add_argument("--out", default=None, help=f"output directory (default {OUT})")
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bars and no per-run timings"
    )
    p.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an unexpected error"
    )
    return p


def _check(args) -> list[str]:
    import sim_scenes

    if args.scene not in sim_scenes.names():
        raise UsageError(f"unknown --scene {args.scene!r}; valid: {', '.join(sim_scenes.names())}")
    if (args.width is None) != (args.height is None):
        raise UsageError("give both --width and --height, or neither")
    if args.frames is not None and args.frames < 3:
        raise UsageError(f"--frames must be at least 3 (a tracked clip); got {args.frames}")
    if args.scaling_frames < 3:
        raise UsageError(f"--scaling-frames must be at least 3; got {args.scaling_frames}")
    valid = bench_methods()
    if args.methods is None:
        return list(valid)
    names = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in names if m not in valid]
    if not names or unknown:
        raise UsageError(
            f"unknown method(s) {unknown or args.methods!r} in --methods; valid: {', '.join(valid)}"
        )
    return names


def _blas_threads() -> int:
    """Threads the BLAS libraries loaded in this process may use (the largest)."""
    return max((i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"), default=0)


def run(args) -> int:
    """Execute parsed arguments; returns the exit code."""
    names = _check(args)
    out = Path(args.out) if args.out else Path.cwd() / OUT
    check_out(out)
    with progress_bars(not args.no_progress), _timings_shown(not args.no_progress):
        return _run(args, names, out)


@contextlib.contextmanager
def _timings_shown(shown: bool):
    """The INFO lines of this module (the time of each run) on stderr while the command runs."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    old = log.level
    log.addHandler(handler)
    log.setLevel(logging.INFO if shown else logging.WARNING)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(old)


def _run(args, names: list[str], out: Path) -> int:
    import sim_scenes

    seq = sim_scenes.render(
        args.scene, n_frames=args.frames, width=args.width, height=args.height, seed=args.seed
    )
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    valid = bench_methods()
    methods = [valid[n] for n in names]
    print(
        f"{args.scene}: {len(seq.frames)} frames {seq.camera.width}x{seq.camera.height}, "
        f"{model.n_dofs} tracked dofs, {args.repeat} repeats; BLAS threads "
        f"{_blas_threads()}, OpenCV threads {cv2.getNumThreads()}"
    )
    results = time_methods(seq, model, methods, args.repeat)
    flows = sorted(
        {n.removesuffix("-constrained") for n in names if valid[n].kind == "baseline"},
        key=list(BASELINES).index,
    )
    flow_only = time_flow_only(seq, flows, args.repeat)
    table = bench_table(seq, model, methods, results, flow_only)
    path = write_csv(out / f"{args.scene}.csv", table)
    print(_format(table))
    ms = table.set_index("method")["ms_median"]
    for other in ("dis-medium", "dis-medium-constrained"):
        if REFERENCE in ms and other in ms:
            print(f"geotrack {REFERENCE} / {other}: {ms[REFERENCE] / ms[other]:.2f}x the time")
    print(f"wrote {path}")
    if not args.no_scaling:
        import matplotlib.pyplot as plt

        width = args.width or seq.camera.width
        height = args.height or seq.camera.height
        n = min(args.scaling_frames, len(seq.frames))
        sc = scaling_table(
            args.scene,
            start=(len(seq.frames) - n) // 2,
            n_frames=n,
            repeat=args.repeat,
            width=width,
            height=height,
            seed=args.seed,
        )
        print(
            sc[
                [
                    "study",
                    "width",
                    "height",
                    "joints",
                    "n_dofs",
                    "ms_median",
                    "ms_min",
                    "ms_max",
                    "n_points_median",
                ]
            ].to_string(index=False, float_format="%.1f")
        )
        print(f"wrote {write_csv(out / 'scaling.csv', sc)}")
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        plot_scaling(sc, *axes)
        print(f"wrote {save_figure(fig, out / 'scaling.png')}")
        plt.close(fig)
    return 0


def main(argv=None) -> int:
    """``python -m experiments.bench``: errors, Ctrl-C and SIGTERM as one line on stderr
    (:func:`experiments.cli.cli_main`)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return cli_main(
            "python -m experiments.bench", parser(), run, argv, interrupted="nothing was written"
        )


if __name__ == "__main__":
    sys.exit(main())
