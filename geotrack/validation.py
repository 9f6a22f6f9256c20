"""Input checks shared by every tracker (``geotrack.track``, ``geotrack.Tracker`` and the
flow-then-fit baselines): one place, one wording, each error naming the problem and the fix.
"""

from __future__ import annotations

import numpy as np

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.surfaces import SiteConstraint

__all__ = [
    "check_camera",
    "check_cameras",
    "check_model",
    "check_frame",
    "check_frames",
    "check_view_frames",
    "view_frames",
    "check_constraints",
]


def check_camera(camera) -> Camera:
    if not isinstance(camera, Camera):
        raise GeoTrackError(f"camera must be a geotrack.Camera; got {type(camera).__name__}")
    if camera.distorted:
        raise GeoTrackError(
            "camera has lens distortion (dist) but trackers use a pinhole camera: undistort "
            "each frame with u = camera.undistorter(), frame = u(frame), and pass u.camera"
        )
    return camera


def check_cameras(camera) -> tuple[Camera, ...]:
    """One Camera, or a non-empty sequence of them (one per view), as a tuple."""
    if isinstance(camera, Camera):
        return (check_camera(camera),)
    if not isinstance(camera, list | tuple) or not camera:
        raise GeoTrackError(
            f"camera must be a geotrack.Camera or a non-empty list of them (one per view); "
            f"got {type(camera).__name__}{' (empty)' if isinstance(camera, list | tuple) else ''}"
        )
    return tuple(_for_camera(k, len(camera), check_camera, c) for k, c in enumerate(camera))


def _for_camera(k: int, n: int, check, *args):
    """``check(*args)``, its error prefixed with the camera it concerns."""
    try:
        return check(*args)
    except GeoTrackError as err:
        raise GeoTrackError(f"camera {k} of {n}: {err}") from err


def check_model(model) -> BodyModel:
    if not isinstance(model, BodyModel):
        raise GeoTrackError(
            f"model must be a geotrack.BodyModel; got {type(model).__name__}. "
            "Build one with geotrack.BodyModel.from_file(path) or BodyModel.from_xml(text)."
        )
    return model


def _check_pixels(arr: np.ndarray, what: str) -> None:
    if arr.dtype != np.uint8 and not np.issubdtype(arr.dtype, np.floating):
        raise GeoTrackError(f"{what} must be uint8 or float; got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise GeoTrackError(f"{what} contain NaN or inf; clean or mask them first")
        lo, hi = float(arr.min(initial=0.0)), float(arr.max(initial=0.0))
        if lo < -1e-3 or hi > 1.0 + 1e-3:
            raise GeoTrackError(
                f"float {what} must be brightness in [0, 1]; got values in [{lo:g}, {hi:g}]. "
                "Pass uint8 frames, or divide 8-bit values by 255."
            )


def _check_size(shape, camera: Camera, what: str) -> None:
    if tuple(shape) != (camera.height, camera.width):
        raise GeoTrackError(
            f"{what} {shape[1]}x{shape[0]} (W x H) but the camera is "
            f"{camera.width}x{camera.height}; use camera.scaled(...) or resize the frames"
        )


def check_frame(frame, camera: Camera) -> np.ndarray:
    """One frame, (H, W, 3) RGB or (H, W) grey, uint8 or float brightness in [0, 1]."""
    arr = np.asarray(frame)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise GeoTrackError(
            f"a frame must have shape (H, W, 3) or (H, W); got {arr.shape}. "
            "Pass one video frame at a time (RGB or grey)."
        )
    _check_size(arr.shape[:2], camera, "the frame is")
    _check_pixels(arr, "frames")
    return arr


def check_frames(frames, camera: Camera) -> np.ndarray:
    """A whole clip, (T, H, W, 3) or (T, H, W), uint8 or float brightness in [0, 1]."""
    arr = np.asarray(frames)
    if arr.ndim not in (3, 4) or (arr.ndim == 4 and arr.shape[3] != 3):
        raise GeoTrackError(
            f"frames must have shape (T, H, W, 3) or (T, H, W); got {arr.shape}. "
            "Stack the video frames along the first axis."
        )
    if arr.shape[0] < 1:
        raise GeoTrackError("frames must hold at least one frame; got 0")
    _check_size(arr.shape[1:3], camera, "frames are")
    _check_pixels(arr, "frames")
    return arr


def check_view_frames(frame, cameras, multiview: bool = True) -> tuple[np.ndarray, ...]:
    """One step's frames: with ``multiview`` a tuple (or list) of one frame per camera,
    else one frame (as a 1-tuple)."""
    if not multiview:
        return (check_frame(frame, cameras[0]),)
    n = len(cameras)
    if not isinstance(frame, list | tuple) or len(frame) != n:
        got = f"{len(frame)} frames" if isinstance(frame, list | tuple) else type(frame).__name__
        raise GeoTrackError(
            f"with {n} cameras a step takes a tuple of {n} frames, one per camera; got {got}"
        )
    return tuple(
        _for_camera(k, n, check_frame, f, c) for k, (f, c) in enumerate(zip(frame, cameras))
    )


def view_frames(frames, cameras):
    """The clips of several cameras (a list or tuple of one clip per camera, each an array
    or any iterable of frames) as an iterator of per-step tuples; clips of different
    lengths are an error (arrays: before any work; streams: when the first one ends)."""
    n = len(cameras)
    if not isinstance(frames, list | tuple) or len(frames) != n:
        got = f"{len(frames)} clips" if isinstance(frames, list | tuple) else type(frames).__name__
        raise GeoTrackError(
            f"with {n} cameras frames must be a list of {n} clips, one per camera in the "
            f"cameras' order; got {got}"
        )
    clips = [
        _for_camera(k, n, check_frames, f, c) if isinstance(f, np.ndarray | list | tuple) else f
        for k, (f, c) in enumerate(zip(frames, cameras))
    ]
    lengths = [len(c) for c in clips if isinstance(c, np.ndarray)]
    if len(set(lengths)) > 1:
        raise GeoTrackError(
            f"the cameras' clips have different numbers of frames "
            f"({', '.join(map(str, lengths))}); give every camera the same, synchronised frames"
        )
    return _zipped(clips)


def _zipped(clips):
    try:
        yield from zip(*clips, strict=True)
    except ValueError as err:
        if "zip()" not in str(err):
            raise
        raise GeoTrackError(
            "the cameras' clips have different numbers of frames; give every camera the "
            "same, synchronised frames"
        ) from err


def check_constraints(constraints, model: BodyModel) -> tuple[SiteConstraint, ...]:
    cons = tuple(constraints)
    for c in cons:
        if not isinstance(c, SiteConstraint):
            raise GeoTrackError(
                f"constraints must be geotrack.SiteConstraint objects; got {type(c).__name__}"
            )
    model.site_ids([c.site for c in cons])
    return cons
