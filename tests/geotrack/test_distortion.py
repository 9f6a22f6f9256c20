"""Lens distortion: frames of a distorted camera, undistorted with Camera.undistorter(), put
the model where the pinhole camera sees it, and track like pinhole frames.

The distorted frames are synthetic: a pinhole render resampled with cv2.remap at
``camera.undistort_pixels`` of every raw pixel (where a raw pixel's ray meets the pinhole
image), with known OpenCV coefficients.
"""

import cv2
import numpy as np
import pytest

import geotrack
from geotrack.visibility import ModelRenderer
from tests.geotrack.conftest import arm_motion, render_clip

# Strong barrel distortion, as a wide-angle webcam has: 17.6 px at the corners of 160x120.
DIST = np.array([-0.45, 0.15, 0.001, -0.0015, 0.0])


@pytest.fixture(scope="module")
def distorted_camera(arm_camera):
    c = arm_camera
    return geotrack.Camera(c.K, c.R, c.t, c.width, c.height, DIST)


def distort(images, camera: geotrack.Camera, interpolation=cv2.INTER_LINEAR):
    """Raw (distorted) images from pinhole images (T, H, W[, 3])."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float32)
    raw = np.stack([u.ravel(), v.ravel()], 1)
    src = camera.undistort_pixels(raw).astype(np.float32)
    mx = src[:, 0].reshape(u.shape)
    my = src[:, 1].reshape(u.shape)
    return np.stack(
        [cv2.remap(im, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE) for im in images]
    )


def test_the_synthetic_distortion_is_large(distorted_camera):
    corner = np.array([[0.0, 0.0]])
    shift = np.linalg.norm(distorted_camera.distort_pixels(corner) - corner)
    assert shift > 12  # measured 17.6 px


def test_undistorted_model_pixels_land_on_the_pinhole_silhouette(arm, arm_camera, distorted_camera):
    renderer = ModelRenderer(arm, arm_camera)
    try:
        mask = (renderer.geoms_and_depth(arm_motion(1)[0])[0] >= 0).astype(np.uint8)
    finally:
        renderer.close()
    raw = distort(mask[None], distorted_camera, cv2.INTER_NEAREST)[0]
    back = distorted_camera.undistorter()(raw)

    def iou(a, b):
        return np.sum((a > 0) & (b > 0)) / np.sum((a > 0) | (b > 0))

    assert iou(raw, mask) < 0.93  # the lens moves the arm: measured IoU 0.90
    assert iou(back, mask) > 0.97  # undistorted, it is back: measured 0.99 (edge pixels)


def test_raw_pixels_of_a_point_map_to_its_pinhole_projection(arm, arm_camera, distorted_camera):
    q = arm_motion(1)[0]
    palm = arm.site_positions(q, ["palm"])
    uv = arm_camera.project(palm)
    raw_uv = distorted_camera.distort_pixels(uv)
    assert np.linalg.norm(raw_uv - uv) > 1.0  # the lens moves it (measured 1.5 px)
    np.testing.assert_allclose(distorted_camera.undistort_pixels(raw_uv), uv, atol=1e-4)


def test_trackers_refuse_a_distorted_camera(arm, distorted_camera, arm_clip):
    frames, qpos = arm_clip
    with pytest.raises(geotrack.GeoTrackError, match="undistorter"):
        geotrack.Tracker(distorted_camera, arm, qpos[0])


@pytest.mark.slow
def test_undistorted_frames_track_like_pinhole_frames(arm, arm_camera, distorted_camera):
    qpos = arm_motion(20)
    frames = render_clip(arm, arm_camera, qpos)
    raw = distort(frames, distorted_camera)
    undistort = distorted_camera.undistorter()
    assert undistort.camera.distorted is False

    def palm_err_mm(result):
        est = np.stack([arm.site_positions(q, ["palm"])[0] for q in result.qpos])
        true = np.stack([arm.site_positions(q, ["palm"])[0] for q in qpos])
        return np.linalg.norm(est - true, axis=1).mean() * 1000

    pinhole = geotrack.track(frames, arm_camera, arm, qpos[0])
    fixed = geotrack.track(undistort.frames(raw), undistort.camera, arm, qpos[0])
    ignored = geotrack.track(raw, arm_camera, arm, qpos[0])  # the lens left in
    # measured 2026-12-15 (20 frames, 160x120, mean palm error): pinhole 2.10 mm,
    # undistorted 2.51 mm (two resamplings blur the texture), raw frames with the pinhole
    # camera 6.73 mm. Bars: within 1 mm of pinhole; ignoring the lens at least 2x worse.
    assert palm_err_mm(fixed) < palm_err_mm(pinhole) + 1.0
    assert palm_err_mm(ignored) > 2 * palm_err_mm(fixed)
