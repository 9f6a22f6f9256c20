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
        (["benchmark", "ski"], "benchmark takes no scene (use --scenes a,b)"),
        (["benchmark", "--scenes", "ski,moon"], "unknown scene(s) ['moon'] in --scenes"),
        (["benchmark", "--seeds", "109-100"], "LOW <= HIGH"),
        (["benchmark", "--seeds", "a,b"], "expected seeds like 100-109 or 100,101"),
        (["ski", "--scenes", "ski"], "--scenes is for 'benchmark' only"),
        (["benchmark", "--workers", "2", "--scheduler", "tcp://h:1"], "not both"),
        (["benchmark", "--scheduler", "localhost"], "--scheduler needs an address like tcp://"),
        (["ski", "--cells", "640x480_*"], "--cells is for 'ablate robustness' only"),
        (["ablate", "robustness", "door", "--noise", "5"], "drop --noise"),
        (["ablate", "robustness", "door", "--cells", "99x1_*"], "match no cell"),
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
            "--seeds",
            "0-2,7",
        ]
    )
    assert args.target == ["ablate", "weights", "ski"]
    assert (args.frames, args.seed, args.width, args.height) == (40, 2, 320, 240)
    assert args.noise == 2.5 and args.no_shading and args.workers == 2  # --jobs = --workers
    assert args.seeds == [0, 1, 2, 7]
    assert run._targets(args) == ("weights", ["ski"])
    assert run._check(args) == ["gradient"]


def test_benchmark_defaults_to_every_scene_and_takes_a_scene_list():
    args = run.parser().parse_args(["benchmark", "--seeds", "100,101", "--workers", "2"])
    assert run._targets(args) == ("benchmark", ["door", "door-full", "ski"])
    assert args.seeds == [100, 101] and args.workers == 2
    args = run.parser().parse_args(["benchmark", "--scenes", "ski", "--scheduler", "tcp://a:1"])
    assert run._targets(args) == ("benchmark", ["ski"])
    assert run._check(args) is None


def test_default_output_is_under_the_current_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = run.parser().parse_args(["ski"])
    assert run._results(args, "ski") == tmp_path / "results" / "ski"
    args = run.parser().parse_args(["ski", "--out", "elsewhere"])
    assert run._results(args, "ski") == Path("elsewhere")


def test_interrupt_is_one_line_exit_130_and_writes_nothing(sequence, tmp_path, capsys, monkeypatch):
    from experiments import methods as registry

    def interrupted(ctx):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "render_scene", lambda scene, **kw: sequence)
    registry.register(registry.Method("oracle-interrupt", "test only", interrupted))
    try:
        code = run.main(["door", "--methods", "oracle-interrupt", "--out", str(tmp_path / "out")])
    finally:
        del registry.METHODS["oracle-interrupt"]
    assert code == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("experiments.run: interrupted;") and "Traceback" not in err[-1]
    assert not (tmp_path / "out").exists()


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
