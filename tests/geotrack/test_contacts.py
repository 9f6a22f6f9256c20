"""Automatic contacts (geotrack.contacts): the per-site rule, on synthetic tracks."""

import numpy as np
import pytest

import geotrack
from geotrack.contacts import ContactDetector

FPS = 30.0
GROUND = geotrack.Plane((0.0, 0.0, 1.0), 0.0)


def _heights():
    """A heel: on the ground (frames 0-9), lifted to 8 cm and back (10-19), down again."""
    z = np.zeros(30)
    z[10:20] = 0.08 * np.sin(np.linspace(0, np.pi, 12)[1:-1])
    return z


def _run(detector, z, x=None):
    """Feed positions frame by frame (the frame solved without a held site puts it where
    it truly is); the sites in contact per frame."""
    x = np.zeros_like(z) if x is None else x
    out = []
    for t in range(len(z)):
        p = np.array([[x[t], 0.0, z[t]]])
        if t:
            detector.lifted(t, {"heel": p[0]})
        detector.update(t, p)
        out.append("heel" in detector.in_contact)
    return np.array(out)


def test_touch_down_lift_off_and_touch_down_again():
    z = _heights()
    x = np.where(np.arange(30) >= 10, 0.3, 0.0)  # the foot lands 30 cm further on
    x[10:20] = np.linspace(0.0, 0.3, 10)
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND))
    on = _run(d, z, x)
    # lifted off at frame 10 (22 mm up: above off_height_m); back on the ground at frame
    # 20, still moving (0.7 m/s from frame 19), and planted at 21
    assert on[:10].all() and not on[10:21].any()
    assert on[21:].all()
    np.testing.assert_allclose(d.points["heel"], [0.3, 0.0, 0.0], atol=1e-12)


def test_contact_is_fixed_on_the_ground_where_it_began():
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND))
    d.update(0, np.array([[0.1, 0.2, 0.015]]))  # 15 mm high: within on_height_m
    np.testing.assert_allclose(d.points["heel"], [0.1, 0.2, 0.0])
    (c,) = d.constraints()
    assert c.site == "heel" and isinstance(c.surface, geotrack.FixedPoint)


def test_a_site_just_released_is_not_planted_again_until_it_has_left():
    opt = geotrack.ContactOptions(("heel",), FPS, GROUND)
    d = ContactDetector(opt)
    d.update(0, np.zeros((1, 3)))
    assert d.lifted(1, {"heel": np.array([0.0, 0.0, 2 * opt.off_height_m])}) == ("heel",)
    d.update(1, np.array([[0.0, 0.0, 0.005]]))  # low and slow again: stays free
    assert d.in_contact == ()
    d.update(2, np.array([[0.0, 0.0, 0.05]]))  # seen away: armed again
    d.update(3, np.array([[0.0, 0.0, 0.0501]]))  # high: not down
    assert d.in_contact == ()
    d.update(4, np.array([[0.0, 0.0, 0.01]]))  # 40 mm in a frame: too fast
    assert d.in_contact == ()
    d.update(5, np.array([[0.0, 0.0, 0.009]]))
    assert d.in_contact == ("heel",)


def test_a_planted_point_moves_to_the_mean_of_the_free_solutions():
    # touch-down 30 mm short of where the image then puts the heel, every frame
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND))
    d.update(0, np.array([[0.0, 0.0, 0.0]]))
    for t in range(1, 4):  # each free solve 30 mm on and 5 mm up (below off_height_m)
        assert d.lifted(t, {"heel": np.array([0.03, 0.0, 0.005])}) == ()
    # the mean of the touch-down and three free positions, dropped onto the ground
    np.testing.assert_allclose(d.points["heel"], [0.0225, 0.0, 0.0], atol=1e-12)
    # lifted off and planted again: a new contact starts from its own touch-down
    d.lifted(4, {"heel": np.array([0.03, 0.0, 0.05])})
    d.update(4, np.array([[0.03, 0.0, 0.05]]))  # away: armed again
    d.update(5, np.array([[0.2, 0.0, 0.0]]))
    d.update(6, np.array([[0.2, 0.0, 0.0]]))
    np.testing.assert_allclose(d.points["heel"], [0.2, 0.0, 0.0], atol=1e-12)
    d.lifted(7, {"heel": np.array([0.21, 0.0, 0.0])})
    np.testing.assert_allclose(d.points["heel"], [0.205, 0.0, 0.0], atol=1e-12)
    # refine_points=False: it stays where the contact began
    fixed = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND, refine_points=False))
    fixed.update(0, np.zeros((1, 3)))
    fixed.lifted(1, {"heel": np.array([0.03, 0.0, 0.005])})
    np.testing.assert_allclose(fixed.points["heel"], [0.0, 0.0, 0.0])
    with pytest.raises(geotrack.GeoTrackError, match="refine_points must be a bool"):
        geotrack.ContactOptions(("heel",), FPS, refine_points=1)


