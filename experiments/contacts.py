"""Issue 11, item 2: contacts that start and stop (the ``walk`` scene), found automatically.

    python -m experiments.contacts [--scene walk] [--seeds 0-4] [--frames N] [--cameras N]
        [--options OPTIONS.json] [--out results/contacts/walk.csv]
        [--png results/contacts/walk_timeline.png]

Four trackers per seed, all the default tracker (TrackerOptions(); ``--options``: a JSON
object of TrackerOptions fields to change in every one of them, e.g.
``{"rekey_rotation_deg": 8}``, how a candidate default is tried on contacts found while
tracking):

- ``gradient``: no constraint;
- ``always-on``: every contact site of the scene's "contact" prior on the ground plane in
  every frame (what one would do without knowing when a foot is planted);
- ``schedule``: the true intermittent fixed points (``seq.constraints`` with their
  ``active`` schedules) — the best a contact detector could give;
- ``automatic``: the contacts found during tracking from the prior alone
  (``geotrack.ContactOptions``; the ``estimated`` method of ``experiments.methods``).

``--decompose`` adds two hybrids that say where ``automatic`` loses against ``schedule``
(:func:`hybrid_constraints`; they read the truth, so they are diagnostics, not trackers):

- ``found-timing``: the contacts ``automatic`` found (its frames), each fixed at the true
  point of the stance it overlaps most;
- ``found-points``: the true stances (their frames), each fixed where the ``automatic``
  track held the site during it.

and, on the ``automatic`` row, how far its stance points are from the true ones
(``stance_point_err_mm``, median over the stances found) and the part of that along the
first camera's viewing ray (``stance_point_depth_mm``).

Per run: MPJPE (mm, mean over frames; bodies a tracked joint moves), foot skating (the
estimated motion of a site during a true stance, mm/frame, mean), the loss detector's
counts (``bad_frames`` and ``bad_flagged``: frames with a site over 20 mm off or MPJPE over
50 mm, and those of them not OK; ``good_frames`` and ``good_flagged``: both under 5 mm, and
those with an alarm; as the robustness matrix scores them), and for ``automatic`` the
contact detection against the true stance phases: precision and recall over (site, frame)
pairs, and the touch-down and lift-off latencies in frames (detected minus true; positive
= late), the median over every phase of every site. One printed line and one CSV row
(``--out``, written when every run is done) per (seed, tracker); ``--png`` draws the true
and detected contacts of the first seed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import numpy as np

import geotrack
import sim_scenes
from experiments import evaluate as E
from experiments.cli import Parser, check_files, cli_main, positive_int, seed_list, write_rows
from experiments.methods import MethodContext, contact_options
from experiments.runner import run_method
from geotrack.formats import options_from_dict
from geotrack.io import atomic_path, read_json

__all__ = [
    "user_context",
    "true_contacts",
    "detected_contacts",
    "detection",
    "always_on",
    "hybrid_constraints",
    "stance_points",
    "run_seed",
    "main",
]

TRACKERS = ("gradient", "always-on", "schedule", "automatic")


def true_contacts(seq, sites) -> dict[str, np.ndarray]:
    """Site -> (T,) bool: in the frames where one of its constraints is active."""
    t = len(seq.qpos)
    out = {s: np.zeros(t, bool) for s in sites}
    for c in seq.constraints:
        if c.site in out:
            out[c.site] |= c.active_frames(t)
    return out


def detected_contacts(diagnostics: dict, sites) -> dict[str, np.ndarray]:
    """Site -> (T,) bool from a track's ``contacts`` diagnostics column (per frame "a|b",
    as the experiments' tables hold it, or the FrameDiagnostics tuple)."""
    column = diagnostics.get("contacts")
    if column is None:
        raise geotrack.GeoTrackError("the track has no contacts column: not an automatic run")
    held = [
        set(v) if isinstance(v, tuple | list) else set(str(v).split("|")) - {""} for v in column
    ]
    return {s: np.array([s in h for h in held]) for s in sites}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True as (first, last) frame, inclusive."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def detection(truth: dict, found: dict) -> dict:
    """Precision, recall (over (site, frame) pairs) and latencies (frames) of ``found``
    against ``truth`` (site -> (T,) bool each). Each true stance is matched to the detected
    run overlapping it most; its touch-down latency is that run's first frame minus the
    stance's (not for a stance already under way in frame 0), its lift-off latency the
    run's last frame minus the stance's (not for one lasting to the clip's end). A stance
    no detected run overlaps is missed."""
    tp = fp = fn = 0
    on, off, missed, phases = [], [], 0, 0
    for s, true in truth.items():
        det = found[s]
        tp += int(np.sum(true & det))
        fp += int(np.sum(~true & det))
        fn += int(np.sum(true & ~det))
        runs = _runs(det)
        for a, b in _runs(true):
            phases += 1
            overlaps = [(min(b, d) - max(a, c) + 1, c, d) for c, d in runs]
            overlaps = [o for o in overlaps if o[0] > 0]
            if not overlaps:
                missed += 1
                continue
            _, c, d = max(overlaps)
            if a > 0:
                on.append(c - a)
            if b < len(true) - 1:
                off.append(d - b)
    return {
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / (tp + fn) if tp + fn else float("nan"),
        "touchdown_latency_frames": float(np.median(on)) if on else float("nan"),
        "touchdown_latency_max_frames": float(np.max(np.abs(on))) if on else float("nan"),
        "liftoff_latency_frames": float(np.median(off)) if off else float("nan"),
        "liftoff_latency_max_frames": float(np.max(np.abs(off))) if off else float("nan"),
        "stances": phases,
        "stances_missed": missed,
    }


