"""Files: atomic writes, JSON reading with one-line errors, and trajectory tables.

Every writer goes to a temporary file in the target directory and ``os.replace``-s it into
place, so a reader never sees a half-written file and a crash leaves the previous version
intact.

Trajectory formats (written by the command line and by ``experiments``):

``qpos.csv``
    columns ``frame, time_s`` and one column per qpos entry named by joint: a free joint
    ``<j>_x_m, <j>_y_m, <j>_z_m, <j>_qw, <j>_qx, <j>_qy, <j>_qz`` (world frame, MuJoCo
    quaternion order), a hinge ``<j>_rad``, a slide ``<j>_m``, a ball ``<j>_qw … <j>_qz``.
TUM files (``<body>.txt``, ``site_<site>.txt``)
    one file per body of the body model (its frame origin is the joint centre), lines
    ``timestamp tx ty tz qx qy qz qw`` — time in seconds (frame / fps), position in metres
    and the body's orientation as a unit quaternion (scalar last, TUM order), world frame;
    and one per constrained site: the site's position and the orientation of the body that
    carries it (``site_`` keeps a site apart from a body of the same name). Readable by
    ``evo_traj tum``. Frames without a finite pose are left out (TUM lines carry their
    timestamp).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from geotrack.errors import GeoTrackError

__all__ = [
    "atomic_path",
    "temp_path_beside",
    "file_mode",
    "commit",
    "write_text",
    "write_json",
    "write_csv",
    "read_json",
    "json_numbers",
    "joint_spec",
    "pose_trajectory",
    "qpos_columns",
    "qpos_frame",
    "write_qpos_csv",
    "tum_lines",
    "write_tum",
]


# -- atomic writes ---------------------------------------------------------------------------
def temp_path_beside(path) -> Path:
    """A new empty temporary file in ``path``'s directory (created if needed), with
    ``path``'s suffix so that format-sniffing writers (matplotlib, video encoders) see the
    right extension. Move it into place with :func:`commit`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    return Path(tmp)


def file_mode() -> int:
    """The mode a plain ``open`` would give a new file: 0o666 without the process's umask
    bits (0644 under the usual 022)."""
    try:  # Linux >= 4.7 shows the umask without changing it
        with open("/proc/self/status", encoding="ascii") as f:
            umask = next(int(line.split()[1], 8) for line in f if line.startswith("Umask:"))
    except (OSError, StopIteration, ValueError, IndexError):
        umask = os.umask(0o022)
        os.umask(umask)
    return 0o666 & ~umask


def commit(tmp, path) -> Path:
    """Replace ``path`` by the finished temporary file ``tmp``, with the mode of a plain
    ``open`` (mkstemp makes files private; results are for reading)."""
    os.chmod(tmp, file_mode())
    os.replace(tmp, path)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``. On an
    exception it is removed and ``path`` is untouched."""
    tmp = temp_path_beside(path)
    try:
        yield tmp
        commit(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON (numpy scalars/arrays converted) atomically."""
    return write_text(path, json.dumps(obj, indent=2, default=_json_default) + "\n")


def write_csv(path, frame: pd.DataFrame, **kwargs) -> Path:
    """Write a pandas DataFrame to CSV atomically (``index=False`` unless given)."""
    kwargs.setdefault("index", False)
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, **kwargs)
    return Path(path)


def read_json(path, what: str = "JSON"):
    """The parsed contents of a JSON file; a missing or malformed file is one
    GeoTrackError naming the file (and the line and column of a syntax error)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GeoTrackError(f"{what} file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise GeoTrackError(f"{what} file {str(path)!r} cannot be read: {err}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise GeoTrackError(
            f"{path}: not valid JSON ({err.msg} at line {err.lineno}, column {err.colno})"
        ) from None


def json_numbers(value, source: str, key: str, shape=None) -> np.ndarray:
    """``value`` read from a JSON file as a float array (of ``shape`` if given); anything
    else is one GeoTrackError naming the file ``source`` and the ``key``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    ok = arr is not None and arr.size > 0 and bool(np.all(np.isfinite(arr)))
    if not ok or (shape is not None and arr.shape != tuple(shape)):
        want = "finite numbers" + ("" if shape is None else f" of shape {tuple(shape)}")
        got = json.dumps(value, default=str)
        raise GeoTrackError(
            f"{source}: {key!r} must be {want}; got {got if len(got) <= 60 else got[:57] + '...'}"
        )
    return arr


# -- trajectories ----------------------------------------------------------------------------
_KINDS = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}


def joint_spec(model, joints=None) -> list[tuple[str, str, int]]:
    """(name, kind, qposadr) of ``joints`` (default: the tracked ones) of a BodyModel;
    ``kind`` is "free", "ball", "slide" or "hinge"."""
    names = model.tracked_joints if joints is None else joints
    out = []
    for name in names:
        j = model.model.joint(name)
        out.append((name, _KINDS[mujoco.mjtJoint(int(j.type[0]))], int(j.qposadr[0])))
    return out


def pose_trajectory(model, qpos, sites=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body poses and site positions along a trajectory, world frame.

    Parameters
    ----------
    model : geotrack.BodyModel
    qpos : ndarray of shape (T, nq)
    sites : sequence of str
        Site names of the body model.

    Returns
    -------
    positions : ndarray of shape (T, n_bodies, 3)
        Body frame origins (joint centres), metres, in the order of ``body_names``.
    rotations : ndarray of shape (T, n_bodies, 3, 3)
        Body-to-world rotation matrices.
    site_positions : ndarray of shape (T, len(sites), 3)
        Metres. A frame whose qpos is not finite (a method that failed there) is NaN in all
        three.
    """
    q = np.asarray(qpos, dtype=float)
    n_b, sites = len(model.body_names), list(sites)
    pos = np.full((len(q), n_b, 3), np.nan)
    rot = np.full((len(q), n_b, 3, 3), np.nan)
    site_pos = np.full((len(q), len(sites), 3), np.nan)
    for t in np.flatnonzero(np.all(np.isfinite(q), axis=1)):
        xpos, xmat = model.body_poses(q[t])
        pos[t], rot[t] = xpos[1:], xmat[1:]  # body 0 is the world
        if sites:
            site_pos[t] = model.site_positions(q[t], sites)
    return pos, rot, site_pos


_SUFFIX = {
    "free": ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"],
    "ball": ["qw", "qx", "qy", "qz"],
    "hinge": ["rad"],
    "slide": ["m"],
}


def qpos_columns(model) -> list[str]:
    """A name for every qpos entry of a BodyModel, in qpos order (see the module
    docstring)."""
    cols = [""] * model.nq
    for name, kind, adr in joint_spec(model, model.joint_names):
        for k, s in enumerate(_SUFFIX[kind]):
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
    """Write ``qpos`` (T, nq) as :func:`qpos_frame` to ``path`` atomically."""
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
    trajectory ``qpos`` (T, nq), in ``directory``; returns the paths."""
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
