"""Surface estimation during tracking (geotrack.estimate, paper section 3).

The alternation logic is tested with a stand-in tracker injected into the private
``_estimate``: a point body whose "image evidence" is its true position plus fixed noise,
and whose constrained solve pulls it toward the constraint surface with the fraction
α = w² / (1 + w²) (the least-squares balance of one evidence row and one constraint row of
weight w). A wrong surface then leaves the trajectory off the surface by (1 − α) of the
gap, and the refit moves the surface that fraction toward the truth — the mechanism of
section 3, step 3, in closed form. The real tracker is used end to end in
test_estimate_surface_end_to_end_* (marked slow).
"""

import dataclasses
import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import least_squares

import geotrack
from geotrack import Curve, Cylinder, GeoTrackError, Plane, Sphere, TrackStatus
from geotrack.estimate import (
    DISPUTE_SHARE,
    EstimateOptions,
    EstimateRound,
    EstimateStatus,
    SurfaceEstimate,
    _choose,
    _estimate,
    _turn_axes,
    _turned,
    estimate_surface,
    image_pull,
    photometric_criterion,
)
from geotrack.fitting import DegenerateFitError
from tests.geotrack.conftest import ARM_Q0, look_at, render_clip


class PointBody:
    """A rigid body that only translates: qpos (3,) is its origin, sites at fixed offsets."""

    nq = 3

    def __init__(self, offsets):
        self.offsets = {k: np.asarray(v, float) for k, v in offsets.items()}
        self.site_names = list(offsets)

    def check_qpos(self, qpos, name="qpos"):
        q = np.asarray(qpos, float)
        if q.shape != (3,):
            raise GeoTrackError(f"{name} must have shape (3,); got {q.shape}")
        return q

    def site_ids(self, sites):
        unknown = [s for s in sites if s not in self.offsets]
        if unknown:
            raise GeoTrackError(f"unknown site name(s) {unknown}; sites are {self.site_names}")
        return np.array([self.site_names.index(s) for s in sites])

    def site_positions(self, qpos, sites):
        return np.array([np.asarray(qpos) + self.offsets[s] for s in sites])


class FakeTracker:
    """Evidence = truth + fixed noise (same every run); constraints pulled in by least squares."""

    def __init__(self, body, truth, sigma=0.001, seed=0):
        self.body, self.truth = body, np.asarray(truth, float)
        self.noise = np.random.default_rng(seed).normal(0, sigma, self.truth.shape)
        self.calls = []

    def __call__(self, frames, camera, model, q0, *, constraints, options, callback):
        assert model is self.body and len(frames) == len(self.truth)
        self.calls.append(tuple(constraints))
        qs = []
        for t, evidence in enumerate(self.truth + self.noise):
            lhs, rhs = np.eye(3), np.zeros(3)  # |δ|² + Σ w² |A δ − b|², δ = q − evidence
            for con in constraints:
                p = self.body.site_positions(evidence, [con.site])
                a, b = con.surface.linear_rows(p)
                lhs += con.weight**2 * a[0].T @ a[0]
                rhs += con.weight**2 * a[0].T @ b[0]
            qs.append(evidence + np.linalg.solve(lhs, rhs))
            if callback is not None:
                callback(t)
        return SimpleNamespace(qpos=np.array(qs), status="ok", diagnostics=())


FRAMES = np.zeros((60, 2, 2, 3), np.uint8)  # only the length matters to the fake
TRUE_PLANE = Plane([0.1, -0.25, 1.0], 0.3)


def _on_plane(plane, n=60):
    """A curving path on ``plane`` (n, 3), metres."""
    e1 = np.cross(plane.normal, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(plane.normal, e1)
    s = np.linspace(0, 1, n)
    return plane.offset * plane.normal + np.outer(1.5 * s, e1) + np.outer(0.4 * np.sin(3 * s), e2)


def _tilt_bound_deg(points, n_independent=None, sigma=0.001):
    """6 std of a plane fit's tilt: σ / (√N · the points' smaller in-plane spread), N the
    number of independent noise draws (sites of one rigid body share their frame's)."""
    spread = np.sqrt(np.linalg.eigvalsh(np.cov(np.asarray(points).T))[1])
    n = len(points) if n_independent is None else n_independent
    return np.degrees(6 * sigma / (np.sqrt(n) * spread))


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(abs(a @ b), 0, 1)))


_INPUTS = ("site", "family", "direction", "initial", "key_poses", "constraints", "callback")


def _run(tracker, body, **kw):
    """The alternation (criterion "distance", as the paper) with the fake tracker; keyword
    arguments are inputs of estimate_surface or EstimateOptions fields."""
    inputs = {k: v for k, v in kw.items() if k in _INPUTS}
    opts = dict(method="alternation", criterion="distance", weight=1.0, max_rounds=10)
    opts.update({k: v for k, v in kw.items() if k not in _INPUTS})
    if opts.pop("anchor_first", True) is False:
        opts["anchor"] = 0.0
    return _estimate(
        tracker, FRAMES, None, body, tracker.truth[0], options=EstimateOptions(**opts), **inputs
    )


def test_wrong_initial_plane_converges_to_the_true_one():
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    wrong = Plane([0.3, 0.0, 1.0], 0.35)  # ~17° and centimetres off
    # w = 0.5: α = 0.2, the gap shrinks 5× per round (w = 1 halves it, too slow for 10)
    est = _run(fake, body, site="foot", family="plane", initial=wrong, weight=0.5)
    assert est.status is EstimateStatus.CONVERGED
    assert est.initial_source == "initial" and est.initial_track is None
    assert est.rounds[0].surface is wrong and np.isnan(est.rounds[0].fit_rms_m)
    d = est.distances
    assert np.all(np.diff(d[: np.argmin(d) + 1]) < 0) and d[0] > 20 * d.min()
    assert est.best_round == 1 + int(np.argmin(d))
    assert est.surface is est.rounds[est.best_round - 1].surface
    assert est.track is est.rounds[est.best_round - 1].track
    # the fixed point is the plane fit of the evidence (truth + 1 mm noise); the gap left
    # after n rounds is 17° · 0.2ⁿ
    gap = 17 * 0.2 ** len(d)
    assert _angle_deg(est.surface.normal, TRUE_PLANE.normal) < _tilt_bound_deg(fake.truth) + gap
    assert est.surface.distance(fake.truth).mean() < 0.002
    # every constrained run got one constraint with the weight asked for
    assert all(len(c) == 1 and c[0].weight == 0.5 for c in fake.calls)
    assert len(fake.calls) == len(est.rounds)


