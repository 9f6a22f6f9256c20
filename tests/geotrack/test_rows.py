"""Rows of eq. (9): G of eq. (2), pixel rows of eq. (4), constraint rows of eq. (8)."""

import numpy as np
import pytest

import geotrack
from geotrack.fusion import normal_equations, pixel_block_scale, solve_stacked
from geotrack.gradients import level_camera, pyramid, sample, spatial_gradients
from geotrack.rows import constraint_rows, gradient_vectors, pixel_normal_equations, pixel_rows
from tests.geotrack.conftest import ARM_Q0, look_at


def _image_fn(uv):
    """A smooth analytic brightness E(u, v) and its gradient, for exact derivatives."""
    u, v = uv[:, 0], uv[:, 1]
    e = np.sin(0.21 * u + 0.1) * np.cos(0.17 * v) + 0.3 * np.sin(0.05 * u * v / 10)
    ex = 0.21 * np.cos(0.21 * u + 0.1) * np.cos(0.17 * v) + 0.3 * np.cos(0.005 * u * v) * 0.005 * v
    ey = -0.17 * np.sin(0.21 * u + 0.1) * np.sin(0.17 * v) + 0.3 * np.cos(0.005 * u * v) * 0.005 * u
    return e, ex, ey


@pytest.fixture
def cam():
    c = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)
    K = c.K.copy()
    K[0, 0] *= 1.1  # fx != fy and an off-centre principal point exercise the general form
    K[0, 2] += 3.0
    return geotrack.Camera(K, c.R, c.t, c.width, c.height)


def test_gradient_vector_is_derivative_of_brightness_under_projection(cam):
    rng = np.random.default_rng(1234)
    pc = np.column_stack([rng.uniform(-0.2, 0.2, (20, 2)), rng.uniform(0.5, 1.5, 20)])
    _, ex, ey = _image_fn(cam.project_camera(pc))
    G = gradient_vectors(cam, pc, ex, ey)
    eps = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        fd = (
            _image_fn(cam.project_camera(pc + d))[0] - _image_fn(cam.project_camera(pc - d))[0]
        ) / (2 * eps)
        np.testing.assert_allclose(G[:, k], fd, rtol=1e-6, atol=1e-8)


def test_pixel_rows_are_derivative_of_brightness_wrt_joints(free_body, cam):
    from tests.geotrack.test_body_model import _free_q0

    q = _free_q0(free_body)
    # a camera looking at the free body from 2 m
    cam = look_at([0.1, -2.2, 0.6], [0.1, -0.2, 0.6], 160, 120)
    rng = np.random.default_rng(1234)
    bodies = rng.integers(1, 4, 30)
    local = rng.normal(scale=0.05, size=(30, 3))

    def brightness_at(qq):
        xpos, xmat = free_body.body_poses(qq)
        pw = xpos[bodies] + np.einsum("nij,nj->ni", xmat[bodies], local)
        return _image_fn(cam.project(pw))[0]

    order = np.argsort(bodies)
    bodies, local = bodies[order], local[order]
    xpos, xmat, jacp, jacr = free_body.body_jacobians(q)
    pw = xpos[bodies] + np.einsum("nij,nj->ni", xmat[bodies], local)
    pc = cam.to_camera(pw)
    _, ex, ey = _image_fn(cam.project_camera(pc))
    A = pixel_rows(gradient_vectors(cam, pc, ex, ey), cam.R, bodies, pw, xpos, jacp, jacr)
    eps = 1e-6
    for k in range(free_body.n_dofs):
        e = np.zeros(free_body.n_dofs)
        e[k] = eps
        fd = (
            brightness_at(free_body.integrate(q, e)) - brightness_at(free_body.integrate(q, -e))
        ) / (2 * eps)
        np.testing.assert_allclose(A[:, k], fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("sort", [True, False])
def test_pixel_normal_equations_match_the_rows(free_body, sort):
    # AᵀρA, Aᵀρr and the block scale per body equal the sums over the rows A (sorted by
    # body as the tracker keeps them, or not), to rounding
    from tests.geotrack.test_body_model import _free_q0

    q = _free_q0(free_body)
    rng = np.random.default_rng(1234)
    n = 200
    bodies = rng.integers(1, free_body.model.nbody, n)
    if sort:
        bodies = np.sort(bodies)
    xpos, xmat, jacp, jacr = free_body.body_jacobians(q)
    pw = xpos[bodies] + rng.normal(scale=0.05, size=(n, 3))
    G = rng.normal(size=(n, 3))
    R = look_at([0.1, -2.2, 0.6], [0.1, -0.2, 0.6], 160, 120).R
    r, rho = rng.normal(size=n), rng.uniform(0, 1, n)
    rho[:20] = 0.0
    A = pixel_rows(G, R, bodies, pw, xpos, jacp, jacr)
    M_ref, g_ref, s_ref = normal_equations(A, r, rho)
    M, g, sq = pixel_normal_equations(G, R, bodies, pw, xpos, jacp, jacr, r, rho)
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12 * np.abs(M_ref).max())
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=1e-12 * np.abs(g_ref).max())
    assert np.sqrt(sq) == pytest.approx(s_ref, rel=1e-12)
    assert np.array_equal(M, M.T)
    M0, g0, sq0 = pixel_normal_equations(
        G[:0], R, bodies[:0], pw[:0], xpos, jacp, jacr, r[:0], rho[:0]
    )
    assert not M0.any() and not g0.any() and sq0 == 0.0 and M0.shape == M.shape


