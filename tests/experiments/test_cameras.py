"""``--cameras N`` in ``python -m experiments.run`` and the benchmark: the methods that take
several views track all of them, the others are refused, one camera is unchanged.

Tiny renders (ski, 4 frames, 160x120, 2 cameras) in a cache of this module's own; only
gradient and constrained are run by the commands, every multi-view method (estimated too)
once by itself.
"""

import json

import numpy as np
import pandas as pd
import pytest

import geotrack
import sim_scenes
from experiments import methods as registry
from experiments import run
from experiments.executor import Render, Track, _render_key
from experiments.runner import evaluate_sequence, run_method
from geotrack.errors import GeoTrackError

from .test_honest import _Unreadable, sealed  # noqa: F401  (sealed is a fixture)

TINY = ["--frames", "4", "--width", "160", "--height", "120", "--no-progress"]
TWO = ["--methods", "gradient,constrained"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    path = tmp_path_factory.mktemp("cameras_cache")
    mp.setenv("GEOTRACK_CACHE", str(path))
    yield path
    mp.undo()


@pytest.fixture(scope="module")
def two_views(cache):
    return sim_scenes.render("ski", n_frames=4, width=160, height=120, n_cameras=2)


def test_one_camera_keeps_the_render_and_task_identity_it_had():
    # the identity before Render had n_cameras (copied from the code it replaced); the
    # benchmark's resume keys hash it with the code version
    before = {
        "render": {
            "scene": "ski",
            "seed": 100,
            "n_frames": None,
            "width": None,
            "height": None,
            "noise_sigma": 0.0,
            "shading": True,
        },
        "method": "gradient",
        "stride": 1,
        "weight": None,
        "weight_scale": 1.0,
        "options_overrides": {},
        "lost_mm": None,
    }
    assert Track(Render("ski", 100), "gradient").identity() == before
    assert Render("ski", 100, n_cameras=1) == Render("ski", 100)
    two = Track(Render("ski", 100, n_cameras=2), "gradient").identity()
    assert two["render"] == {**before["render"], "n_cameras": 2}
    assert _render_key(Render("ski", 100, n_cameras=2)) != _render_key(Render("ski", 100))


def test_methods_get_every_view_and_camera(two_views):
    seen = {}

    def spy(ctx):
        seen["ctx"] = ctx
        T = len(ctx.frames[0])
        return registry.MethodOutput(
            np.tile(ctx.q0, (T, 1)), np.zeros(T), ("",) * T, np.zeros(T, int)
        )

    registry.register(registry.Method("spy", "test only", spy, views=True))
    try:
        run.run_scene(two_views, methods=["spy"], progress=False)
    finally:
        del registry.METHODS["spy"]
    ctx = seen["ctx"]
    assert isinstance(ctx.frames, tuple) and len(ctx.frames) == 2
    for got, view in zip(ctx.frames, two_views.views, strict=True):
        np.testing.assert_array_equal(got, view)
    assert ctx.camera == tuple(two_views.cameras)
    assert ctx.constraints == two_views.constraints


def test_a_views_method_tracks_with_all_cameras(two_views):
    model = geotrack.BodyModel.from_xml(two_views.body_xml, tracked_joints=two_views.tracked_joints)
    got = run_method(two_views, "constrained", progress=False).output.qpos
    direct = geotrack.track(
        list(two_views.views),
        list(two_views.cameras),
        model,
        two_views.qpos[0],
        constraints=two_views.constraints,
    )
    np.testing.assert_array_equal(got, direct.qpos)


@pytest.mark.parametrize("name", [m.name for m in registry.METHODS.values() if m.views])
def test_views_methods_run_without_the_truth(name, two_views, sealed):  # noqa: F811
    """tests/experiments/test_honest.py with two cameras: undeclared inputs unreadable."""
    method = registry.METHODS[name]
    log: list = []
    seq = two_views
    ctx = registry.MethodContext(
        frames=tuple(np.array(v) for v in seq.views),
        camera=tuple(geotrack.Camera.from_dict(c.to_dict()) for c in seq.cameras),
        model=geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints),
        q0=np.array(seq.qpos[0]),
        constraints=tuple(seq.constraints)
        if "constraints" in method.reads
        else _Unreadable("the true constraints", log),
        prior=tuple(seq.prior) if "prior" in method.reads else _Unreadable("the prior", log),
    )
    out = method.fn(ctx)
    assert log == [] and sealed == []
    assert out.qpos.shape == seq.qpos.shape and np.all(np.isfinite(out.qpos))


