"""Score a method's trajectory against a sequence's ground truth: per-frame table, one
summary row, and per-round surface errors. Definitions live in :mod:`experiments.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pandas as pd

from experiments import metrics as M
from experiments.methods import MethodOutput, site_groups, true_locus
from geotrack.errors import GeoTrackError
from geotrack.io import joint_spec, pose_trajectory
from geotrack.surfaces import Curve, FixedPoint

__all__ = [
    "Truth",
    "truth_of",
    "joint_spec",
    "body_trajectory",
    "pose_trajectory",
    "moving_bodies",
    "root_joint",
    "frame_table",
    "summary_row",
    "surface_table",
    "LOST_MPJPE_MM",
]

#: Default lost-track threshold on MPJPE, mm: an error beyond a typical limb radius
#: (50 mm) twice over means the model no longer overlaps its image.
LOST_MPJPE_MM = 100.0


def body_trajectory(model, qpos) -> np.ndarray:
    """Joint centres (T, n_bodies, 3), metres, world frame (see :func:`pose_trajectory`)."""
    return pose_trajectory(model, qpos)[0]


def _root_index(model) -> int:
    for name in model.joint_names:
        j = model.model.joint(name)
        if int(j.type[0]) == mujoco.mjtJoint.mjJNT_FREE:
            return int(model.model.jnt_bodyid[j.id]) - 1
    return 0


def root_joint(joints) -> str | None:
    """The free joint among ``joints`` (a :func:`joint_spec` list), or None: the root is
    tracked only if its free joint is. Found by kind, never by name."""
    return next((name for name, kind, _ in joints if kind == "free"), None)


def moving_bodies(model) -> np.ndarray:
    """Indices (into ``body_names``) of the bodies a tracked joint can move (see
    :attr:`geotrack.BodyModel.moving_bodies`). The others are exact by construction (held
    at q0) and only dilute MPJPE."""
    return np.flatnonzero(model.moving_bodies[1:])


def _normals(loci, points: np.ndarray) -> np.ndarray:
    """Constraint normals (T, k, 3) of a site's loci at the TRUE site positions."""
    rows = []
    for locus in loci:
        if isinstance(locus, FixedPoint):
            rows.extend(np.tile(np.eye(3), (len(points), 1, 1)).transpose(1, 0, 2))
        elif isinstance(locus, Curve):
            rows.extend(s.tangent_plane(points)[0] for s in (locus.a, locus.b))
        else:
            rows.append(locus.tangent_plane(points)[0])
    return np.stack(rows, axis=1)


def _schedule(cons, t: int):
    """A site's constraints as (active (t,), locus) pairs, or None when every one of them
    holds in every frame."""
    if all(c.active is None for c in cons):
        return None
    return [(c.active_frames(t), c.surface) for c in cons]


def _scheduled_site(est, true, schedule) -> dict:
    """Per-frame metrics of an intermittently constrained site (results/METRICS.md): the
    error, its split (a fixed point constrains every direction: all of it is normal), the
    distance to the locus active in each frame, and the sliding while it is held (the
    estimated site's motion minus the true one, between consecutive frames of one
    contact, mm/frame); NaN in the frames where no constraint is active."""
    t = len(est)
    on = np.zeros(t, bool)
    violation = np.full(t, np.nan)
    same = np.zeros(t, bool)  # frame and its predecessor held by the same constraint
    for active, locus in schedule:
        if not isinstance(locus, FixedPoint):
            raise GeoTrackError(
                f"intermittent constraints are scored for fixed points only; got a "
                f"{type(locus).__name__}"
            )
        on |= active
        violation[active] = M.constraint_violation_mm(est[active], locus)
        same[1:] |= active[1:] & active[:-1]
    total = np.linalg.norm(est - true, axis=1) * 1e3
    slide = np.full(t, np.nan)
    step = np.linalg.norm(np.diff(est, axis=0) - np.diff(true, axis=0), axis=1) * 1e3
    slide[1:][same[1:]] = step[same[1:]]
    return {
        "err_mm": total,
        "normal_mm": np.where(on, total, np.nan),
        "parallel_mm": np.where(on, 0.0, np.nan),
        "violation_mm": violation,
        "slide_mm_per_frame": slide,
    }


def _site_mean(values: list) -> np.ndarray:
    """Per-frame mean over sites, leaving out the sites without a value (NaN) there."""
    v = np.stack(values)
    n = np.sum(np.isfinite(v), axis=0)
    return np.where(n > 0, np.nansum(v, axis=0) / np.maximum(n, 1), np.nan)


