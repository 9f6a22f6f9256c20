"""Issue 11, item 3: the ski's MPJPE with 1, 2 and 3 cameras (default tracker with the true
constraints, full clip, 640x480), and one frame of every view as a PNG.

    python -m experiments.multicam [--scene ski] [--seeds 100-109] [--cameras 1,2,3]
        [--out results/multicam/ski.csv] [--png results/frames/ski_views.png]

MPJPE over the bodies a tracked joint moves (as ``experiments.evaluate``), mean over frames;
one printed line and one CSV row (``--out``, written when every run is done) per (seed,
number of cameras).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

import geotrack
import sim_scenes
from experiments import metrics
from experiments.cli import Parser, check_files, cli_main, seed_list, write_rows
from experiments.evaluate import moving_bodies
from geotrack.io import atomic_path, pose_trajectory


def run(seq, n_cameras: int) -> dict:
    """Track ``seq`` (a render with at least ``n_cameras`` cameras) with its first
    ``n_cameras`` views: camera k is placed the same whatever the number rendered."""
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    start = time.perf_counter()
    with threadpool_limits(1, "blas"):
        if n_cameras == 1:
            res = geotrack.track(
                seq.frames, seq.camera, model, seq.qpos[0], constraints=seq.constraints
            )
        else:
            res = geotrack.track(
                list(seq.views[:n_cameras]),
                list(seq.cameras[:n_cameras]),
                model,
                seq.qpos[0],
                constraints=seq.constraints,
            )
    seconds = time.perf_counter() - start
    mov = moving_bodies(model)
    est, _, _ = pose_trajectory(model, res.qpos, [])
    true, _, _ = pose_trajectory(model, seq.qpos, [])
    err = metrics.mpjpe_mm(est[:, mov], true[:, mov])
    return dict(
        mpjpe=float(np.mean(err)),
        final=float(err[-1]),
        seconds=seconds,
        status=res.status.name,
    )


def _counts(text: str) -> list[int]:
    counts = seed_list(text)
    if not counts or min(counts) < 1 or max(counts) > 4:
        raise argparse.ArgumentTypeError(f"cameras must be between 1 and 4; got {text!r}")
    return counts


def parser() -> Parser:
    p = Parser(prog="python -m experiments.multicam", description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="ski")
    p.add_argument("--seeds", type=seed_list, default=[0], help="e.g. 0-4 or 100,101")
    p.add_argument("--cameras", type=_counts, default=[1, 2, 3], help="e.g. 1,2,3 (1-4)")
    p.add_argument("--out", default=None, help="CSV of the results (written at the end)")
    p.add_argument("--png", default=None, help="one frame of every view of the first seed")
    return p


def run_all(args) -> int:
    logging.getLogger("geotrack").setLevel(logging.ERROR)  # statuses are in the table
    check_files(args.out, args.png)
    rows = []
    for seed in args.seeds:
        seq = sim_scenes.render(args.scene, seed=seed, n_cameras=max(args.cameras))
        for n in args.cameras:
            r = run(seq, n)
            rows.append(
                dict(
                    scene=args.scene,
                    seed=seed,
                    cameras=n,
                    mpjpe_mm=r["mpjpe"],
                    mpjpe_final_mm=r["final"],
                    status=r["status"],
                    seconds=r["seconds"],
                )
            )
            print(
                f"{args.scene} seed {seed} cameras {n}: MPJPE {r['mpjpe']:.1f} mm "
                f"(last frame {r['final']:.1f}), {r['status']}, {r['seconds']:.0f} s",
                flush=True,
            )
        if args.png and seed == args.seeds[0]:  # the middle frame of every view
            t = seq.n_frames // 2
            row = np.concatenate([v[t] for v in seq.views], axis=1)
            Path(args.png).parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(args.png) as tmp:
                tmp.write_bytes(cv2.imencode(".png", row[..., ::-1])[1].tobytes())
    write_rows(args.out, rows)
    return 0


def main(argv=None) -> int:
    return cli_main("experiments.multicam", parser(), run_all, argv)


if __name__ == "__main__":
    raise SystemExit(main())
