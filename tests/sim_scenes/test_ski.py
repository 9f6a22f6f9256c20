"""Ski scene: exact constraints, valid kinematics, camera model, image motion, texture."""

import cv2
import mujoco
import numpy as np
import pytest

import sim_scenes
from geotrack import Camera, GeoTrackError, Plane
from sim_scenes import ski
from sim_scenes._contacts import penetrations
from sim_scenes._render import JointMap
from tests.sim_scenes.conftest import body_flow

# 160x120 renders see the same world as 640x480 (the camera is fitted in angles), so image
# distances scale by 640 / 160 = 4.
TO_640 = 4.0


def _model(seq):
    return mujoco.MjModel.from_xml_string(seq.body_xml)


def test_sequence_contract(ski_full):
    seq = ski_full
    model = _model(seq)
    assert seq.frames.shape == (140, 120, 160, 3) and seq.frames.dtype == np.uint8
    assert seq.qpos.shape == (140, model.nq)
    assert seq.depth.shape == seq.segmentation.shape == (140, 120, 160)
    assert seq.joint_names[0] == "root" and len(seq.joint_names) == model.njnt
    assert seq.fps == 30.0
    assert seq.config["scene"] == "ski" and seq.config["n_frames"] == 140
    assert set(seq.tracked_joints) == set(ski.TRACKED_JOINTS)
    assert [c.site for c in seq.constraints] == list(ski.SKI_SITES)
    assert all(isinstance(c.surface, Plane) for c in seq.constraints)
    # depth is inf exactly where segmentation shows neither body nor environment (sky)
    assert np.all(np.isfinite(seq.depth[seq.segmentation >= 0]))


def test_ski_sites_on_slope_and_skis_flat_every_frame(ski_full):
    seq = ski_full
    model = _model(seq)
    data = mujoco.MjData(model)
    plane = seq.constraints[0].surface
    worst_site, worst_flat = 0.0, 0.0
    for q in seq.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for c in seq.constraints:
            worst_site = max(worst_site, c.surface.distance(data.site(c.site).xpos)[0])
        for side in ("l", "r"):
            lateral = data.site(f"ski_{side}_tip").xmat.reshape(3, 3)[:, 1]
            worst_flat = max(worst_flat, abs(lateral @ plane.normal))
    # IK tolerance is 1e-9 m; measured max 8e-16 m (seed 0, 2026-12-12)
    assert worst_site <= 1e-9
    assert worst_flat <= 1e-9


def test_no_interpenetration(ski_full):
    seq = ski_full
    body_model = _model(seq)
    scene = mujoco.MjModel.from_xml_string(seq.scene_xml)
    joint_map = JointMap(scene, body_model)
    q_scene = scene.qpos0.copy()
    for t in range(0, seq.n_frames, 5):
        joint_map.apply(seq.qpos[t], q_scene)
        assert penetrations(scene, q_scene) == [], f"frame {t}"


def test_joint_limits_and_untracked_joints(ski_full):
    seq = ski_full
    model = _model(seq)
    for j in range(1, model.njnt):
        name = model.joint(j).name
        q = seq.qpos[:, model.jnt_qposadr[j]]
        lo, hi = model.jnt_range[j]
        assert model.jnt_limited[j], name
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12), name
        if name not in seq.tracked_joints:  # a tracker leaves these at q0: they must not move
            assert np.ptp(q) == 0.0, name


def test_motion_is_not_periodic(ski_full):
    pelvis = ski_full.qpos[:, :3]
    assert np.linalg.norm(pelvis[-1] - pelvis[0]) > 3.0  # metres down the slope


def test_same_seed_same_sequence_and_prefix(ski_full, scene_cache):
    # A shorter render is the first frames of the longer one (motion is a function of time).
    short = sim_scenes.render("ski", n_frames=6, width=160, height=120, seed=0, cache=False)
    assert np.array_equal(short.qpos, ski_full.qpos[:6])
    assert np.array_equal(short.frames, ski_full.frames[:6])
    assert np.array_equal(short.segmentation, ski_full.segmentation[:6])
    other = sim_scenes.render("ski", n_frames=6, width=160, height=120, seed=1, cache=False)
    assert not np.allclose(other.qpos, short.qpos)
    assert other.config["ski"] != short.config["ski"]
    assert np.mean(other.frames != short.frames) > 0.1


