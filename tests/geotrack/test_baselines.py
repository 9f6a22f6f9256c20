"""Flow-then-fit baselines: the fit recovers known motion, constraints hold, flow and KLT
measure a known shift, bad input is refused, and a short clip is tracked."""

import numpy as np
import pytest

import geotrack
from geotrack import GeoTrackError, Plane, SiteConstraint
from geotrack.baselines import (
    BASELINES,
    DENSE_METHODS,
    FitOptions,
    FlowFitOptions,
    FlowFrameDiagnostics,
    KLTFitOptions,
    KLTOptions,
    track_flow,
    track_klt,
)
from geotrack.baselines.fit import fit_to_targets, project_points
from geotrack.baselines.flow import dense_flow, to_gray
from geotrack.baselines.klt import detect_features, track_features
from geotrack.tracker import FrameStatus
from geotrack.visibility import ModelRenderer

from .conftest import ARM_Q0

DELTA = np.array([0.02, -0.015, 0.03, -0.02, 0.025])  # rad, a small inter-frame motion


@pytest.fixture(scope="module")
def arm_points(arm, arm_camera):
    renderer = ModelRenderer(arm, arm_camera)
    try:
        points, uv, *_ = renderer.visible_points(ARM_Q0, erosion_px=1)
    finally:
        renderer.close()
    return points, uv


@pytest.fixture(scope="module")
def texture():
    """A smooth random texture (120, 160) uint8, ~3 px correlation length like the scenes'."""
    import cv2

    rng = np.random.default_rng(1234)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.float32), (0, 0), 1.5)
    img = (img - img.mean()) / img.std() * 45 + 128
    return np.clip(img, 0, 255).astype(np.uint8)


# -- the fit --------------------------------------------------------------------------
def test_fit_recovers_a_small_motion_from_exact_flow(arm, arm_camera, arm_points):
    points, _ = arm_points
    q1 = ARM_Q0 + DELTA
    targets = project_points(arm, arm_camera, q1, points)
    fit = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets)
    assert fit.ok
    # exact targets: Gauss–Newton converges to round-off (measured 1e-9 rad, 4 iterations)
    np.testing.assert_allclose(fit.qpos, q1, atol=1e-6)
    assert fit.residuals_px.max() < 1e-4


def test_one_iteration_leaves_the_linearisation_error(arm, arm_camera, arm_points):
    points, _ = arm_points
    q1 = ARM_Q0 + 10 * DELTA  # a large motion: one linear solve cannot be exact
    targets = project_points(arm, arm_camera, q1, points)
    one = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets, options=FitOptions(iterations=1))
    many = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets)
    assert np.abs(many.qpos - q1).max() < 0.01 * np.abs(one.qpos - q1).max()


def test_zero_motion_gives_zero_update(arm, arm_camera, arm_points):
    points, uv = arm_points
    fit = fit_to_targets(arm, arm_camera, ARM_Q0, points, uv)
    np.testing.assert_allclose(fit.qpos, ARM_Q0, atol=1e-12)
    assert fit.iterations == 1  # the first update is below the tolerance


def test_huber_resists_outlier_flow(arm, arm_camera, arm_points):
    points, _ = arm_points
    q1 = ARM_Q0 + DELTA
    targets = project_points(arm, arm_camera, q1, points)
    rng = np.random.default_rng(1234)
    bad = rng.choice(len(points), len(points) // 10, replace=False)
    targets[bad] += rng.uniform(-15, 15, (len(bad), 2))  # 10 % wrong flow vectors
    robust = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets)
    plain = fit_to_targets(
        arm, arm_camera, ARM_Q0, points, targets, options=FitOptions(robust="none")
    )
    err_robust = np.abs(robust.qpos - q1).max()
    # measured 0.031 rad (Huber) vs 0.31 rad (plain); the residual pull is on the wrist,
    # whose small hand gives few points. Bounds: 2x the ratio, 1.6x the error.
    assert err_robust < 0.2 * np.abs(plain.qpos - q1).max()
    assert err_robust < 0.05