def test_start_from_gradient_only_run_and_callback():
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    seen = []
    est = _run(fake, body, site="foot", family="plane", callback=lambda r, t: seen.append((r, t)))
    assert fake.calls[0] == ()  # the start run has no surface constraint
    assert est.initial_source == "gradient-only" and est.initial_track is not None
    assert est.status is EstimateStatus.CONVERGED
    assert seen[:60] == [(0, t) for t in range(60)]
    assert seen[60:120] == [(1, t) for t in range(60)]
    assert len(seen) == 60 * (1 + len(est.rounds))
    assert _angle_deg(est.surface.normal, TRUE_PLANE.normal) < _tilt_bound_deg(fake.truth)


def test_max_rounds_is_reported(caplog):
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    with caplog.at_level(logging.WARNING, logger="geotrack.estimate"):
        est = _run(fake, body, site="foot", family="plane", max_rounds=2,
                   initial=Plane([0.3, 0.0, 1.0], 0.35))  # fmt: skip
    assert est.status is EstimateStatus.MAX_ROUNDS and len(est.rounds) == 2
    assert "still decreasing after max_rounds=2" in caplog.text
    assert est.best_round == 2


class LoggingFakeTracker(FakeTracker):
    """FakeTracker whose runs log frame 1 as DEGRADED the way the tracker does, and return
    diagnostics with that status."""

    def __call__(self, *args, **kw):
        from geotrack.tracker import FrameStatus, log_status

        result = super().__call__(*args, **kw)
        issues = ("constraint_unsatisfied",)
        log_status(1, FrameStatus.DEGRADED, issues, ())
        ok = SimpleNamespace(status=FrameStatus.OK, issues=())
        bad = SimpleNamespace(status=FrameStatus.DEGRADED, issues=issues)
        diags = tuple(bad if t == 1 else ok for t in range(len(result.qpos)))
        return SimpleNamespace(qpos=result.qpos, status="degraded", diagnostics=diags)


def test_estimation_runs_log_their_frames_at_debug_and_the_result_once(caplog):
    """The estimation's runs are steps, not results: their frames' statuses go to the debug
    log (one line per run here), the returned run gets one info line, and a track outside
    the estimation warns again."""
    from geotrack.tracker import FrameStatus, log_status

    body = PointBody({"foot": [0, 0, 0]})
    fake = LoggingFakeTracker(body, _on_plane(TRUE_PLANE))
    with caplog.at_level(logging.DEBUG, logger="geotrack"):
        est = _run(fake, body, site="foot", family="plane")
    frames = [r for r in caplog.records if r.getMessage().startswith("frame 1: DEGRADED")]
    assert len(frames) == len(fake.calls) >= 2
    assert all(r.levelno == logging.DEBUG for r in frames)
    (summary,) = [r for r in caplog.records if "the returned run" in r.getMessage()]
    assert summary.levelno == logging.INFO
    assert f"the returned run ({est.best_round}): 1 of 60 frames not OK" in summary.getMessage()
    assert "constraint_unsatisfied 1" in summary.getMessage()
    caplog.clear()
    with caplog.at_level(logging.DEBUG, logger="geotrack"):
        log_status(1, FrameStatus.DEGRADED, ("constraint_unsatisfied",), ())
    assert [r.levelno for r in caplog.records] == [logging.WARNING]


def test_four_ski_sites_share_one_plane():
    offsets = {"tip_l": [0.8, 0.1, 0], "tail_l": [-0.8, 0.1, 0],
               "tip_r": [0.8, -0.1, 0], "tail_r": [-0.8, -0.1, 0]}  # fmt: skip
    slope = Plane([0.0, -0.35, 1.0], 0.0)  # ~19°
    # sites in the slope's plane: rotate the flat offsets onto it
    n = slope.normal
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(n, e1)
    offsets = {k: v[0] * e1 + v[1] * e2 for k, v in offsets.items()}
    body = PointBody(offsets)
    # the body origin slides straight down the slope: each site alone is a line (no plane)
    s = np.linspace(0, 1, 60)[:, None]
    truth = np.outer(np.ones(60), [0, 0, 0]) + s * (0.2 * e1 + 2.0 * e2)
    fake = FakeTracker(body, truth)
    with pytest.raises(DegenerateFitError):
        _run(fake, body, site="tip_l", family="plane", key_poses=truth)
    est = _run(fake, body, site=list(offsets), family="plane")
    assert est.status is EstimateStatus.CONVERGED
    assert all(len(c) == 4 for c in fake.calls[1:])
    assert {c.site for c in fake.calls[1]} == set(offsets)
    union = np.concatenate([body.site_positions(q, list(offsets)) for q in truth])
    assert _angle_deg(est.surface.normal, n) < _tilt_bound_deg(union, n_independent=60)
    assert abs(est.surface.offset - slope.offset) < 6 * 0.001 / np.sqrt(60)


def test_circle_family_constrains_cylinder_and_plane():
    body = PointBody({"grip": [0, 0, 0]})
    th = np.linspace(0.1, 1.3, 60)
    hinge, radius, height = np.array([1.0, 2.0]), 0.75, 1.0
    truth = np.column_stack(
        [hinge[0] + radius * np.cos(th), hinge[1] + radius * np.sin(th), np.full(60, height)]
    )
    fake = FakeTracker(body, truth)
    wrong = Curve(Cylinder([1.1, 2.05, 0.0], [0, 0, 1], 0.7), Plane([0, 0, 1], 1.05))
    est = _run(
        fake, body, site="grip", family="circle", direction=(0, 0, 1), initial=wrong, weight=0.5
    )
    assert est.status is EstimateStatus.CONVERGED
    cons = fake.calls[0]
    assert [type(c.surface) for c in cons] == [Cylinder, Plane]
    assert all(c.site == "grip" for c in cons)
    cyl, plane = est.surface.a, est.surface.b
    np.testing.assert_array_equal(cyl.axis, [0, 0, 1])
    # noise floor of the circle fit with 1 mm noise, 60 points on a 69° arc: radius and
    # hinge std ~1 mm (test_fitting's covariance), height ~0.15 mm
    assert abs(cyl.radius - radius) < 0.005
    assert np.linalg.norm(cyl.point[:2] - hinge) < 0.005
    assert abs(plane.offset - height) < 0.001


