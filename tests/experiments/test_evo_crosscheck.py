"""Our ATE and RPE (experiments.metrics, our own numpy) against evo itself, on the TUM files
the experiments export: evo reads them, aligns (Umeyama SE(3) / Sim(3)) and scores them."""

import copy
import dataclasses

import mujoco
import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.tools import file_interface

import geotrack
from experiments.evaluate import frame_table, summary_row, truth_of
from experiments.export import write_tum
from experiments.methods import MethodOutput

T = 40


def _walk(model: mujoco.MjModel, rng=None) -> np.ndarray:
    """A root that walks a curve, bobs and turns, a swinging arm; ``rng`` adds smooth
    errors of a few mm / tenths of a degree and a 3 % scale error along x."""
    data = mujoco.MjData(model)
    f = np.arange(T)
    noise = (lambda s: np.cumsum(rng.normal(0.0, s, T))) if rng else (lambda s: np.zeros(T))
    x = 0.03 * f * (1.03 if rng else 1.0) + noise(0.001)
    y, z = 0.2 * np.sin(f / 8) + noise(0.001), 1.0 + 0.02 * np.cos(f / 5) + noise(0.0005)
    yaw, tilt = 0.05 * f + noise(0.003), noise(0.003)
    elbow, spine = 0.2 + 0.05 * f + noise(0.01), 0.1 * np.sin(f / 6) + noise(0.01)
    qpos = np.empty((T, model.nq))
    for t in range(T):
        data.qpos[:] = model.qpos0
        quat = np.empty(4)
        mujoco.mju_euler2Quat(quat, [tilt[t], 0.0, yaw[t]], "xyz")
        data.joint("root").qpos[:] = [x[t], y[t], z[t], *quat]
        data.joint("elbow_r").qpos[0] = elbow[t]
        data.joint("spine_rot").qpos[0] = spine[t]
        qpos[t] = data.qpos
    return qpos


@pytest.fixture
def scored(sequence, tmp_path):
    model = geotrack.BodyModel.from_xml(sequence.body_xml, tracked_joints=sequence.tracked_joints)
    seq = dataclasses.replace(
        sequence, frames=np.zeros((T, 48, 64, 3), np.uint8), qpos=_walk(model.model)
    )
    est = _walk(model.model, np.random.default_rng(1234))
    truth = truth_of(seq, model)
    out = MethodOutput(est, np.full(T, 0.001), ("OK",) * T, np.ones(T, int))
    row = summary_row("est", "", frame_table("est", out, truth, model), truth, out)
    write_tum(tmp_path / "truth", model, seq.qpos, seq.fps, ["grip_r"])
    write_tum(tmp_path / "est", model, est, seq.fps, ["grip_r"])
    return row, tmp_path, model.body_names[truth.root]


def _evo(ref_path, est_path) -> dict:
    """evo's ATE (SE(3), Sim(3)) and RPE (δ = 1 frame) RMSEs, mm."""
    ref = file_interface.read_tum_trajectory_file(ref_path)
    est = file_interface.read_tum_trajectory_file(est_path)
    ref, est = sync.associate_trajectories(ref, est)
    out = {}
    for key, scale in (("ate_se3", False), ("ate_sim3", True)):
        aligned = copy.deepcopy(est)
        aligned.align(ref, correct_scale=scale)
        ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
        ape.process_data((ref, aligned))
        out[key] = 1000 * ape.get_statistic(evo_metrics.StatisticsType.rmse)
    rpe = evo_metrics.RPE(
        evo_metrics.PoseRelation.translation_part, 1, evo_metrics.Unit.frames, all_pairs=False
    )
    rpe.process_data((ref, est))
    out["rpe"] = 1000 * rpe.get_statistic(evo_metrics.StatisticsType.rmse)
    return out


@pytest.mark.parametrize("trajectory", ["root", "grip_r"])
def test_ate_and_rpe_match_evo_on_exported_tum_files(scored, trajectory):
    row, d, root_body = scored
    name = f"{root_body}.txt" if trajectory == "root" else f"site_{trajectory}.txt"
    ref = _evo(d / "truth" / name, d / "est" / name)
    ours = {key: row[f"{key}_{trajectory}_mm"] for key in ("ate_se3", "ate_sim3", "rpe")}
    # the files hold 9 decimals (1e-6 mm); measured agreement ~1e-7 mm on errors of mm
    assert ours == pytest.approx(ref, rel=1e-6, abs=1e-5)
    assert ours["ate_sim3"] < ours["ate_se3"] and ours["ate_se3"] > 1.0  # a real test case
