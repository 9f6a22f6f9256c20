"""docs/bad_input.md, kept true: every row of its tables is triggered here.

The doc is the one list of cases. Each row is ``| `id` | you give | you get | message |``;
this module has one trigger per id (:data:`TRIGGERS`), which makes the mistake and
returns what came back: ``(kind, text)``, the kind as the doc's "you get" column writes it
and the text the row's message must be part of (the exception, or a command's stderr).
A command (``exit N``) must end with that one line on stderr and never a traceback.

Commands in the issue's table of things that went wrong (signals, damaged cache, output
paths, MUJOCO_GL, progress bars, ``sim_scenes render --out``) run as subprocesses; the
other command-line rows call ``main(argv)`` in this process. Everything renders one tiny
door clip (3 frames, 64x48) into a cache of this module's own.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

import geotrack
import sim_scenes
from geotrack import formats
from geotrack.errors import GeoTrackError

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad_input.md"
TINY = ["--frames", "3", "--width", "64", "--height", "48"]
TINY_KW = {"n_frames": 3, "width": 64, "height": 48}


# -- the doc's rows ------------------------------------------------------------------------


@dataclass(frozen=True)
class Row:
    id: str
    given: str
    kind: str
    message: str


def doc_rows(text: str | None = None) -> list[Row]:
    """The rows of every table in docs/bad_input.md whose first cell is a `code` id."""
    text = DOC.read_text(encoding="utf-8") if text is None else text
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if len(cells) != 4 or not re.fullmatch(r"`[a-z0-9-]+`", cells[0]):
            continue
        message = cells[3]
        message = "" if message == "—" else message.removeprefix("`").removesuffix("`")
        rows.append(Row(cells[0].strip("`"), cells[1], cells[2].strip("`"), message))
    return rows


# -- fixtures ------------------------------------------------------------------------------


@dataclass
class Ctx:
    """What a trigger gets: a fresh folder, the tiny door clip and a user's input folder."""

    tmp: Path
    cache: Path
    door: sim_scenes.Sequence
    user: dict
    caplog: pytest.LogCaptureFixture
    capsys: pytest.CaptureFixture
    monkeypatch: pytest.MonkeyPatch


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("bad_input_cache")


@pytest.fixture(scope="module")
def door(cache):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GEOTRACK_CACHE", str(cache))
        return sim_scenes.render("door", **TINY_KW)


@pytest.fixture(scope="module")
def user(door, tmp_path_factory):
    """The files of ``geotrack track``: model, camera, frames as images, q0."""
    d = tmp_path_factory.mktemp("user")
    (d / "model.xml").write_text(door.body_xml, encoding="utf-8")
    door.camera.save(d / "camera.json")
    (d / "frames").mkdir()
    for i, f in enumerate(door.frames):
        cv2.imwrite(str(d / "frames" / f"{i:04d}.png"), f[:, :, ::-1])
    model = geotrack.BodyModel.from_file(d / "model.xml")
    formats.save_q0(d / "q0.json", model, door.qpos[0])
    args = [str(d / "frames"), "--model", str(d / "model.xml"), "--camera"]
    args += [str(d / "camera.json"), "--q0", str(d / "q0.json"), "--quiet", "--no-video"]
    return {"dir": d, "model": model, "args": args}


