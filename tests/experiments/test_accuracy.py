"""Accuracy regression on short clips: the constraints must keep paying off.

Each scene is rendered at 320x240 for 40 frames (dev seeds 0, 1, 2, no noise, shading on,
the scene's own constraints) and tracked by the default tracker without ("gradient") and
with ("constrained") the known constraints, through ``experiments.run.run_scene``.

Where the numbers come from: ``run_scene(scene, methods=["gradient", "constrained"],
n_frames=40, width=320, height=240, seed=s)`` on 2026-12-15 with the per-body key-frame
tracker (the "measured" values in the comments, seeds 0 / 1 / 2); the ski's re-measured
with the constant-velocity prediction (``TrackerOptions.constant_velocity``), which made
seeds 0 and 1 better and seed 2 worse (constrained joint RMSE 8.79 → 19.0°), and again with
the fading velocity of unseen coordinates (``TrackerOptions.unseen_velocity``): constrained
MPJPE 21.9 → 16.5, 33.7 → 35.0, 87.1 → 96.8 mm; seed 2, lost with either, now passes 100 mm
at frame 19 instead of 24 and its site error went 77.9 → 190 mm. Both scenes re-measured
with the edge margin (``TrackerOptions.edge_margin_px``, 2026-12-20, the second machine):
ski constrained MPJPE 16.5 → 15.5, 35.0 → 29.2, 96.8 → 66.2 mm, but gradient-only improved
more (86.6 → 58.4, 107 → 48.1, 69.9 → 111 mm; joints 9.1 → 7.3, 9.3 → 5.0, 16.3 → 14.0°),
so the ratio bars fell; seed 1's sites sit 0.025 mm off the slope (0.0099 before) and
seed 2 passes 100 mm at frame 11 (19 before). Bounds: absolute errors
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
    # measured MPJPE gradient / constrained: 58.4 / 15.5, 48.1 / 29.2, 111 / 66.2 mm
    # (ratios 3.8, 1.65, 1.67; median 1.67; before the edge margin 3.1)
    assert _median_ratio(ski, "mpjpe_mm") > 1.1
    # ski contact-site error: 133 / 32.3, 86.3 / 43.4, 119 / 59.0 mm (median ratio 2.0;
    # before the edge margin 2.5)
    assert _median_ratio(ski, "site_err_mm") > 1.35
    # distance of the ski sites to the true slope: 46.3 / 0.0040, 13.3 / 0.0251,
    # 49.5 / 0.0339 mm (median ratio 1460; 4800 before the edge margin)
    assert _median_ratio(ski, "site_violation_mm") > 970.0
    # joint-angle RMSE: 7.28 / 3.90, 5.00 / 4.69, 14.0 / 17.0 deg (median ratio 1.07;
    # 2.2 before the edge margin, which helped gradient-only most): the constraints must
    # at least not cost joint accuracy
    assert _median_ratio(ski, "joint_rmse_deg") > 0.7


@pytest.mark.parametrize(
    "seed, mpjpe, site, violation, joints, lost",
    [
        (0, 15.5, 32.3, 0.0040, 3.90, -1),
        (1, 29.2, 43.4, 0.0251, 4.69, -1),
        # at 320x240 the skier is small: on this seed the constrained track passes
        # 100 mm MPJPE at frame 11 (gradient-only: at frame 9)
        (2, 66.2, 59.0, 0.0339, 17.0, 11),
    ],
)
def test_ski_constrained_absolute_bounds(ski, seed, mpjpe, site, violation, joints, lost):
    cons = ski[seed].row("constrained")
    assert cons["mpjpe_mm"] < 1.5 * mpjpe
    assert cons["site_err_mm"] < 1.5 * site
    assert cons["site_violation_mm"] < max(1.5 * violation, 0.02)
    assert cons["joint_rmse_deg"] < 1.5 * joints
    # measured: never lost on seeds 0 and 1, at frame 11 on seed 2 (gradient-only: at
    # frames 33 and 9 on seeds 0 and 2); bound: not lost sooner than 2/3 of that
    if lost == -1:
        assert cons["lost_frame"] == -1
    else:
        assert cons["lost_frame"] == -1 or cons["lost_frame"] >= 2 * lost // 3
    # one plane leaves the drift parallel to the slope (paper, sec. 4.1): measured, the
    # parallel component is all of the remaining site error (to 5 digits, every seed)
    assert cons["site_parallel_mm"] > 0.95 * cons["site_err_mm"]


@pytest.fixture(scope="module")
def door():
    return _runs("door")


def test_door_constraints_beat_gradient_only(door):
    # measured hand (grip_r) error gradient / constrained: 0.527 / 0.0886, 0.597 / 0.109,
    # 1.23 / 0.111 mm (ratios 5.9, 5.5, 11; median 5.9; before the edge margin 5.6)
    assert _median_ratio(door, "site_err_mm") > 3.9
    # distance of the hand to the true arc: 0.445 / 0.0185, 0.522 / 0.0189, 1.08 / 0.0090 mm
    # (median ratio 28; 39 before the edge margin)
    assert _median_ratio(door, "site_violation_mm") > 18.0
    # joint-angle RMSE: 0.239 / 0.152, 0.309 / 0.232, 0.646 / 0.148 deg (median ratio 1.6;
    # 2.5 before the edge margin, which made gradient-only better)
    assert _median_ratio(door, "joint_rmse_deg") > 1.05
    # MPJPE (of the moving bodies: spine, arms): 0.147 / 0.149, 0.210 / 0.199,
    # 0.129 / 0.138 mm: in 40 frames the door has only started to open and both track the
    # joint centres to < 0.2 mm; the constraint must not make them worse
    for r in door.values():
        assert r.row("constrained")["mpjpe_mm"] < 1.2 * r.row("gradient")["mpjpe_mm"]


@pytest.mark.parametrize(
    "seed, site, violation, joints, mpjpe",
    [
        (0, 0.0886, 0.0185, 0.152, 0.149),
        (1, 0.109, 0.0189, 0.232, 0.199),
        (2, 0.111, 0.0090, 0.148, 0.138),
    ],
)
def test_door_constrained_absolute_bounds(door, seed, site, violation, joints, mpjpe):
    cons = door[seed].row("constrained")
    assert cons["site_err_mm"] < 1.5 * site
    assert cons["site_violation_mm"] < 1.5 * violation
    assert cons["joint_rmse_deg"] < 1.5 * joints
    assert cons["mpjpe_mm"] < 1.5 * mpjpe
    assert cons["lost_frame"] == -1


def test_flat_albedo_without_noise_keeps_the_gradient_only_hand():
    # A noiseless render with flat albedo leaves most model pixels with a residual of
    # exactly 0; without a floor on the robust scale (TrackerOptions.huber_min_sigma) the
    # MAD collapsed and every pixel that carries the motion became an outlier. Door, dev
    # seed 3, 640x480, no shading, no noise, 50 frames, gradient-only, measured
    # 2026-12-15: hand (site) error 0.42 mm mean with the floor, 16.0 mm without it
    # (45 mm over the whole clip). Bound: 1.5x the measured value.
    run = run_scene(
        "door",
        methods=["gradient"],
        seed=3,
        n_frames=50,
        width=640,
        height=480,
        shading=False,
        progress=False,
        jobs=1,
    )
    row = run.row("gradient")
    assert row["site_err_mm"] < 1.5 * 0.42
    assert row["lost_frame"] == -1