def _loci(p):
    """One locus of each kind passing within a few cm of point p."""
    off = np.array([0.02, -0.01, 0.03])
    c = p + off
    return {
        "plane": geotrack.Plane([0.3, 0.2, 1.0], 0.5),
        "sphere": geotrack.Sphere(c + [0.2, 0, 0], 0.2),
        "cylinder": geotrack.Cylinder(c + [0, 0.15, 0], [0, 0, 1], 0.15),
        "implicit": geotrack.ImplicitSurface(
            lambda x: (
                x[:, 0] ** 2 + 2 * x[:, 1] ** 2 - x[:, 2] - (c[0] ** 2 + 2 * c[1] ** 2 - c[2])
            ),
            lambda x: np.column_stack([2 * x[:, 0], 4 * x[:, 1], -np.ones(len(x))]),
        ),
        "curve": geotrack.Curve(
            geotrack.Cylinder(c + [0, 0.15, 0], [0, 0, 1], 0.15), geotrack.Plane([0, 0, 1], c[2])
        ),
        "fixed_point": geotrack.FixedPoint(c),
    }


@pytest.mark.parametrize(
    "kind", ["plane", "sphere", "cylinder", "implicit", "curve", "fixed_point"]
)
def test_constraint_rows_match_finite_differences(free_body, kind):
    from tests.geotrack.test_body_model import _free_q0

    q = _free_q0(free_body)
    locus = _loci(free_body.site_positions(q, ["heel"])[0])[kind]
    con = [geotrack.SiteConstraint("heel", locus, weight=2.0)]
    C, c, w = constraint_rows(free_body, q, con)
    assert np.all(w == 2.0)
    assert C.shape == ({"curve": 2, "fixed_point": 3}.get(kind, 1), free_body.n_dofs)
    # the right-hand side d − nᵀp is minus the (signed) offset from the locus, so its
    # derivative along q̇ is −C. ImplicitSurface's nearest point is a Newton projection,
    # not the orthogonal foot point, so its tangent plane is only first-order exact: at
    # ~4 cm from this surface the largest measured mismatch over the dofs is 1.45 %;
    # bound 3 %. The other loci are exact up to finite-difference error.
    rtol = 3e-2 if kind == "implicit" else 1e-5
    eps = 1e-6
    for k in range(free_body.n_dofs):
        e = np.zeros(free_body.n_dofs)
        e[k] = eps
        fd = (
            constraint_rows(free_body, free_body.integrate(q, e), con)[1]
            - constraint_rows(free_body, free_body.integrate(q, -e), con)[1]
        ) / (2 * eps)
        np.testing.assert_allclose(-C[:, k], fd, rtol=rtol, atol=1e-7)