def test_key_poses_start():
    body = PointBody({"foot": [0, 0, 0]})
    truth = _on_plane(TRUE_PLANE)
    fake = FakeTracker(body, truth)
    est = _run(fake, body, site="foot", family="plane", key_poses=truth[::15])
    assert est.initial_source == "key_poses"
    assert all(len(c) == 1 for c in fake.calls)  # no gradient-only run
    assert _angle_deg(est.surface.normal, TRUE_PLANE.normal) < _tilt_bound_deg(truth)
    with pytest.raises(DegenerateFitError, match="key_poses: .*at least 3 points; got 2"):
        _run(fake, body, site="foot", family="plane", key_poses=truth[:2], anchor_first=False)
    # the first pose's site position is one more point, but frame 0 is key pose 0 here
    with pytest.raises(DegenerateFitError, match="key_poses: .*collinear or coincident"):
        _run(fake, body, site="foot", family="plane", key_poses=truth[:2])


def test_fits_pass_through_the_known_first_position():
    body = PointBody({"foot": [0, 0, 0]})
    truth = _on_plane(TRUE_PLANE)
    biased = truth.copy()
    biased[1:, 2] += 0.05  # a start run whose trajectory sits 5 cm off the plane after frame 0
    fake = FakeTracker(body, biased)
    first = body.site_positions(truth[0], ["foot"])
    est = _run(fake, body, site="foot", family="plane", direction=TRUE_PLANE.normal)
    free = _run(
        fake, body, site="foot", family="plane", direction=TRUE_PLANE.normal, anchor_first=False
    )
    # the anchor counts as much as the whole trajectory: the offset error is about halved
    assert abs(est.rounds[0].surface.signed_distance(first)[0]) < 0.6 * abs(
        free.rounds[0].surface.signed_distance(first)[0]
    )


def test_a_site_that_does_not_move_is_degenerate(caplog):
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, np.tile([0.1, 0.2, 0.3], (60, 1)), sigma=0.0)
    with caplog.at_level(logging.WARNING, logger="geotrack.estimate"):
        est = _run(fake, body, site="foot", family="plane")
    assert est.status is EstimateStatus.DEGENERATE
    assert est.surface is None and est.rounds == () and est.track is est.initial_track
    assert "gives no plane" in caplog.text


def test_cylinder_family_on_a_planar_arc_is_degenerate():
    """A door handle's arc is flat: it gives a circle, not a free cylinder."""
    body = PointBody({"grip": [0, 0, 0]})
    th = np.linspace(0.1, 1.3, 60)
    truth = np.column_stack([0.75 * np.cos(th), 0.75 * np.sin(th), np.ones(60)])
    fake = FakeTracker(body, truth)
    est = _run(fake, body, site="grip", family="cylinder", direction=(0, 0, 1))
    assert est.status is EstimateStatus.DEGENERATE and est.surface is None
    assert "fit_circle" in est.message


def test_bad_arguments_are_named():
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    with pytest.raises(GeoTrackError, match="family must be one of plane, sphere, cylinder"):
        _run(fake, body, site="foot", family="torus")
    with pytest.raises(GeoTrackError, match=r"unknown site name\(s\) \['hand'\]"):
        _run(fake, body, site="hand", family="plane")
    with pytest.raises(GeoTrackError, match="site must be a site name"):
        _run(fake, body, site=[], family="plane")
    with pytest.raises(GeoTrackError, match="initial must be a Curve\\(Cylinder, Plane\\)"):
        _run(fake, body, site="foot", family="circle", initial=TRUE_PLANE)
    with pytest.raises(GeoTrackError, match="initial must be a Sphere"):
        _run(fake, body, site="foot", family="sphere", initial=TRUE_PLANE)
    with pytest.raises(GeoTrackError, match="max_rounds must be an integer >= 1"):
        _run(fake, body, site="foot", family="plane", max_rounds=0)
    with pytest.raises(GeoTrackError, match="weight must be a positive number"):
        _run(fake, body, site="foot", family="plane", weight=-1)
    with pytest.raises(GeoTrackError, match=r"key_poses must have shape \(K, 3\)"):
        _run(fake, body, site="foot", family="plane", key_poses=np.zeros((4, 7)))
    with pytest.raises(GeoTrackError, match="direction has no meaning for family='sphere'"):
        _run(fake, body, site="foot", family="sphere", direction=(0, 0, 1))
    with pytest.raises(GeoTrackError, match="loss must be one of"):
        _run(fake, body, site="foot", family="plane", initial=TRUE_PLANE, loss="l1")
    assert fake.calls == []  # everything was rejected before tracking


def test_public_function_calls_geotrack_track(monkeypatch):
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    monkeypatch.setattr(geotrack, "track", fake)
    opts = EstimateOptions(method="alternation")
    est = estimate_surface(
        FRAMES, None, body, fake.truth[0], site="foot", family="plane", options=opts
    )
    assert len(fake.calls) == 1 + len(est.rounds)
    # the fake tracker has no diagnostics, so the choice fell back to the distance (and
    # the result says so; the default "newton" needs Newton steps, which it has neither)
    assert est.method == "alternation" and est.criterion == "distance"
    assert isinstance(est.surface, Plane) and not isinstance(est.surface, Sphere)


# -- end to end: the real tracker on the textured arm (tests/geotrack/conftest.py) ----------
def _palm_on_horizontal_plane(arm, n_frames):
    """Arm poses (T, 5) whose palm sweeps an area of the horizontal plane through its
    ARM_Q0 position: yaw 0.4 rad while the reach shrinks and grows by 12 cm, shoulder
    pitch and elbow solved (least squares) to hold the palm's height. Returns (qpos, height)."""
    p0 = arm.site_positions(ARM_Q0, ["palm"])[0]
    s = np.linspace(0, 1, n_frames)
    reach = np.hypot(*p0[:2]) - 0.12 * np.sin(np.pi * s)
    qpos = np.tile(ARM_Q0, (n_frames, 1))
    qpos[:, 0] += 0.4 * np.sin(np.pi / 2 * s)
    x = ARM_Q0[1:3].copy()
    for t in range(n_frames):

        def gap(v, t=t):
            q = qpos[t].copy()
            q[1:3] = v
            p = arm.site_positions(q, ["palm"])[0]
            return [p[2] - p0[2], np.hypot(*p[:2]) - reach[t]]

        x = least_squares(gap, x, xtol=1e-14, ftol=1e-14).x
        qpos[t, 1:3] = x
    return qpos, float(p0[2])


