"""Robust fitting of constraint surfaces to 3D point sets (paper, section 3).

Section 3 of the paper re-estimates a constraint surface from the trajectory of the
constrained body point. This module does that fit: a closed-form start (SVD for planes, the
algebraic "Kåsa" circle/sphere fit) refined by ``scipy.optimize.least_squares`` on the
*geometric* point-to-surface distances with a robust loss.

Robust loss
    ``loss="soft_l1"`` minimises ``Σ f² (sqrt(1 + (r/f)²) − 1)``: quadratic for residuals
    ``|r| ≪ f`` and linear beyond, so a few grossly wrong points (a tracker that lost the
    hand for some frames) pull the fit far less than in plain least squares.
    ``f_scale`` is ``f`` in **metres**: the residual size up to which points count as
    inliers. The default 0.01 m (10 mm) is above the tracking noise of a holding tracker
    (docs/facts.md: 1–20 mm) and well below a lost frame's error (≥ 0.1 m).
    soft-L1 does not *reject* outliers, it caps their pull at about ``f_scale`` each. Where
    the fit has a poorly conditioned direction (a cylinder or circle seen over a partial
    arc) many scattered gross outliers still bias it by centimetres; ``loss="cauchy"``
    (redescending: far points stop pulling) then recovers the surface — measured in
    tests/geotrack/test_fitting.py.

Degenerate point sets (too few, coincident, collinear for a plane or circle, flat for a
sphere or cylinder) raise :class:`DegenerateFitError`. "Flat" means the points' RMS
thickness normal to their best plane is below ``min_thickness`` (default 5 %) of their RMS
extent: the points are then a plane section of the surface, which leaves a sphere's centre
on a whole line and a cylinder's axis tilt to a second-order effect (a section at tilt θ
is an ellipse with axes r and r/cos θ), so any drift in them decides the fit — measured:
a cylinder fitted to the tracked palm arc of the door-like arm clip of
tests/geotrack/test_estimate.py came out tilted 36° with a 14 cm radius error. Use
:func:`fit_circle` for such points. A point set the refinement cannot
pin down — the Gauss–Newton matrix ``JᵀJ`` at the solution is (numerically) singular, or
the radius' standard error ``σ_r = σ · sqrt((JᵀJ)⁻¹_rr)`` (σ = 1.4826 × the median absolute
residual, J weighted by the robust loss) exceeds ``max_radius_error`` of
the radius — is degenerate too.

All points are in the world frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from geotrack.camera import _as_points
from geotrack.errors import GeoTrackError
from geotrack.surfaces import Curve, Cylinder, Plane, Sphere, _unit

__all__ = [
    "DegenerateFitError",
    "SurfaceFit",
    "fit_plane",
    "fit_sphere",
    "fit_cylinder",
    "fit_circle",
]

_LOSSES = ("linear", "soft_l1", "huber", "cauchy")
# Relative singular-value floor below which a point set is called collinear / coplanar /
# singular: far below any real spread (1e-6 of a 1 m extent is 1 µm), far above round-off.
_RTOL = 1e-6
# Default bound on the relative standard error of a fitted radius (see module docstring).
_MAX_RADIUS_ERROR = 0.1
# Default thickness / extent below which points are too flat for a sphere or cylinder.
_MIN_THICKNESS = 0.05


class DegenerateFitError(GeoTrackError):
    """The points do not determine the requested surface (too few, collinear, coplanar…)."""


@dataclass(frozen=True, eq=False)
class SurfaceFit:
    """A fitted surface and how well it fits.

    Attributes
    ----------
    surface : Plane, Sphere, Cylinder or Curve
        World frame, metres. ``fit_circle`` gives ``Curve(Cylinder, Plane)``.
    rms : float
        RMS of the point-to-surface distances over all points, metres.
    distances : ndarray of shape (N,)
        Unsigned distance of each input point to ``surface``, metres.
    inlier_fraction : float
        Fraction of points closer than ``f_scale`` to the surface.
    cost : float
        Final robust cost of ``least_squares`` (``0.5 Σ ρ(r²)``), m².
    """

    surface: object
    rms: float
    distances: np.ndarray
    inlier_fraction: float
    cost: float


# -- validation ---------------------------------------------------------------------------
def _points(points, minimum: int, what: str) -> np.ndarray:
    p = _as_points(points, "points")
    if not np.all(np.isfinite(p)):
        raise GeoTrackError("points must be finite; found NaN or inf (drop those rows first)")
    if len(p) < minimum:
        raise DegenerateFitError(
            f"points: a {what} needs at least {minimum} points; got {len(p)}. "
            f"Pass more points (more frames or more sites)."
        )
    return p


def _robust(loss: str, f_scale: float) -> tuple[str, float]:
    if loss not in _LOSSES:
        raise GeoTrackError(f"loss must be one of {', '.join(_LOSSES)}; got {loss!r}")
    if not (np.isfinite(f_scale) and f_scale > 0):
        raise GeoTrackError(f"f_scale must be a positive distance in metres; got {f_scale!r}")
    return loss, float(f_scale)


def _spread(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid (3,), singular values (3,) of the centred points, right vectors (3, 3)."""
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    s = np.concatenate([s, np.zeros(3 - len(s))])
    return c, s, vt


