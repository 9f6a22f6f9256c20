"""Flow-then-fit trackers: what a user would pick instead of the gradient constraint.

Both trackers are streaming steppers run by the per-frame driver of :func:`geotrack.track`
(:func:`geotrack.tracker.drive`) and return its
:class:`~geotrack.tracker.TrackResult`; only the image measurement differs:

- :func:`track_flow` (dense): optical flow from frame t − 1 to frame t (DIS or Farneback,
  :mod:`geotrack.baselines.flow`) sampled at the model pixels visible at the pose estimated
  for t − 1 (the tracker's :class:`~geotrack.visibility.ModelRenderer`); the pose is fitted
  to the flow's end points (:mod:`geotrack.baselines.fit`).
- :func:`track_klt` (sparse): Shi–Tomasi corners inside the rendered model mask, tracked by
  pyramidal Lucas–Kanade with a forward–backward check (:mod:`geotrack.baselines.klt`).
  Each corner is attached once, when detected, to the model surface point under it at the
  pose estimated then, and the pose of every frame is fitted to where the corners are.
  Corners are dropped when lost, occluded at the fitted pose or left with a fit residual
  above ``outlier_px``, and re-detected when fewer than ``refresh_fraction`` survive.

With constraints, the fit stacks the constraint rows of eq. (8) under the flow rows with
the weight normalisation of eq. (9), exactly as the tracker does for the gradient rows.
Neither tracker reads ground truth beyond the first pose.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from geotrack.baselines.fit import FitOptions, fit_to_targets
from geotrack.baselines.flow import DENSE_METHODS, dense_flow, to_gray
from geotrack.baselines.klt import KLTOptions, detect_features, track_features
from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.gradients import sample
from geotrack.surfaces import SiteConstraint, active_constraints
from geotrack.tracker import (
    FrameDiagnostics,
    FrameResult,
    FrameStatus,
    TrackerOptions,
    TrackResult,
    constraint_distance,
    drive,
    frame_status,
    log_status,
)
from geotrack.validation import check_camera, check_constraints, check_frame, check_model
from geotrack.visibility import ModelPoints, ModelRenderer

__all__ = [
    "FlowTracker",
    "KLTTracker",
    "FlowFitOptions",
    "KLTFitOptions",
    "FlowFrameDiagnostics",
    "track_flow",
    "track_klt",
    "BASELINES",
]

log = logging.getLogger("geotrack")


def _check_common(options, erosion_px, min_points_fraction, max_frame_motion, name):
    if not isinstance(options, FitOptions):
        raise GeoTrackError(f"{name}.fit must be FitOptions; got {type(options).__name__}")
    if not (isinstance(erosion_px, int) and erosion_px >= 0):
        raise GeoTrackError(f"{name}.erosion_px must be an int >= 0; got {erosion_px!r}")
    if not 0 <= min_points_fraction <= 1:
        raise GeoTrackError(
            f"{name}.min_points_fraction must be in [0, 1]; got {min_points_fraction!r}"
        )
    if not max_frame_motion > 0:
        raise GeoTrackError(f"{name}.max_frame_motion must be > 0; got {max_frame_motion!r}")


@dataclass(frozen=True)
class FlowFitOptions:
    """Dense flow-then-fit settings.

    Attributes
    ----------
    method : str
        Dense flow, one of ``geotrack.baselines.flow.DENSE_METHODS``.
    fit : FitOptions
        The pose fit (iterations, Huber loss, damping).
    erosion_px : int
        Pixels eroded from each geom's mask: 2 keeps every sampled flow vector at least
        2 px from a silhouette (DIS's 8 px patches and Farneback's window mix the
        background's motion into the border pixels; the tracker's default is 1).
    point_stride : int
        Sample the flow at every ``point_stride``-th model pixel in rows and columns. 2 by
        default: the flow is smooth over a DIS patch (8 px) or a Farneback window, so a
        quarter of the pixels carries the same information (door, 640x480, frames 30–60,
        2026-12-12: grip error 16.3 / 16.2 / 16.4 mm with DIS medium at stride 1 / 2 / 3,
        16.0 / 15.9 / 16.1 with Farneback) at about half the fit time.
    min_points_fraction : float
        A frame with fewer model points than this fraction of the first frame's is
        FEW_POINTS (as ``TrackerOptions.min_points_fraction``).
    max_frame_motion : float
        A frame whose update exceeds this (rad or m) is DIVERGED and held at the previous
        pose (as ``TrackerOptions.max_frame_motion``).
    """

    method: str = "dis-medium"
    fit: FitOptions = field(default_factory=FitOptions)
    erosion_px: int = 2
    point_stride: int = 2
    min_points_fraction: float = 0.2
    max_frame_motion: float = 1.0

    def __post_init__(self):
        if self.method not in DENSE_METHODS:
            raise GeoTrackError(
                f"FlowFitOptions.method {self.method!r} is unknown; expected one of "
                f"{', '.join(DENSE_METHODS)} (sparse KLT is track_klt)"
            )
        if not (isinstance(self.point_stride, int) and self.point_stride >= 1):
            raise GeoTrackError(
                f"FlowFitOptions.point_stride must be an int >= 1; got {self.point_stride!r}"
            )
        _check_common(
            self.fit,
            self.erosion_px,
            self.min_points_fraction,
            self.max_frame_motion,
            "FlowFitOptions",
        )


@dataclass(frozen=True)
class KLTFitOptions:
    """Sparse KLT-then-fit settings.

    Attributes
    ----------
    klt : KLTOptions
        Detection and Lucas–Kanade settings.
    fit : FitOptions
    erosion_px : int
        Corners are detected only in the eroded model mask (as FlowFitOptions).
    outlier_px : float
        A corner whose fit residual exceeds this many pixels is dropped after the frame:
        it has slipped off its model point (3 px is 3× the Huber threshold).
    depth_tolerance_m : float
        A corner stays visible while the rendered depth at its pixel is within this of
        its model point (as ``TrackerOptions.depth_tolerance_m``).
    min_points_fraction, max_frame_motion : float
        As in FlowFitOptions, relative to the first frame's corner count.
    """

    klt: KLTOptions = field(default_factory=KLTOptions)
    fit: FitOptions = field(default_factory=FitOptions)
    erosion_px: int = 2
    outlier_px: float = 3.0
    depth_tolerance_m: float = 0.01
    min_points_fraction: float = 0.2
    max_frame_motion: float = 1.0

    def __post_init__(self):
        if not isinstance(self.klt, KLTOptions):
            raise GeoTrackError(
                f"KLTFitOptions.klt must be KLTOptions; got {type(self.klt).__name__}"
            )
        for name in ("outlier_px", "depth_tolerance_m"):
            if not getattr(self, name) > 0:
                raise GeoTrackError(
                    f"KLTFitOptions.{name} must be > 0; got {getattr(self, name)!r}"
                )
        _check_common(
            self.fit,
            self.erosion_px,
            self.min_points_fraction,
            self.max_frame_motion,
            "KLTFitOptions",
        )


@dataclass(frozen=True)
class FlowFrameDiagnostics(FrameDiagnostics):
    """:class:`~geotrack.tracker.FrameDiagnostics` of a flow-then-fit frame.

    ``residual`` is the RMS fit residual of the model points, **pixels** (not brightness);
    ``n_points`` the points (flow samples or KLT corners) fitted; ``seconds`` the whole
    frame. ``flow_seconds`` is the part spent in optical flow (dense flow, or KLT
    detection + tracking); the rest is rendering the model and the fit.
    """

    flow_seconds: float = float("nan")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


#: The tracker's correlation thresholds (one rule for every tracker: docs/tracker.md).
_STATUS = TrackerOptions()
_REFERENCE_POINTS = 4000  # appearance reference: about this many model pixels of frame 0
_MIN_BODY_POINTS = 20  # a body's correlation needs this many visible reference points


class _Appearance:
    """What the frame shows where the model says it is: the model's pixels in the first
    frame (brightness at known surface points) against the current frame at the same
    surface points, moved by the current pose; the normalised cross-correlation over all
    visible points and per body (gain and offset free). A track that drifts off its image
    correlates ~0 with it, so its frames are not OK (the tracker's ``photometric`` and
    ``part_mismatch`` issues, thresholds of ``TrackerOptions``)."""

    def __init__(self, renderer, q0, gray0, erosion_px: int, tol: float):
        points, uv, _, _, _ = renderer.visible_points(q0, erosion_px=erosion_px)
        if len(points) > _REFERENCE_POINTS:
            keep = np.linspace(0, len(points) - 1, _REFERENCE_POINTS).astype(int)
            points, uv = points.subset(keep), uv[keep]
        self.points = points
        self.values = sample(gray0.astype(np.float32), uv)
        self.tol = tol

    def correlation(self, renderer, q, gray, geom, depth) -> tuple[float, float, str]:
        """(ncc, ncc_min, name of the worst body) at pose ``q``; ``geom``, ``depth`` the
        render at ``q`` (visibility)."""
        model, camera = renderer.body, renderer.camera
        vis = _visible(model, camera, q, self.points, geom, depth, self.tol)
        if vis.sum() < _MIN_BODY_POINTS:
            return float("nan"), float("nan"), ""
        pts = self.points.subset(vis)
        uv = camera.project(pts.world(*model.body_poses(q)))
        now = sample(gray.astype(np.float32), uv)
        ref = self.values[vis]
        scores, weights, names = [], [], []
        for b in np.unique(pts.body):
            m = pts.body == b
            if m.sum() >= _MIN_BODY_POINTS:
                scores.append(_ncc(ref[m], now[m]))
                weights.append(m.sum())
                names.append(model.model.body(int(b)).name)
        if not scores:
            return _ncc(ref, now), float("nan"), ""
        scores = np.array(scores)
        worst = int(np.nanargmin(scores)) if np.isfinite(scores).any() else 0
        return float(np.average(scores, weights=weights)), float(scores[worst]), names[worst]


def _ncc(a, b) -> float:
    a, b = a - a.mean(), b - b.mean()
    d = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / d) if d > 0 else float("nan")


def _appearance_issues(ncc: float, ncc_min: float) -> tuple[str, ...]:
    if ncc < _STATUS.lost_ncc:
        return ("photometric",)
    if ncc_min < _STATUS.degraded_ncc:
        return ("part_mismatch",)
    if math.isnan(ncc):  # too few first-frame points in view: nothing to check against
        return ("unverified",)
    return ()


def _accept(model, q_prev, fit, n_points, n_first, options) -> tuple[np.ndarray, tuple]:
    """The frame's pose and issues from a fit (the tracker's issue codes)."""
    if not fit.ok:
        return q_prev, ("non_finite",)
    if np.max(np.abs(model.difference(fit.qpos, q_prev)), initial=0.0) > options.max_frame_motion:
        return q_prev, ("diverged",)
    if n_points < options.min_points_fraction * n_first:
        return fit.qpos, ("few_points",)
    return fit.qpos, ()


class _FitTracker:
    """What the flow-then-fit trackers share: inputs, the renderer, the per-frame record.

    Subclasses implement ``_first(gray) -> (n_points, seconds_in_flow)`` and
    ``_next(gray) -> (fit, n_points, seconds_in_flow)``; :meth:`step` does the rest, and
    :func:`geotrack.tracker.drive` runs them over a video like the tracker itself.
    """

    options_type: type = FitOptions

    def __init__(self, camera, model, q0, constraints=(), options=None):
        self.camera = check_camera(camera)
        self.model = check_model(model)
        options = self.options_type() if options is None else options
        if not isinstance(options, self.options_type):
            raise GeoTrackError(
                f"options must be {self.options_type.__name__}; got {type(options).__name__}"
            )
        self.options = options
        self.q = self.model.clip(self.model.check_qpos(q0, "q0"))
        self.constraints = check_constraints(constraints, self.model)
        self.renderer = ModelRenderer(self.model, self.camera)
        self.index = -1
        self.n_first = 0
        self.gray_prev = None
        self._logged: tuple[str, ...] = ()  # the issues last logged
        self.appearance: _Appearance | None = None
        self._render_now = None  # (geom, depth) rendered at the current pose, if any

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def step(self, frame) -> FrameResult:
        frame = check_frame(frame, self.camera)
        start = time.perf_counter()
        self.index += 1
        self.now = active_constraints(self.constraints, self.index)  # this frame's
        gray = to_gray(frame)
        model = self.model
        if self.index == 0:
            self.n_first, flow_seconds = self._first(gray)
            tol = getattr(self.options, "depth_tolerance_m", _STATUS.depth_tolerance_m)
            self.appearance = _Appearance(self.renderer, self.q, gray, self.options.erosion_px, tol)
            diag = FlowFrameDiagnostics(
                0,
                0.0,
                self.n_first,
                constraint_distance(model, self.q, self.now),
                FrameStatus.OK,
                time.perf_counter() - start,
                flow_seconds=flow_seconds,
            )
        else:
            q_prev = self.q
            fit, n_points, flow_seconds = self._next(gray)
            self.q, issues = _accept(model, q_prev, fit, n_points, self.n_first, self.options)
            flow_seconds += self._after(gray, fit, issues)
            if self._render_now is None:
                self._render_now = self.renderer.geoms_and_depth(self.q)
            ncc, ncc_min, worst = self.appearance.correlation(
                self.renderer, self.q, gray, *self._render_now
            )
            self._render_now = None
            issues = tuple(dict.fromkeys(issues + _appearance_issues(ncc, ncc_min)))
            status = frame_status(issues)
            self._logged = log_status(self.index, status, issues, self._logged)
            diag = FlowFrameDiagnostics(
                fit.iterations,
                _rms(fit.residuals_px),
                n_points,
                constraint_distance(model, self.q, self.now),
                status,
                time.perf_counter() - start,
                issues=issues,
                ncc=ncc,
                ncc_min=ncc_min,
                ncc_min_body=worst,
                flow_seconds=flow_seconds,
            )
        self.gray_prev = gray
        return FrameResult(self.index, self.q.copy(), diag)

    def _after(self, gray, fit, issues) -> float:
        """Work after the frame's pose is known; returns the seconds spent in flow."""
        return 0.0