@pytest.fixture
def ctx(tmp_path, cache, door, user, caplog, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a command's default ./results lands here
    monkeypatch.setenv("GEOTRACK_CACHE", str(cache))
    return Ctx(tmp_path, cache, door, user, caplog, capsys, monkeypatch)


# -- how a trigger reports -----------------------------------------------------------------

TRIGGERS: dict[str, Callable[[Ctx], tuple[str, str]]] = {}


def case(row_id: str):
    def register(fn):
        assert row_id not in TRIGGERS, row_id
        TRIGGERS[row_id] = fn
        return fn

    return register


def raises(fn: Callable, *args, **kwargs) -> tuple[str, str]:
    """("GeoTrackError", message) of ``fn(*args, **kwargs)``; fails if it returns."""
    with pytest.raises(GeoTrackError) as info:
        fn(*args, **kwargs)
    return "GeoTrackError", str(info.value)


def logged(ctx: Ctx, level: int, fn: Callable, *args, **kwargs) -> tuple[str, str]:
    """(level name, the one record's message) of what ``fn`` logs at ``level`` or above."""
    ctx.caplog.clear()
    with ctx.caplog.at_level(level):
        fn(*args, **kwargs)
    records = [r for r in ctx.caplog.records if r.levelno >= level]
    assert len(records) == 1, [r.getMessage() for r in records]
    return logging.getLevelName(level).lower(), records[0].getMessage()


def in_process(ctx: Ctx, main: Callable, argv: list[str]) -> tuple[str, str]:
    """("exit N", stderr) of a command's ``main(argv)`` run in this process."""
    ctx.capsys.readouterr()
    code = main(argv)
    return f"exit {code}", ctx.capsys.readouterr().err


def _env(cache: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(GEOTRACK_CACHE=str(cache), PYTHONPATH=str(ROOT), **extra)
    return env


def command(ctx: Ctx, argv: list[str], cache: Path | None = None, **env):
    """Run ``python argv`` in a subprocess in ``ctx.tmp``; returns the CompletedProcess."""
    return subprocess.run(
        [sys.executable, *argv],
        cwd=ctx.tmp,
        env=_env(cache or ctx.cache, **env),
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def exited(proc: subprocess.CompletedProcess) -> tuple[str, str]:
    return f"exit {proc.returncode}", proc.stderr


# A command stopped where it waits: `method` registers a method "blocked" that waits, and
# `figures` makes the writing of the figures wait (after the tables and trajectories were
# written into the staging folder). The marker file says it is waiting.
_BLOCKING = r"""
import pathlib, signal, sys, time
# a shell starts background jobs with SIGINT ignored, and Python keeps that: restore the
# default (Ctrl-C raises KeyboardInterrupt), as in a terminal
signal.signal(signal.SIGINT, signal.default_int_handler)
marker, where, *argv = sys.argv[1:]

def block(*args, **kwargs):
    pathlib.Path(marker).write_text("waiting")
    time.sleep(120)

if where == "method":
    from experiments import methods as registry
    registry.register(registry.Method("blocked", "test only: waits for a signal", block))
else:
    from experiments import report
    report.write_figures = block
from experiments.run import main
sys.exit(main(argv))
"""


def signalled(ctx: Ctx, where: str, argv: list[str], signum: int, cache: Path | None = None):
    """Run ``experiments.run argv`` with a wait at ``where``; send ``signum`` once it
    waits. Returns a CompletedProcess (returncode and stderr)."""
    if os.name != "posix":
        pytest.skip("POSIX signals")
    marker = ctx.tmp / "waiting"
    proc = subprocess.Popen(
        [sys.executable, "-c", _BLOCKING, str(marker), where, *argv],
        cwd=ctx.tmp,
        env=_env(cache or ctx.cache),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 240
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.exists(), proc.communicate(timeout=60)[1]
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "", err)


def files_under(path: Path) -> list[Path]:
    return sorted(p for p in path.rglob("*") if p.is_file()) if path.exists() else []


def own_cache(ctx: Ctx) -> Path:
    """A copy of the module's cache (the tiny door render) that a trigger may damage."""
    copy = ctx.tmp / "cache"
    shutil.copytree(ctx.cache / "sequences", copy / "sequences")
    return copy


# -- frames --------------------------------------------------------------------------------


@case("frames-shape")
def _(ctx):
    d = ctx.door
    frames = np.zeros((3, 48, 64, 4), np.uint8)
    return raises(geotrack.track, frames, d.camera, _model(d), d.qpos[0])


@case("frames-size")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames[:, :40], d.camera, _model(d), d.qpos[0])


@case("frames-float-255")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames.astype(float), d.camera, _model(d), d.qpos[0])


@case("frames-nan")
def _(ctx):
    d = ctx.door
    frames = d.frames / 255.0
    frames[0, 0, 0, 0] = np.nan
    return raises(geotrack.track, frames, d.camera, _model(d), d.qpos[0])


@case("frames-dtype")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames.astype(np.int16), d.camera, _model(d), d.qpos[0])