def test_constraint_holds_the_site_against_the_flow(arm, arm_camera, arm_points):
    points, _ = arm_points
    q1 = ARM_Q0 + DELTA
    palm0, palm1 = arm.site_positions(ARM_Q0, ["palm"])[0], arm.site_positions(q1, ["palm"])[0]
    plane = Plane.through(palm0, palm1 - palm0)  # the flow moves the palm straight off it
    moved = np.linalg.norm(palm1 - palm0)  # 12 mm
    targets = project_points(arm, arm_camera, q1, points)
    off = {}
    for w in (1.0, 10.0):
        cons = (SiteConstraint("palm", plane, w),)
        fit = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets, cons)
        off[w] = abs(plane.signed_distance(arm.site_positions(fit.qpos, ["palm"]))[0])
    # measured 2026-12-12 with the damping taken at unit weights (geotrack/fusion.py): w = 1
    # leaves 24.2 % of the motion off the plane, w = 10 leaves 2.7 % (1.0 % before, when the
    # damping grew like w² and also shrank the motion off the plane); bars ~1.5x measured
    assert off[10.0] < 0.04 * moved
    assert off[10.0] < 0.15 * off[1.0] < 0.05 * moved


def test_consistent_constraint_does_not_bias_the_fit(arm, arm_camera, arm_points):
    points, _ = arm_points
    q1 = ARM_Q0 + DELTA
    palm1 = arm.site_positions(q1, ["palm"])[0]
    targets = project_points(arm, arm_camera, q1, points)
    cons = (SiteConstraint("palm", Plane.through(palm1, [0.3, 0.2, 1.0]), 1.0),)
    fit = fit_to_targets(arm, arm_camera, ARM_Q0, points, targets, cons)
    np.testing.assert_allclose(fit.qpos, q1, atol=1e-6)


# -- flow and KLT front ends ----------------------------------------------------------
@pytest.mark.parametrize("method", DENSE_METHODS)
def test_dense_flow_measures_a_known_shift(method, texture):
    shift = (2, 1)  # (du, dv) pixels: content at (u, v) moves to (u + 2, v + 1)
    moved = np.roll(texture, shift[::-1], axis=(0, 1))
    flow = dense_flow(method)(texture, moved)
    assert flow.shape == (*texture.shape, 2)
    inner = flow[20:-20, 20:-20].reshape(-1, 2)
    # median endpoint error: measured 0.01–0.1 px over the presets at 160x120
    assert np.median(np.linalg.norm(inner - shift, axis=1)) < 0.25


def test_klt_tracks_a_known_shift_and_detects_inside_the_mask(texture):
    opt = KLTOptions()
    mask = np.zeros(texture.shape, bool)
    mask[30:90, 40:120] = True
    corners = detect_features(texture, mask, np.zeros((0, 2)), opt, 50)
    assert 10 < len(corners) <= 50
    assert mask[corners[:, 1].astype(int), corners[:, 0].astype(int)].all()
    more = detect_features(texture, mask, corners, opt, 50)
    gaps = np.linalg.norm(more[:, None] - corners[None], axis=2).min(1)
    assert gaps.min() >= opt._min_distance(texture.shape) - 1  # kept away from existing
    moved = np.roll(texture, (1, 2), axis=(0, 1))
    tracked, ok = track_features(texture, moved, corners, opt)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(
        tracked[ok] - corners[ok], np.tile([2.0, 1.0], (ok.sum(), 1)), atol=0.1
    )


def test_to_gray_accepts_float_brightness():
    img = np.full((4, 5, 3), 0.5)
    assert to_gray(img).dtype == np.uint8
    assert to_gray(img)[0, 0] == 128