class FlowTracker(_FitTracker):
    """Dense optical flow between consecutive frames, then a model fit per frame (a
    streaming tracker like :class:`geotrack.Tracker`, options a :class:`FlowFitOptions`)."""

    options_type = FlowFitOptions

    def __init__(self, camera, model, q0, constraints=(), options=None):
        super().__init__(camera, model, q0, constraints, options)
        self.flow_fn = dense_flow(self.options.method)

    def _view(self):
        o = self.options
        return self.renderer.visible_points(self.q, erosion_px=o.erosion_px, stride=o.point_stride)

    def _first(self, gray):
        self.view = self._view()
        return len(self.view[0]), 0.0

    def _next(self, gray):
        t_flow = time.perf_counter()
        flow = self.flow_fn(self.gray_prev, gray)
        flow_seconds = time.perf_counter() - t_flow
        points, uv = self.view[0], self.view[1]  # model pixels at the pose of frame t − 1
        targets = uv + sample(flow, uv)
        fit = fit_to_targets(
            self.model, self.camera, self.q, points, targets, self.now, self.options.fit
        )
        return fit, len(points), flow_seconds

    def _after(self, gray, fit, issues) -> float:
        self.view = self._view()
        self._render_now = self.view[3], self.view[4]  # geom and depth at the new pose
        return 0.0