def user_context(seq, model) -> MethodContext:
    """What a user has (no ground truth beyond the first pose)."""
    return MethodContext(
        frames=np.asarray(seq.frames),
        camera=seq.camera,
        model=model,
        q0=np.asarray(seq.qpos[0], float),
        constraints=(),
        prior=tuple(seq.prior),
        fps=float(seq.fps),
    )


def always_on(seq, model) -> tuple:
    """The prior's contact sites on its ground plane in every frame."""
    opt = contact_options(user_context(seq, model))
    if opt is None or opt.ground is None:
        raise geotrack.GeoTrackError(
            f"scene {seq.config.get('scene')!r} has no 'contact' prior with a ground "
            "direction: nothing to study here (try --scene walk)"
        )
    return tuple(geotrack.SiteConstraint(s, opt.ground, opt.weight) for s in opt.sites)


def _site_track(model, qpos, site) -> np.ndarray:
    return np.array([model.site_positions(q, [site])[0] for q in qpos])


def hybrid_constraints(seq, model, found: dict, auto_qpos) -> dict[str, tuple]:
    """The two hybrids of ``--decompose`` (module docstring): name -> the constraints of
    ``seq`` rebuilt from the true stances (``seq.constraints``, FixedPoints with ``active``
    masks) and the automatic run's contacts ``found`` (site -> (T,) bool) and track
    ``auto_qpos``. A found contact that overlaps no true stance takes the true point of the
    stance nearest to it in time."""
    t = len(seq.qpos)
    stances = [c for c in seq.constraints if c.site in found]
    found_timing, found_points = [], []
    for c in stances:  # true frames, the automatic track's point
        mask = c.active_frames(t)
        held = mask & found[c.site]
        frames = held if held.any() else mask
        point = _site_track(model, auto_qpos[frames], c.site).mean(axis=0)
        found_points.append(dataclasses.replace(c, surface=geotrack.FixedPoint(point)))
    for site, det in found.items():  # found frames, the true point
        own = [c for c in stances if c.site == site]
        if not own:
            continue
        frames = [np.flatnonzero(c.active_frames(t)) for c in own]
        for a, b in _runs(det):
            mask = np.zeros(t, bool)
            mask[a : b + 1] = True
            # the stance overlapping the run most; among none, the nearest in time
            overlap = [np.count_nonzero((f >= a) & (f <= b)) for f in frames]
            gap = [np.abs(f - (a + b) / 2).min() if len(f) else t for f in frames]
            best = max(range(len(own)), key=lambda k: (overlap[k], -gap[k]))
            found_timing.append(dataclasses.replace(own[best], active=mask))
    return {"found-timing": tuple(found_timing), "found-points": tuple(found_points)}


