"""Which model surface points the camera sees at a pose: rendered segmentation + depth.

The body model is rendered off-screen with MuJoCo at a :class:`geotrack.Camera` (pose from
R, t; frustum from K, so any principal point and fx ≠ fy are honoured). Each geom's mask is
eroded near its silhouette (pixels there mix body and background), the remaining pixels are
back-projected with their z-depth into camera-frame points and attached to their body in
body-local coordinates so they move with the pose (the model pixels of eq. 4).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from geotrack._gl import gl_context_error
from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError

__all__ = ["ModelPoints", "ModelRenderer", "stride_camera", "eroded_labels"]


@dataclass(frozen=True, eq=False)
class ModelPoints:
    """Model surface points attached to bodies.

    Attributes
    ----------
    body : ndarray of shape (N,), int
        MuJoCo body id of each point.
    geom : ndarray of shape (N,), int
        MuJoCo geom id the point lies on.
    local : ndarray of shape (N, 3), metres
        Point in its body's frame.
    """

    body: np.ndarray
    geom: np.ndarray
    local: np.ndarray

    def __len__(self) -> int:
        return len(self.body)

    @functools.cached_property
    def segments(self) -> list[tuple[int, int, int]] | None:
        """``(body, start, stop)`` of each run of one body when the points are sorted by
        body (as the tracker keeps them), else None."""
        b = self.body
        if len(b) == 0 or np.any(b[1:] < b[:-1]):
            return None
        starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        stops = np.r_[starts[1:], len(b)]
        return [(int(b[lo]), int(lo), int(hi)) for lo, hi in zip(starts, stops, strict=True)]

    def world(self, xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
        """World positions (N, 3), metres, given body poses ``xpos`` (nbody, 3), ``xmat``
        (nbody, 3, 3) from :meth:`BodyModel.body_poses`."""
        if self.segments is not None and len(self.body) > 1:  # one product per body
            out = np.empty_like(self.local)
            for b, lo, hi in self.segments:
                out[lo:hi] = self.local[lo:hi] @ xmat[b].T + xpos[b]
            return out
        b = self.body
        return xpos[b] + np.einsum("nij,nj->ni", xmat[b], self.local)

    def subset(self, index) -> ModelPoints:
        return ModelPoints(self.body[index], self.geom[index], self.local[index])

    @staticmethod
    def concatenate(parts) -> ModelPoints:
        return ModelPoints(
            np.concatenate([p.body for p in parts]),
            np.concatenate([p.geom for p in parts]),
            np.concatenate([p.local for p in parts]),
        )


class ModelRenderer:
    """Off-screen renderer of a body model at a fixed calibrated camera.

    Geom ids and z-depth come from one pass (MuJoCo's segmentation colours and the depth
    buffer of the same draw), about 3x cheaper than a segmentation pass plus a depth pass.

    Parameters
    ----------
    body : BodyModel
    camera : Camera
        The camera whose images are rendered (its width x height).
    multisample : bool
        Anti-aliased colour images (4x MSAA). Off by default: segmentation must not blend
        ids at edges, and single-sample rendering is several times faster on llvmpipe.

    Raises
    ------
    RuntimeError
        From :func:`geotrack._gl.gl_context_error` when no OpenGL context can be made.
    """

    def __init__(self, body: BodyModel, camera: Camera, *, multisample: bool = False):
        self.body = body
        self.camera = camera
        model = body.model
        self._gl = None
        self._ctx = None
        # The off-screen buffer's size and samples are read when the context is made; the
        # model's own settings are restored afterwards.
        saved = (
            int(model.vis.quality.offsamples),
            int(model.vis.global_.offwidth),
            int(model.vis.global_.offheight),
        )
        model.vis.quality.offsamples = 4 if multisample else 0
        model.vis.global_.offwidth = max(saved[1], camera.width)
        model.vis.global_.offheight = max(saved[2], camera.height)
        try:
            self._gl = mujoco.GLContext(camera.width, camera.height)
            self._gl.make_current()
            self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
            self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        except Exception as exc:  # the GL backends raise assorted types
            self.close()
            raise gl_context_error(exc) from exc
        finally:
            model.vis.quality.offsamples = saved[0]
            model.vis.global_.offwidth = saved[1]
            model.vis.global_.offheight = saved[2]
        self._buffer = (camera.width, camera.height)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._data = mujoco.MjData(model)
        self._vcam = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, self._vcam)
        self._perturb = mujoco.MjvPerturb()
        # Geoms of bodies welded to the world (floor, props) carry no motion: never points.
        self._moving_geom = model.body_weldid[model.geom_bodyid] != 0
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # sites are markers, not surface
        self.set_camera(camera)
        # z-buffer (reversed, ZEROFAR) to metric depth: depth = d / (zbuf + c)
        near = np.float32(model.vis.map.znear * model.stat.extent)
        far = np.float32(model.vis.map.zfar * model.stat.extent)
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._depth_c = float(np.float32(-0.5) * c - np.float32(0.5))
        self._depth_d = float(np.float32(-0.5) * d)

    def set_camera(self, camera: Camera) -> None:
        """Render at another camera from now on; it may not be larger than the first one
        (the off-screen buffer's size is fixed when the renderer is made)."""
        if camera.width > self._buffer[0] or camera.height > self._buffer[1]:
            raise GeoTrackError(
                f"ModelRenderer.set_camera: {camera.width}x{camera.height} exceeds the "
                f"renderer's {self._buffer[0]}x{self._buffer[1]} buffer; make a new renderer"
            )
        self.camera = camera
        self._rect = mujoco.MjrRect(0, 0, camera.width, camera.height)
        self._rgb = np.empty((camera.height, camera.width, 3), np.uint8)
        self._zbuf = np.empty((camera.height, camera.width), np.float32)

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL may already be gone
            pass

    def _draw(self, qpos, *, segment: bool) -> None:
        if self._ctx is None:
            raise RuntimeError("ModelRenderer is closed")
        model, d = self.body.model, self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(model, d)
        mujoco.mj_camlight(model, d)
        scene = self._scene
        mujoco.mjv_updateScene(
            model, d, self._option, self._perturb, self._vcam, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        cam = self.camera
        forward = cam.R[2]  # camera z axis in world coordinates
        up = -cam.R[1]  # vision y points down
        for gl in scene.camera:
            near = gl.frustum_near
            gl.pos[:] = cam.center
            gl.forward[:] = forward
            gl.up[:] = up
            # Image spans u in [-0.5, W - 0.5], v in [-0.5, H - 0.5] (pixel-index coords).
            left = (-0.5 - cam.cx) / cam.fx * near
            right = (cam.width - 0.5 - cam.cx) / cam.fx * near
            gl.frustum_center = 0.5 * (left + right)
            gl.frustum_width = 0.5 * (right - left)
            gl.frustum_top = (0.5 + cam.cy) / cam.fy * near
            gl.frustum_bottom = -(cam.height - 0.5 - cam.cy) / cam.fy * near
            gl.orthographic = 0
        self._gl.make_current()
        mujoco.mjr_render(self._rect, scene, self._ctx)

    def rgb(self, qpos) -> np.ndarray:
        """Colour image (H, W, 3) uint8 of the model at ``qpos`` (lighting as in the MJCF)."""
        self._draw(qpos, segment=False)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        return np.flipud(self._rgb).copy()

    def geoms_and_depth(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """Geom id (H, W) int32 (−1 = background or static geom) and z-depth (H, W)
        float32, metres (np.inf on background), at ``qpos``."""
        self._draw(qpos, segment=True)
        mujoco.mjr_readPixels(self._rgb, self._zbuf, self._rect, self._ctx)
        scene = self._scene
        lut = np.full(max(scene.ngeom + 1, 256), -1, np.int32)  # segid + 1 -> moving geom
        for i in range(scene.ngeom):
            g = scene.geoms[i]
            if (
                g.segid >= 0
                and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
                and self._moving_geom[g.objid]
            ):
                lut[g.segid + 1] = g.objid
        # Only the box around the model's pixels is converted; the rest is background.
        if scene.ngeom < 255:  # ids fit the red channel
            seg = cv2.extractChannel(self._rgb, 0)
            x, y, w, h = cv2.boundingRect(seg)
        else:
            rgb = self._rgb.astype(np.int32)
            seg = np.clip(rgb[..., 0] | (rgb[..., 1] << 8) | (rgb[..., 2] << 16), 0, len(lut) - 1)
            x, y, w, h = cv2.boundingRect((seg > 0).astype(np.uint8))
        H = self._rgb.shape[0]
        geom = np.full((H, self._rgb.shape[1]), -1, np.int32)
        depth = np.full(geom.shape, np.inf, np.float32)
        if w and h:
            box = np.s_[H - y - h : H - y, x : x + w]  # OpenGL rows run bottom-up
            g = lut[seg[y : y + h, x : x + w][::-1]]
            valid = g >= 0
            z = self._zbuf[y : y + h, x : x + w][::-1][valid].astype(np.float64)
            d = np.full(g.shape, np.inf, np.float32)
            d[valid] = self._depth_d / (z + self._depth_c)
            geom[box], depth[box] = g, d
        return geom, depth

    def visible_points(self, qpos, *, erosion_px: int = 1, stride: int = 1):
        """Model pixels at ``qpos``: eroded per-geom masks, back-projected and attached.

        Parameters
        ----------
        qpos : ndarray of shape (nq,)
        erosion_px : int
            Pixels removed from each geom's mask along its boundary (0 = none).
        stride : int
            Keep every ``stride``-th pixel in rows and columns (thins the point set).

        Returns
        -------
        points : ModelPoints
        pixels : ndarray of shape (N, 2), (u, v) pixel-index coordinates
        depth : ndarray of shape (N,), metres
        geom_image : ndarray of shape (H, W), int32, the un-eroded geom ids
        depth_image : ndarray of shape (H, W), float32, metres
        """
        geom, depth = self.geoms_and_depth(qpos)
        keep = eroded_labels(geom, erosion_px)
        if stride > 1:
            grid = np.zeros_like(keep)
            grid[::stride, ::stride] = True
            keep &= grid
        v, u = np.nonzero(keep)
        g = geom[v, u]
        z = depth[v, u].astype(float)
        uv = np.stack([u, v], 1).astype(float)
        p_cam = self.camera.backproject(uv, z)
        p_world = (p_cam - self.camera.t) @ self.camera.R
        xpos, xmat = self.body.body_poses(qpos)
        b = self.body.model.geom_bodyid[g].astype(int)
        local = np.einsum("nji,nj->ni", xmat[b], p_world - xpos[b])
        return ModelPoints(b, g.astype(int), local), uv, z, geom, depth


def stride_camera(camera: Camera, stride: int) -> Camera:
    """The camera seeing every ``stride``-th pixel: its pixel (i, j) is pixel
    (stride·i, stride·j) of ``camera`` (K scaled by 1/stride about pixel (0, 0))."""
    if stride == 1:
        return camera
    K = camera.K.copy()
    K[:2] /= stride
    w = -(-camera.width // stride)
    h = -(-camera.height // stride)
    return Camera(K, camera.R, camera.t, w, h)


def labels_box(labels: np.ndarray, pad: int):
    """The (rows, columns) slices of the box around the pixels with a label ≥ 0, grown by
    ``pad`` pixels and clipped to the image; None when no pixel has one."""
    x, y, w, h = cv2.boundingRect((labels >= 0).view(np.uint8))
    if not (w and h):
        return None
    H, W = labels.shape
    return np.s_[max(y - pad, 0) : min(y + h + pad, H), max(x - pad, 0) : min(x + w + pad, W)]


def eroded_labels(labels: np.ndarray, radius: int) -> np.ndarray:
    """Pixels (H, W) bool whose (2r+1)² neighbourhood holds one label ≥ 0 only.

    Computed in the box around the labelled pixels (outside it nothing is kept), on the
    labels + 1 as uint8 or uint16 when they fit (every negative label becomes 0, which
    differs from every label ≥ 0 as each negative one did)."""
    inside = labels >= 0
    if radius <= 0:
        return inside
    keep = np.zeros(labels.shape, bool)
    box = labels_box(labels, radius)
    if box is None:
        return keep
    top = labels[box].max()
    if top < np.iinfo(np.uint16).max:
        f = (np.maximum(labels[box], -1) + 1).astype(np.uint8 if top < 255 else np.uint16)
        border = 0.0
    else:
        f, border = labels[box].astype(np.float32), -1.0
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    lo = cv2.erode(f, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=border)
    hi = cv2.dilate(f, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=border)
    keep[box] = inside[box] & (lo == f) & (hi == f)
    return keep