class KLTTracker(_FitTracker):
    """Sparse KLT corners on the model, then a model fit per frame (options a
    :class:`KLTFitOptions`)."""

    options_type = KLTFitOptions

    def _first(self, gray):
        empty = ModelPoints(np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)))
        self.corners, seconds, _ = _refresh(
            _Corners(np.zeros((0, 2), np.float32), empty),
            gray,
            self.q,
            self.renderer,
            self.options,
        )
        return len(self.corners), seconds

    def _next(self, gray):
        corners = self.corners
        t_flow = time.perf_counter()
        tracked, ok = track_features(self.gray_prev, gray, corners.uv, self.options.klt)
        flow_seconds = time.perf_counter() - t_flow
        corners.uv = tracked
        corners.keep(ok)
        fit = fit_to_targets(
            self.model,
            self.camera,
            self.q,
            corners.points,
            corners.uv,
            self.now,
            self.options.fit,
        )
        return fit, len(corners), flow_seconds

    def _after(self, gray, fit, issues) -> float:
        if issues in ((), ("few_points",)):
            self.corners.keep(fit.residuals_px <= self.options.outlier_px)
        self.corners, seconds, self._render_now = _refresh(
            self.corners, gray, self.q, self.renderer, self.options
        )
        return seconds


def track_flow(
    frames,
    camera: Camera,
    model: BodyModel,
    q0,
    *,
    constraints: Sequence[SiteConstraint] = (),
    options: FlowFitOptions | None = None,
    callback: Callable[[int], None] | None = None,
) -> TrackResult:
    """Dense optical flow between consecutive frames, then a model fit per frame.

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) or (T, H, W), uint8 or float brightness in [0, 1],
        or any iterable of frames
    camera : Camera, calibrated, of size W x H
    model : BodyModel, only its tracked joints move
    q0 : ndarray of shape (nq,), the pose in frame 0
    constraints : sequence of SiteConstraint, stacked as in eq. (9)
    options : FlowFitOptions, default ``FlowFitOptions()`` (DIS medium)
    callback : callable, called with each frame index after that frame is done

    Returns
    -------
    TrackResult
        With :class:`FlowFrameDiagnostics` per frame.
    """
    return drive(FlowTracker(camera, model, q0, constraints, options), frames, callback)


