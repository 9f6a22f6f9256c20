"""README tables generated from the result CSVs.

``python -m experiments.readme`` rewrites every marked block of README.md from the CSVs
under ``results/``; ``--check`` only compares and exits 1 if a block differs (a test runs
the check). A block is the text between ``<!-- NAME -->`` and ``<!-- /NAME -->``:

======================  ==================================================================
NAME                    table
======================  ==================================================================
``SCENE-table``         ``results/SCENE/summary.csv``: one row per method (seed-0 run)
``leaderboard-SCENE``   ``results/benchmark/leaderboard.csv``: medians over seeds [interval]
``detector-NAME``       ``results/ablations/robustness_NAME_detector.csv``: the loss
                        detector's confusion table (NAME a scene or ``all``)
``sweep-NAME``          ``results/ablations/robustness_NAME_detector_sweep.csv``: recall
                        and false alarms per bound of ``weakly_determined``
``groups-NAME``         ``results/ablations/robustness_NAME_detector_groups.csv``: the
                        detector per scene, method and resolution
``SUB.detector-NAME``   the same three from a matrix written with ``--out
                        results/ablations/SUB``, e.g. ``robustness_test.groups-door``
``SUB.sweep-NAME``
``SUB.groups-NAME``
``DIR-detector``        ``results/DIR/detector.csv``: the loss detector of a benchmark run
                        (per scene and method; e.g. ``benchmark_detector-detector``)
======================  ==================================================================
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pandas as pd

from experiments.io import write_text

__all__ = ["blocks", "render_block", "rewrite", "check", "main"]

_BLOCK = re.compile(r"<!-- (?P<name>[\w.-]+) -->\n(?P<body>.*?)<!-- /(?P=name) -->", re.S)
#: Summary columns of a SCENE-table block and their headers ("site" is the scene's name
#: for its constrained site, :data:`SITE_NAMES`).
SUMMARY_HEADERS = {
    "method": "method",
    "joint_rmse_deg": "joint RMSE (deg)",
    "mpjpe_mm": "MPJPE (mm)",
    "site_err_mm": "{site} err (mm)",
    "site_err_max_mm": "{site} err max (mm)",
    "site_parallel_mm": "{site} parallel (mm)",
    "site_violation_mm": "violation (mm)",
    "site_violation_max_mm": "violation max (mm)",
    "lost_frame": "lost frame",
    "time_ms_median": "ms/frame",
}
SITE_NAMES = {"door": "hand"}


def blocks(text: str) -> dict[str, str]:
    """Marked blocks of ``text``: name → body."""
    return {m["name"]: m["body"] for m in _BLOCK.finditer(text)}


def _read(path: Path, command: str) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing; make it with {command}")
    return pd.read_csv(path)


def render_block(name: str, results: Path) -> str:
    """The body of block ``name`` from the CSVs under ``results``."""
    from experiments import benchmark, report, robustness

    results = Path(results)
    if name.endswith("-table"):
        scene = name[: -len("-table")]
        summary = _read(results / scene / "summary.csv", f"python -m experiments.run {scene}")
        site = SITE_NAMES.get(scene, "site")
        cols = [c for c in SUMMARY_HEADERS if c in summary]
        shown = summary[cols].rename(
            columns={c: SUMMARY_HEADERS[c].format(site=site) for c in cols}
        )
        return report.markdown_table(shown)
    if name.startswith("leaderboard-"):
        scene = name[len("leaderboard-") :]
        command = "python -m experiments.run benchmark --out results/benchmark"
        board = _read(results / "benchmark" / "leaderboard.csv", command)
        runs = _read(results / "benchmark" / "runs.csv", command)
        if scene not in set(board["scene"]):
            raise ValueError(f"block {name!r}: scene {scene!r} is not in the leaderboard")
        return benchmark.scene_markdown(board, runs, scene)
    if name.endswith("-detector"):
        where = name[: -len("-detector")]
        table = _read(
            results / where / "detector.csv",
            f"python -m experiments.run benchmark --out results/{where}",
        )
        return robustness.detector_markdown(table, "run")
    sub, _, short = name.rpartition(".")
    where = results / "ablations" / sub
    for prefix, suffix, markdown in (
        ("detector-", "detector", robustness.detector_markdown),
        ("sweep-", "detector_sweep", robustness.sweep_markdown),
        ("groups-", "detector_groups", lambda t: robustness.detector_markdown(t, "group")),
    ):
        if short.startswith(prefix):
            which = short[len(prefix) :]
            out = f" --out results/ablations/{sub}" if sub else ""
            table = _read(
                where / f"robustness_{which}_{suffix}.csv",
                f"python -m experiments.run ablate robustness {which}{out}",
            )
            return markdown(table)
    raise ValueError(
        f"unknown README block {name!r}; blocks are SCENE-table, leaderboard-SCENE, "
        "detector-NAME, sweep-NAME, groups-NAME (each also SUB.detector-NAME ...), "
        "DIR-detector"
    )


def rewrite(text: str, results: Path) -> str:
    """``text`` with every marked block regenerated."""

    def body(m: re.Match) -> str:
        name = m["name"]
        return f"<!-- {name} -->\n{render_block(name, results)}<!-- /{name} -->"

    return _BLOCK.sub(body, text)


def check(readme: Path, results: Path) -> list[str]:
    """Names of the blocks of ``readme`` that differ from the CSVs (empty: all agree)."""
    text = Path(readme).read_text(encoding="utf-8")
    return [name for name, old in blocks(text).items() if old != render_block(name, Path(results))]


def main(argv=None) -> int:
    root = Path.cwd()
    p = argparse.ArgumentParser(
        prog="python -m experiments.readme",
        description="Regenerate the README's marked tables from the result CSVs.",
    )
    p.add_argument("--readme", default=str(root / "README.md"))
    p.add_argument("--results", default=str(root / "results"))
    p.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    args = p.parse_args(argv)
    readme, results = Path(args.readme), Path(args.results)
    try:
        if args.check:
            stale = check(readme, results)
            if stale:
                print(
                    f"experiments.readme: {', '.join(stale)} differ from the CSVs; run "
                    "python -m experiments.readme",
                    file=sys.stderr,
                )
                return 1
            return 0
        text = readme.read_text(encoding="utf-8")
        new = rewrite(text, results)
        if new != text:
            write_text(readme, new)
        print(f"{readme}: {len(blocks(new))} tables from {results}")
        return 0
    except (OSError, ValueError) as exc:
        print(f"experiments.readme: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
