"""The default tracker on the project's scenes (sim_scenes): constraints beat gradient-only.

Each test renders (or reads from $GEOTRACK_CACHE) a clip, tracks it with and without the
scene's constraints, and compares with the ground truth the *test* holds; the tracker gets
only frames, camera, body model, first pose and the constraint description. Bounds are the
values measured on 2026-12-12 (commands in the comments) with the stated margin.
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
    # measured (default options, 2026-12-12): grip error mean 42.95 mm without
    # constraints, 1.48 mm with (max 6.8 mm); RMSE over the tracked joints 1.10° (wrist
    # deviation 3.0°, the rest ≤ 1.1°); site ≤ 0.03 mm from the arc. Bounds: the
    # project's targets (3 mm, 1.5°, ×2 better) and 1 mm from the arc.
    assert e_held.mean() < 3.0
    assert rmse < 1.5
    assert e_held.mean() < 0.5 * e_free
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
    # measured (these computations on this clip, 2026-12-12): contact sites ≤ 0.19 mm from
    # the slope; MPJPE 21.1 mm gradient-only vs 14.3 mm constrained (ratio 0.68).
    # Bounds: 2 mm (the project's target) and ratio 0.85.
    assert dist.max() < 2e-3
    assert mp_held < 0.85 * mp_free
    assert (
        _site_error_mm(body, held.qpos, ski.qpos, sites).mean()
        < _site_error_mm(body, free.qpos, ski.qpos, sites).mean()
    )
