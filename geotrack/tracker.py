"""The tracking loop: eq. (9) solved frame by frame, literally or as Gauss–Newton alignment.

One engine, two presets (:class:`TrackerOptions`):

- ``TrackerOptions.paper()`` — the paper's method: at the pose estimated for frame t, the
  model pixels of frame t give one row ``Gᵀ R J`` each with right-hand side ``−E_t``,
  ``E_t = E_{t+1} − E_t`` at the same pixels and E_X, E_Y of frame t + 1 there
  (eqs. 1–4); the constraint rows (eq. 8) are
  stacked under them (eq. 9) and one linear least-squares solve gives q̇; the pose is
  updated by q̇. No pyramid, no reference, σ = 2 pre-smoothing.
- ``TrackerOptions()`` — the robust default (FINDINGS.md): the same rows, but iterated as
  Gauss–Newton direct alignment (re-linearised at the updated pose, the current image
  resampled at the predicted projections) on a coarse-to-fine pyramid, against a reference
  that does not drift — intensities attached to model surface points in the first frame,
  extended where new surface comes into view — with a per-body brightness gain/offset and
  Huber IRLS weights. Divergence (NaN, exploding update, collapsing point count) is
  reported per frame as a :class:`FrameStatus` and a logging warning; the pose then falls
  back to the prediction instead of returning garbage.

The tracker sees only the frames, the camera, the body model, the first pose and the
constraint description.
"""

from __future__ import annotations

import enum
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.errors import GeoTrackError
from geotrack.fusion import solve_stacked
from geotrack.gradients import (
    brightness,
    inside,
    level_camera,
    pyramid,
    sample,
    smooth,
    spatial_gradients,
)
from geotrack.rows import constraint_rows, gradient_vectors, pixel_rows
from geotrack.surfaces import SiteConstraint
from geotrack.visibility import ModelPoints, ModelRenderer, stride_camera

__all__ = [
    "TrackerOptions",
    "FrameStatus",
    "TrackStatus",
    "FrameDiagnostics",
    "TrackResult",
    "track",
]

log = logging.getLogger("geotrack")


