"""The joint estimation's pieces (geotrack.joint_estimate) against closed forms.

A point body whose qpos is its position (3 dofs, site Jacobian = identity) and per-frame
image normal matrices given directly make the block-arrow problem small enough to solve
densely: the Schur-complement step must equal the surface part of that solve, and the
outer iteration must find the minimum of the profile objective. The real tracker is used in
test_estimate.py (end to end, marked slow).
"""

from types import SimpleNamespace

import numpy as np
import pytest

import geotrack
from geotrack import Curve, Cylinder, GeoTrackError, Plane, Sphere
from geotrack.joint_estimate import (
    JointTerms,
    _pixel_normals,
    anchor_projection,
    chart_for,
    image_information,
    joint_terms,
    newton_length,
    secant_step,
    solve_joint,
)
from tests.geotrack.conftest import ARM_Q0, look_at, render_clip


class PointModel:
    """qpos (3,) = the body origin; one site at the origin; no joint limits."""

    n_dofs = 3

    def site_positions(self, q, sites):
        return np.tile(np.asarray(q, float), (len(sites), 1))

    def site_jacobians(self, q, sites):
        return self.site_positions(q, sites), np.tile(np.eye(3), (len(sites), 1, 1))


def _diag():
    return SimpleNamespace(active_limits=(), status=None)


