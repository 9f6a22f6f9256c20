"""Run the experiments: render a scene, track it with every method, measure, write results.

Usage::

    python -m experiments.run ski|door|all [--frames N] [--seed S] [--width W --height H]
        [--noise SIGMA] [--no-shading] [--methods a,b] [--out DIR] [--jobs J] [--no-progress]
    python -m experiments.run ablate weights|noise|shading|speed|components|rounds ski|door|all
        [same options] [--seeds K]

``results/<scene>/`` gets the files listed in :mod:`experiments.report`; ablations write
``results/ablations/<kind>_<scene>.csv`` and ``.png`` (see :mod:`experiments.ablations`).
Library use: :func:`run_scene` returns a :class:`SceneResult` (and writes only if ``out``).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pandas as pd

import geotrack
from experiments import report
from experiments.cli import Parser, UsageError, nonneg_float, nonneg_int, positive_int
from experiments.io import write_json
from experiments.methods import METHODS, get_methods
from experiments.runner import MethodResult, evaluate_sequence
from geotrack.errors import GeoTrackError

__all__ = ["SceneResult", "run_scene", "render_scene", "parser", "run", "main", "RESULTS"]

RESULTS = Path(__file__).resolve().parent.parent / "results"
ABLATIONS = ("weights", "noise", "shading", "speed", "components", "rounds")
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


def _sim_scenes():
    try:
        import sim_scenes
    except ImportError as exc:  # the package is part of this project; say so
        raise GeoTrackError(
            f"cannot import sim_scenes ({exc}); install the project with pip install -e ."
        ) from exc
    return sim_scenes


def scene_names() -> list[str]:
    return list(_sim_scenes().names())


def render_scene(
    scene: str, *, n_frames=None, seed=0, width=None, height=None, noise_sigma=0.0, shading=True
):
    """``sim_scenes.render`` with the disk cache on (GEOTRACK_CACHE)."""
    names = scene_names()
    if scene not in names:
        raise GeoTrackError(f"unknown scene {scene!r}; valid scenes are {', '.join(names)}")
    return _sim_scenes().render(
        scene,
        n_frames=n_frames,
        width=width,
        height=height,
        seed=seed,
        noise_sigma=noise_sigma,
        shading=shading,
        cache=True,
    )


def _versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for pkg in _PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def _git() -> dict:
    root = Path(__file__).resolve().parent.parent

    def git(*args):
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=False
        ).stdout.strip()

    try:
        return {
            "commit": git("rev-parse", "HEAD"),
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
        }
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def _machine() -> dict:
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpu_count": os.cpu_count(),
        "node": platform.node(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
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
    progress=True,
    figures=True,
    trajectories=True,
    lost_mm=None,
) -> SceneResult:
    """Render (cached) ``scene``, run ``methods`` (default: all registered), score them.

    Parameters
    ----------
    scene : str or sim_scenes.Sequence
        A scene name (rendered with the other arguments) or an already rendered sequence.
    methods : sequence of str, optional
        Method ids (see ``experiments.methods.METHODS``).
    out : path, optional
        Results directory to write (metrics, summary, run.json, trajectories, figures).
    jobs : int
        Parallel worker processes, one method each.

    Returns
    -------
    SceneResult
    """
    t0 = time.perf_counter()
    chosen = [m.name for m in get_methods(methods)]
    if isinstance(scene, str):
        seq = render_scene(
            scene,
            n_frames=n_frames,
            seed=seed,
            width=width,
            height=height,
            noise_sigma=noise_sigma,
            shading=shading,
        )
        name = scene
    else:
        seq, name = scene, dict(scene.config).get("scene", "sequence")
    kwargs = {} if lost_mm is None else {"lost_mm": lost_mm}
    results: dict[str, MethodResult] = evaluate_sequence(
        seq, methods=chosen, jobs=jobs, progress=progress, **kwargs
    )
    summary = pd.DataFrame([r.summary for r in results.values()])
    config = dict(seq.config)
    config.update({"scene": name, "methods": chosen, "jobs": jobs})
    wall = time.perf_counter() - t0
    if out is not None:
        out = Path(out)
        model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
        report.write_tables(out, name, results, config)
        if trajectories:
            report.write_trajectories(out, seq, model, results)
        if figures:
            report.write_figures(out, seq, model, results)
        wall = time.perf_counter() - t0
        write_json(out / "run.json", run_metadata(config, wall, chosen))
    return SceneResult(name, seq, results, summary, config, out, wall)


# -- command line ------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m experiments.run",
        description="Render a scene, track it with every method, write results/<scene>/; "
        "or run an ablation: ablate {" + ",".join(ABLATIONS) + "} SCENE.",
    )
    p.add_argument(
        "target",
        nargs="+",
        metavar="SCENE | ablate KIND SCENE",
        help="a scene name (ski, door), 'all', or 'ablate KIND SCENE'",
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
        type=positive_int,
        default=3,
        help="ablations: seeds per noisy setting (default 3)",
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
        "--methods",
        default=None,
        help="comma-separated method ids (default all: " + ", ".join(METHODS) + ")",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default results/<scene> or results/ablations)",
    )
    p.add_argument("--jobs", type=positive_int, default=1, help="parallel processes")
    p.add_argument(
        "--lost-mm",
        type=nonneg_float,
        default=None,
        help="lost-track threshold on MPJPE, mm (default 100)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _targets(args) -> tuple[str | None, list[str]]:
    """(ablation kind or None, scene names) from the positional arguments."""
    words = list(args.target)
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
    names = scene_names()
    scene = words[0]
    if scene != "all" and scene not in names:
        raise UsageError(f"unknown scene {scene!r}; valid: {', '.join(names)}, all")
    return kind, names if scene == "all" else [scene]


def _check(args) -> list[str] | None:
    if (args.width is None) != (args.height is None):
        raise UsageError("give both --width and --height, or neither")
    if args.frames is not None and args.frames < 3:
        raise UsageError(f"--frames must be at least 3 (a tracked clip); got {args.frames}")
    if args.methods is None:
        return None
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if not methods or unknown:
        raise UsageError(
            f"unknown method(s) {unknown or args.methods!r} in --methods; "
            f"valid: {', '.join(METHODS)}"
        )
    return methods


def run(args) -> int:
    """Execute parsed arguments; returns the exit code."""
    methods = _check(args)
    kind, scenes = _targets(args)
    common = dict(
        n_frames=args.frames,
        width=args.width,
        height=args.height,
        noise_sigma=args.noise,
        shading=not args.no_shading,
        progress=not args.no_progress,
        jobs=args.jobs,
    )
    if kind is not None:
        from experiments import ablations

        out = Path(args.out) if args.out else RESULTS / "ablations"
        for scene in scenes:
            path = ablations.run_ablation(
                kind, scene, out=out, seed=args.seed, seeds=args.seeds, methods=methods, **common
            )
            print(f"{kind} ablation of {scene}: {path}")
        return 0
    for scene in scenes:
        out = (
            Path(args.out) / scene
            if args.out and len(scenes) > 1
            else (Path(args.out) if args.out else RESULTS / scene)
        )
        result = run_scene(
            scene, seed=args.seed, methods=methods, out=out, lost_mm=args.lost_mm, **common
        )
        print(report.markdown_table(result.summary, report.SUMMARY_COLUMNS))
        print(f"{scene}: wrote {out} in {result.wall_s:.1f} s")
    return 0


def main(argv=None) -> int:
    try:
        args = parser().parse_args(argv)
        return run(args)
    except UsageError as exc:
        print(f"experiments.run: error: {exc} (see --help)", file=sys.stderr)
        return 1
    except GeoTrackError as exc:
        print(f"experiments.run: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