@dataclass(frozen=True)
class TrackerOptions:
    """Switches of the tracking engine; each component can be turned off alone.

    Attributes
    ----------
    iterations : int
        Gauss–Newton iterations per pyramid level (1 = one linear solve of eq. 9).
    pyramid_levels : int
        Coarse-to-fine levels (1 = full resolution only).
    reference : bool
        Align to intensities attached to the model in the first frame (no drift). False:
        align frame t to frame t − 1 at the pose estimated there (the paper's E_t).
    template_refresh : bool
        With ``reference``: attach new points (from the current frame at the estimated pose)
        where model surface not covered by the reference comes into view.
    refresh_min_fraction : float
        Refresh only when uncovered visible pixels exceed this fraction of the visible ones.
    brightness_gain_offset : bool
        Per-body brightness gain and offset between reference and image (shading changes
        with pose), fitted at the end of each frame and applied to the next.
    robust : bool
        Huber IRLS weights on the pixel rows.
    huber_k : float
        Huber threshold in robust standard deviations (1.4826 · MAD). The textbook 1.345
        down-weights the textured pixels that carry the motion (most model pixels are
        nearly flat, so the MAD is small): on the ski clip it lost the skier within one
        frame, while 4 kept the gradient-only MPJPE at 31 mm vs 40 mm without IRLS
        (30 frames, 640x480).
    constant_velocity : bool
        Predict frame t from frames t − 1, t − 2 instead of holding the last pose.
    smoothing_sigma : float
        Gaussian pre-smoothing of each frame, pixels (full resolution).
    erosion_px : int
        Pixels eroded from each geom's mask near silhouettes before taking model pixels.
    point_stride : int
        Take every ``point_stride``-th model pixel in rows and columns (at least).
    max_points : int
        The stride is raised until the first frame has at most this many model points
        (FINDINGS: ~3,500 held a 5-DOF arm; cost grows linearly with points).
    damping : float
        Relative Tikhonov damping of eq. (9) (see ``geotrack.fusion``).
    step_tolerance : float
        Stop iterating a level when max |q̇| falls below this (rad or m).
    max_step : float
        Largest accepted max |q̇| per iteration (rad or m); larger steps are scaled down.
    max_frame_motion : float
        A frame whose total update exceeds this (rad or m) is DIVERGED.
    min_points_fraction : float
        A frame with fewer visible model points than this fraction of the first frame's is
        FEW_POINTS.
    depth_tolerance_m : float
        A reference point is visible when the rendered depth at its pixel is within this.
    """

    iterations: int = 5
    pyramid_levels: int = 3
    reference: bool = True
    template_refresh: bool = True
    refresh_min_fraction: float = 0.02
    brightness_gain_offset: bool = True
    robust: bool = True
    huber_k: float = 4.0
    constant_velocity: bool = False
    smoothing_sigma: float = 1.0
    erosion_px: int = 1
    point_stride: int = 1
    max_points: int = 6000
    damping: float = 1e-4
    step_tolerance: float = 1e-4
    max_step: float = 0.3
    max_frame_motion: float = 1.0
    min_points_fraction: float = 0.2
    depth_tolerance_m: float = 0.01

    def __post_init__(self):
        positive_int = ("iterations", "pyramid_levels", "point_stride", "max_points")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "bool" or isinstance(v, bool):
                if not isinstance(v, bool):
                    raise GeoTrackError(f"TrackerOptions.{f.name} must be a bool; got {v!r}")
            elif f.name in positive_int:
                if not isinstance(v, int) or v < 1:
                    raise GeoTrackError(f"TrackerOptions.{f.name} must be an int >= 1; got {v!r}")
            elif not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise GeoTrackError(f"TrackerOptions.{f.name} must be a number >= 0; got {v!r}")

    @classmethod
    def legacy(cls, **changes) -> TrackerOptions:
        """The default tracker as first landed (fixed model-attached reference, joint
        limits clipped after each update): kept so that ablations can compare against it."""
        return cls(**changes)

    @classmethod
    def paper(cls, **changes) -> TrackerOptions:
        """The literal method: one solve of eq. (9) per frame, E_t from consecutive frames
        at the estimated pose, no pyramid, no reference, σ = 2 pre-smoothing."""
        base = dict(
            iterations=1,
            pyramid_levels=1,
            reference=False,
            template_refresh=False,
            brightness_gain_offset=False,
            robust=False,
            constant_velocity=False,
            smoothing_sigma=2.0,
            erosion_px=1,
        )
        base.update(changes)
        return cls(**base)


class FrameStatus(enum.Enum):
    """Outcome of one frame."""

    OK = "ok"
    FEW_POINTS = "few visible model points; pose rests on the constraints and prediction"
    DIVERGED = "update exploded; pose held at the prediction"
    NON_FINITE = "NaN or inf in the solve; pose held at the prediction"


class TrackStatus(enum.Enum):
    """Outcome of a whole sequence."""

    OK = "every frame tracked"
    DEGRADED = "some frames were not OK (see diagnostics)"
    LOST = "the last frame was not OK; the track is not reliable at its end"


@dataclass(frozen=True)
class FrameDiagnostics:
    """Per-frame record.

    Attributes
    ----------
    iterations : int, Gauss–Newton iterations summed over pyramid levels
    residual : float, RMS brightness residual (after gain/offset) at the finest level
        at the last linearisation, brightness units in [0, 1]
    n_points : int, model points used at the finest level
    constraint_distance_m : float, largest distance of a constrained site from its locus at
        the final pose, metres (NaN without constraints)
    status : FrameStatus
    seconds : float, wall time of the frame
    """

    iterations: int
    residual: float
    n_points: int
    constraint_distance_m: float
    status: FrameStatus
    seconds: float


@dataclass(frozen=True)
class TrackResult:
    """``qpos`` (T, nq) per frame, per-frame ``diagnostics`` and the overall ``status``."""

    qpos: np.ndarray
    diagnostics: tuple[FrameDiagnostics, ...]
    status: TrackStatus = field(default=TrackStatus.OK)