def _palm_on_circle(n_frames):
    """Arm poses (T, 5) turning the shoulder yaw only: the palm runs on a horizontal circle
    around the world z axis (the yaw axis), like a door handle around its hinge."""
    qpos = np.tile(ARM_Q0, (n_frames, 1))
    qpos[:, 0] += 0.5 * np.sin(np.linspace(0, np.pi / 2, n_frames))
    return qpos


def _palms(arm, qpos):
    return np.array([arm.site_positions(q, ["palm"])[0] for q in qpos])


@pytest.mark.slow
def test_estimate_surface_end_to_end_plane(arm, arm_camera):
    qpos, height = _palm_on_horizontal_plane(arm, 30)
    frames = render_clip(arm, arm_camera, qpos)
    truth = _palms(arm, qpos)
    assert np.ptp(truth[:, 2]) < 1e-6  # the clip is what it claims
    opts = EstimateOptions(method="alternation", criterion="distance", weight=0.3)
    est = estimate_surface(frames, arm_camera, arm, qpos[0], site="palm", family="plane",
                           options=opts)  # fmt: skip
    assert est.status is EstimateStatus.CONVERGED and est.initial_source == "gradient-only"
    tilt = _angle_deg(est.surface.normal, np.array([0.0, 0.0, 1.0]))
    height_err = abs(est.surface.signed_distance(truth).mean())  # at the palm's positions
    # Measured 2026-12-12 (30 frames, 160x120, w = 0.3): tilt 1.15°, height error 2.6 mm,
    # converged in 3 rounds from the gradient-only fit (1.17°, 2.6 mm). The tilt is the
    # tracker's slow drift of the palm (wrist roll/pitch of a small hand, ~4 mm mean) which
    # the images do not contradict. Bars: measured + 0.85° / + 2.4 mm for tracker changes.
    assert tilt < 2.0
    assert height_err < 0.005
    # the constrained track is no worse than the gradient-only one
    err = np.linalg.norm(_palms(arm, est.track.qpos) - truth, axis=1).mean()
    err0 = np.linalg.norm(_palms(arm, est.initial_track.qpos) - truth, axis=1).mean()
    assert err < err0 + 0.0005


@pytest.mark.slow
def test_estimate_surface_end_to_end_door_circle(arm, arm_camera):
    qpos = _palm_on_circle(30)
    frames = render_clip(arm, arm_camera, qpos)
    truth = _palms(arm, qpos)
    radius = np.hypot(*truth[0, :2])
    est = estimate_surface(
        frames, arm_camera, arm, qpos[0], site="palm", family="circle", direction=(0, 0, 1),
        options=EstimateOptions(method="alternation", criterion="distance", weight=0.3),
    )  # fmt: skip
    assert est.status is EstimateStatus.CONVERGED
    cyl, plane = est.surface.a, est.surface.b
    # Measured 2026-12-12 (30 frames, 160x120, w = 0.3, a 0.5 rad = 29° arc): the rounds
    # moved the hinge axis from 7.7 to 3.4 mm off the true one and the radius error from
    # 7.4 to 0.9 mm (0.16 %); height error 2.1 mm throughout.
    # Bars: the issue's full-sequence targets where they are looser than measured + margin
    # (radius 2 %, height 5 mm), 15 mm for the axis position (a 29° arc pins it poorly:
    # test_fitting's covariance gives ~3 mm std per mm of noise).
    np.testing.assert_array_equal(cyl.axis, [0, 0, 1])
    assert np.hypot(*cyl.point[:2]) < 0.015
    assert abs(cyl.radius - radius) < 0.02 * radius
    assert abs(plane.offset - truth[0, 2]) < 0.005


@pytest.mark.slow
def test_joint_estimation_end_to_end_door_circle(arm):
    """The default (joint) estimation on the door-like palm circle at 320x240."""
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 320, 240)
    qpos = _palm_on_circle(30)
    frames = render_clip(arm, camera, qpos)
    truth = _palms(arm, qpos)
    radius = np.hypot(*truth[0, :2])
    est = estimate_surface(
        frames, camera, arm, qpos[0], site="palm", family="circle", direction=(0, 0, 1)
    )
    assert est.method == "joint" and est.criterion == "newton"
    assert est.status is EstimateStatus.CONVERGED
    cyl, plane = est.surface.a, est.surface.b
    # Measured 2026-12-15 (30 frames, 320x240, w = 0.3, a 29° arc): the gradient-only start
    # had the hinge axis 1.9 mm off and the radius 1.9 mm short; the first Newton step
    # (round 2, chosen: photometric residuals within 0.05 %, the smallest Newton step)
    # 0.79 mm and 0.76 mm. Re-measured 2026-12-21 (edge margin; plain Gauss-Newton steps,
    # criterion "newton"): the first Newton step after the scan (round 6) is 1.33 mm and
    # 1.33 mm short, and its own Newton step (0.09 mm) ends the iteration; palm 0.31 mm.
    # With the turn scan (2026-12-21) the same: the four turned starts (41-82 mm off)
    # score 1.4-20x worse than the start, and the step is round 10.
    # The circle passes through the known first position exactly.
    # Bars: the first measurement + 2 mm; height to round-off.
    np.testing.assert_array_equal(cyl.axis, [0, 0, 1])
    assert np.hypot(*cyl.point[:2]) < 0.003
    assert abs(cyl.radius - radius) < 0.003
    assert abs(plane.offset - truth[0, 2]) < 1e-9
    assert est.best_round >= 2 and est.rounds[est.best_round - 1].accepted
    # the surface's uncertainty: measured std 0.85 / 1.7 mm (centre), 1.9 mm (radius);
    # the height is fixed by the anchor (std 0)
    std = est.std
    assert set(std) == {"center_1", "center_2", "height", "radius"}
    assert std["height"] < 1e-9
    assert 1e-4 < std["radius"] < 1e-2
    # the constrained track is accurate: measured 0.29 mm mean palm error; bar 0.6 mm
    err = np.linalg.norm(_palms(arm, est.track.qpos) - truth, axis=1).mean()
    assert err < 0.0006


