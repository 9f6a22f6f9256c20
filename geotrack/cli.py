"""Command line: ``python -m geotrack track VIDEO --model MODEL.xml --camera camera.json
--q0 q0.json --out DIR`` (also installed as ``geotrack``).

``track`` streams the frames of VIDEO (a video file OpenCV reads, or a folder of images)
through :class:`geotrack.Tracker` and writes, into DIR:

- ``qpos.csv``: ``frame``, ``time_s``, then one column per qpos coordinate named after its
  joint (:mod:`geotrack.io`);
- ``tum/<body>.txt`` per body and ``tum/site_<site>.txt`` per constrained site (TUM);
- ``diagnostics.csv``: per frame the status (OK / DEGRADED / LOST), its issue codes, the
  brightness residual, the model points, the constraint distance, the correlation with the
  reference and the other :class:`geotrack.FrameDiagnostics` fields;
- ``overlay.mp4``: the frames with the model's outline and skeleton at the tracked pose
  (green OK, orange DEGRADED, red LOST), H.264 where available;
- ``q0.json`` (the first pose used) and ``summary.json``;
- with ``--estimate PRIORS.json`` (section 3: surfaces known only by their family, e.g. "the
  hand moves on a horizontal circle"): ``surfaces.json``, the estimated surfaces with their
  status, method, standard deviations and runs, and ``constraints_estimated.json``, the
  same surfaces in the ``--constraints`` format. The video is then tracked with them (at
  the priors' weights), and each estimate reviews that track (:meth:`SurfaceEstimate.review`:
  every frame DEGRADED where the image disputes the surface or the estimation stopped at
  its budget). The estimation tracks the clip many times, so the undistorted clip is read
  once into a file in the output's temporary folder and mapped from there (disk, not
  memory; the file is gone when the command ends).

The input file formats are in ``docs/own_data.md``. Everything is written into a temporary
folder beside DIR that becomes DIR only when complete: an error or Ctrl-C leaves no
half-written results. Errors are one line naming the file, the key and the fix.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import itertools
import logging
import os
import shutil
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from geotrack import formats
from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.estimate import EstimateOptions, estimate_surfaces, surface_constraints
from geotrack.io import write_csv, write_json, write_qpos_csv, write_tum
from geotrack.pose import initial_pose
from geotrack.surfaces import locus_to_dict
from geotrack.tracker import Tracker, TrackerOptions, track_result
from geotrack.video import STATUS_COLORS, Overlay, VideoWriter, open_frames

__all__ = ["parser", "main", "run_track"]

log = logging.getLogger("geotrack")

#: A keypoint fit worse than this (RMS pixels) is reported as a warning.
KEYPOINT_WARN_PX = 5.0
#: Per-frame warnings printed before the rest go to diagnostics.csv only.
MAX_FRAME_WARNINGS = 10


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="geotrack", description="Model-based 3D motion tracking with geometric constraints."
    )
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser(
        "track",
        help="track a video with a body model",
        description="Track VIDEO with the body model; see docs/own_data.md for the files.",
    )
    t.add_argument("video", metavar="VIDEO", help="video file (any OpenCV reads) or image folder")
    t.add_argument("--model", required=True, help="MJCF body model (.xml); assets relative to it")
    t.add_argument("--camera", required=True, help="camera JSON (K, dist, R, t, width, height)")
    t.add_argument("--q0", help='first pose JSON: {"qpos": [...]} or {"joints": {...}}')
    t.add_argument(
        "--q0-keypoints",
        help='first pose from clicked points: JSON {"site or body": [u, v], ...} in frame 0 '
        "(starts from --q0 if given)",
    )
    t.add_argument("--constraints", help="constraints JSON (list of {site, type, ...})")
    t.add_argument(
        "--checks",
        help="constraints JSON checked every frame but not enforced (status off_locus when a "
        "site leaves its locus); e.g. the --constraints file, to check a gradient-only run",
    )
    t.add_argument("--options", help="TrackerOptions JSON ({preset, field: value})")
    t.add_argument(
        "--estimate",
        metavar="PRIORS",
        help="section 3: surface priors JSON (list of {sites, family, direction, weight}); "
        "the surfaces are estimated with the motion, then the video is tracked with them",
    )
    t.add_argument(
        "--estimate-options",
        help="EstimateOptions JSON ({field: value}, e.g. max_rounds; with --estimate)",
    )
    t.add_argument(
        "--tracked-joints",
        help="comma-separated joints to estimate (default: all); the others stay at q0",
    )
    t.add_argument("--out", required=True, help="output folder (must not exist, see --overwrite)")
    t.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    t.add_argument("--fps", type=float, help="frame rate for timestamps (default: the video's)")
    t.add_argument("--max-frames", type=int, help="track only the first N frames")
    t.add_argument("--no-video", action="store_true", help="do not write overlay.mp4")
    t.add_argument("--crf", type=int, default=18, help="H.264 quality of overlay.mp4 (18)")
    t.add_argument("--quiet", action="store_true", help="no progress bar, errors only")
    t.add_argument("--debug", action="store_true", help="show Python tracebacks on errors")
    return p


class _FrameWarnings(logging.Filter):
    """Let the first per-frame warnings through (printed above the progress bar)."""

    def __init__(self):
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if not str(record.msg).startswith("frame "):
            return True
        self.count += 1
        if self.count == MAX_FRAME_WARNINGS + 1:
            record.msg, record.args = "further frame warnings: see diagnostics.csv", ()
            return True
        return self.count <= MAX_FRAME_WARNINGS


class _TqdmHandler(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        tqdm.write(f"geotrack: {record.levelname.lower()}: {record.getMessage()}", file=sys.stderr)


@contextlib.contextmanager
def _logging(quiet: bool):
    handler = _TqdmHandler()
    handler.addFilter(_FrameWarnings())
    old = (log.level, log.propagate)
    log.addHandler(handler)
    log.setLevel(logging.ERROR if quiet else logging.WARNING)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(old[0])
        log.propagate = old[1]


def _first_pose(args, model: BodyModel, camera: Camera) -> tuple[np.ndarray, float | None]:
    if args.q0 is None and args.q0_keypoints is None:
        raise GeoTrackError(
            "no first pose: pass --q0 q0.json (the pose in frame 0) or --q0-keypoints "
            "keypoints.json (clicked points of sites/bodies in frame 0)"
        )
    q0 = formats.load_q0(args.q0, model) if args.q0 is not None else None
    if args.q0_keypoints is None:
        return q0, None
    kp = formats.load_keypoints(args.q0_keypoints, model)
    names = list(kp)
    uv = camera.undistort_pixels(np.array([kp[n] for n in names]))
    fit = initial_pose(camera.pinhole(), model, dict(zip(names, map(tuple, uv))), q0)
    worst = max(fit.residuals_px, key=fit.residuals_px.get)
    if not fit.success or fit.residual_px > KEYPOINT_WARN_PX:
        log.warning(
            "%s: the pose fits the points to %.1f px RMS (worst %r: %.1f px); check the "
            "clicked points and the camera",
            args.q0_keypoints,
            fit.residual_px,
            worst,
            fit.residuals_px[worst],
        )
    return fit.qpos, fit.residual_px


def _out_dir(args) -> tuple[Path, Path]:
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise GeoTrackError(
            f"--out {str(out)!r} exists; choose a new folder or pass --overwrite to replace it"
        )
    if out.exists() and not out.is_dir():
        raise GeoTrackError(f"--out {str(out)!r} is a file, not a folder")
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))
    except OSError as err:
        raise GeoTrackError(
            f"--out {str(out)!r}: cannot create a folder in {str(parent)!r} ({err.strerror}); "
            "pass a folder you can write to"
        ) from None
    return out, tmp


def _replace_dir(tmp: Path, out: Path) -> None:
    """Move the finished ``tmp`` to ``out`` (an existing ``out`` goes only once done)."""
    os.chmod(tmp, 0o755)
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.absolute().parent))
        os.replace(out, old / out.name)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def run_track(args) -> tuple[Path, dict]:
    """The ``track`` command with parsed ``args``; returns the output folder and the
    summary written to its ``summary.json``."""
    model_path = Path(args.model)
    joints = None
    if args.tracked_joints:
        joints = [j.strip() for j in args.tracked_joints.split(",") if j.strip()]
    model = BodyModel.from_file(model_path, tracked_joints=joints)
    camera = Camera.load(args.camera)
    source = open_frames(args.video)
    if (source.width, source.height) != (camera.width, camera.height):
        raise GeoTrackError(
            f"{args.video} is {source.width}x{source.height} but {args.camera} says width "
            f"{camera.width}, height {camera.height}; fix 'width'/'height' (and K) in the "
            "camera file or resize the video"
        )
    q0, q0_residual = _first_pose(args, model, camera)
    constraints = formats.load_constraints(args.constraints, model) if args.constraints else ()
    checks = formats.load_constraints(args.checks, model) if args.checks else ()
    options = formats.load_options(args.options) if args.options else TrackerOptions()
    priors = formats.load_priors(args.estimate, model) if args.estimate else ()
    if args.estimate_options and not priors:
        raise GeoTrackError("--estimate-options needs --estimate PRIORS.json")
    estimate_options = (
        formats.load_estimate_options(args.estimate_options, options)
        if args.estimate_options
        else EstimateOptions(tracker=options)
    )
    both = sorted({c.site for c in constraints} & {x for p in priors for x in p.sites})
    if both:
        raise GeoTrackError(
            f"site(s) {both} are in --constraints and in --estimate; give each site once"
        )
    fps = args.fps or source.fps
    if fps is None:
        fps = 30.0
        log.warning("%s has no frame rate; timestamps use 30 fps (pass --fps)", args.video)
    if not (np.isfinite(fps) and fps > 0):
        raise GeoTrackError(f"--fps must be > 0; got {fps}")
    if args.max_frames is not None and args.max_frames < 1:
        raise GeoTrackError(f"--max-frames must be >= 1; got {args.max_frames}")
    undistort = camera.undistorter()
    frames = (undistort(raw) for raw in source)
    if args.max_frames is not None:
        frames = itertools.islice(frames, args.max_frames)
    total = source.n_frames
    if args.max_frames is not None:
        total = args.max_frames if total is None else min(total, args.max_frames)
    out, tmp = _out_dir(args)
    try:
        review = None
        estimated = None
        if priors:
            frames = _read_clip(frames, total, args, tmp / _CLIP_FILE)
            estimates = _estimate_into(
                tmp, args, model, undistort.camera, frames, q0, constraints, priors,
                estimate_options,
            )  # fmt: skip
            constraints = constraints + surface_constraints(estimates, priors)
            estimated = [_estimate_summary(p, e) for p, e in zip(priors, estimates, strict=True)]
            review = _reviewer(estimates)
        summary = _track_into(
            tmp, args, model, undistort.camera, frames, total, q0, constraints, options, fps,
            checks, review,
        )  # fmt: skip
        if estimated is not None:
            summary["estimate"] = estimated
        summary["q0_keypoint_residual_px"] = q0_residual
        write_json(tmp / "summary.json", summary)
        frames = None  # the mapped clip, if any, is closed before its file goes
        (tmp / _CLIP_FILE).unlink(missing_ok=True)
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out, summary


#: The clip section 3 tracks many times, in the output's temporary folder while it runs.
_CLIP_FILE = "clip.u8"


def _read_clip(frames, total, args, path: Path) -> np.ndarray:
    """The (undistorted) clip for section 3's repeated runs: written to ``path`` frame by
    frame and mapped from there read-only, so that a long clip takes disk, not memory."""
    n, first = 0, None
    with open(path, "wb") as f:
        bar = tqdm(frames, total=total, unit="frame", desc="read", disable=args.quiet, leave=False)
        for frame in bar:
            frame = np.ascontiguousarray(frame)
            if first is None:
                first = frame
            elif frame.shape != first.shape or frame.dtype != first.dtype:
                raise GeoTrackError(
                    f"{args.video}: frame {n} is {frame.shape} {frame.dtype}, the first "
                    f"{first.shape} {first.dtype}; re-encode the video at one size"
                )
            f.write(frame.tobytes())
            n += 1
    if first is None:
        raise GeoTrackError(f"{args.video}: no frames could be read")
    return np.memmap(path, dtype=first.dtype, mode="r", shape=(n, *first.shape))


def _estimate_into(
    tmp: Path, args, model, pinhole, clip, q0, constraints, priors, options
) -> tuple:
    """Section 3 on the clip: every prior's surface estimated with the motion
    (:func:`geotrack.estimate_surfaces`), written to ``surfaces.json`` and, as
    constraints at the priors' weights, ``constraints_estimated.json``."""
    with tqdm(total=len(clip), unit="frame", disable=args.quiet, leave=False) as bar:
        current = [None, -1]  # (prior, run, backward), the last frame index

        def progress(prior, run, t):
            # a step in both directions tracks the clip again backwards, under its run number
            same = current[0] is not None and current[0][:2] == (prior, run)
            key = (prior, run, same and (current[0][2] or t <= current[1]))
            if current[0] != key:
                current[0] = key
                bar.reset()
                back = " backwards" if key[2] else ""
                bar.set_description(f"estimate {'+'.join(priors[prior].sites)}, run {run}{back}")
            current[1] = t
            bar.update(1)

        estimates = estimate_surfaces(
            clip, pinhole, model, q0, priors, constraints=constraints, options=options,
            callback=progress,
        )  # fmt: skip
    for prior, est in zip(priors, estimates, strict=True):
        if est.surface is None:  # tracking on without it would not be what was asked
            raise GeoTrackError(
                f"{args.estimate}: no {prior.family} for {list(prior.sites)}: {est.message}; "
                "track a clip in which the sites move more, or give the surface in --constraints"
            )
    write_json(
        tmp / "surfaces.json",
        [_estimate_summary(p, e, full=True) for p, e in zip(priors, estimates, strict=True)],
    )
    formats.save_constraints(
        tmp / "constraints_estimated.json", surface_constraints(estimates, priors)
    )
    return estimates


