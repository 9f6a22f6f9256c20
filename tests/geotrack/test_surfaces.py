"""Constraint loci: their rows move a point onto them (eq. 8, section 2.3)."""

import numpy as np
import pytest

from geotrack import (
    Curve,
    Cylinder,
    FixedPoint,
    GeoTrackError,
    ImplicitSurface,
    Plane,
    SiteConstraint,
    Sphere,
    locus_from_dict,
    locus_to_dict,
)

RNG = np.random.default_rng(1234)
POINTS = RNG.uniform(-1, 1, (30, 3)) + np.array([0, 0, 2.0])

LOCI = {
    "plane": Plane([0.2, -0.3, 1.0], 0.7),
    "sphere": Sphere([0.1, 0.2, 1.9], 0.8),
    "cylinder": Cylinder([0.5, 0.0, 0.0], [0.0, 0.1, 1.0], 0.6),
    "curve": Curve(Cylinder([0, 0, 0], [0, 0, 1], 0.9), Plane([0, 0, 1], 1.5)),
    "fixed_point": FixedPoint([0.3, 0.2, 1.1]),
}


@pytest.mark.parametrize("name", ["plane", "sphere", "cylinder", "curve", "fixed_point"])
def test_minimum_norm_step_of_rows_lands_on_the_locus(name):
    locus = LOCI[name]
    A, b = locus.linear_rows(POINTS)
    moved = POINTS.copy()
    for _ in range(8):  # curved loci need a few re-linearisations (tangent plane re-taken)
        A, b = locus.linear_rows(moved)
        moved = moved + np.stack([np.linalg.lstsq(a, r, rcond=None)[0] for a, r in zip(A, b)])
    np.testing.assert_allclose(locus.distance(moved), 0, atol=1e-9)


def test_plane_row_is_eq8():
    plane = LOCI["plane"]
    A, b = plane.linear_rows(POINTS)
    np.testing.assert_allclose(A[:, 0], np.tile(plane.normal, (len(POINTS), 1)))
    np.testing.assert_allclose(b[:, 0], plane.offset - POINTS @ plane.normal)


def test_implicit_surface_matches_the_equivalent_sphere():
    sphere = LOCI["sphere"]
    implicit = ImplicitSurface(
        value=lambda x: np.sum((x - sphere.center) ** 2, 1) - sphere.radius**2,
        gradient=lambda x: 2 * (x - sphere.center),
    )
    np.testing.assert_allclose(
        implicit.signed_distance(POINTS), sphere.signed_distance(POINTS), atol=1e-9
    )
    for got, want in zip(implicit.tangent_plane(POINTS), sphere.tangent_plane(POINTS)):
        np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize("name", ["plane", "sphere", "cylinder", "curve", "fixed_point"])
def test_dict_round_trip(name):
    locus = LOCI[name]
    back = locus_from_dict(locus_to_dict(locus))
    np.testing.assert_allclose(back.distance(POINTS), locus.distance(POINTS), atol=1e-12)


def test_bad_loci_are_named():
    with pytest.raises(GeoTrackError, match="non-zero"):
        Plane([0, 0, 0], 1.0)
    with pytest.raises(GeoTrackError, match="positive"):
        Cylinder([0, 0, 0], [0, 0, 1], -0.1)
    with pytest.raises(GeoTrackError, match="positive"):
        Sphere([0, 0, 0], 0.0)
    with pytest.raises(GeoTrackError, match="unknown locus type 'cone'"):
        locus_from_dict({"type": "cone"})
    with pytest.raises(GeoTrackError, match="weight must be > 0"):
        SiteConstraint("grip_r", LOCI["plane"], weight=-1)


_P = Plane([0, 0, 1], 1.0)
_CYL = Cylinder([0, 0, 0], [0, 0, 1], 0.5)
_BALL = Sphere([0, 0, 0], 1.0)


