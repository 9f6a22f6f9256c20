"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (seed 0, no noise, shading on, the scene's
own constraints) and tracked by the robust default tracker without ("gradient") and with
("constrained") the known constraints, through ``experiments.run.run_scene``.

Bounds = measured value + margin. Absolute errors: 1.5x the measured value (the tracker is
deterministic for a given build, but BLAS threading and small tracker changes move the
numbers by tens of percent on these short clips). Ratios gradient / constrained: the
measured ratio divided by ~2.5, so the test fails only if the constraints lose most of
their benefit.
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
    # measured 2026-12-12 (tracker 3eeb9d9): MPJPE 474.7 mm vs 64.4 mm → ratio 7.4
    assert grad["mpjpe_mm"] / cons["mpjpe_mm"] > 3.0
    # measured: ski contact-site error 393.5 mm vs 49.8 mm → ratio 7.9
    assert grad["site_err_mm"] / cons["site_err_mm"] > 3.0
    # measured: distance of the ski sites to the true slope 77.8 mm vs 3.26 mm → ratio 24
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 8.0


def test_ski_constrained_absolute_bounds(ski):
    cons = ski.row("constrained")
    assert cons["mpjpe_mm"] < 97.0  # measured 64.4 mm (2026-12-12)
    assert cons["site_err_mm"] < 75.0  # measured 49.8 mm
    assert cons["site_violation_mm"] < 5.0  # measured 3.26 mm
    assert cons["joint_rmse_deg"] < 21.0  # measured 13.7 deg
    # the one-plane constraint leaves the drift parallel to the slope (paper, sec. 4.1):
    # nearly all the remaining site error is parallel to the plane
    assert cons["site_parallel_mm"] > 0.9 * cons["site_err_mm"]


@pytest.fixture(scope="module")
def door():
    return run_scene("door", methods=["gradient", "constrained"], **CLIP)


def test_door_constraints_beat_gradient_only(door):
    grad, cons = door.row("gradient"), door.row("constrained")
    # measured 2026-12-12 (door 91b637d): hand (grip_r) error 2.11 mm vs 0.194 mm → ratio 10.9
    assert grad["site_err_mm"] / cons["site_err_mm"] > 4.0
    # measured: distance of the hand to the true arc 1.81 mm vs 0.0116 mm → ratio 156
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 20.0
    # measured: joint-angle RMSE 1.03 deg vs 0.283 deg → ratio 3.6
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 1.5
    # measured: MPJPE of the moving bodies (spine, arms) 0.290 mm vs 0.263 mm: in 40 frames
    # the door has only started to open and both track the arm's joint centres to < 1 mm,
    # so here the constraint must not make them worse (no factor to expect yet)
    assert cons["mpjpe_moving_mm"] < 1.2 * grad["mpjpe_moving_mm"]


def test_door_constrained_absolute_bounds(door):
    cons = door.row("constrained")
    assert cons["site_err_mm"] < 0.3  # measured 0.194 mm (2026-12-12)
    assert cons["site_violation_mm"] < 0.05  # measured 0.0116 mm
    assert cons["joint_rmse_deg"] < 0.45  # measured 0.283 deg
    assert cons["mpjpe_moving_mm"] < 0.4  # measured 0.263 mm
    assert cons["lost_frame"] == -1