@case("frames-none")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames[:0], d.camera, _model(d), d.qpos[0])


@case("frames-blank")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, np.zeros_like(d.frames), d.camera, _model(d), d.qpos[0])


def _model(seq, **kwargs):
    return geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints, **kwargs)


# -- camera --------------------------------------------------------------------------------


@case("camera-type")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames, d.camera.K, _model(d), d.qpos[0])


@case("cameras-clips")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames, [d.camera, d.camera], _model(d), d.qpos[0])


@case("camera-distorted")
def _(ctx):
    d = ctx.door
    c = d.camera
    distorted = geotrack.Camera(c.K, c.R, c.t, c.width, c.height, [-0.2, 0.05, 0.0, 0.0])
    return raises(geotrack.track, d.frames, distorted, _model(d), d.qpos[0])


@case("camera-rotation")
def _(ctx):
    c = ctx.door.camera
    return raises(geotrack.Camera, c.K, 2 * c.R, c.t, c.width, c.height)


@case("camera-file-key")
def _(ctx):
    d = ctx.door.camera.to_dict()
    d.pop("K")
    (ctx.tmp / "camera.json").write_text(json.dumps(d))
    return raises(geotrack.Camera.load, ctx.tmp / "camera.json")


@case("camera-file-missing")
def _(ctx):
    return raises(geotrack.Camera.load, ctx.tmp / "nope.json")


# -- body model ----------------------------------------------------------------------------


@case("model-type")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames, d.camera, d.body_xml, d.qpos[0])


@case("model-empty")
def _(ctx):
    return raises(geotrack.BodyModel.from_xml, "<mujoco><worldbody/></mujoco>")


@case("model-path-as-xml")
def _(ctx):
    return raises(geotrack.BodyModel.from_xml, "robot.xml")


@case("model-file-missing")
def _(ctx):
    return raises(geotrack.BodyModel.from_file, ctx.tmp / "robot.xml")


@case("model-asset-missing")
def _(ctx):
    xml = '<mujoco><asset><mesh name="m" file="meshes/arm.obj"/></asset><worldbody>'
    xml += '<body><freejoint/><geom type="mesh" mesh="m"/></body></worldbody></mujoco>'
    (ctx.tmp / "robot.xml").write_text(xml)
    return raises(geotrack.BodyModel.from_file, ctx.tmp / "robot.xml")


@case("model-invalid")
def _(ctx):
    (ctx.tmp / "robot.xml").write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    return raises(geotrack.BodyModel.from_file, ctx.tmp / "robot.xml")


@case("tracked-joints-empty")
def _(ctx):
    return raises(geotrack.BodyModel.from_xml, ctx.door.body_xml, tracked_joints=[])


@case("tracked-joints-unknown")
def _(ctx):
    return raises(geotrack.BodyModel.from_xml, ctx.door.body_xml, tracked_joints=["knee"])


# -- first pose ----------------------------------------------------------------------------


@case("q0-length")
def _(ctx):
    d = ctx.door
    return raises(geotrack.track, d.frames, d.camera, _model(d), d.qpos[0][:-1])


@case("q0-zero-quaternion")
def _(ctx):
    d = ctx.door
    q0 = d.qpos[0].copy()
    q0[3:7] = 0.0
    return raises(geotrack.track, d.frames, d.camera, _model(d), q0)


@case("q0-nan")
def _(ctx):
    d = ctx.door
    q0 = d.qpos[0].copy()
    q0[0] = np.nan
    return raises(geotrack.track, d.frames, d.camera, _model(d), q0)


@case("q0-out-of-view")
def _(ctx):
    d = ctx.door
    q0 = d.qpos[0].copy()
    q0[:3] += 100.0  # 100 m away along every world axis
    return raises(geotrack.track, d.frames, d.camera, _model(d), q0)