def test_without_ground_contact_needs_a_speed_and_not_the_first_frame():
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS))
    d.update(0, np.array([[0.0, 0.0, 1.0]]))
    assert d.in_contact == ()  # no speed yet, no ground to say it rests
    d.update(1, np.array([[0.001, 0.0, 1.0]]))  # 3 cm/s
    assert d.in_contact == ("heel",)


def test_a_site_the_free_solve_keeps_low_stays_held():
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND, off_height_m=0.01))
    assert _run(d, np.full(10, 0.009)).all()
    # without a ground: the distance from the fixed point
    d = ContactDetector(geotrack.ContactOptions(("heel",), FPS, off_height_m=0.01))
    d.update(0, np.zeros((1, 3)))
    d.update(1, np.array([[0.001, 0.0, 0.0]]))
    assert d.in_contact == ("heel",)
    assert d.lifted(2, {"heel": np.array([0.001, 0.0, 0.009])}) == ()
    assert d.lifted(3, {"heel": np.array([0.001, 0.0, 0.012])}) == ("heel",)


def test_a_slow_site_a_little_high_is_left_to_the_image_test():
    opt = geotrack.ContactOptions(("heel",), FPS, GROUND, test_speed_m_s=0.3)  # gate: 4 cm
    d = ContactDetector(opt)
    d.update(0, np.array([[0.1, 0.2, 0.03]]))  # 30 mm: above on_height_m, within the gate
    assert d.in_contact == ()
    np.testing.assert_allclose(d.candidates["heel"], [0.1, 0.2, 0.0])  # below it
    d.update(1, np.array([[0.1, 0.2, 0.05]]))  # 50 mm: out of the gate
    assert d.candidates == {}
    d.update(2, np.array([[0.1, 0.2, 0.035]]))  # 15 mm in a frame: 0.45 m/s, too fast
    assert d.candidates == {}
    d.update(3, np.array([[0.1, 0.2, 0.034]]))
    assert set(d.candidates) == {"heel"} and d.in_contact == ()
    off = ContactDetector(geotrack.ContactOptions(("heel",), FPS, GROUND, test_speed_m_s=None))
    off.update(0, np.array([[0.1, 0.2, 0.03]]))
    assert off.candidates == {} and off.in_contact == ()


def test_a_released_site_that_stays_low_is_left_to_the_image_test():
    opt = geotrack.ContactOptions(("heel",), FPS, GROUND, test_speed_m_s=0.3)
    d = ContactDetector(opt)
    d.update(0, np.zeros((1, 3)))
    d.lifted(1, {"heel": np.array([0.0, 0.0, 0.012])})  # released
    d.update(1, np.array([[0.0, 0.0, 0.004]]))  # low and slow (0.12 m/s): not re-armed
    assert d.in_contact == () and not d.armed["heel"] and set(d.candidates) == {"heel"}
    d.update(2, np.array([[0.0, 0.0, 0.0045]]))
    assert set(d.candidates) == {"heel"}
    d.update(3, np.array([[0.0, 0.0, 0.009]]))  # 0.135 m/s, 9 mm: still tried
    assert set(d.candidates) == {"heel"}
    d.update(4, np.array([[0.0, 0.0, 0.0155]]))  # 0.195 m/s: too fast to be tried
    assert d.candidates == {} and not d.armed["heel"]


