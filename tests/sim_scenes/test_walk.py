"""Walk scene: planted stance feet, swing clearance, the contact schedule, caching."""

import mujoco
import numpy as np
import pytest

import sim_scenes
from geotrack import FixedPoint, GeoTrackError, SiteConstraint
from sim_scenes import _cache, walk
from sim_scenes._contacts import penetrations
from sim_scenes._render import JointMap

N = walk.DEFAULTS["n_frames"]
FPS = walk.DEFAULTS["fps"]


@pytest.fixture(scope="module")
def motion():
    """The default clip of seed 0 (no rendering; the camera is fitted for 160x120)."""
    return walk.build(n_frames=N, width=160, height=120, fps=FPS, seed=0)


@pytest.fixture(scope="module")
def sites(motion):
    """Heel/toe positions (T, 4, 3) in FOOT_SITES order, and the foot x axes (T, 2, 3, 3)
    rotation matrices of foot_l, foot_r."""
    model = mujoco.MjModel.from_xml_string(motion.body_xml)
    data = mujoco.MjData(model)
    pos, rot = [], []
    for q in motion.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos.append([data.site(s).xpos.copy() for s in walk.FOOT_SITES])
        rot.append([data.body(f"foot_{s}").xmat.reshape(3, 3).copy() for s in ("l", "r")])
    return np.array(pos), np.array(rot)


