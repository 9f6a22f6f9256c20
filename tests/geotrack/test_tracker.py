"""The tracking engine on the small textured arm (tests/geotrack/conftest.py)."""

import dataclasses
import inspect
import logging
import math

import cv2
import numpy as np
import pytest

import geotrack
from geotrack.tracker import frame_issues
from tests.geotrack.conftest import ARM_Q0, ARM_XML, FREE_XML, arm_motion, look_at, render_clip

O = geotrack.TrackerOptions


def _palm_error_mm(arm, qpos, truth):
    est = np.array([arm.site_positions(q, ["palm"])[0] for q in qpos])
    ref = np.array([arm.site_positions(q, ["palm"])[0] for q in truth])
    return np.linalg.norm(est - ref, axis=1) * 1e3


def test_track_sees_no_ground_truth():
    params = list(inspect.signature(geotrack.track).parameters)
    assert params == [
        "frames",
        "camera",
        "model",
        "q0",
        "constraints",
        "options",
        "callback",
        "contacts",  # which sites may touch the ground, and the rule: no ground truth
        "checks",  # known loci, as the constraints: reported, not enforced
    ]


@pytest.mark.parametrize("options", [O.paper(), O()], ids=["paper", "default"])
def test_zero_motion_gives_exactly_zero_update(arm, arm_camera, options):
    frame = render_clip(arm, arm_camera, [ARM_Q0])[0]
    res = geotrack.track(np.stack([frame, frame]), arm_camera, arm, ARM_Q0, options=options)
    assert np.array_equal(res.qpos[1], ARM_Q0)
    assert res.status is geotrack.TrackStatus.OK


@pytest.mark.parametrize(
    "dq",
    [[0.01, 0, 0, 0, 0], [0, -0.01, 0, 0, 0], [0, 0, 0.012, 0, 0], [0.006, 0.006, -0.006, 0, 0]],
    ids=["yaw", "pitch", "elbow", "mixed"],
)
def test_one_literal_step_recovers_small_motion(arm, arm_camera, dq):
    q1 = arm.integrate(ARM_Q0, dq)
    frames = render_clip(arm, arm_camera, [ARM_Q0, q1])
    res = geotrack.track(frames, arm_camera, arm, ARM_Q0, options=O.paper())
    got = arm.difference(res.qpos[1], ARM_Q0)[:3]
    # ~0.5 px image motion. Worst dof error relative to the motion, measured: one literal
    # step 2.4–5.7 %, Gauss–Newton + pyramid 1.0–6.6 % (what remains is the renderer's
    # texture resampling, not linearisation). Bounds: 12 % (×2 margin).
    np.testing.assert_allclose(got, np.asarray(dq)[:3], atol=0.12 * np.abs(dq).max())
    res = geotrack.track(frames, arm_camera, arm, ARM_Q0)
    got = arm.difference(res.qpos[1], ARM_Q0)[:3]
    np.testing.assert_allclose(got, np.asarray(dq)[:3], atol=0.12 * np.abs(dq).max())


@pytest.fixture(scope="module")
def circle_clip(arm, arm_camera):
    """The palm on a circle (shoulder yaw only moves): it stays on the cylinder about the
    yaw axis through the shoulder and on the horizontal plane at its height (door-like)."""
    q = np.tile(ARM_Q0, (24, 1))
    q[:, 0] += 0.35 * np.sin(np.linspace(0, np.pi, 24))
    palm = arm.site_positions(q[0], ["palm"])[0]
    cons = (
        geotrack.SiteConstraint(
            "palm", geotrack.Cylinder([0, 0, 0], [0, 0, 1], np.hypot(*palm[:2]))
        ),
        geotrack.SiteConstraint("palm", geotrack.Plane([0, 0, 1], palm[2])),
    )
    return render_clip(arm, arm_camera, q), q, cons


def test_paper_mode_keeps_constrained_site_within_1mm(arm, arm_camera, circle_clip):
    frames, truth, cons = circle_clip
    # One solve per frame leaves the conflict between under-shooting pixel rows and the
    # constraint rows in the pose; measured max distance: 2.6 mm at w = 1, 0.44 mm at
    # w = 3, 0.03 mm at w = 10 (the default Gauss–Newton tracker: 0.22 mm at w = 1).
    cons = tuple(geotrack.SiteConstraint(c.site, c.surface, 3.0) for c in cons)
    res = geotrack.track(frames, arm_camera, arm, truth[0], constraints=cons, options=O.paper())
    dist = np.array([d.constraint_distance_m for d in res.diagnostics])
    assert dist.max() < 1e-3
    palm = np.array([arm.site_positions(q, ["palm"])[0] for q in res.qpos])
    for c in cons:
        assert c.surface.distance(palm).max() < 1e-3


