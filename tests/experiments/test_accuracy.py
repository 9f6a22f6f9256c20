"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (dev seeds 0, 1, 2, no noise, shading on,
the scene's own constraints) and tracked by the default tracker without ("gradient") and
with ("constrained") the known constraints, through ``experiments.run.run_scene``.

Where the numbers come from: ``run_scene(scene, methods=["gradient", "constrained"],
n_frames=40, width=320, height=240, seed=s)`` on 2026-12-15 with the per-body key-frame
tracker (the "measured" values in the comments, seeds 0 / 1 / 2). Bounds: absolute errors
1.5x the value measured on that seed; ratios gradient / constrained, taken as the median
over the three seeds, about 2/3 of the measured median, so a test fails only if the
constraints lose most of their benefit or the tracker gets clearly worse.
"""

import numpy as np
import pytest

from experiments.run import run_scene

pytestmark = pytest.mark.slow

SEEDS = (0, 1, 2)
CLIP = dict(n_frames=40, width=320, height=240, progress=False, jobs=1)


def _runs(scene):
    return {s: run_scene(scene, methods=["gradient", "constrained"], seed=s, **CLIP) for s in SEEDS}


def _median_ratio(runs, metric):
    return float(
        np.median([r.row("gradient")[metric] / r.row("constrained")[metric] for r in runs.values()])
    )


@pytest.fixture(scope="module")
def ski():
    return _runs("ski")


def test_ski_constraints_beat_gradient_only(ski):
    # measured MPJPE gradient / constrained: 62.1 / 19.1, 69.2 / 32.8, 61.0 / 56.2 mm
    # (ratios 3.2, 2.1, 1.1; median 2.1)
    assert _median_ratio(ski, "mpjpe_mm") > 1.4
    # ski contact-site error: 126 / 38.1, 139 / 57.0, 134 / 53.3 mm (median ratio 2.5)
    assert _median_ratio(ski, "site_err_mm") > 1.6
    # distance of the ski sites to the true slope: 49.9 / 0.0033, 69.7 / 0.0046,
    # 84.6 / 0.048 mm (median ratio 15000)
    assert _median_ratio(ski, "site_violation_mm") > 1000.0
    # joint-angle RMSE: 5.41 / 4.24, 8.97 / 4.45, 11.3 / 7.21 deg (median ratio 1.57)
    assert _median_ratio(ski, "joint_rmse_deg") > 1.05


@pytest.mark.parametrize(
    "seed, mpjpe, site, violation, joints",
    [(0, 19.1, 38.1, 0.0033, 4.24), (1, 32.8, 57.0, 0.0046, 4.45), (2, 56.2, 53.3, 0.048, 7.21)],
)
def test_ski_constrained_absolute_bounds(ski, seed, mpjpe, site, violation, joints):
    cons = ski[seed].row("constrained")
    assert cons["mpjpe_mm"] < 1.5 * mpjpe
    assert cons["site_err_mm"] < 1.5 * site
    assert cons["site_violation_mm"] < max(1.5 * violation, 0.02)
    assert cons["joint_rmse_deg"] < 1.5 * joints
    assert cons["lost_frame"] == -1  # measured: never lost (gradient-only: lost on 3 of 3)
    # one plane leaves the drift parallel to the slope (paper, sec. 4.1): measured, the
    # parallel component is all of the remaining site error (to 5 digits, every seed)
    assert cons["site_parallel_mm"] > 0.95 * cons["site_err_mm"]


@pytest.fixture(scope="module")
def door():
    return _runs("door")


def test_door_constraints_beat_gradient_only(door):
    # measured hand (grip_r) error gradient / constrained: 0.345 / 0.149, 0.530 / 0.112,
    # 1.91 / 0.119 mm (ratios 2.3, 4.7, 16; median 4.7)
    assert _median_ratio(door, "site_err_mm") > 3.0
    # distance of the hand to the true arc: 0.281 / 0.0115, 0.461 / 0.0151, 1.67 / 0.0071 mm
    # (median ratio 30)
    assert _median_ratio(door, "site_violation_mm") > 20.0
    # joint-angle RMSE: 0.148 / 0.123, 0.228 / 0.148, 0.821 / 0.145 deg (median ratio 1.5)
    assert _median_ratio(door, "joint_rmse_deg") > 1.0
    # MPJPE (of the moving bodies: spine, arms): 0.156 / 0.150, 0.149 / 0.141,
    # 0.173 / 0.171 mm: in 40 frames the door has only started to open and both track the
    # joint centres to < 0.2 mm; the constraint must not make them worse
    for r in door.values():
        assert r.row("constrained")["mpjpe_mm"] < 1.2 * r.row("gradient")["mpjpe_mm"]


@pytest.mark.parametrize(
    "seed, site, violation, joints, mpjpe",
    [
        (0, 0.149, 0.0115, 0.123, 0.150),
        (1, 0.112, 0.0151, 0.148, 0.141),
        (2, 0.119, 0.0071, 0.145, 0.171),
    ],
)
def test_door_constrained_absolute_bounds(door, seed, site, violation, joints, mpjpe):
    cons = door[seed].row("constrained")
    assert cons["site_err_mm"] < 1.5 * site
    assert cons["site_violation_mm"] < 1.5 * violation
    assert cons["joint_rmse_deg"] < 1.5 * joints
    assert cons["mpjpe_mm"] < 1.5 * mpjpe
    assert cons["lost_frame"] == -1