def _check_thick(s: np.ndarray, min_thickness: float, what: str) -> None:
    """Raise unless the RMS thickness s[2] is at least ``min_thickness`` of the extent s[0]."""
    if not (np.isfinite(min_thickness) and min_thickness >= 0):
        raise GeoTrackError(f"min_thickness must be a fraction >= 0; got {min_thickness!r}")
    if s[2] <= max(min_thickness, _RTOL) * s[0]:
        raise DegenerateFitError(
            f"points are (nearly) coplanar (thickness {s[2] / max(s[0], 1e-300):.1%} of their "
            f"extent, below min_thickness={min_thickness:g}), so they do not determine a "
            f"{what}: a plane section leaves it free. Fit a circle (fit_circle) to planar "
            f"points, or use points that leave their plane."
        )


def _size(s: np.ndarray, p: np.ndarray) -> float:
    """RMS distance of the points from their centroid, metres (from ``_spread``)."""
    return float(np.sqrt(np.sum(s**2) / len(p)))


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing the unit vector ``n`` to a right-handed basis."""
    helper = np.eye(3)[np.argmin(np.abs(n))]
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _oriented(n: np.ndarray) -> np.ndarray:
    """``n`` flipped so its largest component is positive (a deterministic sign)."""
    return n if n[np.argmax(np.abs(n))] >= 0 else -n


def _kasa(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic circle/sphere fit ``|x|² = 2 cᵀx + k``: centre (D,), radius."""
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    sol, *_ = np.linalg.lstsq(a, np.einsum("ij,ij->i", xy, xy), rcond=None)
    c = sol[:-1]
    return c, float(np.sqrt(max(sol[-1] + c @ c, 1e-24)))


def _refine(fun, x0, loss, f_scale, extent=None):
    """Robust geometric refinement (``least_squares``, trust-region reflective).

    A robust cost has local minima, and outliers spoil the closed-form start, so the scale
    is annealed (graduated non-convexity): the fit starts with ``f_scale`` = ``extent`` (the
    size of the point set, nearly least squares) and shrinks it 4× per stage, warm-started,
    down to ``f_scale``.
    """
    scales = [f_scale]
    if loss != "linear" and extent is not None:
        while scales[0] * 4 < extent:
            scales.insert(0, scales[0] * 4)
    x = np.asarray(x0, dtype=float)
    for f in scales:
        res = least_squares(fun, x, loss=loss, f_scale=f, x_scale="jac", method="trf")
        x = res.x
    return res


def _check(res, scale, what: str, radius_index=None, max_radius_error=_MAX_RADIUS_ERROR, fix=""):
    """Identifiability of the fit at the solution (module docstring).

    ``scale`` (k,) is how far, in metres, the points move per unit of each parameter (1 for
    lengths, the point-set extent for direction parameters), so the conditioning of ``J``
    is judged in metres whatever the parametrisation.
    """
    jac = res.jac
    s = np.linalg.svd(jac * scale, compute_uv=False)
    if s[-1] <= _RTOL * s[0]:
        raise DegenerateFitError(
            f"points do not determine a {what}: the fit has a free direction "
            f"(singular-value ratio {s[-1] / s[0]:.1e}). Use points spread over more of the "
            f"surface, or a surface with fewer parameters."
        )
    if radius_index is None:
        return
    # robust residual scale (median absolute residual; outliers do not inflate it)
    sigma = 1.4826 * np.median(np.abs(res.fun))
    cov = np.linalg.pinv(jac.T @ jac)
    sigma_r = sigma * np.sqrt(max(cov[radius_index, radius_index], 0.0))
    radius = abs(res.x[radius_index])
    if sigma_r > max_radius_error * radius:
        raise DegenerateFitError(
            f"points barely determine the {what}: radius {radius:.4g} m with standard error "
            f"{sigma_r:.2g} m (more than max_radius_error={max_radius_error:g} of it). Use "
            f"points spread over more of the surface (a longer arc){fix}."
        )


