"""Camera.from_opencv, Camera.save / Camera.load (JSON) and their one-line errors."""

import json

import cv2
import numpy as np
import pytest

from geotrack import Camera, GeoTrackError

K = np.array([[420.0, 0, 161.2], [0, 415.0, 118.7], [0, 0, 1]])
DIST = np.array([-0.21, 0.06, 0.0012, -0.0008, -0.004])
RVEC = np.array([0.1, -0.4, 0.05])
TVEC = np.array([0.2, -0.1, 2.5])


def test_from_opencv_projects_like_cv2_project_points():
    cam = Camera.from_opencv(K, None, RVEC, TVEC, 320, 240)
    pts = np.random.default_rng(1234).uniform(-0.4, 0.4, (30, 3))
    ref, _ = cv2.projectPoints(pts, RVEC, TVEC, K, None)
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)


def test_distort_pixels_matches_cv2_project_points_with_distortion():
    cam = Camera.from_opencv(K, DIST, RVEC, TVEC, 320, 240)
    pts = np.random.default_rng(1234).uniform(-0.4, 0.4, (30, 3))
    ref, _ = cv2.projectPoints(pts, RVEC, TVEC, K, DIST)
    np.testing.assert_allclose(cam.distort_pixels(cam.project(pts)), ref.reshape(-1, 2), atol=1e-9)
    # and back: undistort_pixels inverts it (iterative, to well under a millipixel)
    back = cam.undistort_pixels(ref.reshape(-1, 2))
    np.testing.assert_allclose(back, cam.project(pts), atol=1e-4)


def test_zero_distortion_is_no_distortion():
    cam = Camera.from_opencv(K, np.zeros(5), RVEC, TVEC, 320, 240)
    assert not cam.distorted and "dist" not in cam.to_dict()


@pytest.mark.parametrize("dist", [None, DIST])
def test_json_round_trip(tmp_path, dist):
    cam = Camera.from_opencv(K, dist, RVEC, TVEC, 320, 240)
    back = Camera.load(cam.save(tmp_path / "camera.json"))
    for name in ("K", "R", "t", "dist"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cam, name))
    assert (back.width, back.height) == (320, 240)


def test_rvec_tvec_are_accepted_instead_of_r_t(tmp_path):
    path = tmp_path / "camera.json"
    d = {"K": K.tolist(), "dist": DIST.tolist(), "rvec": RVEC.tolist(), "tvec": TVEC.tolist()}
    path.write_text(json.dumps(d | {"width": 320, "height": 240}))
    cam = Camera.load(path)
    np.testing.assert_allclose(cam.R, cv2.Rodrigues(RVEC)[0])
    np.testing.assert_allclose(cam.t, TVEC)
    np.testing.assert_allclose(cam.dist, DIST)


def _good():
    cam = Camera.from_opencv(K, DIST, RVEC, TVEC, 320, 240)
    return cam.to_dict()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda d: d.pop("K"), "missing key 'K'"),
        (lambda d: d.pop("width"), "missing key 'width'"),
        (lambda d: d.update(K=[[1, 0], [0, 1]]), "'K' must be finite numbers of shape \\(3, 3\\)"),
        (lambda d: d.update(t=[0, "a", 1]), "'t' must be finite numbers"),
        (lambda d: d.update(width=-3), "'width' must be a positive integer"),
        (lambda d: d.update(dist=[0.1, 0.2, 0.3]), "'dist' must hold 4, 5, 8, 12 or 14"),
        (lambda d: d.update(focal=500), "unknown key\\(s\\) \\['focal'\\]"),
        (lambda d: d.update(R=np.diag([1, 1, -1]).tolist()), "rotation"),
    ],
)
def test_bad_camera_files_name_the_file_and_key(tmp_path, change, match):
    d = _good()
    change(d)
    path = tmp_path / "cam.json"
    path.write_text(json.dumps(d))
    with pytest.raises(GeoTrackError, match=match) as info:
        Camera.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_unreadable_camera_files_are_named(tmp_path):
    with pytest.raises(GeoTrackError, match="camera file .*nope.json.* does not exist"):
        Camera.load(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"K": [1, 2,}')
    with pytest.raises(GeoTrackError, match="bad.json: not valid JSON .*line 1"):
        Camera.load(bad)


def test_a_rotation_rounded_to_six_decimals_is_accepted(tmp_path):
    cam = Camera.from_opencv(K, None, RVEC, TVEC, 320, 240)
    d = cam.to_dict()
    d["R"] = np.round(cam.R, 6).tolist()
    path = tmp_path / "cam.json"
    path.write_text(json.dumps(d))
    np.testing.assert_allclose(Camera.load(path).R, cam.R, atol=1e-6)


def test_scaled_keeps_the_distortion():
    cam = Camera.from_opencv(K, DIST, RVEC, TVEC, 320, 240)
    np.testing.assert_array_equal(cam.scaled(0.5).dist, DIST)