@pytest.mark.parametrize(
    "kind", ["plane", "sphere", "cylinder", "implicit", "curve", "fixed_point"]
)
def test_constraint_rows_drive_the_site_onto_the_locus(free_body, kind):
    from tests.geotrack.test_body_model import _free_q0

    q = _free_q0(free_body)
    locus = _loci(free_body.site_positions(q, ["heel"])[0])[kind]
    con = [geotrack.SiteConstraint("heel", locus)]
    start = locus.distance(free_body.site_positions(q, ["heel"]))[0]
    assert start > 0.005
    for _ in range(4):
        C, c, w = constraint_rows(free_body, q, con)
        empty = np.zeros((0, free_body.n_dofs))
        dq, _ = solve_stacked(empty, np.zeros(0), None, C, c, w, damping=1e-9)
        q = free_body.integrate(q, dq)
    assert locus.distance(free_body.site_positions(q, ["heel"]))[0] < 1e-9


def test_solve_recovers_exact_linear_motion_and_scales_weights():
    rng = np.random.default_rng(1234)
    A = rng.normal(size=(500, 4))
    dq = np.array([0.01, -0.02, 0.005, 0.0])
    got, s = solve_stacked(A, A @ dq, None, np.zeros((0, 4)), np.zeros(0), np.zeros(0), damping=0)
    np.testing.assert_allclose(got, dq, atol=1e-12)
    assert s == pytest.approx(np.linalg.norm(A))
    assert pixel_block_scale(A, np.full(500, 4.0)) == pytest.approx(2 * np.linalg.norm(A))
    # zero right-hand side: exactly zero update
    got, _ = solve_stacked(
        A, np.zeros(500), None, np.zeros((0, 4)), np.zeros(0), np.zeros(0), damping=1e-4
    )
    assert np.all(got == 0)
    # damping gives a zero update along an unobservable direction
    A[:, 3] = 0
    got, _ = solve_stacked(
        A, A @ dq, None, np.zeros((0, 4)), np.zeros(0), np.zeros(0), damping=1e-6
    )
    assert got[3] == 0 and np.all(np.isfinite(got))


def test_central_differences_and_pyramid_sampling(arm, cam):
    u, v = np.meshgrid(np.arange(64.0), np.arange(48.0))
    img = (0.01 * u**2 + 0.5 * v).astype(np.float32)
    ex, ey = spatial_gradients(img)
    np.testing.assert_allclose(ex[5:-5, 5:-5], (0.02 * u)[5:-5, 5:-5], atol=1e-4)  # exact for x²
    np.testing.assert_allclose(ey[5:-5, 5:-5], 0.5, atol=1e-5)
    assert sample(img, np.array([[10.5, 20.0]]))[0] == pytest.approx(
        0.01 * (100 + 121) / 2 + 10, 1e-5
    )
    # pyramid level camera: pixel (u, v) on level 0 is (u, v)/2 on level 1 (cv2.pyrDown)
    lin = (0.3 * u + 0.7 * v).astype(np.float32)
    lv = pyramid(lin, 2)[1]
    assert lv[10, 10] == pytest.approx(0.3 * 20 + 0.7 * 20, rel=1e-5)
    c1 = level_camera(cam, 1)
    p = np.array([[0.05, 0.02, 1.0]])
    np.testing.assert_allclose(c1.project_camera(p), cam.project_camera(p) / 2)
    assert (c1.width, c1.height) == (80, 60)
    _ = ARM_Q0


def test_a_strong_constraint_does_not_damp_the_free_directions():
    # damping scales with the pixel block, not with w²: at w = 1e4 the directions the
    # constraint leaves free are still solved from the pixels (the old trace-of-everything
    # damping froze them: the skier stayed at its first pose for w >= 30)
    rng = np.random.default_rng(1234)
    A = rng.normal(size=(500, 4))
    dq = np.array([0.01, -0.02, 0.03, 0.005])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    got, _ = solve_stacked(A, A @ dq, None, C, C @ dq, np.array([1e4]), damping=1e-4)
    np.testing.assert_allclose(got, dq, rtol=1e-3, atol=1e-7)