@pytest.fixture(scope="module")
def single_run(cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ski2"
    assert run.main(["ski", "--cameras", "2", *TWO, *TINY, "--out", str(out)]) == 0
    return out


def test_run_with_two_cameras_writes_its_tables(single_run):
    out = single_run
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["method"]) == ["gradient", "constrained"]
    assert np.all(np.isfinite(summary["mpjpe_mm"]))
    assert json.loads((out / "run.json").read_text())["config"]["n_cameras"] == 2
    assert "2 cameras" in (out / "summary.md").read_text()
    assert (out / "videos" / "constrained.mp4").is_file()  # on the first view


def test_a_one_camera_method_is_refused_in_one_line(cache, tmp_path, capsys, two_views):
    out = tmp_path / "never"
    argv = ["ski", "--cameras", "2", "--methods", "gradient,klt", *TINY, "--out", str(out)]
    assert run.main(argv) == 1  # every bad command line of experiments.run exits with 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "klt track one camera only" in err and "--methods gradient,constrained" in err
    assert not out.exists()
    assert run.main(["ablate", "noise", "ski", "--cameras", "2"]) == 1
    assert "ablations track one camera" in capsys.readouterr().err
    with pytest.raises(GeoTrackError, match="dis-medium track one camera only"):
        evaluate_sequence(two_views, methods=["gradient", "dis-medium"], progress=False)


def test_without_methods_the_one_camera_ones_are_left_out_with_a_note(capsys):
    args = run.parser().parse_args(["ski", "--cameras", "3"])
    chosen = run._check(args)
    assert chosen == [m.name for m in registry.METHODS.values() if m.views]
    assert {"gradient", "constrained"} <= set(chosen) and "klt" not in chosen
    err = capsys.readouterr().err
    assert "leaving out" in err and "klt" in err and "dis-medium" in err
    assert "estimated" in chosen  # section 3 estimates with every view
    assert run._check(run.parser().parse_args(["ski"])) is None  # one camera: all methods
    assert run.main(["ski", "--cameras", "5"]) == 1


def test_default_output_directories_name_the_cameras(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    outs = run._outputs(run.parser().parse_args(["ski", "--cameras", "2"]), None, ["ski"])
    assert outs == {"ski": tmp_path / "results" / "ski_cameras2"}
    args = run.parser().parse_args(["benchmark", "--cameras", "2"])
    assert run._outputs(args, "benchmark", []) == {
        "benchmark": tmp_path / "results" / "benchmark_cameras2"
    }
    assert run._outputs(run.parser().parse_args(["ski"]), None, ["ski"]) == {
        "ski": tmp_path / "results" / "ski"
    }


def test_benchmark_with_two_cameras(cache, tmp_path, single_run):
    out = tmp_path / "bench2"
    argv = ["benchmark", "--scenes", "ski", "--seeds", "0", "--cameras", "2", *TWO, *TINY]
    assert run.main([*argv, "--out", str(out), "--no-resume"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs["method"]) == ["gradient", "constrained"]
    assert json.loads((out / "run.json").read_text())["config"]["n_cameras"] == 2
    assert "2 cameras" in (out / "leaderboard.md").read_text()
    # the same render and methods as the single run (seed 0): the same numbers
    np.testing.assert_array_equal(
        runs["mpjpe_mm"], pd.read_csv(single_run / "summary.csv")["mpjpe_mm"]
    )
