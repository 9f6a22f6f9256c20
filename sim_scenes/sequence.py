"""A rendered sequence with exact ground truth, and its file format.

A sequence file is one compressed ``.npz``: the arrays ``frames``, ``qpos``, ``depth`` and
``segmentation`` plus ``meta``, the UTF-8 bytes of a JSON document with everything else
(joint names, fps, camera, MJCF strings, constraints, tracked joints, config, prior). It
loads without pickle. Format 2 added the prior; a format-1 file is refused with a message
(the render cache then renders the scene again).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.prior import SurfacePrior
from geotrack.surfaces import SiteConstraint

__all__ = ["Sequence", "FORMAT_VERSION"]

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
        if self.depth is not None:
            object.__setattr__(self, "depth", np.asarray(self.depth, dtype=np.float32))
        if self.segmentation is not None:
            object.__setattr__(self, "segmentation", np.asarray(self.segmentation, np.int32))

    @property
    def n_frames(self) -> int:
        return self.frames.shape[0]

    def metadata(self) -> dict:
        """Everything but the arrays, JSON-ready."""
        return {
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
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        return path

    @classmethod
    def load(cls, path) -> Sequence:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise GeoTrackError(f"no sequence file at {str(path)!r}")
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode("utf-8"))
            if meta.get("format_version") != FORMAT_VERSION:
                raise GeoTrackError(
                    f"{path} has sequence format {meta.get('format_version')!r}; "
                    f"this code reads {FORMAT_VERSION}: render it again"
                )
            return cls(
                frames=z["frames"],
                qpos=z["qpos"],
                joint_names=meta["joint_names"],
                fps=meta["fps"],
                camera=Camera.from_dict(meta["camera"]),
                body_xml=meta["body_xml"],
                scene_xml=meta["scene_xml"],
                constraints=tuple(SiteConstraint.from_dict(c) for c in meta["constraints"]),
                tracked_joints=tuple(meta["tracked_joints"]),
                depth=z["depth"] if "depth" in z.files else None,
                segmentation=z["segmentation"] if "segmentation" in z.files else None,
                config=meta["config"],
                prior=tuple(SurfacePrior.from_dict(p) for p in meta["prior"]),
            )


def atomic_write(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file beside ``path``, then rename it over."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise GeoTrackError(
            f"cannot write to directory {str(path.parent)!r} ({err.strerror}); "
            f"choose a writable output directory"
        ) from err
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