def stance_points(seq, model, true: dict, found: dict, auto_qpos) -> dict:
    """How far the automatic track held each site from its true position over the frames
    of a true stance it found (mm, median over those stances), and the part of that along
    the first camera's viewing ray."""
    centre = seq.camera.center
    err, depth = [], []
    for site in true:
        mine = _site_track(model, auto_qpos, site)
        gt = _site_track(model, seq.qpos, site)
        for a, b in _runs(true[site] & found[site]):
            e = mine[a : b + 1].mean(axis=0) - gt[a : b + 1].mean(axis=0)
            ray = gt[a : b + 1].mean(axis=0) - centre
            err.append(np.linalg.norm(e))
            depth.append(abs(e @ ray) / np.linalg.norm(ray))
    if not err:
        return {"stance_point_err_mm": float("nan"), "stance_point_depth_mm": float("nan")}
    return {
        "stance_point_err_mm": 1e3 * float(np.median(err)),
        "stance_point_depth_mm": 1e3 * float(np.median(depth)),
    }


def run_seed(
    seq, *, progress: bool = False, decompose: bool = False, options_overrides=None
) -> tuple[list[dict], dict]:
    """The four trackers (module docstring) on ``seq`` (and with ``decompose`` the hybrids
    of :func:`hybrid_constraints`), each with ``options_overrides`` (TrackerOptions fields)
    if given: summary rows, and the true and detected contacts (site -> (T,) bool) of the
    automatic run."""
    model = geotrack.BodyModel.from_xml(seq.body_xml, tracked_joints=seq.tracked_joints)
    truth = E.truth_of(seq, model)
    ground = always_on(seq, model)
    sites = [c.site for c in ground]
    true = true_contacts(seq, sites)
    common = dict(model=model, truth=truth, progress=progress, options_overrides=options_overrides)
    runs = {
        "gradient": run_method(seq, "gradient", **common),
        "always-on": run_method(
            dataclasses.replace(seq, constraints=ground), "constrained", **common
        ),
        "schedule": run_method(seq, "constrained", **common),
        "automatic": run_method(seq, "estimated", **common),
    }
    found = detected_contacts(runs["automatic"].output.diagnostics, sites)
    auto_qpos = np.asarray(runs["automatic"].output.qpos)
    if decompose:
        for name, cons in hybrid_constraints(seq, model, found, auto_qpos).items():
            runs[name] = run_method(
                dataclasses.replace(seq, constraints=cons), "constrained", **common
            )
    rows = []
    for name, r in runs.items():
        row = {
            "tracker": name,
            "mpjpe_mm": r.summary["mpjpe_mm"],
            "skating_mm_per_frame": r.summary["site_slide_mm_per_frame"],
            "site_err_mm": r.summary["site_err_mm"],
            "status": r.output.status[-1] if r.output.status else "",
            "lost_frames": int(sum(s == "LOST" for s in r.output.status)),
            **_detector(r.frames),
        }
        if name == "automatic":
            row.update(detection(true, found))
            row.update(stance_points(seq, model, true, found, auto_qpos))
        rows.append(row)
    return rows, {"true": true, "found": found}


def _detector(frames) -> dict:
    """The loss detector on one run's frames, scored as the robustness matrix scores it
    (:func:`experiments.robustness.detector_table`): bad frames (a site over 20 mm off or
    MPJPE over 50 mm) and how many are not OK, good frames (both under 5 mm) and how many
    raise an alarm."""
    from experiments.robustness import detector_table

    det = detector_table(frames.assign(run=""), by="run").iloc[-1]
    return {
        "bad_frames": int(det["bad"]),
        "bad_flagged": int(det["alarms_on_bad"]),
        "good_frames": int(det["good"]),
        "good_flagged": int(det["alarms_on_good"]),
    }


