"""run_scene → scoring → files, on a synthetic Sequence (no rendering, no tracker).

The oracle methods and the sequence are in conftest.py.
"""

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from experiments.run import run_scene
from sim_scenes.body import body_xml

from .conftest import SHIFT_M, T


def test_metrics_of_oracles_and_written_files(sequence, oracles, tmp_path):
    res = run_scene(sequence, methods=oracles, out=tmp_path, progress=False)
    exact, shifted = res.row("oracle-truth"), res.row("oracle-shift")
    for key in ("joint_rmse_deg", "mpjpe_mm", "pa_mpjpe_mm", "reproj_px", "site_err_mm"):
        assert exact[key] == pytest.approx(0.0, abs=1e-9), key
    assert shifted["mpjpe_mm"] == pytest.approx(10.0)
    assert shifted["mpjpe_root_rel_mm"] == pytest.approx(0.0, abs=1e-9)
    assert shifted["pa_mpjpe_mm"] == pytest.approx(0.0, abs=1e-6)
    assert shifted["root_trans_rmse_mm"] == pytest.approx(10.0)
    assert shifted["joint_rmse_deg"] == pytest.approx(0.0, abs=1e-9)
    assert shifted["site_err_mm"] == pytest.approx(10.0)
    assert shifted["accel_err_mm_per_frame2"] == pytest.approx(0.0, abs=1e-6)  # constant offset
    assert shifted["time_ms_median"] == pytest.approx(4.0)
    assert shifted["lost_frame"] == -1
    # reprojection: 10 mm at depth ~4 m with f = 60 px → ~0.15 px
    assert 0.1 < shifted["reproj_px"] < 0.2

    frames = pd.read_csv(tmp_path / "metrics.csv")
    assert len(frames) == 2 * T
    assert {
        "mpjpe_mm",
        "site_grip_r_normal_mm",
        "site_grip_r_parallel_mm",
        "site_grip_r_violation_mm",
        "err_knee_l_deg",
        "err_root_rot_deg",
    } <= set(frames)
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert list(summary["method"]) == oracles
    assert "| oracle-shift |" in (tmp_path / "summary.md").read_text()
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["seed"] == 0 and meta["methods"] == oracles
    assert {"numpy", "mujoco"} <= set(meta["versions"]) and "commit" in meta["git"]
    q = pd.read_csv(tmp_path / "trajectories" / "oracle-shift_qpos.csv")
    np.testing.assert_allclose(q["root_x_m"], sequence.qpos[:, 0] + SHIFT_M, atol=1e-8)
    assert list(q.columns[:4]) == ["frame", "time_s", "root_x_m", "root_y_m"]
    tum = (tmp_path / "trajectories" / "tum" / "oracle-truth" / "pelvis.txt").read_text()
    rows = np.array([line.split() for line in tum.splitlines()], dtype=float)
    assert rows.shape == (T, 8)
    np.testing.assert_allclose(rows[:, 0], np.arange(T) / 30.0)
    np.testing.assert_allclose(rows[:, 1:4], sequence.qpos[:, :3], atol=1e-8)
    np.testing.assert_allclose(np.abs(rows[:, 7]), 1.0, atol=1e-8)  # identity, qw last
    for fig in (
        "fig_overlays.png",
        "fig_chronophotograph.png",
        "fig_error_vs_frame.png",
        "fig_site.png",
    ):
        assert (tmp_path / fig).stat().st_size > 1000, fig
    # an overlay video per method, one frame per input frame
    for name in oracles:
        video = cv2.VideoCapture(str(tmp_path / "videos" / f"{name}.mp4"))
        n = 0
        while video.read()[0]:
            n += 1
        video.release()
        assert n == T, name
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_site_error_split_for_the_door_curve(sequence, oracles):
    res = run_scene(sequence, methods=["oracle-shift"], progress=False)
    f = res.methods["oracle-shift"].frames
    # the 10 mm x shift splits between the cylinder normal (radial, in the x-y plane) and
    # the arc tangent; the plane normal (z) takes none of it
    total = np.hypot(f["site_grip_r_normal_mm"], f["site_grip_r_parallel_mm"])
    np.testing.assert_allclose(total, 10.0, rtol=1e-9)
    assert (f["site_grip_r_normal_mm"] > 0).all() and (f["site_grip_r_parallel_mm"] > 0).all()


