"""Dense optical flow between consecutive frames (OpenCV DIS and Farneback).

The flow ``F`` of a frame pair is the (H, W, 2) float32 field with ``F[v, u] = (du, dv)``:
the pixel (u, v) of the first frame is seen at ``(u + du, v + dv)`` in the second, in pixel
index coordinates (see :mod:`geotrack.camera`).

Settings (what a user would pick, checked on the project's textured scenes):

- ``dis-ultrafast`` / ``dis-fast`` / ``dis-medium``: OpenCV's DIS presets unchanged
  (``cv2.DISOPTICAL_FLOW_PRESET_*``: 8 px patches, stride 4/4/3, finest pyramid scale
  2/2/1, 12/16/25 gradient-descent iterations, 0/5/5 variational refinement iterations).
  The presets are what a user reaches for; changing them would make the names lie.
- ``farneback``: ``pyr_scale=0.5, levels=4, winsize=11, iterations=4, poly_n=5,
  poly_sigma=1.1`` — four levels for 10+ px/frame motion at 640x480 (3 or 5 changed
  nothing on the door clip). The window is a compromise measured on 640x480 clips
  (2026-12-12): the door's thin forearm prefers small windows (frames 30–60, grip error
  2.4 / 2.4 / 2.5 mm at 11 / 9 / 7 px; on an earlier render 12.9 mm at 7 px, 32.5 at 15),
  the skier larger ones (frames 0–40, MPJPE 16.6 mm at 15 px, 18.3 at 11, 21.5 at 7);
  OpenCV's sample uses 15.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from geotrack.errors import GeoTrackError

__all__ = ["DENSE_METHODS", "dense_flow", "to_gray"]

_DIS_PRESETS = {
    "dis-ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "dis-fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "dis-medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}

_FARNEBACK = dict(
    pyr_scale=0.5, levels=4, winsize=11, iterations=4, poly_n=5, poly_sigma=1.1, flags=0
)

DENSE_METHODS = (*_DIS_PRESETS, "farneback")
"""Names of the dense flow methods, fastest DIS preset first."""

FlowFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def to_gray(frame) -> np.ndarray:
    """A frame (H, W, 3) or (H, W), uint8 or float brightness in [0, 1] → (H, W) uint8 gray
    (OpenCV's flow needs 8-bit images; BT.601 weights as :func:`geotrack.gradients.brightness`)."""
    img = np.asarray(frame)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if img.ndim == 3:
        return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img)


def dense_flow(method: str) -> FlowFn:
    """A function ``(gray0, gray1) -> flow (H, W, 2) float32`` for ``method``.

    DIS keeps its internal buffers between calls, so each tracker run makes its own.

    Parameters
    ----------
    method : str
        One of :data:`DENSE_METHODS`.
    """
    if method in _DIS_PRESETS:
        dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[method])
        return lambda g0, g1: dis.calc(g0, g1, None)
    if method == "farneback":
        return lambda g0, g1: cv2.calcOpticalFlowFarneback(g0, g1, None, **_FARNEBACK)
    raise GeoTrackError(
        f"unknown dense flow method {method!r}; expected one of {', '.join(DENSE_METHODS)}"
    )