def _timeline_png(path: str, contacts: dict, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sites = list(contacts["true"])
    fig, ax = plt.subplots(figsize=(10, 0.6 + 0.45 * len(sites)))
    for k, s in enumerate(sites):
        for (a, b), y, colour in [
            *((r, k + 0.18, "tab:green") for r in _runs(contacts["true"][s])),
            *((r, k - 0.18, "tab:orange") for r in _runs(contacts["found"][s])),
        ]:
            ax.broken_barh([(a - 0.5, b - a + 1)], (y - 0.15, 0.3), color=colour)
    ax.set_yticks(range(len(sites)), sites)
    ax.set_xlabel("frame")
    ax.set_title(f"{title}: true stance (green, above) and detected contact (orange, below)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def parser() -> Parser:
    p = Parser(prog="python -m experiments.contacts", description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="walk")
    p.add_argument("--seeds", type=seed_list, default=[0], help="e.g. 0-4 or 100,101")
    p.add_argument("--frames", type=positive_int, default=None, help="clip length")
    p.add_argument(
        "--cameras", type=positive_int, default=1, help="cameras (1-4), every tracker uses all"
    )
    p.add_argument(
        "--options",
        default=None,
        help="JSON file of TrackerOptions fields to change in every tracker, e.g. "
        '{"rekey_rotation_deg": 8} (the fields of geotrack track --options, no preset)',
    )
    p.add_argument("--out", default=None, help="CSV of the results (written at the end)")
    p.add_argument("--png", default=None, help="contact timeline of the first seed")
    p.add_argument(
        "--decompose",
        action="store_true",
        help="also the hybrids found-timing and found-points (where automatic loses)",
    )
    return p


def read_overrides(path) -> dict:
    """TrackerOptions fields to change, from a JSON object file (:func:`geotrack.formats.
    options_from_dict` checks the names and values; a preset is not a change of fields)."""
    d = read_json(path, "options")
    if isinstance(d, dict) and "preset" in d:
        raise geotrack.GeoTrackError(
            f"{path}: 'preset' has no meaning here (the trackers keep their own); give only "
            "the TrackerOptions fields to change"
        )
    options_from_dict(d, source=str(path))
    return dict(d)


def run_all(args) -> int:
    logging.getLogger("geotrack").setLevel(logging.ERROR)  # statuses are in the table
    check_files(args.out, args.png)
    overrides = read_overrides(args.options) if args.options else {}
    rows = []
    for seed in args.seeds:
        seq = sim_scenes.render(args.scene, seed=seed, n_frames=args.frames, n_cameras=args.cameras)
        seed_rows, contacts = run_seed(seq, decompose=args.decompose, options_overrides=overrides)
        for row in seed_rows:
            row = {"scene": args.scene, "seed": seed, "cameras": args.cameras, **row}
            if overrides:
                row["options"] = json.dumps(overrides, sort_keys=True)
            rows.append(row)
            extra = ""
            if row["tracker"] == "automatic":
                extra = (
                    f"; contacts precision {row['precision']:.3f} recall {row['recall']:.3f}, "
                    f"latency on {row['touchdown_latency_frames']:+.0f} / off "
                    f"{row['liftoff_latency_frames']:+.0f} frames; stance points "
                    f"{row['stance_point_err_mm']:.1f} mm off "
                    f"({row['stance_point_depth_mm']:.1f} along the viewing ray)"
                )
            print(
                f"{args.scene} seed {seed} {row['tracker']:>12}: MPJPE {row['mpjpe_mm']:.1f} mm, "
                f"skating {row['skating_mm_per_frame']:.2f} mm/frame, {row['status']}{extra}",
                flush=True,
            )
        if args.png and seed == args.seeds[0]:
            _timeline_png(args.png, contacts, f"{args.scene} seed {seed}")
    write_rows(args.out, rows)
    return 0


def main(argv=None) -> int:
    return cli_main("experiments.contacts", parser(), run_all, argv)


if __name__ == "__main__":
    raise SystemExit(main())