def test_moving_bodies_are_those_below_a_tracked_joint():
    import geotrack
    from experiments.evaluate import moving_bodies

    model = geotrack.BodyModel.from_xml(body_xml(), tracked_joints=("elbow_r", "knee_l"))
    names = [model.body_names[i] for i in moving_bodies(model)]
    assert names == ["lower_arm_r", "hand_r", "shank_l", "foot_l"]
    everything = geotrack.BodyModel.from_xml(body_xml())
    assert len(moving_bodies(everything)) == len(everything.body_names)


def test_methods_see_only_frames_camera_model_first_pose_and_constraints(sequence):
    import dataclasses

    from experiments import methods as registry

    seen = {}

    def spy(ctx):
        seen["ctx"] = ctx
        return registry.MethodOutput(
            np.tile(ctx.q0, (len(ctx.frames), 1)), np.zeros(T), ("",) * T, np.zeros(T, int)
        )

    registry.register(registry.Method("spy", "test only", spy))
    try:
        run_scene(sequence, methods=["spy"], progress=False)
    finally:
        del registry.METHODS["spy"]
    ctx = seen["ctx"]
    fields = {f.name for f in dataclasses.fields(ctx)}
    assert fields == {
        "frames",
        "camera",
        "model",
        "q0",
        "constraints",
        "prior",
        "callback",
        "weight_scale",
        "options_overrides",
        "fps",
    }
    assert ctx.fps == sequence.fps  # a video's frame rate, as a user's file has it
    np.testing.assert_array_equal(ctx.q0, sequence.qpos[0])
    assert ctx.frames.shape == sequence.frames.shape
    assert ctx.constraints == sequence.constraints
    assert ctx.prior == sequence.prior


def test_a_method_that_fails_at_a_frame_is_lost_there(sequence, tmp_path):
    from experiments import methods as registry

    def failing(ctx):
        q = sequence.qpos.copy()
        q[3:] = np.nan
        return registry.MethodOutput(q, np.zeros(T), ("",) * T, np.zeros(T, int))

    registry.register(registry.Method("oracle-fail", "test only", failing))
    try:
        res = run_scene(sequence, methods=["oracle-fail"], out=tmp_path, progress=False)
    finally:
        del registry.METHODS["oracle-fail"]
    f = res.methods["oracle-fail"].frames
    np.testing.assert_allclose(f["mpjpe_mm"][:3], 0.0, atol=1e-9)
    assert f["mpjpe_mm"][3:].isna().all() and f["pa_mpjpe_mm"][3:].isna().all()
    assert res.row("oracle-fail")["lost_frame"] == 3


def test_estimated_surfaces_are_scored_per_round_against_the_true_locus(sequence, tmp_path):
    from experiments import methods as registry
    from geotrack import Curve, Cylinder, Plane

    def estimating(ctx):
        rounds = tuple(
            {
                "site": "grip_r",
                "round": k,
                "distance_m": 0.001 / k,
                "max_distance_m": 0.002,
                "best": k == 2,
                "status": "CONVERGED",
                "photometric": 3.0 - k,
                "newton_step_m": 0.004 / k,
                "accepted": k == 2,
                "surface": Curve(
                    Cylinder([0.0, 0.5 + 0.01 / k, 0.0], [0.0, 0.0, 1.0], 0.7),
                    Plane([0.0, 0.0, 1.0], 1.0 + 0.002 / k),
                ),
            }
            for k in (1, 2)
        )
        return registry.MethodOutput(
            sequence.qpos.copy(),
            np.zeros(T),
            ("",) * T,
            np.zeros(T, int),
            rounds,
            note="grip_r: CONVERGED",
        )

    registry.register(registry.Method("oracle-estimate", "test only", estimating))
    try:
        run_scene(sequence, methods=["oracle-estimate"], out=tmp_path, progress=False)
    finally:
        del registry.METHODS["oracle-estimate"]
    table = pd.read_csv(tmp_path / "surfaces.csv")
    assert list(table["round"]) == [1, 2] and list(table["best"]) == [False, True]
    # true: cylinder axis through (0, 0.5, 0), plane z = 1 (conftest)
    np.testing.assert_allclose(table["a_axis_offset_mm"], [10.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(table["b_offset_mm"], [2.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(table["distance_mm"], [1.0, 0.5])
    # what the estimation saw at each round, as the method reported it
    np.testing.assert_allclose(table["photometric"], [2.0, 1.0])
    np.testing.assert_allclose(table["newton_step_mm"], [4.0, 2.0])
    assert list(table["accepted"]) == [False, True]
    assert "grip_r: CONVERGED" in (tmp_path / "summary.md").read_text()
