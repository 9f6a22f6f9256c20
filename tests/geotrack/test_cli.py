"""The command line ``python -m geotrack track``: outputs, errors, interrupts."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

import geotrack
from geotrack import cli, formats
from tests.geotrack.conftest import look_at, render_clip
from tests.geotrack.model_files import mesh_motion, write_mesh_model

N_FRAMES = 12


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A user's folder: mesh model with an include, a clip as an image folder, camera, q0,
    constraints (the tip on the sphere it runs on while the wrist is still)."""
    d = tmp_path_factory.mktemp("user")
    model_path = write_mesh_model(d / "model")
    model = geotrack.BodyModel.from_file(model_path)
    camera = look_at([0.2, -0.7, 0.25], [0.2, 0.0, 0.0], 160, 120)
    qpos = mesh_motion(N_FRAMES)
    qpos[:, 2] = qpos[0, 2]  # the wrist holds still: the tip stays on a sphere
    frames = render_clip(model, camera, qpos)
    (d / "frames").mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / "frames" / f"{i:04d}.png"), f[:, :, ::-1])
    camera.save(d / "camera.json")
    formats.save_q0(d / "q0.json", model, qpos[0])
    radius = float(np.linalg.norm(model.site_positions(qpos[0], ["tip"])[0]))
    constraints = [geotrack.SiteConstraint("tip", geotrack.Sphere([0, 0, 0], radius))]
    formats.save_constraints(d / "constraints.json", constraints)
    (d / "options.json").write_text(json.dumps({"pyramid_levels": 2}))
    return {
        "dir": d,
        "model": model,
        "camera": camera,
        "frames": frames,
        "qpos": qpos,
        "constraints": constraints,
        "args": [
            str(d / "frames"),
            "--model",
            str(model_path),
            "--camera",
            str(d / "camera.json"),
            "--q0",
            str(d / "q0.json"),
            "--constraints",
            str(d / "constraints.json"),
            "--options",
            str(d / "options.json"),
            "--tracked-joints",
            "shoulder_yaw,shoulder_pitch",
            "--quiet",
        ],
    }


