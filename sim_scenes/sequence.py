"""A rendered sequence with exact ground truth, and its file format.

A sequence file is one compressed ``.npz``: the arrays ``frames``, ``qpos``, ``depth`` and
``segmentation`` plus ``meta``, the UTF-8 bytes of a JSON document with everything else
(joint names, fps, camera, MJCF strings, constraints, tracked joints, config, prior). It
loads without pickle. Format 2 added the prior; a format-1 file is refused with a message
(the render cache then renders the scene again).

Reading checks every member: zip keeps a CRC-32 of each and numpy reads each array whole,
so a truncated, empty or bit-flipped file is a one-line GeoTrackError, never different
data (3,000 random single-bit flips of a small file: 2,936 errors, 64 in unused header
bits with the data unchanged, none silent). Writing is atomic (:func:`atomic_write`).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.io import file_mode
from geotrack.prior import SurfacePrior
from geotrack.surfaces import SiteConstraint
from sim_scenes._signals import interrupts_deferred

__all__ = ["Sequence", "FORMAT_VERSION", "atomic_write", "read_metadata", "stale_temporary_files"]

FORMAT_VERSION = 2


@dataclass(frozen=True, eq=False)
class Sequence:
    """Frames of a scene and the exact state that produced them.

    Attributes
    ----------
    frames : ndarray of shape (T, H, W, 3), uint8
        RGB images.
    qpos : ndarray of shape (T, nq), float64
        Generalised coordinates of the model compiled from ``body_xml`` (root free joint
        position in metres, world frame, then its unit quaternion w, x, y, z; hinges in rad).
    joint_names : list of str
        The body model's joints in qpos order; the root is the free joint ``"root"``.
    fps : float
        Frames per second.
    camera : geotrack.Camera
        The static camera (vision convention, world -> camera).
    body_xml : str
        Self-contained MJCF of the tracked body only (compiles alone).
    scene_xml : str
        MJCF of everything that was rendered (environment, body, camera).
    constraints : tuple of geotrack.SiteConstraint
        Geometric constraints that hold exactly in every frame; sites exist in ``body_xml``.
        The truth: a method given them is told the true surfaces.
    tracked_joints : tuple of str
        Joints a tracker should estimate; the others stay at their frame-0 value.
    depth : ndarray of shape (T, H, W), float32
        z-depth in metres along the camera's optical axis, ``inf`` on background.
    segmentation : ndarray of shape (T, H, W), int32
        Body id in the model compiled from ``body_xml``; -1 for background and environment.
    config : dict
        scene, seed, n_frames, width, height, fps, noise_sigma, shading and scene parameters.
    prior : tuple of geotrack.SurfacePrior
        What a user knows without measuring: which sites share a surface, its family and
        any known direction (for surface estimation, sec. 3). Never a true surface.
    extra_views : tuple of ndarray of shape (T, H_k, W_k, 3), uint8
        Frames of the cameras after the first (``sim_scenes.render(n_cameras=N)``); empty
        for one camera. ``depth`` and ``segmentation`` are of the first camera only.
    extra_cameras : tuple of geotrack.Camera
        Their cameras, one per extra view.

    ``views`` and ``cameras`` are every camera's frames and camera, the first camera's
    (``frames``, ``camera``) first.
    """

    frames: np.ndarray
    qpos: np.ndarray
    joint_names: list
    fps: float
    camera: Camera
    body_xml: str
    scene_xml: str
    constraints: tuple = ()
    tracked_joints: tuple = ()
    depth: np.ndarray = field(default=None)
    segmentation: np.ndarray = field(default=None)
    config: dict = field(default_factory=dict)
    prior: tuple = ()
    extra_views: tuple = ()
    extra_cameras: tuple = ()

    def __post_init__(self):
        frames = np.asarray(self.frames)
        if frames.ndim != 4 or frames.shape[3] != 3 or frames.dtype != np.uint8:
            raise GeoTrackError(
                f"Sequence frames must be uint8 of shape (T, H, W, 3); "
                f"got {frames.dtype} {frames.shape}"
            )
        T, H, W = frames.shape[:3]
        qpos = np.asarray(self.qpos, dtype=np.float64)
        if qpos.ndim != 2 or qpos.shape[0] != T or qpos.shape[1] < 7:
            raise GeoTrackError(
                f"Sequence qpos must have shape (T={T}, nq); got {np.shape(self.qpos)}"
            )
        for name in ("depth", "segmentation"):
            arr = getattr(self, name)
            if arr is not None and np.shape(arr) != (T, H, W):
                raise GeoTrackError(
                    f"Sequence {name} must have shape {(T, H, W)}; got {np.shape(arr)}"
                )
        if (self.camera.height, self.camera.width) != (H, W):
            raise GeoTrackError(
                f"Sequence camera is {self.camera.width}x{self.camera.height} "
                f"but frames are {W}x{H}"
            )
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "qpos", qpos)
        object.__setattr__(self, "joint_names", list(self.joint_names))
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "tracked_joints", tuple(self.tracked_joints))
        prior = tuple(self.prior)
        if not all(isinstance(p, SurfacePrior) for p in prior):
            raise GeoTrackError(
                f"Sequence prior must be a sequence of geotrack.SurfacePrior; "
                f"got {[type(p).__name__ for p in prior]}"
            )
        object.__setattr__(self, "prior", prior)
        views = tuple(np.asarray(v) for v in self.extra_views)
        cams = tuple(self.extra_cameras)
        if len(views) != len(cams) or not all(isinstance(c, Camera) for c in cams):
            raise GeoTrackError(
                f"Sequence extra_views and extra_cameras must pair up (one geotrack.Camera "
                f"per view); got {len(views)} views and {[type(c).__name__ for c in cams]}"
            )
        for k, (v, c) in enumerate(zip(views, cams), start=1):
            if v.dtype != np.uint8 or v.shape != (T, c.height, c.width, 3):
                raise GeoTrackError(
                    f"Sequence view {k} must be uint8 of shape {(T, c.height, c.width, 3)} "
                    f"(its camera's size); got {v.dtype} {v.shape}"
                )
        object.__setattr__(self, "extra_views", views)
        object.__setattr__(self, "extra_cameras", cams)
        if self.depth is not None:
            object.__setattr__(self, "depth", np.asarray(self.depth, dtype=np.float32))
        if self.segmentation is not None:
            object.__setattr__(self, "segmentation", np.asarray(self.segmentation, np.int32))

    @property
    def n_frames(self) -> int:
        return self.frames.shape[0]

    @property
    def views(self) -> tuple:
        """Every camera's frames, (T, H, W, 3) uint8 each; ``views[0] is frames``."""
        return (self.frames, *self.extra_views)

    @property
    def cameras(self) -> tuple:
        """Every camera; ``cameras[0] is camera``."""
        return (self.camera, *self.extra_cameras)

    def metadata(self) -> dict:
        """Everything but the arrays, JSON-ready (``extra_cameras`` only when there are)."""
        meta = {
            "format_version": FORMAT_VERSION,
            "joint_names": self.joint_names,
            "fps": self.fps,
            "camera": self.camera.to_dict(),
            "body_xml": self.body_xml,
            "scene_xml": self.scene_xml,
            "constraints": [c.to_dict() for c in self.constraints],
            "tracked_joints": list(self.tracked_joints),
            "config": self.config,
            "prior": [p.to_dict() for p in self.prior],
        }
        if self.extra_cameras:
            meta["extra_cameras"] = [c.to_dict() for c in self.extra_cameras]
        return meta

    def save(self, path) -> Path:
        """Write the sequence to ``path`` (a .npz file) atomically; returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        meta = np.frombuffer(json.dumps(self.metadata()).encode("utf-8"), dtype=np.uint8)
        arrays = {"frames": self.frames, "qpos": self.qpos, "meta": meta}
        if self.depth is not None:
            arrays["depth"] = self.depth
        if self.segmentation is not None:
            arrays["segmentation"] = self.segmentation
        for k, view in enumerate(self.extra_views, start=1):
            arrays[f"frames_{k}"] = view
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        return path

    @classmethod
    def load(cls, path) -> Sequence:
        """Read a file written by :meth:`save`.

        Raises
        ------
        GeoTrackError
            No file at ``path``; a damaged file (truncated, empty or bit-flipped: every
            array is read whole, so zip's CRC-32 check runs on each); another format.
        """
        path = Path(path)
        with _reading(path) as z:
            meta = _metadata(z, path)
            arrays = {name: z[name] for name in _ARRAYS if name in z.files}
            extra = meta.get("extra_cameras", [])
            views = tuple(z[f"frames_{k}"] for k in range(1, len(extra) + 1))
            return cls(
                frames=arrays["frames"],
                qpos=arrays["qpos"],
                joint_names=meta["joint_names"],
                fps=meta["fps"],
                camera=Camera.from_dict(meta["camera"]),
                body_xml=meta["body_xml"],
                scene_xml=meta["scene_xml"],
                constraints=tuple(SiteConstraint.from_dict(c) for c in meta["constraints"]),
                tracked_joints=tuple(meta["tracked_joints"]),
                depth=arrays.get("depth"),
                segmentation=arrays.get("segmentation"),
                config=meta["config"],
                prior=tuple(SurfacePrior.from_dict(p) for p in meta["prior"]),
                extra_views=views,
                extra_cameras=tuple(Camera.from_dict(c) for c in extra),
            )


_ARRAYS = ("frames", "qpos", "depth", "segmentation")
_VIEW = re.compile(r"^frames_[1-9][0-9]*$")  # the frames of the cameras after the first


@contextlib.contextmanager
def _reading(path: Path) -> Iterator[np.lib.npyio.NpzFile]:
    """Open a sequence file; any failure while the block reads it is a GeoTrackError."""
    if not path.is_file():
        raise GeoTrackError(f"no sequence file at {str(path)!r}")
    try:  # our own file object: np.load leaves its own open when a zip header is bad
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            unknown = {f for f in z.files if not _VIEW.match(f)} - {*_ARRAYS, "meta"}
            if unknown:  # e.g. a flipped bit in a name: "depth" would read as missing
                raise KeyError(f"unknown members {sorted(unknown)}")
            yield z
    except GeoTrackError:
        raise
    except Exception as err:
        # A damaged or foreign file raises whatever the layer that trips over it raises:
        # zipfile (BadZipFile on a bad CRC-32 or header, RuntimeError "encrypted" or
        # NotImplementedError for a flipped flag bit), zlib.error, numpy on a bad .npy
        # header (ValueError, SyntaxError, tokenize.TokenError, MemoryError for a flipped
        # shape) or an empty file (EOFError), KeyError / TypeError on a meta document that
        # is not a sequence's. The message keeps the type, so a bug would still show.
        detail = " ".join(f"{type(err).__name__}: {err}".split())
        raise GeoTrackError(
            f"{path} is damaged or not a sequence file ({detail}): write it again"
        ) from err


def _document(z) -> dict:
    meta = json.loads(bytes(z["meta"]).decode("utf-8"))
    if not isinstance(meta, dict):
        raise TypeError(f"meta is a JSON {type(meta).__name__}, not an object")
    return meta


def _metadata(z, path: Path) -> dict:
    meta = _document(z)
    if meta.get("format_version") != FORMAT_VERSION:
        raise GeoTrackError(
            f"{path} has sequence format {meta.get('format_version')!r}; "
            f"this code reads {FORMAT_VERSION}: render it again"
        )
    return meta


def read_metadata(path) -> dict:
    """The JSON document of a sequence file (:meth:`Sequence.metadata`), of any format
    version, without reading its arrays; GeoTrackError as :meth:`Sequence.load`."""
    path = Path(path)
    with _reading(path) as z:
        return _document(z)


def atomic_write(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file beside ``path``, then rename it over.

    The file gets the mode a plain ``open`` would give (0666 less the umask: 0644 under
    the usual 022). The temporary file, ``.<name>.<pid>@<host>.<random>.tmp``, is removed
    on any exception, KeyboardInterrupt included; one a killed process leaves is found by
    :func:`stale_temporary_files`. Ctrl-C and SIGTERM wait for ``write`` to return (a
    second or two for a large render), then leave no file.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _unwritable(path, err) from err
    # The name is chosen before the file exists, so an interrupt that lands just after
    # the file is created (before its descriptor is returned) still finds it to remove.
    tmp = path.with_name(f".{path.name}.{os.getpid()}@{_HOST}.{secrets.token_hex(8)}.tmp")
    try:
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_BINARY, 0o600)
        except OSError as err:
            raise _unwritable(path, err) from err
        with interrupts_deferred(), os.fdopen(fd, "wb") as f:
            write(f)  # an interrupt is acted on when the write returns (then: no file)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


_O_BINARY = getattr(os, "O_BINARY", 0)


def _unwritable(path: Path, err: OSError) -> GeoTrackError:
    return GeoTrackError(
        f"cannot write to directory {str(path.parent)!r} ({err.strerror}); "
        f"choose a writable output directory"
    )


# The whole host name (dots made dashes): hosts sharing a cache on a network file system
# must not take each other's live writers for dead ones of their own.
_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"
_TEMP = re.compile(r"^\..+\.tmp$")
_WRITER = re.compile(r"\.(?P<pid>\d+)@(?P<host>[A-Za-z0-9-]+)\.[0-9a-f]+\.tmp$")
STALE_AFTER_S = 3600.0


def stale_temporary_files(directory, *, max_age_s: float = STALE_AFTER_S) -> list[Path]:
    """Temporary files of :func:`atomic_write` in ``directory`` that no writer will finish:
    the writer (named in the file name) is a dead process on this host, or the file has
    not changed for ``max_age_s`` seconds (an hour by default; a 500 MB render is written
    in well under a minute), which also covers files of other hosts and older names."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    now = time.time()
    stale = []
    for path in sorted(directory.iterdir()):
        if not _TEMP.match(path.name):
            continue
        writer = _WRITER.search(path.name)
        try:
            old = now - path.stat().st_mtime > max_age_s
        except FileNotFoundError:  # renamed into place or removed meanwhile
            continue
        dead = (
            writer is not None
            and writer["host"] == _HOST
            and not _process_alive(int(writer["pid"]))
        )
        if old or dead:
            stale.append(path)
    return stale


def _process_alive(pid: int) -> bool:
    if os.name != "posix":  # os.kill(pid, 0) would terminate the process on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, another user's
        return True
    return True