def _reviewer(estimates):
    """The review of the track with the estimated surfaces: each estimate's in turn."""

    def review(result):
        for est in estimates:
            if est.surface is not None:
                result = est.review(result)
        return result

    return review


def _estimate_summary(prior, est, full: bool = False) -> dict:
    """One estimate for ``summary.json`` (and, ``full``, ``surfaces.json``)."""
    d = {
        "sites": list(prior.sites),
        "family": prior.family,
        "status": est.status.name,
        "surface": None if est.surface is None else locus_to_dict(est.surface),
    }
    if full:
        d.update(
            direction=None if prior.direction is None else list(prior.direction),
            weight=prior.weight,
            method=est.method,
            criterion=est.criterion,
            message=est.message,
            std={k: float(v) for k, v in est.std.items()},
            runs=est.n_runs,
            chosen_run=est.best_round,
        )
    return d


def _track_into(
    tmp: Path,
    args,
    model,
    pinhole,
    frames,
    total,
    q0,
    constraints,
    options,
    fps,
    checks=(),
    review=None,
) -> dict:
    """Track ``frames`` (undistorted) into ``tmp``. With ``review`` (section 3's, a
    TrackResult -> TrackResult), ``frames`` is the mapped clip: the overlay is drawn
    after the review, so that its colours are the statuses written."""
    sites = list(dict.fromkeys(c.site for c in constraints))
    live = review is None
    qs, diags = [], []
    with contextlib.ExitStack() as stack:
        tracker = stack.enter_context(
            Tracker(pinhole, model, q0, constraints, options, checks=checks)
        )
        overlay = writer = None
        if not args.no_video:
            overlay = stack.enter_context(Overlay(model, pinhole, sites=sites))
            writer = stack.enter_context(VideoWriter(tmp / "overlay.mp4", fps, crf=args.crf))
        bar = stack.enter_context(
            tqdm(total=total, unit="frame", desc="track", disable=args.quiet, leave=False)
        )
        for i, frame in enumerate(frames):
            result = tracker.step(frame)
            qs.append(result.qpos)
            diags.append(result.diagnostics)
            if writer is not None and live:
                _draw(writer, overlay, frame, i, result.qpos, result.status.name)
            bar.update(1)
        if not qs:
            raise GeoTrackError(f"{args.video}: no frames could be read")
        qpos = np.stack(qs)
        result = track_result(qpos, diags)
        if not live:
            result = review(result)
            diags = list(result.diagnostics)
            if writer is not None:
                for i, frame in enumerate(frames):
                    _draw(writer, overlay, frame, i, qpos[i], diags[i].status.name)
    write_qpos_csv(tmp / "qpos.csv", model, qpos, fps)
    write_tum(tmp / "tum", model, qpos, fps, sites)
    write_csv(tmp / "diagnostics.csv", formats.diagnostics_frame(diags), float_format="%.6g")
    formats.save_q0(tmp / "q0.json", model, q0)
    counts = Counter(d.status.name for d in diags)
    return {
        "frames": len(qs),
        "fps": fps,
        "status": result.status.name,
        "frame_status": {k: counts.get(k, 0) for k in ("OK", "DEGRADED", "LOST")},
        "video_codec": None if writer is None else writer.codec_used,
        "geotrack_version": importlib.metadata.version("geotrack"),
    }