# -- bad input ------------------------------------------------------------------------
def test_unknown_flow_method_lists_the_valid_ones():
    with pytest.raises(GeoTrackError, match="dis-medium.*farneback"):
        FlowFitOptions(method="lucas-kanade")


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: FitOptions(iterations=0), "iterations"),
        (lambda: FitOptions(robust="cauchy"), "huber, none"),
        (lambda: FitOptions(huber_px=-1.0), "huber_px"),
        (lambda: FlowFitOptions(point_stride=0), "point_stride"),
        (lambda: FlowFitOptions(erosion_px=-1), "erosion_px"),
        (lambda: KLTOptions(window=8), "odd integer"),
        (lambda: KLTOptions(refresh_fraction=0.0), "refresh_fraction"),
        (lambda: KLTFitOptions(outlier_px=0.0), "outlier_px"),
    ],
)
def test_bad_options_are_refused(make, match):
    with pytest.raises(GeoTrackError, match=match):
        make()


def test_bad_track_arguments_are_refused(arm, arm_camera, arm_clip):
    frames, qpos = arm_clip
    with pytest.raises(GeoTrackError, match="camera is 160x120"):
        track_flow(frames[:, :60], arm_camera, arm, qpos[0])
    with pytest.raises(GeoTrackError, match="q0 must have shape"):
        track_flow(frames, arm_camera, arm, qpos[0][:3])
    with pytest.raises(GeoTrackError, match="options must be FlowFitOptions"):
        track_flow(frames, arm_camera, arm, qpos[0], options=KLTFitOptions())
    with pytest.raises(GeoTrackError, match="unknown site"):
        track_klt(
            frames,
            arm_camera,
            arm,
            qpos[0],
            constraints=(SiteConstraint("toe", Plane([0, 0, 1], 0)),),
        )
    with pytest.raises(GeoTrackError, match="targets must have shape"):
        fit_to_targets(arm, arm_camera, qpos[0], *_one_point(arm, arm_camera, qpos[0]))


def _one_point(arm, camera, q):
    renderer = ModelRenderer(arm, camera)
    try:
        points = renderer.visible_points(q)[0]
    finally:
        renderer.close()
    return points, np.zeros((len(points) + 1, 2))


# -- a short clip ---------------------------------------------------------------------
def _palm_error_mm(arm, qpos_est, qpos_true):
    est = np.stack([arm.site_positions(q, ["palm"])[0] for q in qpos_est])
    true = np.stack([arm.site_positions(q, ["palm"])[0] for q in qpos_true])
    return np.linalg.norm(est - true, axis=1) * 1000


# Mean palm error on conftest's 20-frame 160x120 arm clip, measured 2026-12-12 (BASELINES
# run on arm_clip, after the conftest arm's last change): dis-medium 31.3 mm, klt 38.5 mm
# (11 px LK window; the hand is ~10 px wide at this size, so both drift on the wrist).
# Bounds: 1.5x.
@pytest.mark.parametrize("method, bound_mm", [("dis-medium", 47.0), ("klt", 58.0)])
def test_short_clip_is_tracked(method, bound_mm, arm, arm_camera, arm_clip):
    frames, qpos = arm_clip
    seen = []
    result = BASELINES[method](frames, arm_camera, arm, qpos[0], callback=seen.append)
    assert seen == list(range(len(frames)))
    assert isinstance(result, geotrack.tracker.TrackResult)
    assert result.qpos.shape == qpos.shape
    assert all(isinstance(d, FlowFrameDiagnostics) for d in result.diagnostics)
    assert all(0 <= d.flow_seconds <= d.seconds for d in result.diagnostics[1:])
    np.testing.assert_array_equal(result.qpos[0], qpos[0])
    err = _palm_error_mm(arm, result.qpos, qpos)
    assert err.mean() < bound_mm
    # The status sees the hand drift (its correlation with the first frame's appearance):
    # frames tracked within 10 mm stay OK; DIS-medium's frames off by more than 45 mm are
    # all flagged (measured: OK up to 36 mm, part_mismatch from 41 mm, hand correlation
    # 0.50 -> -0.06). KLT's drifted hand keeps a correlation of 0.76-0.88 (it is ~10 px
    # wide here) and is not flagged: a limit of this evidence, not asserted away.
    status = np.array([d.status is FrameStatus.OK for d in result.diagnostics])
    assert status[err < 10].all()
    if method == "dis-medium":
        assert not status[err > 45].any() and (err > 45).any()