@pytest.fixture(scope="module")
def tracked(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("results") / "out"
    assert cli.main(["track", *inputs["args"], "--out", str(out)]) == 0
    return out


def test_the_outputs_are_written(tracked, inputs):
    model = inputs["model"]
    names = sorted(p.name for p in tracked.iterdir())
    assert names == [
        "diagnostics.csv",
        "overlay.mp4",
        "q0.json",
        "qpos.csv",
        "summary.json",
        "tum",
    ]
    qpos = pd.read_csv(tracked / "qpos.csv")
    assert list(qpos.columns) == [
        "frame",
        "time_s",
        "shoulder_yaw_rad",
        "shoulder_pitch_rad",
        "wrist_rad",
    ]
    assert len(qpos) == N_FRAMES
    tum = sorted(p.name for p in (tracked / "tum").iterdir())
    assert tum == sorted([f"{b}.txt" for b in model.body_names] + ["site_tip.txt"])
    lines = (tracked / "tum" / "site_tip.txt").read_text().splitlines()
    assert len(lines) == N_FRAMES and len(lines[1].split()) == 8
    diag = pd.read_csv(tracked / "diagnostics.csv")
    assert len(diag) == N_FRAMES
    for col in ("frame", "status", "issues", "residual", "n_points", "constraint_distance_m"):
        assert col in diag.columns
    assert set(diag["status"]) <= {"OK", "DEGRADED", "LOST"}
    summary = json.loads((tracked / "summary.json").read_text())
    assert summary["frames"] == N_FRAMES and summary["video_codec"] == "h264"


def test_the_overlay_video_has_one_frame_per_input_frame(tracked):
    cap = cv2.VideoCapture(str(tracked / "overlay.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == N_FRAMES
    assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 160


def _tracked_model(inputs):
    """The inputs' model with the command line's --tracked-joints."""
    return geotrack.BodyModel.from_file(
        inputs["dir"] / "model" / "arm.xml", tracked_joints=["shoulder_yaw", "shoulder_pitch"]
    )


def _api_track(inputs, constraints=()):
    """The inputs' model (the command line's --tracked-joints) and its track by the API."""
    model = _tracked_model(inputs)
    api = geotrack.track(
        inputs["frames"],
        inputs["camera"],
        model,
        inputs["qpos"][0],
        constraints=constraints,
        options=geotrack.TrackerOptions(pyramid_levels=2),
    )
    return model, api


def test_the_command_line_tracks_like_the_python_api(tracked, inputs):
    _, api = _api_track(inputs, inputs["constraints"])
    cli_q = pd.read_csv(tracked / "qpos.csv").to_numpy()[:, 2:]
    # PNG frames are lossless: the same frames, the same numbers
    np.testing.assert_allclose(cli_q, api.qpos, atol=1e-9)


def test_q0_from_keypoints(inputs, tmp_path):
    model, camera, qpos = inputs["model"], inputs["camera"], inputs["qpos"]
    kp = {"tip": camera.project(model.site_positions(qpos[0], ["tip"]))[0].tolist()}
    kp["hand"] = camera.project(model.body_positions(qpos[0])[1])[0].tolist()
    (tmp_path / "kp.json").write_text(json.dumps(kp))
    guess = qpos[0] + [0.15, -0.1, 0.0]  # the shoulder off, the (untracked) wrist known
    formats.save_q0(tmp_path / "guess.json", model, guess)
    args = list(inputs["args"])
    args[args.index("--q0") + 1] = str(tmp_path / "guess.json")
    args += ["--q0-keypoints", str(tmp_path / "kp.json")]
    out = tmp_path / "out"
    assert cli.main(["track", *args, "--out", str(out), "--max-frames", "3", "--no-video"]) == 0
    q0 = formats.load_q0(out / "q0.json", model)
    np.testing.assert_allclose(q0[:2], qpos[0, :2], atol=1e-5)  # the tracked joints
    assert json.loads((out / "summary.json").read_text())["q0_keypoint_residual_px"] < 1e-3


def _broken_model(folder):
    path = write_mesh_model(folder / "broken")
    (folder / "broken" / "meshes" / "box.obj").unlink()
    return path


def _run_fails(capsys, argv):
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda a, d: a.__setitem__(a.index("--camera") + 1, str(d / "nope.json")),
            "camera file .*nope.json.* does not exist",
        ),
        (
            lambda a, d: a.__setitem__(a.index("--q0") + 1, str(d / "constraints.json")),
            'constraints.json: expected \\{"qpos"',
        ),
        (lambda a, d: a.__setitem__(a.index("--tracked-joints") + 1, "knee"), "unknown joint name"),
        (lambda a, d: a.__setitem__(0, str(d / "model")), "folder holds no images"),
        (
            lambda a, d: a.__setitem__(a.index("--model") + 1, str(_broken_model(d))),
            "missing asset .*broken/meshes/box.obj",
        ),
    ],
)
def test_errors_are_one_line_naming_the_file(inputs, tmp_path, capsys, edit, match):
    args = list(inputs["args"])
    edit(args, inputs["dir"])
    code, err = _run_fails(capsys, ["track", *args, "--out", str(tmp_path / "out")])
    assert code == 1
    assert err.startswith("geotrack: error: ") and "\n" not in err
    assert __import__("re").search(match, err), err
    assert not (tmp_path / "out").exists()


def test_a_camera_of_another_size_is_refused(inputs, tmp_path, capsys):
    cam = inputs["camera"].scaled(2.0)
    cam.save(tmp_path / "big.json")
    args = list(inputs["args"])
    args[args.index("--camera") + 1] = str(tmp_path / "big.json")
    code, err = _run_fails(capsys, ["track", *args, "--out", str(tmp_path / "out")])
    assert code == 1 and "is 160x120 but" in err and "big.json says width 320" in err


