"""Geometric constraint loci: surfaces, curves and fixed points (paper, sections 2.2–2.3).

Every locus is in the world frame, metres, and turns a body point ``p`` into linear rows
``A Δp = b`` whose solution moves ``p`` onto the locus to first order:

- a plane ``nᵀx = d`` gives one row ``nᵀ Δp = d − nᵀp``                          (eq. 8)
- a curved surface is replaced by its tangent plane at the surface point nearest to
  ``p``, re-taken at every linearisation                                      (sec. 2.3)
- a curve is the intersection of two surfaces: two rows                       (sec. 2.3)
- a fixed point is the intersection of three planes: three rows              (sec. 2.3)

``SiteConstraint`` attaches a locus to a named MJCF site of the body model with a weight
``w_i`` (eq. 9).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from geotrack.camera import _as_points
from geotrack.errors import GeoTrackError

__all__ = [
    "Surface",
    "Locus",
    "Plane",
    "Sphere",
    "Cylinder",
    "ImplicitSurface",
    "Curve",
    "FixedPoint",
    "SiteConstraint",
    "MAX_WEIGHT",
    "active_constraints",
    "locus_to_dict",
    "locus_from_dict",
]


def _vector(v, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise GeoTrackError(f"{name} must be 3 finite numbers; got {v!r}")
    return arr


def _unit(v, name: str) -> np.ndarray:
    arr = _vector(v, name)
    norm = np.linalg.norm(arr)
    if norm < 1e-12:
        raise GeoTrackError(f"{name} must be a non-zero vector; got {v!r}")
    return arr / norm


@runtime_checkable
class Surface(Protocol):
    """A surface: signed distance and tangent plane at the nearest surface point."""

    def signed_distance(self, points) -> np.ndarray:
        """Points (N, 3), metres, world → signed distance (N,), metres."""

    def tangent_plane(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Points (N, 3) → unit normals (N, 3) and offsets (N,) of the tangent planes
        ``nᵀx = d`` at the surface points nearest to each point."""


class Locus(Protocol):
    """Anything a point can be constrained to: a surface, a curve or a fixed point."""

    def linear_rows(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Points (N, 3) → A (N, k, 3), b (N, k) with ``A Δp = b`` moving p onto the locus."""

    def distance(self, points) -> np.ndarray:
        """Points (N, 3) → unsigned distance to the locus (N,), metres."""


class _SurfaceRows:
    """Mixin: a surface's rows are its tangent plane (eq. 8)."""

    def linear_rows(self, points):
        p = _as_points(points, "points")
        n, d = self.tangent_plane(p)
        return n[:, None, :], (d - np.einsum("ij,ij->i", n, p))[:, None]

    def distance(self, points):
        return np.abs(self.signed_distance(points))


@dataclass(frozen=True, eq=False)
class Plane(_SurfaceRows):
    """The plane ``normalᵀ x = offset``; ``normal`` is normalised, ``offset`` in metres."""

    normal: np.ndarray
    offset: float

    def __post_init__(self):
        raw = _vector(self.normal, "Plane normal")
        n = _unit(raw, "Plane normal")
        if not np.isfinite(self.offset):
            raise GeoTrackError(f"Plane offset must be finite; got {self.offset!r}")
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "offset", float(self.offset) / np.linalg.norm(raw))

    @classmethod
    def through(cls, point, normal) -> Plane:
        """The plane with ``normal`` through ``point`` (3,), metres."""
        n = _unit(normal, "Plane normal")
        return cls(n, float(n @ _vector(point, "point")))

    def signed_distance(self, points):
        return _as_points(points, "points") @ self.normal - self.offset

    def tangent_plane(self, points):
        p = _as_points(points, "points")
        return np.tile(self.normal, (len(p), 1)), np.full(len(p), self.offset)


@dataclass(frozen=True, eq=False)
class Sphere(_SurfaceRows):
    """The sphere of ``radius`` (metres) around ``center`` (3,), metres."""

    center: np.ndarray
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", _vector(self.center, "Sphere center"))
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise GeoTrackError(f"Sphere radius must be positive; got {self.radius!r}")
        object.__setattr__(self, "radius", float(self.radius))

    def _radial(self, points):
        v = _as_points(points, "points") - self.center
        r = np.linalg.norm(v, axis=1)
        return v, r

    def signed_distance(self, points):
        return self._radial(points)[1] - self.radius

    def tangent_plane(self, points):
        v, r = self._radial(points)
        n = v / np.maximum(r, 1e-12)[:, None]
        return n, n @ self.center + self.radius