def _result(surface, distances, res, f_scale) -> SurfaceFit:
    return SurfaceFit(
        surface=surface,
        rms=float(np.sqrt(np.mean(distances**2))),
        distances=distances,
        inlier_fraction=float(np.mean(distances < f_scale)),
        cost=float(res.cost),
    )


# -- planes -------------------------------------------------------------------------------
def fit_plane(points, *, normal=None, loss: str = "soft_l1", f_scale: float = 0.01) -> SurfaceFit:
    """Fit the plane ``nᵀx = d`` (eq. 5) to points.

    Starts from the SVD least-squares plane through the centroid, then minimises the robust
    cost of the distances ``nᵀpᵢ − d``.

    Parameters
    ----------
    points : array_like of shape (N, 3)
        World frame, metres; N ≥ 3 (N ≥ 1 when ``normal`` is given).
    normal : array_like of shape (3,), optional
        Known plane normal (e.g. ``(0, 0, 1)`` for a horizontal plane); then only the
        offset ``d`` is fitted.
    loss, f_scale
        Robust loss of ``least_squares`` and its scale in metres (module docstring).

    Returns
    -------
    SurfaceFit
        ``surface`` is a :class:`~geotrack.Plane`; its normal's largest component is
        positive unless ``normal`` fixes the sign.

    Raises
    ------
    DegenerateFitError
        Too few points, or all points (nearly) on one line.
    """
    loss, f_scale = _robust(loss, f_scale)
    if normal is not None:
        n = _unit(normal, "normal")
        p = _points(points, 1, "plane of known normal")
        h = p @ n
        res = _refine(lambda x: h - x[0], [np.median(h)], loss, f_scale, np.ptp(h))
        plane = Plane(n, float(res.x[0]))
        return _result(plane, plane.distance(p), res, f_scale)

    p = _points(points, 3, "plane")
    c, s, vt = _spread(p)
    if s[1] <= _RTOL * max(s[0], 1e-300):
        raise DegenerateFitError(
            "points are (nearly) collinear or coincident, so they do not determine a plane; "
            "use points that span two directions (several sites, or a turning trajectory)."
        )
    n0 = _oriented(vt[2])
    e1, e2 = _basis(n0)
    extent = s[0] / np.sqrt(len(p))

    def plane_of(x):
        n = n0 + x[0] * e1 + x[1] * e2
        norm = np.linalg.norm(n)
        return n / norm, (n0 @ c + x[2])

    def fun(x):
        n, d = plane_of(x)
        return p @ n - d

    res = _refine(fun, np.zeros(3), loss, f_scale, _size(s, p))
    _check(res, np.array([extent, extent, 1.0]), "plane")
    n, d = plane_of(res.x)
    plane = Plane(n, d)
    return _result(plane, plane.distance(p), res, f_scale)


# -- spheres ------------------------------------------------------------------------------
def fit_sphere(
    points,
    *,
    loss: str = "soft_l1",
    f_scale: float = 0.01,
    max_radius_error: float = _MAX_RADIUS_ERROR,
    min_thickness: float = _MIN_THICKNESS,
) -> SurfaceFit:
    """Fit a sphere ``|x − c| = r`` to points.

    Starts from the algebraic fit ``|p|² = 2cᵀp + k``, then minimises the robust cost of
    the geometric distances ``|pᵢ − c| − r``.

    Parameters
    ----------
    points : array_like of shape (N, 3)
        World frame, metres; N ≥ 4, not coplanar.
    loss, f_scale
        Robust loss and its scale in metres (module docstring).
    max_radius_error : float
        Largest accepted relative standard error of the radius (module docstring).
    min_thickness : float
        Smallest accepted RMS thickness / RMS extent of the points (module docstring).

    Returns
    -------
    SurfaceFit
        ``surface`` is a :class:`~geotrack.Sphere`.

    Raises
    ------
    DegenerateFitError
        Too few points, flat points (a circle lies on a whole family of spheres), or a
        radius the points barely determine.
    """
    loss, f_scale = _robust(loss, f_scale)
    p = _points(points, 4, "sphere")
    c, s, _ = _spread(p)
    _check_thick(s, min_thickness, "sphere")
    c0, r0 = _kasa(p - c)

    def fun(x):
        return np.linalg.norm(p - x[:3], axis=1) - x[3]

    res = _refine(fun, np.r_[c0 + c, r0], loss, f_scale, _size(s, p))
    _check(res, np.ones(4), "sphere", 3, max_radius_error)
    sphere = Sphere(res.x[:3], abs(res.x[3]))
    return _result(sphere, sphere.distance(p), res, f_scale)


