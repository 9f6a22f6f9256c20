"""Sparse KLT features: Shi–Tomasi corners inside the model mask, pyramidal Lucas–Kanade.

Settings (chosen on 640x480 clips of the project's scenes, 2026-12-12; each comparison in one
process on one render, because the scenes changed during the day; door = frames 30–60,
grip error; ski = frames 0–40 with constraints, MPJPE):

- detection: ``cv2.goodFeaturesToTrack`` with ``quality_level=0.01``, ``block_size=5``
  (door, 11 px window: 4.7 mm vs 8.4 with 3) and ``min_distance`` of 1 % of the image
  diagonal (8 px at 640x480) so the corners spread over every part, also the small hand;
- tracking: ``cv2.calcOpticalFlowPyrLK`` with an 11x11 window, 4 pyramid levels and 30
  iterations or 0.01 px. Door: 4.7 mm (11 px), 5.4 (9), 8.7 (7); on an earlier door render
  12.6 (11), 35 (15), 44 (21); ski: 9.3 mm (11) vs 15.8 (15). OpenCV's customary 15–21 px
  windows straddle the thin forearm and the background;
- a forward–backward check (track t → t+1 → t) drops corners that do not come back to
  within ``fb_threshold_px`` (0.5 px; 1.0 px made no difference on the door clip).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geotrack.errors import GeoTrackError

__all__ = ["KLTOptions", "detect_features", "track_features"]


@dataclass(frozen=True)
class KLTOptions:
    """Settings of the KLT feature tracker (see the module docstring for the choices).

    Attributes
    ----------
    max_features : int
        Corners kept at most (the model's share of the image rarely holds more).
    refresh_fraction : float
        New corners are detected when fewer than ``refresh_fraction * max_features`` survive.
    quality_level : float
        Shi–Tomasi quality relative to the strongest corner.
    min_distance : float or None
        Pixels between corners; None = 1 % of the image diagonal.
    block_size : int
        Pixels of the corner detector's averaging block.
    window : int
        Pixels of the (square) Lucas–Kanade window.
    levels : int
        Pyramid levels above the full-resolution image.
    fb_threshold_px : float
        Maximum forward–backward error, pixels.
    """

    max_features: int = 600
    refresh_fraction: float = 0.7
    quality_level: float = 0.01
    min_distance: float | None = None
    block_size: int = 5
    window: int = 11
    levels: int = 4
    fb_threshold_px: float = 0.5

    def __post_init__(self):
        checks = {
            "max_features": self.max_features >= 1,
            "refresh_fraction": 0 < self.refresh_fraction <= 1,
            "quality_level": 0 < self.quality_level < 1,
            "min_distance": self.min_distance is None or self.min_distance >= 0,
            "block_size": self.block_size >= 3,
            "window": self.window >= 3 and self.window % 2 == 1,
            "levels": self.levels >= 0,
            "fb_threshold_px": self.fb_threshold_px > 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            k = bad[0]
            raise GeoTrackError(
                f"KLTOptions.{k} = {getattr(self, k)!r} is out of range; expected "
                + {
                    "max_features": "an integer >= 1",
                    "refresh_fraction": "a fraction in (0, 1]",
                    "quality_level": "a value in (0, 1)",
                    "min_distance": "None or pixels >= 0",
                    "block_size": "an integer >= 3",
                    "window": "an odd integer >= 3",
                    "levels": "an integer >= 0",
                    "fb_threshold_px": "pixels > 0",
                }[k]
            )

    def _min_distance(self, shape) -> float:
        if self.min_distance is not None:
            return float(self.min_distance)
        return 0.01 * float(np.hypot(*shape[:2]))


def detect_features(gray, mask, existing, options: KLTOptions, n_max: int) -> np.ndarray:
    """Up to ``n_max`` new corners inside ``mask``, away from ``existing`` ones.

    Parameters
    ----------
    gray : ndarray of shape (H, W), uint8
    mask : ndarray of shape (H, W), bool
        Where corners may be found (the model's visible pixels).
    existing : ndarray of shape (M, 2)
        Current features (u, v), pixels; new corners keep ``min_distance`` from them.

    Returns
    -------
    ndarray of shape (K, 2), float32
        New corners (u, v), pixels, K <= n_max.
    """
    if n_max <= 0:
        return np.zeros((0, 2), np.float32)
    allowed = mask.astype(np.uint8) * 255
    dist = options._min_distance(gray.shape)
    radius = max(int(round(dist)), 1)
    for u, v in np.asarray(existing).reshape(-1, 2):
        cv2.circle(allowed, (int(round(u)), int(round(v))), radius, 0, -1)
    corners = cv2.goodFeaturesToTrack(
        gray,
        maxCorners=int(n_max),
        qualityLevel=options.quality_level,
        minDistance=dist,
        mask=allowed,
        blockSize=options.block_size,
    )
    if corners is None:
        return np.zeros((0, 2), np.float32)
    return corners.reshape(-1, 2).astype(np.float32)


def track_features(gray0, gray1, points, options: KLTOptions) -> tuple[np.ndarray, np.ndarray]:
    """Track ``points`` (M, 2) from ``gray0`` to ``gray1`` with a forward–backward check.

    Returns
    -------
    tracked : ndarray of shape (M, 2), float32
        Positions in ``gray1``, pixels (meaningless where ``ok`` is False).
    ok : ndarray of shape (M,), bool
        Tracked both ways, back within ``fb_threshold_px`` and inside the image.
    """
    p0 = np.asarray(points, np.float32).reshape(-1, 1, 2)
    if len(p0) == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool)
    if gray0.shape != gray1.shape:
        raise GeoTrackError(f"frames differ in size: {gray0.shape} and {gray1.shape}")
    lk = dict(
        winSize=(options.window, options.window),
        maxLevel=options.levels,
        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
    )
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(gray0, gray1, p0, None, **lk)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(gray1, gray0, p1, None, **lk)
    fb = np.linalg.norm((back - p0).reshape(-1, 2), axis=1)
    p1 = p1.reshape(-1, 2)
    h, w = gray0.shape
    inside = (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < options.fb_threshold_px) & inside
    return p1, ok