# -- input validation ---------------------------------------------------------------------
def _check_frames(frames, camera: Camera) -> np.ndarray:
    arr = np.asarray(frames)
    if arr.ndim not in (3, 4) or (arr.ndim == 4 and arr.shape[3] != 3):
        raise GeoTrackError(
            f"frames must have shape (T, H, W, 3) or (T, H, W); got {arr.shape}. "
            "Stack the video frames along the first axis."
        )
    if arr.shape[0] < 1:
        raise GeoTrackError("frames must hold at least one frame; got 0")
    if arr.shape[1:3] != (camera.height, camera.width):
        raise GeoTrackError(
            f"frames are {arr.shape[2]}x{arr.shape[1]} (W x H) but the camera is "
            f"{camera.width}x{camera.height}; use camera.scaled(...) or resize the frames"
        )
    if arr.dtype != np.uint8 and not np.issubdtype(arr.dtype, np.floating):
        raise GeoTrackError(f"frames must be uint8 or float; got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise GeoTrackError("frames contain NaN or inf; clean or mask them first")
    return arr


def _check_constraints(constraints, body: BodyModel) -> tuple[SiteConstraint, ...]:
    cons = tuple(constraints)
    for c in cons:
        if not isinstance(c, SiteConstraint):
            raise GeoTrackError(
                f"constraints must be geotrack.SiteConstraint objects; got {type(c).__name__}"
            )
    body.site_ids([c.site for c in cons])
    return cons


# -- the engine ---------------------------------------------------------------------------
@dataclass
class _Template:
    """Model points with a brightness per pyramid level, sorted by body id."""

    points: ModelPoints
    values: list[np.ndarray]  # per level, (N,) brightness

    def sorted(self) -> _Template:
        order = np.argsort(self.points.body, kind="stable")
        return _Template(self.points.subset(order), [v[order] for v in self.values])


class _Engine:
    def __init__(self, frames, camera, body, constraints, options: TrackerOptions):
        self.frames = frames
        self.camera = camera
        self.body = body
        self.constraints = constraints
        self.opt = options
        self.levels = [level_camera(camera, k) for k in range(options.pyramid_levels)]
        self._stacks: dict[int, list[np.ndarray]] = {}
        self._render_cache = None  # (qpos, visible_points(...) result)
        self.renderer = None
        self._set_stride(options.point_stride)
        # Brightness gain/offset per level and body, E ≈ gain · reference + offset, carried
        # from frame to frame (shading changes slowly with pose).
        self.gain = [np.ones(body.model.nbody) for _ in self.levels]
        self.offset = [np.zeros(body.model.nbody) for _ in self.levels]

    def close(self):
        self.renderer.close()

    def _set_stride(self, stride: int) -> None:
        """Render the model on the every-``stride``-th-pixel grid: a camera with K scaled by
        1/stride, so its pixel (i, j) is pixel (stride·i, stride·j) of the frames and the
        render costs 1/stride² of a full one."""
        if self.renderer is not None:
            self.renderer.close()
        self.stride = stride
        self.rcam = stride_camera(self.camera, stride)
        self.renderer = ModelRenderer(self.body, self.rcam)
        self._render_cache = None

    # image side -------------------------------------------------------------------
    def stacks(self, t: int) -> list[np.ndarray]:
        """Per level (H_l, W_l, 3) float32 of (E, E_X, E_Y) of frame t."""
        if t not in self._stacks:
            e = smooth(brightness(self.frames[t]), self.opt.smoothing_sigma)
            out = []
            for img in pyramid(e, self.opt.pyramid_levels):
                ex, ey = spatial_gradients(img)
                out.append(np.dstack([img, ex, ey]))
            for old in [k for k in self._stacks if k < t - 1]:
                del self._stacks[old]
            self._stacks[t] = out
        return self._stacks[t]

    # model side -------------------------------------------------------------------
    def render(self, qpos):
        if self._render_cache is None or not np.array_equal(self._render_cache[0], qpos):
            res = self.renderer.visible_points(qpos, erosion_px=self.opt.erosion_px)
            self._render_cache = (np.array(qpos), res)
        return self._render_cache[1]

    def template_at(self, t: int, qpos, points: ModelPoints) -> _Template:
        """Brightness of frame t at the projections of ``points`` at ``qpos``, per level."""
        xpos, xmat = self.body.body_poses(qpos)
        pc = self.camera.to_camera(points.world(xpos, xmat))
        vals = [
            sample(np.ascontiguousarray(st[..., 0]), cam.project_camera(pc))
            for st, cam in zip(self.stacks(t), self.levels, strict=True)
        ]
        return _Template(points, vals).sorted()

    def choose_stride(self, qpos) -> None:
        """Raise the stride until the model has at most ``max_points`` pixels at ``qpos``."""
        n = len(self.render(qpos)[0]) * self.stride**2
        stride = max(self.stride, int(np.ceil(np.sqrt(n / self.opt.max_points))))
        if stride != self.stride:
            self._set_stride(stride)

    def new_template(self, t: int, qpos) -> _Template:
        points = self.render(qpos)[0]
        return self.template_at(t, qpos, points)

    def visible(self, template: _Template, qpos) -> np.ndarray:
        """(N,) bool: template points unoccluded and away from silhouettes at ``qpos``."""
        _, _, _, geom, depth = self.render(qpos)
        xpos, xmat = self.body.body_poses(qpos)
        rc = self.rcam
        pc = rc.to_camera(template.points.world(xpos, xmat))
        uv = rc.project_camera(pc)
        ok = inside(uv, rc.width, rc.height, 0.0) & (pc[:, 2] > 0)
        iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, rc.width - 1)
        iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, rc.height - 1)
        ok &= geom[iv, iu] == template.points.geom
        ok &= np.abs(depth[iv, iu] - pc[:, 2]) < self.opt.depth_tolerance_m
        return ok

    def refresh(self, template: _Template, t: int, qpos) -> _Template:
        """Attach points where visible model surface is not covered by the template."""
        new_points, uv_new, _, geom, _ = self.render(qpos)
        if len(new_points) == 0:
            return template
        vis = self.visible(template, qpos)
        xpos, xmat = self.body.body_poses(qpos)
        uv = self.rcam.project(template.points.subset(vis).world(xpos, xmat))
        covered = np.zeros(geom.shape, bool)
        r = 1  # a template point covers the render pixels next to it
        iu = np.rint(uv[:, 0]).astype(int)
        iv = np.rint(uv[:, 1]).astype(int)
        for du in range(-r, r + 1):
            for dv in range(-r, r + 1):
                cu = np.clip(iu + du, 0, geom.shape[1] - 1)
                cv = np.clip(iv + dv, 0, geom.shape[0] - 1)
                covered[cv, cu] = True
        fresh = ~covered[uv_new[:, 1].astype(int), uv_new[:, 0].astype(int)]
        if fresh.sum() <= self.opt.refresh_min_fraction * len(new_points):
            return template
        add = self.template_at(t, qpos, new_points.subset(fresh))
        pts = ModelPoints.concatenate([template.points, add.points])
        vals = [np.concatenate([a, b]) for a, b in zip(template.values, add.values, strict=True)]
        return _Template(pts, vals).sorted()

    # one frame -----------------------------------------------------------------------
    def align(self, t: int, template: _Template, q_pred: np.ndarray, n_first: int):
        """Gauss–Newton alignment of frame t to ``template`` from ``q_pred`` (eq. 9 per step)."""
        opt = self.opt
        body = self.body
        R = self.camera.R
        vis = (
            self.visible(template, q_pred) if opt.reference else np.ones(len(template.points), bool)
        )
        tpl = _Template(template.points.subset(vis), [v[vis] for v in template.values])
        status = FrameStatus.OK
        if len(tpl.points) < opt.min_points_fraction * n_first:
            status = FrameStatus.FEW_POINTS
        stacks = self.stacks(t)
        q = q_pred.copy()
        iterations, residual, n_used = 0, np.nan, 0
        nbody = body.model.nbody
        gains = []  # per level, coarse to fine: (gain, offset) at the level's last iterate
        for level in reversed(range(opt.pyramid_levels)):
            cam = self.levels[level]
            tval = tpl.values[level]
            bodies = tpl.points.body
            for _ in range(opt.iterations):
                xpos, xmat, jacp, jacr = body.body_jacobians(q)
                pw = tpl.points.world(xpos, xmat)
                pc = self.camera.to_camera(pw)
                uv = cam.project_camera(pc)
                # points that leave the image keep their row, with weight 0 (arrays stay
                # sorted by body, so rows are built per body in contiguous runs)
                ok = inside(uv, cam.width, cam.height) & (pc[:, 2] > 0)
                s = sample(stacks[level], np.where(ok[:, None], uv, 0.0))
                e, ex, ey = s[:, 0], s[:, 1], s[:, 2]
                A = pixel_rows(gradient_vectors(cam, pc, ex, ey), R, bodies, pw, xpos, jacp, jacr)
                ref = tval
                if opt.brightness_gain_offset:  # the previous frame's photometric fit
                    ref = self.gain[level][bodies] * ref + self.offset[level][bodies]
                r = np.where(ok, ref - e, 0.0)  # −E_t (eq. 4)
                rho = ok.astype(float)
                if opt.robust:
                    rho[ok] = _huber_weights(r[ok], opt.huber_k)
                C, c, w = constraint_rows(body, q, self.constraints)
                dq, _ = solve_stacked(A, r, rho, C, c, w, damping=opt.damping)
                iterations += 1
                if level == 0:
                    n_used = int(ok.sum())
                    residual = float(np.sqrt(np.sum(r**2) / n_used)) if n_used else np.nan
                if not np.all(np.isfinite(dq)):
                    return q_pred, iterations, residual, n_used, FrameStatus.NON_FINITE
                big = np.max(np.abs(dq)) if len(dq) else 0.0
                if big > opt.max_step:
                    dq = dq * (opt.max_step / big)
                q = body.integrate(q, dq)
                if big < opt.step_tolerance:
                    break
            if opt.brightness_gain_offset and len(e):
                gains.append(_fit_gain_offset(e, tval, bodies, rho, nbody))
        if np.max(np.abs(body.difference(q, q_pred)), initial=0.0) > opt.max_frame_motion:
            return q_pred, iterations, residual, n_used, FrameStatus.DIVERGED
        if status is FrameStatus.OK and n_used < opt.min_points_fraction * n_first:
            status = FrameStatus.FEW_POINTS  # the model left the image
        if len(gains) == opt.pyramid_levels:
            self.gain = [g for g, _ in reversed(gains)]
            self.offset = [o for _, o in reversed(gains)]
        return q, iterations, residual, n_used, status

    def constraint_distance(self, q) -> float:
        return constraint_distance(self.body, q, self.constraints)


