"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (seed 0, no noise, shading on, the scene's
own constraints) and tracked by the robust default tracker without ("gradient") and with
("constrained") the known constraints, through ``experiments.run.run_scene``.

Where the numbers come from: ``run_scene(scene, methods=["gradient", "constrained"],
n_frames=40, width=320, height=240)`` on 2026-12-12, last at tracker 9347a9f / scenes
ef6f90e (the "measured" value in each comment). The tracker and scenes changed several
times that day, and the same measurement then moved within the "range" given. Bounds:
absolute errors 1.5x the largest value seen; ratios gradient / constrained about 2/3 of
the smallest ratio seen, so the test fails only if the constraints lose most of their
benefit or the tracker gets clearly worse.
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
    # measured: MPJPE 63.7 mm vs 22.5 mm → ratio 2.8 (range 2.8–7.4)
    assert grad["mpjpe_mm"] / cons["mpjpe_mm"] > 1.8
    # measured: ski contact-site error 82.5 mm vs 42.2 mm → ratio 2.0 (range 2.0–7.9)
    assert grad["site_err_mm"] / cons["site_err_mm"] > 1.3
    # measured: distance of the ski sites to the true slope 14.5 mm vs 0.011 mm → ratio 1300
    # (range 24–1300)
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 16.0
    # measured: joint-angle RMSE 10.5 deg vs 4.20 deg → ratio 2.5 (range 1.7–2.5)
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 1.15


def test_ski_constrained_absolute_bounds(ski):
    cons = ski.row("constrained")
    assert cons["mpjpe_mm"] < 42.0  # measured 22.5 mm (range 22.0–27.7)
    assert cons["site_err_mm"] < 64.0  # measured 42.2 mm (range 36.3–42.8)
    assert cons["site_violation_mm"] < 0.25  # measured 0.011 mm (range 0.011–0.138)
    assert cons["joint_rmse_deg"] < 9.0  # measured 4.20 deg (range 4.20–6.02)
    assert cons["lost_frame"] == -1  # measured: never lost (gradient-only: lost at frame 20)
    # one plane leaves the drift parallel to the slope (paper, sec. 4.1): measured, the
    # parallel component is 99.99 % of the remaining site error (42.1734 of 42.1734 mm)
    assert cons["site_parallel_mm"] > 0.95 * cons["site_err_mm"]


@pytest.fixture(scope="module")
def door():
    return run_scene("door", methods=["gradient", "constrained"], **CLIP)


def test_door_constraints_beat_gradient_only(door):
    grad, cons = door.row("gradient"), door.row("constrained")
    # measured: hand (grip_r) error 2.72 mm vs 0.143 mm → ratio 19 (range 11–26)
    assert grad["site_err_mm"] / cons["site_err_mm"] > 7.0
    # measured: distance of the hand to the true arc 2.21 mm vs 0.0016 mm → ratio 1400
    # (range 156–1400)
    assert grad["site_violation_mm"] / cons["site_violation_mm"] > 100.0
    # measured: joint-angle RMSE 1.19 deg vs 0.350 deg → ratio 3.4 (range 3.4–7.5)
    assert grad["joint_rmse_deg"] / cons["joint_rmse_deg"] > 2.2
    # measured: MPJPE (of the moving bodies: spine, arms) 0.251 mm vs 0.252 mm: in 40 frames
    # the door has only started to open and both track the joint centres to < 1 mm, so
    # there is no factor to expect yet; the constraint must not make them worse
    assert cons["mpjpe_mm"] < 1.2 * grad["mpjpe_mm"]


def test_door_constrained_absolute_bounds(door):
    cons = door.row("constrained")
    assert cons["site_err_mm"] < 0.29  # measured 0.143 mm (range 0.104–0.194)
    assert cons["site_violation_mm"] < 0.02  # measured 0.0016 mm (range 0.0016–0.0116)
    assert cons["joint_rmse_deg"] < 0.53  # measured 0.350 deg (range 0.201–0.350)
    assert cons["mpjpe_mm"] < 0.4  # measured 0.252 mm (range 0.154–0.263)
    assert cons["lost_frame"] == -1