def test_an_existing_output_folder_needs_overwrite(inputs, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("keep me")
    code, err = _run_fails(capsys, ["track", *inputs["args"], "--out", str(out)])
    assert code == 1 and "--overwrite" in err and (out / "old.txt").exists()
    argv = ["track", *inputs["args"], "--out", str(out), "--overwrite", "--max-frames", "2"]
    assert cli.main([*argv, "--no-video"]) == 0
    assert not (out / "old.txt").exists() and (out / "qpos.csv").exists()


def test_ctrl_c_leaves_nothing_behind(inputs, tmp_path, capsys, monkeypatch):
    real = cli.Tracker.step

    def step(self, frame):
        if self.index == 3:
            raise KeyboardInterrupt
        return real(self, frame)

    monkeypatch.setattr(cli.Tracker, "step", step)
    code, err = _run_fails(capsys, ["track", *inputs["args"], "--out", str(tmp_path / "out")])
    assert code == 130
    assert err == f"geotrack: interrupted; nothing was written to {tmp_path / 'out'}"
    assert list(tmp_path.iterdir()) == []  # neither the output nor its temporary folder


def test_python_dash_m_geotrack_runs(inputs, tmp_path):
    argv = ["track", *inputs["args"], "--out", str(tmp_path / "out"), "--max-frames", "2"]
    done = subprocess.run(
        [sys.executable, "-m", "geotrack", *argv, "--no-video"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "qpos.csv").exists()
    bad = subprocess.run(
        [sys.executable, "-m", "geotrack", "track", "missing.mp4", "--model", "m.xml",
         "--camera", "c.json", "--q0", "q.json", "--out", str(tmp_path / "o2")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().count("\n") == 0


def test_a_distorted_camera_file_is_undistorted_before_tracking(inputs, tmp_path):
    c = inputs["camera"]
    geotrack.Camera(c.K, c.R, c.t, c.width, c.height, [-0.2, 0.05, 0.0, 0.0]).save(
        tmp_path / "cam.json"
    )
    args = list(inputs["args"])
    args[args.index("--camera") + 1] = str(tmp_path / "cam.json")
    out = tmp_path / "out"
    assert cli.main(["track", *args, "--out", str(out), "--max-frames", "3"]) == 0
    assert len(pd.read_csv(out / "diagnostics.csv")) == 3


def test_checks_make_the_status_not_the_track(inputs, tmp_path):
    # --checks with the constraints file and no --constraints: the gradient-only track of
    # the API, and every frame's distance of the tip from its sphere in diagnostics.csv
    args = [
        a for a in inputs["args"] if a != "--constraints" and not a.endswith("constraints.json")
    ]
    out = tmp_path / "out"
    checks = str(inputs["dir"] / "constraints.json")
    assert cli.main(["track", *args, "--checks", checks, "--no-video", "--out", str(out)]) == 0
    model, api = _api_track(inputs)
    np.testing.assert_allclose(pd.read_csv(out / "qpos.csv").to_numpy()[:, 2:], api.qpos, atol=1e-9)
    diag = pd.read_csv(out / "diagnostics.csv")
    tip = np.array([model.site_positions(q, ["tip"])[0] for q in api.qpos])
    want = inputs["constraints"][0].surface.distance(tip)
    np.testing.assert_allclose(diag["check_distance_m"], want, atol=1e-9)
    assert diag["constraint_distance_m"].isna().all()


def _without_constraints(inputs) -> list:
    return [
        a for a in inputs["args"] if a != "--constraints" and not a.endswith("constraints.json")
    ]


N_YAW = 20


@pytest.fixture(scope="module")
def yaw_clip(inputs, tmp_path_factory):
    """The arm turning about its vertical shoulder axis alone: the tip runs on a horizontal
    circle about the z axis, the door's case."""
    d = tmp_path_factory.mktemp("yaw")
    qpos = mesh_motion(N_YAW)
    qpos[:, 1:] = qpos[0, 1:]
    frames = render_clip(inputs["model"], inputs["camera"], qpos)
    (d / "frames").mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / "frames" / f"{i:04d}.png"), f[:, :, ::-1])
    args = _without_constraints(inputs)
    args[0] = str(d / "frames")
    return {"dir": d, "frames": frames, "qpos": qpos, "args": args}


@pytest.fixture(scope="module")
def estimated(yaw_clip):
    """--estimate with what a user knows of the tip (it runs on a horizontal circle), no
    --constraints; --estimate-options with a smaller budget."""
    d = yaw_clip["dir"]
    prior = [{"site": "tip", "family": "circle", "direction": [0, 0, 1]}]
    (d / "priors.json").write_text(json.dumps(prior))
    (d / "estimate_options.json").write_text(json.dumps({"max_rounds": 20}))
    out = d / "out"
    argv = [
        "track",
        *yaw_clip["args"],
        "--estimate",
        str(d / "priors.json"),
        "--estimate-options",
        str(d / "estimate_options.json"),
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    return out


def test_estimate_tracks_like_the_python_api(estimated, inputs, yaw_clip):
    # the same estimate, the same final track, the same reviewed statuses as the API's
    model = _tracked_model(inputs)
    options = geotrack.TrackerOptions(pyramid_levels=2)
    priors = (geotrack.SurfacePrior(("tip",), "circle", (0, 0, 1)),)
    frames, q0 = yaw_clip["frames"], yaw_clip["qpos"][0]
    (est,) = geotrack.estimate_surfaces(
        frames, inputs["camera"], model, q0, priors,
        options=geotrack.EstimateOptions(max_rounds=20, tracker=options),
    )  # fmt: skip
    cons = geotrack.surface_constraints((est,), priors)
    api = est.review(
        geotrack.track(frames, inputs["camera"], model, q0, constraints=cons, options=options)
    )
    cli_q = pd.read_csv(estimated / "qpos.csv").to_numpy()[:, 2:]
    np.testing.assert_allclose(cli_q, api.qpos, atol=1e-9)
    diag = pd.read_csv(estimated / "diagnostics.csv")
    assert list(diag["status"]) == [d.status.name for d in api.diagnostics]
    (surface,) = json.loads((estimated / "surfaces.json").read_text())
    assert surface["sites"] == ["tip"] and surface["family"] == "circle"
    assert surface["direction"] == [0.0, 0.0, 1.0]
    assert surface["status"] == est.status.name and surface["method"] == est.method
    assert (
        surface["runs"] == est.n_runs == len(est.rounds) + 1
        and surface["chosen_run"] == est.best_round
    )
    cylinder = surface["surface"]["a"]
    np.testing.assert_allclose(cylinder["radius"], est.surface.a.radius, atol=1e-12)
    loaded = formats.load_constraints(estimated / "constraints_estimated.json", model)
    assert [(c.site, type(c.surface).__name__, c.weight) for c in loaded] == [
        ("tip", "Cylinder", 1.0),
        ("tip", "Plane", 1.0),
    ]
    np.testing.assert_allclose(loaded[0].surface.point, cons[0].surface.point, atol=1e-12)
    summary = json.loads((estimated / "summary.json").read_text())
    assert summary["estimate"][0]["status"] == est.status.name
    assert summary["status"] == api.status.name
    assert {"overlay.mp4", "surfaces.json", "constraints_estimated.json"} <= {
        p.name for p in estimated.iterdir()
    }


def test_estimate_finds_the_tips_circle(estimated, inputs, yaw_clip):
    # the circle's axis is the shoulder's z axis, its radius the tip's reach from it
    model = inputs["model"]
    tip = model.site_positions(yaw_clip["qpos"][0], ["tip"])[0]
    (surface,) = json.loads((estimated / "surfaces.json").read_text())
    cylinder, plane = surface["surface"]["a"], surface["surface"]["b"]
    axis_off = np.linalg.norm(np.array(cylinder["point"])[:2])  # the axis is vertical
    radius_off = abs(cylinder["radius"] - np.linalg.norm(tip[:2]))
    height_off = abs(plane["offset"] - tip[2])
    summary = json.loads((estimated / "summary.json").read_text())
    tracked = _tracked_model(inputs)
    q = pd.read_csv(estimated / "qpos.csv").to_numpy()[:, 2:]
    tips = np.array([tracked.site_positions(qi, ["tip"])[0] for qi in q])
    true = np.array([model.site_positions(qi, ["tip"])[0] for qi in yaw_clip["qpos"]])
    tip_err = np.linalg.norm(tips - true, axis=1)
    print(
        f"circle: axis {1e3 * axis_off:.2f} mm, radius {1e3 * radius_off:.2f} mm, height "
        f"{1e3 * height_off:.4f} mm off; {surface['status']}, {surface['runs']} runs; "
        f"{summary['frame_status']}; tip {1e3 * tip_err.mean():.3f} mean, "
        f"{1e3 * tip_err.max():.3f} max mm"
    )
    # Measured (this clip: 20 frames at 160x120, 5.8 mm per pixel at the tip, a 14° arc):
    # axis 24.3 mm and radius 23.8 mm off, converged in 15 runs; the frame-0 anchor makes
    # the height exact. The tip 2.44 mm off on average (3.75 at most), every frame OK;
    # with the true circle 2.35 mm, gradient-only 4.12 mm. With the steps in both
    # directions (EstimateOptions.refine_runs, 2026-12-24): axis 42.6 mm and radius 42.0 mm
    # off in 18 runs, the tip the same (2.45 mm mean, 3.76 at most): on a 14° arc seen at
    # 5.8 mm per pixel the circle slides along the line through the tip, where the image
    # hardly tells circles apart. Bars: the new values with a ~40 % margin; the tip's
    # bar is the old one.
    assert axis_off < 0.06 and radius_off < 0.06 and height_off < 1e-6
    assert tip_err.mean() < 0.0035


def test_ctrl_c_while_estimating_leaves_nothing_behind(yaw_clip, tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "estimate_surfaces", interrupted)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "priors.json").write_text(json.dumps([{"site": "tip", "family": "circle"}]))
    out = tmp_path / "out"
    argv = ["track", *yaw_clip["args"], "--estimate", str(tmp_path / "in" / "priors.json")]
    code, err = _run_fails(capsys, [*argv, "--out", str(out)])
    assert code == 130 and err == f"geotrack: interrupted; nothing was written to {out}"
    assert [p.name for p in tmp_path.iterdir()] == ["in"]  # nor its temporary folder


def test_the_estimation_tracks_a_clip_mapped_from_disk(
    estimated, yaw_clip, tmp_path, capsys, monkeypatch
):
    # the clip is read once into a file in the output's temporary folder and mapped from
    # there (a long video takes disk, not memory); the finished output has no copy of it
    assert not (estimated / cli._CLIP_FILE).exists()
    seen = {}

    def estimate(clip, *args, **kwargs):
        seen["clip"] = (type(clip), clip.shape, clip.dtype, Path(clip.filename).parent.name)
        seen["same"] = np.array_equal(clip, yaw_clip["frames"])
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "estimate_surfaces", estimate)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "priors.json").write_text(json.dumps([{"site": "tip", "family": "circle"}]))
    argv = ["track", *yaw_clip["args"], "--estimate", str(tmp_path / "in" / "priors.json")]
    code, _ = _run_fails(capsys, [*argv, "--out", str(tmp_path / "out")])
    kind, shape, dtype, folder = seen["clip"]
    assert kind is np.memmap and shape == yaw_clip["frames"].shape and dtype == np.uint8
    assert folder.startswith(".out.partial-") and seen["same"]
    assert code == 130 and [p.name for p in tmp_path.iterdir()] == ["in"]  # file gone too