@dataclass(frozen=True)
class Truth:
    """Ground truth prepared once per sequence."""

    qpos: np.ndarray  # (T, nq)
    bodies: np.ndarray  # (T, J, 3) metres
    rotations: np.ndarray  # (T, J, 3, 3) body-to-world
    sites: dict  # site → (T, 3) metres
    site_body: dict  # site → index (into body_names) of the body carrying it
    loci: dict  # site → list of true loci
    schedules: dict  # site → None (always constrained) or list of (active (T,), locus)
    normals: dict  # site → (T, k, 3); None for an intermittently constrained site
    joints: list  # joint_spec of the tracked joints
    root: int  # body index of the root (the free joint's body; 0 without one)
    root_joint: str | None  # the tracked free joint, None when the root is not tracked
    moving: np.ndarray  # body indices moved by tracked joints: the headline joint set
    relative: np.ndarray  # ``moving`` without the root: the root-relative joint set
    fps: float
    camera: object


def truth_of(seq, model) -> Truth:
    groups = site_groups(seq.constraints)
    qpos = np.asarray(seq.qpos, dtype=float)
    bodies, rotations, site_pos = pose_trajectory(model, qpos, list(groups))
    sites = {s: site_pos[:, i] for i, s in enumerate(groups)}
    loci = {s: [c.surface for c in cons] for s, cons in groups.items()}
    schedules = {s: _schedule(cons, len(qpos)) for s, cons in groups.items()}
    joints = joint_spec(model)
    root, moving = _root_index(model), moving_bodies(model)
    return Truth(
        qpos=qpos,
        bodies=bodies,
        rotations=rotations,
        sites=sites,
        site_body={s: int(model.model.site_bodyid[model.site_ids([s])[0]]) - 1 for s in groups},
        loci=loci,
        schedules=schedules,
        normals={
            s: None if schedules[s] is not None else _normals(loci[s], sites[s]) for s in groups
        },
        joints=joints,
        root=root,
        root_joint=root_joint(joints),
        moving=moving,
        relative=moving[moving != root],
        fps=float(seq.fps),
        camera=seq.camera,
    )


def _over(joints: np.ndarray, t: int, metric, *, need: int = 1) -> np.ndarray:
    """``metric()`` (T,) over a joint set; an empty set (nothing tracked moves it) is exact,
    0, and a set too small for the metric (``need``) NaN."""
    if len(joints) >= need:
        return metric()
    return np.zeros(t) if len(joints) == 0 else np.full(t, np.nan)


def _trajectory_columns(
    name: str, est_pos, est_rot, true_pos, true_rot, tracked: bool
) -> dict[str, np.ndarray]:
    """evo's APE after SE(3)/Sim(3) alignment and RPE (δ = 1 frame) of one trajectory."""
    if not tracked:  # held at the truth by construction: no error to report
        nan = np.full(len(true_pos), np.nan)
        return {f"ape_se3_{name}_mm": nan, f"ape_sim3_{name}_mm": nan, f"rpe_{name}_mm": nan}
    return {
        f"ape_se3_{name}_mm": M.absolute_trajectory_error_mm(est_pos, true_pos, with_scale=False),
        f"ape_sim3_{name}_mm": M.absolute_trajectory_error_mm(est_pos, true_pos, with_scale=True),
        f"rpe_{name}_mm": M.relative_pose_error_mm(est_pos, est_rot, true_pos, true_rot),
    }