@dataclass(frozen=True, eq=False)
class Cylinder(_SurfaceRows):
    """The infinite circular cylinder of ``radius`` around the line through ``point`` along
    ``axis`` (normalised); world frame, metres."""

    point: np.ndarray
    axis: np.ndarray
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "point", _vector(self.point, "Cylinder point"))
        object.__setattr__(self, "axis", _unit(self.axis, "Cylinder axis"))
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise GeoTrackError(f"Cylinder radius must be positive; got {self.radius!r}")
        object.__setattr__(self, "radius", float(self.radius))

    def _radial(self, points):
        v = _as_points(points, "points") - self.point
        v = v - np.outer(v @ self.axis, self.axis)
        return v, np.linalg.norm(v, axis=1)

    def signed_distance(self, points):
        return self._radial(points)[1] - self.radius

    def tangent_plane(self, points):
        v, r = self._radial(points)
        n = v / np.maximum(r, 1e-12)[:, None]
        return n, n @ self.point + self.radius


@dataclass(frozen=True, eq=False)
class ImplicitSurface(_SurfaceRows):
    """The surface ``f(x) = 0`` of a user's function with its gradient.

    ``value`` maps (N, 3) → (N,) and ``gradient`` (N, 3) → (N, 3). The nearest surface point
    is found by Newton projection ``x ← x − f ∇f / |∇f|²``; the signed distance is then
    ``± |p − x*|`` with the sign of ``f(p)``.
    """

    value: Callable[[np.ndarray], np.ndarray]
    gradient: Callable[[np.ndarray], np.ndarray]
    iterations: int = 20

    def _nearest(self, points):
        p = _as_points(points, "points")
        x = p.copy()
        for _ in range(self.iterations):
            g = np.asarray(self.gradient(x), dtype=float)
            f = np.asarray(self.value(x), dtype=float)
            x = x - (f / np.maximum(np.einsum("ij,ij->i", g, g), 1e-24))[:, None] * g
        return p, x

    def signed_distance(self, points):
        p, x = self._nearest(points)
        return np.sign(np.asarray(self.value(p), dtype=float)) * np.linalg.norm(p - x, axis=1)

    def tangent_plane(self, points):
        _, x = self._nearest(points)
        g = np.asarray(self.gradient(x), dtype=float)
        n = g / np.maximum(np.linalg.norm(g, axis=1), 1e-12)[:, None]
        return n, np.einsum("ij,ij->i", n, x)


@dataclass(frozen=True, eq=False)
class Curve:
    """The curve where two surfaces meet, applied as two surface constraints (sec. 2.3).

    ``distance`` is ``sqrt(d_a² + d_b²)``, exact when the surfaces meet at right angles
    (the door's cylinder and horizontal plane).

    The surfaces must cross: where they only touch, or coincide, their two rows are the
    same row and the "curve" is a surface (the same plane twice tracked with 5x the error
    of the true curve). This is checked at construction for every pair of planes,
    spheres and cylinders except two cylinders with skew axes; an ImplicitSurface or a
    user's own surface is only checked not to be the other surface itself.
    """

    a: Surface
    b: Surface

    def __post_init__(self):
        for name, surface in (("a", self.a), ("b", self.b)):
            if not isinstance(surface, Surface):
                raise GeoTrackError(
                    f"Curve {name} must be a surface (Plane, Sphere, Cylinder or "
                    f"ImplicitSurface); got {type(surface).__name__}"
                )
        problem = _crossing_problem(self.a, self.b)
        if problem:
            raise GeoTrackError(
                f"Curve: the surfaces must cross in a curve, but {problem}. Constrain the "
                f"site to one surface instead, or give two surfaces that cross."
            )

    def linear_rows(self, points):
        rows = [_SurfaceRows.linear_rows(s, points) for s in (self.a, self.b)]
        return np.concatenate([r[0] for r in rows], 1), np.concatenate([r[1] for r in rows], 1)

    def distance(self, points):
        return np.hypot(self.a.signed_distance(points), self.b.signed_distance(points))


_PARALLEL_SIN = 1e-9  # |n_a x n_b| (or of axes) below which two directions are parallel
_TOUCH_M = 1e-9  # a gap or overlap under a nanometre is touching