@pytest.mark.slow
def test_the_budget_message_counts_the_scan_runs(arm):
    """max_rounds counts the scan's runs too, and the message says the option's value (it
    said the steps' share of it: "max_rounds=1 runs" for max_rounds=2)."""
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)
    qpos = _palm_on_circle(8)
    opts = EstimateOptions(
        scan=(0.85,), turn_deg=(), max_rounds=2, refine_runs=0, uncertainty=False
    )
    est = estimate_surface(render_clip(arm, camera, qpos), camera, arm, qpos[0], site="palm",
                           family="circle", direction=(0, 0, 1), options=opts)  # fmt: skip
    assert est.status is EstimateStatus.MAX_ROUNDS and len(est.rounds) == 2
    assert est.message.startswith("max_rounds=2 runs, Newton step ")
    assert est.message.endswith("mm; raise max_rounds")
    # at the budget the returned run is the last accepted one (the iteration's current)
    assert est.best_round == max(r.index for r in est.rounds if r.accepted)
    # and its track says the surface has not settled
    assert est.track.status is TrackStatus.DEGRADED
    assert all("surface_unsettled" in d.issues for d in est.track.diagnostics)


@pytest.mark.slow
def test_the_steps_in_both_directions_follow_the_forward_iteration(arm, monkeypatch):
    """``refine_runs``: after the forward iteration, each step tracks the clip forward from
    the first pose and backward from that run's last pose with the same surface; the
    returned run is one of these steps' forward runs; the forward iteration is the same
    with and without them."""
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)
    qpos = _palm_on_circle(12)
    frames = render_clip(arm, camera, qpos)
    calls = []
    real = geotrack.track

    def spy(clip, cam, model, q0, **kw):
        result = real(clip, cam, model, q0, **kw)
        calls.append((np.asarray(clip), np.array(q0), kw["constraints"], result))
        return result

    monkeypatch.setattr(geotrack, "track", spy)
    inputs = dict(site="palm", family="circle", direction=(0, 0, 1))
    base = dict(scan=(), turn_deg=(), uncertainty=False)
    est = estimate_surface(frames, camera, arm, qpos[0], **inputs,
                           options=EstimateOptions(**base))  # fmt: skip
    both = [r.both_directions for r in est.rounds]
    k = both.index(True)
    assert not any(both[:k]) and all(both[k:])  # the steps in both directions come last
    assert est.rounds[est.best_round - 1].both_directions
    assert est.status is EstimateStatus.CONVERGED
    by_track = {id(c[3]): i for i, c in enumerate(calls)}
    for r in est.rounds[k:]:
        i = by_track[id(r.track)]
        clip, q0, cons, _ = calls[i + 1]  # the backward run follows its forward run
        np.testing.assert_array_equal(clip, frames[::-1])
        np.testing.assert_array_equal(q0, r.track.qpos[-1])
        assert [c.surface for c in cons] == [c.surface for c in calls[i][2]]
        np.testing.assert_array_equal(calls[i][1], qpos[0])
    # without them: the forward iteration's rounds, the same surfaces to the bit
    calls.clear()
    fwd = estimate_surface(frames, camera, arm, qpos[0], **inputs,
                           options=EstimateOptions(**base, refine_runs=0))  # fmt: skip
    assert len(fwd.rounds) == k and len(calls) == 1 + k  # and the gradient-only start
    for a, b in zip(fwd.rounds, est.rounds[:k], strict=True):
        np.testing.assert_array_equal(a.surface.a.point, b.surface.a.point)
        assert a.surface.a.radius == b.surface.a.radius
    # at their budget still moving: the status and message say which budget
    one = estimate_surface(frames, camera, arm, qpos[0], **inputs,
                           options=EstimateOptions(**base, refine_runs=1, tol_m=1e-12))  # fmt: skip
    assert (
        one.status is EstimateStatus.MAX_ROUNDS and sum(r.both_directions for r in one.rounds) == 1
    )
    assert one.message.startswith("refine_runs=1 steps in both directions, Newton step ")
    assert one.message.endswith("mm; raise refine_runs")


def _two_views(arm, n_frames):
    """The palm circle of :func:`_palm_on_circle` from the front (``arm_camera``) and from
    the side, 160x120: ((front, side) clips, (cameras), qpos)."""
    front = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)
    side = look_at([1.1, 0.3, 0.35], [0.3, 0.1, 0.0], 160, 120)
    qpos = _palm_on_circle(n_frames)
    return [render_clip(arm, c, qpos) for c in (front, side)], [front, side], qpos


@pytest.mark.slow
def test_joint_estimation_with_two_cameras(arm):
    """Every run tracks both views, and the image terms see both: the side camera observes
    the front one's depth, so the circle is determined far better (its std)."""
    clips, cameras, qpos = _two_views(arm, 12)
    truth = _palms(arm, qpos)
    radius = np.hypot(*truth[0, :2])
    est = estimate_surface(
        clips, cameras, arm, qpos[0], site="palm", family="circle", direction=(0, 0, 1)
    )
    assert est.status is EstimateStatus.CONVERGED
    # the chosen run is the two-camera track with its surface at the estimation weight
    cons = [geotrack.SiteConstraint("palm", s, 0.3) for s in (est.surface.a, est.surface.b)]
    direct = geotrack.track(clips, cameras, arm, qpos[0], constraints=cons)
    np.testing.assert_array_equal(est.track.qpos, direct.qpos)
    cyl, plane = est.surface.a, est.surface.b
    # Measured 2026-12-15 (12 frames, 160x120, a 29° arc): hinge axis 2.2 mm off, radius
    # 1.5 mm long, palm error 1.4 mm; one camera (the front one): 3.6 / 1.6 / 2.1 mm.
    # Re-measured 2026-12-20 with the edge margin (3 px on an arm 12-18 px wide): 5.05 mm,
    # 5.05 mm short, palm 0.91 mm; one camera 3.56 / 0.34 / 1.95 mm: the tracks are better,
    # the two-camera circle worse. With the turn scan (2026-12-21) the two-camera circle is
    # the same; one camera 2.75 / 1.23 / 1.92 mm. Bars: measured + 2 mm; height to
    # round-off (the anchor).
    np.testing.assert_array_equal(cyl.axis, [0, 0, 1])
    assert np.hypot(*cyl.point[:2]) < 0.0071
    assert abs(cyl.radius - radius) < 0.0071
    assert abs(plane.offset - truth[0, 2]) < 1e-9
    err = np.linalg.norm(_palms(arm, est.track.qpos) - truth, axis=1).mean()
    assert err < 0.0029
    # The std against the front camera's alone. Measured 2026-12-15 with the
    # constant-velocity prediction: centre 4.7 / 9.5 mm, radius 10.3 mm; one camera
    # 12.4 / 24.9 / 27.2 mm (0.38x). Holding the last pose gave 1.5 / 2.9 / 3.2 against
    # 14 / 27 / 30 mm (0.11x) for the same circle within 0.4 mm. With the edge margin
    # (2026-12-20): 15.5 / 7.1 / 14.3 mm against 28.1 / 12.9 / 25.7 mm (0.55x); with the
    # turn scan 15.6 / 7.1 / 14.3 against 27.5 / 12.6 / 25.3 mm (0.56x). Bar: 0.7x
    # one camera's (it was half, at 0.38x measured).
    one = estimate_surface(
        clips[0], cameras[0], arm, qpos[0], site="palm", family="circle", direction=(0, 0, 1)
    )
    for key in ("radius", "center_1", "center_2"):
        assert est.std[key] < 0.7 * one.std[key], key


