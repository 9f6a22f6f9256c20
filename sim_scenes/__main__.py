"""Command line: ``python -m sim_scenes list`` and ``python -m sim_scenes render NAME --out DIR``.

``render`` writes DIR/NAME.mp4 (H.264 video), DIR/ground_truth.csv (frame, qpos by joint,
constrained-site positions) and DIR/camera.json (K, R, t, width, height); with ``--npz``
also DIR/NAME.npz (the whole Sequence with depth and segmentation, readable with
``sim_scenes.Sequence.load``: 130 MB for a default render, a copy of its cache entry).

``cache list`` shows the rendered sequences in ``$GEOTRACK_CACHE/sequences`` (size, key,
scene, render config, and whether this code would read them); ``cache clear`` removes them
(``--older-than DAYS``, ``--stale``: only those) and prints what it removed.

Errors, Ctrl-C and SIGTERM end the command with one line on stderr, never a traceback
(exit codes 1, 130, 143); an interrupted save leaves no temporary file.
"""

from __future__ import annotations

import argparse
import os
import sys

import sim_scenes
from geotrack.errors import GeoTrackError
from sim_scenes import _cache, export
from sim_scenes._signals import stopped, terminate_raises
from sim_scenes.sequence import stale_temporary_files

__all__ = ["parser", "main"]

_PROG = "python -m sim_scenes"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=_PROG, description=__doc__.splitlines()[0])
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
    r.add_argument(
        "--npz",
        action="store_true",
        help="also write NAME.npz, the whole sequence with depth and segmentation (~130 MB)",
    )
    c = sub.add_parser("cache", help="list or clear the render cache ($GEOTRACK_CACHE)")
    csub = c.add_subparsers(dest="cache_command", required=True)
    csub.add_parser("list", help="list the cached sequences")
    clear = csub.add_parser("clear", help="remove cached sequences (all unless filtered)")
    clear.add_argument(
        "--older-than", type=float, default=None, metavar="DAYS", help="only files older"
    )
    clear.add_argument("--stale", action="store_true", help="only files this code would not read")
    return p


def _render(args) -> int:
    sim_scenes.scene_module(args.scene)  # unknown names fail before any work
    export.check_writable(args.out, create=False)  # before the render; made when written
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
    for kind, path in export.write_all(seq, args.out, args.scene, sequence=args.npz).items():
        print(f"{kind}: {path}")
    return 0


def _mb(n_bytes: int) -> str:
    return f"{n_bytes / 1e6:.1f} MB"


def _describe(config: dict | None) -> str:
    if config is None:
        return "-"
    shading = "shading" if config.get("shading") else "albedo"
    return (
        f"seed {config.get('seed')}, {config.get('n_frames')} frames, "
        f"{config.get('width')}x{config.get('height')}, noise {config.get('noise_sigma')}, "
        f"{shading}"
    )


def _cache_list() -> int:
    directory = _cache.sequences_dir()
    found = _cache.entries(directory)
    temps = sorted(directory.glob(".*.tmp")) if directory.is_dir() else []
    total = sum(e.size_bytes for e in found)
    print(f"{directory}: {len(found)} sequences, {_mb(total)}")
    if found:
        print(f"{'key':24}  {'scene':6} {'state':8} {'size':>9} {'age':>7}  config")
    for e in found:
        print(
            f"{e.key:24}  {e.scene:6} {e.state:8} {_mb(e.size_bytes):>9} "
            f"{e.age_days:5.1f} d  {_describe(e.config)}"
        )
    stale = set(stale_temporary_files(directory))
    for t in temps:
        state = "stale" if t in stale else "being written"
        print(f"temporary file {t.name} ({state})")
    return 0


def _cache_clear(older_than_days: float | None, stale_only: bool) -> int:
    if older_than_days is not None and not older_than_days >= 0:
        raise GeoTrackError(f"--older-than must be >= 0 days; got {older_than_days}")
    directory = _cache.sequences_dir()
    chosen = [
        e
        for e in _cache.entries(directory)
        if (older_than_days is None or e.age_days > older_than_days)
        and (not stale_only or e.state != "current")
    ]
    removed = 0
    for e in chosen:
        try:
            e.path.unlink()
        except FileNotFoundError:
            continue
        removed += e.size_bytes
        print(f"removed {e.path} ({e.scene}, {e.state}, {_mb(e.size_bytes)})")
    for path, size in _cache.remove_stale_temporary_files(directory):
        removed += size
        print(f"removed {path} (stale temporary file, {_mb(size)})")
    print(f"{directory}: removed {_mb(removed)}")
    return 0


def _run(args) -> int:
    if args.command == "list":
        print("\n".join(sim_scenes.names()))
        return 0
    if args.command == "cache":
        if args.cache_command == "list":
            return _cache_list()
        return _cache_clear(args.older_than, args.stale)
    return _render(args)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        with terminate_raises():
            return _run(args)
    except GeoTrackError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `... | head` closed stdout: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:  # e.g. the disk filled up while writing the video
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as stop:
        what, code = stopped(stop)
        print(f"{_PROG}: {what}; no partly written file was left", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
