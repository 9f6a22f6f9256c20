"""The default tracker on the project's scenes (sim_scenes): constraints beat gradient-only.

Each test renders (or reads from $GEOTRACK_CACHE) a clip, tracks it with and without the
scene's constraints, and compares with the ground truth the *test* holds; the tracker gets
only frames, camera, body model, first pose and the constraint description. Bounds are the
values measured on 2026-12-15 with the per-body key-frame tracker (commands in the
comments) with the stated margin.
"""

import numpy as np
import pytest

import geotrack

sim_scenes = pytest.importorskip("sim_scenes")

pytestmark = pytest.mark.slow


def _track(seq, constraints):
    body = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    res = geotrack.track(seq.frames, seq.camera, body, seq.qpos[0], constraints=constraints)
    return body, res


def _site_error_mm(body, qpos, truth, sites):
    return (
        np.array(
            [
                np.linalg.norm(
                    body.site_positions(a, sites) - body.site_positions(b, sites), axis=1
                )
                for a, b in zip(qpos, truth, strict=True)
            ]
        )
        * 1e3
    )


def _mpjpe_mm(body, qpos, truth):
    return 1e3 * np.mean(
        [
            np.linalg.norm(body.body_positions(a) - body.body_positions(b), axis=1)
            for a, b in zip(qpos, truth, strict=True)
        ]
    )


@pytest.fixture(scope="module")
def door():
    # 100 frames at 640x480: the whole opening (the first 30 frames barely move the hand,
    # and at 320x240 the hand is ~6 px wide)
    return sim_scenes.render("door", n_frames=100, width=640, height=480)


@pytest.fixture(scope="module")
def ski():
    return sim_scenes.render("ski", n_frames=30, width=640, height=480)


def test_door_constraints_hold_the_hand(door):
    body, free = _track(door, ())
    _, held = _track(door, door.constraints)
    assert held.status is geotrack.TrackStatus.OK
    e_free = _site_error_mm(body, free.qpos, door.qpos, ["grip_r"]).mean()
    e_held = _site_error_mm(body, held.qpos, door.qpos, ["grip_r"])
    arm = [j for j in door.tracked_joints if j != "root"]
    adr = [body.model.joint(j).qposadr[0] for j in arm]
    rmse = np.degrees(np.sqrt(np.mean((held.qpos[:, adr] - door.qpos[:, adr]) ** 2)))
    # measured (default options, 2026-12-15): grip error mean 1.69 mm without
    # constraints, 0.125 mm with (max 0.51 mm); RMSE over the tracked joints 0.171°; site
    # ≤ 0.06 mm from the arc. Bounds: 1.5x the measured values, constraints at least 5x
    # better (measured 13.5x), 1 mm from the arc. (The first landing measured 42.95 /
    # 1.48 mm and 1.10° here.)
    assert e_held.mean() < 0.19
    assert rmse < 0.26
    assert e_held.mean() < 0.2 * e_free
    dist = np.array([d.constraint_distance_m for d in held.diagnostics])
    assert dist.max() < 1e-3


def test_ski_contacts_stay_on_the_slope(ski):
    sites = [c.site for c in ski.constraints]
    body, free = _track(ski, ())
    _, held = _track(ski, ski.constraints)
    slope = ski.constraints[0].surface
    dist = slope.distance(np.concatenate([body.site_positions(q, sites) for q in held.qpos]))
    mp_free = _mpjpe_mm(body, free.qpos, ski.qpos)
    mp_held = _mpjpe_mm(body, held.qpos, ski.qpos)
    # measured (these computations on this clip, 2026-12-15): contact sites ≤ 0.0068 mm
    # from the slope (8.3 mm gradient-only); MPJPE 6.52 mm gradient-only vs 5.95 mm
    # constrained; contact-site error 12.6 vs 10.5 mm. In 30 frames gradient-only has not
    # drifted yet (the first landing measured 21.1 vs 14.3 mm MPJPE here), so the bounds
    # are: 2 mm from the slope (the project's target), MPJPE 1.5x the measured, and the
    # constraints must not make either error clearly worse (20 % margin on MPJPE: rounding
    # differences move single ski runs by ~10 %).
    assert dist.max() < 2e-3
    assert mp_held < 1.5 * 5.95
    assert mp_held < 1.2 * mp_free
    assert (
        _site_error_mm(body, held.qpos, ski.qpos, sites).mean()
        < _site_error_mm(body, free.qpos, ski.qpos, sites).mean()
    )


@pytest.fixture(scope="module")
def lift():
    return sim_scenes.render("lift", n_frames=30, width=640, height=480)


def test_lift_feet_stay_on_their_points_and_hands_on_the_handles(lift):
    """Both feet planted (heel and toe fixed points) and both grips on vertical lines, the
    whole body tracked (free root + every hinge)."""
    body, held = _track(lift, lift.constraints)
    _, free = _track(lift, ())
    feet = [c for c in lift.constraints if isinstance(c.surface, geotrack.FixedPoint)]
    assert len(feet) == 4
    dist = np.array(
        [
            [c.surface.distance(body.site_positions(q, [c.site]))[0] for c in lift.constraints]
            for q in held.qpos
        ]
    )
    # measured 0.019 mm at most (seed 0, 30 frames); the bar is 1 mm
    assert dist.max() * 1e3 < 1.0
    # measured MPJPE 1.49 mm constrained against 7.6 mm gradient-only (seed 0, 30 frames:
    # 0.20x; the bar is 0.5x)
    assert _mpjpe_mm(body, held.qpos, lift.qpos) < 0.5 * _mpjpe_mm(body, free.qpos, lift.qpos)


def test_walk_contacts_touch_down_when_the_foot_lands():
    """Automatic contacts on the walk (first 40 frames, seed 0): the left foot, on the floor
    in the given first pose, is held from frame 0; the right foot lands at frame 20 and is
    held from then (the lift-off is the weak part, see docs/tracker.md)."""
    from experiments import contacts as C
    from experiments.methods import contact_options

    seq = sim_scenes.render("walk", n_frames=40)
    body = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    opt = contact_options(C.user_context(seq, body))
    res = geotrack.track(seq.frames, seq.camera, body, seq.qpos[0], contacts=opt)
    true = C.true_contacts(seq, opt.sites)
    found = C.detected_contacts({"contacts": [d.contacts for d in res.diagnostics]}, opt.sites)
    assert found["heel_l"][0] and found["toe_l"][0]
    onset = int(np.argmax(true["heel_r"]))
    assert onset == 20
    # measured: detected at frame 20 for heel and toe (latency 0); bar 2 frames
    for s in ("heel_r", "toe_r"):
        assert found[s][onset + 2 :].all() and not found[s][: onset - 2].any(), s
