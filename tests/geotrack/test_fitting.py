"""Surface fits on synthetic noisy points with known truth (geotrack.fitting).

Accuracy bounds come from the noise: for Gaussian noise σ on the point-to-surface
distance, the least-squares parameters have covariance σ² (JᵀJ)⁻¹ with J the Jacobian of the
distances at the TRUE parameters (computed here by finite differences of this file's own
distance formulas, independent of the code under test). Each bound is 6 standard deviations
(a one-sided Gaussian tail of 1e-9; for an angle, the Rayleigh tail e⁻¹⁸), so a correct fit
never fails by chance and a biased one (e.g. non-robust with outliers) does.

With outliers, a soft-L1 fit with scale f is biased: each far outlier pulls with a force of
at most f (the derivative of f²(sqrt(1 + r²/f²) − 1) is below f), so to first order the
parameter bias is bounded by f Σ_out |(J_inᵀ J_in)⁻¹ J_outᵢ| (:func:`_bias_bound`); the
Cauchy loss's pull is smaller still (≤ f/2), so the same bound holds for it.
"""

import numpy as np
import pytest

from geotrack import Curve, Cylinder, GeoTrackError, Plane, Sphere
from geotrack.fitting import (
    DegenerateFitError,
    fit_circle,
    fit_cylinder,
    fit_plane,
    fit_sphere,
)

SIGMA = 0.002  # metres, point noise along the surface normal
K = 6.0  # bound = K standard deviations (module docstring)


def _basis(n):
    n = np.asarray(n, float) / np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return n, e1, np.cross(n, e1)


def _jac(distances, x_true, h=1e-7):
    x_true = np.asarray(x_true, float)
    cols = []
    for i in range(len(x_true)):
        dx = np.zeros_like(x_true)
        dx[i] = h
        cols.append((distances(x_true + dx) - distances(x_true - dx)) / (2 * h))
    return np.column_stack(cols)


def _std(distances, x_true, sigma=SIGMA):
    """Standard deviations of least-squares parameters: sqrt(diag(σ² (JᵀJ)⁻¹)) at the truth."""
    jac = _jac(distances, x_true)
    return sigma * np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))


def _bias_bound(distances_of, inliers, outliers, x_true, f_scale=0.01):
    """First-order bound on the parameter bias from outliers pulling with force ≤ f_scale."""
    j_in = _jac(lambda x: distances_of(inliers, x), x_true)
    j_out = _jac(lambda x: distances_of(outliers, x), x_true)
    return f_scale * np.abs(np.linalg.solve(j_in.T @ j_in, j_out.T)).sum(axis=1)


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(abs(np.dot(a, b)), 0.0, 1.0)))


# -- planes ---------------------------------------------------------------------------------
N_TRUE = np.array([0.2, -0.3, 1.0]) / np.linalg.norm([0.2, -0.3, 1.0])
D_TRUE = 0.4
PLANE_X = [0.0, 0.0, D_TRUE]


def _plane_dist(p, x):
    """Signed distances for parameters x = (tilt along e1, tilt along e2, offset)."""
    nrm, e1, e2 = _basis(N_TRUE)
    m = nrm + x[0] * e1 + x[1] * e2
    return p @ (m / np.linalg.norm(m)) - x[2]


def _plane_points(rng, n=200):
    nrm, e1, e2 = _basis(N_TRUE)
    uv = rng.uniform(-1, 1, (n, 2))
    return D_TRUE * nrm + uv[:, :1] * e1 + uv[:, 1:] * e2 + rng.normal(0, SIGMA, (n, 1)) * nrm


def test_fit_plane_recovers_noisy_plane():
    p = _plane_points(np.random.default_rng(1234))
    fit = fit_plane(p)
    std = _std(lambda x: _plane_dist(p, x), PLANE_X)  # tilt ~0.25 mrad, offset ~0.14 mm
    assert isinstance(fit.surface, Plane)
    assert _angle_deg(fit.surface.normal, N_TRUE) < np.degrees(K * np.hypot(*std[:2]))
    assert abs(fit.surface.offset - D_TRUE) < K * std[2]
    # the residual RMS estimates the noise: chi distribution, 200 dof → ±5 % at 1σ
    assert fit.rms == pytest.approx(SIGMA, rel=0.25)
    assert fit.distances.shape == (200,) and fit.inlier_fraction == 1.0