@pytest.mark.parametrize(
    ("a", "b", "match"),
    [
        (_P, _P, "a and b are the same surface object"),
        (
            _P,
            Plane([0, 0, 2], 2.0),
            r"they are the same plane \(normal \[0.0, 0.0, 1.0\], offset 1\)",
        ),
        (_P, Plane([0, 0, -1], -1.0), "they are the same plane"),
        (_P, Plane([0, 0, 1], 1.3), "the planes are parallel, 0.3 m apart, and never meet"),
        (_P, Sphere([0, 0, 0], 0.5), "the plane misses the sphere by 0.5 m"),
        (Sphere([0, 0, 0], 1.0), _P, "the plane only touches the sphere"),
        (Cylinder([0, 0, 0], [1, 0, 0], 0.5), _P, "the plane misses the cylinder by 0.5 m"),
        (_BALL, Sphere([0, 0, 0], 1.0), "they are the same sphere"),
        (_BALL, Sphere([3, 0, 0], 1.0), "the spheres miss each other by 1 m"),
        (_BALL, Sphere([0, 0, 0], 0.5), "the spheres miss each other by 0.5 m"),  # inside
        (_BALL, Cylinder([0, 0, 0], [0, 0, 1], 1.0), "the sphere only touches the cylinder"),
        (_BALL, Cylinder([5, 0, 0], [0, 0, 1], 0.5), "the sphere misses the cylinder by 3.5 m"),
        (_CYL, Cylinder([0, 0, 0], [0, 0, -2], 0.5), "they are the same cylinder"),
        (_CYL, Cylinder([0, 0, 0], [0, 0, 1], 0.7), "the cylinders miss each other by 0.2 m"),
    ],
)
def test_a_curve_of_surfaces_that_do_not_cross_is_refused(a, b, match):
    with pytest.raises(GeoTrackError, match="the surfaces must cross in a curve, but " + match):
        Curve(a, b)
    with pytest.raises(GeoTrackError, match="must cross"):  # a saved description too
        locus_from_dict({"type": "curve", "a": locus_to_dict(a), "b": locus_to_dict(b)})


@pytest.mark.parametrize(
    ("a", "b"),
    [
        (_P, Plane([0, 1, 0], 0.0)),  # a line
        (_P, Plane([0, 1e-6, 1], 0.0)),  # nearly parallel still cross (far away)
        (_CYL, _P),  # the door's circle
        (Cylinder([0, 0, 0], [1, 0, 0], 1.5), _P),  # two lines along the axis
        (_P, Sphere([0, 0, 0], 2.0)),
        (_BALL, Sphere([1, 0, 0], 1.0)),
        (_BALL, Cylinder([0, 0, 0], [0, 0, 1], 0.5)),
        (_CYL, Cylinder([0.5, 0, 0], [0, 0, 1], 0.5)),  # parallel axes: two lines
        (_CYL, Cylinder([0, 0, 0], [1, 0, 0], 0.5)),  # skew axes: not checked
    ],
)
def test_surfaces_that_cross_make_a_curve(a, b):
    assert Curve(a, b).distance(POINTS).shape == (len(POINTS),)


def test_a_curve_needs_two_surfaces():
    with pytest.raises(GeoTrackError, match="Curve b must be a surface.*got FixedPoint"):
        Curve(_P, FixedPoint([0, 0, 1]))
    with pytest.raises(GeoTrackError, match="Curve a must be a surface.*got Curve"):
        Curve(LOCI["curve"], _P)


@pytest.mark.parametrize("weight", [0.0, -1.0, 1.1e6, 1e12, float("nan"), float("inf")])
def test_a_weight_outside_0_to_1e6_is_refused(weight):
    # measured on the arm clip: 1e2-1e7 track alike, from 1e8 every solve is NaN (LOST)
    with pytest.raises(GeoTrackError, match=r"weight must be > 0 and <= 1e\+06"):
        SiteConstraint("palm", _P, weight)


@pytest.mark.parametrize("weight", ["1", None, True])
def test_a_weight_must_be_a_number(weight):
    with pytest.raises(GeoTrackError, match="weight must be a number"):
        SiteConstraint("palm", _P, weight)


@pytest.mark.parametrize("weight", [1e-2, 1, np.float32(3.0), 1e6])
def test_weights_in_range_are_kept(weight):
    assert SiteConstraint("palm", _P, weight).weight == weight
