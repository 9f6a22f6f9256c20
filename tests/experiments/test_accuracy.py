"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (seed 0, no noise, shading on, the scene's
own constraints) and tracked by the robust default tracker without ("gradient") and with
("constrained") the known constraints, through ``experiments.run.run_scene``.

Bounds = measured value + margin; every assert says what was measured (2026-12-12, tracker
92f2569, scenes d2aafe6, via ``run_scene(scene, n_frames=40, width=320, height=240)``).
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
    # measured: MPJPE 62.5 mm vs 22.0 mm → ratio 2.8
    assert grad["mpjpe_mm"] / cons["mpjpe_mm"] > 1.6
    # measured: ski contact-site error 160.7 mm vs 42.8 mm → ratio 3.8
    assert grad["site_err_mm"] / cons["site_err_mm"] > 1.8
    # measured: distance of the ski sites to the true slope 110.6 mm vs 0.138 mm → ratio 800
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 50.0
    # measured: joint-angle RMSE 10.5 deg vs 6.02 deg → ratio 1.7
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 1.2


def test_ski_constrained_absolute_bounds(ski):
    cons = ski.row("constrained")
    assert cons["mpjpe_mm"] < 33.0  # measured 22.0 mm
    assert cons["site_err_mm"] < 64.0  # measured 42.8 mm
    assert cons["site_violation_mm"] < 0.25  # measured 0.138 mm
    assert cons["joint_rmse_deg"] < 9.0  # measured 6.02 deg
    assert cons["lost_frame"] == -1  # measured: never lost (gradient-only: lost at frame 19)
    # one plane leaves the drift parallel to the slope (paper, sec. 4.1): measured, the
    # parallel component is 99.99 % of the remaining site error (42.781 of 42.783 mm)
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