def test_fit_plane_exact_points_are_exact():
    rng = np.random.default_rng(7)
    nrm, e1, e2 = _basis(N_TRUE)
    uv = rng.uniform(-1, 1, (10, 2))
    fit = fit_plane(D_TRUE * nrm + uv[:, :1] * e1 + uv[:, 1:] * e2)
    np.testing.assert_allclose(fit.surface.normal, N_TRUE, atol=1e-9)
    assert fit.surface.offset == pytest.approx(D_TRUE, abs=1e-9)
    assert fit.rms < 1e-9


def test_fit_plane_robust_to_outliers():
    """10 % of the points 0.2–0.5 m off the plane (a tracker that lost the site)."""
    rng = np.random.default_rng(1234)
    p = _plane_points(rng)
    n_out = 20
    p[:n_out] += N_TRUE * rng.uniform(0.2, 0.5, (n_out, 1))
    fit = fit_plane(p, f_scale=0.01)
    std = _std(lambda x: _plane_dist(p[n_out:], x), PLANE_X)
    bias = _bias_bound(_plane_dist, p[n_out:], p[:n_out], PLANE_X)  # offset: ~1.1 mm
    err = _angle_deg(fit.surface.normal, N_TRUE), abs(fit.surface.offset - D_TRUE)
    assert err[0] < np.degrees(np.hypot(*(bias[:2] + K * std[:2])))
    assert err[1] < bias[2] + K * std[2]
    assert fit.inlier_fraction == pytest.approx(0.9)
    # the same points without the robust loss: biased by ~mean outlier offset × 10 % = 35 mm
    plain = fit_plane(p, loss="linear")
    assert abs(plain.surface.offset - D_TRUE) > 10 * (bias[2] + K * std[2])


def test_fit_plane_with_known_normal_fits_offset_only():
    rng = np.random.default_rng(3)
    z = 1.05 + rng.normal(0, SIGMA, 50)
    p = np.column_stack([rng.uniform(-1, 1, (50, 2)), z])
    fit = fit_plane(p, normal=(0, 0, 2))
    np.testing.assert_array_equal(fit.surface.normal, [0, 0, 1])
    # offset std = σ/√N = 0.28 mm
    assert abs(fit.surface.offset - 1.05) < K * SIGMA / np.sqrt(50)
    # one point is enough when the normal is known
    assert fit_plane([[0, 0, 0.3]], normal=(0, 0, 1)).surface.offset == pytest.approx(0.3)


def test_fit_plane_normal_sign_is_deterministic():
    p = _plane_points(np.random.default_rng(5))
    n1 = fit_plane(p).surface.normal
    n2 = fit_plane(p[::-1]).surface.normal
    np.testing.assert_allclose(n1, n2, atol=1e-9)
    assert n1[np.argmax(np.abs(n1))] > 0


@pytest.mark.parametrize(
    "points, match",
    [
        (np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]), "collinear"),
        (np.tile([0.1, 0.2, 0.3], (6, 1)), "collinear or coincident"),
        (np.eye(3)[:2], "at least 3 points; got 2"),
    ],
)
def test_fit_plane_degenerate(points, match):
    with pytest.raises(DegenerateFitError, match=match):
        fit_plane(points)


def test_bad_input_is_named():
    p = _plane_points(np.random.default_rng(0))
    with pytest.raises(GeoTrackError, match=r"points must have shape \(N, 3\)"):
        fit_plane(p[:, :2])
    bad = p.copy()
    bad[3, 1] = np.nan
    with pytest.raises(GeoTrackError, match="points must be finite"):
        fit_sphere(bad)
    with pytest.raises(GeoTrackError, match="loss must be one of linear, soft_l1, huber"):
        fit_plane(p, loss="l2")
    with pytest.raises(GeoTrackError, match="f_scale must be a positive distance in metres"):
        fit_cylinder(p, f_scale=0.0)
    with pytest.raises(GeoTrackError, match="normal must be a non-zero vector"):
        fit_circle(p, normal=(0, 0, 0))


# -- spheres --------------------------------------------------------------------------------
C_TRUE = np.array([0.3, 0.1, 1.0])
R_TRUE = 0.5
SPHERE_X = np.r_[C_TRUE, R_TRUE]


def _sphere_dist(p, x):
    return np.linalg.norm(p - x[:3], axis=1) - x[3]


def _sphere_points(rng, n=200):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    v[:, 2] = np.abs(v[:, 2])  # a hemisphere
    return C_TRUE + v * (R_TRUE + rng.normal(0, SIGMA, (n, 1)))