@pytest.mark.parametrize("ratio, held", [(1.03, False), (1e9, True)])
def test_the_image_test_refuses_a_contact_the_image_contradicts(
    ratio, held, arm, arm_camera, arm_clip
):
    """A "ground" 3 cm below the palm at the first pose: every frame the palm is tried
    (a gate wide open), fixed on that ground. Pulled 3 cm from where the image shows it,
    the arm's residual grows (measured: 1.4-16 times): refused at the default ratio,
    kept when any ratio is accepted."""
    frames, qpos = arm_clip
    z0 = arm.site_positions(qpos[0], ["palm"])[0][2]
    opt = geotrack.ContactOptions(
        ("palm",),
        30.0,
        geotrack.Plane([0.0, 0.0, 1.0], z0 - 0.03),
        test_speed_m_s=100.0,
        test_height_m=10.0,
        on_residual_ratio=ratio,
    )
    res = geotrack.track(frames, arm_camera, arm, qpos[0], contacts=opt)
    on = np.array([d.contacts == ("palm",) for d in res.diagnostics])
    assert not on[0]  # 3 cm high at the first pose: no contact by the thresholds
    assert on[1:].any() == held


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(sites=()), "non-empty"),
        (dict(sites=("a", "a")), "distinct"),
        (dict(fps=0.0), "fps must be a number > 0"),
        (dict(ground="floor"), "Plane or None"),
        (dict(on_height_m=0.05), "arm_height_m must be a number >= the touch-down"),
        (dict(weight=0.0), "weight"),
        (dict(test_speed_m_s=0.3, test_height_m=0.01), "test_height_m must be a number >= the"),
        (dict(test_speed_m_s=0.1), "test_speed_m_s must be a number >= the touch-down"),
        (dict(test_speed_m_s=0.3, on_residual_ratio=0.0), "on_residual_ratio must be > 0"),
    ],
)
def test_bad_options_say_what_is_wrong(kwargs, match):
    base = dict(sites=("heel",), fps=FPS, ground=GROUND)
    with pytest.raises(geotrack.GeoTrackError, match=match):
        geotrack.ContactOptions(**{**base, **kwargs})


def test_intermittent_constraint_schedule_is_checked_and_kept():
    c = geotrack.SiteConstraint("heel", geotrack.FixedPoint((0, 0, 0)), active=[1, 0, 1])
    assert c.active.dtype == bool and not c.active.flags.writeable
    assert [c.is_active(t) for t in range(3)] == [True, False, True]
    with pytest.raises(geotrack.GeoTrackError, match="covers 3 frames"):
        c.is_active(3)
    frames = c.active_frames(2)
    np.testing.assert_array_equal(frames, [True, False])
    frames[:] = True  # a copy: the schedule stays as given
    np.testing.assert_array_equal(c.active, [True, False, True])
    always = geotrack.SiteConstraint("heel", geotrack.FixedPoint((0, 0, 0)))
    np.testing.assert_array_equal(always.active_frames(3), [True, True, True])
    back = geotrack.SiteConstraint.from_dict(c.to_dict())
    np.testing.assert_array_equal(back.active, c.active)
    with pytest.raises(geotrack.GeoTrackError, match="1-D array of bools"):
        geotrack.SiteConstraint("heel", geotrack.FixedPoint((0, 0, 0)), active=[[True]])


@pytest.mark.parametrize("which", ["tracker", "flow"])
def test_trackers_apply_a_constraint_only_in_its_active_frames(which, arm, arm_camera, arm_clip):
    """The arm's palm leaves a horizontal plane by up to ~0.2 m: held to it in the frames
    of its schedule (the first half), free (the image's) after."""
    from geotrack.baselines import track_flow

    frames, qpos = arm_clip
    t = len(frames)
    plane = geotrack.Plane([0.0, 0.0, 1.0], arm.site_positions(qpos[0], ["palm"])[0][2])
    active = np.arange(t) < t // 2
    track = geotrack.track if which == "tracker" else track_flow
    free = track(frames, arm_camera, arm, qpos[0])
    cons = (geotrack.SiteConstraint("palm", plane, 1.0, active=active),)
    held = track(frames, arm_camera, arm, qpos[0], constraints=cons)
    dist = np.array([d.constraint_distance_m for d in held.diagnostics])
    assert np.isnan(dist[~active]).all()  # no constraint in those frames
    free_dist = np.array([plane.distance(arm.site_positions(q, ["palm"]))[0] for q in free.qpos])
    assert free_dist[active].max() > 0.05  # the image alone leaves the plane
    assert dist[active].max() < 0.1 * free_dist[active].max()
    # released, the palm leaves the plane with the image: the tracker back to where the
    # image puts it (its reference), the flow by the image motion from where it was held
    # (measured: 0.17 m and 0.037 m, the free tracks 0.18 m)
    held_dist = np.array([plane.distance(arm.site_positions(q, ["palm"]))[0] for q in held.qpos])
    assert held_dist[-1] > (0.5 * free_dist[-1] if which == "tracker" else 0.02)


