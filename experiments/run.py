"""Run the experiments: render a scene, track it with every method, measure, write results.

Usage::

    python -m experiments.run ski|door|all [--frames N] [--seed S] [--width W --height H]
        [--noise SIGMA] [--no-shading] [--methods a,b] [--cameras N] [--out DIR]
        [--workers N] [--scheduler tcp://HOST:PORT] [--no-progress]
    python -m experiments.run benchmark [--scenes ski,door] [--seeds 100-109] [--methods a,b]
        [--frames N] [--cameras N] [--workers N | --scheduler tcp://HOST:PORT] [--out DIR]
    python -m experiments.run ablate weights|noise|shading|speed|components|rounds ski|door|all
        [same options] [--seeds 0-2]
    python -m experiments.run ablate robustness ski|door|all [--seeds 0-4] [--cells PATTERNS]
        [--variants a,b] [--frames N] [--workers N | --scheduler ...]

Outputs go to ``--out`` or under ``./results/`` of the current directory: ``<scene>/`` gets
the files listed in :mod:`experiments.report` (plus SHA256SUMS of the trajectories);
``benchmark/`` the leaderboard (:mod:`experiments.benchmark`); ``ablations/`` the
``<kind>_<scene>.csv`` and ``.png`` with their ``<kind>_<scene>_run.json``
(:mod:`experiments.ablations`, :mod:`experiments.robustness`). ``--jobs`` is an alias of
``--workers``. Everything parallel runs on :mod:`experiments.executor`. Ctrl-C exits with
130 and leaves no half-written file.

``--cameras N`` (2 to 4; single runs and the benchmark) renders N cameras and tracks all
their views with the methods that take several (``Method.views``: gradient, constrained,
paper-gradient, paper-constrained, estimated); naming another method is an error, and without
``--methods`` the others are left out with a note on stderr. Scoring, figures and videos
use the first camera. The default output directories get ``_cameras<N>``
(``results/ski_cameras2``, ``results/benchmark_cameras2``) so that the one-camera results
stay.
Library use: :func:`run_scene` returns a :class:`SceneResult` (and writes only if ``out``).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pandas as pd
from threadpoolctl import threadpool_info

import geotrack
from experiments import report
from experiments.cli import (
    Parser,
    UsageError,
    check_out,
    cli_main,
    nonneg_float,
    nonneg_int,
    positive_int,
    progress_bars,
    seed_list,
)
from experiments.executor import render_scene, scene_names
from experiments.io import staged_dir, write_json, write_text
from experiments.methods import METHODS, get_methods
from experiments.runner import MethodResult, evaluate_sequence
from geotrack.errors import GeoTrackError
from sim_scenes import MAX_CAMERAS

__all__ = ["SceneResult", "run_scene", "render_scene", "parser", "run", "main"]

ABLATIONS = ("weights", "noise", "shading", "speed", "components", "rounds", "robustness")
_PACKAGES = (
    "numpy",
    "scipy",
    "mujoco",
    "opencv-python-headless",
    "opencv-python",
    "pandas",
    "matplotlib",
    "tqdm",
    "geotrack",
)


@dataclass(frozen=True)
class SceneResult:
    """Result of :func:`run_scene`.

    Attributes
    ----------
    scene : str
    sequence : sim_scenes.Sequence
    methods : dict of str to MethodResult
        Outputs, per-frame tables and summary rows, in run order.
    summary : pandas.DataFrame
        One row per method.
    config : dict
        The render and run settings (what run.json records).
    out : Path or None
        Where the files were written.
    wall_s : float
    """

    scene: str
    sequence: object
    methods: dict
    summary: pd.DataFrame
    config: dict
    out: Path | None
    wall_s: float

    @property
    def metrics(self) -> pd.DataFrame:
        """Per-frame metrics of all methods (metrics.csv)."""
        return pd.concat([r.frames for r in self.methods.values()], ignore_index=True)

    def row(self, method: str) -> dict:
        return self.methods[method].summary


def _versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for pkg in _PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def _git() -> dict:
    """The commit the numbers belong to and whether its code was modified.

    ``results/`` is left out of the dirty check: a run rewrites committed results before
    run.json is written, which says nothing about the code that made them. Outside a git
    checkout (an installed package) both are None.
    """
    root = Path(__file__).resolve().parent.parent

    def git(*args):
        proc = subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=False
        )
        if proc.returncode != 0:
            raise OSError(proc.stderr.strip())
        return proc.stdout.rstrip("\n")

    try:
        changed = git(
            "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results"
        )
        return {
            "commit": git("rev-parse", "HEAD"),
            "dirty": bool(changed),
            "modified": [line[3:] for line in changed.splitlines()],
        }
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None, "modified": []}


def write_checksums(out: Path, under: str) -> Path:
    """``out/SHA256SUMS`` of every file under ``out/under`` (``sha256sum -c`` format).

    The per-frame files themselves are regenerated, not committed; the sums say whether a
    regenerated set is the one the committed summaries came from.
    """
    lines = []
    for f in sorted(p for p in (out / under).rglob("*") if p.is_file()):
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        lines.append(f"{digest}  {f.relative_to(out).as_posix()}")
    return write_text(out / "SHA256SUMS", "\n".join(lines) + "\n")


def _cpu() -> dict:
    """The CPU's model and vector extensions, from /proc/cpuinfo where there is one. The
    same versions on another machine gave other numbers (README, *Reference environment*);
    the software renderer (llvmpipe) and the BLAS choose code paths by the vector unit."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return {}
    fields = dict(line.split(":", 1) for line in lines if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    vector = sorted(f for f in fields.get("flags", "").split() if f.startswith(("avx", "fma")))
    return {"cpu_model": fields.get("model name"), "cpu_vector": vector}


def _machine() -> dict:
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpu_count": os.cpu_count(),
        **_cpu(),
        "node": platform.node(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        # the BLAS kernels in use (geotrack/_blas.py: results/ was made with Haswell's)
        "blas": sorted(
            {f"{i.get('internal_api')} {i.get('architecture')}" for i in threadpool_info()}
        ),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
    }


def run_metadata(config: dict, wall_s: float, methods) -> dict:
    """The run.json record."""
    return {
        "config": config,
        "seed": config.get("seed"),
        "methods": list(methods),
        "versions": _versions(),
        "git": _git(),
        "machine": _machine(),
        "wall_time_s": wall_s,
        "argv": sys.argv,
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def run_scene(
    scene,
    *,
    n_frames=None,
    seed=0,
    width=None,
    height=None,
    noise_sigma=0.0,
    shading=True,
    methods=None,
    out=None,
    jobs=1,
    scheduler=None,
    progress=True,
    figures=True,
    trajectories=True,
    videos=True,
    lost_mm=None,
    n_cameras=1,
) -> SceneResult:
    """Render (cached) ``scene``, run ``methods`` (default: all registered), score them.

    Parameters
    ----------
    scene : str or sim_scenes.Sequence
        A scene name (rendered with the other arguments) or an already rendered sequence
        (tracked with every camera it has).
    methods : sequence of str, optional
        Method ids (see ``experiments.methods.METHODS``); with several cameras only
        methods with ``views`` (the default: all of those).
    n_cameras : int
        Cameras of the render of a scene name (1-4); the methods track all their views,
        the scores, figures and videos are of the first.
    out : path, optional
        Results directory to write (metrics, summary, run.json, trajectories, figures, and
        with ``videos`` an overlay video per method in ``videos/``, not committed).
    jobs : int
        Worker processes of a local Dask cluster, one method a task (1: this process).
    scheduler : str, optional
        Address of a running Dask scheduler instead.

    Returns
    -------
    SceneResult
    """
    t0 = time.perf_counter()
    if not isinstance(scene, str):
        n_cameras = len(scene.cameras)
    chosen = [m.name for m in get_methods(methods, n_cameras=n_cameras)]
    if out is not None:
        check_out(out)
    if isinstance(scene, str):
        with progress_bars(progress):  # the renderer's bar too
            seq = render_scene(
                scene,
                n_frames=n_frames,
                seed=seed,
                width=width,
                height=height,
                noise_sigma=noise_sigma,
                shading=shading,
                n_cameras=n_cameras,
            )
        name = scene
    else:
        seq, name = scene, dict(scene.config).get("scene", "sequence")
    kwargs = {} if lost_mm is None else {"lost_mm": lost_mm}
    results: dict[str, MethodResult] = evaluate_sequence(
        seq, methods=chosen, jobs=jobs, scheduler=scheduler, progress=progress, **kwargs
    )
    summary = pd.DataFrame([r.summary for r in results.values()])
    config = dict(seq.config)
    config.update({"scene": name, "methods": chosen, "jobs": jobs, "n_cameras": n_cameras})
    wall = time.perf_counter() - t0
    if out is not None:
        out = Path(out)
        model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
        with staged_dir(out) as tmp:
            report.write_tables(tmp, name, results, config)
            if trajectories:
                report.write_trajectories(tmp, seq, model, results)
                write_checksums(tmp, "trajectories")
            if figures:
                report.write_figures(tmp, seq, model, results)
            if videos:
                from experiments.videos import write_overlay_videos

                qpos = {name: r.output.qpos for name, r in results.items()}
                write_overlay_videos(tmp / "videos", seq, model, qpos)
            wall = time.perf_counter() - t0
            write_json(tmp / "run.json", run_metadata(config, wall, chosen))
    return SceneResult(name, seq, results, summary, config, out, wall)


# -- command line ------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m experiments.run",
        description="Render a scene, track it with every method, write results/<scene>/; "
        "run the benchmark (scenes x seeds x methods, medians with CIs); or an ablation: "
        "ablate {" + ",".join(ABLATIONS) + "} SCENE.",
    )
    p.add_argument(
        "target",
        nargs="+",
        metavar="SCENE | benchmark | ablate KIND SCENE",
        help="a scene name (ski, door), 'all', 'benchmark', or 'ablate KIND SCENE'",
    )
    p.add_argument(
        "--frames",
        type=positive_int,
        default=None,
        help="number of frames (default: the scene's full length)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="render seed (default 0)")
    p.add_argument(
        "--seeds",
        type=seed_list,
        default=None,
        help="seeds, e.g. 100-109 or 100,101 (benchmark: default the test seeds 100-109; "
        "ablate robustness: 0-4; other ablations: the noisy settings' seeds, default "
        "SEED to SEED+2)",
    )
    p.add_argument(
        "--scenes",
        default=None,
        help="benchmark, and ablate KIND all: comma-separated scenes (default all: "
        + ", ".join(scene_names())
        + ")",
    )
    p.add_argument(
        "--cells",
        default=None,
        help="ablate robustness: comma-separated cell names or shell patterns, "
        "e.g. '640x480_*' (default all 24)",
    )
    p.add_argument(
        "--variants",
        default=None,
        help="ablate robustness: comma-separated tracker variants (default all: "
        "default, old-default, reference-off)",
    )
    p.add_argument("--width", type=positive_int, default=None, help="image width, px")
    p.add_argument("--height", type=positive_int, default=None, help="image height, px")
    p.add_argument(
        "--noise",
        type=nonneg_float,
        default=0.0,
        help="image noise std, grey levels of 255 (default 0)",
    )
    p.add_argument("--no-shading", action="store_true", help="pure-albedo rendering")
    p.add_argument(
        "--cameras",
        type=positive_int,
        default=1,
        help=f"single runs and benchmark: render 1-{MAX_CAMERAS} cameras and track all views "
        "(methods that take several; default 1); scored on the first camera",
    )
    p.add_argument(
        "--methods",
        default=None,
        help="comma-separated method ids (default all: " + ", ".join(METHODS) + ")",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default ./results/<scene>, ./results/benchmark or "
        "./results/ablations under the current directory; with --cameras N > 1 "
        "<scene>_camerasN, benchmark_camerasN)",
    )
    p.add_argument(
        "--workers",
        "--jobs",
        dest="workers",
        type=positive_int,
        default=None,
        help="worker processes of a local Dask cluster (default 1: run in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, tcp://HOST:PORT (instead of --workers)",
    )
    p.add_argument(
        "--no-resume",
        action="store_true",
        help="benchmark and ablations: run every task again instead of reusing finished "
        "ones from $GEOTRACK_CACHE/runs",
    )
    p.add_argument(
        "--lost-mm",
        type=nonneg_float,
        default=None,
        help="lost-track threshold on MPJPE, mm (default 100)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an unexpected error"
    )
    p.add_argument(
        "--no-videos",
        action="store_true",
        help="single runs: no overlay video per method (results/<scene>/videos/*.mp4)",
    )
    return p


def _targets(args) -> tuple[str | None, list[str]]:
    """(ablation kind, "benchmark" or None; scene names) from the positional arguments."""
    words = list(args.target)
    names = scene_names()
    if words[0] == "benchmark":
        if len(words) != 1:
            raise UsageError(
                f"benchmark takes no scene (use --scenes a,b); got {' '.join(words)!r}"
            )
        return "benchmark", _names(
            args.scenes, names, "--scenes", "scene"
        ) if args.scenes else names
    kind = None
    if words[0] == "ablate":
        if len(words) != 3:
            raise UsageError(
                f"ablate needs KIND and SCENE, e.g. 'ablate weights ski'; got {' '.join(words)!r}"
            )
        kind = words[1]
        if kind not in ABLATIONS:
            raise UsageError(f"unknown ablation {kind!r}; valid: {', '.join(ABLATIONS)}")
        words = words[2:]
    if len(words) != 1:
        raise UsageError(f"expected one scene name or 'all'; got {' '.join(words)!r}")
    scene = words[0]
    if scene != "all" and scene not in names:
        raise UsageError(f"unknown scene {scene!r}; valid: {', '.join(names)}, all")
    if scene == "all" and kind is not None and args.scenes:  # ablate KIND all --scenes a,b
        return kind, _names(args.scenes, names, "--scenes", "scene")
    return kind, names if scene == "all" else [scene]


def _names(text: str, valid, option: str, what: str) -> list[str]:
    chosen = [w.strip() for w in text.split(",") if w.strip()]
    unknown = [w for w in chosen if w not in valid]
    if not chosen or unknown:
        raise UsageError(
            f"unknown {what}(s) {unknown or text!r} in {option}; valid: {', '.join(valid)}"
        )
    return chosen


def _check(args) -> list[str] | None:
    if (args.width is None) != (args.height is None):
        raise UsageError("give both --width and --height, or neither")
    if args.frames is not None and args.frames < 3:
        raise UsageError(f"--frames must be at least 3 (a tracked clip); got {args.frames}")
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError("give --workers or --scheduler, not both")
        if "://" not in args.scheduler:
            raise UsageError(
                f"--scheduler needs an address like tcp://127.0.0.1:8786; got {args.scheduler!r}"
            )
    if args.target[:2] == ["ablate", "robustness"]:
        if args.variants is not None:
            from experiments.robustness import VARIANTS

            _names(args.variants, list(VARIANTS), "--variants", "variant")
        given = [
            o
            for o, v in (
                ("--width", args.width),
                ("--noise", args.noise),
                ("--no-shading", args.no_shading),
            )
            if v
        ]
        if given:
            raise UsageError(
                f"ablate robustness sets resolution, shading and noise per cell; drop "
                f"{', '.join(given)} and choose cells with --cells"
            )
    elif args.cells is not None or args.variants is not None:
        option = "--cells" if args.cells is not None else "--variants"
        raise UsageError(f"{option} is for 'ablate robustness' only")
    ablate_all = args.target[0] == "ablate" and args.target[2:] == ["all"]
    if args.scenes is not None and args.target[0] != "benchmark" and not ablate_all:
        raise UsageError(
            "--scenes is for 'benchmark' and 'ablate KIND all' only; give the scene as SCENE"
        )
    if args.methods is None:
        return _multiview(args, None)
    return _multiview(args, _names(args.methods, list(METHODS), "--methods", "method"))


def _multiview(args, methods: list[str] | None) -> list[str] | None:
    """With ``--cameras N > 1``: the named methods if they all take several views (else a
    usage error naming them), or without ``--methods`` those that do, with a note."""
    if args.cameras > MAX_CAMERAS:
        raise UsageError(f"--cameras must be between 1 and {MAX_CAMERAS}; got {args.cameras}")
    if args.cameras == 1:
        return methods
    if args.target[0] == "ablate":
        raise UsageError(
            "--cameras is for single runs and the benchmark; the ablations track one camera "
            "(drop --cameras)"
        )
    try:
        chosen = [m.name for m in get_methods(methods, n_cameras=args.cameras)]
    except GeoTrackError as err:
        raise UsageError(str(err)) from None
    if methods is None:
        left = [m for m in METHODS if m not in chosen]
        print(
            f"experiments.run: --cameras {args.cameras}: leaving out {', '.join(left)} "
            "(one camera only)",
            file=sys.stderr,
        )
    return chosen


def _results(args, name: str) -> Path:
    """The output directory: --out, else ./results/<name> (never inside the package),
    ./results/<name>_cameras<N> with several cameras."""
    if args.out:
        return Path(args.out)
    return Path.cwd() / "results" / (name + (f"_cameras{args.cameras}" if args.cameras > 1 else ""))


def _outputs(args, kind: str | None, scenes: list[str]) -> dict[str, Path]:
    """Where each part of the run writes: {"benchmark" | "ablations" | scene: directory}."""
    if kind == "benchmark":
        return {"benchmark": _results(args, "benchmark")}
    if kind is not None:
        return {"ablations": _results(args, "ablations")}
    nested = args.out and len(scenes) > 1  # --out DIR with 'all': DIR/<scene>
    return {s: _results(args, s) / (s if nested else "") for s in scenes}


def run(args) -> int:
    """Execute parsed arguments; returns the exit code.

    The arguments and the output directories are checked before any rendering or
    tracking; ``--no-progress`` silences every progress bar (:func:`progress_bars`).
    """
    methods = _check(args)
    kind, scenes = _targets(args)
    outs = _outputs(args, kind, scenes)
    check_out(*outs.values())
    with progress_bars(not args.no_progress):
        return _run(args, methods, kind, scenes, outs)


def _run(args, methods, kind, scenes, outs) -> int:
    execution = dict(workers=args.workers or 1, scheduler=args.scheduler)
    progress = not args.no_progress
    if kind == "benchmark":
        from experiments import benchmark

        out = outs["benchmark"]
        benchmark.run_benchmark(
            scenes,
            out=out,
            seeds=args.seeds or benchmark.TEST_SEEDS,
            methods=methods or list(METHODS),
            n_frames=args.frames,
            width=args.width,
            height=args.height,
            n_cameras=args.cameras,
            progress=progress,
            resume=not args.no_resume,
            metadata=run_metadata,
            **execution,
        )
        print((out / "leaderboard.md").read_text(encoding="utf-8"))
        print(f"benchmark: wrote {out}")
        return 0
    if kind is not None:
        from experiments import ablations

        sweep = dict(
            out=outs["ablations"],
            seeds=args.seeds,
            methods=methods,
            n_frames=args.frames,
            progress=progress,
            resume=not args.no_resume,
            metadata=run_metadata,
            **execution,
        )
        if kind == "robustness":
            from experiments.robustness import VARIANTS, run_robustness

            cells = args.cells.split(",") if args.cells else None
            variants = None
            if args.variants:
                names = _names(args.variants, list(VARIANTS), "--variants", "variant")
                variants = {v: VARIANTS[v] for v in names}
            for path in run_robustness(scenes, cells_patterns=cells, variants=variants, **sweep):
                print(f"robustness matrix: {path}")
            return 0
        for scene in scenes:
            path = ablations.run_ablation(
                kind,
                scene,
                seed=args.seed,
                width=args.width,
                height=args.height,
                noise_sigma=args.noise,
                shading=not args.no_shading,
                **sweep,
            )
            print(f"{kind} ablation of {scene}: {path}")
        return 0
    for scene in scenes:
        result = run_scene(
            scene,
            seed=args.seed,
            methods=methods,
            out=outs[scene],
            lost_mm=args.lost_mm,
            n_frames=args.frames,
            width=args.width,
            height=args.height,
            noise_sigma=args.noise,
            shading=not args.no_shading,
            progress=progress,
            jobs=execution["workers"],
            scheduler=args.scheduler,
            videos=not args.no_videos,
            n_cameras=args.cameras,
        )
        print(report.markdown_table(result.summary, report.SUMMARY_COLUMNS))
        print(f"{scene}: wrote {outs[scene]} in {result.wall_s:.1f} s")
    return 0


def main(argv=None) -> int:
    """``python -m experiments.run``: errors, Ctrl-C and SIGTERM as one line on stderr
    (exit codes 1, 130, 143; :func:`experiments.cli.cli_main`)."""
    return cli_main(
        "experiments.run",
        parser(),
        run,
        argv,
        interrupted="no result file was written (finished sweep runs are kept in "
        "$GEOTRACK_CACHE/runs: rerun to continue)",
    )


if __name__ == "__main__":
    sys.exit(main())