def test_fit_sphere_recovers_noisy_hemisphere():
    p = _sphere_points(np.random.default_rng(1234))
    fit = fit_sphere(p)
    std = _std(lambda x: _sphere_dist(p, x), SPHERE_X)  # ~0.2–0.4 mm
    assert isinstance(fit.surface, Sphere)
    assert np.all(np.abs(fit.surface.center - C_TRUE) < K * std[:3])
    assert abs(fit.surface.radius - R_TRUE) < K * std[3]
    assert fit.rms == pytest.approx(SIGMA, rel=0.25)


def test_fit_sphere_robust_to_outliers():
    """7.5 % of the points anywhere in a 3 m box around the sphere."""
    rng = np.random.default_rng(99)
    p = _sphere_points(rng)
    p[:15] = C_TRUE + rng.uniform(-1.5, 1.5, (15, 3))
    fit = fit_sphere(p)
    std = _std(lambda x: _sphere_dist(p[15:], x), SPHERE_X)
    bias = _bias_bound(_sphere_dist, p[15:], p[:15], SPHERE_X)  # ~0.5–1 mm
    assert np.all(np.abs(fit.surface.center - C_TRUE) < bias[:3] + K * std[:3])
    assert abs(fit.surface.radius - R_TRUE) < bias[3] + K * std[3]
    plain = fit_sphere(p, loss="linear")
    assert abs(plain.surface.radius - R_TRUE) > bias[3] + K * std[3]


def test_fit_sphere_degenerate():
    rng = np.random.default_rng(0)
    th = rng.uniform(0, 2 * np.pi, 30)
    circle = np.column_stack([np.cos(th), np.sin(th), np.zeros(30)])
    with pytest.raises(DegenerateFitError, match="coplanar"):
        fit_sphere(circle)
    # a noisy arc of a circle is not exactly coplanar, but still flat (0.4 % thick)
    arc = np.column_stack([np.cos(th / 5), np.sin(th / 5), np.zeros(30)])
    with pytest.raises(DegenerateFitError, match="coplanar .* below min_thickness=0.05"):
        fit_sphere(arc + rng.normal(0, SIGMA, arc.shape))
    # a 20° cap is thick enough, but 10 mm noise leaves the radius ±15 % (σ_r check)
    th, ph = rng.uniform(0, 0.35, 60), rng.uniform(0, 2 * np.pi, 60)
    u = np.column_stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    cap = C_TRUE + u * (R_TRUE + rng.normal(0, 0.01, (60, 1)))
    with pytest.raises(DegenerateFitError, match="barely determine the sphere"):
        fit_sphere(cap)
    with pytest.raises(DegenerateFitError, match="at least 4 points; got 3"):
        fit_sphere(np.eye(3))


# -- cylinders ------------------------------------------------------------------------------
AXIS_TRUE = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
CYL_X = [0.0, 0.0, 0.0, 0.0, R_TRUE]


def _cyl_dist(p, x):
    """x = axis tilts (2), axis shift in the plane normal to the axis (2), radius."""
    a, b1, b2 = _basis(AXIS_TRUE)
    ax = a + x[0] * b1 + x[1] * b2
    ax /= np.linalg.norm(ax)
    v = p - (C_TRUE + x[2] * b1 + x[3] * b2)
    return np.linalg.norm(v - np.outer(v @ ax, ax), axis=1) - x[4]


def _cylinder_points(rng, n=300, arc=2.0):
    a, b1, b2 = _basis(AXIS_TRUE)
    th = rng.uniform(0, arc, n)
    h = rng.uniform(-0.5, 0.5, n)
    radial = np.cos(th)[:, None] * b1 + np.sin(th)[:, None] * b2
    return C_TRUE + np.outer(h, a) + (R_TRUE + rng.normal(0, SIGMA, n))[:, None] * radial


def _lost(rng, p, every, low=0.1, high=0.3):
    """Move every ``every``-th point low–high metres in a random direction (lost frames)."""
    d = rng.normal(size=p[::every].shape)
    p[::every] += d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(low, high, (len(d), 1))
    out = np.zeros(len(p), bool)
    out[::every] = True
    return out


def _cylinder_errors(cyl):
    angle = _angle_deg(cyl.axis, AXIS_TRUE)
    offset = np.linalg.norm(np.cross(cyl.point - C_TRUE, AXIS_TRUE))  # axis-to-axis distance
    return angle, offset, abs(cyl.radius - R_TRUE)


def _cylinder_bounds(std, bias=0.0):
    lim = bias + K * std
    return np.degrees(np.hypot(lim[0], lim[1])), np.hypot(lim[2], lim[3]), lim[4]


