"""The command line: bad input → one clear line on stderr, exit code 1, no traceback;
output checked before any work, every progress bar off with --no-progress, files that
honour the umask. (The other inputs a user gets wrong: tests/test_bad_input.py.)"""

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import run
from experiments.cli import progress_bars
from geotrack.errors import GeoTrackError

ROOT = Path(__file__).resolve().parents[2]
#: tqdm reads TQDM_DISABLE when it is imported, so a shell that sets it has no bars to test.
_BARS_ON = pytest.mark.skipif(
    bool(os.environ.get("TQDM_DISABLE")), reason="TQDM_DISABLE is set: tqdm shows no bars"
)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["moon"], "unknown scene 'moon'; valid: door, door-full, lift, ski, walk, all"),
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
        (["ski", "--scenes", "ski"], "--scenes is for 'benchmark' and 'ablate KIND all' only"),
        (["ablate", "weights", "ski", "--scenes", "ski"], "--scenes is for 'benchmark' and"),
        (["ablate", "robustness", "all", "--scenes", "ski,moon"], "unknown scene(s) ['moon']"),
        (["benchmark", "--workers", "2", "--scheduler", "tcp://h:1"], "not both"),
        (["benchmark", "--scheduler", "localhost"], "--scheduler needs an address like tcp://"),
        (["ski", "--cells", "640x480_*"], "--cells is for 'ablate robustness' only"),
        (["ski", "--variants", "default"], "--variants is for 'ablate robustness' only"),
        (
            ["ablate", "robustness", "ski", "--variants", "default,newest"],
            "unknown variant(s) ['newest'] in --variants; valid: default, old-default, "
            "reference-off",
        ),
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
        "experiments.run: error: unknown scene 'moon'; valid: door, door-full, lift, ski, walk, "
        "all (see --help)"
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
    assert run._targets(args) == ("benchmark", ["door", "door-full", "lift", "ski", "walk"])
    assert args.seeds == [100, 101] and args.workers == 2
    args = run.parser().parse_args(["benchmark", "--scenes", "ski", "--scheduler", "tcp://a:1"])
    assert run._targets(args) == ("benchmark", ["ski"])
    assert run._check(args) is None


def test_an_ablation_over_all_scenes_takes_a_scene_list():
    args = run.parser().parse_args(["ablate", "robustness", "all", "--scenes", "door,ski"])
    assert run._targets(args) == ("robustness", ["door", "ski"])
    assert run._check(args) is None
    args = run.parser().parse_args(["ablate", "robustness", "all"])
    assert run._targets(args) == ("robustness", ["door", "door-full", "lift", "ski", "walk"])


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


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600)])
def test_result_files_honour_the_umask(sequence, oracles, tmp_path, umask, mode):
    """Before: mode 0600 (mkstemp) whatever the umask."""
    previous = os.umask(umask)
    try:
        run.run_scene(sequence, methods=oracles, out=tmp_path / "out", progress=False)
    finally:
        os.umask(previous)
    files = [p for p in (tmp_path / "out").rglob("*") if p.is_file()]
    assert len(files) > 10 and {p.stat().st_mode & 0o777 for p in files} == {mode}


@_BARS_ON
def test_no_progress_silences_every_bar_the_renderer_s_too(tmp_path, capsys, monkeypatch):
    """A render and a track of 3 tiny frames with and without --no-progress (before: the
    renderer's "render door" bar was shown either way)."""
    monkeypatch.setenv("GEOTRACK_CACHE", str(tmp_path / "cache"))  # empty: both render
    argv = ["door", "--frames", "3", "--width", "64", "--height", "48", "--methods", "gradient"]
    argv += ["--no-videos", "--out", str(tmp_path / "out")]
    assert run.main(argv) == 0
    err = capsys.readouterr().err
    assert "render door" in err and "gradient" in err  # the bars are there by default
    assert run.main([*argv, "--seed", "1", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


@_BARS_ON
def test_progress_bars_off_is_undone_and_an_explicit_flag_wins():
    from tqdm import std
    from tqdm.auto import tqdm

    init = std.tqdm.__dict__["__init__"]
    with progress_bars(False):
        assert tqdm(range(2)).disable  # a bar with no flag, like the renderer's
        assert not tqdm(range(2), disable=False, file=io.StringIO()).disable
    assert std.tqdm.__dict__["__init__"] is init
    with progress_bars(True):
        assert not tqdm(range(2), file=io.StringIO()).disable


def test_the_output_directory_is_checked_before_any_work(tmp_path, monkeypatch):
    rendered = []
    monkeypatch.setattr(run, "render_scene", lambda scene, **kw: rendered.append(scene))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    with pytest.raises(GeoTrackError, match="'afile' is not writable \\(it is a file\\)"):
        run.run_scene("door", out="afile")
    assert rendered == []
    assert run.main(["door", "--out", str(tmp_path / "afile" / "x")]) == 1
    assert rendered == [] and not (tmp_path / "afile" / "x").exists()


def test_an_unexpected_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    def broken(scene, **kw):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(run, "render_scene", broken)
    assert run.main(["door"]) == 1
    err = capsys.readouterr().err
    assert err == (
        "experiments.run: internal error: ZeroDivisionError: division by zero (rerun with "
        "--debug for the traceback)\n"
    )
    with pytest.raises(ZeroDivisionError):
        run.main(["door", "--debug"])


def test_bench_logs_its_timings_instead_of_printing(sequence, caplog, capsys):
    from experiments import bench

    method = bench.BenchMethod("still", "geotrack", False, lambda *args: None)
    with caplog.at_level("INFO", logger="experiments.bench"):
        bench.time_methods(sequence, None, [method], repeat=2)
    assert [r.getMessage().split()[:3] for r in caplog.records] == [
        ["repeat", "1/2", "still"],
        ["repeat", "2/2", "still"],
    ]
    assert capsys.readouterr() == ("", "")


def test_multicam_bad_camera_count_is_one_line(capsys):
    from experiments import multicam

    assert multicam.main(["--cameras", "1,5"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "cameras must be between 1 and 4" in err
