"""Lift scene: planted feet at their fixed points, both grips on their handles' vertical
lines, the box rising straight up under the hands, seeds, limits, contacts, and the
rendered hands where the grips project."""

import mujoco
import numpy as np
import pytest

import geotrack  # noqa: F401  (selects the GL backend before mujoco is imported)
import sim_scenes
from sim_scenes import lift
from tests.sim_scenes.conftest import site_trajectory

FPS = lift.DEFAULTS["fps"]
N = lift.DEFAULTS["n_frames"]


@pytest.fixture(scope="module")
def motion():
    """The default-length seed-0 motion at the default 640x480 camera (no rendering)."""
    d = lift.DEFAULTS
    return lift.build(n_frames=N, width=d["width"], height=d["height"], fps=FPS, seed=0)


@pytest.fixture(scope="module")
def body_model(motion):
    return mujoco.MjModel.from_xml_string(motion.body_xml)


@pytest.fixture(scope="module")
def scene(motion):
    """The environment merged with the body (no camera)."""
    b = sim_scenes.body
    return mujoco.MjModel.from_xml_string(
        b.to_string(b.merge(b.parse(motion.scene_xml), b.parse(motion.body_xml)))
    )


def _scene_states(scene, body_model, motion, frames):
    """MjData of the merged scene at each of ``frames`` (body and box set)."""
    jmap = sim_scenes._render.JointMap(scene, body_model)
    heights = np.asarray(motion.env_qpos[lift.LIFT_JOINT])
    for i in frames:
        data = mujoco.MjData(scene)
        jmap.apply(motion.qpos[i], data.qpos)
        data.joint(lift.LIFT_JOINT).qpos[0] = heights[i]
        mujoco.mj_kinematics(scene, data)
        yield i, data


def test_feet_stay_at_their_fixed_points_flat_on_the_floor(motion, body_model):
    fixed = [c for c in motion.constraints if isinstance(c.surface, geotrack.FixedPoint)]
    assert [c.site for c in fixed] == list(lift.FOOT_SITES)
    for c in fixed:
        p = site_trajectory(body_model, motion.qpos, c.site)
        # IK polishes to ~1e-15 m; the brief's bound is 1e-6 m.
        assert np.max(c.surface.distance(p)) <= 1e-6
        assert abs(p[0, 2]) <= 1e-9  # on the floor z = 0 at frame 0
    # Flat: each foot's lateral axis is horizontal, so the whole sole touches the floor.
    data = mujoco.MjData(body_model)
    for q in motion.qpos[::9]:
        data.qpos[:] = q
        mujoco.mj_kinematics(body_model, data)
        for s in "lr":
            assert abs(data.body(f"foot_{s}").xmat.reshape(3, 3)[2, 1]) <= 1e-6


def test_grips_on_their_vertical_lines(motion, body_model):
    curves = [c for c in motion.constraints if isinstance(c.surface, geotrack.Curve)]
    assert [c.site for c in curves] == list(lift.GRIP_SITES)
    p = lift.params(0, motion.params["attempt"])
    for c, sign in zip(curves, (1.0, -1.0), strict=True):
        a, b = c.surface.a, c.surface.b
        np.testing.assert_allclose(a.normal, [1, 0, 0])
        np.testing.assert_allclose(b.normal, [0, 1, 0])
        assert a.offset == pytest.approx(p.handle_x) and b.offset == pytest.approx(
            sign * p.handle_y
        )
        grip = site_trajectory(body_model, motion.qpos, c.site)
        assert np.max(c.surface.distance(grip)) <= 1e-6
        assert np.ptp(grip[:, 2]) > 0.5  # the grip does move along its line: the lift