def constraint_distance(body: BodyModel, q, constraints) -> float:
    """Largest distance of a constrained site from its locus at pose ``q``, metres (NaN
    without constraints): ``FrameDiagnostics.constraint_distance_m``."""
    if not constraints:
        return float("nan")
    p = body.site_positions(q, [c.site for c in constraints])
    return float(max(c.surface.distance(p[i : i + 1])[0] for i, c in enumerate(constraints)))


def track_result(qs: np.ndarray, diags) -> TrackResult:
    """A TrackResult with the overall status: LOST if the last frame is not OK, DEGRADED if
    any frame is not OK, else OK."""
    bad = [d.status is not FrameStatus.OK for d in diags]
    overall = TrackStatus.LOST if bad[-1] else TrackStatus.DEGRADED if any(bad) else TrackStatus.OK
    return TrackResult(qs, tuple(diags), overall)


def _huber_weights(r: np.ndarray, k: float) -> np.ndarray:
    """IRLS weights ``min(1, kσ/|r|)`` with σ = 1.4826 · median |r| (robust scale)."""
    if len(r) == 0:
        return np.ones(0)
    sigma = 1.4826 * np.median(np.abs(r))
    if sigma <= 0:
        return np.ones(len(r))
    a = np.abs(r)
    return np.where(a <= k * sigma, 1.0, k * sigma / np.maximum(a, 1e-30))


