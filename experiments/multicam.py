"""Issue 11, item 3: the ski's MPJPE with 1, 2 and 3 cameras (default tracker with the true
constraints, full clip, 640x480), and one frame of every view as a PNG.

    python -m experiments.multicam --seeds 0 1 2 --png results/frames/ski_views.png

MPJPE over the bodies a tracked joint moves (as ``experiments.evaluate``), mean over frames.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

import geotrack
import sim_scenes
from experiments import metrics
from experiments.evaluate import moving_bodies
from geotrack.io import pose_trajectory


def run(scene: str, seed: int, n_cameras: int) -> dict:
    seq = sim_scenes.render(scene, seed=seed, n_cameras=n_cameras)
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    start = time.perf_counter()
    with threadpool_limits(1, "blas"):
        if n_cameras == 1:
            res = geotrack.track(
                seq.frames, seq.camera, model, seq.qpos[0], constraints=seq.constraints
            )
        else:
            res = geotrack.track(
                list(seq.views), list(seq.cameras), model, seq.qpos[0], constraints=seq.constraints
            )
    seconds = time.perf_counter() - start
    mov = moving_bodies(model)
    est, _, _ = pose_trajectory(model, res.qpos, [])
    true, _, _ = pose_trajectory(model, seq.qpos, [])
    err = metrics.mpjpe_mm(est[:, mov], true[:, mov])
    return dict(
        seq=seq,
        mpjpe=float(np.mean(err)),
        final=float(err[-1]),
        seconds=seconds,
        status=res.status.name,
    )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="ski")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--cameras", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--png", default=None)
    args = ap.parse_args(argv)
    for seed in args.seeds:
        for n in args.cameras:
            r = run(args.scene, seed, n)
            print(
                f"{args.scene} seed {seed} cameras {n}: MPJPE {r['mpjpe']:.1f} mm "
                f"(last frame {r['final']:.1f}), {r['status']}, {r['seconds']:.0f} s",
                flush=True,
            )
            if args.png and n == max(args.cameras) and seed == args.seeds[0]:
                seq = r["seq"]
                t = seq.n_frames // 2
                row = np.concatenate([v[t] for v in seq.views], axis=1)
                Path(args.png).parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(args.png, row[..., ::-1])


if __name__ == "__main__":
    main()
