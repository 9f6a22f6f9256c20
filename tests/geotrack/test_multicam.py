"""Several cameras (issue 11, item 3): every view's pixel rows stacked in eq. (9).

The arm tests are cheap (160x120, a few frames); the ski test renders a short clip with two
cameras (sim_scenes, cached in $GEOTRACK_CACHE) and compares one camera with two.
"""

import dataclasses

import numpy as np
import pytest

import geotrack
from tests.geotrack.conftest import ARM_Q0, arm_motion, look_at, render_clip


@pytest.fixture(scope="module")
def side_camera():
    # the arm camera rotated 90 degrees about the vertical through its target
    return look_at([1.05, 0.0, 0.3], [0.3, 0.0, 0.0], 160, 120)


@pytest.fixture(scope="module")
def two_views(arm, arm_camera, side_camera):
    qpos = arm_motion(8)
    return [render_clip(arm, c, qpos) for c in (arm_camera, side_camera)], qpos


def test_one_camera_in_a_list_is_the_single_camera_tracker(arm, arm_camera, arm_clip):
    frames, _ = arm_clip
    a = geotrack.track(frames[:6], arm_camera, arm, ARM_Q0)
    b = geotrack.track([frames[:6]], [arm_camera], arm, ARM_Q0)
    assert np.array_equal(a.qpos, b.qpos)
    for da, db in zip(a.diagnostics, b.diagnostics, strict=True):  # NaN == NaN here
        np.testing.assert_equal(_evidence(da), _evidence(db))


def _evidence(diagnostics) -> dict:
    d = dataclasses.asdict(diagnostics)
    del d["seconds"]
    return d


def test_two_cameras_track_the_arm(arm, arm_camera, side_camera, two_views):
    views, qpos = two_views
    res = geotrack.track(views, [arm_camera, side_camera], arm, ARM_Q0)
    one = geotrack.track(views[0], arm_camera, arm, ARM_Q0)
    err2 = np.abs(res.qpos - qpos).max()
    err1 = np.abs(one.qpos - qpos).max()
    # measured (this computation): max joint error over 8 frames 0.0121 rad with both
    # cameras, 0.0318 with the first alone (0.0443 with the second alone); bound: 1.5x the
    # measured, and better than one camera
    assert err2 < 1.5 * 0.0121
    assert err2 < err1
    d = res.diagnostics[-1]
    assert d.n_points > 1.5 * one.diagnostics[-1].n_points  # both views' points are used
    assert 0.8 < d.visible_fraction <= 1.0  # measured 0.915


def test_streaming_step_takes_one_frame_per_camera(arm, arm_camera, side_camera, two_views):
    views, _ = two_views
    batch = geotrack.track(views, [arm_camera, side_camera], arm, ARM_Q0)
    with geotrack.Tracker([arm_camera, side_camera], arm, ARM_Q0) as tracker:
        qs = [tracker.step((a, b)).qpos for a, b in zip(*views, strict=True)]
    assert np.array_equal(np.stack(qs), batch.qpos)


def test_mismatched_views_are_one_line_errors(arm, arm_camera, side_camera, two_views):
    views, _ = two_views
    cams = [arm_camera, side_camera]
    with pytest.raises(geotrack.GeoTrackError, match="list of 2 clips, one per camera"):
        geotrack.track(views[0], cams, arm, ARM_Q0)
    with pytest.raises(geotrack.GeoTrackError, match="list of 2 clips.*got 3 clips"):
        geotrack.track([*views, views[0]], cams, arm, ARM_Q0)
    with pytest.raises(geotrack.GeoTrackError, match=r"different numbers of frames \(8, 7\)"):
        geotrack.track([views[0], views[1][:7]], cams, arm, ARM_Q0)
    with pytest.raises(geotrack.GeoTrackError, match="different numbers of frames"):
        geotrack.track([iter(views[0]), iter(views[1][:7])], cams, arm, ARM_Q0)
    small = views[1][:, ::2, ::2]
    with pytest.raises(geotrack.GeoTrackError, match="^camera 1 of 2: frames are 80x60"):
        geotrack.track([views[0], small], cams, arm, ARM_Q0)
    with pytest.raises(geotrack.GeoTrackError, match="non-empty list"):
        geotrack.Tracker([], arm, ARM_Q0)
    with pytest.raises(geotrack.GeoTrackError, match="^camera 1 of 2: camera must be a geot"):
        geotrack.Tracker([arm_camera, "side"], arm, ARM_Q0)
    with geotrack.Tracker(cams, arm, ARM_Q0) as tracker:
        with pytest.raises(geotrack.GeoTrackError, match="tuple of 2 frames, one per camera"):
            tracker.step(views[0][0])
        with pytest.raises(geotrack.GeoTrackError, match="got 1 frames"):
            tracker.step((views[0][0],))


def test_a_camera_that_does_not_see_the_body_is_named(arm, arm_camera, two_views):
    views, _ = two_views
    away = look_at([0.3, -0.75, 0.3], [0.3, -2.0, 0.3], 160, 120)  # looks away from the arm
    with pytest.raises(geotrack.GeoTrackError, match="covers no pixels of camera 1 of 2"):
        geotrack.track(views, [arm_camera, away], arm, ARM_Q0)


@pytest.mark.slow
def test_two_cameras_beat_one_on_the_ski():
    sim_scenes = pytest.importorskip("sim_scenes")
    mpjpe, site = {1: [], 2: []}, {1: [], 2: []}
    for seed in (0, 1):
        seq = sim_scenes.render("ski", n_frames=40, width=320, height=240, seed=seed, n_cameras=2)
        body = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
        moving = np.flatnonzero(body.moving_bodies[1:])
        sites = [c.site for c in seq.constraints]
        for n in (1, 2):
            res = geotrack.track(
                list(seq.views[:n]),
                list(seq.cameras[:n]),
                body,
                seq.qpos[0],
                constraints=seq.constraints,
            )
            pairs = list(zip(res.qpos, seq.qpos, strict=True))
            err = [
                np.linalg.norm(
                    body.body_positions(a)[moving] - body.body_positions(b)[moving], axis=1
                )
                for a, b in pairs
            ]
            mpjpe[n].append(1e3 * float(np.mean(err)))
            err = [
                np.linalg.norm(
                    body.site_positions(a, sites) - body.site_positions(b, sites), axis=1
                )
                for a, b in pairs
            ]
            site[n].append(1e3 * float(np.mean(err)))
    mpjpe = {n: float(np.mean(v)) for n, v in mpjpe.items()}
    site = {n: float(np.mean(v)) for n, v in site.items()}
    # Measured (this computation, constraints.txt, 2026-12-20), seeds 0 and 1: the skis'
    # sites 36.0 and 61.4 mm with the first camera, 35.3 and 32.6 mm with two; MPJPE 16.4
    # and 35.0 mm with one, 8.8 and 34.4 mm with two. The second view removes drift along
    # the slope, which the plane cannot. One seed alone is not evidence here: seed 0 alone
    # gave sites 40.0 vs 33.7 mm and MPJPE 16.5 vs 17.2 mm on an earlier machine with the
    # same versions (seed 1 was bit-identical there). Seed 2 is left out: with one camera it
    # is lost (MPJPE 97 mm; two cameras 9.7 mm). Bounds on the two-seed means: 1.25x the
    # measured two-camera values (site 33.9, MPJPE 21.6 mm), and two cameras at least 10 %
    # better on the sites (measured 30 %: 33.9 against 48.7 mm).
    assert mpjpe[2] < 1.25 * 21.6
    assert site[2] < 1.25 * 33.9
    assert site[2] < 0.9 * site[1]