@pytest.mark.parametrize("hint", [None, (0.0, 0.0, 1.0)])
def test_fit_cylinder_recovers_noisy_patch(hint):
    """A 115° patch, 1 m high."""
    p = _cylinder_points(np.random.default_rng(1234))
    fit = fit_cylinder(p, axis_hint=hint)
    std = _std(lambda x: _cyl_dist(p, x), CYL_X)  # axis ~0.02°, position ~1 mm, radius ~0.8 mm
    assert isinstance(fit.surface, Cylinder)
    assert np.all(np.less(_cylinder_errors(fit.surface), _cylinder_bounds(std)))
    # the reported point is the axis point nearest to the centroid
    assert abs((p.mean(0) - fit.surface.point) @ fit.surface.axis) < 1e-9


def test_fit_cylinder_robust_to_lost_frames():
    """10 % of the points 0.1–0.3 m off in random directions."""
    rng = np.random.default_rng(4)
    p = _cylinder_points(rng)
    out = _lost(rng, p, 10)
    fit = fit_cylinder(p)
    std = _std(lambda x: _cyl_dist(p[~out], x), CYL_X)
    bias = _bias_bound(_cyl_dist, p[~out], p[out], CYL_X)
    assert np.all(np.less(_cylinder_errors(fit.surface), _cylinder_bounds(std, bias)))


def test_fit_cylinder_gross_outliers_need_cauchy():
    """10 % of the points anywhere in a 2 m box: soft-L1's capped pull still biases the
    radius of a partial arc by 1–10 cm (measured over seeds 0–5), the redescending Cauchy
    loss recovers it within the bias bound."""
    rng = np.random.default_rng(4)
    p = _cylinder_points(rng)
    p[:30] = C_TRUE + rng.uniform(-1, 1, (30, 3))
    fit = fit_cylinder(p, loss="cauchy")
    std = _std(lambda x: _cyl_dist(p[30:], x), CYL_X)
    bias = _bias_bound(_cyl_dist, p[30:], p[:30], CYL_X)
    assert np.all(np.less(_cylinder_errors(fit.surface), _cylinder_bounds(std, bias)))
    soft = fit_cylinder(p, loss="soft_l1")
    assert _cylinder_errors(soft.surface)[2] > _cylinder_bounds(std, bias)[2]


def test_fit_cylinder_degenerate():
    with pytest.raises(DegenerateFitError, match="collinear"):
        fit_cylinder(np.outer(np.linspace(0, 1, 10), [1.0, 0.0, 0.0]))
    with pytest.raises(DegenerateFitError, match="at least 5 points"):
        fit_cylinder(np.eye(4, 3))
    # a noisy planar arc: the axis tilt is almost free (an ellipse fits a short arc)
    rng = np.random.default_rng(0)
    th = np.linspace(0, 1.2, 100)
    arc = np.column_stack([0.75 * np.cos(th), 0.75 * np.sin(th), np.ones(100)])
    with pytest.raises(DegenerateFitError, match="coplanar.*fit_circle"):
        fit_cylinder(arc + rng.normal(0, 0.003, arc.shape))
    # a tracked handle arc: smooth, with a slow 3 mm drift out of its plane, is flat too
    drifted = arc + np.outer(np.linspace(0, 0.003, 100), [0.3, -0.2, 1.0])
    with pytest.raises(DegenerateFitError, match="coplanar"):
        fit_cylinder(drifted, axis_hint=(0, 0, 1))
    # a 46°, 0.3 m high patch is thick enough, but 10 mm noise leaves the radius ±13 %
    a, b1, b2 = _basis(AXIS_TRUE)
    th, h = rng.uniform(0, 0.8, 60), rng.uniform(-0.15, 0.15, 60)
    radial = np.cos(th)[:, None] * b1 + np.sin(th)[:, None] * b2
    patch = C_TRUE + np.outer(h, a) + (R_TRUE + rng.normal(0, 0.01, 60))[:, None] * radial
    with pytest.raises(DegenerateFitError, match="barely determine the cylinder"):
        fit_cylinder(patch)
    with pytest.raises(GeoTrackError, match="min_thickness must be a fraction"):
        fit_cylinder(patch, min_thickness=-1)


# -- circles (the door) ---------------------------------------------------------------------
HINGE = np.array([1.0, 2.0])
RADIUS = 0.75
HEIGHT = 1.0
CIRCLE_X = [*HINGE, HEIGHT, RADIUS]
DOOR_SIGMA = 0.003


def _circle_dist(p, x):
    """x = centre (2), height, radius: both residuals of every point, as in the fit."""
    return np.concatenate([p[:, 2] - x[2], np.linalg.norm(p[:, :2] - x[:2], axis=1) - x[3]])