def test_constrained_clip_keeps_the_site_on_its_locus(arm, arm_camera, arm_clip):
    """A plane the true palm leaves by up to ~0.2 m: the constraint must win over the flow."""
    frames, qpos = arm_clip
    plane = Plane([0.0, 0.0, 1.0], arm.site_positions(qpos[0], ["palm"])[0][2])
    cons = (SiteConstraint("palm", plane, 1.0),)
    free = track_flow(frames, arm_camera, arm, qpos[0])
    held = track_flow(frames, arm_camera, arm, qpos[0], constraints=cons)
    dist = np.array([d.constraint_distance_m for d in held.diagnostics])
    free_dist = max(plane.distance(arm.site_positions(q, ["palm"]))[0] for q in free.qpos)
    assert np.all(np.isfinite(dist))
    # measured: 194 mm without the constraint, at most 4.7 mm with it (w = 1)
    assert dist.max() < 0.05 * free_dist


# -- a scene clip (sim_scenes) --------------------------------------------------------
@pytest.fixture(scope="module")
def door_clip():
    """Frames 30–45 of the door scene at 320x240, while the hand pulls the handle round."""
    sim_scenes = pytest.importorskip("sim_scenes")
    seq = sim_scenes.render("door", n_frames=46, width=320, height=240)
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    return seq, model, seq.frames[30:], seq.qpos[30:]


# Measured 2026-12-12 on this clip (grip error mean, mm, free / constrained; worst
# constraint violation, mm), on two renders of the door as the scene evolved that day:
# dis-medium 30.9 / 17.1 (1.40) and 15.5 / 12.4 (0.11); klt 20.3 / 6.6 (0.64) and
# 7.7 / 1.8 (0.41). Bounds: 1.5x the larger constrained error, 2x the larger violation.
@pytest.mark.slow
@pytest.mark.parametrize(
    "method, err_mm, violation_mm", [("dis-medium", 26.0, 2.8), ("klt", 10.0, 1.3)]
)
def test_door_clip_constraints_hold_the_hand(method, err_mm, violation_mm, door_clip):
    seq, model, frames, qpos = door_clip
    grip = np.stack([model.site_positions(q, ["grip_r"])[0] for q in qpos])

    def grip_error_mm(result):
        est = np.stack([model.site_positions(q, ["grip_r"])[0] for q in result.qpos])
        return np.linalg.norm(est - grip, axis=1).mean() * 1000

    free = BASELINES[method](frames, seq.camera, model, qpos[0])
    held = BASELINES[method](frames, seq.camera, model, qpos[0], constraints=seq.constraints)
    violation = max(d.constraint_distance_m for d in held.diagnostics) * 1000
    # never lost; DIS-medium's hand, 12-17 mm off, is DEGRADED (part_mismatch: its
    # correlation with the first frame's appearance), KLT's stays OK
    assert held.status.name != "LOST"
    assert grip_error_mm(held) < min(err_mm, grip_error_mm(free))
    assert violation < violation_mm


def test_a_baseline_frame_without_evidence_is_not_ok():
    # Fewer than 20 first-frame reference points in view (the body turned away): the
    # appearance check has nothing to compare, and the frame says so instead of OK.
    from geotrack.baselines.track import _appearance_issues
    from geotrack.tracker import frame_status

    assert _appearance_issues(0.9, 0.8) == ()
    assert _appearance_issues(float("nan"), float("nan")) == ("unverified",)
    assert frame_status(("unverified",)) is FrameStatus.DEGRADED
    assert _appearance_issues(0.2, float("nan")) == ("photometric",)
    assert _appearance_issues(0.9, 0.3) == ("part_mismatch",)