def test_a_constraint_switching_on_far_from_its_site_is_reported(arm, arm_camera, arm_clip):
    frames, qpos = arm_clip
    t = len(frames)
    on = np.arange(t) >= t // 2
    palm = arm.site_positions(qpos[t // 2], ["palm"])[0]
    near = geotrack.Plane([0.0, 0.0, 1.0], palm[2])
    far = geotrack.Plane([0.0, 0.0, 1.0], palm[2] + 0.1)  # 10 cm above the palm
    for plane, expect in ((near, False), (far, True)):
        cons = (geotrack.SiteConstraint("palm", plane, 1.0, active=on),)
        res = geotrack.track(frames, arm_camera, arm, qpos[0], constraints=cons)
        flagged = ["constraint_far_at_start" in d.issues for d in res.diagnostics]
        assert flagged == [expect and k == t // 2 for k in range(t)]
        if expect:
            assert res.diagnostics[t // 2].status is not geotrack.FrameStatus.OK


def test_the_chain_a_far_switch_on_pulls_is_re_keyed(arm, arm_camera, arm_clip):
    # A plane 6 cm above the palm at a weight low enough for the solve to hold: the palm's
    # chain below the root body (hand, lower arm) was keyed where the palm now is not, and
    # is re-keyed after the frame; without the constraint it is not re-keyed there.
    frames, qpos = arm_clip
    t = len(frames)
    on = np.arange(t) >= t // 2
    palm = arm.site_positions(qpos[t // 2], ["palm"])[0]
    plane = geotrack.Plane([0.0, 0.0, 1.0], palm[2] + 0.06)
    cons = (geotrack.SiteConstraint("palm", plane, 0.3, active=on),)
    res = geotrack.track(frames, arm_camera, arm, qpos[0], constraints=cons)
    d = res.diagnostics[t // 2]
    assert "constraint_far_at_start" in d.issues and "constraint_suspended" not in d.issues
    assert {"hand", "lower"} <= set(d.rekeyed)
    free = geotrack.track(frames, arm_camera, arm, qpos[0])
    assert not {"hand", "lower"} <= set(free.diagnostics[t // 2].rekeyed)


def test_a_constraint_whose_switching_on_fails_is_held_back_until_its_site_comes_near(
    arm, arm_camera, arm_clip
):
    # The palm falls 20 cm over the clip. A plane 10 cm below it switches on in frame 4:
    # with at most 0.3 rad of motion per frame the solve cannot get there and fails. The
    # constraint is then held back (the frame solved without it) until the tracked palm
    # is within 5 cm of the plane, and then holds it there.
    frames, qpos = arm_clip
    t = len(frames)
    on = np.arange(t) >= 4
    plane = geotrack.Plane([0.0, 0.0, 1.0], -0.28)
    cons = (geotrack.SiteConstraint("palm", plane, 1.0, active=on),)
    opt = geotrack.TrackerOptions(max_frame_motion=0.3)
    res = geotrack.track(frames, arm_camera, arm, qpos[0], constraints=cons, options=opt)
    issues = [d.issues for d in res.diagnostics]
    assert "constraint_far_at_start" in issues[4] and "constraint_suspended" in issues[4]
    assert not any(i in issues[4] for i in ("diverged", "non_finite"))
    held = [k for k in range(t) if "constraint_suspended" in issues[k]]
    assert held == list(range(4, held[-1] + 1)) and len(held) < t - 4  # it rejoins
    assert not any("diverged" in i for i in issues)
    free = geotrack.track(frames, arm_camera, arm, qpos[0], options=opt)
    palm = np.array([arm.site_positions(q, ["palm"])[0] for q in res.qpos])
    palm_free = np.array([arm.site_positions(q, ["palm"])[0] for q in free.qpos])
    # held back: the image's palm (as the free track); rejoined: on the plane (measured
    # 2026-12-15: held back in frames 4-11, failed retries at 47-16 mm from the plane, then
    # within 2.03 mm of it, where the true palm dips 3 mm below it; bound 3 mm)
    np.testing.assert_allclose(palm[held], palm_free[held], atol=1e-3)
    assert np.abs(palm[held[-1] + 1 :, 2] - plane.offset).max() < 3e-3
