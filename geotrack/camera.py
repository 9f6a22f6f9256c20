"""Pinhole camera in the vision convention: x right, y down, z forward.

Pixel coordinates are (u, v) = (column, row) index coordinates: the centre of the top-left
pixel is (0, 0). A world point ``p`` is at ``x_cam = R @ p + t`` in the camera frame and at
``u = fx x/z + cx``, ``v = fy y/z + cy`` in the image (the paper's X = f x / z, Y = f y / z
with the principal point added).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geotrack.errors import GeoTrackError

__all__ = ["Camera"]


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
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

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

    def to_dict(self) -> dict:
        """JSON-ready dict of K, R, t, width, height."""
        return {
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "width": self.width,
            "height": self.height,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        return cls(np.array(d["K"]), np.array(d["R"]), np.array(d["t"]), d["width"], d["height"])

    def scaled(self, factor: float) -> Camera:
        """The same camera for an image resized by ``factor`` (pyramid levels)."""
        s = float(factor)
        K = self.K.copy()
        K[0, 0] *= s
        K[1, 1] *= s
        K[0, 2] = (K[0, 2] + 0.5) * s - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * s - 0.5
        return Camera(K, self.R, self.t, round(self.width * s), round(self.height * s))
