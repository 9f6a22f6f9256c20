"""The command line: bad input → one clear line on stderr, exit code 1, no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from experiments import run

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["moon"], "unknown scene 'moon'; valid: door, door-full, ski, all"),
        (["ski", "door"], "expected one scene name or 'all'"),
        (["ski", "--frames", "0"], "expected a positive integer, got '0'"),
        (["ski", "--frames", "2"], "--frames must be at least 3"),
        (["ski", "--frames", "ten"], "expected a positive integer, got 'ten'"),
        (["ski", "--width", "320"], "give both --width and --height"),
        (["ski", "--noise", "-1"], "expected a finite number >= 0, got '-1'"),
        (["ski", "--methods", "gradient,magic"], "unknown method(s) ['magic'] in --methods"),
        (["ski", "--jobs", "0"], "expected a positive integer"),
        (["ski", "--bogus"], "unrecognized arguments: --bogus"),
        (["ablate", "weights"], "ablate needs KIND and SCENE"),
        (["ablate", "colour", "ski"], "unknown ablation 'colour'; valid: weights, noise"),
        (["ablate", "weights", "moon"], "unknown scene 'moon'"),
    ],
)
def test_bad_arguments_exit_1_with_one_line(argv, message, capsys):
    assert run.main(argv) == 1
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_unknown_method_lists_the_valid_ones(capsys):
    assert run.main(["door", "--methods", "nope"]) == 1
    err = capsys.readouterr().err
    for name in ("paper-gradient", "paper-constrained", "gradient", "constrained", "estimated"):
        assert name in err


def test_module_entry_point_exits_1_without_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.run", "moon"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip() == (
        "experiments.run: error: unknown scene 'moon'; valid: door, door-full, ski, all "
        "(see --help)"
    )
    assert proc.stdout == ""


def test_parser_accepts_the_documented_options():
    args = run.parser().parse_args(
        [
            "ablate",
            "weights",
            "ski",
            "--frames",
            "40",
            "--seed",
            "2",
            "--width",
            "320",
            "--height",
            "240",
            "--noise",
            "2.5",
            "--no-shading",
            "--methods",
            "gradient",
            "--out",
            "/tmp/x",
            "--jobs",
            "2",
        ]
    )
    assert args.target == ["ablate", "weights", "ski"]
    assert (args.frames, args.seed, args.width, args.height) == (40, 2, 320, 240)
    assert args.noise == 2.5 and args.no_shading and args.jobs == 2
    assert run._targets(args) == ("weights", ["ski"])
    assert run._check(args) == ["gradient"]


@pytest.mark.slow
def test_cli_end_to_end_on_a_tiny_door_clip(tmp_path, capsys):
    argv = [
        "door",
        "--frames",
        "6",
        "--width",
        "160",
        "--height",
        "120",
        "--methods",
        "gradient,constrained",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert run.main(argv) == 0
    out = capsys.readouterr().out
    assert "| constrained |" in out and f"door: wrote {tmp_path}" in out
    for name in (
        "metrics.csv",
        "summary.csv",
        "summary.md",
        "run.json",
        "fig_overlays.png",
        "fig_site.png",
        "trajectories/constrained_qpos.csv",
        "trajectories/tum/constrained/hand_r.txt",
    ):
        assert (tmp_path / name).is_file(), name
