"""Command line: ``python -m sim_scenes list`` and ``python -m sim_scenes render NAME --out DIR``.

``render`` writes DIR/NAME.mp4 (H.264 video), DIR/ground_truth.csv (frame, qpos by joint,
constrained-site positions), DIR/camera.json (K, R, t, width, height) and DIR/NAME.npz
(the Sequence, readable with ``sim_scenes.Sequence.load``).
"""

from __future__ import annotations

import argparse
import sys

import sim_scenes
from geotrack.errors import GeoTrackError
from sim_scenes import export

__all__ = ["parser", "main"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim_scenes", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="print the scene names")
    r = sub.add_parser("render", help="render a scene and write video + ground truth")
    r.add_argument("scene", help="scene name (see `list`)")
    r.add_argument("--out", required=True, help="output directory (created if missing)")
    r.add_argument("--frames", type=int, default=None, help="number of frames (scene default)")
    r.add_argument("--width", type=int, default=None, help="image width, pixels (640)")
    r.add_argument("--height", type=int, default=None, help="image height, pixels (480)")
    r.add_argument("--seed", type=int, default=0, help="scene variation seed (0)")
    r.add_argument("--noise", type=float, default=0.0, help="image noise sigma, grey levels")
    r.add_argument("--no-shading", action="store_true", help="pure albedo, no light")
    r.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.command == "list":
            print("\n".join(sim_scenes.names()))
            return 0
        sim_scenes.scene_module(args.scene)  # unknown names fail before any work
        export.check_writable(args.out)
        seq = sim_scenes.render(
            args.scene,
            n_frames=args.frames,
            width=args.width,
            height=args.height,
            seed=args.seed,
            noise_sigma=args.noise,
            shading=not args.no_shading,
            cache=not args.no_cache,
        )
        paths = export.write_all(seq, args.out, args.scene)
    except GeoTrackError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