def test_several_cameras_need_matching_clips_in_one_line(arm, arm_camera, monkeypatch):
    calls = []
    monkeypatch.setattr(geotrack, "track", lambda *a, **k: calls.append(a))
    side = look_at([1.1, 0.3, 0.35], [0.3, 0.1, 0.0], 160, 120)
    clip = np.zeros((5, 120, 160, 3), np.uint8)

    def estimate(frames, camera):
        return estimate_surface(frames, camera, arm, ARM_Q0, site="palm", family="circle",
                                direction=(0, 0, 1))  # fmt: skip

    cases = {
        "with 2 cameras frames must be a list of 2 clips, one per camera in the cameras' "
        "order; got 1 clips": ([clip], [arm_camera, side]),
        "with 2 cameras frames must be a list of 2 clips.*got ndarray": (clip, [arm_camera, side]),
        r"different numbers of frames \(5, 4\)": ([clip, clip[:4]], [arm_camera, side]),
        "camera 1 of 2: frames are 80x60": (
            [clip, clip[:, :60, :80]], [arm_camera, side]
        ),
        "camera 1 of 2: frames must be an array.*tracked many times.*generator": (
            [clip, (f for f in clip)], [arm_camera, side]
        ),
        "camera must be a geotrack.Camera or a non-empty list": ([], []),
        "camera 1 of 2: camera must be a geotrack.Camera": ([clip, clip], [arm_camera, "cam"]),
    }  # fmt: skip
    for pattern, (frames, camera) in cases.items():
        with pytest.raises(GeoTrackError, match=pattern) as info:
            estimate(frames, camera)
        assert "\n" not in str(info.value)
    assert calls == []  # every one before any tracking


def test_options_are_checked():
    with pytest.raises(GeoTrackError, match="method must be one of joint, alternation"):
        EstimateOptions(method="em")
    with pytest.raises(GeoTrackError, match="criterion must be one of newton, photometric, dis"):
        EstimateOptions(criterion="l2")
    with pytest.raises(GeoTrackError, match="line_search must be True or False"):
        EstimateOptions(line_search=1)
    with pytest.raises(GeoTrackError, match="anchor must be a number >= 0"):
        EstimateOptions(anchor=-1)
    with pytest.raises(GeoTrackError, match="photometric_tie must be in"):
        EstimateOptions(photometric_tie=2.0)
    with pytest.raises(GeoTrackError, match="tracker must be TrackerOptions"):
        EstimateOptions(tracker={"iterations": 2})
    for turn in ((0.0,), (90,), ("4",)):
        with pytest.raises(GeoTrackError, match="turn_deg must be angles in degrees"):
            EstimateOptions(turn_deg=turn)
    for most in (0.5, float("inf"), True):
        with pytest.raises(GeoTrackError, match="secant_max must be a number >= 1"):
            EstimateOptions(secant_max=most)
    body = PointBody({"foot": [0, 0, 0]})
    fake = FakeTracker(body, _on_plane(TRUE_PLANE))
    with pytest.raises(GeoTrackError, match="options must be EstimateOptions"):
        _estimate(fake, FRAMES, None, body, fake.truth[0], site="foot", family="plane",
                  options={"weight": 1.0})  # fmt: skip


def _round(index, photometric, newton, distance):
    return EstimateRound(index, None, distance, distance, np.nan, None, photometric, newton)


def test_the_photometric_criterion_defers_to_the_newton_step_within_its_tie():
    opts = EstimateOptions(criterion="photometric")  # tie 0.5 %
    rounds = [
        _round(1, 1.000, 3e-3, 1e-4),
        _round(2, 1.003, 1e-4, 2e-4),  # within 0.5 % of the lowest, most stationary
        _round(3, 1.020, 1e-5, 1e-5),  # clearly worse photometrically
    ]
    assert _choose(rounds, opts).index == 2
    assert _choose(rounds, EstimateOptions(criterion="photometric", photometric_tie=0.0)).index == 1
    assert _choose(rounds, EstimateOptions(criterion="distance")).index == 3
    # rounds without diagnostics (NaN) fall back to the distance
    nan = [_round(1, np.nan, np.nan, 2e-4), _round(2, np.nan, np.nan, 1e-4)]
    assert _choose(nan, opts).index == 2


def test_photometric_criterion_counts_lost_frames_as_the_worst():
    diag = [SimpleNamespace(residual=r) for r in (0.0, 0.01, np.nan, 0.03)]
    value = photometric_criterion(SimpleNamespace(diagnostics=diag))
    assert value == pytest.approx((0.01**2 + 0.03**2 + 0.03**2) / 3)


def test_the_newton_criterion_takes_the_most_stationary_run():
    rounds = [
        _round(1, 1.000, 3e-3, 1e-4),  # the lowest photometric residual
        _round(2, 1.020, 1e-4, 2e-4),  # the smallest Newton step
        _round(3, 1.003, np.nan, 1e-5),  # a trial without one (a scan run)
    ]
    assert _choose(rounds, EstimateOptions()).index == 2  # "newton", the default
    # without Newton steps (the alternation) it chooses as "photometric"
    nan = [_round(1, 1.0, np.nan, 2e-4), _round(2, 1.1, np.nan, 1e-4)]
    assert _choose(nan, EstimateOptions()).index == 1