def test_box_rises_straight_up_under_the_hands(motion, body_model, scene):
    heights = np.asarray(motion.env_qpos[lift.LIFT_JOINT])
    assert heights.shape == (N,)
    assert heights[0] == 0.0 and heights[1] == 0.0  # resting on the floor at the start
    assert 0.5 <= heights.max() <= 0.65 and heights[-1] >= 0.35  # lifted, still off the floor
    assert heights[-1] < heights.max() - 0.05  # and lowered part of the way again
    handles, grips = [], []
    for _, data in _scene_states(scene, body_model, motion, range(N)):
        handles.append([data.site(h).xpos.copy() for h in lift.HANDLE_SITES])
        grips.append([data.site(g).xpos.copy() for g in lift.GRIP_SITES])
    handles, grips = np.array(handles), np.array(grips)
    np.testing.assert_allclose(grips, handles, atol=1e-6)  # each hand on its handle
    np.testing.assert_array_equal(np.ptp(handles[..., :2], axis=0), 0.0)  # only z moves
    np.testing.assert_allclose(handles[:, 0, 2] - handles[0, 0, 2], heights, atol=1e-12)
    box = scene.geom("box_body").id
    data = next(_scene_states(scene, body_model, motion, [0]))[1]
    assert data.geom_xpos[box][2] == pytest.approx(scene.geom_size[box][2])  # on the floor


def test_seeds_reproduce_and_differ(motion):
    assert lift.params(0) == lift.params(0)
    draws = [lift.params(s) for s in range(40)]
    spread = {"squat_deg": 6.0, "box_half_width": 0.015, "lift_s": 0.2, "cam_height": 0.2}
    for field, least in spread.items():  # half the range drawn, at least, over 40 seeds
        assert np.ptp([getattr(d, field) for d in draws]) > least, field
    assert {np.sign(d.cam_azimuth_deg) for d in draws} == {-1.0, 1.0}  # both sides, 3/4 front
    assert all(25.0 <= abs(d.cam_azimuth_deg) <= 40.0 for d in draws)
    a = lift.build(n_frames=20, width=160, height=120, fps=FPS, seed=3)
    # The same seed again, longer: the same motion (a function of time) and camera.
    b = lift.build(n_frames=40, width=160, height=120, fps=FPS, seed=3)
    np.testing.assert_array_equal(a.qpos, b.qpos[:20])
    np.testing.assert_array_equal(a.camera.R, b.camera.R)
    assert not np.allclose(a.camera.R, motion.camera.R)  # seed 3 vs the seed-0 fixture
    assert not np.allclose(a.qpos, motion.qpos[:20])


def test_joint_limits_and_smooth_motion(motion, body_model):
    m = body_model
    for j in range(1, m.njnt):
        q = motion.qpos[:, m.jnt_qposadr[j]]
        lo, hi = m.jnt_range[j]
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12), m.joint(j).name
    adr = [m.jnt_qposadr[j] for j in range(1, m.njnt)]
    step = np.degrees(np.abs(np.diff(motion.qpos[:, adr], axis=0)))
    assert step.max() <= 5.0  # the scene's own limit (lift._MAX_STEP_DEG)
    knee = motion.qpos[:, m.joint("knee_l").qposadr[0]]
    assert np.degrees(knee[0]) > 80.0 and np.degrees(knee.min()) < 30.0  # squat, then stand


def test_no_interpenetration(motion, body_model, scene):
    """Every body geom stays clear of the box, its handles and the walls (each hand around
    its own handle bar excepted); only the soles touch the floor."""
    body_geoms = {body_model.geom(g).name for g in range(body_model.ngeom)}
    env = [g for g in range(scene.ngeom) if scene.geom(g).name not in body_geoms]
    floor = scene.geom("floor").id
    ours = [scene.geom(n).id for n in sorted(body_geoms)]
    fromto = np.zeros(6)
    closest, floor_gap = np.inf, np.inf
    for _, data in _scene_states(scene, body_model, motion, range(0, N, 3)):
        for g in ours:
            gname = scene.geom(g).name
            for h in env:
                if {gname, scene.geom(h).name} in (
                    {"hand_l", "handle_bar_l"},
                    {"hand_r", "handle_bar_r"},
                ):
                    continue  # the hand closes around its bar by design
                d = mujoco.mj_geomDistance(scene, data, g, h, 0.5, fromto)
                if h == floor and gname.startswith("foot_"):
                    floor_gap = min(floor_gap, d)
                else:
                    closest = min(closest, d)
    assert closest > 0.0
    assert floor_gap > -1e-6  # the feet stand on the floor, not in it


