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
from geotrack.surfaces import Curve, FixedPoint

__all__ = [
    "Truth",
    "truth_of",
    "joint_spec",
    "body_trajectory",
    "frame_table",
    "summary_row",
    "surface_table",
    "LOST_MPJPE_MM",
]

#: Default lost-track threshold on MPJPE, mm: an error beyond a typical limb radius
#: (50 mm) twice over means the model no longer overlaps its image.
LOST_MPJPE_MM = 100.0

_KINDS = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


def joint_spec(model, joints=None) -> list[tuple[str, str, int]]:
    """(name, kind, qposadr) of ``joints`` (default: the tracked ones) of a BodyModel."""
    names = model.tracked_joints if joints is None else joints
    out = []
    for name in names:
        j = model.model.joint(name)
        out.append((name, _KINDS[mujoco.mjtJoint(int(j.type[0]))], int(j.qposadr[0])))
    return out


def body_trajectory(model, qpos) -> np.ndarray:
    """Joint centres (T, n_bodies, 3), metres, world frame, via BodyModel.body_positions.

    A frame whose qpos is not finite (a method that failed there) gives NaN positions."""
    nan = np.full((len(model.body_names), 3), np.nan)
    return np.stack(
        [
            model.body_positions(q) if np.all(np.isfinite(q)) else nan
            for q in np.asarray(qpos, dtype=float)
        ]
    )


def _root_index(model) -> int:
    for name in model.joint_names:
        j = model.model.joint(name)
        if int(j.type[0]) == mujoco.mjtJoint.mjJNT_FREE:
            return int(model.model.jnt_bodyid[j.id]) - 1
    return 0


def moving_bodies(model) -> np.ndarray:
    """Indices (into ``body_names``) of the bodies a tracked joint can move: those with a
    tracked joint on themselves or an ancestor. The others are exact by construction
    (held at q0) and only dilute MPJPE."""
    m = model.model
    carriers = {int(m.jnt_bodyid[m.joint(j).id]) for j in model.tracked_joints}
    out = []
    for b in range(1, m.nbody):
        a = b
        while a > 0 and a not in carriers:
            a = int(m.body_parentid[a])
        if a > 0:
            out.append(b - 1)
    return np.array(out, dtype=int)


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


@dataclass(frozen=True)
class Truth:
    """Ground truth prepared once per sequence."""

    qpos: np.ndarray  # (T, nq)
    bodies: np.ndarray  # (T, J, 3) metres
    sites: dict  # site → (T, 3) metres
    loci: dict  # site → list of true loci
    normals: dict  # site → (T, k, 3)
    joints: list  # joint_spec
    root: int
    moving: np.ndarray  # body indices moved by tracked joints
    fps: float
    camera: object


def truth_of(seq, model) -> Truth:
    groups = site_groups(seq.constraints)
    qpos = np.asarray(seq.qpos, dtype=float)
    sites = {s: np.stack([model.site_positions(q, [s])[0] for q in qpos]) for s in groups}
    loci = {s: [c.surface for c in cons] for s, cons in groups.items()}
    return Truth(
        qpos=qpos,
        bodies=body_trajectory(model, qpos),
        sites=sites,
        loci=loci,
        normals={s: _normals(loci[s], sites[s]) for s in groups},
        joints=joint_spec(model),
        root=_root_index(model),
        moving=moving_bodies(model),
        fps=float(seq.fps),
        camera=seq.camera,
    )