# -- constraints and weights ---------------------------------------------------------------


@case("constraint-site-unknown")
def _(ctx):
    d = ctx.door
    cons = [geotrack.SiteConstraint("nose", geotrack.Plane([0, 0, 1], 0.0))]
    return raises(geotrack.track, d.frames, d.camera, _model(d), d.qpos[0], constraints=cons)


@case("constraint-not-site-constraint")
def _(ctx):
    d = ctx.door
    cons = [geotrack.Plane([0, 0, 1], 0.0)]
    return raises(geotrack.track, d.frames, d.camera, _model(d), d.qpos[0], constraints=cons)


@case("curve-same-surface")
def _(ctx):
    p = geotrack.Plane([0, 0, 1], 1.0)
    return raises(geotrack.Curve, p, p)


@case("weight-huge")
def _(ctx):
    return raises(geotrack.SiteConstraint, "grip_r", geotrack.Plane([0, 0, 1], 0.0), 1e12)


@case("weight-zero")
def _(ctx):
    return raises(geotrack.SiteConstraint, "grip_r", geotrack.Plane([0, 0, 1], 0.0), 0.0)


@case("plane-zero-normal")
def _(ctx):
    return raises(geotrack.Plane, [0, 0, 0], 1.0)


@case("sphere-radius")
def _(ctx):
    return raises(geotrack.Sphere, [0, 0, 0], -0.5)


@case("constraint-far-at-q0")
def _(ctx):
    d = ctx.door
    site = d.constraints[0].site
    far = [geotrack.SiteConstraint(site, geotrack.Plane([0, 0, 1], -10.0))]  # z = 10 m

    def track():
        geotrack.track(d.frames[:1], d.camera, _model(d), d.qpos[0], constraints=far)

    return logged(ctx, logging.WARNING, track)


# -- options -------------------------------------------------------------------------------


@case("options-value")
def _(ctx):
    return raises(geotrack.TrackerOptions, pyramid_levels=0)


@case("options-type")
def _(ctx):
    d = ctx.door
    opts = {"pyramid_levels": 2}
    return raises(geotrack.track, d.frames, d.camera, _model(d), d.qpos[0], options=opts)


# -- geotrack track: its files -------------------------------------------------------------


def _track(ctx: Ctx, *edits: tuple[str, object]) -> tuple[str, str]:
    """``geotrack track`` on the user's files with JSON files replaced: (option, content)."""
    from geotrack import cli

    args = list(ctx.user["args"])
    for option, content in edits:
        path = ctx.tmp / f"{option.strip('-')}.json"
        path.write_text(content if isinstance(content, str) else json.dumps(content))
        if option in args:
            args[args.index(option) + 1] = str(path)
        else:
            args += [option, str(path)]
    return in_process(ctx, cli.main, ["track", *args, "--out", str(ctx.tmp / "out")])


@case("cli-q0-format")
def _(ctx):
    return _track(ctx, ("--q0", {"pose": [0.0, 1.0]}))


@case("cli-q0-zero-quaternion")
def _(ctx):
    return _track(ctx, ("--q0", {"joints": {"root": [0, 0, 1, 0, 0, 0, 0]}}))


@case("cli-q0-unknown-joint")
def _(ctx):
    return _track(ctx, ("--q0", {"joints": {"knee": 0.3}}))


@case("cli-q0-missing")
def _(ctx):
    from geotrack import cli

    args = list(ctx.user["args"])
    del args[args.index("--q0") : args.index("--q0") + 2]
    return in_process(ctx, cli.main, ["track", *args, "--out", str(ctx.tmp / "out")])


@case("cli-json-syntax")
def _(ctx):
    return _track(ctx, ("--constraints", '[{"site": "grip_r", "type": "plane",}]'))


@case("cli-constraint-type")
def _(ctx):
    return _track(ctx, ("--constraints", [{"site": "grip_r", "type": "torus"}]))


@case("cli-constraint-site")
def _(ctx):
    return _track(
        ctx, ("--constraints", [{"site": "nose", "type": "fixed_point", "point": [0] * 3}])
    )