def test_prior_constraints_and_tracked_joints(motion, body_model):
    assert motion.prior == (geotrack.SurfacePrior(lift.FOOT_SITES, "point"),)
    assert [c.site for c in motion.constraints] == [*lift.FOOT_SITES, *lift.GRIP_SITES]
    assert motion.tracked_joints == tuple(body_model.joint(j).name for j in range(body_model.njnt))
    assert motion.tracked_joints[0] == "root"


def test_registry_render_and_config(tmp_path, monkeypatch):
    monkeypatch.setenv("GEOTRACK_CACHE", str(tmp_path))
    assert "lift" in sim_scenes.names()
    seq = sim_scenes.render("lift", n_frames=2, width=64, height=48, seed=0, cache=False)
    assert seq.frames.shape == (2, 48, 64, 3)
    assert seq.config["scene"] == "lift" and seq.config["n_frames"] == 2
    assert seq.config["handle_y_m"] == pytest.approx(lift.params(0, seq.config["attempt"]).handle_y)
    mujoco.MjModel.from_xml_string(seq.body_xml)  # the body alone, no box
    assert "box_body" not in seq.body_xml and "box_body" in seq.scene_xml


def test_render_shows_hands_on_the_box_handles(body_model):
    """Frames 0, 33, 66, 99 at 160x120: each grip projects onto its rendered hand, and the
    box is rendered where it is (the depth at its centre's pixel is its front's)."""
    m = lift.build(n_frames=N, width=160, height=120, fps=FPS, seed=0)
    small = m.camera
    pick = np.array([0, 33, 66, 99])
    heights = np.asarray(m.env_qpos[lift.LIFT_JOINT])
    seq = sim_scenes.render_motion(
        m.scene_xml,
        m.qpos[pick],
        small,
        body_xml=m.body_xml,
        env_qpos={lift.LIFT_JOINT: heights[pick]},
    )
    p = lift.params(0, m.params["attempt"])
    for s in "lr":
        hand = body_model.body(f"hand_{s}").id
        uv = np.rint(small.project(site_trajectory(body_model, seq.qpos, f"grip_{s}"))).astype(int)
        for t, (u, v) in enumerate(uv):
            # Measured 2026-12-15 at 160x120, seed 0: 33-40 pixels of the near hand, 13-14
            # of the far one (partly behind the box); checked with a 2x margin.
            assert (seq.segmentation[t] == hand).sum() >= 6, (s, t)
            assert np.any(seq.segmentation[t, v - 1 : v + 2, u - 1 : u + 2] == hand), (s, t)
    centre = np.array([[p.handle_x, 0.0, h + p.box_height / 2] for h in heights[pick]])
    uv = np.rint(small.project(centre)).astype(int)
    depth = small.to_camera(centre)[:, 2]
    reach = np.hypot(p.box_half_depth, p.box_half_width)  # centre to a vertical edge
    for t, (u, v) in enumerate(uv):
        assert seq.segmentation[t, v, u] == -1  # environment, not body
        assert depth[t] - reach <= seq.depth[t, v, u] <= depth[t], t
    # High-contrast texture on the body: measured std 41-42 grey levels at 160x120, seed 0
    # (51 at 640x480; the whole 640x480 frame 31.5, the far floor blurring).
    for t in range(len(pick)):
        assert np.std(seq.frames[t][seq.segmentation[t] >= 0].astype(float)) > 30