def track_klt(
    frames,
    camera: Camera,
    model: BodyModel,
    q0,
    *,
    constraints: Sequence[SiteConstraint] = (),
    options: KLTFitOptions | None = None,
    callback: Callable[[int], None] | None = None,
) -> TrackResult:
    """Sparse KLT corners on the model, then a model fit per frame.

    Parameters are those of :func:`track_flow`, with ``options`` a :class:`KLTFitOptions`.

    Returns
    -------
    TrackResult
        With :class:`FlowFrameDiagnostics` per frame (``n_points`` = corners fitted).
    """
    return drive(KLTTracker(camera, model, q0, constraints, options), frames, callback)


class _Corners:
    """KLT corners (u, v) in the current frame and the model points they are attached to."""

    def __init__(self, uv: np.ndarray, points: ModelPoints):
        self.uv = uv
        self.points = points

    def keep(self, mask: np.ndarray) -> None:
        self.uv = self.uv[mask]
        self.points = self.points.subset(mask)

    def __len__(self) -> int:
        return len(self.uv)


def _visible(model, camera, q, points: ModelPoints, geom, depth, tol) -> np.ndarray:
    """(N,) bool: points unoccluded at pose q (rendered geom and depth at their pixel)."""
    xpos, xmat = model.body_poses(q)
    pc = camera.to_camera(points.world(xpos, xmat))
    uv = camera.project_camera(pc)
    iu = np.rint(uv[:, 0]).astype(int)
    iv = np.rint(uv[:, 1]).astype(int)
    ok = (pc[:, 2] > 0) & (iu >= 0) & (iv >= 0) & (iu < camera.width) & (iv < camera.height)
    iu, iv = np.clip(iu, 0, camera.width - 1), np.clip(iv, 0, camera.height - 1)
    return ok & (geom[iv, iu] == points.geom) & (np.abs(depth[iv, iu] - pc[:, 2]) < tol)


