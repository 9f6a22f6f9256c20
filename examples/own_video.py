"""Track your own video: a rendered clip written as the files a user would have, tracked by
the command line alone, then compared with the truth.

Three steps (``all`` runs them in turn)::

    python examples/own_video.py write --out DIR     # DIR/clip.mp4, body.xml, camera.json,
                                                     # q0.json, constraints.json, priors.json,
                                                     # truth
    geotrack track DIR/clip.mp4 --model DIR/body.xml --camera DIR/camera.json \\
        --q0 DIR/q0.json --constraints DIR/constraints.json \\
        --tracked-joints <DIR/tracked_joints.txt> --out DIR/out
    python examples/own_video.py compare --out DIR   # CLI vs truth, and the Python API
                                                     # on the same (lossless) frames

The clip is the door scene of ``sim_scenes`` (a person pulling a door open by its knob;
the hand's grip site runs on the circle of the knob: a cylinder and a plane). The video is
H.264 at ``--crf`` (lossy: the comparison measures what the compression costs); the truth
(``truth.json`` says how to render the clip again from the render cache) is for the
comparison only — the command line never reads it. ``priors.json`` is what a user knows
without measuring the hinge (the grip runs on a horizontal circle): ``--estimate
DIR/priors.json`` in place of ``--constraints`` estimates the circle with the motion
(section 3; docs/own_data.md).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

from geotrack import _blas

_blas.pin_kernels()  # before numpy loads OpenBLAS (the door scene rendered here depends on it)

import numpy as np  # noqa: E402

import geotrack  # noqa: E402
from geotrack import formats  # noqa: E402
from geotrack.io import pose_trajectory, read_json, write_json, write_text  # noqa: E402
from geotrack.video import open_frames, write_video  # noqa: E402


def write(
    out: Path, *, frames: int, width: int, height: int, seed: int = 0, crf: int = 4
) -> list[str]:
    """Render the clip and write the user's files; returns the ``geotrack track`` command."""
    import sim_scenes

    seq = sim_scenes.render("door", n_frames=frames, width=width, height=height, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    write_video(out / "clip.mp4", seq.frames, seq.fps, crf=crf)
    write_text(out / "body.xml", seq.body_xml)
    seq.camera.save(out / "camera.json")
    model = geotrack.BodyModel.from_file(out / "body.xml", tracked_joints=seq.tracked_joints)
    formats.save_q0(out / "q0.json", model, seq.qpos[0])
    formats.save_constraints(out / "constraints.json", seq.constraints)
    estimable = [p.to_dict() for p in seq.prior if p.family in geotrack.estimate.FAMILIES]
    write_json(out / "priors.json", estimable)  # for --estimate instead of --constraints
    write_text(out / "tracked_joints.txt", ",".join(seq.tracked_joints) + "\n")
    # how to render the clip again (cached): its truth and lossless frames, for compare only
    clip = {"name": "door", "n_frames": frames, "width": width, "height": height, "seed": seed}
    write_json(out / "truth.json", clip)
    return command(out)


def command(out: Path) -> list[str]:
    joints = (out / "tracked_joints.txt").read_text().strip()
    return [
        sys.executable, "-m", "geotrack", "track", str(out / "clip.mp4"),
        "--model", str(out / "body.xml"),
        "--camera", str(out / "camera.json"),
        "--q0", str(out / "q0.json"),
        "--constraints", str(out / "constraints.json"),
        "--tracked-joints", joints,
        "--out", str(out / "out"),
        "--overwrite",
    ]  # fmt: skip


def site_error_mm(model, qpos, truth, sites) -> float:
    """Mean over frames and sites of the site position error, mm."""
    est = pose_trajectory(model, qpos, sites)[2]
    ref = pose_trajectory(model, truth, sites)[2]
    return float(np.linalg.norm(est - ref, axis=2).mean() * 1000)


def compare(out: Path) -> dict:
    """The command line's constrained-site error against the Python API's on the same
    lossless frames, and on the decoded video frames."""
    model = geotrack.BodyModel.from_file(
        out / "body.xml", tracked_joints=(out / "tracked_joints.txt").read_text().strip().split(",")
    )
    camera = geotrack.Camera.load(out / "camera.json")
    q0 = formats.load_q0(out / "q0.json", model)
    constraints = formats.load_constraints(out / "constraints.json", model)
    sites = list(dict.fromkeys(c.site for c in constraints))
    import sim_scenes

    seq = sim_scenes.render(**read_json(out / "truth.json"))  # from the render cache
    truth, original = seq.qpos, seq.frames
    cli = np.loadtxt(out / "out" / "qpos.csv", delimiter=",", skiprows=1)[:, 2:]
    api = geotrack.track(original, camera, model, q0, constraints=constraints)
    decoded = np.stack(list(open_frames(out / "clip.mp4")))
    diff = decoded.astype(float) - original
    res = {
        "frames": len(truth),
        "site": sites,
        "cli_site_err_mm": site_error_mm(model, cli, truth, sites),
        "api_site_err_mm": site_error_mm(model, api.qpos, truth, sites),
        "video_psnr_db": float(10 * np.log10(255**2 / np.mean(diff**2))),
        "video_max_abs_diff": int(np.abs(diff).max()),
    }
    res["ratio"] = res["cli_site_err_mm"] / res["api_site_err_mm"]
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("step", choices=["write", "compare", "all"])
    p.add_argument("--out", type=Path, required=True, help="folder for the files")
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crf", type=int, default=4, help="H.264 quality of clip.mp4 (0-51)")
    args = p.parse_args(argv)
    if args.step in ("write", "all"):
        cmd = write(
            args.out,
            frames=args.frames,
            width=args.width,
            height=args.height,
            seed=args.seed,
            crf=args.crf,
        )
        print("wrote", args.out, "\ntrack it with:\n  " + shlex.join(cmd))
        i = cmd.index("--constraints")
        est = [*cmd[:i], "--estimate", str(args.out / "priors.json"), *cmd[i + 2 :]]
        est[est.index("--out") + 1] = str(args.out / "out_estimated")
        print("or estimate the circle with the motion (section 3):\n  " + shlex.join(est))
    if args.step == "all":
        done = subprocess.run(command(args.out), check=False)
        if done.returncode != 0:
            return done.returncode
    if args.step in ("compare", "all"):
        if not (args.out / "out" / "qpos.csv").is_file():
            print(
                f"own_video.py: {args.out / 'out'} has no track; run the --constraints "
                "command 'write' printed (or the step 'all') first",
                file=sys.stderr,
            )
            return 1
        print(json.dumps(compare(args.out), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
