"""Writing a Sequence for people and other tools: video, ground-truth table, camera file.

All files are written atomically (temporary file in the same directory, then os.replace).
"""

from __future__ import annotations

import csv
import io
import json
import tempfile
from pathlib import Path

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from geotrack import video as geotrack_video  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from sim_scenes.sequence import Sequence, atomic_write  # noqa: E402

__all__ = ["check_writable", "qpos_columns", "ground_truth_rows", "write_video", "write_all"]


def check_writable(directory, *, create: bool = True) -> Path:
    """Check that files can be written into ``directory``.

    It must be a directory or not exist yet, and the directory it is or would be made in
    (its nearest existing ancestor) must accept a new file. With ``create`` it is made now;
    without, nothing is left on disk, so a command can check its output before any work
    and create it only when it writes.

    Raises
    ------
    GeoTrackError
        One line naming the directory, why it cannot be written and the fix.
    """
    path = Path(directory)
    existing = path.absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    reason = None
    if not existing.is_dir():
        reason = "it is a file" if existing == path.absolute() else f"{str(existing)!r} is a file"
    else:
        try:
            if create:
                path.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=path if create else existing):
                pass
        except OSError as err:
            reason = err.strerror or str(err)
    if reason is not None:
        raise GeoTrackError(
            f"output directory {str(path)!r} is not writable ({reason}); "
            f"pass --out with a directory you can write to"
        )
    return path


def qpos_columns(model: mujoco.MjModel) -> list[str]:
    """Column names of qpos, by joint: ``root_x .. root_qz`` for the free joint, else the
    joint name (radians for hinges, metres for slides)."""
    cols = []
    for j in range(model.njnt):
        name = model.joint(j).name
        jtype = mujoco.mjtJoint(model.jnt_type[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            cols += [f"{name}_{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        elif jtype == mujoco.mjtJoint.mjJNT_BALL:
            cols += [f"{name}_{c}" for c in ("qw", "qx", "qy", "qz")]
        else:
            cols.append(name)
    return cols


def ground_truth_rows(seq: Sequence) -> tuple[list[str], np.ndarray]:
    """Header and table (T, 1 + nq + 3 k): frame, qpos by joint, world positions (metres) of
    the k constrained sites."""
    model = mujoco.MjModel.from_xml_string(seq.body_xml)
    data = mujoco.MjData(model)
    sites = list(dict.fromkeys(c.site for c in seq.constraints))
    header = ["frame", *qpos_columns(model)]
    header += [f"{s}_{c}" for s in sites for c in ("x", "y", "z")]
    rows = np.empty((seq.n_frames, len(header)))
    for t, q in enumerate(seq.qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos = [data.site(s).xpos for s in sites]
        rows[t] = np.concatenate([[t], q, *pos]) if pos else np.concatenate([[t], q])
    return header, rows


def write_video(path, frames: np.ndarray, fps: float) -> Path:
    """Frames (T, H, W, 3) uint8 RGB -> an H.264 video at ``fps`` that browsers play (mp4v
    where H.264 is unavailable), atomically (:func:`geotrack.video.write_video`)."""
    return geotrack_video.write_video(path, frames, fps, crf=18)


def write_all(seq: Sequence, out_dir, name: str, *, sequence: bool = False) -> dict[str, Path]:
    """Write ``name.mp4``, ``ground_truth.csv`` and ``camera.json`` to ``out_dir`` (with
    ``sequence`` also ``name.npz``, the whole Sequence: 130 MB for a default render, a copy
    of the cache entry); returns the paths by kind."""
    out = check_writable(out_dir)
    header, rows = ground_truth_rows(seq)
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    for r in rows:
        writer.writerow([int(r[0]), *(f"{v:.17g}" for v in r[1:])])
    paths = {
        "video": write_video(out / f"{name}.mp4", seq.frames, seq.fps),
        "ground_truth": out / "ground_truth.csv",
        "camera": out / "camera.json",
    }
    atomic_write(paths["ground_truth"], lambda f: f.write(text.getvalue().encode()))
    cam = json.dumps(seq.camera.to_dict(), indent=2).encode()
    atomic_write(paths["camera"], lambda f: f.write(cam))
    if sequence:
        paths["sequence"] = seq.save(out / f"{name}.npz")
    return paths