def frame_table(method: str, out: MethodOutput, truth: Truth, model) -> pd.DataFrame:
    """One row per frame: every per-frame metric (units in the column names).

    Joint sets (results/METRICS.md): MPJPE, reprojection error and jitter over the bodies a
    tracked joint can move (``truth.moving``); root-relative MPJPE, PA-MPJPE and the
    acceleration error over those bodies without the root (``truth.relative``);
    ``mpjpe_all_mm`` over every body.
    """
    est_bodies, est_rot, est_sites = pose_trajectory(model, out.qpos, list(truth.sites))
    t = len(out.qpos)
    mov, rel = truth.moving, truth.relative
    est_rr = M.root_relative(est_bodies, truth.root)[:, rel]
    true_rr = M.root_relative(truth.bodies, truth.root)[:, rel]
    cols: dict[str, np.ndarray] = {
        "method": np.full(t, method, dtype=object),
        "frame": np.arange(t),
        "time_s": np.arange(t) / truth.fps,
        "time_ms": M.time_per_frame_ms(out.seconds),
        "status": np.array(out.status, dtype=object) if len(out.status) == t else np.full(t, ""),
        "iterations": out.iterations if len(out.iterations) == t else np.full(t, -1),
        "mpjpe_mm": _over(mov, t, lambda: M.mpjpe_mm(est_bodies[:, mov], truth.bodies[:, mov])),
        "mpjpe_all_mm": M.mpjpe_mm(est_bodies, truth.bodies),
        "mpjpe_root_rel_mm": _over(rel, t, lambda: M.mpjpe_mm(est_rr, true_rr)),
        # a similarity transform needs three points
        "pa_mpjpe_mm": _over(rel, t, lambda: M.procrustes_mpjpe_mm(est_rr, true_rr), need=3),
        "reproj_px": _over(
            mov,
            t,
            lambda: M.reprojection_error_px(est_bodies[:, mov], truth.bodies[:, mov], truth.camera),
        ),
        "accel_err_mm_per_frame2": _over(
            rel, t, lambda: M.acceleration_error_mm_per_frame2(est_rr, true_rr)
        ),
        "jitter_mm_per_frame3": _over(mov, t, lambda: M.jitter_mm_per_frame3(est_bodies[:, mov])),
    }
    errs = M.joint_errors(out.qpos, truth.qpos, truth.joints)
    angular = [v for k, v in errs.items() if k.endswith("_deg")]
    cols["joint_err_rms_deg"] = (
        np.sqrt(np.mean(np.stack(angular) ** 2, axis=0)) if angular else np.full(t, np.nan)
    )
    cols.update(
        _trajectory_columns(
            "root",
            est_bodies[:, truth.root],
            est_rot[:, truth.root],
            truth.bodies[:, truth.root],
            truth.rotations[:, truth.root],
            truth.root_joint is not None,
        )
    )
    per_site: dict[str, list] = {}  # "<quantity>_<unit>" → one (T,) array per site
    for i, (site, true_pos) in enumerate(truth.sites.items()):
        est = est_sites[:, i]
        if truth.schedules[site] is not None:
            values = _scheduled_site(est, true_pos, truth.schedules[site])
        else:
            comp = M.site_error_components_mm(est, true_pos, truth.normals[site])
            values = {
                "err_mm": comp["total_mm"],
                "normal_mm": comp["normal_mm"],
                "parallel_mm": comp["parallel_mm"],
                "violation_mm": M.constraint_violation_mm(est, true_locus(truth.loci[site])),
                "slide_mm_per_frame": M.site_slide_mm_per_frame(est, true_pos, truth.normals[site]),
            }
        for key, v in values.items():
            cols[f"site_{site}_{key}"] = v
            per_site.setdefault(key, []).append(v)
        for k in ("x", "y", "z"):
            cols[f"site_{site}_{k}_m"] = est[:, "xyz".index(k)]
        b = truth.site_body[site]
        cols.update(
            _trajectory_columns(
                site, est, est_rot[:, b], true_pos, truth.rotations[:, b], tracked=True
            )
        )
    cols.update({f"site_{key}": _site_mean(v) for key, v in per_site.items()})
    cols.update({f"err_{k}": v for k, v in errs.items()})
    diag = getattr(out, "diagnostics", {}) or {}
    cols.update({f"diag_{k}": v for k, v in diag.items() if len(v) == t})
    return pd.DataFrame(cols)


def _rmse(values: pd.Series) -> float:
    """RMSE over the finite entries (NaN if none) — evo's ATE/RPE statistic."""
    return float(np.sqrt((values**2).mean()))