@case("cli-constraint-parameters")
def _(ctx):
    return _track(ctx, ("--constraints", [{"site": "grip_r", "type": "sphere", "center": [0] * 3}]))


@case("cli-options-unknown")
def _(ctx):
    return _track(ctx, ("--options", {"pyramid_level": 2}))


@case("cli-options-preset")
def _(ctx):
    return _track(ctx, ("--options", {"preset": "fast"}))


@case("cli-keypoints-name")
def _(ctx):
    return _track(ctx, ("--q0-keypoints", {"nose": [10, 10]}))


@case("cli-camera-size")
def _(ctx):
    return _track(ctx, ("--camera", ctx.door.camera.scaled(2.0).to_dict()))


@case("cli-video-empty-folder")
def _(ctx):
    from geotrack import cli

    (ctx.tmp / "empty").mkdir()
    args = [str(ctx.tmp / "empty"), *ctx.user["args"][1:]]
    return in_process(ctx, cli.main, ["track", *args, "--out", str(ctx.tmp / "out")])


@case("cli-out-exists")
def _(ctx):
    from geotrack import cli

    (ctx.tmp / "out").mkdir()
    argv = ["track", *ctx.user["args"], "--out", str(ctx.tmp / "out")]
    return in_process(ctx, cli.main, argv)


# -- scenes --------------------------------------------------------------------------------


@case("scene-unknown")
def _(ctx):
    return raises(sim_scenes.render, "moon")


@case("scene-frames")
def _(ctx):
    return raises(sim_scenes.render, "door", n_frames=0)


@case("scene-size")
def _(ctx):
    return raises(sim_scenes.render, "door", width=4, height=3)


@case("scene-noise")
def _(ctx):
    return raises(sim_scenes.render, "door", noise_sigma=-1.0)


# -- experiments command line --------------------------------------------------------------


@case("run-frames")
def _(ctx):
    from experiments import run

    return in_process(ctx, run.main, ["door", "--frames", "2"])


@case("run-method")
def _(ctx):
    from experiments import run

    return in_process(ctx, run.main, ["door", "--methods", "gradient,magic"])


@case("run-size")
def _(ctx):
    from experiments import run

    return in_process(ctx, run.main, ["door", "--width", "320"])


# -- output paths --------------------------------------------------------------------------


@case("run-out-file")
def _(ctx):
    (ctx.tmp / "afile").write_text("not a directory")
    argv = ["-m", "experiments.run", "door", *TINY, "--out", str(ctx.tmp / "afile")]
    return exited(command(ctx, argv))


@case("run-out-in-file")
def _(ctx):
    (ctx.tmp / "afile").write_text("not a directory")
    argv = ["-m", "experiments.run", "benchmark", "--out", str(ctx.tmp / "afile" / "b")]
    return exited(command(ctx, argv))


@case("run-out-unwritable")
def _(ctx):
    try:  # a directory even root cannot write to
        with tempfile.TemporaryFile(dir="/sys"):
            pytest.skip("/sys is writable here")
    except OSError:
        pass
    argv = ["-m", "experiments.run", "door", *TINY, "--out", "/sys/geotrack-results"]
    return exited(command(ctx, argv))


@case("scenes-out-in-file")
def _(ctx):
    from sim_scenes.__main__ import main

    (ctx.tmp / "afile").write_text("not a directory")
    return in_process(ctx, main, ["render", "door", "--out", str(ctx.tmp / "afile" / "o")])


