"""geotrack.Camera: projection, its derivative, back-projection, MuJoCo conversion."""

import mujoco
import numpy as np
import pytest

from geotrack import Camera, GeoTrackError


def _camera():
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    angle = np.radians(10)
    R = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    return Camera(K, R, np.array([0.1, -0.2, 3.0]), 640, 480)


def test_backproject_inverts_project():
    cam = _camera()
    pts = np.random.default_rng(1234).uniform(-0.5, 0.5, (50, 3))
    pc = cam.to_camera(pts)
    back = cam.backproject(cam.project(pts), pc[:, 2])
    np.testing.assert_allclose(back, pc, atol=1e-12)


def test_projection_jacobian_matches_finite_differences():
    cam = _camera()
    pc = cam.to_camera(np.random.default_rng(1234).uniform(-0.5, 0.5, (20, 3)))
    jac = cam.projection_jacobian(pc)
    eps = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        fd = (cam.project_camera(pc + d) - cam.project_camera(pc - d)) / (2 * eps)
        np.testing.assert_allclose(jac[:, :, k], fd, rtol=1e-6, atol=1e-6)


def test_scaled_camera_matches_half_resolution_pixel_centres():
    cam = _camera()
    half = cam.scaled(0.5)
    p = np.array([[0.2, 0.1, 0.3]])
    # a pixel-index coordinate u at full resolution is (u + 0.5) / 2 - 0.5 at half resolution
    np.testing.assert_allclose(half.project(p), (cam.project(p) + 0.5) / 2 - 0.5, atol=1e-12)
    assert (half.width, half.height) == (320, 240)


def test_from_mujoco_projects_a_geom_onto_its_segmentation():
    xml = """<mujoco><visual><global offwidth="160" offheight="120"/></visual><worldbody>
      <camera name="cam" pos="0.3 -2 1" xyaxes="1 0 0 0 0.45 0.9" fovy="50"/>
      <geom name="ball" type="sphere" size="0.05" pos="0.2 0.1 0.6"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = Camera.from_mujoco(model, data, "cam", 160, 120)
    with mujoco.Renderer(model, 120, 160) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, "cam")
        seg = renderer.render()[..., 0]
    ys, xs = np.nonzero(seg == 0)
    u, v = cam.project(data.geom("ball").xpos)[0]
    # the sphere is symmetric, so its mask centroid is its centre's projection to well
    # under a pixel (perspective skew of a 5 cm ball at ~2 m is ~0.01 px)
    assert abs(xs.mean() - u) < 0.3 and abs(ys.mean() - v) < 0.3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"K": np.eye(2)}, "K \\(3, 3\\)"),
        ({"R": np.diag([1.0, 1.0, -1.0])}, "rotation"),
        ({"t": np.array([np.nan, 0, 0])}, "finite"),
        ({"width": 0}, "positive"),
    ],
)
def test_bad_camera_input_is_named(kwargs, message):
    cam = _camera()
    args = {"K": cam.K, "R": cam.R, "t": cam.t, "width": 640, "height": 480} | kwargs
    with pytest.raises(GeoTrackError, match=message):
        Camera(**args)


def test_dict_round_trip():
    cam = _camera()
    back = Camera.from_dict(cam.to_dict())
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.t, cam.t)