def _runs(mask):
    """(start, stop) of the runs of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2], strict=True))


def test_stance_sites_at_their_points_and_feet_flat(motion, sites):
    pos, rot = sites
    worst, worst_flat, n_checked = 0.0, 0.0, 0
    for c in motion.constraints:
        assert isinstance(c.surface, FixedPoint) and c.active.shape == (N,)
        assert abs(c.surface.point[2]) < 1e-12  # landing points lie on the floor z = 0
        frames = np.flatnonzero(c.active)
        err = np.linalg.norm(pos[frames, walk.FOOT_SITES.index(c.site)] - c.surface.point, axis=1)
        worst = max(worst, err.max())
        side = c.site[-1]
        lateral = rot[frames, ("l", "r").index(side)][:, :, 1]  # the foot's y axis
        worst_flat = max(worst_flat, np.abs(lateral[:, 2]).max())
        n_checked += len(frames)
    # IK tolerance 1e-9 m; measured 1.2e-15 m, flat 3e-16 (seed 0; seeds 0-9: <= 1.2e-11 m,
    # 7e-13; 2026-12-15)
    assert worst <= 1e-6 and worst_flat <= 1e-6
    assert n_checked > N  # both feet, most frames


def test_swing_feet_clear_the_floor(motion, sites):
    pos, _ = sites
    schedule = walk.stance_schedule(motion)
    assert pos[..., 2].min() >= -1e-9  # nothing below the floor, ever
    swings = 0
    for k, site in enumerate(walk.FOOT_SITES):
        for start, stop in _runs(~schedule[site]):
            if start == 0 or stop == N:  # a swing cut by the clip's ends
                continue
            swings += 1
            assert np.all(pos[start:stop, k, 2] > 0), site
            # measured >= 5.3 cm (seeds 0-9; the toe at swing_height, the heel higher)
            assert pos[(start + stop) // 2, k, 2] >= 0.01, site
    assert swings >= 4 * 2  # heel and toe of >= 2 whole swings per foot


def test_swing_foot_slows_down_before_touchdown(motion, sites):
    pos, _ = sites
    schedule = walk.stance_schedule(motion)
    k = walk.FOOT_SITES.index("heel_l")
    speed = np.linalg.norm(np.diff(pos[:, k], axis=0), axis=1) * FPS  # m/s, frame to frame
    for start, stop in _runs(~schedule["heel_l"]):
        if start == 0 or stop == N:
            continue
        peak = speed[start - 1 : stop].max()
        # the last step into touchdown (stop - 1 -> stop) is slow: measured <= 0.05 of the
        # swing's peak speed (seeds 0-9)
        assert speed[stop - 1] <= 0.2 * peak
        assert peak >= 2.0  # metres per second: the foot really travels (measured 2.8-3.9)


def test_schedule_alternates_with_double_support(motion):
    schedule = walk.stance_schedule(motion)
    left, right = schedule["heel_l"], schedule["heel_r"]
    assert np.array_equal(left, schedule["toe_l"]) and np.array_equal(right, schedule["toe_r"])
    assert left[0] or right[0]  # frame 0 has a stance foot
    assert np.all(left | right)  # walking: never both feet in the air
    touchdowns = sorted(
        [(s, "l") for s, _ in _runs(left) if s > 0] + [(s, "r") for s, _ in _runs(right) if s > 0]
    )
    assert len(touchdowns) >= 4
    sides = [side for _, side in touchdowns]
    assert all(a != b for a, b in zip(sides, sides[1:]))  # alternating feet
    both = left & right
    for start, _ in touchdowns:  # every touchdown starts a double support of >= 2 frames
        assert both[start] and both[start + 1]
    # and single support in between
    assert (left & ~right).any() and (right & ~left).any()


def test_one_constraint_pair_per_stance(motion):
    by_site = {}
    for c in motion.constraints:
        by_site.setdefault(c.site, []).append(c.active)
    assert set(by_site) == set(walk.FOOT_SITES)
    for site, masks in by_site.items():
        total = np.sum(masks, axis=0)
        assert total.max() == 1, site  # disjoint schedules
        assert all(len(_runs(m)) == 1 for m in masks), site  # one stance each
    assert motion.prior[0].family == "contact" and motion.prior[0].direction == (0.0, 0.0, 1.0)
    assert set(motion.prior[0].sites) == set(walk.FOOT_SITES)
    model = mujoco.MjModel.from_xml_string(motion.body_xml)
    assert motion.tracked_joints == tuple(model.joint(j).name for j in range(model.njnt))


def test_joint_limits_and_smoothness(motion):
    model = mujoco.MjModel.from_xml_string(motion.body_xml)
    worst = 0.0
    for j in range(1, model.njnt):
        q = motion.qpos[:, model.jnt_qposadr[j]]
        lo, hi = model.jnt_range[j]
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9), model.joint(j).name
        worst = max(worst, np.abs(np.diff(q)).max())
    # largest joint step: the knee flexing at lift-off, measured 17.9 degrees/frame (seed 0;
    # seeds 0-9: <= 21.6)
    assert np.degrees(worst) <= 25.0
    pelvis_speed = np.linalg.norm(np.diff(motion.qpos[:, :2], axis=0), axis=1) * FPS
    # the pelvis walks at a steady pace: measured 0.61-0.87 m/s (seed 0; seeds 0-9: 0.52-0.97)
    assert pelvis_speed.min() > 0.4 and pelvis_speed.max() < 1.2


def test_no_interpenetration(motion):
    body_model = mujoco.MjModel.from_xml_string(motion.body_xml)
    from sim_scenes import body

    merged = body.to_string(body.merge(body.parse(motion.scene_xml), body.parse(motion.body_xml)))
    scene = mujoco.MjModel.from_xml_string(merged)
    joint_map = JointMap(scene, body_model)
    q_scene = scene.qpos0.copy()
    for t in range(0, N, 2):
        joint_map.apply(motion.qpos[t], q_scene)
        assert penetrations(scene, q_scene) == [], f"frame {t}"


def test_seeds_differ_and_shorter_clips_are_prefixes(motion):
    other = walk.build(n_frames=N, width=160, height=120, fps=FPS, seed=1)
    assert walk.params(0) != walk.params(1)
    assert not np.allclose(other.qpos, motion.qpos)
    a, b = walk.stance_schedule(motion), walk.stance_schedule(other)
    assert any(not np.array_equal(a[s], b[s]) for s in walk.FOOT_SITES)

    short = walk.build(n_frames=40, width=160, height=120, fps=FPS, seed=0)
    assert np.array_equal(short.qpos, motion.qpos[:40])
    assert all(c.active.shape == (40,) and c.active.any() for c in short.constraints)
    full = {(c.site, tuple(c.surface.point)): c.active for c in motion.constraints}
    for c in short.constraints:
        assert np.array_equal(c.active, full[(c.site, tuple(c.surface.point))][:40])
    schedule = walk.stance_schedule(short)
    for site in walk.FOOT_SITES:
        assert np.array_equal(schedule[site], walk.stance_schedule(motion)[site][:40])


def test_render_small_and_cache_keeps_the_schedule(scene_cache):
    seq = sim_scenes.render("walk", n_frames=6, width=160, height=120, seed=0)
    assert seq.frames.shape == (6, 120, 160, 3)
    model = mujoco.MjModel.from_xml_string(seq.body_xml)
    feet = {model.body(f"foot_{s}").id for s in ("l", "r")}
    assert feet <= set(np.unique(seq.segmentation[0]))  # both feet in view
    assert _cache.path_for(seq.config).is_file()
    again = sim_scenes.render("walk", n_frames=6, width=160, height=120, seed=0)  # cached
    assert len(again.constraints) == len(seq.constraints) > 0
    for c, d in zip(seq.constraints, again.constraints, strict=True):
        assert isinstance(d, SiteConstraint) and d.site == c.site
        assert d.active is not None and np.array_equal(d.active, c.active)
        assert np.array_equal(d.surface.point, c.surface.point)
    assert again.prior == seq.prior
    for s in walk.FOOT_SITES:
        assert np.array_equal(walk.stance_schedule(again)[s], walk.stance_schedule(seq)[s])


def test_bad_parameters_are_refused():
    with pytest.raises(GeoTrackError, match="at most 600 frames"):
        walk.build(n_frames=601, width=160, height=120, fps=FPS, seed=0)
    with pytest.raises(GeoTrackError, match=r"unknown walk parameters \['speed'\]"):
        walk.params(0, speed=1.0)
    with pytest.raises(GeoTrackError, match="swing_fraction must be in"):
        walk.params(0, swing_fraction=1.0)