def summary_row(
    method: str,
    description: str,
    table: pd.DataFrame,
    truth: Truth,
    out,
    *,
    lost_mm: float = LOST_MPJPE_MM,
) -> dict:
    """One summary row of a method's per-frame table: means over frames (NaN frames left
    out) unless the name says otherwise (``_max``, ``_final``, ``rmse``); ATE and RPE are
    RMSEs over frames as evo reports them. Root columns are NaN when the root (the free
    joint, found by kind) is not tracked."""
    errs = {c[4:]: table[c].to_numpy() for c in table if c.startswith("err_")}
    per_joint, overall = M.joint_rmse_deg(errs)
    root = truth.root_joint
    root_rot = f"{root}_rot_deg" if root is not None else None
    root_trans = errs.get(f"{root}_trans_mm") if root is not None else None
    no_root = {k: v for k, v in errs.items() if k.endswith("_deg") and k != root_rot}
    row = {
        "method": method,
        "n_frames": len(table),
        "joint_rmse_deg": overall,
        "joint_rmse_no_root_deg": M.joint_rmse_deg(no_root)[1],
        "root_rot_rmse_deg": per_joint[root_rot] if root_rot is not None else np.nan,
        "root_trans_rmse_mm": float(np.sqrt(np.mean(root_trans**2)))
        if root_trans is not None
        else np.nan,
        "root_trans_err_mm": float(pd.Series(root_trans).mean())
        if root_trans is not None
        else np.nan,
        "mpjpe_mm": float(table["mpjpe_mm"].mean()),
        "mpjpe_max_mm": float(table["mpjpe_mm"].max()),
        "mpjpe_final_mm": float(table["mpjpe_mm"].iloc[-1]),
        "mpjpe_all_mm": float(table["mpjpe_all_mm"].mean()),
        "mpjpe_root_rel_mm": float(table["mpjpe_root_rel_mm"].mean()),
        "pa_mpjpe_mm": float(table["pa_mpjpe_mm"].mean()),
        "reproj_px": float(table["reproj_px"].mean()),
        "accel_err_mm_per_frame2": float(table["accel_err_mm_per_frame2"].mean()),
        "jitter_mm_per_frame3": float(table["jitter_mm_per_frame3"].mean()),
    }
    if "site_err_mm" in table:
        row.update(
            {
                "site_err_mm": float(table["site_err_mm"].mean()),
                "site_err_max_mm": float(table["site_err_mm"].max()),
                "site_normal_mm": float(table["site_normal_mm"].mean()),
                "site_parallel_mm": float(table["site_parallel_mm"].mean()),
                "site_violation_mm": float(table["site_violation_mm"].mean()),
                "site_violation_max_mm": float(table["site_violation_mm"].max()),
                "site_slide_mm_per_frame": float(table["site_slide_mm_per_frame"].mean()),
            }
        )
    for name in ["root", *truth.sites]:
        row[f"ate_se3_{name}_mm"] = _rmse(table[f"ape_se3_{name}_mm"])
        row[f"ate_sim3_{name}_mm"] = _rmse(table[f"ape_sim3_{name}_mm"])
        row[f"rpe_{name}_mm"] = _rmse(table[f"rpe_{name}_mm"])
    row.update(
        {
            # a frame without a finite pose counts as lost
            "lost_frame": M.first_lost_frame(table["mpjpe_mm"].fillna(np.inf).to_numpy(), lost_mm),
            "lost_threshold_mm": lost_mm,
            # frame 0 is the given pose: time only the tracked frames
            "time_ms_median": float(np.nanmedian(table["time_ms"].iloc[1:]))
            if len(table) > 1
            else np.nan,
            "time_ms_mean": float(np.nanmean(table["time_ms"].iloc[1:]))
            if len(table) > 1
            else np.nan,
            "description": description,
            "note": getattr(out, "note", ""),
        }
    )
    row.update({f"rmse_{k}": v for k, v in per_joint.items()})
    return row


def surface_table(method: str, out: MethodOutput, truth: Truth) -> pd.DataFrame:
    """Per (site, round) errors of estimated surfaces against the TRUE locus of the site."""
    rows = []
    for r in out.surfaces:
        row = {
            "method": method,
            "site": r["site"],
            "round": r["round"],
            "distance_mm": 1000.0 * r["distance_m"],
            "max_distance_mm": 1000.0 * r.get("max_distance_m", np.nan),
            "best": bool(r.get("best", False)),
            "status": r.get("status", ""),
            "photometric": r.get("photometric", np.nan),
            "newton_step_mm": 1000.0 * r.get("newton_step_m", np.nan),
            "accepted": r.get("accepted", True),
            "pull_px": r.get("pull_px", np.nan),
            "both_directions": bool(r.get("both_directions", False)),
        }
        first_site = r["site"].split("+")[0]  # sites sharing one surface: "a+b+..."
        row.update(M.surface_errors(r["surface"], true_locus(truth.loci[first_site])))
        rows.append(row)
    return pd.DataFrame(rows)