def _draw(writer, overlay, frame, i, qpos, status: str) -> None:
    writer.write(overlay.draw(frame, qpos, color=STATUS_COLORS[status], label=f"{i}  {status}"))


def main(argv=None) -> int:
    """Entry point of ``geotrack`` / ``python -m geotrack``; returns the exit status."""
    args = parser().parse_args(argv)
    with _logging(getattr(args, "quiet", False)):
        try:
            out = run_track(args)
        except KeyboardInterrupt:
            print(f"geotrack: interrupted; nothing was written to {args.out}", file=sys.stderr)
            return 130
        except GeoTrackError as err:
            if args.debug:
                raise
            print(f"geotrack: error: {err}", file=sys.stderr)
            return 1
        except Exception as err:  # no traceback for a command-line user unless asked
            if args.debug:
                raise
            print(
                f"geotrack: internal error: {type(err).__name__}: {err} (rerun with --debug "
                "for the traceback)",
                file=sys.stderr,
            )
            return 1
    if not args.quiet:
        s = out[1]
        counts = ", ".join(f"{k} {v}" for k, v in s["frame_status"].items())
        for e in s.get("estimate", ()):
            print(f"geotrack: estimated the {e['family']} of {'+'.join(e['sites'])}: "
                  f"{e['status']} (surfaces.json)", file=sys.stderr)  # fmt: skip
        print(f"geotrack: tracked {s['frames']} frames ({counts}) -> {out[0]}", file=sys.stderr)
    return 0