def _fit_gain_offset(e, T, bodies, rho, nbody):
    """Per-body brightness gain and offset with ``e ≈ a_b T + c_b`` (ρ-weighted), (nbody,).

    Moment matching: ``a_b = std(e) / std(T)``, ``c_b = mean(e) − a_b mean(T)``. A
    least-squares slope ``cov(e, T) / var(T)`` would shrink towards 0 with any residual
    misalignment (regression dilution) and fade the texture frame after frame. Bodies with
    fewer than 20 points or a flat reference keep gain 1; the gain is clipped to [0.5, 2].
    """
    w = rho

    def sums(x):
        return np.bincount(bodies, weights=x, minlength=nbody)

    s1 = sums(w)
    gain, offset = np.ones(nbody), np.zeros(nbody)
    has = s1 > 0
    n = np.maximum(s1, 1e-30)
    mt, me = sums(w * T) / n, sums(w * e) / n
    vt = sums(w * T * T) / n - mt**2
    ve = sums(w * e * e) / n - me**2
    fit = has & (s1 >= 20) & (vt > 1e-8) & (ve > 0)
    gain[fit] = np.clip(np.sqrt(ve[fit] / vt[fit]), 0.5, 2.0)
    offset[has] = me[has] - gain[has] * mt[has]
    return gain, offset


