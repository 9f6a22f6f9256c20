"""Image brightness E, its spatial gradients (E_X, E_Y) and sampling (eq. 1).

Operators (pixel-index coordinates, u = column, v = row):

- brightness ``E``: grey level in [0, 1] (uint8 / 255, RGB averaged with BT.601 weights);
- optional Gaussian pre-smoothing with standard deviation ``sigma`` pixels;
- central differences ``E_X(u, v) = (E(u+1, v) − E(u−1, v)) / 2`` and
  ``E_Y(u, v) = (E(u, v+1) − E(u, v−1)) / 2``, replicated border, per pixel;
- temporal gradient ``E_t`` = brightness difference of two images at the same points;
- pyramid levels by ``cv2.pyrDown`` (5-tap Gaussian, then every second pixel), so a pixel at
  (u, v) on level l sits at (u, v) / 2^l on level l + 1;
- sampling at sub-pixel points with ``cv2.remap`` (bilinear).
"""

from __future__ import annotations

import cv2
import numpy as np

from geotrack.camera import Camera

__all__ = [
    "brightness",
    "smooth",
    "spatial_gradients",
    "pyramid",
    "level_camera",
    "sample",
    "inside",
]

_MAP_WIDTH = 1024  # remap maps are laid out as rows of this width (OpenCV limits map sides)

_DX = np.array([[-0.5, 0.0, 0.5]], np.float32)


def brightness(frame: np.ndarray) -> np.ndarray:
    """Grey image (H, W) float32 from (H, W) or (H, W, 3) uint8 (→ [0, 1]) or float (as is)."""
    img = np.asarray(frame)
    scale = 1.0 / 255.0 if img.dtype == np.uint8 else 1.0
    img = np.multiply(img, np.float32(scale), dtype=np.float32)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return img


def smooth(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian pre-smoothing with standard deviation ``sigma`` pixels (0 = none)."""
    if sigma <= 0:
        return image
    return cv2.GaussianBlur(image, (0, 0), sigmaX=float(sigma), borderType=cv2.BORDER_REPLICATE)


def spatial_gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference gradients ``(E_X, E_Y)``, each (H, W) float32, per pixel."""
    ex = cv2.filter2D(image, cv2.CV_32F, _DX, borderType=cv2.BORDER_REPLICATE)
    ey = cv2.filter2D(image, cv2.CV_32F, _DX.T, borderType=cv2.BORDER_REPLICATE)
    return ex, ey


def pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """``levels`` images, finest first, each a ``cv2.pyrDown`` of the previous."""
    out = [image]
    for _ in range(levels - 1):
        out.append(cv2.pyrDown(out[-1]))
    return out


def level_camera(camera: Camera, level: int) -> Camera:
    """The camera of pyramid level ``level``: K scaled by 2^-level about pixel (0, 0),
    matching ``cv2.pyrDown``'s sampling (pixel u on level l is pixel u/2 on level l+1)."""
    if level == 0:
        return camera
    s = 0.5**level
    K = camera.K.copy()
    K[:2] *= s
    w, h = camera.width, camera.height
    for _ in range(level):
        w, h = (w + 1) // 2, (h + 1) // 2
    return Camera(K, camera.R, camera.t, w, h)


def sample(stack: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples of an (H, W) or (H, W, C) float32 image at pixels ``uv`` (N, 2).

    Returns (N,) or (N, C). Points outside the image get the replicated border value; callers
    drop them with :func:`inside`.
    """
    n = len(uv)
    rows = max(1, -(-n // _MAP_WIDTH))
    m = np.zeros((rows * _MAP_WIDTH, 2), np.float32)
    m[:n] = uv
    out = cv2.remap(
        stack,
        m.reshape(rows, _MAP_WIDTH, 2),
        None,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return out.reshape(rows * _MAP_WIDTH, *stack.shape[2:])[:n]


def inside(uv: np.ndarray, width: int, height: int, margin: float = 1.0) -> np.ndarray:
    """Points (N, 2) at least ``margin`` pixels inside the image, (N,) bool."""
    u, v = uv[:, 0], uv[:, 1]
    return (u >= margin) & (v >= margin) & (u <= width - 1 - margin) & (v <= height - 1 - margin)