def _door_points(rng, n=100, arc=1.2):
    """The hand on the handle while the door opens by ``arc`` radians."""
    th = np.linspace(0.1, 0.1 + arc, n)
    circ = np.column_stack(
        [HINGE[0] + RADIUS * np.cos(th), HINGE[1] + RADIUS * np.sin(th), np.full(n, HEIGHT)]
    )
    return circ + rng.normal(0, DOOR_SIGMA, circ.shape)


def test_fit_circle_horizontal_door():
    p = _door_points(np.random.default_rng(1234))
    fit = fit_circle(p, normal=(0, 0, 1))
    std = _std(lambda x: _circle_dist(p, x), CIRCLE_X, DOOR_SIGMA)  # ~1–2, 0.3, 1.5 mm
    assert isinstance(fit.surface, Curve)
    cyl, plane = fit.surface.a, fit.surface.b
    assert isinstance(cyl, Cylinder) and isinstance(plane, Plane)
    np.testing.assert_array_equal(cyl.axis, [0, 0, 1])
    np.testing.assert_array_equal(plane.normal, [0, 0, 1])
    assert np.all(np.abs(cyl.point[:2] - HINGE) < K * std[:2])
    assert abs(plane.offset - HEIGHT) < K * std[2]
    assert abs(cyl.radius - RADIUS) < K * std[3]
    assert cyl.point[2] == pytest.approx(plane.offset)  # the centre is on the plane
    # rms is the 3D distance to the circle: sqrt(2) σ for isotropic noise (2 of 3 axes
    # matter), ±7 % at 1σ for 100 points
    assert fit.rms == pytest.approx(np.sqrt(2) * DOOR_SIGMA, rel=0.3)


def test_fit_circle_free_normal():
    p = _door_points(np.random.default_rng(1234))
    fit = fit_circle(p)
    cyl, plane = fit.surface.a, fit.surface.b
    np.testing.assert_allclose(cyl.axis, plane.normal)
    assert plane.distance(cyl.point)[0] < 1e-12  # the centre is on the plane

    def dist(q, x):  # the circle with a free normal: tilts (2) + CIRCLE_X
        m = np.array([x[0], x[1], 1.0]) / np.linalg.norm([x[0], x[1], 1.0])
        c = np.array([x[2], x[3], x[4]])
        v = q - c
        radial = np.linalg.norm(v - np.outer(v @ m, m), axis=1)
        return np.concatenate([v @ m, radial - x[5]])

    std = _std(lambda x: dist(p, x), [0, 0, *CIRCLE_X], DOOR_SIGMA)  # tilt ~0.1°
    assert _angle_deg(cyl.axis, [0, 0, 1]) < np.degrees(K * np.hypot(*std[:2]))
    assert abs(cyl.point[2] - HEIGHT) < K * std[4]
    assert abs(cyl.radius - RADIUS) < K * std[5]


def test_fit_circle_robust_to_lost_frames():
    rng = np.random.default_rng(8)
    p = _door_points(rng)
    out = _lost(rng, p, 10)
    fit = fit_circle(p, normal=(0, 0, 1))
    std = _std(lambda x: _circle_dist(p[~out], x), CIRCLE_X, DOOR_SIGMA)
    bias = _bias_bound(_circle_dist, p[~out], p[out], CIRCLE_X)  # radius: ~1.5 cm
    assert np.all(np.abs(fit.surface.a.point[:2] - HINGE) < bias[:2] + K * std[:2])
    assert abs(fit.surface.b.offset - HEIGHT) < bias[2] + K * std[2]
    assert abs(fit.surface.a.radius - RADIUS) < bias[3] + K * std[3]
    assert fit.inlier_fraction == pytest.approx(0.9, abs=0.02)


def test_fit_circle_degenerate():
    with pytest.raises(DegenerateFitError, match="collinear"):
        fit_circle(np.outer(np.linspace(0, 1, 10), [1.0, 1.0, 0.0]))
    # points on a vertical line are one point in the horizontal plane
    vertical = np.column_stack([np.ones(5), np.ones(5), np.linspace(0, 1, 5)])
    with pytest.raises(DegenerateFitError, match="in the plane normal to `normal`"):
        fit_circle(vertical, normal=(0, 0, 1))
    with pytest.raises(DegenerateFitError, match="at least 3 points"):
        fit_circle(np.eye(2, 3))
    # a 3° arc with 3 mm noise does not pin the radius
    with pytest.raises(DegenerateFitError, match="determine a circle|determine the circle"):
        fit_circle(_door_points(np.random.default_rng(0), arc=0.05), normal=(0, 0, 1))