def test_the_newton_criterion_takes_the_last_run_at_the_budget():
    """Runs that end at max_rounds still moving: the smallest step lies back on the path,
    the last accepted run is the furthest along."""
    rounds = [
        _round(1, 1.000, np.nan, 1e-4),  # the start (a scan run, no step)
        _round(2, 1.010, 1e-3, 2e-4),  # the smallest Newton step, early on the path
        _round(3, 1.005, 2e-3, 1e-4),
        _round(4, 1.001, 3e-3, 1e-4),  # the last accepted run
        dataclasses.replace(_round(5, 1.002, 9e-4, 1e-4), accepted=False),  # a trial
    ]
    assert _choose(rounds, EstimateOptions(), EstimateStatus.MAX_ROUNDS).index == 4
    assert _choose(rounds, EstimateOptions(), EstimateStatus.CONVERGED).index == 5
    assert _choose(rounds, EstimateOptions()).index == 5
    # the other criteria do not look at the status
    photometric = EstimateOptions(criterion="photometric", photometric_tie=0.0)
    assert _choose(rounds, photometric, EstimateStatus.MAX_ROUNDS).index == 1


def _pulled(pulls, status=None):
    """A TrackResult whose frames have the image pulls ``pulls`` (pixels); all OK, or
    ``status`` for the last frame."""
    from geotrack.tracker import FrameDiagnostics, FrameStatus, track_result

    diags = [
        FrameDiagnostics(1, 0.01, 100, 1e-4, FrameStatus.OK, 0.0, image_pull_off_px=p)
        for p in pulls
    ]
    if status is not None:
        diags[-1] = dataclasses.replace(diags[-1], status=status, issues=("photometric",))
    return track_result(np.zeros((len(pulls), 3)), diags)


def test_review_degrades_every_frame_when_the_image_disputes_the_surface(caplog):
    from geotrack.tracker import ISSUES, FrameStatus, TrackStatus

    assert ISSUES["surface_disputed"][0] is FrameStatus.DEGRADED
    est = SurfaceEstimate(None, None, (), EstimateStatus.CONVERGED, 0, "initial", None, "",
                          dispute_px=0.2)  # fmt: skip
    # 3 of 20 frames (15 %, more than DISPUTE_SHARE) pulled harder than 0.2 px
    pulls = [np.nan] + [0.05] * 16 + [0.3] * 3
    with caplog.at_level(logging.WARNING, logger="geotrack.estimate"):
        reviewed = est.review(_pulled(pulls))
    assert reviewed.status is TrackStatus.DEGRADED
    assert all(d.status is FrameStatus.DEGRADED for d in reviewed.diagnostics)
    assert all(d.issues == ("surface_disputed",) for d in reviewed.diagnostics)
    assert image_pull(_pulled(pulls)) == pytest.approx(0.3)  # the 0.9 quantile of 19 pulls
    assert "off it by 0.3 px or more" in caplog.text and "surface_disputed" in caplog.text
    # a LOST frame stays LOST, with the dispute added to its issues
    lost = est.review(_pulled(pulls, status=FrameStatus.LOST)).diagnostics[-1]
    assert lost.status is FrameStatus.LOST and lost.issues == ("photometric", "surface_disputed")


def test_review_degrades_every_frame_when_the_estimation_stopped_at_its_budget(caplog):
    from geotrack.tracker import ISSUES, FrameStatus, TrackStatus

    assert ISSUES["surface_unsettled"][0] is FrameStatus.DEGRADED
    est = SurfaceEstimate(None, None, (), EstimateStatus.MAX_ROUNDS, 0, "initial", None,
                          "max_rounds=40 runs, Newton step 1.6 mm; raise max_rounds",
                          dispute_px=0.2)  # fmt: skip
    with caplog.at_level(logging.WARNING, logger="geotrack.estimate"):
        reviewed = est.review(_pulled([np.nan] + [0.05] * 19))  # the image agrees
    assert reviewed.status is TrackStatus.DEGRADED
    assert all(d.issues == ("surface_unsettled",) for d in reviewed.diagnostics)
    assert "still moving (max_rounds=40 runs" in caplog.text and "surface_unsettled" in caplog.text
    # both doubts at once: both issues, the budget's first
    both = est.review(_pulled([np.nan] + [0.3] * 19)).diagnostics
    assert all(d.issues == ("surface_unsettled", "surface_disputed") for d in both)
    # a converged or degenerate estimate is not unsettled
    for status in (EstimateStatus.CONVERGED, EstimateStatus.DEGENERATE):
        track = _pulled([np.nan] + [0.05] * 19)
        assert dataclasses.replace(est, status=status).review(track) is track
    # a track without diagnostics has nothing to mark
    bare = SimpleNamespace(qpos=np.zeros((3, 3)), status="ok", diagnostics=())
    assert est.review(bare) is bare


def test_review_leaves_an_undisputed_track_as_it_is():
    est = SurfaceEstimate(None, None, (), EstimateStatus.CONVERGED, 0, "initial", None, "",
                          dispute_px=0.2)  # fmt: skip
    for pulls in (
        [np.nan] + [0.05] * 17 + [0.3] * 2,  # 2 of 20 = DISPUTE_SHARE, not more
        [np.nan] * 20,  # no constraint rows: no pull measured, nothing to dispute
        [0.19] * 20,  # below the threshold everywhere
    ):
        track = _pulled(pulls)
        assert est.review(track) is track
    assert image_pull(_pulled([np.nan] + [0.05] * 17 + [0.3] * 2)) == pytest.approx(0.1)
    assert np.isnan(image_pull(_pulled([np.nan] * 20)))
    assert DISPUTE_SHARE == 0.1
    never = SurfaceEstimate(None, None, (), EstimateStatus.CONVERGED, 0, "initial", None, "",
                            dispute_px=math.inf)  # fmt: skip
    track = _pulled([5.0] * 20)
    assert never.review(track) is track
    # a surface the first pose fixes (zero covariance) was not estimated: never disputed
    fixed = dataclasses.replace(est, parameters=("offset",), covariance=np.zeros((1, 1)))
    assert fixed.review(track) is track
    free = dataclasses.replace(fixed, covariance=np.full((1, 1), 1e-6))
    assert free.review(track).status.name == "DEGRADED"
    with pytest.raises(GeoTrackError, match="dispute_px must be a positive number"):
        EstimateOptions(dispute_px=0.0)
    assert EstimateOptions(dispute_px=math.inf).dispute_px == math.inf