def _refresh(
    corners: _Corners, gray, q, renderer, options: KLTFitOptions
) -> tuple[_Corners, float, tuple]:
    """Drop occluded corners; detect and attach new ones if too few survive.

    Returns the corners, the seconds spent in corner detection and the render at ``q``
    (geom ids, depth)."""
    model, camera = renderer.body, renderer.camera
    points, uv, _, geom, depth = renderer.visible_points(q, erosion_px=options.erosion_px)
    if len(corners):
        corners.keep(
            _visible(model, camera, q, corners.points, geom, depth, options.depth_tolerance_m)
        )
    klt = options.klt
    if len(corners) >= klt.refresh_fraction * klt.max_features or len(points) == 0:
        return corners, 0.0, (geom, depth)
    start = time.perf_counter()
    index = np.full(geom.shape, -1, int)
    index[uv[:, 1].astype(int), uv[:, 0].astype(int)] = np.arange(len(points))
    new = detect_features(gray, index >= 0, corners.uv, klt, klt.max_features - len(corners))
    hit = index[np.rint(new[:, 1]).astype(int), np.rint(new[:, 0]).astype(int)]
    hit = hit[hit >= 0]
    seconds = time.perf_counter() - start
    return (
        _Corners(
            np.concatenate([corners.uv, uv[hit].astype(np.float32)]),
            ModelPoints.concatenate([corners.points, points.subset(hit)]),
        ),
        seconds,
        (geom, depth),
    )


BASELINES: dict[str, Callable[..., TrackResult]] = {
    **{m: partial(track_flow, options=FlowFitOptions(method=m)) for m in DENSE_METHODS},
    "klt": track_klt,
}
"""Method id → ``fn(frames, camera, model, q0, *, constraints=(), callback=None)``.

Pass the scene's constraints for the constrained variant; ``()`` for flow-only."""
