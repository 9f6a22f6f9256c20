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