SURFACES = {
    "plane": (Plane([0.2, -0.1, 1.0], 0.4), None),
    "plane-known": (Plane([0.0, 0.0, 1.0], 0.4), (0.0, 0.0, 1.0)),
    "sphere": (Sphere([0.1, 0.2, 0.3], 0.7), None),
    "cylinder": (Cylinder([0.1, 0.2, 0.0], [0.1, 0.0, 1.0], 0.5), None),
    "circle": (Curve(Cylinder([0.1, 0.2, 0.0], [0, 0, 1], 0.5), Plane([0, 0, 1], 1.0)), (0, 0, 1)),
    "circle-free": (
        Curve(Cylinder([0.1, 0.2, 1], [0.1, 0, 1], 0.5), Plane.through([0.1, 0.2, 1], [0.1, 0, 1])),
        None,
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", list(SURFACES))
def test_chart_is_centred_on_the_surface_and_differentiates(name):
    surface, direction = SURFACES[name]
    family = name.split("-")[0]
    chart = chart_for(surface, family, direction)
    rng = np.random.default_rng(0)
    p = rng.normal(0, 0.5, (7, 3))
    # x = 0 is the reference surface: same signed distances
    parts = (surface.a, surface.b) if isinstance(surface, Curve) else (surface,)
    ref = np.stack([s.signed_distance(p) for s in parts], 1)
    np.testing.assert_allclose(chart.residuals(p, np.zeros(chart.k)), ref, atol=1e-12)
    # the Jacobian predicts a small step to first order
    x = rng.normal(0, 1e-3, chart.k)
    lin = chart.residuals(p, np.zeros(chart.k)) + chart.jacobian(p, np.zeros(chart.k)) @ x
    np.testing.assert_allclose(chart.residuals(p, x), lin, atol=1e-5)
    assert len(chart.names) == chart.k
    known = {"plane": 1, "circle": 4}
    free = {"plane": 3, "sphere": 4, "cylinder": 5, "circle": 6}
    assert chart.k == (known[family] if direction is not None else free[family])


def test_anchor_projection_zeroes_the_rows_and_spans_the_rest():
    rng = np.random.default_rng(1)
    E0, e0 = rng.normal(size=(2, 4)), rng.normal(size=2)
    d, Z = anchor_projection(E0, e0)
    np.testing.assert_allclose(e0 + E0 @ d, 0, atol=1e-12)
    assert Z.shape == (4, 2)
    np.testing.assert_allclose(E0 @ Z, 0, atol=1e-12)
    np.testing.assert_allclose(Z.T @ Z, np.eye(2), atol=1e-12)
    # rows that fix every parameter leave no direction
    _, Z = anchor_projection(rng.normal(size=(4, 3)), rng.normal(size=4))
    assert Z.shape == (3, 0)


def _problem(T=12, seed=2):
    """A plane z = d with unknown d; each frame's image says the point is at b_t with
    information M_t (3x3 SPD, normalised to trace 1); the constrained poses at surface d are
    the minimisers of ½(q − b)ᵀM(q − b) + ½w²(q_z − d)²."""
    rng = np.random.default_rng(seed)
    b = rng.normal(0, 0.1, (T, 3))
    b[:, 2] = 0.5 + rng.normal(0, 0.002, T)  # the image puts the point near z = 0.5
    Ms = []
    for _ in range(T):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        M = R @ np.diag(rng.uniform(0.05, 1.0, 3)) @ R.T
        Ms.append(M / np.trace(M))
    return b, np.array(Ms)


def _constrained_track(b, Ms, d, w):
    n = np.array([0.0, 0.0, 1.0])
    qs = [np.linalg.solve(M + w**2 * np.outer(n, n), M @ bt + w**2 * d * n) for bt, M in zip(b, Ms)]
    return SimpleNamespace(qpos=np.array(qs), diagnostics=[_diag()] * len(b))


def test_schur_step_is_the_surface_part_of_the_dense_block_arrow_solve():
    b, Ms = _problem()
    w, T = 0.3, len(b)
    model = PointModel()
    chart = chart_for(Plane([0, 0, 1], 0.45), "plane", (0, 0, 1))
    track = _constrained_track(b, Ms, 0.45, w)
    q0 = track.qpos[0]
    terms = joint_terms(chart, np.zeros(1), model, q0, track, ["s"], Ms, w, anchor=0.0,
                        damping=0.0)  # fmt: skip
    # dense Gauss–Newton on (q_1..q_{T-1}, d) of Σ ½(q−b)ᵀM(q−b) + ½w²(q_z − d)², linearised
    # at the constrained track (exact here: the problem is quadratic)
    n = 3 * (T - 1) + 1
    H, g = np.zeros((n, n)), np.zeros(n)
    for i, t in enumerate(range(1, T)):
        sl = slice(3 * i, 3 * i + 3)
        q = track.qpos[t]
        H[sl, sl] += Ms[t]
        g[sl] += Ms[t] @ (q - b[t])
        c = np.zeros(n)
        c[3 * i + 2], c[-1] = 1.0, -1.0
        H += w**2 * np.outer(c, c)
        g += w**2 * c * (q[2] - 0.45)
    step = -np.linalg.solve(H, g)
    np.testing.assert_allclose(terms.newton, step[-1:], rtol=1e-8, atol=1e-12)
    # the profile's minimum is the plane the frames' information-weighted evidence gives
    d_star = 0.45 + step[-1]
    np.testing.assert_allclose(terms.schur[0, 0], H[-1, -1] - H[-1, :-1] @ np.linalg.solve(
        H[:-1, :-1], H[:-1, -1]), rtol=1e-8)  # fmt: skip
    assert abs(d_star - 0.5) < 0.003  # the evidence is z = 0.5 ± 2 mm
    # the alternation's step (same gradient, curvature w² per frame: poses held) is shorter
    # by the factor S / (w² (T − 1)) < 1
    alternation = -terms.gradient[0] / (w**2 * (T - 1))
    ratio = terms.schur[0, 0] / (w**2 * (T - 1))
    assert 0 < ratio < 1
    np.testing.assert_allclose(alternation, ratio * step[-1], rtol=1e-8)
    # a step of a few mm in metres
    assert newton_length(chart, terms.newton, 1.0) == pytest.approx(abs(step[-1]))


@pytest.mark.parametrize("line_search", [True, False])
def test_outer_iteration_finds_the_profile_minimum(line_search):
    """solve_joint converges to the profile objective's minimum: with the exact profile as
    the line search's merit, and with plain Gauss–Newton steps (the merit unused)."""
    b, Ms = _problem(T=20, seed=3)
    w = 0.3
    model = PointModel()
    start = Plane([0, 0, 1], 0.42)  # 8 cm off the evidence
    chart = chart_for(start, "plane", (0, 0, 1))
    q0 = np.array([0.0, 0.0, 0.5])

    def profile(track):
        d = track.d
        return sum(
            0.5 * (q - bt) @ M @ (q - bt) + 0.5 * w**2 * (q[2] - d) ** 2
            for q, bt, M in zip(track.qpos[1:], b[1:], Ms[1:], strict=True)
        )

    def evaluate(x):
        d = chart.surface(x).offset
        track = _constrained_track(b, Ms, d, w)
        track.d = d
        terms = joint_terms(chart, x, model, q0, track, ["s"], Ms, w, anchor=0.0, damping=0.0)
        return track, terms

    evals, why = solve_joint(evaluate, chart, profile, extent_m=1.0, max_runs=30, tol_m=1e-6,
                             max_step_m=0.05, rtol=0.0, line_search=line_search)  # fmt: skip
    best = min(evals, key=lambda e: profile(e.track))
    # closed-form minimum of the profile: Σ_t (d − b_z)/(w⁻² + σ_t²) = 0 with σ² = (M⁻¹)_zz
    s2 = np.array([np.linalg.inv(M)[2, 2] for M in Ms[1:]])
    wts = 1 / (w**-2 + s2)
    d_star = np.sum(wts * b[1:, 2]) / np.sum(wts)
    assert abs(best.surface.offset - d_star) < 1e-5
    assert why.startswith("converged") and len(evals) < 30
    assert evals[0].accepted and best.accepted
    if not line_search:  # every run is a step; the last one is the stationary point
        assert all(e.accepted for e in evals)
        assert evals[-1].step < 1e-6 and abs(evals[-1].surface.offset - d_star) < 1e-5


def test_a_backward_run_cancels_a_lag_that_changes_sign_with_time():
    """``joint_terms(more=...)`` averages the runs' frame sums. A tracker that lags its
    motion sees the point at b_t + l_t forward and at b_t − l_t with the clip reversed
    (the motion, so the lag, changes sign): the mean's stationary point is the unbiased
    evidence's, the forward run's alone is off by the lag. The same run twice is one."""
    b, Ms = _problem(T=20, seed=3)
    w = 0.3
    model = PointModel()
    chart = chart_for(Plane([0, 0, 1], 0.5), "plane", (0, 0, 1))
    lag = np.zeros_like(b)
    lag[:, 2] = 0.004 * np.sin(np.linspace(0, np.pi, len(b)))  # 4 mm at its largest
    fwd = _constrained_track(b + lag, Ms, 0.5, w)
    bwd = _constrained_track(b - lag, Ms, 0.5, w)
    q0 = np.array([0.0, 0.0, 0.5])

    def terms(track, more=()):
        return joint_terms(chart, np.zeros(1), model, q0, track, ["s"], Ms, w, anchor=0.0,
                           damping=0.0, more=more)  # fmt: skip

    # the profile's minimum for evidence z (closed form, as above); quadratic problem, so
    # one Newton step from the run's surface lands on it
    wts = 1 / (w**-2 + np.array([np.linalg.inv(M)[2, 2] for M in Ms[1:]]))

    def d_star(z):
        return np.sum(wts * z[1:]) / np.sum(wts)

    one, both = terms(fwd), terms(fwd, more=((bwd, Ms),))
    assert abs(d_star(b[:, 2] + lag[:, 2]) - d_star(b[:, 2])) > 0.002  # the lag matters
    np.testing.assert_allclose(0.5 + one.newton[0], d_star(b[:, 2] + lag[:, 2]), atol=1e-12)
    np.testing.assert_allclose(0.5 + both.newton[0], d_star(b[:, 2]), atol=1e-12)
    twice = terms(fwd, more=((fwd, Ms),))
    for field in ("gradient", "schur", "newton", "chi2", "dof", "n_frames"):
        np.testing.assert_allclose(getattr(twice, field), getattr(one, field), rtol=1e-12)


def _short_steps(chart, target, beta):
    """evaluate(x) whose Newton step covers only ``beta`` of the way to ``target`` (the
    tracked poses absorbing part of each move, as on the door-full scene)."""
    k = chart.k

    def evaluate(x):
        newton = beta * (np.asarray(target) - x)
        return SimpleNamespace(), JointTerms(np.zeros(k), np.eye(k), newton, np.eye(k), 0.0, 1, 1)

    return evaluate


def test_the_secant_lengthens_steps_that_fall_short():
    """Newton steps that cover a tenth of the way: plain steps are still 3.8 mm short after
    30 runs; the secant measures the shortfall from two runs and lands on the target."""
    chart = chart_for(Plane([0, 0, 1], 0.5), "plane", (0, 0, 1))
    target = np.array([0.08])
    kw = dict(extent_m=1.0, max_runs=30, tol_m=1e-5, max_step_m=0.1)
    evaluate = _short_steps(chart, target, 0.1)
    plain, why = solve_joint(evaluate, chart, None, **kw)
    assert why.startswith("max_rounds") and len(plain) == 30
    assert abs(plain[-1].x[0] - 0.08) == pytest.approx(0.08 * 0.9**29)
    fast, why = solve_joint(evaluate, chart, None, secant_max=20.0, **kw)
    assert why.startswith("converged") and len(fast) == 3  # start, a plain step, the secant
    assert fast[-1].x[0] == pytest.approx(0.08, abs=1e-9)
    # at most secant_max times the Newton step: 4x from 7.2 mm left is 2.9 mm, not 7.2
    capped, _ = solve_joint(evaluate, chart, None, secant_max=4.0, **kw)
    assert capped[2].x[0] - capped[1].x[0] == pytest.approx(4 * 0.1 * (0.08 - 0.008))


def test_the_secant_only_lengthens_along_an_agreed_direction():
    """The step is lengthened only along the last move, only when the new Newton step
    points on along it and shrank: an overshoot or a turn gets the plain step."""
    chart = chart_for(Sphere([0, 0, 0], 0.5), "sphere")
    ev = lambda x, d: SimpleNamespace(  # noqa: E731
        x=np.asarray(x, float), terms=SimpleNamespace(newton=np.asarray(d, float))
    )
    prev = ev([0, 0, 0, 0], [0.01, 0, 0, 0])
    # moved 10 mm along x, Newton step 9 mm on along x and 1 mm along y: β = 0.1, 4x capped
    step = secant_step(chart, prev, ev([0.01, 0, 0, 0], [0.009, 0.001, 0, 0]), 1.0, 4.0)
    np.testing.assert_allclose(step, [0.036, 0.001, 0, 0])
    for d in ([-0.004, 0, 0, 0], [0.001, 0.01, 0, 0], [0.012, 0, 0, 0]):  # back, turned, grew
        cur = ev([0.01, 0, 0, 0], d)
        np.testing.assert_array_equal(secant_step(chart, prev, cur, 1.0, 4.0), d)


def test_image_information_stacks_the_views_rows(arm, arm_camera):
    """Several cameras: M = Σ_v A_vᵀA_v / Σ_v ‖A_v‖²_F, as the tracker stacks the views."""
    side = look_at([1.1, 0.3, 0.35], [0.3, 0.1, 0.0], 160, 120)
    qpos = np.stack([ARM_Q0, ARM_Q0 + 0.05])
    front, right = render_clip(arm, arm_camera, qpos), render_clip(arm, side, qpos)
    opts = geotrack.TrackerOptions()
    one = image_information(front, arm_camera, arm, qpos, opts)
    two = image_information([front, right], [arm_camera, side], arm, qpos, opts)
    raw = _pixel_normals(front, arm_camera, arm, qpos, opts) + _pixel_normals(
        right, side, arm, qpos, opts
    )
    for t in range(len(qpos)):
        np.testing.assert_allclose(two[t], raw[t] / np.trace(raw[t]), rtol=1e-12)
        assert np.trace(one[t]) == pytest.approx(1) and np.trace(two[t]) == pytest.approx(1)
    # the side view adds what the front one hardly sees: the rank-deficient directions of
    # one view are better conditioned with two
    assert np.linalg.cond(two[0]) < np.linalg.cond(one[0])
    # one view given twice is that view
    twice = image_information((front, front), (arm_camera, arm_camera), arm, qpos, opts)
    np.testing.assert_allclose(twice, one, rtol=1e-12, atol=1e-15)
    with pytest.raises(GeoTrackError, match="with 2 cameras frames must be a list of 2 clips"):
        image_information([front], [arm_camera, side], arm, qpos, opts)