def _crossing_problem(a, b) -> str | None:
    """Why surfaces ``a`` and ``b`` do not cross in a curve, or None (also when the pair
    has no cheap test)."""
    if a is b:
        return "a and b are the same surface object"
    kinds = (Plane, Sphere, Cylinder)
    if not (isinstance(a, kinds) and isinstance(b, kinds)):
        return None
    order = {Plane: 0, Sphere: 1, Cylinder: 2}
    a, b = sorted((a, b), key=lambda s: order[type(s)])
    if isinstance(a, Plane) and isinstance(b, Plane):
        if np.linalg.norm(np.cross(a.normal, b.normal)) >= _PARALLEL_SIN:
            return None
        gap = abs(a.offset - np.sign(a.normal @ b.normal) * b.offset)
        if gap < _TOUCH_M:
            return f"they are the same plane (normal {a.normal.tolist()}, offset {a.offset:g})"
        return f"the planes are parallel, {gap:g} m apart, and never meet"
    if isinstance(a, Plane) and isinstance(b, Sphere):
        gap = abs(a.signed_distance(b.center)[0]) - b.radius
        return None if gap < -_TOUCH_M else _misses("the plane", "the sphere", gap)
    if isinstance(a, Plane) and isinstance(b, Cylinder):
        if abs(a.normal @ b.axis) >= _PARALLEL_SIN:
            return None  # an ellipse (a circle when the plane is normal to the axis)
        gap = abs(a.signed_distance(b.point)[0]) - b.radius
        return None if gap < -_TOUCH_M else _misses("the plane", "the cylinder", gap)
    if isinstance(a, Sphere) and isinstance(b, Sphere):
        d = float(np.linalg.norm(a.center - b.center))
        if d < _TOUCH_M and abs(a.radius - b.radius) < _TOUCH_M:
            return "they are the same sphere"
        gap = max(d - (a.radius + b.radius), abs(a.radius - b.radius) - d)
        return None if gap < -_TOUCH_M else _misses("the spheres", "each other", gap)
    if isinstance(a, Sphere) and isinstance(b, Cylinder):
        h = float(b._radial(a.center[None])[1][0])  # centre to axis
        # the sphere's points lie max(0, h - R) .. h + R from the axis
        gap = max(b.radius - (h + a.radius), (h - a.radius) - b.radius)
        return None if gap < -_TOUCH_M else _misses("the sphere", "the cylinder", gap)
    if np.linalg.norm(np.cross(a.axis, b.axis)) >= _PARALLEL_SIN:
        return None  # skew or crossing axes: no cheap test
    d = float(a._radial(b.point[None])[1][0])  # between the parallel axes
    if d < _TOUCH_M and abs(a.radius - b.radius) < _TOUCH_M:
        return "they are the same cylinder"
    gap = max(d - (a.radius + b.radius), abs(a.radius - b.radius) - d)
    return None if gap < -_TOUCH_M else _misses("the cylinders", "each other", gap)


def _misses(first: str, second: str, gap_m: float) -> str:
    if gap_m <= _TOUCH_M:
        return f"{first} only touch{'' if first.endswith('s') else 'es'} {second}"
    return f"{first} miss{'' if first.endswith('s') else 'es'} {second} by {gap_m:g} m"


@dataclass(frozen=True, eq=False)
class FixedPoint:
    """A fixed world point (3,), metres: three plane constraints (sec. 2.3)."""

    point: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "point", _vector(self.point, "FixedPoint point"))

    def linear_rows(self, points):
        p = _as_points(points, "points")
        return np.tile(np.eye(3), (len(p), 1, 1)), self.point - p

    def distance(self, points):
        return np.linalg.norm(_as_points(points, "points") - self.point, axis=1)


# Largest constraint weight. On the arm test clip (tests/geotrack) weights 1e2 ... 1e7
# tracked alike (palm error 1.46 mm, both trackers); from 1e8 every frame's solve was NaN
# (status LOST): (w s)² against the pixel block's s² exceeds double precision. One
# decade below the last good value.
MAX_WEIGHT = 1e6


