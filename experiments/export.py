"""Trajectory exports: joint-space CSV and TUM-format joint-centre trajectories.

``<method>_qpos.csv``
    columns ``frame, time_s`` and one column per qpos entry named by joint: a free joint
    ``<j>_x_m, <j>_y_m, <j>_z_m, <j>_qw, <j>_qx, <j>_qy, <j>_qz`` (world frame, MuJoCo
    quaternion order), a hinge ``<j>_rad``, a slide ``<j>_m``, a ball ``<j>_qw … <j>_qz``.
``tum/<method>/<body>.txt``
    one file per body of the body model (its frame origin is the joint centre; the pelvis
    file is the root's pose), lines ``timestamp tx ty tz qx qy qz qw`` — time in seconds
    (frame / fps), position in metres and the body's orientation as a unit quaternion
    (scalar last, TUM order), world frame. Readable by ``evo_traj tum``.
``tum/<method>/site_<site>.txt``
    the same for each constrained site: the site's position and the orientation of the
    body that carries it (``site_`` keeps a site apart from a body of the same name), so
    ``evo_ape tum truth/site_grip_r.txt constrained/site_grip_r.txt -a`` checks a site.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from experiments.evaluate import joint_spec, pose_trajectory
from experiments.io import write_csv, write_text

__all__ = ["qpos_columns", "qpos_frame", "write_qpos_csv", "tum_lines", "write_tum"]


def qpos_columns(model) -> list[str]:
    """A name for every qpos entry of a BodyModel, in qpos order."""
    cols = [""] * model.nq
    suffix = {
        "free": ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"],
        "ball": ["qw", "qx", "qy", "qz"],
        "hinge": ["rad"],
        "slide": ["m"],
    }
    for name, kind, adr in joint_spec(model, model.joint_names):
        for k, s in enumerate(suffix[kind]):
            cols[adr + k] = f"{name}_{s}"
    return cols


def qpos_frame(model, qpos, fps: float) -> pd.DataFrame:
    """A (T, nq) trajectory as a DataFrame with ``frame``, ``time_s`` and named columns."""
    q = np.asarray(qpos, dtype=float)
    df = pd.DataFrame(q, columns=qpos_columns(model))
    df.insert(0, "time_s", np.arange(len(q)) / fps)
    df.insert(0, "frame", np.arange(len(q)))
    return df


def write_qpos_csv(path, model, qpos, fps: float) -> Path:
    return write_csv(path, qpos_frame(model, qpos, fps), float_format="%.9g")


def tum_lines(times, positions, rotations) -> str:
    """TUM text: ``timestamp tx ty tz qx qy qz qw`` per line.

    Parameters
    ----------
    times : ndarray of shape (T,), seconds
    positions : ndarray of shape (T, 3), metres, world frame
    rotations : ndarray of shape (T, 3, 3), body-to-world rotation matrices
    """
    quat = Rotation.from_matrix(np.asarray(rotations)).as_quat()  # x, y, z, w
    rows = np.column_stack([times, positions, quat])
    return "".join(" ".join(f"{v:.9f}" for v in r) + "\n" for r in rows)


def write_tum(directory, model, qpos, fps: float, sites=()) -> list[Path]:
    """One TUM file per body (joint centre) of ``model`` and per site in ``sites`` for the
    trajectory ``qpos``; frames without a finite pose are left out (TUM lines carry their
    timestamp)."""
    q = np.asarray(qpos, dtype=float)
    frames = np.flatnonzero(np.all(np.isfinite(q), axis=1))  # TUM has gaps, not NaN
    xpos, xmat, site_pos = pose_trajectory(model, q[frames], sites)
    times = frames / fps
    paths = []
    for i, name in enumerate(model.body_names):
        path = Path(directory) / f"{name}.txt"
        write_text(path, tum_lines(times, xpos[:, i], xmat[:, i]))
        paths.append(path)
    for i, (name, site_id) in enumerate(zip(sites, model.site_ids(list(sites)), strict=True)):
        body = int(model.model.site_bodyid[site_id]) - 1  # body_names index
        path = Path(directory) / f"site_{name}.txt"
        write_text(path, tum_lines(times, site_pos[:, i], xmat[:, body]))
        paths.append(path)
    return paths
