"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (seed 0, no noise, shading on, the scene's
own constraints) and tracked by the robust default tracker without ("gradient") and with
("constrained") the known constraints, through ``experiments.run.run_scene``.

Bounds = measured value + margin; every assert says what was measured (2026-12-12, tracker
92f2569, scenes ceb21dc, via ``run_scene(scene, n_frames=40, width=320, height=240)``).
Absolute errors: 1.5x the measured value (the tracker is deterministic for a given build;
the margin absorbs small tracker and scene changes, which moved these numbers by up to
~3x during development), sub-0.1 mm violations get an absolute margin. Ratios gradient /
constrained: about half the measured ratio, so the test fails only if the constraints lose
most of their benefit.
"""

import pytest

from experiments.run import run_scene

pytestmark = pytest.mark.slow

CLIP = dict(n_frames=40, width=320, height=240, seed=0, progress=False, jobs=1)


@pytest.fixture(scope="module")
def ski():
    return run_scene("ski", methods=["gradient", "constrained"], **CLIP)


def test_ski_constraints_beat_gradient_only(ski):
    grad, cons = ski.row("gradient"), ski.row("constrained")
    # measured: MPJPE 90.7 mm vs 27.7 mm → ratio 3.3
    assert grad["mpjpe_mm"] / cons["mpjpe_mm"] > 1.8
    # measured: ski contact-site error 86.1 mm vs 36.3 mm → ratio 2.4
    assert grad["site_err_mm"] / cons["site_err_mm"] > 1.5
    # measured: distance of the ski sites to the true slope 10.0 mm vs 0.0122 mm → ratio 830
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 50.0
    # measured: joint-angle RMSE 11.0 deg vs 4.93 deg → ratio 2.2
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 1.4


def test_ski_constrained_absolute_bounds(ski):
    cons = ski.row("constrained")
    assert cons["mpjpe_mm"] < 42.0  # measured 27.7 mm
    assert cons["site_err_mm"] < 55.0  # measured 36.3 mm
    assert cons["site_violation_mm"] < 0.1  # measured 0.0122 mm
    assert cons["joint_rmse_deg"] < 7.5  # measured 4.93 deg
    assert cons["lost_frame"] == -1  # measured: never lost (gradient-only: lost at frame 17)
    # one plane leaves the drift parallel to the slope (paper, sec. 4.1): measured, all but
    # 0.001 % of the remaining site error is parallel to the plane
    assert cons["site_parallel_mm"] > 0.95 * cons["site_err_mm"]


@pytest.fixture(scope="module")
def door():
    return run_scene("door", methods=["gradient", "constrained"], **CLIP)


def test_door_constraints_beat_gradient_only(door):
    grad, cons = door.row("gradient"), door.row("constrained")
    # measured: hand (grip_r) error 2.99 mm vs 0.117 mm → ratio 26
    assert grad["site_err_mm"] / cons["site_err_mm"] > 8.0
    # measured: distance of the hand to the true arc 2.35 mm vs 0.0078 mm → ratio 300
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 50.0
    # measured: joint-angle RMSE 1.51 deg vs 0.201 deg → ratio 7.5
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 3.0
    # measured: MPJPE of the moving bodies (spine, arms) 0.154 mm vs 0.154 mm: in 40 frames
    # the door has only started to open and both track the joint centres to < 1 mm, so
    # there is no factor to expect yet; the constraint must not make them worse
    assert cons["mpjpe_moving_mm"] < 1.2 * grad["mpjpe_moving_mm"]


def test_door_constrained_absolute_bounds(door):
    cons = door.row("constrained")
    assert cons["site_err_mm"] < 0.2  # measured 0.117 mm
    assert cons["site_violation_mm"] < 0.05  # measured 0.0078 mm
    assert cons["joint_rmse_deg"] < 0.3  # measured 0.201 deg
    assert cons["mpjpe_moving_mm"] < 0.25  # measured 0.154 mm
    assert cons["lost_frame"] == -1
