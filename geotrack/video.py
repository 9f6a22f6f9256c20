"""Videos in and out: frames streamed from a video file or an image folder, H.264 writing,
and the overlay of a tracked model on its frames.

- :func:`open_frames` reads any file OpenCV reads, or a folder of images in natural sort
  order (``frame_2.png`` before ``frame_10.png``), one RGB frame at a time; the video is
  never loaded whole.
- :class:`VideoWriter` writes H.264 (yuv420p, which browsers play) through the ffmpeg that
  ships with ``imageio-ffmpeg``, and falls back to OpenCV's mp4v when that is missing or
  fails. The file appears only when it is complete.
- :class:`Overlay` draws the model's silhouette outline and skeleton at a pose over a
  frame (its own off-screen renderer at the frame's camera).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.io import commit, temp_path_beside

__all__ = [
    "IMAGE_SUFFIXES",
    "FrameSource",
    "open_frames",
    "VideoWriter",
    "write_video",
    "Overlay",
    "error_colors",
]

log = logging.getLogger("geotrack")

#: Files of an image folder that are frames (case-insensitive).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def _natural_key(path: Path):
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", path.name)]


@dataclass
class FrameSource:
    """Frames of a video file or an image folder, read lazily (iterate once or more).

    Attributes
    ----------
    path : Path
    n_frames : int or None
        Frame count (a video's container may not know it: None).
    fps : float or None
        Frame rate from the container (None for an image folder or when unknown).
    width, height : int
        Size of the first frame, pixels.
    """

    path: Path
    n_frames: int | None
    fps: float | None
    width: int
    height: int
    _images: list | None = None

    def __iter__(self) -> Iterator[np.ndarray]:
        """RGB frames (H, W, 3) uint8, one at a time."""
        if self._images is not None:
            for f in self._images:
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise GeoTrackError(f"{f}: OpenCV cannot read this image; remove or convert it")
                if img.shape[:2] != (self.height, self.width):
                    raise GeoTrackError(
                        f"{f}: the image is {img.shape[1]}x{img.shape[0]} but the folder's first "
                        f"is {self.width}x{self.height}; every frame must have the same size"
                    )
                yield cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                yield cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        finally:
            cap.release()


def open_frames(path) -> FrameSource:
    """A :class:`FrameSource` for a video file or a folder of images (sorted naturally).

    Raises
    ------
    GeoTrackError
        One line naming the path when it does not exist, holds no images or is no video
        OpenCV can decode.
    """
    path = Path(path)
    if path.is_dir():
        images = sorted(
            (p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
            key=_natural_key,
        )
        if not images:
            raise GeoTrackError(
                f"{path}: the folder holds no images ({', '.join(IMAGE_SUFFIXES)}); pass a "
                "video file or a folder of frames"
            )
        first = cv2.imread(str(images[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise GeoTrackError(f"{images[0]}: OpenCV cannot read this image")
        h, w = first.shape[:2]
        return FrameSource(path, len(images), None, w, h, images)
    if not path.is_file():
        raise GeoTrackError(f"{path}: no such video file or image folder")
    cap = cv2.VideoCapture(str(path))
    try:
        ok, img = cap.read() if cap.isOpened() else (False, None)
        if not ok:
            raise GeoTrackError(
                f"{path}: OpenCV cannot decode this file as a video; convert it (e.g. to "
                "H.264 .mp4) or pass a folder of images"
            )
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
    finally:
        cap.release()
    h, w = img.shape[:2]
    return FrameSource(path, n if n > 0 else None, fps if fps > 0 else None, w, h)


# -- writing ---------------------------------------------------------------------------------
class VideoWriter:
    """Write RGB frames to a video file; the file appears (atomically) on :meth:`close`.

    Parameters
    ----------
    path : str or Path
        ``.mp4`` (H.264, or mp4v when H.264 is unavailable).
    fps : float
    crf : int
        H.264 constant rate factor: 0 is lossless luma, 18 looks lossless, 23 is x264's
        default. Ignored by the mp4v fallback.
    codec : {"h264", "mp4v"}
        ``"h264"`` tries imageio-ffmpeg first; ``"mp4v"`` uses OpenCV only.

    Frames of odd width or height are padded by one edge pixel (yuv420p needs even sizes).
    ``codec_used`` says which codec wrote the file. Use as a context manager: an exception
    inside the block discards the partial file.
    """

    def __init__(self, path, fps: float, *, crf: int = 18, codec: str = "h264"):
        if codec not in ("h264", "mp4v"):
            raise GeoTrackError(f"codec must be 'h264' or 'mp4v'; got {codec!r}")
        if not (isinstance(crf, int) and 0 <= crf <= 51):
            raise GeoTrackError(f"crf must be an integer in 0..51; got {crf!r}")
        if not (np.isfinite(fps) and fps > 0):
            raise GeoTrackError(f"fps must be > 0; got {fps!r}")
        self.path = Path(path)
        self.fps = float(fps)
        self.crf = crf
        self.codec = codec
        self.codec_used = None
        self.n_frames = 0
        self._tmp = temp_path_beside(self.path)
        self._done = False
        self._writer = None
        self._size = None

    def _open(self, w: int, h: int) -> None:
        if self.codec == "h264":
            try:
                import imageio_ffmpeg

                self._writer = imageio_ffmpeg.write_frames(
                    str(self._tmp),
                    (w, h),
                    fps=self.fps,
                    codec="libx264",
                    quality=None,
                    pix_fmt_out="yuv420p",
                    macro_block_size=1,
                    output_params=["-crf", str(self.crf), "-preset", "medium"],
                    ffmpeg_log_level="error",
                )
                self._writer.send(None)
                self.codec_used = "h264"
                return
            except (ImportError, OSError, RuntimeError) as err:
                log.warning("H.264 unavailable (%s); writing mp4v with OpenCV", err)
                self._writer = None
        writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
        if not writer.isOpened():
            raise GeoTrackError(f"{self.path}: OpenCV cannot write an mp4v video here")
        self._writer = writer
        self.codec_used = "mp4v"

    def write(self, frame) -> None:
        """Append one RGB frame (H, W, 3) uint8 (every frame the same size)."""
        arr = np.asarray(frame)
        if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
            raise GeoTrackError(
                f"video frames must be (H, W, 3) uint8 RGB; got {arr.dtype} {arr.shape}"
            )
        h, w = arr.shape[:2]
        if self._writer is None:
            self._size = (h, w)
            self._open(w + w % 2, h + h % 2)
        elif (h, w) != self._size:
            raise GeoTrackError(
                f"{self.path}: frame {self.n_frames} is {w}x{h} but the video is "
                f"{self._size[1]}x{self._size[0]}"
            )
        if h % 2 or w % 2:
            arr = cv2.copyMakeBorder(arr, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)
        if self.codec_used == "h264":
            self._writer.send(np.ascontiguousarray(arr))
        else:
            self._writer.write(np.ascontiguousarray(arr[:, :, ::-1]))
        self.n_frames += 1

    def _finish(self) -> None:
        if self._writer is None:
            return
        if self.codec_used == "h264":
            self._writer.close()
        else:
            self._writer.release()
        self._writer = None

    def close(self) -> Path:
        """Finish the file and move it into place; returns its path."""
        if self._done:
            return self.path
        if self.n_frames == 0:
            self.abort()
            raise GeoTrackError(f"{self.path}: no frames were written")
        try:
            self._finish()
        except BaseException:
            self.abort()
            raise
        commit(self._tmp, self.path)
        self._done = True
        return self.path

    def abort(self) -> None:
        """Discard the partial file."""
        try:
            self._finish()
        except Exception:  # the encoder may already be gone (interrupt): drop the file anyway
            self._writer = None
        self._done = True
        if self._tmp.exists():
            os.unlink(self._tmp)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_video(path, frames, fps: float, *, crf: int = 18, codec: str = "h264") -> Path:
    """Write an iterable of RGB frames (H, W, 3) uint8 to ``path`` (see :class:`VideoWriter`)."""
    with VideoWriter(path, fps, crf=crf, codec=codec) as writer:
        for frame in frames:
            writer.write(frame)
    return writer.path


# -- overlay ---------------------------------------------------------------------------------
#: BGR-free RGB colours of the overlay.
STATUS_COLORS = {"OK": (40, 220, 60), "DEGRADED": (255, 170, 0), "LOST": (255, 40, 40)}
TRUTH_COLOR = (0, 229, 255)  # cyan, as in experiments.figures


def error_colors(errors_mm, good_mm: float = 10.0, bad_mm: float = 50.0) -> np.ndarray:
    """RGB colours (N, 3) uint8 from green (error <= ``good_mm``) through yellow to red
    (>= ``bad_mm``); NaN is grey."""
    e = np.asarray(errors_mm, dtype=float)
    s = np.clip((e - good_mm) / (bad_mm - good_mm), 0.0, 1.0)
    rgb = np.stack([np.minimum(1, 2 * s), np.minimum(1, 2 * (1 - s)), np.zeros_like(s)], -1)
    rgb = (255 * np.nan_to_num(rgb)).astype(np.uint8)
    rgb[~np.isfinite(e)] = 128
    return rgb


class Overlay:
    """Draw a body model at a pose over a frame: silhouette outline and skeleton.

    The silhouette is rendered off-screen at ``camera`` (one MuJoCo render per frame);
    its outline — the model's boundary and the edges between its geoms — is drawn in
    ``color``, the skeleton (body origins joined parent to child) on top, and the named
    ``sites`` as rings.

    Parameters
    ----------
    model : BodyModel
    camera : Camera
        The (pinhole) camera of the frames drawn on.
    sites : sequence of str
        Sites to mark (e.g. the constrained ones).
    """

    def __init__(self, model: BodyModel, camera: Camera, *, sites=()):
        from geotrack.visibility import ModelRenderer  # the GL context only when drawing

        self.model = model
        self.camera = camera
        self.sites = list(sites)
        model.site_ids(self.sites)
        self._renderer = ModelRenderer(model, camera)
        pid = model.model.body_parentid
        self._bones = [(int(p), b) for b, p in enumerate(pid) if b > 0 and p > 0]
        self._thick = max(1, round(min(camera.width, camera.height) / 240))

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> Overlay:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _skeleton_uv(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        xpos, _ = self.model.body_poses(qpos)
        pc = self.camera.to_camera(xpos)
        front = pc[:, 2] > 1e-6
        uv = np.full((len(pc), 2), np.nan)
        uv[front] = self.camera.project_camera(pc[front])
        return uv, front

    def _draw_skeleton(self, img, qpos, colors, thickness) -> None:
        uv, front = self._skeleton_uv(qpos)
        colors = np.broadcast_to(np.asarray(colors, np.uint8).reshape(-1, 3), (len(uv), 3))
        scale = 16  # sub-pixel positions (cv2's shift argument: 4 fractional bits)
        for a, b in self._bones:
            if front[a] and front[b]:
                pa = tuple(int(v) for v in np.rint(uv[a] * scale))
                pb = tuple(int(v) for v in np.rint(uv[b] * scale))
                c = tuple(int(x) for x in colors[b])
                cv2.line(img, pa, pb, c, thickness, cv2.LINE_AA, shift=4)
        for b in range(1, len(uv)):
            if front[b]:
                p = tuple(int(v) for v in np.rint(uv[b] * scale))
                c = tuple(int(x) for x in colors[b])
                cv2.circle(img, p, (thickness + 1) * scale, c, -1, cv2.LINE_AA, shift=4)

    def draw(
        self,
        frame,
        qpos,
        *,
        color=STATUS_COLORS["OK"],
        truth_qpos=None,
        body_errors_mm=None,
        label: str | None = None,
    ) -> np.ndarray:
        """The frame (H, W, 3) uint8 RGB with the model at ``qpos`` drawn over it.

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3) (or (H, W) grey), uint8
        qpos : ndarray of shape (nq,)
        color : RGB triple, the outline's colour (e.g. :data:`STATUS_COLORS` by status)
        truth_qpos : ndarray of shape (nq,), optional
            Ground truth, drawn as a thin cyan skeleton under the estimate.
        body_errors_mm : ndarray of shape (n_bodies,), optional
            Per-body error; colours the estimate's skeleton by :func:`error_colors`.
        label : str, optional
            Text in the top-left corner.
        """
        img = np.asarray(frame)
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else img.copy()
        geom, _ = self._renderer.geoms_and_depth(qpos)
        g = geom.astype(np.float32)
        kernel = np.ones((2 * self._thick + 1,) * 2, np.uint8)
        edge = cv2.dilate(g, kernel) != cv2.erode(g, kernel)  # boundary and geom seams
        img[edge & (geom >= 0)] = color
        if truth_qpos is not None:
            self._draw_skeleton(img, truth_qpos, TRUTH_COLOR, max(1, self._thick - 1))
        if body_errors_mm is not None:
            colors = np.vstack([[[128, 128, 128]], error_colors(body_errors_mm)])
        else:
            colors = np.asarray(color, np.uint8)
        self._draw_skeleton(img, qpos, colors, self._thick)
        if self.sites:
            pts = self.model.site_positions(qpos, self.sites)
            pc = self.camera.to_camera(pts)
            for p in self.camera.project_camera(pc[pc[:, 2] > 1e-6]):
                c = (int(round(p[0] * 16)), int(round(p[1] * 16)))
                cv2.circle(
                    img,
                    c,
                    (self._thick + 3) * 16,
                    (255, 255, 255),
                    self._thick,
                    cv2.LINE_AA,
                    shift=4,
                )
        if label:
            scale = max(0.35, self.camera.height / 800)
            for colour, width in (((0, 0, 0), 3 * self._thick), ((255, 255, 255), self._thick)):
                cv2.putText(
                    img,
                    label,
                    (6, int(22 * scale / 0.6)),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    scale,
                    colour,
                    width,
                    cv2.LINE_AA,
                )
        return img