@dataclass(frozen=True, eq=False)
class SiteConstraint:
    """Constrain the MJCF site ``site`` of the body model to ``surface`` with weight ``w_i``.

    ``weight`` is relative to the pixel block of eq. (9) (see ``geotrack.TrackerOptions``
    for the normalisation), so it means the same at any resolution or point count. It
    must lie in (0, :data:`MAX_WEIGHT`]: 0 would switch the constraint off (leave it out
    instead), and far above 1e6 the stacked solve runs out of double precision.

    ``active`` (bool array, one per frame; None = every frame) makes the constraint
    intermittent: a foot's contact points are fixed only while the foot is in stance. A
    site may carry several constraints with disjoint schedules (one FixedPoint per step).
    """

    site: str
    surface: Locus
    weight: float = 1.0
    active: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.site, str) or not self.site:
            raise GeoTrackError(f"SiteConstraint site must be a site name; got {self.site!r}")
        if not hasattr(self.surface, "linear_rows"):
            raise GeoTrackError(
                f"SiteConstraint surface must be a Plane, Sphere, Cylinder, ImplicitSurface, "
                f"Curve or FixedPoint; got {type(self.surface).__name__}"
            )
        w = self.weight
        if isinstance(w, bool) or not isinstance(w, int | float | np.integer | np.floating):
            raise GeoTrackError(f"SiteConstraint weight must be a number; got {w!r}")
        if not (np.isfinite(w) and 0 < w <= MAX_WEIGHT):
            raise GeoTrackError(
                f"SiteConstraint weight must be > 0 and <= {MAX_WEIGHT:g} (relative to the "
                f"pixel block; 1 is the default, 0.01-1e4 the range studied); got {w!r}"
            )
        if self.active is not None:
            object.__setattr__(self, "active", _schedule(self.active, self.site))

    def is_active(self, frame: int) -> bool:
        """Whether the constraint holds in frame ``frame`` (0-based; always when
        ``active`` is None). A frame past the end of ``active`` raises GeoTrackError."""
        if self.active is None:
            return True
        if frame >= len(self.active):
            raise GeoTrackError(
                f"SiteConstraint on {self.site!r}: its active schedule covers "
                f"{len(self.active)} frames, but frame {frame} was tracked; give one bool "
                f"per frame of the clip"
            )
        return bool(self.active[frame])

    def active_frames(self, n: int) -> np.ndarray:
        """(n,) bool: the frames 0..n-1 in which the constraint holds (a copy of the first
        ``n`` of ``active``; all True when ``active`` is None)."""
        return np.ones(n, bool) if self.active is None else self.active[:n].copy()

    def to_dict(self) -> dict:
        d = {"site": self.site, "surface": locus_to_dict(self.surface), "weight": self.weight}
        if self.active is not None:
            d["active"] = self.active.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SiteConstraint:
        return cls(d["site"], locus_from_dict(d["surface"]), d.get("weight", 1.0), d.get("active"))


def _schedule(active, site: str) -> np.ndarray:
    """``SiteConstraint.active`` as a read-only 1-D bool array."""
    a = np.asarray(active)
    if a.ndim != 1 or len(a) == 0 or not (a.dtype == bool or np.isin(a, (0, 1)).all()):
        raise GeoTrackError(
            f"SiteConstraint on {site!r}: active must be None (always) or a 1-D array of "
            f"bools, one per frame; got {np.shape(active)} {a.dtype}"
        )
    a = a.astype(bool)
    a.flags.writeable = False
    return a


def active_constraints(constraints, frame: int) -> tuple:
    """The constraints of ``constraints`` that hold in frame ``frame``."""
    return tuple(c for c in constraints if c.is_active(frame))


def locus_to_dict(locus) -> dict:
    """JSON-ready description of a Plane, Sphere, Cylinder, Curve or FixedPoint."""
    if isinstance(locus, Plane):
        return {"type": "plane", "normal": locus.normal.tolist(), "offset": locus.offset}
    if isinstance(locus, Sphere):
        return {"type": "sphere", "center": locus.center.tolist(), "radius": locus.radius}
    if isinstance(locus, Cylinder):
        return {
            "type": "cylinder",
            "point": locus.point.tolist(),
            "axis": locus.axis.tolist(),
            "radius": locus.radius,
        }
    if isinstance(locus, Curve):
        return {"type": "curve", "a": locus_to_dict(locus.a), "b": locus_to_dict(locus.b)}
    if isinstance(locus, FixedPoint):
        return {"type": "fixed_point", "point": locus.point.tolist()}
    raise GeoTrackError(f"cannot serialise a {type(locus).__name__} (user functions do not save)")


def locus_from_dict(d: dict):
    """Inverse of :func:`locus_to_dict`."""
    kind = d.get("type")
    if kind == "plane":
        return Plane(d["normal"], d["offset"])
    if kind == "sphere":
        return Sphere(d["center"], d["radius"])
    if kind == "cylinder":
        return Cylinder(d["point"], d["axis"], d["radius"])
    if kind == "curve":
        return Curve(locus_from_dict(d["a"]), locus_from_dict(d["b"]))
    if kind == "fixed_point":
        return FixedPoint(d["point"])
    raise GeoTrackError(
        f"unknown locus type {kind!r}; expected plane, sphere, cylinder, curve or fixed_point"
    )
