"""The user's input files (geotrack.formats): q0, constraints, options, keypoints."""

import json

import numpy as np
import pytest

import geotrack
from geotrack import GeoTrackError, formats


def _write(tmp_path, obj, name="f.json"):
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return path


def _fails(match, fn, path):
    with pytest.raises(GeoTrackError, match=match) as info:
        fn(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


# -- q0 -----------------------------------------------------------------------------------
def test_q0_by_qpos_and_by_joints_agree(tmp_path, free_body):
    q = np.array(free_body.model.qpos0, float)
    q[:3] = [0.1, -0.2, 0.3]
    q[3:7] = [np.cos(0.2), 0, 0, np.sin(0.2)]
    knee = free_body.model.joint("knee").qposadr[0]
    q[knee] = -0.4
    by_qpos = formats.load_q0(_write(tmp_path, {"qpos": q.tolist()}), free_body)
    path = formats.save_q0(tmp_path / "q0.json", free_body, q)
    by_joints = formats.load_q0(path, free_body)
    np.testing.assert_allclose(by_qpos, q)
    np.testing.assert_allclose(by_joints, q)
    assert set(json.loads(path.read_text())["joints"]) == set(free_body.joint_names)


def test_q0_joints_not_named_keep_the_default(tmp_path, free_body):
    q = formats.load_q0(_write(tmp_path, {"joints": {"knee": -0.5}}), free_body)
    ref = np.array(free_body.model.qpos0, float)
    ref[free_body.model.joint("knee").qposadr[0]] = -0.5
    np.testing.assert_allclose(q, ref)


def test_q0_quaternions_are_normalised(tmp_path, free_body):
    q = formats.load_q0(_write(tmp_path, {"joints": {"hip": [2, 0, 0, 0]}}), free_body)
    adr = free_body.model.joint("hip").qposadr[0]
    np.testing.assert_allclose(q[adr : adr + 4], [1, 0, 0, 0])


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ([1, 2], 'expected \\{"qpos"'),
        ({"qpos": [0.0, 1.0]}, "'qpos' must hold 13 numbers"),
        ({"qpos": [0.0] * 12 + ["x"]}, "'qpos' must be finite numbers"),
        ({"joints": {"elbow": 0.3}}, "unknown joint 'elbow'"),
        ({"joints": {"hip": 0.3}}, "joints.hip is a ball joint and needs 4 numbers"),
        ({"joints": {"root": [0, 0, 0]}}, "joints.root is a free joint and needs 7"),
        ({"joints": {"hip": [0, 0, 0, 0]}}, "quaternion of joint 'hip' is zero"),
        ({"qpos": [0.0] * 13, "joints": {}}, "expected"),
    ],
)
def test_bad_q0_files(tmp_path, free_body, obj, match):
    _fails(match, lambda p: formats.load_q0(p, free_body), _write(tmp_path, obj))


# -- constraints --------------------------------------------------------------------------
def test_constraints_round_trip_every_locus(tmp_path, free_body):
    cons = (
        geotrack.SiteConstraint("heel", geotrack.Plane([0, 0, 1], -0.6), 2.0),
        geotrack.SiteConstraint("heel", geotrack.Sphere([0, 0, 0], 0.5)),
        geotrack.SiteConstraint("top", geotrack.Cylinder([0, 0, 0], [0, 0, 1], 0.1)),
        geotrack.SiteConstraint("top", geotrack.FixedPoint([0.05, 0.02, 0.05])),
        geotrack.SiteConstraint(
            "heel",
            geotrack.Curve(
                geotrack.Cylinder([0, 0, 0], [0, 0, 1], 0.02), geotrack.Plane([0, 0, 1], -0.6)
            ),
            0.5,
        ),
    )
    back = formats.load_constraints(formats.save_constraints(tmp_path / "c.json", cons), free_body)
    assert [c.site for c in back] == [c.site for c in cons]
    assert [c.weight for c in back] == [c.weight for c in cons]
    for a, b in zip(cons, back, strict=True):
        assert geotrack.locus_to_dict(a.surface) == geotrack.locus_to_dict(b.surface)