@case("scenes-render-out")
def _(ctx):
    out = ctx.tmp / "out"
    proc = command(ctx, ["-m", "sim_scenes", "render", "door", *TINY, "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["camera.json", "door.mp4", "ground_truth.csv"]
    return exited(proc)[0], proc.stdout


@case("scenes-render-npz")
def _(ctx):
    out = ctx.tmp / "out"
    argv = ["-m", "sim_scenes", "render", "door", *TINY, "--out", str(out), "--npz"]
    proc = command(ctx, argv)
    assert sim_scenes.Sequence.load(out / "door.npz").n_frames == 3, proc.stderr
    return exited(proc)[0], proc.stdout


# -- MUJOCO_GL -----------------------------------------------------------------------------


@case("gl-bogus")
def _(ctx):
    argv = ["-m", "experiments.run", "door", *TINY, "--out", str(ctx.tmp / "out")]
    return exited(command(ctx, argv, MUJOCO_GL="bogus"))


@case("gl-glfw-no-display")
def _(ctx):
    argv = ["-m", "experiments.bench", *TINY, "--no-scaling", "--out", str(ctx.tmp / "out")]
    return exited(command(ctx, argv, MUJOCO_GL="glfw"))


# -- the render cache ----------------------------------------------------------------------


def _damaged(ctx: Ctx, damage: Callable[[bytes], bytes]) -> Path:
    """A copy of the cache with the door entry damaged; returns the entry's path."""
    cache = own_cache(ctx)
    (path,) = (cache / "sequences").glob("door-*.npz")
    path.write_bytes(damage(path.read_bytes()))
    return path


def _rendered_again(ctx: Ctx, damage: Callable[[bytes], bytes]) -> tuple[str, str]:
    """``sim_scenes.render`` of a damaged entry: its one log line; the entry is renewed."""
    path = _damaged(ctx, damage)
    ctx.monkeypatch.setenv("GEOTRACK_CACHE", str(path.parents[1]))
    kind, message = logged(ctx, logging.WARNING, sim_scenes.render, "door", **TINY_KW)
    assert sim_scenes.Sequence.load(path).n_frames == 3
    return kind, message


@case("cache-truncated")
def _(ctx):
    """The command: ``experiments.run`` in a subprocess (``python -m sim_scenes render``
    is run on a truncated entry in tests/sim_scenes/test_cache.py)."""
    path = _damaged(ctx, lambda data: data[: len(data) // 2])
    argv = ["-m", "experiments.run", "door", *TINY, "--methods", "gradient", "--no-progress"]
    proc = command(ctx, [*argv, "--no-videos", "--out", str(ctx.tmp / "out")], path.parents[1])
    assert proc.returncode == 0, proc.stderr
    assert sim_scenes.Sequence.load(path).n_frames == 3  # rendered again and saved
    (line,) = message_lines(proc.stderr)
    return "warning", line


@case("cache-empty")
def _(ctx):
    return _rendered_again(ctx, lambda data: b"")


@case("cache-bit-flip")
def _(ctx):
    from tests.sim_scenes.test_cache import _member_data

    def flip(data: bytes) -> bytes:
        tmp = ctx.tmp / "flip.npz"
        tmp.write_bytes(data)
        start, size = _member_data(tmp, "frames.npy")
        out = bytearray(data)
        out[start + size // 2] ^= 0x10
        return bytes(out)

    return _rendered_again(ctx, flip)


@case("cache-stale-temporary")
def _(ctx):
    cache = own_cache(ctx)
    ctx.monkeypatch.setenv("GEOTRACK_CACHE", str(cache))
    orphan = cache / "sequences" / ".door-0123.npz.1@elsewhere.0123abcd.tmp"
    orphan.write_bytes(b"half a render")
    two_hours_ago = time.time() - 7200
    os.utime(orphan, (two_hours_ago, two_hours_ago))
    kind, message = logged(ctx, logging.INFO, sim_scenes.render, "door", **TINY_KW)
    assert not orphan.exists()
    return kind, message


# -- signals -------------------------------------------------------------------------------


@case("run-ctrl-c")
def _(ctx):
    argv = ["door", *TINY, "--methods", "blocked", "--out", str(ctx.tmp / "out")]
    proc = signalled(ctx, "method", argv, signal.SIGINT)
    assert files_under(ctx.tmp / "out") == []
    return exited(proc)


@case("run-sigterm-writing")
def _(ctx):
    out = ctx.tmp / "out"
    argv = ["door", *TINY, "--methods", "gradient", "--no-progress", "--out", str(out)]
    proc = signalled(ctx, "figures", argv, signal.SIGTERM)
    assert files_under(out) == []  # the staging folder went with the half-written set
    return exited(proc)


@case("sweep-ctrl-c-resume")
def _(ctx):
    cache = own_cache(ctx)
    sweep = ["benchmark", "--scenes", "door", "--seeds", "0", *TINY, "--no-progress"]
    sweep += ["--out", str(ctx.tmp / "out")]
    first = signalled(
        ctx, "method", [*sweep, "--methods", "gradient,blocked"], signal.SIGINT, cache
    )
    (stored,) = (cache / "runs").glob("*.pkl")  # the run that finished before Ctrl-C
    before = stored.stat()
    again = command(ctx, ["-m", "experiments.run", *sweep, "--methods", "gradient"], cache=cache)
    assert again.returncode == 0, again.stderr
    after = stored.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)  # reused
    assert (ctx.tmp / "out" / "runs.csv").is_file()
    return f"exit {first.returncode}, then exit {again.returncode}", first.stderr


@case("scenes-sigterm-saving")
def _(ctx):
    from tests.sim_scenes.test_cache import _signal_during_save

    if os.name != "posix":
        pytest.skip("POSIX signals")
    cache = ctx.tmp / "cache"
    argv = [sys.executable, "-m", "sim_scenes", "render", "ski", "--frames", "8"]
    argv += ["--out", str(ctx.tmp / "out")]
    rc, err, sent = _signal_during_save(cache / "sequences", argv, _env(cache), signal.SIGTERM)
    assert sent, err
    assert list((cache / "sequences").glob(".*")) == []
    return f"exit {rc}", err


# -- progress ------------------------------------------------------------------------------


@case("run-no-progress")
def _(ctx):
    argv = ["-m", "experiments.run", "door", *TINY, "--seed", "1", "--methods", "gradient"]
    argv += ["--no-progress", "--no-videos", "--out", str(ctx.tmp / "out")]
    proc = command(ctx, argv, cache=ctx.tmp / "cache")  # an empty cache: it renders
    assert proc.returncode == 0, proc.stderr
    assert message_lines(proc.stderr) == []  # no bar, the renderer's neither
    assert not _BAR.search(proc.stderr)
    return "exit 0", proc.stderr


# -- the tests -----------------------------------------------------------------------------

ROWS = doc_rows()


_BAR = re.compile(r"\d+%\|")  # a tqdm progress bar's line
# the tracker's own report of a frame's status (the 64x48 clips are weakly determined)
_STATUS = re.compile(r"^frame \d+: (OK|DEGRADED|LOST) \(")


def message_lines(stderr: str) -> list[str]:
    """A command's stderr without progress bars, the tracker's status lines and blank
    lines."""
    return [
        x
        for x in re.split(r"[\r\n]", stderr)
        if x.strip() and not _BAR.search(x) and not _STATUS.match(x)
    ]


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_each_row_of_the_bad_input_table_holds(row, ctx):
    kind, text = TRIGGERS[row.id](ctx)
    assert kind == row.kind, text
    assert row.message in text, text
    assert "Traceback" not in text
    if kind.startswith("exit") and kind != "exit 0":
        assert len(message_lines(text)) == 1, text  # the one line, nothing else
    if kind in ("GeoTrackError", "warning", "info"):
        assert "\n" not in text


def test_the_table_and_the_triggers_are_the_same_list():
    ids = [r.id for r in ROWS]
    assert len(ids) == len(set(ids)), "an id appears twice in docs/bad_input.md"
    assert sorted(ids) == sorted(TRIGGERS), "docs/bad_input.md and TRIGGERS differ"
    assert len(ids) >= 25


def test_the_parser_reads_a_row_and_a_dash():
    text = "| `a-1` | x | `exit 1` | `it failed` |\n| `b` | y | exit 0 | — |\n| c | z | w | v |"
    assert doc_rows(text) == [Row("a-1", "x", "exit 1", "it failed"), Row("b", "y", "exit 0", "")]
