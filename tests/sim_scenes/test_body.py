"""The shared body model: names, joints, limits, masses, sites, textures, merging."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from geotrack import GeoTrackError, Plane, SiteConstraint
from sim_scenes import _ik, body, ski

JOINTS = [
    "root",
    "spine_flex",
    "spine_lat",
    "spine_rot",
    "neck_flex",
    "neck_rot",
    *[
        f"{j}_{s}"
        for s in ("l", "r")
        for j in (
            "shoulder_flex",
            "shoulder_abd",
            "shoulder_rot",
            "elbow",
            "wrist_flex",
            "wrist_dev",
        )
    ],
    *[
        f"{j}_{s}"
        for s in ("l", "r")
        for j in ("hip_flex", "hip_abd", "hip_rot", "knee", "ankle_flex", "ankle_inv")
    ],
]


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(body.body_xml())


def test_compiles_alone_with_the_contract_names(model):
    names = [model.body(b).name for b in range(1, model.nbody)]
    assert set(body.BODY_NAMES) <= set(names)
    assert [model.joint(j).name for j in range(model.njnt)] == JOINTS
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and model.body(1).name == "pelvis"
    sites = {model.site(s).name for s in range(model.nsite)}
    assert {"grip_r", "grip_l", "sole_l", "sole_r"} <= sites


def test_every_hinge_limited_and_every_body_has_mass(model):
    for j in range(1, model.njnt):
        assert model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        lo, hi = model.jnt_range[j]
        assert model.jnt_limited[j] and lo <= 0.0 <= hi and lo < hi  # q0 = 0 inside the range
    assert np.all(model.body_mass[1:] > 0.1)
    assert 60.0 < model.body_mass.sum() < 100.0  # adult, kg


def test_default_pose_stands_on_the_ground(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for s in ("sole_l", "sole_r", "toe_l", "heel_r"):
        assert abs(data.site(s).xpos[2]) < 1e-12
    assert 1.7 < data.site("head_top").xpos[2] < 1.8


def test_grip_site_in_the_right_palm(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    hand = model.geom("hand_r")
    local = data.geom("hand_r").xmat.reshape(3, 3).T @ (
        data.site("grip_r").xpos - data.geom("hand_r").xpos
    )
    assert np.sum((local / hand.size) ** 2) < 1.0  # inside the hand's ellipsoid


def test_noise_length_sets_texrepeat():
    root = body.set_noise_length(body.load_body(), 0.015)
    reps = {m.get("texrepeat") for m in root.iter("material")}
    assert reps == {"3 3"}  # 0.045 m / 0.015 m
    with pytest.raises(GeoTrackError, match="noise length must be > 0"):
        body.set_noise_length(body.load_body(), 0.0)


def test_merge_rejects_other_angle_units():
    scene = ET.fromstring("<mujoco><compiler angle='radian'/><worldbody/></mujoco>")
    with pytest.raises(GeoTrackError, match="write the scene in degrees"):
        body.merge(scene, body.load_body())


def test_ski_body_has_ski_sites_on_the_undersides():
    m = mujoco.MjModel.from_xml_string(ski.body_xml())
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    for side in ("l", "r"):
        ski_geom = d.geom(f"ski_{side}")
        bottom = ski_geom.xpos[2] - m.geom(f"ski_{side}").size[2]
        for end in ("tip", "tail"):
            assert abs(d.site(f"ski_{side}_{end}").xpos[2] - bottom) < 1e-12
        assert m.geom(f"ski_{side}").bodyid[0] == m.body(f"foot_{side}").id


def test_ik_reaches_a_plane_within_limits(model):
    plane = Plane([0.3, 0.1, 1.0], 0.05)
    cons = [SiteConstraint(s, plane) for s in ("toe_l", "heel_l", "toe_r", "heel_r")]
    legs = [
        f"{j}_{s}"
        for s in ("l", "r")
        for j in ("hip_flex", "hip_abd", "hip_rot", "knee", "ankle_flex", "ankle_inv")
    ]
    res = _ik.solve_ik(model, model.qpos0.copy(), cons, joints=["root", *legs])
    assert res.status is _ik.IKStatus.CONVERGED and res.max_residual <= 1e-9
    data = mujoco.MjData(model)
    data.qpos[:] = res.qpos
    mujoco.mj_kinematics(model, data)
    for c in cons:
        assert plane.distance(data.site(c.site).xpos)[0] <= 1e-9
    for j in range(1, model.njnt):
        lo, hi = model.jnt_range[j]
        assert lo - 1e-12 <= res.qpos[model.jnt_qposadr[j]] <= hi + 1e-12
    with pytest.raises(GeoTrackError, match=r"IK joints \['knee'\] are not in the model"):
        _ik.solve_ik(model, model.qpos0.copy(), cons, joints=["knee"])
