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
    with pytest.raises(GeoTrackError, match="weight"):
        SiteConstraint("grip_r", LOCI["plane"], weight=-1)