def test_the_estimate_is_reported_on_the_last_lines(yaw_clip, tmp_path, capsys):
    prior = [{"site": "tip", "family": "circle", "direction": [0, 0, 1]}]
    (tmp_path / "priors.json").write_text(json.dumps(prior))
    (tmp_path / "est.json").write_text(json.dumps({"max_rounds": 2, "refine_runs": 0}))
    args = [a for a in yaw_clip["args"] if a != "--quiet"]
    argv = [*args, "--estimate", str(tmp_path / "priors.json"), "--no-video"]
    argv += ["--estimate-options", str(tmp_path / "est.json")]
    code, err = _run_fails(capsys, ["track", *argv, "--out", str(tmp_path / "out")])
    lines = err.splitlines()
    assert code == 0 and lines[-1].startswith(f"geotrack: tracked {N_YAW} frames"), err
    assert lines[-2] == "geotrack: estimated the circle of tip: MAX_ROUNDS (surfaces.json)", err


def test_estimate_without_a_surface_is_an_error(yaw_clip, tmp_path, capsys):
    # two frames do not determine a circle: nothing is tracked without it, nothing written
    (tmp_path / "priors.json").write_text(json.dumps([{"site": "tip", "family": "circle"}]))
    argv = [*yaw_clip["args"], "--estimate", str(tmp_path / "priors.json"), "--max-frames", "2"]
    code, err = _run_fails(capsys, ["track", *argv, "--out", str(tmp_path / "out")])
    assert code == 1 and "\n" not in err
    assert (
        "priors.json: no circle for ['tip']" in err and "give the surface in --constraints" in err
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("priors", "extra", "match"),
    [
        ([{"site": "elbow", "family": "sphere"}], [], "priors.json: item 0: unknown site"),
        ([{"site": "tip", "family": "point"}], [], "family 'point' is not estimated"),
        ([{"site": "tip", "family": "torus"}], [], "'family' must be one of plane"),
        ([{"site": "tip", "family": "sphere", "radius": 0.2}], [], "unknown key"),
        ([{"site": "tip", "family": "plane", "direction": [0, 0]}], [], "direction"),
        ([{"site": "tip", "family": "sphere"}], ["--constraints", "C"], "give each site once"),
        (None, ["--estimate-options", "E"], "--estimate-options needs --estimate"),
        ([], [], "the list of surface priors is empty"),
        ("circle", [], "expected a list of surface priors"),
    ],
)
def test_estimate_errors_are_one_line(inputs, tmp_path, capsys, priors, extra, match):
    args = _without_constraints(inputs)
    if priors is not None:
        (tmp_path / "priors.json").write_text(json.dumps(priors))
        args += ["--estimate", str(tmp_path / "priors.json")]
    (tmp_path / "est.json").write_text("{}")
    names = {"C": str(inputs["dir"] / "constraints.json"), "E": str(tmp_path / "est.json")}
    args += [names.get(a, a) for a in extra]
    code, err = _run_fails(capsys, ["track", *args, "--out", str(tmp_path / "out")])
    assert code == 1
    assert err.startswith("geotrack: error: ") and "\n" not in err
    assert __import__("re").search(match, err), err
    assert not (tmp_path / "out").exists()