def frame_table(method: str, out: MethodOutput, truth: Truth, model) -> pd.DataFrame:
    """One row per frame: every per-frame metric (units in the column names)."""
    est_bodies = body_trajectory(model, out.qpos)
    t = len(out.qpos)
    cols: dict[str, np.ndarray] = {
        "method": np.full(t, method, dtype=object),
        "frame": np.arange(t),
        "time_s": np.arange(t) / truth.fps,
        "time_ms": M.time_per_frame_ms(out.seconds),
        "status": np.array(out.status, dtype=object) if len(out.status) == t else np.full(t, ""),
        "iterations": out.iterations if len(out.iterations) == t else np.full(t, -1),
        "mpjpe_mm": M.mpjpe_mm(est_bodies, truth.bodies),
        "mpjpe_moving_mm": M.mpjpe_mm(est_bodies[:, truth.moving], truth.bodies[:, truth.moving])
        if len(truth.moving)
        else np.zeros(t),
        "mpjpe_pelvis_mm": M.pelvis_aligned_mpjpe_mm(est_bodies, truth.bodies, truth.root),
        "mpjpe_pa_mm": M.procrustes_mpjpe_mm(est_bodies, truth.bodies),
        "reproj_px": M.reprojection_error_px(est_bodies, truth.bodies, truth.camera),
        "accel_err_mm_s2": M.acceleration_error_mm_s2(est_bodies, truth.bodies, truth.fps),
    }
    errs = M.joint_errors(out.qpos, truth.qpos, truth.joints)
    angular = [v for k, v in errs.items() if k.endswith("_deg")]
    cols["joint_err_rms_deg"] = (
        np.sqrt(np.mean(np.stack(angular) ** 2, axis=0)) if angular else np.full(t, np.nan)
    )
    site_err, site_par, site_nor, site_vio = [], [], [], []
    for site, true_pos in truth.sites.items():
        est = np.stack(
            [
                model.site_positions(q, [site])[0] if np.all(np.isfinite(q)) else np.full(3, np.nan)
                for q in out.qpos
            ]
        )
        comp = M.site_error_components_mm(est, true_pos, truth.normals[site])
        vio = M.constraint_violation_mm(est, true_locus(truth.loci[site]))
        cols[f"site_{site}_err_mm"] = comp["total_mm"]
        cols[f"site_{site}_normal_mm"] = comp["normal_mm"]
        cols[f"site_{site}_parallel_mm"] = comp["parallel_mm"]
        cols[f"site_{site}_violation_mm"] = vio
        for k in ("x", "y", "z"):
            cols[f"site_{site}_{k}_m"] = est[:, "xyz".index(k)]
        site_err.append(comp["total_mm"])
        site_par.append(comp["parallel_mm"])
        site_nor.append(comp["normal_mm"])
        site_vio.append(vio)
    if truth.sites:
        cols["site_err_mm"] = np.mean(site_err, axis=0)
        cols["site_normal_mm"] = np.mean(site_nor, axis=0)
        cols["site_parallel_mm"] = np.mean(site_par, axis=0)
        cols["site_violation_mm"] = np.mean(site_vio, axis=0)
    cols.update({f"err_{k}": v for k, v in errs.items()})
    return pd.DataFrame(cols)


def summary_row(
    method: str,
    description: str,
    table: pd.DataFrame,
    truth: Truth,
    out,
    *,
    lost_mm: float = LOST_MPJPE_MM,
) -> dict:
    """One summary row of a method's per-frame table (means over frames unless named)."""
    errs = {c[4:]: table[c].to_numpy() for c in table if c.startswith("err_")}
    per_joint, overall = M.joint_rmse_deg(errs)
    root_rot = [k for k in per_joint if k.endswith("_rot_deg")]
    hinge_only = {k: v for k, v in errs.items() if k.endswith("_deg") and k not in root_rot}
    trans = [k for k in errs if k.endswith("_trans_mm")]
    row = {
        "method": method,
        "n_frames": len(table),
        "joint_rmse_deg": overall,
        "joint_rmse_no_root_deg": M.joint_rmse_deg(hinge_only)[1],
        "root_rot_rmse_deg": per_joint[root_rot[0]] if root_rot else np.nan,
        "root_trans_rmse_mm": float(np.sqrt(np.mean(errs[trans[0]] ** 2))) if trans else np.nan,
        "mpjpe_mm": float(table["mpjpe_mm"].mean()),
        "mpjpe_max_mm": float(table["mpjpe_mm"].max()),
        "mpjpe_final_mm": float(table["mpjpe_mm"].iloc[-1]),
        "mpjpe_moving_mm": float(table["mpjpe_moving_mm"].mean()),
        "mpjpe_pelvis_mm": float(table["mpjpe_pelvis_mm"].mean()),
        "mpjpe_pa_mm": float(table["mpjpe_pa_mm"].mean()),
        "reproj_px": float(table["reproj_px"].mean()),
        "accel_err_mm_s2": float(table["accel_err_mm_s2"].mean()),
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
            }
        )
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
        }
        first_site = r["site"].split("+")[0]  # sites sharing one surface: "a+b+..."
        row.update(M.surface_errors(r["surface"], true_locus(truth.loci[first_site])))
        rows.append(row)
    return pd.DataFrame(rows)
