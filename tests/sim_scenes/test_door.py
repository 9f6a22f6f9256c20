"""Door scene: the grip site on the hinge circle, door angle range, seeds, limits, contacts,
image motion, and the rendered hand where the grip projects."""

import mujoco
import numpy as np
import pytest

import geotrack  # noqa: F401  (selects the GL backend before mujoco is imported)
import sim_scenes
from sim_scenes import door
from tests.sim_scenes.conftest import site_trajectory

FPS = door.DEFAULTS["fps"]
N = door.DEFAULTS["n_frames"]


@pytest.fixture(scope="module")
def motion():
    """The default-length seed-0 motion at the default 640x480 camera (no rendering)."""
    d = door.DEFAULTS
    return door.build(n_frames=N, width=d["width"], height=d["height"], fps=FPS, seed=0)


@pytest.fixture(scope="module")
def body_model(motion):
    return mujoco.MjModel.from_xml_string(motion.body_xml)


def test_grip_site_on_circle_every_frame(motion, body_model):
    grip = site_trajectory(body_model, motion.qpos, door.GRIP_SITE)
    assert len(motion.constraints) == 2
    for c in motion.constraints:
        assert c.site == "grip_r"
        # IK polishes to 1e-9 m; the brief's bound is 1e-6 m.
        assert np.max(c.surface.distance(grip)) <= 1e-6
    cyl, plane = (c.surface for c in motion.constraints)
    assert isinstance(cyl, geotrack.Cylinder) and isinstance(plane, geotrack.Plane)
    np.testing.assert_allclose(cyl.axis, [0, 0, 1])
    np.testing.assert_allclose(plane.normal, [0, 0, 1])


def test_door_angle_range_and_door_follows_hand(motion, body_model):
    angles = np.asarray(motion.env_qpos[door.HINGE_JOINT])
    assert angles.shape == (N,)
    assert angles[0] == 0.0
    opened = np.degrees(angles.max() - angles.min())
    assert 60.0 <= opened <= 90.0
    assert np.all(np.diff(angles) >= 0)  # the door only opens
    # The door's angle is the hand's angle around the hinge axis (axis -z: clockwise).
    grip = site_trajectory(body_model, motion.qpos, door.GRIP_SITE)
    hand = np.unwrap(np.arctan2(grip[:, 1], grip[:, 0]))
    np.testing.assert_allclose(-(hand - hand[0]), angles, atol=1e-6)


def test_seeds_reproduce_and_differ(motion):
    assert door.params(0) == door.params(0)
    assert door.params(0) != door.params(1)
    opening = [door.params(s).open_deg for s in range(50)]
    assert 60.0 <= min(opening) and max(opening) <= 90.0 and np.ptp(opening) > 20.0
    a = door.build(n_frames=20, width=160, height=120, fps=FPS, seed=3)
    b = door.build(n_frames=20, width=160, height=120, fps=FPS, seed=3)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.camera.R, b.camera.R)
    assert not np.allclose(a.camera.R, motion.camera.R)  # seed 3 vs the seed-0 fixture
    assert not np.allclose(a.qpos, motion.qpos[:20])


def test_joint_limits_and_still_joints(motion, body_model):
    m = body_model
    for j in range(1, m.njnt):
        q = motion.qpos[:, m.jnt_qposadr[j]]
        lo, hi = m.jnt_range[j]
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12), m.joint(j).name
        if m.joint(j).name not in door.TRACKED_JOINTS:
            assert np.ptp(q) == 0.0, f"{m.joint(j).name} moves but is not tracked"
    np.testing.assert_array_equal(np.ptp(motion.qpos[:, :7], axis=0), 0.0)  # feet fixed
    moving = [n for n in door.TRACKED_JOINTS if np.ptp(motion.qpos[:, m.joint(n).qposadr[0]]) > 0]
    assert tuple(moving) == tuple(motion.tracked_joints)


def test_no_interpenetration_with_the_door(motion, body_model):
    scene = mujoco.MjModel.from_xml_string(
        sim_scenes.body.to_string(
            sim_scenes.body.merge(
                sim_scenes.body.parse(motion.scene_xml), sim_scenes.body.parse(motion.body_xml)
            )
        )
    )
    data = mujoco.MjData(scene)
    jmap = sim_scenes._render.JointMap(scene, body_model)
    door_geoms = [scene.geom(n).id for n in ("door_panel", "handle_rose", "handle_neck")]
    arm = [scene.geom(n).id for n in ("hand_r", "lower_arm_r", "upper_arm_r")]
    body_geoms = [
        g for g in range(scene.ngeom) if scene.geom(g).name in _body_geom_names(body_model)
    ]
    fromto = np.zeros(6)
    closest = np.inf
    for i in range(0, N, 3):
        jmap.apply(motion.qpos[i], data.qpos)
        data.joint(door.HINGE_JOINT).qpos[0] = motion.env_qpos[door.HINGE_JOINT][i]
        mujoco.mj_kinematics(scene, data)
        for g in body_geoms:
            for h in door_geoms:
                if g == scene.geom("hand_r").id and h == scene.geom("handle_neck").id:
                    continue  # the hand closes around the knob's neck by design
                closest = min(closest, mujoco.mj_geomDistance(scene, data, g, h, 0.5, fromto))
        for g in arm:  # the arm never passes through the knob either
            if g != scene.geom("hand_r").id:
                k = scene.geom("handle_knob").id
                closest = min(closest, mujoco.mj_geomDistance(scene, data, g, k, 0.5, fromto))
    assert closest > 0.0