def test_default_tracker_follows_the_arm(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    res = geotrack.track(frames, arm_camera, arm, truth[0])
    assert res.status is geotrack.TrackStatus.OK
    err = _palm_error_mm(arm, res.qpos, truth)
    rmse = np.degrees(np.sqrt(np.mean((res.qpos - truth) ** 2, axis=0)))
    # measured on this clip (20 frames, 160x120, ≤ 3.1°/frame, 2026-12-12): palm mean
    # 1.91 mm, max 2.56 mm; RMSE shoulder/elbow ≤ 0.18°, wrist 0.91° / 1.18° (the hand is
    # ~12 px wide). Bounds: about ×2.
    assert err.mean() < 4.0 and err.max() < 5.5
    assert rmse[:3].max() < 0.5 and rmse.max() < 2.5
    d = res.diagnostics
    assert len(d) == len(frames) and all(x.n_points > 500 for x in d)
    assert all(x.iterations >= 3 for x in d[1:]) and np.isnan(d[1].constraint_distance_m)


@pytest.mark.parametrize("options", [O.paper(), O()], ids=["paper", "default"])
def test_constraints_help_gradient_only(arm, arm_camera, circle_clip, options):
    frames, truth, cons = circle_clip
    free = geotrack.track(frames, arm_camera, arm, truth[0], options=options)
    held = geotrack.track(frames, arm_camera, arm, truth[0], constraints=cons, options=options)
    e_free = _palm_error_mm(arm, free.qpos, truth).mean()
    e_held = _palm_error_mm(arm, held.qpos, truth).mean()
    # measured palm error mean without / with the cylinder + plane (w = 1): paper
    # 8.26 / 4.07 mm (ratio 0.49), default 1.58 / 0.91 mm (ratio 0.58). Bound: ratio 0.75.
    assert e_held < 0.75 * e_free


def test_callback_and_diagnostics(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    seen = []
    res = geotrack.track(
        frames[:4], arm_camera, arm, truth[0], options=O.paper(), callback=seen.append
    )
    assert seen == [0, 1, 2, 3]
    assert res.qpos.shape == (4, 5)
    assert all(isinstance(d, geotrack.FrameDiagnostics) for d in res.diagnostics)
    with pytest.raises(AttributeError):
        res.diagnostics[0].status = None  # frozen


def test_divergence_is_reported_not_returned(arm, arm_camera, arm_clip, caplog):
    frames, truth = arm_clip
    with caplog.at_level(logging.WARNING, logger="geotrack"):
        res = geotrack.track(
            frames[:3], arm_camera, arm, truth[0], options=O(max_frame_motion=1e-4)
        )
    assert [d.status for d in res.diagnostics[1:]] == [geotrack.FrameStatus.LOST] * 2
    assert [d.issues for d in res.diagnostics[1:]] == [("diverged",)] * 2
    assert res.status is geotrack.TrackStatus.LOST
    assert np.array_equal(res.qpos[2], truth[0])  # held at the prediction, not garbage
    assert "update exploded" in caplog.text
    # a run of frames with the same issues is logged once, at its first frame
    frame_lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("frame ")]
    assert len(frame_lines) == 1 and frame_lines[0].startswith("frame 1: LOST (diverged")
    res = geotrack.track(frames[:3], arm_camera, arm, truth[0], options=O(min_points_fraction=2.0))
    assert res.diagnostics[1].status is geotrack.FrameStatus.LOST
    assert "few_points" in res.diagnostics[1].issues


def test_bad_inputs_raise_clear_errors(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    q0 = truth[0]
    err = geotrack.GeoTrackError
    with pytest.raises(err, match=r"frames must have shape \(T, H, W, 3\)"):
        geotrack.track(frames[..., :2], arm_camera, arm, q0)
    with pytest.raises(err, match="but the camera is 160x120"):
        geotrack.track(frames[:, :60], arm_camera, arm, q0)
    bad = frames[:2].astype(np.float32)
    bad[1, 3, 3, 0] = np.nan
    with pytest.raises(err, match="NaN"):
        geotrack.track(bad, arm_camera, arm, q0)
    with pytest.raises(err, match=r"q0 must have shape \(5,\)"):
        geotrack.track(frames[:2], arm_camera, arm, q0[:4])
    with pytest.raises(err, match="unknown site.*'palm'"):
        cons = [geotrack.SiteConstraint("grip_r", geotrack.Plane([0, 0, 1], 0))]
        geotrack.track(frames[:2], arm_camera, arm, q0, constraints=cons)
    with pytest.raises(err, match="BodyModel.from_xml"):
        geotrack.track(frames[:2], arm_camera, "arm.xml", q0)
    away = look_at([0.3, -0.75, 0.3], [0.3, -2.0, 0.3], 160, 120)  # facing away from the arm
    with pytest.raises(err, match="covers no pixels"):
        geotrack.track(frames[:2], away, arm, q0)
    with pytest.raises(err, match="iterations must be an int >= 1"):
        O(iterations=0)
    with pytest.raises(err, match="damping must be a number >= 0"):
        O(damping=-1.0)
    with pytest.raises(err, match="edge_keep_share must be a number; got True"):
        O(edge_keep_share=True)  # a bool is an int to Python: not taken as 1
    with pytest.raises(err, match="robust must be a bool"):
        O(robust=1)


def test_grey_and_float_frames_agree_with_uint8(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    a = geotrack.track(frames[:3], arm_camera, arm, truth[0], options=O.paper())
    b = geotrack.track(
        frames[:3].astype(np.float32) / 255, arm_camera, arm, truth[0], options=O.paper()
    )
    np.testing.assert_allclose(a.qpos, b.qpos, atol=1e-6)
    grey = frames[:3].mean(axis=3).astype(np.float32) / 255
    c = geotrack.track(grey, arm_camera, arm, truth[0], options=O.paper())
    assert np.abs(c.qpos - a.qpos).max() < 0.01  # mean vs BT.601 weights on grey texture


@pytest.mark.slow
def test_each_component_switches_alone(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    base = O(rekey_rotation_deg=5.0)  # on this clip the parts turn by up to ~20 degrees
    ref = geotrack.track(frames, arm_camera, arm, truth[0], options=base)
    for change in [
        dict(reference=False),
        dict(rekey_rotation_deg=float("inf")),
        dict(rekey_coverage=0.99),
        dict(min_body_points=0, max_points=1000),
        dict(brightness_gain_offset=False),
        dict(robust=False),
        dict(constant_velocity=False),
        dict(unseen_share=0.9),  # the hand's roll (share 0.84) counts as unseen
        dict(huber_min_sigma=0.1),
        dict(pyramid_levels=1),
        dict(iterations=2),
        dict(point_stride=2),
        dict(max_points=500),
        dict(smoothing_sigma=0.0),
        dict(erosion_px=2),
        dict(edge_margin_px=0.0),
    ]:
        opt = O(**{**base.__dict__, **change})
        res = geotrack.track(frames, arm_camera, arm, truth[0], options=opt)
        assert np.all(np.isfinite(res.qpos)), change
        assert not np.array_equal(res.qpos, ref.qpos), change  # the switch is wired
    # the legacy template refresh (a frame-0 reference extended with new surface)
    a, b = (
        geotrack.track(frames, arm_camera, arm, truth[0], options=O.legacy(**kw)).qpos
        for kw in (dict(refresh_min_fraction=0.0), dict(template_refresh=False))
    )
    assert not np.array_equal(a, b)


@pytest.mark.parametrize(
    ("margin", "stride", "radius"), [(3, 1, 3), (3, 2, 1), (3, 3, 1), (0, 1, 1)]
)
def test_the_edge_margin_is_in_image_pixels(margin, stride, radius):
    # the widest render erosion within edge_margin_px image pixels, at least erosion_px
    assert O(edge_margin_px=margin).erosion_radius(stride) == radius


def test_a_small_body_keeps_min_body_points_inside_the_edge_margin(arm, arm_camera):
    from geotrack.tracker import _View

    opt = O(edge_margin_px=3.0, min_body_points=30)
    view = _View(arm_camera, arm, opt, 3)
    view.erosion = opt.erosion_radius(1)
    upper, hand = (arm.model.geom(n).id for n in ("upper", "hand"))
    geom = np.full((60, 80), -1, np.int32)
    geom[5:45, 5:45] = upper  # 40 x 40 px: the full 3 px margin leaves 34 x 34
    geom[10:18, 60:68] = hand  # 8 x 8 px: 3 px leave 2 x 2, 2 px 4 x 4, 1 px 6 x 6
    keep = view._eroded(geom)
    assert keep[8:42, 8:42].all() and keep[5:45, 5:45].sum() == 34 * 34
    assert keep[11:17, 61:67].all() and keep[10:18, 60:68].sum() == 6 * 6


def test_a_thin_body_keeps_its_edges(arm, arm_camera):
    from geotrack.tracker import _View

    opt = O(edge_margin_px=3.0, min_body_points=30, edge_keep_share=0.6)
    view = _View(arm_camera, arm, opt, 3)
    view.erosion = opt.erosion_radius(1)
    upper = arm.model.geom("upper").id
    geom = np.full((60, 80), -1, np.int32)
    geom[20:30, 10:50] = upper  # 40 x 10 px: 1 px leaves 38 x 8 = 304, 2 px 216, 3 px 136
    keep = view._eroded(geom)
    assert keep.sum() == 36 * 6 and keep[22:28, 12:48].all()  # 216 >= 0.6 * 304 > 136
    view.opt = O(edge_margin_px=3.0, min_body_points=30)  # the default: no share floor
    assert view._eroded(geom).sum() == 34 * 4
    # the image's edge counts as background (the margin is computed in a box around the
    # model, padded): a body in the corner keeps 3 px from the image's edge too
    geom = np.full((60, 80), -1, np.int32)
    geom[0:20, 0:30] = upper
    keep = view._eroded(geom)
    assert keep.sum() == 14 * 24 and keep[3:17, 3:27].all()
    with pytest.raises(geotrack.GeoTrackError, match="edge_keep_share must be in"):
        O(edge_keep_share=1.5)


# The arm with one more joint whose body is 3 m above the hand, far out of view.
GHOST_XML = ARM_XML.replace(
    '<site name="palm" pos="0.08 -0.035 0"/>',
    '<site name="palm" pos="0.08 -0.035 0"/>'
    '<body name="ghost" pos="0 0 3"><joint name="ghost" type="hinge" axis="0 0 1"/>'
    '<geom type="sphere" size="0.05" material="skin"/></body>',
)


def test_a_joint_the_image_does_not_see_is_reported(arm_camera, arm_clip):
    frames, truth = arm_clip
    body = geotrack.BodyModel.from_xml(GHOST_XML)
    q0 = np.append(truth[0], 0.4)
    with geotrack.Tracker(arm_camera, body, q0) as tracker:
        results = [tracker.step(f) for f in frames[:6]]
        seen = tracker._seen
    # no pixel row touches the ghost's coordinate: the damping alone sets it (measured
    # 1e-16); the arm's are seen (measured 0.84 for the small hand's roll, ≥ 0.97 else)
    assert seen[5] < 1e-6 and np.all(seen[:5] > 0.5), seen
    assert all(r.diagnostics.unseen == ("ghost",) for r in results[1:])
    assert all(r.qpos[5] == 0.4 for r in results)  # no row moves it (its fade: below)
    # the arm is tracked: measured 0.5-4.8 mrad on four joints, 22.6 mrad on the wrist roll
    # (the edge margin leaves the 12 px wide hand few points; before it, all under 20 mrad)
    assert np.all(np.abs(results[-1].qpos[:5] - truth[5]) < 0.035)


@pytest.mark.parametrize("factor", [0.0, 0.5, 1.0])
def test_an_unseen_coordinates_velocity_is_scaled_by_unseen_velocity(arm_camera, factor):
    body = geotrack.BodyModel.from_xml(GHOST_XML)
    q0 = np.append(ARM_Q0, 0.4)
    options = O(unseen_velocity=factor)
    with geotrack.Tracker(arm_camera, body, q0, options=options) as tracker:
        tracker._history = [q0, body.integrate(q0, np.full(6, 0.01))]
        tracker._seen = np.array([1.0, 0.9, 0.5, 0.2, 0.1, 0.09])  # the last one unseen
        v = tracker._velocity()
    np.testing.assert_allclose(v, [0.01] * 5 + [0.01 * factor], atol=1e-12)


@pytest.mark.parametrize(
    "dq",
    [[0.004, 0, 0, 0, 0, 0], [0, 0, 0.004, 0, 0, 0], [0, 0, 0, 0.02, 0, 0], [0, 0, 0, 0, 0, 0.02]],
    ids=["x", "z", "roll", "yaw"],
)
def test_free_root_motion_is_recovered(dq):
    # only the free root is tracked: a rigid textured body, world-frame translation and
    # body-frame angular velocity through mj_integratePos
    body = geotrack.BodyModel.from_xml(FREE_XML, tracked_joints=["root"])
    q0 = body.model.qpos0.copy()
    q0[:3] = [0.1, -0.2, 0.9]
    q0[3:7] = [np.cos(0.15), 0, 0, np.sin(0.15)]
    q0[11] = -0.5
    cam = look_at([0.1, -0.9, 1.1], [0.1, -0.2, 0.9], 160, 120)
    frames = render_clip(body, cam, [q0, body.integrate(q0, dq)])
    res = geotrack.track(frames, cam, body, q0)
    got = body.difference(res.qpos[1], q0)
    # measured worst-component error relative to the motion: x 19 %, z 24 %, roll 7 %,
    # yaw 8 % (a small box and two thin legs: translation and rotation trade off; the
    # literal one-step method is much worse here, up to 170 %). Bound 40 %.
    assert np.abs(got - dq).max() < 0.4 * np.abs(dq).max()


def _squat(n_frames: int):
    """FREE_XML squatting with its heel on a fixed point: the knee rests on its upper limit
    (0.1 rad) for the first half, then bends; the hip (ball) swings throughout; the root is
    placed so that the heel never moves."""
    body = geotrack.BodyModel.from_xml(FREE_XML)
    m = body.model
    knee = m.joint("knee")
    hi = float(knee.range[1])
    q = np.tile(m.qpos0, (n_frames, 1))
    t = np.arange(n_frames) / (n_frames - 1)
    half = t >= 0.5
    q[:, int(knee.qposadr[0])] = np.where(half, hi - 0.8 * (t - 0.5), hi)
    hip = int(m.joint("hip").qposadr[0])
    angle = 0.25 * np.sin(2 * np.pi * t)
    q[:, hip : hip + 4] = np.stack(
        [np.cos(angle / 2), np.sin(angle / 2), 0 * t, 0 * t], 1
    )  # about x
    q[:, 3:7] = [np.cos(0.15), 0, 0, np.sin(0.15)]
    heel = np.array([0.05, -0.1, 0.0])
    for i in range(n_frames):
        q[i, :3] = 0
        q[i, :3] = heel - body.site_positions(q[i], ["heel"])[0]
    return body, q, heel


@pytest.mark.slow
def test_a_joint_on_its_limit_does_not_pull_a_fixed_point_off():
    body, truth, heel = _squat(24)
    cam = look_at([0.3, -0.9, 0.2], [0.05, -0.1, 0.3], 160, 120)
    frames = render_clip(body, cam, truth)
    cons = [geotrack.SiteConstraint("heel", geotrack.FixedPoint(heel))]
    err = {}
    for bounded in (True, False):
        res = geotrack.track(
            frames, cam, body, truth[0], constraints=cons, options=O(bounded_solve=bounded)
        )
        p = np.stack([body.site_positions(q, ["heel"])[0] for q in res.qpos])
        err[bounded] = 1000 * np.linalg.norm(p - heel, axis=1)
    # measured (2026-12-15): heel off its point by at most 0.032 mm with the limit inside
    # the solve (the knee held at its limit in 9 of 24 frames), 0.62 mm when clipped after
    # each update. Bounds: 0.1 mm (the issue's target) and a factor 5 between the two.
    assert err[True].max() < 0.1
    assert err[False].max() > 5 * err[True].max()


def test_the_deviation_shrinks_with_the_points_and_the_bound_does_less(arm):
    # The standard deviation (independent residuals) is an L2 sum over the points, the bound
    # of weakly_determined an L1 sum: deviation <= bound on every frame, and their ratio
    # grows like the square root of the points. Measured on 8 frames of the arm (medians
    # over frames 1-7, 2026-12-21): 160x120 849 points, bound 0.70 mm, deviation 0.035 mm;
    # 320x240 1334 points, 0.29 and 0.012 mm; deviation * sqrt(points) / bound 0.69 and
    # 0.65. Bounds: that product within 25 % across resolutions, the ratio growing.
    qpos = arm_motion(8)
    ratio, product = [], []
    for w, h in [(160, 120), (320, 240)]:
        camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], w, h)
        d = geotrack.track(render_clip(arm, camera, qpos), camera, arm, qpos[0]).diagnostics[1:]
        assert all(0 < x.deviation_m <= x.sensitivity_m for x in d)
        assert all(np.isnan(x.site_deviation_m) for x in d)  # no constraints: no sites
        bound = np.median([x.sensitivity_m for x in d])
        dev = np.median([x.deviation_m for x in d])
        ratio.append(bound / dev)
        product.append(dev * np.sqrt(np.median([x.n_points for x in d])) / bound)
    assert ratio[1] > 1.05 * ratio[0]
    assert 0.75 < product[1] / product[0] < 1.25


def test_a_constrained_sites_deviation_is_below_its_bound(arm, arm_camera, circle_clip):
    frames, truth, cons = circle_clip
    d = geotrack.track(frames[:6], arm_camera, arm, truth[0], constraints=cons).diagnostics[1:]
    assert all(0 < x.site_deviation_m <= x.site_sensitivity_m for x in d)


def test_checks_report_the_sites_distance_and_leave_the_track_alone(arm, arm_camera, circle_clip):
    # The circle clip's loci as checks: the gradient-only track is the same to the bit,
    # every frame reports the palm's distance from them, and no frame is off them by 5 mm
    # (measured: 2.4 mm at most). Moved 2 cm, the plane is 20.0-21.0 mm from the palm in the
    # first five frames: DEGRADED, off_locus, from frame 0 on (frame 0 is at q0).
    frames, truth, cons = circle_clip
    free = geotrack.track(frames, arm_camera, arm, truth[0])
    checked = geotrack.track(frames, arm_camera, arm, truth[0], checks=cons)
    np.testing.assert_array_equal(checked.qpos, free.qpos)
    palm = np.array([arm.site_positions(q, ["palm"])[0] for q in checked.qpos])
    want = np.max([c.surface.distance(palm) for c in cons], axis=0)
    got = np.array([d.check_distance_m for d in checked.diagnostics])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert got.max() < 0.005 and got.max() > 0
    assert [d.status for d in checked.diagnostics] == [d.status for d in free.diagnostics]
    assert all(np.isnan(d.check_distance_m) for d in free.diagnostics)
    height = cons[1].surface.offset
    wrong = (geotrack.SiteConstraint("palm", geotrack.Plane([0, 0, 1], height + 0.02)),)
    off = geotrack.track(frames[:5], arm_camera, arm, truth[0], checks=wrong)
    assert all("off_locus" in d.issues for d in off.diagnostics)
    assert off.status is geotrack.TrackStatus.DEGRADED


def test_a_checked_site_gets_the_bound_of_a_constrained_one(arm, arm_camera, circle_clip):
    # A checked site is not held by the solve, so the image alone must pin it: its bound
    # (check_sensitivity_m) is computed like a constrained site's, without the constraint
    # rows, and is larger than the same site's bound as a constraint. Past the site bound
    # it makes the frame weakly_determined (off_locus sees only the distance from the locus).
    frames, truth, cons = circle_clip
    checked = geotrack.track(frames[:6], arm_camera, arm, truth[0], checks=cons).diagnostics
    held = geotrack.track(frames[:6], arm_camera, arm, truth[0], constraints=cons).diagnostics
    free = geotrack.track(frames[:3], arm_camera, arm, truth[0]).diagnostics
    bound = np.array([d.check_sensitivity_m for d in checked[1:]])
    assert np.all(np.isfinite(bound)) and np.all(bound > 0)
    assert all(np.isnan(d.check_sensitivity_m) for d in free + held)
    assert np.all(bound > np.array([d.site_sensitivity_m for d in held[1:]]))
    tight = dataclasses.replace(
        geotrack.TrackerOptions(), max_site_sensitivity_m=0.5 * float(bound.min())
    )
    assert all("weakly_determined" in frame_issues(d, tight) for d in checked[1:])
    loose = dataclasses.replace(tight, max_site_sensitivity_m=2.0 * float(bound.max()))
    assert not any("weakly_determined" in frame_issues(d, loose) for d in checked[1:])


def test_a_check_holds_only_while_its_schedule_is_on(arm, arm_camera, circle_clip):
    frames, truth, cons = circle_clip
    height = cons[1].surface.offset
    active = np.array([True, True, False, False, True])
    wrong = geotrack.SiteConstraint("palm", geotrack.Plane([0, 0, 1], height + 0.02), active=active)
    d = geotrack.track(frames[:5], arm_camera, arm, truth[0], checks=[wrong]).diagnostics
    assert [np.isnan(x.check_distance_m) for x in d] == list(~active)
    assert ["off_locus" in x.issues for x in d] == list(active)
    with pytest.raises(geotrack.GeoTrackError, match="site"):
        geotrack.track(
            frames[:2],
            arm_camera,
            arm,
            truth[0],
            checks=[geotrack.SiteConstraint("no_such_site", cons[0].surface)],
        )


def _evidence(**fields):
    """The diagnostics of a well-tracked frame, with ``fields`` changed."""
    from geotrack.tracker import FrameDiagnostics, FrameStatus

    base = dict(
        iterations=5,
        residual=0.01,
        n_points=500,
        constraint_distance_m=float("nan"),
        status=FrameStatus.OK,
        seconds=0.0,
        visible_fraction=0.9,
        texture=1.0,
    )
    return FrameDiagnostics(**{**base, **fields})


def test_a_frame_without_evidence_is_not_ok():
    # No body with enough textured reference points in view: the correlation is NaN and
    # the pose cannot be checked against the image, so the frame must not say OK.
    from geotrack.tracker import FrameStatus, frame_issues, frame_status

    def diag(ncc, ncc_min):
        return _evidence(ncc=ncc, ncc_min=ncc_min)

    opt = geotrack.TrackerOptions()
    assert frame_issues(diag(0.95, 0.9), opt) == ()
    issues = frame_issues(diag(float("nan"), float("nan")), opt)
    assert issues == ("unverified",)
    assert frame_status(issues) is FrameStatus.DEGRADED
    assert frame_issues(diag(0.3, float("nan")), opt) == ("photometric",)


def test_a_body_whose_correlation_falls_below_its_level_is_flagged(arm, arm_camera, arm_clip):
    # Each body's running level of 1 - correlation with its key is learnt from the frames
    # it matches; a correlation that falls far below it (although above degraded_ncc), on
    # a body seen by at least half its usual points, is part_drop and is not learnt. A
    # body re-keyed in such a frame is in doubt (part_unconfirmed) until the first frame
    # confirms it.
    from geotrack.tracker import FrameStatus, frame_issues

    frames, truth = arm_clip
    tracker = geotrack.Tracker(arm_camera, arm, truth[0])
    for frame in frames[:6]:
        d = tracker.step(frame).diagnostics
        assert not {"part_drop", "part_unconfirmed"} & set(d.issues)
    view = tracker.views[0]
    moving = np.flatnonzero(np.isfinite(view.ncc_level))
    assert len(moving) == 3  # measured levels 1.6e-4 to 6.3e-4 on this pure-albedo clip
    assert view.ncc_level[moving].max() < 0.01
    valid = np.isfinite(view.ncc_level)
    n = view.n_level.copy()
    ncc_b = np.where(valid, 0.99, np.nan)
    hand = moving[-1]
    ncc_b[hand] = 0.7  # 1 - 0.7 = 0.3 > 4 x the floor of 0.05
    fall = view.fall(valid, ncc_b, n)
    assert fall[hand] == pytest.approx(0.3 / 0.05)
    assert np.all(fall[moving[:-1]] < 1.0)
    hidden = n.copy()
    hidden[hand] = 0.4 * n[hand]  # partly hidden: its correlation is not read
    assert np.isnan(view.fall(valid, ncc_b, hidden)[hand])
    before = view.ncc_level.copy()
    view.update_level(valid, ncc_b, fall, n)
    assert view.ncc_level[hand] == before[hand]  # a fall is not learnt
    assert view.suspect[hand] and not view.suspect[others := moving[:-1]].any()
    unseen = valid.copy()
    unseen[hand] = False
    view.update_level(unseen, ncc_b, fall, n)  # the hand not measured: still suspect
    assert view.suspect[hand] and view.ncc_level[hand] == before[hand]
    np.testing.assert_allclose(
        view.ncc_level[others], 0.81 * before[others] + 0.19 * 0.01, rtol=1e-12
    )  # folded twice
    # a body in doubt: the first frame confirms the lower arm (23 deg from its first
    # orientation at frame 6, within anchor_rotation_deg; the hand is 42 deg away)
    view.doubt[moving[1]] = True
    d = tracker.step(frames[6]).diagnostics
    assert d.unconfirmed == () and not view.doubt.any()
    tracker.close()
    never = geotrack.Tracker(arm_camera, arm, truth[0], options=O(anchor_rotation_deg=0.0))
    for frame in frames[:3]:
        never.step(frame)
    never.views[0].doubt[hand] = True
    never.views[0].doubt[0] = True  # the world body is never seen: its doubt does not count
    d = never.step(frames[3]).diagnostics  # no anchor comparison: the doubt stays
    assert d.unconfirmed == ("hand",) and d.issues == ("part_unconfirmed",)
    assert d.status is FrameStatus.DEGRADED
    never.close()

    def issues(ncc_fall, **opt):
        return frame_issues(_evidence(ncc=0.95, ncc_min=0.7, ncc_fall=ncc_fall), O(**opt))

    assert issues(6.0) == ("part_drop",)
    assert issues(3.0) == () and issues(float("nan")) == ()
    assert issues(6.0, ncc_fall_factor=math.inf) == ()
    assert issues(6.0, degraded_ncc=0.8) == ("part_mismatch",)  # the stronger of the two


def test_the_anchor_compares_with_the_first_frame_and_sees_a_wrong_pose(arm, arm_camera, arm_clip):
    frames, truth = arm_clip
    res = geotrack.track(frames, arm_camera, arm, truth[0])
    anchor = np.array([d.anchor_ncc for d in res.diagnostics])
    # pure albedo, tracked to ~2 mm: measured 0.9989-0.9998 on frames 1-19 (frame 0 has no
    # evidence: NaN); bar 0.995
    assert np.isnan(anchor[0]) and anchor[1:].min() > 0.995
    near = geotrack.track(
        frames, arm_camera, arm, truth[0], options=O(anchor_rotation_deg=1.0)
    )  # every body turns more than 1° by frame 1: no comparison
    assert all(np.isnan(d.anchor_ncc) for d in near.diagnostics)
    np.testing.assert_array_equal(near.qpos, res.qpos)  # evidence only: the same track
    # the first frame at a pose 0.02 / 0.1 rad off in shoulder yaw: measured per body
    # (upper, lower, hand) 0.9985/0.9805/0.8551 and 0.9662/0.7018/-0.4242; at the pose 1.0
    tracker = geotrack.Tracker(arm_camera, arm, truth[0])
    tracker.step(frames[0])
    view = tracker.views[0]
    stacks = view.image_stacks(frames[0])

    def anchor_at(dq):
        q = truth[0] + np.array([dq, 0, 0, 0, 0])
        view.render(q)
        _, valid, ncc = view.anchor_evidence(stacks, q)
        return ncc[valid]

    assert np.allclose(anchor_at(0.0), 1.0)
    assert anchor_at(0.02).min() < 0.9 and anchor_at(0.1).min() < 0.0
    tracker.close()


def test_rule_issues_are_the_issues_frame_issues_derives():
    # Every rule of frame_issues fires on this evidence (the worst of each kind); what it
    # returns beyond the solver's own events is RULE_ISSUES, and those are all in ISSUES.
    from geotrack.tracker import ISSUES, RULE_ISSUES, FrameDiagnostics, FrameStatus, frame_issues

    opt = geotrack.TrackerOptions()

    def issues(**evidence):
        d = FrameDiagnostics(
            iterations=1,
            residual=0.1,
            n_points=10,
            constraint_distance_m=1.0,
            status=FrameStatus.OK,
            seconds=0.0,
            issues=("constraint_far_at_q0",),
            active_limits=("knee",),
            image_pull_px=100.0,
            check_distance_m=1.0,
            sensitivity_m=1.0,
            texture=0.0,
            visible_fraction=0.0,
            **evidence,
        )
        return set(frame_issues(d, opt)) - {"constraint_far_at_q0"}

    derived = (
        issues(ncc=0.0)
        | issues(ncc=0.9, ncc_min=0.0)
        | issues(ncc=0.9, ncc_min=0.9, ncc_fall=100.0, unconfirmed=("hand",))
        | issues()  # NaN ncc: unverified
    )
    assert derived == RULE_ISSUES
    assert RULE_ISSUES <= set(ISSUES) and "constraint_far_at_q0" not in RULE_ISSUES


def test_the_robust_scale_has_a_floor():
    # 70 % of the residuals exactly 0 (a flat, noiseless render): the MAD is 0
    from geotrack.tracker import _huber_weights

    r = np.zeros(1000)
    r[:300] = np.linspace(-0.05, 0.05, 300)
    floor = O().huber_min_sigma
    assert floor == pytest.approx(1 / (255 * np.sqrt(12)))
    w = _huber_weights(r, 4.0, floor)
    # |r| ≤ 4σ keeps weight 1; beyond it kσ/|r|, with σ the floor
    np.testing.assert_allclose(w, np.minimum(1.0, 4 * floor / np.maximum(np.abs(r), 1e-30)))
    tiny = r.copy()
    tiny[300:] = 1e-9  # almost 0: without the floor σ ~ 1e-9 and the signal is all outliers
    assert _huber_weights(tiny, 4.0, 0.0)[np.abs(r) > 1e-3].max() < 1e-5
    assert _huber_weights(tiny, 4.0, floor)[np.abs(r) < 4 * floor].min() == 1.0


def test_the_median_is_numpys():
    # _median partitions at one kth (several cost five times as much): np.median's value
    # to the bit, odd and even lengths, ties, both float types; NaN when one is NaN
    from geotrack.tracker import _median

    rng = np.random.default_rng(0)
    for n in (*range(1, 40), 1000, 1001):
        for dtype in (np.float32, np.float64):
            a = rng.normal(size=n).astype(dtype)
            for values in (a, np.round(a, 1)):
                assert _median(values) == np.median(values)
    assert math.isnan(_median(np.array([1.0, math.nan, 2.0])))


def test_the_noise_split_keeps_at_least_half_of_the_coherent_scale():
    from geotrack.tracker import _noise_split

    assert _noise_split(0.02, math.nan) == (0.02, 0.0)
    assert _noise_split(0.02, 0.0) == (0.02, 0.0)
    assert _noise_split(0.02, 0.031) == (0.02, 0.0)  # above 1.5 σ: a moving background
    c, n = _noise_split(0.02, 0.012)
    assert n == 0.012 and c == pytest.approx(0.016)  # √(0.02² − 0.012²)
    c, n = _noise_split(0.02, 0.025)  # more noise than residual: capped at 3/4 of σ²
    assert c == pytest.approx(0.01) and n == pytest.approx(math.sqrt(0.75) * 0.02)


def _noisy(frames, sigma, seed=0, moving_background=False, pan_px=0.0):
    """Float frames on a grey background (0.5 where the arm's render is black) with white
    noise of ``sigma`` alike on the three channels (grey noise ``sigma``); optionally a
    background that changes each frame (a fresh random texture, 0.2 to 0.8), or a smooth
    texture (standard deviation 0.06 about 0.5) that slides ``pan_px`` pixels per frame."""
    rng = np.random.default_rng(seed)
    background = frames.sum(axis=-1, keepdims=True) == 0
    out = 0.1 + 0.8 * (frames.astype(np.float32) / 255.0)  # room for the noise in [0, 1]
    h, w = out.shape[1:3]
    texture = cv2.GaussianBlur(rng.uniform(size=(h, w + 50)).astype(np.float32), (0, 0), 3.0)
    texture = 0.5 + 0.06 * (texture - texture.mean()) / texture.std()
    for t in range(len(out)):
        fill = 0.5
        if moving_background:
            fill = rng.uniform(0.2, 0.8, (h, w, 1))
        elif pan_px:
            shift = np.float32([[1, 0, -pan_px * t], [0, 1, 0]])
            fill = cv2.warpAffine(texture, shift, (w + 50, h))[:, :w, None]
        out[t] = np.where(background[t], fill, out[t])
        out[t] += rng.normal(0.0, sigma, (h, w, 1)).astype(np.float32)
    return np.clip(out, 0.0, 1.0)


def test_the_noise_is_estimated_from_the_background_and_taken_out_of_the_bound(
    arm, arm_camera, arm_clip
):
    # The change since the last frame of the smoothed background is two draws of the
    # smoothed noise: σ √2 ‖g‖₂ with g the 9x9 Gaussian of σ = 1 px (‖g‖₂² = 0.0796), 0.399 σ.
    # Measured (2026-12-24, 8 frames at 160x120, σ = 0.03): within 2.7 % of it on every
    # frame from the third (the first two have no two changes to test for whiteness); the
    # residual is mostly noise, so the cap holds and the bound with the noise taken out is
    # 0.63-0.64 of the bound without (3.5-4.3 mm). Bounds: 5 %, and the ratio in
    # (0.5, 0.95) (0.5 is the floor by construction).
    frames, truth = arm_clip
    noisy = _noisy(frames[:8], 0.03)
    kernel = cv2.getGaussianKernel(9, 1.0)
    want = 0.03 * math.sqrt(2.0) * float((kernel**2).sum())
    with_noise = geotrack.track(noisy, arm_camera, arm, truth[0]).diagnostics
    without = geotrack.track(
        noisy, arm_camera, arm, truth[0], options=O(noise_from_background=False)
    ).diagnostics
    assert math.isnan(with_noise[0].noise) and math.isnan(with_noise[1].noise)
    got = np.array([d.noise for d in with_noise[2:]])
    np.testing.assert_allclose(got, want, rtol=0.05)
    assert all(math.isnan(d.noise) for d in without)
    ratio = np.array([a.sensitivity_m / b.sensitivity_m for a, b in zip(with_noise, without)][2:])
    assert np.all(ratio > 0.5) and np.all(ratio < 0.95)


def test_the_white_noise_scale_leaves_out_what_moved_and_refuses_a_pan_or_a_flicker():
    from geotrack.tracker import _white_noise_scale

    rng = np.random.default_rng(0)
    n = rng.normal(0.0, 0.01, (3, 20000))  # three frames of white noise, 20,000 pixels
    d1, d2 = n[0] - n[1], n[1] - n[2]
    want = 0.01 * math.sqrt(2.0)  # the scale of a change: two draws
    assert _white_noise_scale(d1, d2) == pytest.approx(want, rel=0.03)
    # a fifth of the pixels moved (a door swinging behind the model): left out
    moved = np.where(np.arange(20000) < 4000, rng.uniform(0.2, 0.5, 20000), 0.0)
    assert _white_noise_scale(d1 + moved, d2 + moved) == pytest.approx(want, rel=0.03)
    most = np.where(np.arange(20000) < 12000, 0.3, 0.0)  # more than half: no still background
    assert math.isnan(_white_noise_scale(d1 + most, d2 + most))
    drift = rng.normal(0.0, 0.01, 20000)  # a pan: the same change twice, under the noise
    assert math.isnan(_white_noise_scale(d1 + drift, d2 + drift))
    assert math.isnan(_white_noise_scale(d1 + 0.005, d2))  # a flicker: 0.35 scales brighter
    assert _white_noise_scale(np.zeros(20000), np.zeros(20000)) == 0.0  # nothing changed
    assert math.isnan(_white_noise_scale(d1[:400], d2[:400]))  # too few pixels to tell


def test_a_still_or_moving_background_leaves_the_bound_alone(arm, arm_camera, arm_clip):
    # Noiseless frames: the background does not change, nothing is taken out and the
    # bound is the one without the estimate, to the bit. A background that changes each
    # frame far more than the model's residual is not noise: not used either. Nor is a
    # noiseless background that slides 0.1 px per frame: without the whiteness test its
    # change read as 0.0012 of noise on every frame from the third and took the bound to
    # 0.83-0.93 of its value, with no noise at all (measured 2026-12-24).
    frames, truth = arm_clip
    clips = (
        frames[:5],
        _noisy(frames[:5], 0.002, moving_background=True),
        _noisy(frames[:8], 0.0, pan_px=0.1),
    )
    for clip in clips:
        a = geotrack.track(clip, arm_camera, arm, truth[0]).diagnostics
        b = geotrack.track(clip, arm_camera, arm, truth[0], options=O(noise_from_background=False))
        assert all(math.isnan(d.noise) for d in a)
        assert [d.sensitivity_m for d in a] == [d.sensitivity_m for d in b.diagnostics]
