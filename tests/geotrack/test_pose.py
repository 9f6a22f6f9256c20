"""geotrack.initial_pose: the first pose from clicked points (reprojection least squares)."""

from pathlib import Path

import numpy as np
import pytest

import geotrack
from geotrack.pose import initial_pose
from tests.geotrack.conftest import ARM_Q0


def _keypoints(camera, model, q, names, noise_px=0.0, seed=1234):
    rng = np.random.default_rng(seed)
    out = {}
    for n in names:
        if n in model.site_names:
            p = model.site_positions(q, [n])[0]
        else:
            p = model.body_positions(q)[model.body_names.index(n)]
        out[n] = tuple(camera.project(p)[0] + rng.normal(0, noise_px, 2))
    return out


def test_arm_pose_is_recovered_from_three_points(arm, arm_camera):
    q = ARM_Q0 + np.array([0.2, -0.1, 0.3, -0.2, 0.3])
    kp = _keypoints(arm_camera, arm, q, ["palm", "lower", "hand"])
    fit = initial_pose(arm_camera, arm, kp, ARM_Q0)
    assert fit.success
    np.testing.assert_allclose(fit.qpos, q, atol=1e-5)  # measured 1.4e-6 rad
    assert fit.residual_px < 1e-4 and set(fit.residuals_px) == set(kp)


@pytest.fixture(scope="module")
def door():
    sim_scenes = pytest.importorskip("sim_scenes")
    seq = sim_scenes.render("door", n_frames=46, width=320, height=240)
    path = Path(sim_scenes.__file__).with_name("body.xml")  # the body as a file on disk
    return seq, path


def test_door_arm_is_recovered_from_sites_and_joint_centres(door):
    seq, path = door
    model = geotrack.BodyModel.from_file(path, tracked_joints=seq.tracked_joints)
    truth = seq.qpos[45]
    kp = _keypoints(seq.camera, model, truth, model.site_names + model.body_names)
    fit = initial_pose(seq.camera, model, kp, seq.qpos[0])  # start: the first frame's pose
    moved = np.degrees(np.abs(model.difference(truth, seq.qpos[0]))).max()
    err = np.degrees(np.abs(model.difference(fit.qpos, truth))).max()
    assert moved > 10  # the arm has moved since frame 0: measured 30 degrees
    assert err < 1e-3  # measured 3e-6 degrees
    assert fit.residual_px < 1e-3


def test_whole_body_with_noisy_clicks(door):
    seq, path = door
    model = geotrack.BodyModel.from_file(path)
    truth = seq.qpos[45]
    rng = np.random.default_rng(1234)
    # every coordinate ~6 degrees (or 10 cm) off: joint centres up to 34 cm away
    guess = model.integrate(truth, rng.normal(0, 0.1, model.n_dofs))
    kp = _keypoints(seq.camera, model, truth, model.site_names + model.body_names, noise_px=0.5)
    fit = initial_pose(seq.camera, model, kp, guess)
    xpos_err = np.linalg.norm(model.body_positions(fit.qpos) - model.body_positions(truth), axis=1)
    # 0.5 px of click noise at 320x240 (~1 cm at 2.5 m): measured residual 0.48 px RMS and
    # joint centres within 21 mm (depth is the weak direction); bars 1.5x
    assert 0.2 < fit.residual_px < 0.72
    assert xpos_err.max() < 0.031


def test_bad_keypoints_are_refused(arm, arm_camera):
    with pytest.raises(geotrack.GeoTrackError, match="neither a site nor a body"):
        initial_pose(arm_camera, arm, {"nose": (1.0, 2.0)})
    with pytest.raises(geotrack.GeoTrackError, match="non-empty mapping"):
        initial_pose(arm_camera, arm, {})
    with pytest.raises(geotrack.GeoTrackError, match="finite"):
        initial_pose(arm_camera, arm, {"palm": (np.nan, 2.0)})
    distorted = geotrack.Camera(
        arm_camera.K, arm_camera.R, arm_camera.t, 160, 120, [0.1, 0.0, 0.0, 0.0]
    )
    with pytest.raises(geotrack.GeoTrackError, match="pinhole"):
        initial_pose(distorted, arm, {"palm": (1.0, 2.0)})