def test_review_counts_only_the_estimated_surfaces_own_sites():
    """A foot held as a fixed point that the image pulls hard says nothing about the
    grip's estimated circle: only the estimate's sites count."""
    from geotrack.tracker import FrameDiagnostics, FrameStatus, track_result

    def frame(grip, foot):
        by_site = tuple((s, v) for s, v in (("grip", grip), ("foot", foot)) if v is not None)
        total = max((v for _, v in by_site), default=np.nan)
        return FrameDiagnostics(
            1, 0.01, 100, 1e-4, FrameStatus.OK, 0.0,
            image_pull_off_px=total, image_pull_off_by_site=by_site,
        )  # fmt: skip

    diags = [frame(None, None)] + [frame(0.05, 0.8)] * 18 + [frame(None, 0.9)]
    track = track_result(np.zeros((20, 3)), diags)
    assert image_pull(track) == pytest.approx(0.8)
    assert image_pull(track, ["grip"]) == pytest.approx(0.05)  # the last frame has no grip
    assert image_pull(track, ["foot", "grip"]) == pytest.approx(0.8)
    assert np.isnan(image_pull(track, ["hand"]))
    est = SurfaceEstimate(None, None, (), EstimateStatus.CONVERGED, 0, "initial", None, "",
                          dispute_px=0.3, sites=("grip",))  # fmt: skip
    assert est.review(track) is track
    everyone = dataclasses.replace(est, sites=())
    assert everyone.review(track).status.name == "DEGRADED"
    # diagnostics without per-site pulls fall back to the largest
    assert image_pull(_pulled([np.nan] + [0.4] * 19), ["grip"]) == pytest.approx(0.4)


@pytest.mark.slow
def test_the_image_disputes_a_wrong_circle_and_not_the_true_one(arm):
    """The review on a scene it was not chosen on (the threshold comes from the door): the
    palm circle of the joint test at 320x240, tracked at weight 1 with the true circle and
    with one whose hinge is 40 mm off (through the same first palm position)."""
    from geotrack.tracker import FrameStatus, TrackStatus

    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 320, 240)
    qpos = _palm_on_circle(30)
    frames = render_clip(arm, camera, qpos)
    p0 = _palms(arm, qpos)[0]
    review = SurfaceEstimate(None, None, (), EstimateStatus.CONVERGED, 0, "initial", None, "",
                             dispute_px=EstimateOptions().dispute_px).review  # fmt: skip
    pulls = {}
    for off in (0.0, 0.04):
        centre = np.array([0.0, off, 0.0])
        circle = Curve(Cylinder(centre, [0, 0, 1], np.hypot(*(p0[:2] - centre[:2]))),
                       Plane([0, 0, 1], p0[2]))  # fmt: skip
        cons = [geotrack.SiteConstraint("palm", s, 1.0) for s in (circle.a, circle.b)]
        track = geotrack.track(frames, camera, arm, qpos[0], constraints=cons)
        pulls[off] = image_pull(track)
        # one constrained site: its own pull is the total, frame by frame
        for d in track.diagnostics[1:]:
            assert d.image_pull_off_by_site == (("palm", d.image_pull_off_px),)
        assert image_pull(track, ["palm"]) == pulls[off]
        reviewed = review(track)
        if off == 0.0:
            assert reviewed is track
        else:
            assert reviewed.status is TrackStatus.DEGRADED
            assert all("surface_disputed" in d.issues for d in reviewed.diagnostics)
            assert all(d.status is not FrameStatus.OK for d in reviewed.diagnostics)
    # Measured 2026-12-21: pull off the circle 0.048 px with the true circle, 0.87 px with
    # the hinge 40 mm off (palm 0.24 and 16.5 mm mean). Bars: 2x the first, 0.6x the second.
    assert pulls[0.0] < 0.1
    assert pulls[0.04] > 0.5


def test_the_turn_scan_turns_the_start_about_the_known_first_site():
    """The turned candidates pass through the first site, keep their size and (a circle)
    their plane, and move the axis sideways by radius x angle."""
    p0 = np.array([0.4, 0.3, 1.0])
    circle = Curve(Cylinder([0, 0, 0], [0, 0, 1], 0.5), Plane.through(p0, [0, 0, 1]))
    (axis,) = _turn_axes(circle, p0)
    turned = _turned(circle, p0, axis, math.radians(8))
    assert turned.distance(p0[None])[0] < 1e-12
    assert turned.a.radius == circle.a.radius
    np.testing.assert_allclose(turned.a.axis, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(turned.b.normal, [0, 0, 1], atol=1e-12)
    assert abs(turned.b.offset - 1.0) < 1e-12
    moved = np.linalg.norm(turned.a.point[:2] - circle.a.point[:2])
    assert abs(moved - 2 * 0.5 * math.sin(math.radians(4))) < 1e-12
    sphere = Sphere([0, 0, 0], 0.5)
    q = np.array([0.0, 0.3, 0.4])
    axes = _turn_axes(sphere, q)
    assert len(axes) == 2 and abs(axes[0] @ axes[1]) < 1e-12
    for u in axes:
        assert abs(u @ q) < 1e-12  # in the tangent plane at q
        s = _turned(sphere, q, u, math.radians(-4))
        assert abs(s.signed_distance(q[None])[0]) < 1e-12 and s.radius == 0.5
    plane = _turned(Plane.through(p0, [0, 0, 1]), p0, np.array([1.0, 0, 0]), 0.1)
    assert abs(plane.signed_distance(p0[None])[0]) < 1e-12


@pytest.mark.parametrize(
    ("prior", "match"),
    [
        (geotrack.SurfacePrior(("tip",), "point"), "section 3 estimates the families"),
        (("tip", "sphere"), "must be a geotrack.SurfacePrior"),
    ],
)
def test_estimate_surfaces_refuses_what_it_cannot_estimate(prior, match):
    # checked before any tracking: no frames, camera or model are needed
    with pytest.raises(GeoTrackError, match=match):
        geotrack.estimate_surfaces(None, None, None, None, [prior])


def test_surface_constraints_hold_a_circle_as_its_two_surfaces_at_the_priors_weight():
    circle = Curve(Cylinder([0, 0, 0], [0, 0, 1], 0.5), Plane([0, 0, 1], 1.0))
    est = SimpleNamespace(surface=circle)
    none = SimpleNamespace(surface=None)
    priors = (
        geotrack.SurfacePrior(("a", "b"), "circle", (0, 0, 1), weight=2.0),
        geotrack.SurfacePrior(("c",), "plane"),
    )
    cons = geotrack.surface_constraints((est, none), priors, weight_scale=0.5)
    assert [(c.site, type(c.surface).__name__, c.weight) for c in cons] == [
        ("a", "Cylinder", 1.0),
        ("a", "Plane", 1.0),
        ("b", "Cylinder", 1.0),
        ("b", "Plane", 1.0),
    ]