def test_camera_model_matches_rendering(ski_image):
    """Geom centres projected with K, R, t land on their own body in the segmentation,
    and the depth there lies between the geom's front surface and its centre."""
    seq = ski_image
    model = _model(seq)
    data = mujoco.MjData(model)
    scene = mujoco.MjModel.from_xml_string(seq.scene_xml)
    scene_data = mujoco.MjData(scene)
    mujoco.mj_forward(scene, scene_data)
    same = Camera.from_mujoco(scene, scene_data, "geotrack_view", 640, 480)
    assert np.allclose(same.K, seq.camera.K) and np.allclose(same.R, seq.camera.R)
    assert np.allclose(same.t, seq.camera.t)
    geoms = ["pelvis", "chest", "head", "thigh_l", "thigh_r", "shank_l", "shank_r"]
    for t, q in enumerate(seq.qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g in geoms:
            centre = data.geom(g).xpos
            u, v = np.rint(seq.camera.project(centre)[0]).astype(int)
            assert seq.segmentation[t, v, u] == model.geom(g).bodyid[0], (t, g)
            z = seq.camera.to_camera(centre)[0, 2]
            assert z - model.geom_rbound[model.geom(g).id] <= seq.depth[t, v, u] <= z, (t, g)


def test_image_motion_and_limb_size(ski_full):
    flows = body_flow(ski_full)
    per_frame = np.array([f.mean() for f in flows]) * TO_640
    # Brief: mean body motion <= ~3 px/frame at 640x480. Measured at 160x120 (x4), seed 0:
    # mean 2.2, largest per-frame mean 3.4 (640x480 direct render: 2.23 / 3.45).
    assert per_frame.mean() <= 3.0
    assert per_frame.max() <= 4.0
    model = _model(ski_full)
    data = mujoco.MjData(model)
    f640 = ski_full.camera.fy * TO_640
    widths = []
    for q in ski_full.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g in ("lower_arm_l", "lower_arm_r"):
            z = ski_full.camera.to_camera(data.geom(g).xpos)[0, 2]
            widths.append(2 * model.geom(g).size[0] * f640 / z)
    # Brief: thinnest tracked limb >= ~8 px at 640x480; measured min 12.6 px (seed 0).
    assert min(widths) >= 8.0


def test_skier_fully_in_view(ski_full):
    seq = ski_full
    model = _model(seq)
    for t in range(seq.n_frames):
        seg = seq.segmentation[t]
        border = np.concatenate([seg[0], seg[-1], seg[:, 0], seg[:, -1]])
        assert np.all(border < 0), f"body touches the image border in frame {t}"
        assert set(np.unique(seg[seg >= 0])) >= {model.body(b).id for b in ("pelvis", "torso")}


def test_texture_contrast_inside_body_parts(ski_image):
    """High-contrast noise (docs/facts.md: grey std >= 30/255 tracks well) inside every part."""
    seq = ski_image
    model = _model(seq)
    kernel = np.ones((3, 3), np.uint8)
    for b in range(1, model.nbody):
        stds = []
        for frame, seg in zip(seq.frames, seq.segmentation, strict=True):
            mask = cv2.erode((seg == b).astype(np.uint8), kernel).astype(bool)
            if mask.sum() >= 20:
                stds.append(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)[mask].std())
        assert stds, model.body(b).name
        # Measured at 640x480, seed 0 (2026-12-12): >= 29 grey levels except the feet
        # (boot + thin ski at a grazing angle, ~18); bounds are ~15% below.
        bound = 15.0 if model.body(b).name.startswith("foot") else 25.0
        assert min(stds) >= bound, (model.body(b).name, min(stds))


def test_shading_off_is_pure_albedo(scene_cache):
    lit = sim_scenes.render("ski", n_frames=2, width=160, height=120, cache=False)
    flat = sim_scenes.render("ski", n_frames=2, width=160, height=120, shading=False, cache=False)
    assert flat.config["shading"] is False
    assert np.array_equal(flat.segmentation, lit.segmentation)
    assert not np.array_equal(flat.frames, lit.frames)
    scene = mujoco.MjModel.from_xml_string(flat.scene_xml)
    assert scene.nlight == 1  # the sun is switched off at render time, not removed


def test_ski_rejects_too_many_frames():
    with pytest.raises(GeoTrackError, match="at most 300 frames"):
        sim_scenes.render("ski", n_frames=301, width=160, height=120, cache=False)


def test_slope_angle_is_configurable():
    motion = ski.build(
        n_frames=3, width=64, height=48, fps=30.0, seed=0, ski_params=ski.params(0, slope_deg=26.0)
    )
    normal = motion.constraints[0].surface.normal
    assert np.degrees(np.arccos(normal[2])) == pytest.approx(26.0, abs=1e-9)
    assert motion.params["ski"]["slope_deg"] == 26.0
    with pytest.raises(GeoTrackError, match=r"unknown ski parameters \['slope'\]"):
        ski.params(0, slope=10.0)


def test_gl_failure_becomes_a_clear_error(monkeypatch):
    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    seq_model = mujoco.MjModel.from_xml_string(ski.body_xml())
    from sim_scenes._render import SceneRenderer

    with pytest.raises(RuntimeError, match="could not create an off-screen OpenGL context"):
        SceneRenderer(seq_model, seq_model, 64, 48)