def test_a_plane_may_be_given_by_normal_and_point(tmp_path, free_body):
    items = [{"site": "heel", "type": "plane", "normal": [0, 0, 2], "point": [1, 2, -0.6]}]
    (c,) = formats.load_constraints(_write(tmp_path, items), free_body)
    np.testing.assert_allclose([*c.surface.normal, c.surface.offset], [0, 0, 1, -0.6])
    assert c.weight == 1.0


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ({"site": "heel"}, "expected a list"),
        ([{"type": "plane"}], "item 0: expected an object with 'site'"),
        ([{"site": "toe", "type": "plane"}], "item 0: unknown site 'toe'"),
        ([{"site": "heel", "type": "cone"}], "item 0 \\(site 'heel'\\): 'type' must be one of"),
        ([{"site": "heel", "type": "sphere", "center": [0, 0, 0]}], "missing \\['radius'\\]"),
        (
            [{"site": "heel", "type": "sphere", "center": [0, 0, 0], "radius": 1, "r": 2}],
            "unknown \\['r'\\]",
        ),
        (
            [{"site": "heel", "type": "sphere", "center": [0, 0], "radius": 1}],
            "Sphere center must be 3",
        ),
        (
            [{"site": "heel", "type": "sphere", "center": [0, 0, 0], "radius": -1}],
            "radius must be positive",
        ),
        (
            [{"site": "heel", "type": "fixed_point", "point": [0, 0, 0], "weight": -1}],
            "'weight' must be",
        ),
        (
            [
                {
                    "site": "heel",
                    "type": "curve",
                    "a": {"type": "fixed_point", "point": [0, 0, 0]},
                    "b": {},
                }
            ],
            "item 0 \\(site 'heel'\\).a: 'type' must be one of \\['plane', 'sphere', 'cylinder'\\]",
        ),
    ],
)
def test_bad_constraint_files(tmp_path, free_body, obj, match):
    _fails(match, lambda p: formats.load_constraints(p, free_body), _write(tmp_path, obj))


# -- options ------------------------------------------------------------------------------
def test_options_presets_and_fields(tmp_path):
    opt = formats.load_options(_write(tmp_path, {"preset": "paper", "smoothing_sigma": 1.5}))
    assert opt == geotrack.TrackerOptions.paper(smoothing_sigma=1.5)
    assert formats.load_options(_write(tmp_path, {})) == geotrack.TrackerOptions()


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ({"preset": "fast"}, "'preset' must be one of"),
        ({"iteration": 3}, "unknown option\\(s\\) \\['iteration'\\]"),
        ({"iterations": 0}, "TrackerOptions.iterations must be an int >= 1"),
        ([1], "expected a JSON object"),
    ],
)
def test_bad_option_files(tmp_path, obj, match):
    _fails(match, formats.load_options, _write(tmp_path, obj))


# -- keypoints ----------------------------------------------------------------------------
def test_keypoints_of_sites_and_bodies(tmp_path, free_body):
    kp = formats.load_keypoints(_write(tmp_path, {"heel": [10, 20.5], "pelvis": [3, 4]}), free_body)
    assert kp == {"heel": (10.0, 20.5), "pelvis": (3.0, 4.0)}


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ({}, "at least one point"),
        ({"nose": [1, 2]}, "'nose' is neither a site nor a body"),
        ({"heel": [1, 2, 3]}, "'heel' must be \\[u, v\\]"),
    ],
)
def test_bad_keypoint_files(tmp_path, free_body, obj, match):
    _fails(match, lambda p: formats.load_keypoints(p, free_body), _write(tmp_path, obj))


def test_malformed_json_names_line_and_column(tmp_path, free_body):
    path = tmp_path / "q0.json"
    path.write_text('{"qpos": [1, 2,\n ]}')
    _fails("not valid JSON .* line 2", lambda p: formats.load_q0(p, free_body), path)


def test_estimate_options_take_json_lists_and_name_unknown_fields():
    tracker = geotrack.TrackerOptions(pyramid_levels=2)
    opt = formats.estimate_options_from_dict({"max_rounds": 7, "scan": [0.8, 1.25]}, tracker)
    assert opt.max_rounds == 7 and opt.scan == (0.8, 1.25) and opt.tracker is tracker
    with pytest.raises(GeoTrackError, match=r"unknown option\(s\) \['tracker'\].*--options"):
        formats.estimate_options_from_dict({"tracker": {}}, tracker)