# -- cylinders ----------------------------------------------------------------------------
def _cylinder_from(x, a0, c0, e1, e2):
    a = a0 + x[0] * e1 + x[1] * e2
    a = a / np.linalg.norm(a)
    return a, c0 + x[2] * e1 + x[3] * e2, x[4]


def _radial(p, point, axis):
    v = p - point
    return np.linalg.norm(v - np.outer(v @ axis, axis), axis=1)


def fit_cylinder(
    points,
    *,
    axis_hint=None,
    loss: str = "soft_l1",
    f_scale: float = 0.01,
    max_radius_error: float = _MAX_RADIUS_ERROR,
    min_thickness: float = _MIN_THICKNESS,
) -> SurfaceFit:
    """Fit an infinite circular cylinder (point on axis, axis, radius) to points.

    For each start axis ``a₀`` — ``axis_hint`` and the three principal directions of the
    points — the points are projected on the plane normal to ``a₀`` and given an
    algebraic circle fit; each start is refined by minimising the robust cost of
    ``|(pᵢ − c) − ((pᵢ − c)ᵀa) a| − r`` over the axis direction (2), the axis position
    (2) and the radius; the lowest cost wins.

    Parameters
    ----------
    points : array_like of shape (N, 3)
        World frame, metres; N ≥ 5.
    axis_hint : array_like of shape (3,), optional
        A guess of the axis direction (e.g. ``(0, 0, 1)`` for a door hinge); it is refined.
    loss, f_scale, max_radius_error, min_thickness
        As for :func:`fit_sphere`.

    Returns
    -------
    SurfaceFit
        ``surface`` is a :class:`~geotrack.Cylinder` whose ``point`` is the axis point
        nearest to the centroid of the points and whose axis' largest component is positive.

    Raises
    ------
    DegenerateFitError
        Too few points, (nearly) collinear or flat points (an arc of a planar circle leaves
        the axis tilt free: use :func:`fit_circle`), or a radius the points barely
        determine.
    """
    loss, f_scale = _robust(loss, f_scale)
    p = _points(points, 5, "cylinder")
    c, s, vt = _spread(p)
    if s[1] <= _RTOL * max(s[0], 1e-300):
        raise DegenerateFitError(
            "points are (nearly) collinear or coincident, so they do not determine a cylinder; "
            "use points spread around the surface."
        )
    _check_thick(s, min_thickness, "cylinder")

    def attempt(a0):
        # algebraic circle fit of the points projected along a0, then the robust refinement
        e1, e2 = _basis(a0)
        c2, r0 = _kasa(np.column_stack([(p - c) @ e1, (p - c) @ e2]))
        c0 = c + c2[0] * e1 + c2[1] * e2

        def fun(x):
            a, point, r = _cylinder_from(x, a0, c0, e1, e2)
            return _radial(p, point, a) - r

        x0 = np.r_[0.0, 0.0, 0.0, 0.0, r0]
        res = _refine(fun, x0, loss, f_scale, _size(s, p))
        return res, _cylinder_from(res.x, a0, c0, e1, e2)

    starts = [] if axis_hint is None else [_unit(axis_hint, "axis_hint")]
    tries = [attempt(a0) for a0 in [*starts, *vt]]
    res, (a, point, r) = min(tries, key=lambda t: t[0].cost)
    extent = s[0] / np.sqrt(len(p))
    scale = np.array([extent, extent, 1.0, 1.0, 1.0])
    _check(res, scale, "cylinder", 4, max_radius_error, ", or pass axis_hint")
    a = _oriented(a)
    point = point + ((c - point) @ a) * a
    cyl = Cylinder(point, a, abs(r))
    return _result(cyl, cyl.distance(p), res, f_scale)


