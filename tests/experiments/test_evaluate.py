"""Summary columns that depend on which joints are tracked: the root found by joint kind,
never by name (a hinge ``spine_rot`` is not the root), and the headline joint sets."""

import dataclasses

import numpy as np
import pytest

import geotrack
from experiments.evaluate import frame_table, joint_spec, summary_row, truth_of
from experiments.methods import MethodOutput
from sim_scenes.door import TRACKED_JOINTS as DOOR_9DOF  # spine + right arm hinges

ROOT_COLUMNS = (
    "root_rot_rmse_deg",
    "root_trans_rmse_mm",
    "root_trans_err_mm",
    "ate_se3_root_mm",
    "ate_sim3_root_mm",
    "rpe_root_mm",
)


def _score(seq, qpos):
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    truth = truth_of(seq, model)
    t = len(qpos)
    out = MethodOutput(qpos, np.full(t, 0.001), ("OK",) * t, np.ones(t, int))
    table = frame_table("m", out, truth, model)
    return model, table, summary_row("m", "", table, truth, out)


def _perturbed(seq, spine_rot_deg: float, root_yaw_deg: float = 0.0) -> np.ndarray:
    model = geotrack.BodyModel.from_xml(seq.body_xml).model
    q = seq.qpos.copy()
    q[:, model.joint("spine_rot").qposadr[0]] += np.radians(spine_rot_deg)
    a = model.joint("root").qposadr[0] + 3  # the free joint's quaternion w, x, y, z
    half = np.radians(root_yaw_deg) / 2  # the truth's root orientation is the identity
    q[:, a : a + 4] = [np.cos(half), 0.0, 0.0, np.sin(half)]
    return q


def test_a_hinge_named_like_a_rotation_is_not_the_root(sequence):
    # every joint tracked; the spine's hinge "spine_rot" is 3° off, the root's orientation 2°
    model, _, row = _score(sequence, _perturbed(sequence, 3.0, root_yaw_deg=2.0))
    n_angular = len(joint_spec(model))  # the hinges + the root's orientation
    assert row["root_rot_rmse_deg"] == pytest.approx(2.0)
    assert row["rmse_spine_rot_deg"] == pytest.approx(3.0)
    # the hinge is in the no-root RMSE (the old suffix rule dropped it and reported it as
    # the root), the root orientation is not
    assert row["joint_rmse_no_root_deg"] == pytest.approx(np.sqrt(9.0 / (n_angular - 1)))
    assert row["joint_rmse_deg"] == pytest.approx(np.sqrt((9.0 + 4.0) / n_angular))
    assert row["root_trans_err_mm"] == pytest.approx(0.0, abs=1e-9)


def test_door_like_model_without_a_tracked_root(sequence):
    door = dataclasses.replace(sequence, tracked_joints=DOOR_9DOF)
    _, table, row = _score(door, _perturbed(door, 3.0))
    for key in ROOT_COLUMNS:
        assert np.isnan(row[key]), key
    # all 9 hinges, spine_rot included
    assert row["joint_rmse_no_root_deg"] == pytest.approx(1.0)  # sqrt(3² / 9)
    assert row["joint_rmse_deg"] == pytest.approx(1.0)
    # headline MPJPE: the 8 bodies the spine carries (torso, head, both arms); the pelvis and
    # the legs are exact by construction and only counted in mpjpe_all_mm
    assert row["mpjpe_mm"] > 0
    assert row["mpjpe_all_mm"] == pytest.approx(row["mpjpe_mm"] * 8 / 15)
    # the pelvis does not move: root-relative = world error over the same bodies
    assert row["mpjpe_root_rel_mm"] == pytest.approx(row["mpjpe_mm"])
    # a rotation of the whole upper body about the spine is a rigid motion of those bodies
    assert row["pa_mpjpe_mm"] == pytest.approx(0.0, abs=1e-6)
    assert np.isfinite(table["rpe_grip_r_mm"].iloc[1:]).all()


def test_benchmark_and_report_names_are_summary_keys(sequence):
    from experiments.ablations import METRICS
    from experiments.report import SUMMARY_COLUMNS

    _, _, row = _score(sequence, sequence.qpos.copy())
    benchmark = ("mpjpe_mm", "mpjpe_root_rel_mm", "pa_mpjpe_mm", "accel_err_mm_per_frame2")
    for key in (*benchmark, "site_err_mm", *SUMMARY_COLUMNS, *METRICS):
        assert key in row, key
    for key in benchmark:
        assert row[key] == pytest.approx(0.0, abs=1e-9), key