def track(
    frames,
    camera: Camera,
    model: BodyModel,
    q0,
    *,
    constraints: Sequence[SiteConstraint] = (),
    options: TrackerOptions | None = None,
    callback: Callable[[int], None] | None = None,
) -> TrackResult:
    """Track an articulated body through a video with geometric constraints (eq. 9).

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) or (T, H, W), uint8 or float (brightness)
    camera : Camera, calibrated, of size W x H
    model : BodyModel, the body; only its tracked joints move
    q0 : ndarray of shape (nq,), the pose in frame 0
    constraints : sequence of SiteConstraint, sites of ``model`` on world loci
    options : TrackerOptions, default ``TrackerOptions()``
    callback : callable, called with each frame index after that frame is done

    Returns
    -------
    TrackResult
    """
    if not isinstance(camera, Camera):
        raise GeoTrackError(f"camera must be a geotrack.Camera; got {type(camera).__name__}")
    if not isinstance(model, BodyModel):
        raise GeoTrackError(
            f"model must be a geotrack.BodyModel; got {type(model).__name__}. "
            "Build one with geotrack.BodyModel.from_xml(xml)."
        )
    options = TrackerOptions() if options is None else options
    if not isinstance(options, TrackerOptions):
        raise GeoTrackError(f"options must be TrackerOptions; got {type(options).__name__}")
    frames = _check_frames(frames, camera)
    q0 = model.check_qpos(q0, "q0")
    constraints = _check_constraints(constraints, model)
    engine = _Engine(frames, camera, model, constraints, options)
    try:
        return _track(engine, q0, callback)
    finally:
        engine.close()


def _track(engine: _Engine, q0: np.ndarray, callback) -> TrackResult:
    opt = engine.opt
    body = engine.body
    T = len(engine.frames)
    qs = np.zeros((T, body.nq))
    start = time.perf_counter()
    q = body.clip(q0)
    qs[0] = q
    engine.choose_stride(q)
    template = engine.new_template(0, q)
    n_first = len(template.points)
    if n_first == 0:
        raise GeoTrackError(
            "q0: the body model covers no pixels of the camera at the first pose; check that "
            "camera and q0 belong to the frames (same world frame, body in view)"
        )
    diags = [
        FrameDiagnostics(
            0,
            0.0,
            n_first,
            engine.constraint_distance(q),
            FrameStatus.OK,
            time.perf_counter() - start,
        )
    ]
    if callback is not None:
        callback(0)
    for t in range(1, T):
        start = time.perf_counter()
        q_prev = qs[t - 1]
        q_pred = q_prev
        if opt.constant_velocity and t >= 2:
            q_pred = body.integrate(q_prev, body.difference(q_prev, qs[t - 2]))
        if not opt.reference:
            template = engine.new_template(t - 1, q_prev)
        q, its, res, n_used, status = engine.align(t, template, q_pred, n_first)
        qs[t] = q
        if opt.reference and opt.template_refresh and status is FrameStatus.OK:
            template = engine.refresh(template, t, q)
        if status is not FrameStatus.OK:
            log.warning("frame %d: %s", t, status.value)
        diags.append(
            FrameDiagnostics(
                its, res, n_used, engine.constraint_distance(q), status, time.perf_counter() - start
            )
        )
        if callback is not None:
            callback(t)
    return track_result(qs, diags)