# -- circles (the door: cylinder ∩ plane) ---------------------------------------------------
def fit_circle(
    points,
    *,
    normal=None,
    loss: str = "soft_l1",
    f_scale: float = 0.01,
    max_radius_error: float = _MAX_RADIUS_ERROR,
) -> SurfaceFit:
    """Fit a circle in 3D and return it as the curve ``Cylinder ∩ Plane`` (sec. 2.3).

    The circle (centre ``c``, unit normal ``n``, radius ``r``) becomes the pair the door
    scene constrains the hand to: the cylinder of radius ``r`` whose axis is ``n`` through
    ``c``, and the plane ``nᵀx = nᵀc`` of the circle. The fit minimises the robust cost of
    both distances of every point, ``nᵀpᵢ − d`` and ``|(pᵢ − c)⊥| − r`` (2N residuals).

    Parameters
    ----------
    points : array_like of shape (N, 3)
        World frame, metres; N ≥ 3, not collinear.
    normal : array_like of shape (3,), optional
        Known normal of the circle's plane, held fixed. The paper's door uses a horizontal
        plane at handle height around a vertical hinge: pass ``normal=(0, 0, 1)``; then the
        fit finds the handle height ``d``, the hinge position and the radius only.
        Without it the normal is fitted too (start: :func:`fit_plane`).
    loss, f_scale, max_radius_error
        As for :func:`fit_sphere`.

    Returns
    -------
    SurfaceFit
        ``surface`` is ``Curve(Cylinder(c, n, r), Plane(n, nᵀc))`` with ``c`` the circle's
        centre (on the plane); ``distances`` are ``Curve.distance`` (in-plane and
        out-of-plane error combined).

    Raises
    ------
    DegenerateFitError
        Too few points, points (nearly) on one line (in the plane of ``normal`` if given),
        or a radius the points barely determine (a very short arc).
    """
    loss, f_scale = _robust(loss, f_scale)
    p = _points(points, 3, "circle")
    c, s, vt = _spread(p)
    if normal is not None:
        n0 = _unit(normal, "normal")
        e1, e2 = _basis(n0)
        flat = np.column_stack([(p - c) @ e1, (p - c) @ e2])
        s2 = np.linalg.svd(flat - flat.mean(0), compute_uv=False)
        degenerate = s2[-1] <= _RTOL * max(s2[0], 1e-300)
    else:
        n0 = _oriented(vt[2])
        e1, e2 = _basis(n0)
        flat = np.column_stack([(p - c) @ e1, (p - c) @ e2])
        degenerate = s[1] <= _RTOL * max(s[0], 1e-300)
    if degenerate:
        raise DegenerateFitError(
            "points are (nearly) collinear or coincident"
            + (" in the plane normal to `normal`" if normal is not None else "")
            + ", so they do not determine a circle; use a longer, curved stretch of trajectory."
        )
    c2, r0 = _kasa(flat)
    c0 = c + c2[0] * e1 + c2[1] * e2
    h0 = float(np.median(p @ n0))
    free = normal is None

    def circle_of(x):
        if free:
            n = n0 + x[4] * e1 + x[5] * e2
            n = n / np.linalg.norm(n)
        else:
            n = n0
        return n, c0 + x[0] * e1 + x[1] * e2, h0 + x[2], x[3]

    def fun(x):
        n, point, d, r = circle_of(x)
        return np.concatenate([p @ n - d, _radial(p, point, n) - r])

    x0 = np.r_[0.0, 0.0, 0.0, r0, [0.0, 0.0] if free else []]
    res = _refine(fun, x0, loss, f_scale, _size(s, p))
    extent = s[0] / np.sqrt(len(p))
    scale = np.r_[1.0, 1.0, 1.0, 1.0, [extent, extent] if free else []]
    _check(
        res, scale, "circle", 3, max_radius_error, "" if normal is not None else ", or pass normal"
    )
    n, point, d, r = circle_of(res.x)
    center = point + (d - n @ point) * n
    if free:
        n = _oriented(n)
    curve = Curve(Cylinder(center, n, abs(r)), Plane.through(center, n))
    return _result(curve, curve.distance(p), res, f_scale)
