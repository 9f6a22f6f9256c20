"""Sequence files, the cache, the registry's input checks and the command line."""

import json

import cv2
import numpy as np
import pytest

import sim_scenes
from geotrack import Camera, GeoTrackError
from sim_scenes import _cache
from sim_scenes.__main__ import main


def test_names():
    assert sim_scenes.names() == ["door", "door-full", "lift", "ski", "walk"]


def test_save_load_roundtrip(ski_image, tmp_path):
    path = ski_image.save(tmp_path / "seq")
    assert path.name == "seq.npz"
    assert [p.name for p in tmp_path.iterdir()] == ["seq.npz"]  # no temporary file left
    back = sim_scenes.Sequence.load(path)
    for name in ("frames", "qpos", "depth", "segmentation"):
        assert np.array_equal(getattr(back, name), getattr(ski_image, name)), name
    assert back.joint_names == ski_image.joint_names
    assert back.tracked_joints == ski_image.tracked_joints
    assert back.body_xml == ski_image.body_xml and back.scene_xml == ski_image.scene_xml
    assert back.config == ski_image.config and back.fps == ski_image.fps
    assert [c.to_dict() for c in back.constraints] == [c.to_dict() for c in ski_image.constraints]
    assert back.prior == ski_image.prior and len(back.prior) == 1
    assert np.array_equal(back.camera.K, ski_image.camera.K)
    with pytest.raises(GeoTrackError, match="no sequence file"):
        sim_scenes.Sequence.load(tmp_path / "missing.npz")


def test_render_uses_the_cache(scene_cache):
    kwargs = {"n_frames": 2, "width": 64, "height": 48, "seed": 5}
    first = sim_scenes.render("ski", **kwargs)
    config = dict(first.config)
    path = _cache.path_for({k: config[k] for k in _CONFIG_KEYS})
    assert path.is_file() and path.parent.parent == scene_cache
    again = sim_scenes.render("ski", **kwargs)
    assert np.array_equal(again.frames, first.frames) and again.config == first.config


_CONFIG_KEYS = ("scene", "seed", "n_frames", "width", "height", "fps", "noise_sigma", "shading")


def test_an_older_format_in_the_cache_is_rendered_again_with_one_log_line(
    scene_cache, caplog, monkeypatch
):
    kwargs = {"n_frames": 2, "width": 64, "height": 48, "seed": 6}
    seq = sim_scenes.render("ski", **kwargs)
    path = _cache.path_for({k: seq.config[k] for k in _CONFIG_KEYS})
    monkeypatch.setattr(sim_scenes.sequence, "FORMAT_VERSION", 1)  # a file of format 1,
    seq.save(path)
    monkeypatch.undo()  # read by this code (format 2: the prior)
    with pytest.raises(GeoTrackError, match="has sequence format 1; this code reads 2"):
        sim_scenes.Sequence.load(path)
    with caplog.at_level("WARNING", logger="sim_scenes"):
        again = sim_scenes.render("ski", **kwargs)
    (record,) = caplog.records
    assert record.getMessage().startswith(f"re-rendering: cached sequence {path} is unreadable")
    assert "format 1" in record.getMessage()
    assert again.prior == seq.prior and np.array_equal(again.frames, seq.frames)
    assert sim_scenes.Sequence.load(path).prior == seq.prior  # the cache entry is renewed


def test_door_full_reuses_the_door_render(scene_cache):
    kwargs = {"n_frames": 3, "width": 64, "height": 48, "seed": 0}
    door = sim_scenes.render("door", **kwargs)
    before = sorted(scene_cache.rglob("*.npz"))
    full = sim_scenes.render("door-full", **kwargs)
    assert sorted(scene_cache.rglob("*.npz")) == before  # nothing rendered, nothing written
    assert np.array_equal(full.frames, door.frames) and np.array_equal(full.qpos, door.qpos)
    assert full.tracked_joints == tuple(full.joint_names) and full.joint_names[0] == "root"
    assert full.config["scene"] == "door-full" and full.config["variant_of"] == "door"
    n = len(door.constraints)
    assert [c.to_dict() for c in full.constraints[:n]] == [c.to_dict() for c in door.constraints]
    assert full.prior[: len(door.prior)] == door.prior


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "skii"}, "unknown scene 'skii'; known scenes: door, door-full, lift, ski, walk"),
        ({"width": 0}, "width must be between 8 and 4096"),
        ({"height": 5000}, "height must be between 8 and 4096"),
        ({"width": 64.5}, "width must be an integer"),
        ({"n_frames": 0}, "n_frames must be between 1 and"),
        ({"noise_sigma": -2.0}, "noise_sigma must be >= 0"),
        ({"seed": -1}, "seed must be between 0 and"),
    ],
)
def test_render_bad_input(kwargs, match):
    name = kwargs.pop("name", "ski")
    with pytest.raises(GeoTrackError, match=match):
        sim_scenes.render(name, cache=False, **kwargs)


def test_cli_list(capsys):
    assert main(["list"]) == 0
    assert capsys.readouterr().out.split() == ["door", "door-full", "lift", "ski", "walk"]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (
            ["render", "bogus"],
            "unknown scene 'bogus'; known scenes: door, door-full, lift, ski, walk",
        ),
        (["render", "ski", "--width", "-4"], "width must be between 8 and 4096"),
    ],
)
def test_cli_errors(argv, match, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1  # one line


def test_cli_unwritable_directory(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["render", "ski", "--out", str(blocker / "out")]) == 1
    err = capsys.readouterr().err
    assert "is not writable" in err and err.count("\n") == 1


def test_cli_render_writes_video_ground_truth_camera_and_with_npz_the_sequence(tmp_path, capsys):
    out = tmp_path / "ski_out"
    argv = ["render", "ski", "--out", str(out), "--frames", "3", "--width", "96"]
    assert main([*argv, "--height", "72", "--no-cache"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["camera.json", "ground_truth.csv", "ski.mp4"]  # no 130 MB copy unasked
    assert main([*argv, "--height", "72", "--no-cache", "--npz"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["camera.json", "ground_truth.csv", "ski.mp4", "ski.npz"]
    seq = sim_scenes.Sequence.load(out / "ski.npz")
    video = cv2.VideoCapture(str(out / "ski.mp4"))
    n = 0
    while video.read()[0]:
        n += 1
    assert n == 3
    cam = Camera.from_dict(json.loads((out / "camera.json").read_text()))
    assert np.allclose(cam.K, seq.camera.K) and np.allclose(cam.t, seq.camera.t)
    lines = (out / "ground_truth.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:8] == [
        "frame",
        "root_x",
        "root_y",
        "root_z",
        "root_qw",
        "root_qx",
        "root_qy",
        "root_qz",
    ]
    assert "knee_l" in header and "ski_r_tail_z" in header and len(lines) == 4
    row = np.array(lines[2].split(","), dtype=float)
    assert row[0] == 1 and np.allclose(row[1 : 1 + seq.qpos.shape[1]], seq.qpos[1], rtol=0, atol=0)
    plane = seq.constraints[0].surface
    tip = row[[header.index(f"ski_l_tip_{c}") for c in "xyz"]]
    assert plane.distance(tip)[0] < 1e-9
