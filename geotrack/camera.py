"""Pinhole camera in the vision convention: x right, y down, z forward.

Pixel coordinates are (u, v) = (column, row) index coordinates: the centre of the top-left
pixel is (0, 0). A world point ``p`` is at ``x_cam = R @ p + t`` in the camera frame and at
``u = fx x/z + cx``, ``v = fy y/z + cy`` in the image (the paper's X = f x / z, Y = f y / z
with the principal point added).

Lens distortion: a camera may carry OpenCV distortion coefficients ``dist`` (the model of
``cv2.projectPoints``: k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]). The tracker
works with pinhole images only: :meth:`Camera.undistorter` resamples each frame once onto
the pinhole camera with the same K (``cv2.initUndistortRectifyMap`` + ``cv2.remap``), and
trackers refuse a camera whose ``dist`` is not zero.

Files: :meth:`Camera.save` / :meth:`Camera.load` read and write the JSON format of
``docs/own_data.md`` (``K``, optional ``dist``, ``R`` and ``t`` or ``rvec`` and ``tvec``,
``width``, ``height``).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from geotrack.errors import GeoTrackError
from geotrack.io import json_numbers, read_json, write_json

__all__ = ["Camera", "Undistorter"]

#: Lengths of OpenCV's distortion vectors (cv2.projectPoints).
_DIST_LENGTHS = (4, 5, 8, 12, 14)


def _as_points(points, name: str, width: int = 3) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != width:
        raise GeoTrackError(f"{name} must have shape (N, {width}); got {np.shape(points)}")
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated pinhole camera.

    Parameters
    ----------
    K : ndarray of shape (3, 3)
        Intrinsics in pixels, ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
    R : ndarray of shape (3, 3)
        World-to-camera rotation (vision convention).
    t : ndarray of shape (3,)
        World-to-camera translation, metres: ``x_cam = R @ x_world + t``.
    width, height : int
        Image size in pixels.
    dist : ndarray of shape (0,), (4,), (5,), (8,), (12,) or (14,), optional
        OpenCV lens-distortion coefficients of the raw frames (empty: none). Track the
        frames of a distorted camera through :meth:`undistorter`.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        K = np.asarray(self.K, dtype=float)
        R = np.asarray(self.R, dtype=float)
        t = np.asarray(self.t, dtype=float).reshape(-1)
        if K.shape != (3, 3) or R.shape != (3, 3) or t.shape != (3,):
            raise GeoTrackError(
                f"Camera needs K (3, 3), R (3, 3), t (3,); got {K.shape}, {R.shape}, {t.shape}"
            )
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise GeoTrackError("Camera K, R and t must be finite (found NaN or inf)")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise GeoTrackError("Camera R must be a rotation matrix (orthonormal, det +1)")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise GeoTrackError(
                f"Camera width and height must be positive; got {self.width}x{self.height}"
            )
        dist = np.asarray(self.dist, dtype=float).reshape(-1)
        if len(dist) not in (0, *_DIST_LENGTHS) or not np.all(np.isfinite(dist)):
            raise GeoTrackError(
                f"Camera dist must be 4, 5, 8, 12 or 14 finite OpenCV distortion coefficients "
                f"(k1, k2, p1, p2[, k3, ...]) or empty; got {len(dist)} values {dist.tolist()}"
            )
        object.__setattr__(self, "dist", dist if np.any(dist) else np.zeros(0))
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # -- intrinsics -------------------------------------------------------------------
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def center(self) -> np.ndarray:
        """Optical centre in the world frame, metres, shape (3,)."""
        return -self.R.T @ self.t

    # -- geometry ---------------------------------------------------------------------
    def to_camera(self, points_world) -> np.ndarray:
        """World points (N, 3), metres → camera frame (N, 3), metres."""
        p = _as_points(points_world, "points_world")
        return p @ self.R.T + self.t

    def project_camera(self, points_cam) -> np.ndarray:
        """Camera-frame points (N, 3), metres, z > 0 → pixels (N, 2) as (u, v)."""
        p = _as_points(points_cam, "points_cam")
        z = p[:, 2]
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], 1)

    def project(self, points_world) -> np.ndarray:
        """World points (N, 3), metres → pixels (N, 2) as (u, v)."""
        return self.project_camera(self.to_camera(points_world))

    def projection_jacobian(self, points_cam) -> np.ndarray:
        """d(u, v)/d(x_cam), shape (N, 2, 3), pixels per metre, at camera-frame points (N, 3)."""
        p = _as_points(points_cam, "points_cam")
        x, y, z = p.T
        jac = np.zeros((len(p), 2, 3))
        jac[:, 0, 0] = self.fx / z
        jac[:, 0, 2] = -self.fx * x / z**2
        jac[:, 1, 1] = self.fy / z
        jac[:, 1, 2] = -self.fy * y / z**2
        return jac

    def backproject(self, pixels, depth) -> np.ndarray:
        """Pixels (N, 2) as (u, v) and z-depth (N,), metres → camera-frame points (N, 3)."""
        uv = _as_points(pixels, "pixels", width=2)
        z = np.asarray(depth, dtype=float).reshape(-1)
        if z.shape[0] != uv.shape[0]:
            raise GeoTrackError(f"depth must have shape ({len(uv)},); got {np.shape(depth)}")
        x = (uv[:, 0] - self.cx) / self.fx * z
        y = (uv[:, 1] - self.cy) / self.fy * z
        return np.stack([x, y, z], 1)

    # -- construction and serialisation -------------------------------------------------
    @classmethod
    def from_mujoco(cls, model, data, camera, width: int, height: int) -> Camera:
        """The camera of an MJCF ``<camera>`` after ``mj_kinematics``/``mj_forward``.

        ``f = 0.5 H / tan(fovy / 2)`` with fovy vertical; MuJoCo cameras look along −z with
        y up, so ``R = diag(1, -1, -1) @ cam_xmat.T`` (docs/facts.md, checked against
        segmentation to a few pixels of 76,800).
        """
        cam = data.camera(camera)
        fovy = float(model.camera(camera).fovy[0])
        f = 0.5 * height / np.tan(np.radians(fovy) / 2)
        K = np.array([[f, 0.0, width / 2 - 0.5], [0.0, f, height / 2 - 0.5], [0.0, 0.0, 1.0]])
        R = np.diag([1.0, -1.0, -1.0]) @ np.asarray(cam.xmat).reshape(3, 3).T
        t = -R @ np.asarray(cam.xpos)
        return cls(K, R, t, width, height)

    @classmethod
    def from_opencv(cls, K, dist, rvec, tvec, width: int, height: int) -> Camera:
        """A camera from OpenCV calibration results (``cv2.calibrateCamera``,
        ``cv2.solvePnP``): intrinsics ``K`` (3, 3), distortion ``dist`` (None or OpenCV's
        coefficient vector), the world-to-camera rotation as a Rodrigues vector ``rvec``
        (3,) and translation ``tvec`` (3,), metres, and the image size in pixels."""
        rvec = np.asarray(rvec, dtype=float).reshape(-1)
        if rvec.shape != (3,) or not np.all(np.isfinite(rvec)):
            raise GeoTrackError(f"rvec must be 3 finite numbers (Rodrigues); got {rvec.tolist()}")
        R = cv2.Rodrigues(rvec)[0]
        dist = np.zeros(0) if dist is None else dist
        return cls(
            np.asarray(K, float), R, np.asarray(tvec, float).reshape(-1), width, height, dist
        )

    @property
    def distorted(self) -> bool:
        """True when the raw frames have lens distortion (``dist`` not all zero)."""
        return len(self.dist) > 0

    def pinhole(self) -> Camera:
        """The same camera without lens distortion (the camera of undistorted frames)."""
        return Camera(self.K, self.R, self.t, self.width, self.height)

    def undistorter(self) -> Undistorter:
        """The map from this camera's raw frames to :meth:`pinhole` frames (computed once;
        apply it to every frame before tracking)."""
        return Undistorter(self)

    def distort_pixels(self, pixels) -> np.ndarray:
        """Pinhole pixels (N, 2) → where they appear in the raw (distorted) frame, (N, 2)."""
        uv = _as_points(pixels, "pixels", width=2)
        if not self.distorted:
            return uv.copy()
        x = np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy])
        pts = np.column_stack([x, np.ones(len(x))])
        out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        return out.reshape(-1, 2)

    def undistort_pixels(self, pixels) -> np.ndarray:
        """Raw-frame pixels (N, 2) (e.g. clicked in the video) → pinhole pixels (N, 2)."""
        uv = _as_points(pixels, "pixels", width=2)
        if not self.distorted:
            return uv.copy()
        out = cv2.undistortPoints(
            uv.reshape(-1, 1, 2),
            self.K,
            self.dist,
            R=None,
            P=self.K,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9),
        )
        return out.reshape(-1, 2)

    def to_dict(self) -> dict:
        """JSON-ready dict of K, R, t, width, height (and dist when there is distortion)."""
        d = {
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "width": self.width,
            "height": self.height,
        }
        if self.distorted:
            d["dist"] = self.dist.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "camera") -> Camera:
        """Inverse of :meth:`to_dict`; also takes ``rvec``/``tvec`` instead of ``R``/``t``.
        Errors name ``source`` (the file) and the key."""
        if not isinstance(d, dict):
            raise GeoTrackError(
                f"{source}: expected a JSON object with keys K, R, t, width, height; "
                f"got {type(d).__name__}"
            )
        known = {"K", "dist", "R", "t", "rvec", "tvec", "width", "height"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise GeoTrackError(
                f"{source}: unknown key(s) {unknown}; a camera has K, dist (optional), R and t "
                "(or rvec and tvec), width, height"
            )
        pose = ("R", "t") if "R" in d or "t" in d else ("rvec", "tvec")
        for key in ("K", *pose, "width", "height"):
            if key not in d:
                raise GeoTrackError(
                    f"{source}: missing key {key!r}; a camera has K (3x3), R (3x3 world->camera)"
                    " and t (3, metres) or rvec and tvec, width and height (pixels)"
                )
        shapes = {"K": (3, 3), "R": (3, 3), "t": (3,), "rvec": (3,), "tvec": (3,)}
        arrays = {}
        for key in (*pose, "K"):
            arrays[key] = json_numbers(d[key], source, key, shapes[key])
        for key in ("width", "height"):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v <= 0:
                raise GeoTrackError(
                    f"{source}: {key!r} must be a positive integer (pixels); got {v!r}"
                )
        dist = d.get("dist")
        if dist is not None:
            dist = json_numbers(dist, source, "dist").reshape(-1) if dist else np.zeros(0)
            if len(dist) not in (0, *_DIST_LENGTHS):
                raise GeoTrackError(
                    f"{source}: 'dist' must hold 4, 5, 8, 12 or 14 OpenCV coefficients "
                    f"(k1, k2, p1, p2[, k3, ...]); got {len(dist)}"
                )
        try:
            if pose == ("R", "t"):
                return cls(
                    arrays["K"],
                    _nearest_rotation(arrays["R"]),
                    arrays["t"],
                    d["width"],
                    d["height"],
                    np.zeros(0) if dist is None else dist,
                )
            return cls.from_opencv(
                arrays["K"], dist, arrays["rvec"], arrays["tvec"], d["width"], d["height"]
            )
        except GeoTrackError as err:
            raise GeoTrackError(f"{source}: {err}") from err

    def save(self, path) -> Path:
        """Write the camera as JSON (:meth:`to_dict`) to ``path`` atomically."""
        return write_json(path, self.to_dict())

    @classmethod
    def load(cls, path) -> Camera:
        """Read a camera JSON file (see the module docstring and ``docs/own_data.md``)."""
        return cls.from_dict(read_json(path, "camera"), source=str(path))

    def scaled(self, factor: float) -> Camera:
        """The same camera for an image resized by ``factor`` (pyramid levels)."""
        s = float(factor)
        K = self.K.copy()
        K[0, 0] *= s
        K[1, 1] *= s
        K[0, 2] = (K[0, 2] + 0.5) * s - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * s - 0.5
        return Camera(K, self.R, self.t, round(self.width * s), round(self.height * s), self.dist)


def _nearest_rotation(R: np.ndarray) -> np.ndarray:
    """``R`` made exactly orthonormal when it is one up to the rounding of a file written
    with a few decimals (within 1e-4); anything else is left for Camera to refuse."""
    if np.allclose(R @ R.T, np.eye(3), rtol=0, atol=1e-12):
        return R
    U, _, Vt = np.linalg.svd(R)
    nearest = U @ Vt
    if np.linalg.det(nearest) > 0 and np.max(np.abs(nearest - R)) < 1e-4:
        return nearest
    return R


class Undistorter:
    """Resample raw frames of a distorted camera onto its pinhole camera.

    The lookup maps are made once (``cv2.initUndistortRectifyMap`` with the new camera
    matrix equal to K, so the pinhole camera keeps K, R, t and the image size); each call
    is one ``cv2.remap`` (bilinear). Pixels whose source lies outside the raw frame are
    filled from its nearest edge.

    Attributes
    ----------
    camera : Camera
        The pinhole camera of the undistorted frames (track with this one).
    source : Camera
        The distorted camera of the raw frames.
    """

    def __init__(self, camera: Camera):
        self.source = camera
        self.camera = camera.pinhole()
        self._maps = None
        if camera.distorted:
            m1, m2 = cv2.initUndistortRectifyMap(
                camera.K,
                camera.dist,
                None,
                camera.K,
                (camera.width, camera.height),
                cv2.CV_32FC1,
            )
            self._maps = cv2.convertMaps(m1, m2, cv2.CV_16SC2)

    def __call__(self, frame) -> np.ndarray:
        """A raw frame (H, W, 3) or (H, W) → the pinhole frame of the same shape and dtype."""
        arr = np.asarray(frame)
        if arr.shape[:2] != (self.source.height, self.source.width):
            raise GeoTrackError(
                f"the frame is {arr.shape[1]}x{arr.shape[0]} (W x H) but the camera is "
                f"{self.source.width}x{self.source.height}"
            )
        if self._maps is None:
            return arr
        return cv2.remap(arr, *self._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def frames(self, frames):
        """Undistort an iterable of frames lazily (one at a time)."""
        for frame in frames:
            yield self(frame)