def _body_geom_names(model):
    return {model.geom(g).name for g in range(model.ngeom)}


def test_image_motion_and_limb_width(motion, body_model):
    """At 640x480: body geom centres move <= 3 px/frame on average; forearm >= 8 px wide."""
    cam = motion.camera
    data = mujoco.MjData(body_model)
    uv, depth = [], []
    for q in motion.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(body_model, data)
        uv.append(cam.project(data.geom_xpos))
        depth.append(cam.to_camera(data.geom_xpos)[:, 2])
    uv = np.array(uv)
    speed = np.linalg.norm(np.diff(uv, axis=0), axis=2)  # (T-1, n_geoms) px/frame
    assert speed.mean() <= 3.0
    forearm = body_model.geom("lower_arm_r").id
    width_px = 2 * body_model.geom_size[forearm][0] * cam.fx / np.array(depth)[:, forearm]
    assert width_px.min() >= 8.0
    inside = (uv[..., 0] > 0) & (uv[..., 0] < cam.width - 1) & (uv[..., 1] > 0)
    assert np.all(inside & (uv[..., 1] < cam.height - 1))


def test_registry_render_and_config(tmp_path, monkeypatch):
    monkeypatch.setenv("GEOTRACK_CACHE", str(tmp_path))
    assert "door" in sim_scenes.names()
    seq = sim_scenes.render("door", n_frames=2, width=64, height=48, seed=0, cache=False)
    assert seq.frames.shape == (2, 48, 64, 3)
    assert seq.config["scene"] == "door" and seq.config["n_frames"] == 2
    assert seq.config["radius_m"] == pytest.approx(door.params(0, seq.config["attempt"]).radius)
    assert seq.tracked_joints == door.TRACKED_JOINTS
    mujoco.MjModel.from_xml_string(seq.body_xml)  # the body alone, no door
    assert "door_panel" not in seq.body_xml and "door_panel" in seq.scene_xml


def test_render_shows_hand_at_grip():
    """Every 11th frame of the default opening at 320x240: the hand covers the grip."""
    m = door.build(n_frames=N, width=320, height=240, fps=FPS, seed=0)
    pick = np.arange(0, N, 11)
    seq = sim_scenes.render_motion(
        m.scene_xml,
        m.qpos[pick],
        m.camera,
        body_xml=m.body_xml,
        env_qpos={k: np.asarray(v)[pick] for k, v in m.env_qpos.items()},
    )
    model = mujoco.MjModel.from_xml_string(seq.body_xml)
    hand = model.body("hand_r").id
    uv = np.rint(seq.camera.project(site_trajectory(model, seq.qpos, "grip_r"))).astype(int)
    hits = 0
    for t, (u, v) in enumerate(uv):
        hits += bool(np.any(seq.segmentation[t, v - 1 : v + 2, u - 1 : u + 2] == hand))
        # Measured 2026-12-12 at 640x480: 30,000-32,300 body pixels, 470-670 hand pixels;
        # a quarter of that at 320x240, checked with a ~2x margin.
        assert (seq.segmentation[t] >= 0).sum() > 4000
        assert (seq.segmentation[t] == hand).sum() > 60
    assert hits >= 0.8 * len(pick)
    assert np.std(seq.frames[0].astype(float)) > 30  # high-contrast texture everywhere


def test_motion_is_smooth(motion, body_model):
    """No joint jumps between frames; the door starts and ends at rest."""
    adr = [body_model.joint(j).qposadr[0] for j in door.TRACKED_JOINTS]
    step = np.degrees(np.abs(np.diff(motion.qpos[:, adr], axis=0)))
    assert step.max() <= 5.0  # the scene's own limit (door._MAX_STEP_DEG)
    angles = np.asarray(motion.env_qpos[door.HINGE_JOINT])
    assert angles[1] == 0.0 and angles[-1] == angles[-2]


def test_prior_says_what_a_user_knows(motion):
    """The grip runs on a circle in a horizontal plane; centre, radius, height unknown."""
    (prior,) = motion.prior
    assert prior.sites == (door.GRIP_SITE,) and prior.family == "circle"
    assert prior.direction == (0.0, 0.0, 1.0)
    assert {c.site for c in motion.constraints} == set(prior.sites)


def test_planted_feet_are_fixed_points(body_model):
    """door-full's foot FixedPoints hold in every frame of the motion (the brief: 1e-6 m)."""
    seq = sim_scenes.render("door", width=32, height=24, seed=0, cache=False)
    full = door.whole_body(seq)
    assert full.n_frames == N and full.tracked_joints == tuple(seq.joint_names)
    fixed = [c for c in full.constraints if isinstance(c.surface, geotrack.FixedPoint)]
    assert [c.site for c in fixed] == list(door.FOOT_SITES)
    for c in fixed:
        # measured 0.0 m: the root and the legs never move (test_joint_limits_and_still_joints)
        assert np.max(c.surface.distance(site_trajectory(body_model, full.qpos, c.site))) <= 1e-6
    assert full.prior == (*door.prior(), geotrack.SurfacePrior(door.FOOT_SITES, "point"))
    bare = door.whole_body(seq, feet=False)
    assert [c.site for c in bare.constraints] == [door.GRIP_SITE] * 2
    assert bare.prior == door.prior() and bare.tracked_joints == full.tracked_joints
