"""SurfacePrior: what a user states about a constraint surface, checked and JSON round-tripped."""

import json

import pytest

from geotrack import PRIOR_FAMILIES, GeoTrackError, SurfacePrior
from geotrack.estimate import FAMILIES


def test_families_are_the_estimators_plus_point_and_contact():
    assert PRIOR_FAMILIES == (*FAMILIES, "point", "contact")


@pytest.mark.parametrize(
    "prior",
    [
        SurfacePrior(("ski_l_tip", "ski_r_tip"), "plane"),
        SurfacePrior("grip_r", "circle", direction=(0.0, 0.0, 2.0), weight=0.5),
        SurfacePrior(("heel_l", "toe_l"), "point"),
        SurfacePrior(("heel_l", "toe_l"), "contact", direction=(0.0, 0.0, 1.0)),
    ],
)
def test_json_round_trip(prior):
    back = SurfacePrior.from_dict(json.loads(json.dumps(prior.to_dict())))
    assert back == prior


def test_normalises_sites_and_direction():
    p = SurfacePrior("grip_r", "circle", direction=[0, 0, 2])
    assert p.sites == ("grip_r",) and p.direction == (0.0, 0.0, 1.0) and p.weight == 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sites": (), "family": "plane"}, "sites must be a non-empty sequence of site names"),
        ({"sites": ("a", "a"), "family": "plane"}, "sites must be distinct"),
        ({"sites": ("a",), "family": "cone"}, "family must be one of plane, sphere, cylinder"),
        ({"sites": ("a",), "family": "sphere", "direction": (0, 0, 1)}, "no meaning for"),
        ({"sites": ("a",), "family": "point", "direction": (0, 0, 1)}, "no meaning for"),
        ({"sites": ("a",), "family": "plane", "direction": (0, 0, 0)}, "non-zero vector"),
        ({"sites": ("a",), "family": "plane", "weight": 0.0}, "weight must be > 0"),
    ],
)
def test_bad_priors_are_named(kwargs, match):
    with pytest.raises(GeoTrackError, match=match):
        SurfacePrior(**kwargs)


def test_from_dict_names_what_is_missing():
    with pytest.raises(GeoTrackError, match="needs 'sites' and 'family'"):
        SurfacePrior.from_dict({"sites": ["a"]})
