"""Memory of the streaming tracker over a long generator of frames.

    python -m tests.benchmarks.stream_memory --frames 5000

Frames come from a generator (never an array): a 60-frame back-and-forth motion of the
textured test arm (tests/geotrack/conftest.py) at 160x120, rendered once and replayed as
fresh copies, so the clip is as long as asked without holding it. Every ``--every``
frames the script records the Python heap traced by ``tracemalloc`` (numpy's buffers
included) and the process's resident set size, and prints the growth after warm-up and
its least-squares slope (bytes per frame). tests/geotrack/test_streaming.py runs a short
version of :func:`measure`.
"""

from __future__ import annotations

import argparse
import json
import os
import tracemalloc

import numpy as np

import geotrack
from tests.geotrack.conftest import ARM_XML, arm_motion, look_at, render_clip

#: Options that keep a frame cheap (2 pyramid levels, few points) but run every component.
FAST = geotrack.TrackerOptions(pyramid_levels=2, iterations=3, max_points=600)


def _rss_bytes() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return float("nan")


def frames_forever(clip: np.ndarray, n_frames: int):
    """``n_frames`` fresh copies of the clip's frames, played forward then backward."""
    period = np.r_[np.arange(len(clip)), np.arange(len(clip) - 2, 0, -1)]
    for i in range(n_frames):
        yield clip[period[i % len(period)]].copy()


def measure(n_frames: int, every: int = 50, warmup: int = 50) -> dict:
    """Track ``n_frames`` generated frames; heap and RSS every ``every`` frames.

    Returns
    -------
    dict with ``frame`` (k,), ``heap_bytes`` (k,), ``rss_bytes`` (k,) after ``warmup``
    frames, the slopes ``heap_slope_bytes_per_frame`` / ``rss_slope_bytes_per_frame`` (least
    squares over the samples), the peak heap and the frame status counts.
    """
    arm = geotrack.BodyModel.from_xml(ARM_XML)
    camera = look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)
    motion = arm_motion(60, speed=0.6)
    clip = render_clip(arm, camera, motion)
    samples = []
    status = {}
    tracemalloc.start()
    try:
        with geotrack.Tracker(camera, arm, motion[0], options=FAST) as tracker:
            for frame in frames_forever(clip, n_frames):
                r = tracker.step(frame)
                status[r.status.name] = status.get(r.status.name, 0) + 1
                if r.index >= warmup and (r.index - warmup) % every == 0:
                    samples.append((r.index, tracemalloc.get_traced_memory()[0], _rss_bytes()))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    f, heap, rss = (np.array(c, float) for c in zip(*samples))
    return {
        "frames": n_frames,
        "frame": f,
        "heap_bytes": heap,
        "rss_bytes": rss,
        "heap_slope_bytes_per_frame": float(np.polyfit(f, heap, 1)[0]),
        "rss_slope_bytes_per_frame": float(np.polyfit(f, rss, 1)[0]),
        "heap_peak_bytes": float(peak),
        "status": status,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=5000)
    p.add_argument("--every", type=int, default=250)
    args = p.parse_args(argv)
    m = measure(args.frames, every=args.every)
    mib = 2.0**20
    out = {
        "frames": m["frames"],
        "status": m["status"],
        "heap_first_mib": m["heap_bytes"][0] / mib,
        "heap_last_mib": m["heap_bytes"][-1] / mib,
        "heap_max_mib": m["heap_bytes"].max() / mib,
        "heap_peak_mib": m["heap_peak_bytes"] / mib,
        "heap_slope_bytes_per_frame": m["heap_slope_bytes_per_frame"],
        "rss_first_mib": m["rss_bytes"][0] / mib,
        "rss_last_mib": m["rss_bytes"][-1] / mib,
        "rss_slope_bytes_per_frame": m["rss_slope_bytes_per_frame"],
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
