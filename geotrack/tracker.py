"""The tracking loop: eq. (9) solved frame by frame, literally or as Gauss–Newton alignment.

One engine, three presets (:class:`TrackerOptions`):

- ``TrackerOptions.paper()`` — the paper's method: at the pose estimated for frame t, the
  model pixels of frame t give one row ``Gᵀ R J`` each with right-hand side ``−E_t``,
  ``E_t = E_{t+1} − E_t`` at the same pixels and E_X, E_Y of frame t + 1 there
  (eqs. 1–4); the constraint rows (eq. 8) are stacked under them (eq. 9) and one linear
  least-squares solve gives q̇; the pose is updated by q̇. No pyramid, no reference,
  σ = 2 pre-smoothing.
- ``TrackerOptions()`` — the robust default: the same rows, iterated as Gauss–Newton
  direct alignment (re-linearised at the updated pose, the current image resampled at the
  predicted projections) on a coarse-to-fine pyramid, against **per-body key frames**
  (below), with a per-body brightness gain/offset, Huber IRLS weights, and the joint
  limits as bounds inside every solve.
- ``TrackerOptions.legacy()`` — the default as first landed (one reference from frame 0
  extended where new surface comes into view, joint limits clipped after each update).

Reference: each body's model points carry the brightness they had in that body's key
frame. A body is re-keyed — its points and intensities taken anew from the current frame
at the estimated pose — when it has turned more than ``rekey_rotation_deg`` since its key
frame (its appearance changes with the view and the light: foreshortening, shading, new
surface), or when its key points cover less than ``rekey_coverage`` of its visible pixels,
and not on frames that are LOST, nor for a body that does not match its key (a lost body
keeps the key it can be recovered with). Between re-keys nothing drifts; aligning to the
previous frame (``reference=False``) re-keys every body every frame and drifts; a key that
is never renewed goes stale.

Status: every frame gets a :class:`FrameStatus` from what the tracker sees, by the rule in
:func:`frame_status` (``FrameDiagnostics.issues`` says why).

The tracker sees only the frames, the camera, the body model, the first pose and the
constraint description.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import enum
import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields

import cv2
import numpy as np
import scipy.linalg

from geotrack.body_model import BodyModel
from geotrack.camera import Camera
from geotrack.contacts import ContactDetector, ContactOptions
from geotrack.errors import GeoTrackError
from geotrack.fusion import bounded_solve, stack_constraints
from geotrack.gradients import (
    brightness,
    inside,
    level_camera,
    pyramid,
    sample,
    smooth,
    spatial_gradients,
)
from geotrack.rows import constraint_rows, gradient_vectors, pixel_normal_equations, pixel_rows
from geotrack.surfaces import SiteConstraint, active_constraints
from geotrack.validation import (
    check_cameras,
    check_constraints,
    check_frames,
    check_model,
    check_view_frames,
    view_frames,
)
from geotrack.visibility import ModelPoints, ModelRenderer, eroded_labels, labels_box, stride_camera

__all__ = [
    "TrackerOptions",
    "FrameStatus",
    "TrackStatus",
    "ISSUES",
    "FrameDiagnostics",
    "FrameResult",
    "TrackResult",
    "Tracker",
    "track",
    "frame_status",
    "frame_issues",
    "drive",
]

log = logging.getLogger("geotrack")


@dataclass(frozen=True)
class TrackerOptions:
    """Switches of the tracking engine; each component can be turned off alone.

    Attributes
    ----------
    iterations : int
        Gauss–Newton iterations per pyramid level (1 = one linear solve of eq. 9).
    pyramid_levels : int or None
        Coarse-to-fine levels (1 = full resolution only). None: as many as bring the
        coarsest level's longer side to 200 px or less, at least 3 (640x480 and below: 3,
        1280x960: 4), so the capture range in pixels grows with the resolution (a 3-level
        pyramid lost the door at 1280x960 and double speed, 4 levels held it to 0.2 mm).
    reference : bool
        Align to intensities attached to the model (per-body key frames, see the module
        docstring). False: align frame t to frame t − 1 at the pose estimated there (the
        paper's E_t).
    rekey_rotation_deg : float
        Re-key a body when it has turned more than this since its key frame (inf: never).
    rekey_coverage : float
        Re-key a body when its key points cover less than this fraction of the points it
        would get now (0: never).
    template_refresh : bool
        (legacy) Attach new points from the current frame where model surface not covered
        by the reference comes into view.
    refresh_min_fraction : float
        (legacy) Refresh only when uncovered visible pixels exceed this fraction.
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
    huber_min_sigma : float
        Floor of the robust scale σ (brightness in [0, 1]). The default is the standard
        deviation of 8-bit rounding, 1 / (255 √12): no real 8-bit frame is less noisy. A
        rendered frame without noise and with flat albedo leaves most model pixels with a
        residual of exactly 0, so the median |r| (and with it σ) collapses towards 0 and
        every pixel that carries the motion becomes an outlier. On the door clip
        (640x480, albedo, no noise, dev seed 3) that let the gradient-only hand drift
        45 mm; with the floor it stays at 0.3 mm. 0: no floor.
    constant_velocity : bool
        Predict frame t from frames t − 1, t − 2 (each joint at its last velocity)
        instead of holding the last pose. Measured on dev seeds (MPJPE medians): the
        walk's swinging leg moves up to 6 cm per frame, and holding the last pose lost it
        (gradient-only 36.6 → 8.0 mm with the prediction, lost runs 5/10 → 0/10; true
        contact schedule 12.3 → 5.3 mm); ski gradient-only 22.8 → 16.8 mm, constrained
        14.1 → 15.2 mm; door and lift within ±8 %. The last motion is extrapolated only
        after a frame that was not LOST and kept its constraints, with the velocity of
        unseen coordinates fading (``unseen_velocity``), and a frame whose solve fails
        from the extrapolation is solved again from the last pose.
    unseen_share : float
        A coordinate of q is *unseen* in a frame when the rows of its solve (image and
        constraints) determined less than this share of it, ``1 − μ (M⁻¹)_ii`` with M the
        final normal matrix and μ its damping (0: no row touches it; 1: pinned down).
        Unseen joints are listed in ``FrameDiagnostics.unseen``. 0.1, chosen on dev
        seeds: at 0.5 the walk's wrists, ankles and shoulder rotations counted as unseen
        while its contacts were on (the constraint rows raise μ).
    unseen_velocity : float
        With ``constant_velocity``, the factor on an unseen coordinate's last velocity:
        no row corrects such a joint, so at 1 (every coordinate extrapolated alike) it
        keeps the velocity it last had for ever. On door-full (35 DOF, the person nearly
        still, the left hand hidden) that took the joint RMSE from 0.93° (holding every
        joint) to 4.7–7.1°; at 0.5 (the velocity halves each frame it stays unseen) it is
        0.89–1.25°, and at 0 (held at once) 0.62–0.81°, but 0 lost the ski at 320x240
        (dev seed 1, 40 frames: MPJPE 33.7 → 83.0 mm), 0.5 did not (35.0 mm).
    smoothing_sigma : float
        Gaussian pre-smoothing of each frame, pixels (full resolution).
    erosion_px : int
        Pixels of the model render (made every ``stride``-th image pixel) eroded from each
        geom's mask near silhouettes before taking model pixels, at least.
    edge_margin_px : float
        Keep model points this many image pixels (full resolution) from every silhouette
        and geom boundary: the widest render erosion within it (``erosion_radius``), at
        least ``erosion_px``. A body that would keep fewer than ``min_body_points`` pixels
        keeps the widest margin that leaves it that many. 3 px, about the reach of the
        smoothing and gradient kernels (2σ + 1); chosen on dev seeds (docs/tracker.md,
        *The edge margin*). 0: the erosion is ``erosion_px`` render pixels alone.
    edge_keep_share : float
        Nor may the margin take more than ``1 − edge_keep_share`` of a body's pixels (those
        eroded by ``erosion_px``), so that a part a few pixels wide — a foot seen from the
        side — keeps the edges that show how it rolls. 0 (off). On the walk's dev seeds 0.6
        took the true schedule's MPJPE mean from 7.8 to 6.0 mm, but 0.5 and 0.7 gave 10.0
        and 8.4 mm: within the walk's per-seed chaos, and the short test clips and the
        lift were a little worse with it (docs/tracker.md, *The share floor*).
    point_stride : int
        Take every ``point_stride``-th model pixel in rows and columns (at least).
    max_points : int
        Model points are thinned on a regular grid until the first frame has at most
        about this many (cost grows linearly with points).
    min_body_points : int
        Thinning stops for a body at this many points (0: one grid for all bodies), so
        small parts — a hand at low resolution — keep enough points to be tracked.
    bounded_solve : bool
        Joint limits as bounds on every Gauss–Newton step, solved together with the
        constraint rows (False: clip after each update, which lets a joint on its limit
        pull a constrained site off its surface).
    damping : float
        Relative Tikhonov damping of eq. (9) (see ``geotrack.fusion``).
    step_tolerance : float
        Stop iterating a level when max |q̇| falls below this (rad or m).
    max_step : float
        Largest accepted max |q̇| per iteration (rad or m); larger steps are scaled down.
    max_frame_motion : float
        A frame whose total update exceeds this (rad or m) is LOST (``diverged``) and
        its pose held at the prediction.
    min_points_fraction : float
        Fewer visible model points than this fraction of the first frame's: LOST
        (``few_points``).
    depth_tolerance_m : float
        A reference point is visible when the rendered depth at its pixel is within this.
    lost_ncc : float
        LOST (``photometric``) when the normalised cross-correlation of the model's
        reference intensities with the image at the estimated pose, averaged over the
        points, falls below this.
    degraded_ncc : float
        DEGRADED (``part_mismatch``) when one body's correlation falls below this.
    ncc_fall_factor, ncc_level_floor : float
        DEGRADED (``part_drop``) when one body's dissimilarity with its key (1 − its
        correlation) exceeds ``ncc_fall_factor`` times its running level (an exponential
        average over the frames before, at least ``ncc_level_floor``): a correlation that
        fell far below what that body usually reaches, although it is still above
        ``degraded_ncc`` (read only on a body seen by at least half its usual number of
        points). A body re-keyed while suspect — since such a fall, or a correlation below
        ``degraded_ncc``, it has not been measured matching its key — is DEGRADED
        (``part_unconfirmed``) until the first frame's template confirms its new key.
        ``ncc_fall_factor=inf`` turns the fall off (the suspicion then comes from
        ``degraded_ncc`` alone).
    min_texture : float
        LOST (``no_texture``) when the mean image gradient at the model points falls below
        this fraction of the first frame's.
    constraint_tolerance_m : float
        DEGRADED (``constraint_unsatisfied``) when a constrained site ends farther than this
        from its locus (``limit_vs_constraint`` too when a joint limit is active).
    conflict_px : float
        DEGRADED (``constraint_conflict``) when the image alone would move a constrained
        site by more than this many pixels away from where the constraints hold it.
    check_tolerance_m : float
        DEGRADED (``off_locus``) when a checked site (``Tracker(checks=...)``: a known
        locus the solve does not enforce) ends farther than this from its locus. The truth
        lies on the locus, so that distance is a lower bound of the site's error: 5 mm, the
        error under which the robustness matrix calls a frame good, never flags a good
        frame there.
    max_sensitivity_m, max_site_sensitivity_m : float
        DEGRADED (``weakly_determined``) when the residual left at the final pose could move
        the body origins (mean) or a constrained or checked site (``max_site_sensitivity_m``)
        by more than this, metres (see
        ``FrameDiagnostics.sensitivity_m``). 5 mm, chosen on the dev clips (door and ski,
        seeds 0-4, 640x480). Over the robustness matrix (dev seeds, every cell) it flags
        all but two of the ski's frames off by > 20 mm (depth along the slope), but also
        66 % of its frames within 5 mm and 0.5 % of the door's. No bound separates the two on
        the ski (README, "The bound of weakly_determined, swept"). Set it to the accuracy
        your application needs.
    anchor_rotation_deg : float
        ``FrameDiagnostics.anchor_ncc`` compares a body with the first frame while it is
        within this angle of its first-frame orientation.
    noise_from_background : bool
        Take the camera's white noise out of the bound of ``weakly_determined``: the
        noise in the residual is estimated from the pixels the model does not cover
        (``FrameDiagnostics.noise``: the change of those pixels since the last frame,
        which for a still camera and background is noise alone) and counted as
        independent noise (its standard deviation, times 3) instead of as a coherent
        residual (its worst case, which grows with every point). At most 3/4 of the
        residual's variance is taken as noise, so the bound falls to no less than half
        of what it is without. Background pixels that changed a lot (things moving
        behind the model) are left out of the estimate; a background whose last two
        changes do not look like white noise (a mean change: a flicker; successive
        changes that do not correlate by −1/2: a pan; half of it or more changing a
        lot) or that changes more than the model's residual is not taken as noise
        (docs/tracker.md, *Noise in the bound*).
    """

    iterations: int = 5
    pyramid_levels: int | None = None
    reference: bool = True
    rekey_rotation_deg: float = 15.0
    rekey_coverage: float = 0.7
    template_refresh: bool = False
    refresh_min_fraction: float = 0.02
    brightness_gain_offset: bool = True
    robust: bool = True
    huber_k: float = 4.0
    huber_min_sigma: float = 1.0 / (255.0 * math.sqrt(12.0))
    constant_velocity: bool = True
    unseen_share: float = 0.1
    unseen_velocity: float = 0.5
    smoothing_sigma: float = 1.0
    erosion_px: int = 1
    edge_margin_px: float = 3.0
    edge_keep_share: float = 0.0
    point_stride: int = 1
    max_points: int = 6000
    min_body_points: int = 100
    bounded_solve: bool = True
    damping: float = 1e-4
    step_tolerance: float = 1e-4
    max_step: float = 0.3
    max_frame_motion: float = 1.0
    min_points_fraction: float = 0.2
    depth_tolerance_m: float = 0.01
    lost_ncc: float = 0.5
    degraded_ncc: float = 0.5
    ncc_fall_factor: float = 4.0
    ncc_level_floor: float = 0.05
    min_texture: float = 0.1
    constraint_tolerance_m: float = 0.002
    conflict_px: float = 2.0
    check_tolerance_m: float = 0.005
    max_sensitivity_m: float = 0.005
    max_site_sensitivity_m: float = 0.005
    anchor_rotation_deg: float = 30.0
    noise_from_background: bool = True

    def __post_init__(self):
        positive_int = ("iterations", "pyramid_levels", "point_stride", "max_points")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.type == "bool":
                if not isinstance(v, bool):
                    raise GeoTrackError(f"TrackerOptions.{f.name} must be a bool; got {v!r}")
            elif isinstance(v, bool):  # a bool is an int to Python, not a number here
                raise GeoTrackError(f"TrackerOptions.{f.name} must be a number; got {v!r}")
            elif f.name == "pyramid_levels" and v is None:
                continue
            elif f.name in positive_int:
                if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                    raise GeoTrackError(f"TrackerOptions.{f.name} must be an int >= 1; got {v!r}")
            elif f.name in ("rekey_rotation_deg", "ncc_fall_factor"):
                if not (isinstance(v, int | float) and v > 0):
                    raise GeoTrackError(
                        f"TrackerOptions.{f.name} must be a number > 0 (inf: never); got {v!r}"
                    )
            elif f.name == "edge_keep_share":
                if not (isinstance(v, int | float) and 0 <= v <= 1):
                    raise GeoTrackError(f"TrackerOptions.{f.name} must be in [0, 1]; got {v!r}")
            elif not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise GeoTrackError(f"TrackerOptions.{f.name} must be a number >= 0; got {v!r}")

    def erosion_radius(self, stride: int) -> int:
        """The widest erosion, in pixels of a model render made every ``stride``-th image
        pixel, that keeps model points ``edge_margin_px`` image pixels from the edges
        without exceeding it; at least ``erosion_px``."""
        return max(self.erosion_px, math.floor(self.edge_margin_px / stride))

    @classmethod
    def legacy(cls, **changes) -> TrackerOptions:
        """The default tracker as first landed: one reference from frame 0, extended where
        new surface comes into view; one thinning grid for all bodies; joint limits clipped
        after each update; the last pose as the prediction, no floor on the robust scale.
        Kept so that ablations can compare against it."""
        base = dict(
            rekey_rotation_deg=math.inf,
            rekey_coverage=0.0,
            template_refresh=True,
            min_body_points=0,
            bounded_solve=False,
            pyramid_levels=3,
            constant_velocity=False,
            huber_min_sigma=0.0,
            edge_margin_px=0.0,
        )
        base.update(changes)
        return cls(**base)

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
            edge_margin_px=0.0,
            min_body_points=0,
            bounded_solve=False,
        )
        base.update(changes)
        return cls(**base)


class FrameStatus(enum.Enum):
    """Outcome of one frame (the rule: :func:`frame_status`)."""

    OK = "tracked: the image agrees with the pose"
    DEGRADED = "tracked with a warning: part of the model or a constraint disagrees"
    LOST = "the image no longer supports the pose"


class TrackStatus(enum.Enum):
    """Outcome of a whole sequence."""

    OK = "every frame tracked"
    DEGRADED = "some frames were not OK (see diagnostics)"
    LOST = "the last frame was LOST; the track is not reliable at its end"


#: What ``FrameDiagnostics.issues`` may contain, and the status each issue implies.
ISSUES: dict[str, tuple[FrameStatus, str]] = {
    "non_finite": (FrameStatus.LOST, "NaN or inf in the solve; pose held at the prediction"),
    "diverged": (FrameStatus.LOST, "the update exploded; pose held at the prediction"),
    "few_points": (FrameStatus.LOST, "few model points visible; pose rests on the prior"),
    "no_texture": (FrameStatus.LOST, "no image gradient on the model (blank or flat frame)"),
    "photometric": (FrameStatus.LOST, "the image does not match the model's reference"),
    "part_mismatch": (FrameStatus.DEGRADED, "one body does not match its reference"),
    "part_drop": (
        FrameStatus.DEGRADED,
        "one body's match with its reference fell far below its usual level",
    ),
    "part_unconfirmed": (
        FrameStatus.DEGRADED,
        "a body was re-keyed while its match had fallen, and the first frame has not"
        " confirmed its new reference since",
    ),
    "constraint_unsatisfied": (FrameStatus.DEGRADED, "a constrained site is off its locus"),
    "limit_vs_constraint": (
        FrameStatus.DEGRADED,
        "a joint limit is active while a constraint is not satisfied",
    ),
    "constraint_conflict": (
        FrameStatus.DEGRADED,
        "the image pulls a constrained site away from where the constraints hold it",
    ),
    "off_locus": (
        FrameStatus.DEGRADED,
        "a checked site (a known locus, not enforced) is off its locus: the pose is wrong",
    ),
    "weakly_determined": (
        FrameStatus.DEGRADED,
        "the residual left could move the pose by more than the set bound",
    ),
    "constraint_far_at_q0": (
        FrameStatus.DEGRADED,
        "a constrained site starts far (> 5 cm) from its locus at q0",
    ),
    "constraint_far_at_start": (
        FrameStatus.DEGRADED,
        "a scheduled constraint switches on far (> 5 cm) from its tracked site",
    ),
    "constraint_suspended": (
        FrameStatus.DEGRADED,
        "a scheduled constraint is held back: the solve failed when it switched on",
    ),
    "unverified": (
        FrameStatus.DEGRADED,
        "too few reference points are in view to check the pose against the image",
    ),
    "surface_unsettled": (
        FrameStatus.DEGRADED,
        "the surface estimation stopped at its budget still moving: the estimated surface "
        "has not settled",
    ),
    "surface_disputed": (
        FrameStatus.DEGRADED,
        "the image pulls the sites off their estimated surface in many frames: the "
        "surface (or the track) may be wrong",
    ),
}

#: The issues :func:`frame_issues` derives from a frame's evidence; the others in
#: :data:`ISSUES` are events of the solve, recorded as they happen (and
#: ``surface_unsettled`` and ``surface_disputed``, which :meth:`geotrack.SurfaceEstimate.review`
#: adds to a whole track).
RULE_ISSUES = frozenset(
    {
        "few_points",
        "no_texture",
        "photometric",
        "part_mismatch",
        "part_drop",
        "part_unconfirmed",
        "unverified",
        "constraint_unsatisfied",
        "limit_vs_constraint",
        "constraint_conflict",
        "off_locus",
        "weakly_determined",
    }
)

#: A constrained site this far from its locus when the constraint starts (q0, or the
#: prediction of the frame its schedule switches it on) is reported, metres.
FAR_AT_START_M = 0.05

# The noise estimate of ``TrackerOptions.noise_from_background`` (chosen before any
# measurement, not tuned): background pixels at least this far (image pixels) from the
# model's silhouette, at least this many of them; at most this share of the residual's
# variance is taken as noise (the bound falls to no less than half); a noise estimate
# above the residual's scale times this ratio is a moving background, not noise; the
# noise counts in the bound as this many standard deviations.
_NOISE_MARGIN_PX = 8.0
_NOISE_MIN_PIXELS = 500
_NOISE_SAMPLE = 20_000  # pixels of the lattice the estimate reads (its scale to about 1 %)
_NOISE_MAX_SHARE = 0.75
_NOISE_MAX_RATIO = 1.5
_NOISE_SIGMAS = 3.0
# ... and the test that the background changes like white noise, frame to frame
# (:func:`_white_noise_scale`, also set before any measurement): changes beyond this many
# scales are things that moved, left out, and they must be less than this share of the
# background; of the rest, the mean change at most this share of the scale, and the
# correlation of two successive changes within this of white noise's −1/2.
_NOISE_TRIM = 4.0
_NOISE_MAX_MOVERS = 0.5
_NOISE_MAX_MEAN = 0.25
_NOISE_CORRELATION_TOL = 0.15


@dataclass(frozen=True)
class FrameDiagnostics:
    """Per-frame record.

    Attributes
    ----------
    iterations : int, Gauss–Newton iterations summed over pyramid levels
    residual : float, RMS brightness residual (after gain/offset) at the final pose, finest
        level, brightness units in [0, 1]
    n_points : int, model points used at the finest level
    constraint_distance_m : float, largest distance of a constrained site from its locus at
        the final pose, metres (NaN without constraints)
    check_distance_m : float, the same for the checked sites (``Tracker(checks=...)``),
        metres (NaN without checks)
    status : FrameStatus
    seconds : float, wall time of the frame
    issues : tuple of str, keys of :data:`ISSUES` that made the status (empty when OK)
    ncc : float, normalised cross-correlation of reference and image at the final pose,
        point-weighted mean over bodies (1 = perfect match, ~0 = unrelated)
    ncc_min : float, the lowest per-body correlation (bodies with enough points)
    ncc_min_body : str, the body it belongs to
    ncc_fall : float, the largest per-body dissimilarity with its key (1 − correlation)
        over that body's running level (``TrackerOptions.ncc_fall_factor``); NaN before a
        level exists
    ncc_fall_body : str, the body it belongs to
    unconfirmed : tuple of str, bodies in view re-keyed while suspect (their correlation
        had fallen, ``ncc_fall > ncc_fall_factor``, or was below ``degraded_ncc``, and they
        had not been measured matching their key since) and not confirmed since by the
        first frame (within ``anchor_rotation_deg`` of their first orientation, their
        dissimilarity with its template within ``ncc_fall_factor`` of their level)
    inlier_fraction : float, points within the Huber threshold
    visible_fraction : float, points used / points of the first frame
    texture : float, mean image-gradient magnitude at the model points / the first frame's
    image_pull_px : float, how far the image alone would move a constrained site, pixels
        (NaN without constraints)
    image_pull_off_px : float, the part of that move off the site's constraints (along the
        normals of their rows, i.e. what the constraints forbid; a move along a surface or
        curve is left out), pixels (NaN without constraints)
    image_pull_off_by_site : tuple of (str, float), that off-constraint pull per constrained
        site, pixels; ``image_pull_off_px`` is the largest (:func:`geotrack.estimate.image_pull`
        counts an estimated surface's own sites only)
    active_limits : tuple of str, joints held at a limit by the last solve
    rekeyed : tuple of str, bodies re-keyed after this frame
    sensitivity_m : float, how far the residual left at the final pose could move the body
        origins (a bound for coherent residuals, see ``Tracker._sensitivity``), metres,
        mean over the bodies that move
    site_sensitivity_m : float, the same for the constrained sites (largest), metres
    check_sensitivity_m : float, the same for the checked sites (``Tracker(checks=...)``,
        largest), metres: how far the image could move a site the solve does not hold on
        its locus; ``off_locus`` sees only the distance from the locus, this also a move
        along it
    deviation_m : float, the standard deviation of the body origins' positions (mean over
        the bodies that move) if the residuals were independent with the robust scale σ:
        ``σ ‖J M⁻¹ Aᵀ ρ‖₂`` per axis, the norm over the axes, metres. It shrinks like
        1/√(points), where the bound ``sensitivity_m`` does not; evidence only, no issue
        reads it
    site_deviation_m : float, the same for the constrained sites (largest), metres
    anchor_ncc : float, the correlation of the first frame's template with the image at the
        final pose, point-weighted over the bodies within ``anchor_rotation_deg`` of their
        first-frame orientation whose first-frame points are visible (NaN: none). Unlike
        ``ncc`` it does not follow the re-keyed reference, so a drift shows in it.
        Evidence only, no issue reads it (docs/tracker.md, *The first frame as a drift
        check*)
    contacts : tuple of str, sites held as contacts in this frame (automatic contacts,
        ``Tracker(contacts=...)``; empty without)
    unseen : tuple of str, joints with a coordinate of which the last solve's rows (image
        and constraints) determined a share ``1 − μ (M⁻¹)_ii`` below
        ``TrackerOptions.unseen_share``: their pose is mostly the prediction's
    noise : float, the white noise estimated in the residual (brightness units, the
        largest over the views): 1.4826 · median of the change since the last frame of the
        smoothed image over the pixels the model does not cover
        (``TrackerOptions.noise_from_background``; the bounds count at most √0.75 of the
        residual's scale of it); NaN on the first two frames, without the option, or when
        not used (the background's changes were not like white noise, or it changed more
        than 1.5 times the model's residual scale)
    """

    iterations: int
    residual: float
    n_points: int
    constraint_distance_m: float
    status: FrameStatus
    seconds: float
    issues: tuple = ()
    ncc: float = float("nan")
    ncc_min: float = float("nan")
    ncc_min_body: str = ""
    ncc_fall: float = float("nan")
    ncc_fall_body: str = ""
    unconfirmed: tuple = ()
    inlier_fraction: float = float("nan")
    visible_fraction: float = float("nan")
    texture: float = float("nan")
    image_pull_px: float = float("nan")
    image_pull_off_px: float = float("nan")
    image_pull_off_by_site: tuple = ()
    active_limits: tuple = ()
    rekeyed: tuple = ()
    sensitivity_m: float = float("nan")
    site_sensitivity_m: float = float("nan")
    check_sensitivity_m: float = float("nan")
    deviation_m: float = float("nan")
    site_deviation_m: float = float("nan")
    contacts: tuple = ()
    unseen: tuple = ()
    check_distance_m: float = float("nan")
    anchor_ncc: float = float("nan")
    noise: float = float("nan")


@dataclass(frozen=True)
class FrameResult:
    """What :meth:`Tracker.step` returns for one frame."""

    index: int
    qpos: np.ndarray
    diagnostics: FrameDiagnostics

    @property
    def status(self) -> FrameStatus:
        return self.diagnostics.status


@dataclass(frozen=True)
class TrackResult:
    """``qpos`` (T, nq) per frame, per-frame ``diagnostics`` and the overall ``status``."""

    qpos: np.ndarray
    diagnostics: tuple[FrameDiagnostics, ...]
    status: TrackStatus = field(default=TrackStatus.OK)


#: The level :func:`log_status` logs a frame that is not OK at (:func:`quiet_status`).
_status_level: contextvars.ContextVar[int] = contextvars.ContextVar(
    "status_level", default=logging.WARNING
)


@contextlib.contextmanager
def quiet_status():
    """Within it, :func:`log_status` logs at DEBUG: for tracking runs that are steps of a
    computation rather than its result (section 3's estimation runs), so that the log
    shows the statuses of the tracks a user gets. The runs' statuses stay in their
    diagnostics."""
    token = _status_level.set(logging.DEBUG)
    try:
        yield
    finally:
        _status_level.reset(token)


def log_status(index: int, status: FrameStatus, issues: tuple[str, ...], last: tuple[str, ...]):
    """Log frame ``index``'s status when its issues differ from ``last`` (the previous
    frame's): a warning with the issues, or an info line when the track is OK again; a run
    of frames with the same issues is one line (every frame's status is in its
    diagnostics). Both at DEBUG inside :func:`quiet_status`. Returns ``issues``, the next
    call's ``last``."""
    level = _status_level.get()
    if issues and issues != last:
        log.log(
            level,
            "frame %d: %s (%s); logged again when the status changes",
            index,
            status.name,
            "; ".join(f"{i}: {ISSUES[i][1]}" for i in issues),
        )
    elif not issues and last:
        log.log(min(level, logging.INFO), "frame %d: OK again", index)
    return issues


def frame_status(issues: Iterable[str]) -> FrameStatus:
    """The status a frame's issues imply: the worst of :data:`ISSUES`, OK when none."""
    worst = FrameStatus.OK
    for issue in issues:
        s = ISSUES[issue][0]
        if s is FrameStatus.LOST:
            return s
        worst = s
    return worst


def auto_pyramid_levels(width: int, height: int) -> int:
    """Pyramid levels that bring the coarsest level's longer side to ≤ 200 px, at least 3."""
    return max(3, 1 + int(np.ceil(np.log2(max(width, height) / 200.0))))


def frame_issues(d: FrameDiagnostics, options: TrackerOptions) -> tuple[str, ...]:
    """The documented rule from a frame's evidence to its issues (:data:`ISSUES`).

    ``d.issues`` may already hold solver events (``non_finite``, ``diverged``,
    ``constraint_far_at_q0``); the rest follows from the diagnostics:

    ============================  =========================================================
    ``few_points``                ``visible_fraction < min_points_fraction``
    ``no_texture``                ``texture < min_texture``
    ``photometric``               ``ncc < lost_ncc``
    ``part_mismatch``             otherwise ``ncc_min < degraded_ncc``
    ``part_drop``                 otherwise ``ncc_fall > ncc_fall_factor``
    ``part_unconfirmed``          ``unconfirmed`` is not empty
    ``unverified``                ``ncc`` is NaN: no body has enough textured reference
                                  points in view to be compared with the image
    ``constraint_unsatisfied``    ``constraint_distance_m > constraint_tolerance_m``
    ``limit_vs_constraint``       that, while a joint limit is active
    ``constraint_conflict``       ``image_pull_px > conflict_px``
    ``off_locus``                 ``check_distance_m > check_tolerance_m``
    ``weakly_determined``         ``sensitivity_m > max_sensitivity_m`` or
                                  ``site_sensitivity_m`` or ``check_sensitivity_m``
                                  ``> max_site_sensitivity_m``
    ============================  =========================================================

    Other NaN evidence (nothing measured) raises no issue of its own; a frame that failed
    is LOST by its solver event.
    """
    o = options
    issues = list(d.issues)
    if any(ISSUES[i][0] is FrameStatus.LOST for i in issues):
        return tuple(dict.fromkeys(issues))
    if d.visible_fraction < o.min_points_fraction:
        issues.append("few_points")  # occluded, or the model left the image
    if d.texture < o.min_texture:
        issues.append("no_texture")
    if d.ncc < o.lost_ncc:
        issues.append("photometric")
    elif d.ncc_min < o.degraded_ncc:
        issues.append("part_mismatch")
    elif d.ncc_fall > o.ncc_fall_factor:
        issues.append("part_drop")
    elif math.isnan(d.ncc):
        issues.append("unverified")  # a wrong answer must not say OK for want of evidence
    if d.unconfirmed:
        issues.append("part_unconfirmed")
    if d.constraint_distance_m > o.constraint_tolerance_m:
        issues.append("constraint_unsatisfied")
        if d.active_limits:
            issues.append("limit_vs_constraint")
    if d.image_pull_px > o.conflict_px:
        issues.append("constraint_conflict")
    if d.check_distance_m > o.check_tolerance_m:
        issues.append("off_locus")
    if (
        d.sensitivity_m > o.max_sensitivity_m
        or d.site_sensitivity_m > o.max_site_sensitivity_m
        or d.check_sensitivity_m > o.max_site_sensitivity_m
    ):
        issues.append("weakly_determined")
    return tuple(dict.fromkeys(issues))


def constraint_distance(body: BodyModel, q, constraints) -> float:
    """Largest distance of a constrained site from its locus at pose ``q``, metres (NaN
    without constraints): ``FrameDiagnostics.constraint_distance_m``."""
    if not constraints:
        return float("nan")
    p = body.site_positions(q, [c.site for c in constraints])
    return float(max(c.surface.distance(p[i : i + 1])[0] for i, c in enumerate(constraints)))


def track_result(qs: np.ndarray, diags) -> TrackResult:
    """A TrackResult with the overall status: LOST if the last frame is LOST, DEGRADED if
    any frame is not OK, else OK."""
    diags = tuple(diags)
    bad = [d.status is not FrameStatus.OK for d in diags]
    if diags[-1].status is FrameStatus.LOST:
        overall = TrackStatus.LOST
    else:
        overall = TrackStatus.DEGRADED if any(bad) else TrackStatus.OK
    return TrackResult(qs, diags, overall)


# -- the reference --------------------------------------------------------------------------
@dataclass
class _Template:
    """Model points sorted by body, with a brightness per pyramid level and, per level, the
    indices of the points used there."""

    points: ModelPoints
    values: list  # per level, (N,) brightness
    levels: list  # per level, (n_l,) int indices into points (None: all)
    grid: np.ndarray  # (N,) int, thinning grid spacing the point was kept on (render pixels)
    uv: np.ndarray  # (N, 2) int, render-grid pixel the point was taken from

    def subset(self, index) -> _Template:
        return _Template(
            self.points.subset(index),
            [v[index] for v in self.values],
            [None] * len(self.levels),
            self.grid[index],
            self.uv[index],
        )

    @staticmethod
    def concatenate(parts, n_levels: int) -> _Template:
        parts = [p for p in parts if len(p.points)]
        pts = ModelPoints.concatenate([p.points for p in parts])
        order = np.argsort(pts.body, kind="stable")
        return _Template(
            pts.subset(order),
            [np.concatenate([p.values[k] for p in parts])[order] for k in range(n_levels)],
            [None] * n_levels,
            np.concatenate([p.grid for p in parts])[order],
            np.concatenate([p.uv for p in parts])[order],
        )


def _level_indices(tpl: _Template, n_levels: int, min_body_points: int) -> list:
    """Points used at each pyramid level: all at the finest; at level l each body's points
    on a grid up to 2^l times coarser, as coarse as leaves the body ``min_body_points``
    (or all its points when it has fewer); 0: all points at every level."""
    out = [None]
    if min_body_points <= 0:
        return out + [None] * (n_levels - 1)
    body = tpl.points.body
    nb = int(body.max()) + 1 if len(body) else 1
    need = np.minimum(min_body_points, np.bincount(body, minlength=nb))
    for level in range(1, n_levels):
        chosen = np.zeros(nb, int)  # per body: grid factor, 0 = not yet chosen
        masks = {}
        for f in [2**k for k in range(level, -1, -1)]:
            step = tpl.grid * f
            masks[f] = (tpl.uv[:, 0] % step == 0) & (tpl.uv[:, 1] % step == 0)
            enough = np.bincount(body[masks[f]], minlength=nb) >= need
            chosen[(chosen == 0) & (enough | (f == 1))] = f
        keep = np.zeros(len(body), bool)
        for f, mask in masks.items():
            keep |= mask & (chosen[body] == f)
        out.append(np.flatnonzero(keep))
    return out


def _rotation_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) between rotations a and b, each (n, 3, 3)."""
    tr = np.einsum("nij,nij->n", a, b)  # trace(aᵀ b)
    return np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))


class _View:
    """One camera's share of a :class:`Tracker`: its pyramid cameras, visibility renderer,
    per-body key frames (template and key rotations), brightness gains and last pyramid."""

    def __init__(self, camera: Camera, body: BodyModel, opt: TrackerOptions, n_levels: int):
        self.camera = camera
        self.body = body
        self.opt = opt
        self.levels = [level_camera(camera, k) for k in range(n_levels)]
        nbody = body.model.nbody
        self.gain = [np.ones(nbody) for _ in self.levels]
        self.offset = [np.zeros(nbody) for _ in self.levels]
        self.renderer = None
        self.prev_stacks = None  # the previous frame's pyramid
        self.prev2_stacks = None  # and the one before (the noise estimate's whiteness test)
        self.template: _Template | None = None
        self.key_rot = np.tile(np.eye(3), (nbody, 1, 1))
        self.n_first = 0
        self._grid = 1  # thinning grid (render pixels)
        self.erosion = opt.erosion_px  # render pixels (choose_resolution)
        self._view = None  # (qpos, render at qpos)
        self.anchor: _Template | None = None  # the first frame's template, never re-keyed
        self.anchor_rot = None
        # per body, the running level of 1 − correlation with its key (NaN: none yet)
        self.ncc_level = np.full(nbody, np.nan)
        self.n_level = np.full(nbody, np.nan)  # and of its points compared
        # bodies whose last measured correlation with their key had fallen (or was below
        # degraded_ncc), and bodies re-keyed while so, not yet confirmed by the anchor
        self.suspect = np.zeros(nbody, bool)
        self.doubt = np.zeros(nbody, bool)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    # -- image side ----------------------------------------------------------------------
    def image_stacks(self, frame) -> list[np.ndarray]:
        """Per level (H_l, W_l, 3) float32 of (E, E_X, E_Y)."""
        e = smooth(brightness(frame), self.opt.smoothing_sigma)
        out = []
        for img in pyramid(e, len(self.levels)):
            ex, ey = spatial_gradients(img)
            out.append(cv2.merge((img, ex, ey)))
        return out

    # -- model side ----------------------------------------------------------------------
    def choose_resolution(self, q) -> None:
        """Render stride and thinning grid from a full-resolution render at ``q``."""
        opt = self.opt
        self.renderer = ModelRenderer(self.body, self.camera)
        geom, _ = self.renderer.geoms_and_depth(q)
        keep = eroded_labels(geom, opt.erosion_px)
        n = int(keep.sum())
        overall = max(opt.point_stride, int(np.ceil(np.sqrt(n / opt.max_points))))
        stride = overall
        if opt.min_body_points > 0 and n:
            body = self.body.model.geom_bodyid[geom[keep]]
            counts = np.bincount(body)
            counts = counts[counts >= 20]  # a body seen by a few pixels does not decide
            if len(counts):
                finest = int(np.floor(np.sqrt(counts.min() / opt.min_body_points)))
                stride = int(np.clip(finest, max(1, -(-overall // 2)), overall))
                stride = max(stride, opt.point_stride)
        self.stride = stride
        self.erosion = opt.erosion_radius(stride)
        self.rcam = stride_camera(self.camera, stride)
        self.renderer.set_camera(self.rcam)
        # the grid, in render pixels, that thins the whole model to about max_points
        self._grid = max(1, int(round(overall / stride))) if opt.min_body_points > 0 else 1

    def render(self, q):
        if self._view is None or not np.array_equal(self._view[0], q):
            geom, depth = self.renderer.geoms_and_depth(q)
            self._view = (np.array(q), geom, depth, self._eroded(geom))
        return self._view[1:]

    def _eroded(self, geom) -> np.ndarray:
        """Model pixels kept off the edges (``TrackerOptions.edge_margin_px``): per body,
        the widest erosion up to ``self.erosion`` render pixels that still leaves the body
        ``min_body_points`` pixels and ``edge_keep_share`` of those it keeps at
        ``erosion_px``, and at least ``erosion_px``."""
        opt = self.opt
        lo = opt.erosion_px
        if self.erosion <= lo:
            return eroded_labels(geom, lo)
        out = np.zeros(geom.shape, bool)
        # the same result in the box around the model (padded so that its edge is
        # background, as beyond the image's edge): the model covers a few % of a frame
        box = labels_box(geom, self.erosion + 1)
        if box is None:
            return out
        geom = geom[box]
        nbody = self.body.model.nbody
        body = self.body.model.geom_bodyid[np.maximum(geom, 0)]  # any body off the model
        bid = np.where(geom >= 0, body, -1)
        keep = eroded_labels(geom, lo)
        need = np.maximum(
            opt.min_body_points, opt.edge_keep_share * np.bincount(bid[keep], minlength=nbody)
        )
        for r in range(lo + 1, self.erosion + 1):
            k = eroded_labels(geom, r)
            enough = np.bincount(bid[k], minlength=nbody) >= need
            keep = np.where(enough[body], k, keep)  # both False off the model
        out[box] = keep
        return out

    def select(self, q, bodies=None) -> tuple[ModelPoints, np.ndarray, np.ndarray]:
        """Model points at ``q`` (optionally only on ``bodies``, a (nbody,) bool mask),
        thinned per body: (points, grid spacing per point, render pixel per point)."""
        geom, depth, keep = self.render(q)
        v, u = np.nonzero(keep)
        g = geom[v, u]
        b = self.body.model.geom_bodyid[g].astype(int)
        nbody = self.body.model.nbody
        spacing = np.full(nbody, self._grid)
        if self.opt.min_body_points > 0 and self._grid > 1:
            counts = np.bincount(b, minlength=nbody)
            fit = np.floor(np.sqrt(counts / self.opt.min_body_points)).astype(int)
            spacing = np.clip(fit, 1, self._grid)
        sel = (u % spacing[b] == 0) & (v % spacing[b] == 0)
        if bodies is not None:
            sel &= bodies[b]
        v, u, g, b = v[sel], u[sel], g[sel], b[sel]
        order = np.argsort(b, kind="stable")  # sorted by body (rows are built per body)
        v, u, g, b = v[order], u[order], g[order], b[order]
        z = depth[v, u].astype(float)
        uv = np.stack([u, v], 1)
        p_cam = self.rcam.backproject(uv.astype(float), z)
        p_world = (p_cam - self.rcam.t) @ self.rcam.R
        xpos, xmat = self.body.body_poses(q)
        local = np.einsum("nji,nj->ni", xmat[b], p_world - xpos[b])
        return ModelPoints(b, g.astype(int), local), spacing[b], uv

    def sample_levels(self, stacks, q, points: ModelPoints) -> list[np.ndarray]:
        xpos, xmat = self.body.body_poses(q)
        pc = self.camera.to_camera(points.world(xpos, xmat))
        return [
            sample(np.ascontiguousarray(st[..., 0]), cam.project_camera(pc))
            for st, cam in zip(stacks, self.levels, strict=True)
        ]

    def new_template(self, stacks, q, bodies=None, rendered_at=None) -> _Template:
        """Points (from the render at ``rendered_at``, default ``q``) with the brightness
        of ``stacks`` where they project at ``q``."""
        points, grid, uv = self.select(q if rendered_at is None else rendered_at, bodies)
        return _Template(
            points, self.sample_levels(stacks, q, points), [None] * len(self.levels), grid, uv
        )

    def finish(self, tpl: _Template) -> _Template:
        tpl.levels = _level_indices(tpl, len(self.levels), self.opt.min_body_points)
        return tpl

    def visible(self, tpl: _Template, q) -> np.ndarray:
        """(N,) bool: template points unoccluded and away from silhouettes at ``q``."""
        geom, depth, _ = self.render(q)
        xpos, xmat = self.body.body_poses(q)
        rc = self.rcam
        pc = rc.to_camera(tpl.points.world(xpos, xmat))
        uv = rc.project_camera(pc)
        ok = inside(uv, rc.width, rc.height, 0.0) & (pc[:, 2] > 0)
        iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, rc.width - 1)
        iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, rc.height - 1)
        ok &= geom[iv, iu] == tpl.points.geom
        ok &= np.abs(depth[iv, iu] - pc[:, 2]) < self.opt.depth_tolerance_m
        return ok

    def refresh(self, tpl: _Template, stacks, q) -> _Template:
        """(legacy) Attach points where visible model surface is not covered."""
        new = self.new_template(stacks, q)
        if len(new.points) == 0:
            return tpl
        vis = self.visible(tpl, q)
        xpos, xmat = self.body.body_poses(q)
        uv = self.rcam.project(tpl.points.subset(vis).world(xpos, xmat))
        geom = self.render(q)[0]
        covered = np.zeros(geom.shape, bool)
        iu = np.rint(uv[:, 0]).astype(int)
        iv = np.rint(uv[:, 1]).astype(int)
        for du in (-1, 0, 1):  # a template point covers the render pixels next to it
            for dv in (-1, 0, 1):
                cu = np.clip(iu + du, 0, geom.shape[1] - 1)
                cv = np.clip(iv + dv, 0, geom.shape[0] - 1)
                covered[cv, cu] = True
        fresh = ~covered[new.uv[:, 1], new.uv[:, 0]]
        if fresh.sum() <= self.opt.refresh_min_fraction * len(new.points):
            return tpl
        return self.finish(_Template.concatenate([tpl, new.subset(fresh)], len(self.levels)))

    def rekey(self, tpl: _Template, stacks, q, q_pred, bodies: np.ndarray) -> _Template:
        """Replace the points of ``bodies`` ((nbody,) bool) by points of this frame at q.

        The points come from the render at the prediction (this frame's visibility
        render): body-local surface points do not depend on the pose they were found at,
        and the erosion keeps them off the silhouettes that moved since."""
        new = self.new_template(stacks, q, bodies, rendered_at=q_pred)
        old = tpl.subset(~bodies[tpl.points.body])
        out = _Template.concatenate([old, new], len(self.levels))
        _, xmat = self.body.body_poses(q)
        self.key_rot[bodies] = xmat[bodies]
        # The bodies keep their gain and offset: starting a fresh key from gain 1, offset 0
        # was worse (door hand at double speed, dev seeds 0-4: 0.34 vs 0.19 mm median;
        # fitting them anew at every iterate instead: 0.35 mm).
        return self.finish(out)

    def project(self, q, points: ModelPoints, level: int) -> np.ndarray:
        xpos, xmat = self.body.body_poses(q)
        return self.levels[level].project_camera(self.camera.to_camera(points.world(xpos, xmat)))

    def due(self, tpl: _Template, vis, q, q_pred, mismatch) -> np.ndarray:
        """(nbody,) bool: bodies to re-key in this view after this frame."""
        opt = self.opt
        nbody = self.body.model.nbody
        _, xmat = self.body.body_poses(q)
        due = _rotation_deg(xmat, self.key_rot) > opt.rekey_rotation_deg
        if opt.rekey_coverage > 0:
            # points each body would get now (render at the prediction) vs key points seen
            geom, _, keep = self.render(q_pred)
            b = self.body.model.geom_bodyid[geom[keep]]
            spacing = np.full(nbody, self._grid, float)
            if opt.min_body_points > 0 and self._grid > 1:
                counts = np.bincount(b, minlength=nbody)
                spacing = np.clip(np.floor(np.sqrt(counts / opt.min_body_points)), 1, self._grid)
            expected = np.bincount(b, minlength=nbody) / spacing**2
            seen = np.bincount(tpl.points.body[vis], minlength=nbody)
            due |= (expected >= 10) & (seen < opt.rekey_coverage * expected)
        due[0] = False
        # a body that disagrees with its reference keeps the key it may be recovered with
        due &= ~mismatch
        return due & self.body.moving_bodies

    # -- rows and evidence ---------------------------------------------------------------
    def rows(self, stacks, level, pts: ModelPoints, tval, kinematics) -> _Rows:
        """This view's pixel rows of eq. (4) at one iterate (:class:`_Rows`)."""
        opt = self.opt
        xpos, xmat, jacp, jacr = kinematics
        bodies = pts.body
        cam = self.levels[level]
        pw = pts.world(xpos, xmat)
        pc = self.camera.to_camera(pw)
        uv = cam.project_camera(pc)
        # points that leave the image keep their row, with weight 0 (arrays stay
        # sorted by body, so rows are built per body in contiguous runs)
        ok = inside(uv, cam.width, cam.height) & (pc[:, 2] > 0)
        s = sample(stacks[level], np.where(ok[:, None], uv, 0.0))
        e, ex, ey = s[:, 0], s[:, 1], s[:, 2]
        G = gradient_vectors(cam, pc, ex, ey)
        ref = tval
        if opt.brightness_gain_offset:  # the previous frame's photometric fit
            ref = self.gain[level][bodies] * ref + self.offset[level][bodies]
        r = np.where(ok, ref - e, 0.0)  # −E_t (eq. 4)
        rho = ok.astype(float)
        if opt.robust:
            rho[ok] = _huber_weights(r[ok], opt.huber_k, opt.huber_min_sigma)
        args = (G, self.camera.R, bodies, pw, xpos, jacp, jacr)
        return _Rows(args, pts.segments, r, rho, e)

    def evidence(self, stacks, tpl: _Template, q) -> dict:
        """This view's finest-level evidence at the final pose (combined by the tracker)."""
        opt = self.opt
        nbody = self.body.model.nbody
        pts = tpl.points
        pc = self.camera.to_camera(pts.world(*self.body.body_poses(q)))
        uv = self.levels[0].project_camera(pc)
        ok = inside(uv, self.camera.width, self.camera.height) & (pc[:, 2] > 0)
        s = sample(stacks[0], np.where(ok[:, None], uv, 0.0))
        e = s[:, 0]
        T = tpl.values[0]
        b = pts.body
        ref = T
        if opt.brightness_gain_offset:
            ref = self.gain[0][b] * T + self.offset[0][b]
        r = np.where(ok, ref - e, 0.0)
        n_used = int(ok.sum())
        rho = np.zeros(len(r))
        rho[ok] = _huber_weights(r[ok], opt.huber_k, opt.huber_min_sigma) if opt.robust else 1.0
        sw, valid, ncc_b = _body_ncc(T, e, b, ok, nbody)
        fall = self.fall(valid, ncc_b, sw)
        anchor_sw, anchor_valid, anchor_ncc_b = self.anchor_evidence(stacks, q)
        level = np.maximum(np.nan_to_num(self.ncc_level, nan=0.0), opt.ncc_level_floor)
        confirmed = anchor_valid & (1.0 - anchor_ncc_b <= opt.ncc_fall_factor * level)
        return dict(
            anchor_sw=anchor_sw,
            anchor_valid=anchor_valid,
            anchor_ncc_b=anchor_ncc_b,
            r=r,
            ok=ok,
            rho=rho,
            n_used=n_used,
            sq=float(np.sum(r**2)),
            sq_b=np.bincount(b, weights=r**2, minlength=nbody),
            grad=np.hypot(s[ok, 1], s[ok, 2]),
            sw=sw,
            valid=valid,
            ncc_b=ncc_b,
            fall=fall,
            doubt=self.doubt & ~confirmed,
            mismatch=valid & (ncc_b < opt.degraded_ncc),
            sigma_r=_robust_scale(np.abs(r[ok]), opt.huber_min_sigma) if n_used else float("nan"),
        )

    def background_noise(self, stacks) -> float:
        """The white noise in this view's residual, from the pixels the model does not
        cover (at least ``_NOISE_MARGIN_PX`` image pixels from its silhouette in the last
        render): 1.4826 · median |E_t − E_{t−1}| of the finest level (smoothed as the rows
        are), sampled on a lattice of the render's grid of about ``_NOISE_SAMPLE`` pixels.
        For a still camera and background that change
        is two independent draws of the noise, as the residual between a frame and a
        template taken from an earlier frame is. NaN on the first two frames, with fewer
        than ``_NOISE_MIN_PIXELS`` such pixels, or when the background's last two changes
        are not like white noise (:func:`_white_noise_scale`, which also leaves out the
        pixels that moved: a pan or a flicker is refused)."""
        if self.prev2_stacks is None or self._view is None:
            return float("nan")
        geom = self._view[1]
        s = self.stride
        margin = max(1, math.ceil(_NOISE_MARGIN_PX / s))
        near = cv2.dilate((geom >= 0).astype(np.uint8), np.ones((2 * margin + 1,) * 2, np.uint8))
        o = s // 2
        e0, e1, e2 = (st[0][o::s, o::s, 0] for st in (stacks, self.prev_stacks, self.prev2_stacks))
        h, w = min(e0.shape[0], geom.shape[0]), min(e0.shape[1], geom.shape[1])
        k = max(1, round(math.sqrt(h * w / _NOISE_SAMPLE)))  # a lattice of the grid
        far = near[:h:k, :w:k] == 0
        if far.sum() < _NOISE_MIN_PIXELS:
            return float("nan")
        e0, e1, e2 = (e[:h:k, :w:k][far] for e in (e0, e1, e2))
        return _white_noise_scale(e0 - e1, e1 - e2)

    def fall(self, valid, ncc_b, n) -> np.ndarray:
        """(nbody,) each body's dissimilarity with its key, 1 − ``ncc_b``, over its running
        level (at least ``ncc_level_floor``), for the bodies seen by at least half their
        usual number of points ``n`` (a body partly hidden correlates on the few points
        left at its occluding edges: on the walk such falls came at right poses); NaN
        for the others and for bodies not measured before."""
        level = np.maximum(self.ncc_level, self.opt.ncc_level_floor)  # NaN stays NaN
        seen = valid & (n >= 0.5 * self.n_level)
        return np.where(seen, (1.0 - ncc_b) / level, np.nan)

    def update_level(self, valid, ncc_b, fall, n) -> None:
        """Fold this frame's correlations and point counts into the running levels, except
        the correlations of the bodies whose correlation fell (a level must not learn a
        loss); those, and the bodies below ``degraded_ncc``, are suspect until they are
        measured matching their key again."""
        opt = self.opt
        fell = (fall > opt.ncc_fall_factor) | (ncc_b < opt.degraded_ncc)
        self.suspect[valid] = fell[valid]
        _fold(self.n_level, valid, n)
        _fold(self.ncc_level, valid & ~fell, 1.0 - ncc_b)

    def anchor_evidence(self, stacks, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per body, the first frame's template against this frame at ``q`` (as
        :func:`_body_ncc`), for the bodies within ``anchor_rotation_deg`` of their
        first-frame orientation. Visibility comes from the last render (this frame's
        prediction; the previous pose with ``reference=False``): no render of its own."""
        a = self.anchor
        xpos, xmat = self.body.body_poses(q)
        near = _rotation_deg(xmat, self.anchor_rot) <= self.opt.anchor_rotation_deg
        near[0] = False  # the world body
        vis = self.visible(a, self._view[0]) & near[a.points.body]
        pc = self.camera.to_camera(a.points.world(xpos, xmat))
        uv = self.levels[0].project_camera(pc)
        ok = vis & inside(uv, self.camera.width, self.camera.height) & (pc[:, 2] > 0)
        e = sample(stacks[0], np.where(ok[:, None], uv, 0.0))[:, 0]
        return _body_ncc(a.values[0], e, a.points.body, ok, self.body.model.nbody)


#: weight of the newest frame in a body's running levels (about ten frames)
_LEVEL_RATE = 0.1


def _fold(level: np.ndarray, take: np.ndarray, value: np.ndarray) -> None:
    """Exponential running average, in place: ``level[take]`` moves ``_LEVEL_RATE`` of the
    way to ``value[take]`` (a NaN level starts at the value)."""
    old, new = level[take], value[take]
    level[take] = np.where(np.isnan(old), new, (1.0 - _LEVEL_RATE) * old + _LEVEL_RATE * new)


def _body_ncc(T, e, b, ok, nbody):
    """Per-body normalised cross-correlation of reference ``T`` and image ``e`` over the
    points ``ok`` of body ``b`` (gain/offset free): (points per body, bodies with enough
    points and texture in their reference, correlation or NaN)."""
    w = ok.astype(float)
    sw = np.bincount(b, weights=w, minlength=nbody)
    n = np.maximum(sw, 1e-30)
    mt = np.bincount(b, weights=w * T, minlength=nbody) / n
    me = np.bincount(b, weights=w * e, minlength=nbody) / n
    dt, de = T - mt[b], e - me[b]
    stt = np.bincount(b, weights=w * dt * dt, minlength=nbody)
    see = np.bincount(b, weights=w * de * de, minlength=nbody)
    ste = np.bincount(b, weights=w * dt * de, minlength=nbody)
    valid = (sw >= 20) & (stt / n > 0.02**2)
    ncc_b = np.where(valid, ste / np.sqrt(np.maximum(stt * see, 1e-30)), np.nan)
    return sw, valid, ncc_b


@dataclass
class _Rows:
    """One view's pixel rows at one iterate: the arguments of
    :func:`geotrack.rows.pixel_rows` (``args``, ``segments``), right-hand sides ``r``,
    weights ``rho`` and the sampled brightness ``e`` (N,). The normal equations are formed
    without the (N, n_dofs) matrix (:func:`geotrack.rows.pixel_normal_equations`); the
    matrix itself, :meth:`matrix`, only for the evidence at the end of a frame."""

    args: tuple
    segments: list | None
    r: np.ndarray
    rho: np.ndarray
    e: np.ndarray

    def normal_equations(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(AᵀρA, Aᵀρr, ‖diag(√ρ) A‖_F²)``."""
        return pixel_normal_equations(*self.args, self.r, self.rho, self.segments)

    def matrix(self) -> np.ndarray:
        """The rows A (N, n_dofs)."""
        return pixel_rows(*self.args, self.segments)


def _combined_normal_equations(rows) -> tuple[np.ndarray, np.ndarray, float]:
    """Normal equations ``(Σ AᵀρA, Σ Aᵀρr)`` of every view's pixel block (:class:`_Rows`)
    and the scale of the stacked block, ``s = ‖diag(√ρ) [A_1; A_2; …]‖_F = √(Σ s_v²)``
    (1 when it is 0)."""
    M = g = 0.0
    sq = 0.0
    for block in rows:
        M_v, g_v, sq_v = block.normal_equations()
        M, g, sq = M + M_v, g + g_v, sq + sq_v
    return M, g, float(np.sqrt(sq)) if sq > 0 else 1.0


class Tracker:
    """Track an articulated body frame by frame (a streaming form of :func:`track`).

    Parameters
    ----------
    camera : Camera, calibrated, of the frames' size; or a sequence of Cameras, one per
        view (several cameras: every :meth:`step` then takes a tuple of frames, one per
        camera in the same order; see docs/tracker.md)
    model : BodyModel, the body; only its tracked joints move
    q0 : ndarray of shape (nq,), the pose in the first frame
    constraints : sequence of SiteConstraint, sites of ``model`` on world loci
    options : TrackerOptions, default ``TrackerOptions()``
    contacts : ContactOptions, optional
        Contacts found automatically (``geotrack.contacts``): its sites become fixed
        points while the tracking says they rest on the ground.
    checks : sequence of SiteConstraint, optional
        Loci the sites are known to lie on that the solve does not enforce (their weights
        are not read; their ``active`` schedules are): every frame reports the largest
        distance of an active checked site from its locus
        (``FrameDiagnostics.check_distance_m``), and a frame past
        ``TrackerOptions.check_tolerance_m`` is DEGRADED (``off_locus``). With the
        constraints as checks, a gradient-only track says where it left them.

    The first :meth:`step` takes the first frame (its pose is ``q0``); every later call
    tracks the next frame. Memory does not grow with the number of frames. Close the
    tracker (or use it as a context manager) to free its OpenGL contexts.

    Examples
    --------
    >>> with geotrack.Tracker(camera, model, q0, constraints) as tracker:  # doctest: +SKIP
    ...     for frame in frames:
    ...         result = tracker.step(frame)
    """

    def __init__(
        self,
        camera: Camera | Sequence[Camera],
        model: BodyModel,
        q0,
        constraints: Sequence[SiteConstraint] = (),
        options: TrackerOptions | None = None,
        contacts: ContactOptions | None = None,
        checks: Sequence[SiteConstraint] = (),
    ):
        self.cameras = check_cameras(camera)
        self.camera = self.cameras[0]
        #: True when given a sequence of cameras: every step then takes a tuple of frames
        self.multiview = not isinstance(camera, Camera)
        self.body = check_model(model)
        options = TrackerOptions() if options is None else options
        if not isinstance(options, TrackerOptions):
            raise GeoTrackError(f"options must be TrackerOptions; got {type(options).__name__}")
        self.opt = options
        self.q0 = self.body.check_qpos(q0, "q0")
        self.constraints = check_constraints(constraints, self.body)
        self._now = self.constraints  # those active in the current frame
        self.checks = check_constraints(checks, self.body)
        #: ids of scheduled constraints held back because the solve failed in the frame
        #: they switched on (Tracker._suspend)
        self._suspended: set[int] = set()
        if contacts is not None and not isinstance(contacts, ContactOptions):
            raise GeoTrackError(
                f"contacts must be geotrack.ContactOptions or None; got {type(contacts).__name__}"
            )
        self.contacts = None if contacts is None else ContactDetector(contacts)
        if contacts is not None:
            self.body.site_ids(contacts.sites)
        self.n_levels = options.pyramid_levels or max(
            auto_pyramid_levels(c.width, c.height) for c in self.cameras
        )
        self.views = [_View(c, self.body, options, self.n_levels) for c in self.cameras]
        self.index = -1
        self._history: list[np.ndarray] = []  # the last two poses
        #: per coordinate, the share of the last estimate its rows determined (_sensitivity)
        self._seen = np.ones(self.body.n_dofs)
        #: the last change of pose is a motion (constant_velocity extrapolates it), and the
        #: constraints it was tracked under (Tracker._constraint_key)
        self._steady = True
        self._key: tuple = ((), ())
        self._logged: tuple[str, ...] = ()  # the issues last logged (a run is logged once)
        self._n_first = 0
        self._texture_first = float("nan")
        self._body_names = ["world", *self.body.body_names]
        limited = self.body.step_bounds(self.q0)
        self._limited = np.isfinite(limited[0]) | np.isfinite(limited[1])

    # -- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        for view in self.views:
            view.close()

    def __enter__(self) -> Tracker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- one frame -----------------------------------------------------------------------
    def step(self, frame) -> FrameResult:
        """Track one frame (the first call takes the first frame, at ``q0``); with several
        cameras ``frame`` is a tuple of frames, one per camera."""
        frames = check_view_frames(frame, self.cameras, self.multiview)
        start = time.perf_counter()
        self.index += 1
        self._set_constraints()
        stacks = [v.image_stacks(f) for v, f in zip(self.views, frames, strict=True)]
        if self.index == 0:
            return self._first(stacks, start)
        opt = self.opt
        q_prev = self._history[-1]
        q_pred = q_prev
        if opt.constant_velocity and len(self._history) >= 2 and self._steady:
            q_pred = self.body.integrate(q_prev, self._velocity())
        tpls, vis, used = [], [], []
        for view in self.views:
            tpl = view.template
            if not opt.reference:  # the previous frame at its estimated pose (the paper's E_t)
                tpl = view.finish(view.new_template(view.prev_stacks, q_prev))
                v = np.ones(len(tpl.points), bool)
            else:
                v = view.visible(tpl, q_pred)
            tpls.append(tpl)
            vis.append(v)
            used.append(view.finish(tpl.subset(v)) if not v.all() else tpl)
        joining = self._starting() + self._resume(q_pred)
        far = self._far_at_start(q_pred)
        fit = self._align(stacks, used, q_pred)
        if fit["issues"] and q_pred is not q_prev:
            # the extrapolated start asked for too much: start again from the last pose
            log.debug("frame %d: solved again from the last pose", self.index)
            q_pred = q_prev
            fit = self._align(stacks, used, q_pred)
        if fit["issues"] and joining:
            self._suspend(joining, q_pred)
            fit = self._align(stacks, used, q_pred)
        held_back = ("constraint_suspended",) if self._suspended else ()
        pulled = self._pulled_chains() if far else None
        if self.contacts is not None:
            fit = self._contacts(fit, stacks, used, q_pred)
        q = fit["q"]
        diag = FrameDiagnostics(
            iterations=fit["iterations"],
            residual=fit["residual"],
            n_points=fit["n_used"],
            constraint_distance_m=constraint_distance(self.body, q, self._now),
            check_distance_m=self._check_distance(q),
            status=FrameStatus.OK,
            seconds=0.0,
            issues=tuple(fit["issues"]) + far + held_back,
            ncc=fit["ncc"],
            ncc_min=fit["ncc_min"],
            ncc_min_body=fit["ncc_min_body"],
            ncc_fall=fit["ncc_fall"],
            ncc_fall_body=fit["ncc_fall_body"],
            anchor_ncc=fit.get("anchor_ncc", float("nan")),
            inlier_fraction=fit["inliers"],
            visible_fraction=fit["n_used"] / max(self._n_first, 1),
            texture=fit["texture"] / self._texture_first,
            image_pull_px=fit["pull_px"],
            image_pull_off_px=fit["pull_off_px"],
            image_pull_off_by_site=fit["pull_off_by_site"],
            active_limits=fit["active_limits"],
            sensitivity_m=fit["sensitivity"],
            site_sensitivity_m=fit["site_sensitivity"],
            check_sensitivity_m=fit["check_sensitivity"],
            deviation_m=fit["deviation"],
            site_deviation_m=fit["site_deviation"],
            noise=fit["noise"],
            contacts=self.contacts.in_contact if self.contacts is not None else (),
            unseen=self._unseen(fit.get("seen")),
            unconfirmed=fit["unconfirmed"],
        )
        issues = frame_issues(diag, opt)
        status = frame_status(issues)
        if status is not FrameStatus.LOST:
            for view, level, doubt in zip(self.views, fit["levels"], fit["doubt"], strict=True):
                view.update_level(*level)
                view.doubt = doubt.copy()
        rekeyed = []
        if opt.reference:
            healthy = status is not FrameStatus.LOST  # DEGRADED frames may re-key
            for k, view in enumerate(self.views):
                tpl = tpls[k]
                if opt.template_refresh and status is FrameStatus.OK:
                    tpl = view.refresh(tpl, stacks[k], q)
                bodies = view.due(tpl, vis[k], q, q_pred, fit["mismatch"][k]) if healthy else None
                if bodies is not None and pulled is not None:
                    bodies = bodies | pulled
                if bodies is not None and bodies.any():
                    tpl = view.rekey(tpl, stacks[k], q, q_pred, bodies)
                    # a key taken while the body is suspect (its correlation fell, and it
                    # has not been seen matching its key since) may hold a wrong pose: in
                    # doubt until the first frame confirms it
                    view.doubt |= bodies & view.suspect
                    rekeyed += [self._body_names[b] for b in np.flatnonzero(bodies)]
                view.template = tpl
        for view, st in zip(self.views, stacks, strict=True):
            view.prev2_stacks = view.prev_stacks
            view.prev_stacks = st
        # this frame's change of pose is a motion to extrapolate only when it was tracked
        # under the constraints of the frame before (a constraint that switches on or off
        # moves the pose at once, and that jump is no velocity)
        key = self._constraint_key()
        self._steady = status is not FrameStatus.LOST and key == self._key
        self._key = key
        self._push(q)
        self._seen = fit.get("seen", np.zeros(self.body.n_dofs))  # a failed solve saw nothing
        self._logged = log_status(self.index, status, issues, self._logged)
        diag = dataclasses.replace(
            diag,
            status=status,
            issues=issues,
            rekeyed=tuple(dict.fromkeys(rekeyed)),
            seconds=time.perf_counter() - start,
        )
        return FrameResult(self.index, q.copy(), diag)

    def _far_at_start(self, q_pred) -> tuple[str, ...]:
        """``("constraint_far_at_start",)`` (and a warning) when a scheduled constraint
        switches on in this frame with its site farther than :data:`FAR_AT_START_M` from
        its locus at the prediction (a foot lost during its swing, then told where it
        lands: the frame may diverge)."""
        t = self.index
        starting = self._starting()
        if not starting:
            return ()
        dist = constraint_distance(self.body, q_pred, starting)
        if not dist > FAR_AT_START_M:
            return ()
        log.warning(
            "frame %d: a constraint switches on %.0f mm from its tracked site (%s); the "
            "frame may diverge",
            t,
            1000 * dist,
            ", ".join(sorted({c.site for c in starting})),
        )
        return ("constraint_far_at_start",)

    def _pulled_chains(self) -> np.ndarray | None:
        """(nbody,) bool, or None: in a frame flagged ``constraint_far_at_start``, the bodies
        from the site of each constraint switched on (and applied) up to the root body, to
        be re-keyed after the frame. Their key frames were taken where the site was lost (a
        foot in its swing): once the constraint has put it back, that reference no longer
        matches the image."""
        cons = self._starting()  # those applied (the held-back ones are not in _now)
        if not cons:
            return None
        mask = np.zeros(self.body.model.nbody, bool)
        for b in self.body.model.site_bodyid[self.body.site_ids([c.site for c in cons])]:
            mask[self._chain(int(b))] = True
        return mask & self.body.moving_bodies

    def _starting(self) -> list:
        """The scheduled constraints that switch on in this frame."""
        t = self.index
        return [c for c in self._now if c.active is not None and t > 0 and not c.active[t - 1]]

    def _suspend(self, joining, q_pred) -> None:
        """The solve failed in a frame where the scheduled constraints ``joining`` switch on
        (or rejoin): hold them back, so that the frame is solved again without them (a foot
        lost in its swing, then told where it lands, asks for more motion than a frame
        allows). They rejoin when their site is within :data:`FAR_AT_START_M` of its locus
        at a frame's prediction (:meth:`_resume`), and are held back again if that fails."""
        self._suspended |= {id(c) for c in joining}
        self._set_constraints()
        log.warning(
            "frame %d: the solve failed with a constraint switching on %.0f mm from its site "
            "(%s); held back until the site comes within %.0f mm",
            self.index,
            1000 * constraint_distance(self.body, q_pred, joining),
            ", ".join(sorted({c.site for c in joining})),
            1000 * FAR_AT_START_M,
        )

    def _resume(self, q_pred) -> list:
        """Suspended constraints whose site is back within :data:`FAR_AT_START_M` at the
        prediction rejoin (returned); a suspension ends with the constraint's active
        period."""
        if not self._suspended:
            return []
        active = active_constraints(self.constraints, self.index)
        self._suspended &= {id(c) for c in active}
        back = [
            c
            for c in active
            if id(c) in self._suspended
            and constraint_distance(self.body, q_pred, [c]) <= FAR_AT_START_M
        ]
        self._suspended -= {id(c) for c in back}
        self._set_constraints()
        return back

    def _set_constraints(self) -> None:
        """This frame's constraints: the scheduled ones active now (less the suspended
        ones), and the contacts."""
        now = active_constraints(self.constraints, self.index)
        self._now = tuple(c for c in now if id(c) not in self._suspended)
        if self.contacts is not None:
            self._now += self.contacts.constraints()

    def _contacts(self, fit: dict, stacks, tpls, q_pred) -> dict:
        """Lift-offs (solved without a body's contacts, the image lifts it off the ground:
        release them), then touch-downs at the final pose (solve again with them), then
        the touch-down hypotheses (solved with them, kept if the image agrees)."""
        if fit["issues"]:  # a failed solve says nothing about the contacts
            return fit
        gains = self._gains()  # every solve of this frame starts from the same gains
        det = self.contacts
        o = det.opt

        def again():
            self._set_gains(gains)
            self._set_constraints()
            out = self._align(stacks, tpls, q_pred)
            out["gains"] = self._gains()
            return out

        def use(f):  # the solve that stands, with the gains it fitted
            self._set_gains(f["gains"])

        fit["gains"] = self._gains()
        site_body = self.body.model.site_bodyid
        held = det.in_contact
        bodies = site_body[self.body.site_ids(held)] if held else []
        for b in dict.fromkeys(int(x) for x in bodies):  # each body in contact: a foot
            mine = [s for s, x in zip(held, bodies, strict=True) if int(x) == b]
            saved = {s: det.points.pop(s) for s in mine}
            free = again()  # the frame without this body's contacts
            det.points.update(saved)
            pos = self.body.site_positions(free["q"], mine)
            if not free["issues"] and det.lifted(self.index, dict(zip(mine, pos, strict=True))):
                fit = again() if set(det.in_contact) & set(mine) else free
        use(fit)
        self._set_constraints()
        if det.update(self.index, self.body.site_positions(fit["q"], det.sites)):
            fit = again()
        cand = det.candidates  # slow, not low enough: the image decides, one body at a time
        if cand:
            cb = site_body[self.body.site_ids(list(cand))]
            for b in dict.fromkeys(int(x) for x in cb):
                mine = {s: p for (s, p), x in zip(cand.items(), cb, strict=True) if int(x) == b}
                det.points.update(mine)
                hyp = again()  # the frame with them fixed on the ground below
                ratio = float("nan")
                without = self._leg_residual(fit, b)
                if not hyp["issues"] and without > 0:
                    ratio = self._leg_residual(hyp, b) / without
                log.debug(
                    "frame %d: body %d with/without contact residual %.4f", self.index, b, ratio
                )
                if ratio <= o.on_residual_ratio:
                    fit = hyp
                    for s in mine:
                        log.info(
                            "frame %d: %s touches down (image test %.3f)", self.index, s, ratio
                        )
                else:
                    for s in mine:
                        del det.points[s]
            use(fit)
            self._set_constraints()
        return fit

    def _gains(self) -> list:
        """Every view's brightness gains and offsets (copies), per level."""
        return [(list(v.gain), list(v.offset)) for v in self.views]

    def _set_gains(self, gains) -> None:
        for view, (g, o) in zip(self.views, gains, strict=True):
            view.gain, view.offset = list(g), list(o)

    def _chain(self, body: int) -> list[int]:
        """``body`` and its ancestors below the root body (a foot, its shank and thigh)."""
        parent = self.body.model.body_parentid
        chain = []
        while body != 0 and parent[body] != 0:
            chain.append(body)
            body = int(parent[body])
        return chain

    def _leg_residual(self, fit: dict, body: int) -> float:
        """RMS image residual over the points of :meth:`_chain` (``body``)."""
        chain = self._chain(body)
        n = float(np.sum(fit["body_n"][chain]))
        return float(np.sqrt(np.sum(fit["body_sq"][chain]) / n)) if n > 0 else float("nan")

    def _check_distance(self, q) -> float:
        """``FrameDiagnostics.check_distance_m`` of pose ``q`` in the current frame."""
        return constraint_distance(self.body, q, active_constraints(self.checks, self.index))

    def _constraint_key(self) -> tuple:
        """Which constraints hold in this frame: the scheduled ones (by identity) and the
        contacts (by site)."""
        scheduled = tuple(id(c) for c in self._now if any(c is d for d in self.constraints))
        return scheduled, self.contacts.in_contact if self.contacts is not None else ()

    def _push(self, q) -> None:
        self._history = [*self._history[-1:], np.array(q)]

    def _unseen(self, seen) -> tuple[str, ...]:
        """Joints with a coordinate the rows determined less than ``unseen_share`` of (all,
        when the solve failed)."""
        weak = np.ones(self.body.n_dofs, bool) if seen is None else seen < self.opt.unseen_share
        joints = dict.fromkeys(self._dof_joints[weak])
        return tuple(self.body.joint_names[j] for j in joints)

    def _velocity(self) -> np.ndarray:
        """The last change of pose, times ``unseen_velocity`` in the coordinates the last
        frame's rows did not see."""
        v = self.body.difference(self._history[-1], self._history[-2])
        unseen = self._seen < self.opt.unseen_share
        return np.where(unseen, self.opt.unseen_velocity * v, v)

    def _first(self, stacks, start) -> FrameResult:
        q = self.body.clip(self.q0)
        several = len(self.views) > 1
        grads = []
        for k, view in enumerate(self.views):
            which = f"camera {k} of {len(self.views)}" if several else "the camera"
            view.choose_resolution(q)
            tpl = view.finish(view.new_template(stacks[k], q))
            if len(tpl.points) == 0:
                raise GeoTrackError(
                    f"q0: the body model covers no pixels of {which} at the first pose; check "
                    "that camera and q0 belong to the frames (same world frame, body in view)"
                )
            s = sample(stacks[k][0], view.project(q, tpl.points, 0))
            grad = np.hypot(s[:, 1], s[:, 2])
            if not float(np.mean(grad)) > 1e-4:
                frame = f"the first frame of {which}" if several else "the first frame"
                raise GeoTrackError(
                    f"{frame} has no image gradient on the model (a blank or flat frame): "
                    "nothing to track; check the frames and q0"
                )
            grads.append(grad)
            view.template = tpl
            view.anchor = tpl
            view.n_first = len(tpl.points)
            _, xmat = self.body.body_poses(q)
            view.key_rot[:] = xmat
            view.anchor_rot = xmat.copy()
            view.prev_stacks = stacks[k]
            view.prev2_stacks = None
        self._texture_first = float(np.mean(np.concatenate(grads)))
        self._n_first = sum(view.n_first for view in self.views)
        self._push(q)
        if self.contacts is not None:
            self.contacts.update(0, self.body.site_positions(q, self.contacts.sites))
            self._set_constraints()
        self._key = self._constraint_key()
        dist = constraint_distance(self.body, q, self._now)
        issues = ()
        if self._now and dist > FAR_AT_START_M:
            issues = ("constraint_far_at_q0",)
            log.warning(
                "q0: a constrained site is %.0f mm from its locus at the first pose; the "
                "constraint will pull it there: check the site name and the locus",
                1000 * dist,
            )
        checked = self._check_distance(q)
        if checked > self.opt.check_tolerance_m:  # q0 itself is off a known locus
            issues += ("off_locus",)
            log.warning(
                "q0: a checked site is %.0f mm from its locus at the first pose: check the "
                "site name, the locus and q0",
                1000 * checked,
            )
        diag = FrameDiagnostics(
            iterations=0,
            residual=0.0,
            n_points=self._n_first,
            constraint_distance_m=dist,
            check_distance_m=checked,
            status=frame_status(issues),
            seconds=time.perf_counter() - start,
            issues=issues,
            ncc=1.0,
            ncc_min=1.0,
            inlier_fraction=1.0,
            visible_fraction=1.0,
            texture=1.0,
            contacts=self.contacts.in_contact if self.contacts is not None else (),
        )
        return FrameResult(0, q.copy(), diag)

    def _align(self, stacks, tpls: list, q_pred: np.ndarray) -> dict:
        """Gauss–Newton alignment of the frame (one per view) to the templates ``tpls``
        from ``q_pred`` (eq. 9 per step, every view's pixel rows stacked), then the frame's
        evidence at the final pose."""
        opt = self.opt
        body = self.body
        q = q_pred.copy()
        iterations = 0
        nbody = body.model.nbody
        views = self.views
        gains = [[] for _ in views]  # per view, per level coarse to fine: (gain, offset)
        M_pix = None
        active = np.zeros(body.n_dofs, bool)
        use_bounds = opt.bounded_solve and self._limited.any()
        for level in reversed(range(self.n_levels)):
            chosen = []
            for tpl in tpls:
                idx = tpl.levels[level] if level < len(tpl.levels) else None
                pts = tpl.points if idx is None else tpl.points.subset(idx)
                tval = tpl.values[level] if idx is None else tpl.values[level][idx]
                chosen.append((pts, tval))
            for _ in range(opt.iterations):
                kin = body.body_jacobians(q)
                jacp = kin[2]
                rows = [
                    view.rows(st, level, pts, tval, kin)
                    for view, st, (pts, tval) in zip(views, stacks, chosen, strict=True)
                ]
                C, c, w = constraint_rows(body, q, self._now)
                M_pix, g_pix, scale = _combined_normal_equations(rows)
                M, g, mu = stack_constraints(M_pix, g_pix, scale, C, c, w, damping=opt.damping)
                if use_bounds:
                    lo, hi = body.step_bounds(q)
                    dq = bounded_solve(M, g, lo, hi)
                    active = (dq <= lo + 1e-12) | (dq >= hi - 1e-12)
                else:
                    dq = bounded_solve(M, g)
                iterations += 1
                if not np.all(np.isfinite(dq)):
                    return self._failed(q_pred, iterations, "non_finite")
                big = np.max(np.abs(dq)) if len(dq) else 0.0
                if big > opt.max_step:
                    dq = dq * (opt.max_step / big)
                q = body.integrate(q, dq)
                if big < opt.step_tolerance:
                    break
            if opt.brightness_gain_offset:
                for k, (block, (pts, tval)) in enumerate(zip(rows, chosen, strict=True)):
                    if len(block.e):
                        gains[k].append(_fit_gain_offset(block.e, tval, pts.body, block.rho, nbody))
        if np.max(np.abs(body.difference(q, q_pred)), initial=0.0) > opt.max_frame_motion:
            return self._failed(q_pred, iterations, "diverged")
        for view, fitted in zip(views, gains, strict=True):
            if len(fitted) == self.n_levels:
                view.gain = [g for g, _ in reversed(fitted)]
                view.offset = [o for _, o in reversed(fitted)]
        A_last = [block.matrix() for block in rows]
        out = self._evidence(stacks, tpls, q, M_pix, mu, A_last)
        rho_last = [block.rho for block in rows]
        noise = [
            view.background_noise(st) if opt.noise_from_background else math.nan
            for view, st in zip(views, stacks, strict=True)
        ]
        out.update(self._sensitivity(q, M, mu, A_last, rho_last, jacp, out["sigma_r"], noise))
        names = [self.body.joint_names[j] for j in self._dof_joints[active]]
        out.update(q=q, iterations=iterations, issues=[], active_limits=tuple(names))
        return out

    @property
    def _dof_joints(self) -> np.ndarray:
        m = self.body.model
        return np.asarray(m.dof_jntid)[self.body.dof_indices]

    def _failed(self, q_pred, iterations, issue) -> dict:
        nbody = self.body.model.nbody
        return dict(
            q=q_pred,
            iterations=iterations,
            issues=[issue],
            residual=float("nan"),
            n_used=0,
            ncc=float("nan"),
            ncc_min=float("nan"),
            ncc_min_body="",
            ncc_fall=float("nan"),
            ncc_fall_body="",
            inliers=float("nan"),
            texture=float("nan"),
            pull_px=float("nan"),
            pull_off_px=float("nan"),
            pull_off_by_site=(),
            active_limits=(),
            mismatch=[np.zeros(nbody, bool) for _ in self.views],
            levels=[(np.zeros(nbody, bool),) + (np.full(nbody, np.nan),) * 3] * len(self.views),
            doubt=[view.doubt for view in self.views],
            unconfirmed=(),
            sensitivity=float("nan"),
            site_sensitivity=float("nan"),
            check_sensitivity=float("nan"),
            deviation=float("nan"),
            site_deviation=float("nan"),
            noise=float("nan"),
        )

    def _evidence(self, stacks, tpls: list, q, M_pix, mu, A_last) -> dict:
        """What the finest level says about the final pose: residual, inliers, per-body
        correlation with the reference, texture, and the image's pull on the constraints.
        Several views: pooled over every view's points (the residual and texture over all
        points; the correlation point-weighted over every (view, body), the worst of them
        for ``ncc_min``; the pull the largest in any view)."""
        nbody = self.body.model.nbody
        views = zip(self.views, stacks, tpls, strict=True)
        parts = [view.evidence(st, tpl, q) for view, st, tpl in views]
        n_used = sum(p["n_used"] for p in parts)
        sq = sum(p["sq"] for p in parts)
        residual = float(np.sqrt(sq / n_used)) if n_used else float("nan")
        inl = np.concatenate([p["rho"][p["ok"]] >= 1.0 for p in parts])
        inliers = float(np.mean(inl)) if n_used else float("nan")
        grad = np.concatenate([p["grad"] for p in parts])
        texture = float(np.mean(grad)) if n_used else 0.0
        valid = np.concatenate([p["valid"] for p in parts])
        sw = np.concatenate([p["sw"] for p in parts])
        ncc_b = np.concatenate([p["ncc_b"] for p in parts])
        fall = np.concatenate([p["fall"] for p in parts])
        if valid.any():
            ncc = float(np.sum(ncc_b[valid] * sw[valid]) / np.sum(sw[valid]))
            worst = int(np.nanargmin(ncc_b))
            ncc_min, ncc_min_body = float(ncc_b[worst]), self._body_names[worst % nbody]
        else:
            ncc, ncc_min, ncc_min_body = float("nan"), float("nan"), ""
        if np.isfinite(fall).any():
            worst = int(np.nanargmax(fall))
            ncc_fall, ncc_fall_body = float(fall[worst]), self._body_names[worst % nbody]
        else:
            ncc_fall, ncc_fall_body = float("nan"), ""
        av = np.concatenate([p["anchor_valid"] for p in parts])
        asw = np.concatenate([p["anchor_sw"] for p in parts])
        anc = np.concatenate([p["anchor_ncc_b"] for p in parts])
        anchor_ncc = float(np.sum(anc[av] * asw[av]) / np.sum(asw[av])) if av.any() else math.nan
        pull, pull_off, by_site = np.nan, np.nan, ()
        if self._now:
            weighted_r = [p["rho"] * p["r"] for p in parts]
            pull, pull_off, by_site = self._image_pull(q, M_pix, mu, A_last, weighted_r)
        return dict(
            sigma_r=[p["sigma_r"] for p in parts],
            residual=residual,
            body_sq=sum(p["sq_b"] for p in parts),
            body_n=sum(p["sw"] for p in parts),
            n_used=n_used,
            inliers=inliers,
            texture=texture,
            ncc=ncc if n_used else 0.0,
            ncc_min=ncc_min,
            ncc_min_body=ncc_min_body,
            ncc_fall=ncc_fall,
            ncc_fall_body=ncc_fall_body,
            levels=[(p["valid"], p["ncc_b"], p["fall"], p["sw"]) for p in parts],
            doubt=[p["doubt"] for p in parts],
            # a body in doubt counts while it is seen: hidden, nothing could confirm it
            unconfirmed=tuple(
                self._body_names[b]
                for b in np.flatnonzero(np.any([p["doubt"] & p["valid"] for p in parts], 0))
            ),
            anchor_ncc=anchor_ncc,
            mismatch=[p["mismatch"] for p in parts],
            pull_px=pull,
            pull_off_px=pull_off,
            pull_off_by_site=by_site,
        )

    def _sensitivity(self, q, M, mu, A, rho, jacp, sigma_r, noise) -> dict:
        """How far the residual left at the final pose could move the solution: for a
        point with Jacobian J the last step is ``J M⁻¹ Aᵀ ρ r``, and over every residual
        field with ``|r_i| ≤ σ`` (σ the robust residual scale) its largest value along an
        axis is ``σ Σ_i |(J M⁻¹ Aᵀ ρ)_i|``; the norm over the three axes, metres. Unlike a
        standard deviation (residuals independent, shrinking with 1/√N) this bounds a
        coherent residual — shading, resampling, a slightly wrong model — the kind that
        biases a direct alignment. Body origins (mean over moving bodies), constrained
        sites and checked sites (largest). Beside it, that standard deviation,
        ``σ ‖(J M⁻¹ Aᵀ ρ)‖₂`` per axis (``deviation``, ``site_deviation``; evidence only).

        With a noise estimate σ_n (``noise``, :meth:`_View.background_noise`) the residual's
        scale is split: the coherent part ``σ_c = √(σ² − σ_n²)`` (at least
        ``√(1 − _NOISE_MAX_SHARE) σ``) keeps the worst-case sum, the noise counts as
        ``_NOISE_SIGMAS`` of its standard deviation ``σ_n ‖(J M⁻¹ Aᵀ ρ)‖₂``; an estimate
        above ``_NOISE_MAX_RATIO σ`` (a background that moved) or NaN is not used.
        ``A``, ``rho``, ``sigma_r``, ``noise``: per view (each view's rows with its own σ;
        a view without points is left out)."""
        try:
            factor = scipy.linalg.cho_factor(M)
        except (np.linalg.LinAlgError, ValueError):
            nan = float("nan")
            return dict(
                sensitivity=nan,
                site_sensitivity=nan,
                check_sensitivity=nan,
                deviation=nan,
                site_deviation=nan,
                seen=np.zeros(len(M)),
                noise=nan,
            )
        blocks = [
            (s, _noise_split(s, n), A_v * rho_v[:, None])
            for s, n, A_v, rho_v in zip(sigma_r, noise, A, rho, strict=True)
        ]
        with_points = [b for b in blocks if not math.isnan(b[0])]
        blocks = with_points or blocks

        def bound(J):  # (k, 3, n) -> (k,) bound, (k,) standard deviation
            X = scipy.linalg.cho_solve(factor, J.reshape(-1, J.shape[2]).T)  # (n, 3k)
            W = [(s, split, Aw @ X) for s, split, Aw in blocks]
            coherent = sum(c * np.abs(w).sum(axis=0) for _, (c, _), w in W)
            noisy = np.sqrt(sum(n * n * (w * w).sum(axis=0) for _, (_, n), w in W))
            var_axis = sum(s * s * (w * w).sum(axis=0) for s, _, w in W)
            per_axis = coherent + _NOISE_SIGMAS * noisy
            return (
                np.linalg.norm(per_axis.reshape(len(J), 3), axis=1),
                np.sqrt(var_axis.reshape(len(J), 3).sum(axis=1)),
            )

        nan = float("nan")
        moving = np.flatnonzero(self.body.moving_bodies)
        body = body_sd = nan
        if len(moving):
            body, body_sd = (float(np.mean(v)) for v in bound(jacp[moving]))
        site = site_sd = nan
        if self._now:
            _, jac = self.body.site_jacobians(q, [c.site for c in self._now])
            site, site_sd = (float(np.max(v)) for v in bound(jac))
        check = nan
        checked = active_constraints(self.checks, self.index)
        if checked:
            _, jac = self.body.site_jacobians(q, [c.site for c in checked])
            check = float(np.max(bound(jac)[0]))
        # per coordinate, the share of it the rows (not the damping) determined:
        # 1 − μ (M⁻¹)_ii, 0 where no row sees it (FrameDiagnostics.unseen; unseen_velocity)
        inv_diag = np.diag(scipy.linalg.cho_solve(factor, np.eye(len(M))))
        share = np.clip(1.0 - mu * inv_diag, 0.0, 1.0)
        return dict(
            sensitivity=body,
            site_sensitivity=site,
            check_sensitivity=check,
            deviation=body_sd,
            site_deviation=site_sd,
            seen=share,
            noise=max(
                (n for s, n in zip(sigma_r, noise, strict=True) if _noise_split(s, n)[1]),
                default=nan,
            ),
        )

    def _image_pull(self, q, M_pix, mu, A_last, weighted_r) -> tuple[float, float, tuple]:
        """Pixels a constrained site would move if the image alone took one more
        Gauss–Newton step from the final pose (the rows of the last linearisation), and the
        part of that move off the site's constraints (its projection onto the span of the
        site's constraint normals); each the largest over the sites and views, and the
        latter per site (``(site, px)`` pairs, the largest over the views)."""
        nan = (float("nan"), float("nan"), ())
        if M_pix is None or any(len(A) != len(r) for A, r in zip(A_last, weighted_r, strict=True)):
            return nan
        g = sum(A.T @ r for A, r in zip(A_last, weighted_r, strict=True))
        try:
            dq = scipy.linalg.cho_solve(scipy.linalg.cho_factor(M_pix + mu * np.eye(len(g))), g)
        except (np.linalg.LinAlgError, ValueError):
            return nan
        sites = list(dict.fromkeys(c.site for c in self._now))
        p, jac = self.body.site_jacobians(q, sites)
        move = jac @ dq
        normals: dict[str, list] = {s: [] for s in sites}  # every row holding each site
        for c in self._now:
            normals[c.site].append(c.surface.linear_rows(p[sites.index(c.site)][None])[0][0])
        off = np.empty_like(move)
        for i, site in enumerate(sites):
            basis = scipy.linalg.orth(np.concatenate(normals[site]).T)  # (3, r), orthonormal
            off[i] = basis @ (basis.T @ move[i])
        pulls, pulls_off = [], []  # per view: (n_sites,)
        for cam in self.cameras:
            uv = cam.project_camera(cam.to_camera(p))
            for v, out in ((move, pulls), (off, pulls_off)):
                du = cam.project_camera(cam.to_camera(p + v)) - uv
                out.append(np.linalg.norm(du, axis=1))
        per_site = np.max(pulls_off, axis=0)
        by_site = tuple((s, float(v)) for s, v in zip(sites, per_site, strict=True))
        return float(np.max(pulls)), float(np.max(per_site)), by_site


def _noise_split(sigma: float, noise: float) -> tuple[float, float]:
    """(coherent scale, noise scale) of a residual of robust scale ``sigma`` with the
    noise estimate ``noise`` (:meth:`Tracker._sensitivity`); ``(sigma, 0)`` when the
    estimate is NaN or above ``_NOISE_MAX_RATIO sigma``."""
    if not (noise > 0) or not (noise <= _NOISE_MAX_RATIO * sigma):
        return sigma, 0.0
    noise = min(noise, math.sqrt(_NOISE_MAX_SHARE) * sigma)
    return math.sqrt(sigma * sigma - noise * noise), noise


def _white_noise_scale(d1: np.ndarray, d2: np.ndarray) -> float:
    """The robust scale (1.4826 · median |d1|) of the white noise in two successive changes
    of the same background pixels, ``d1`` = E_t − E_{t−1} and ``d2`` = E_{t−1} − E_{t−2}, over
    the pixels that did not move; 0 when nothing changed; NaN when the changes do not look
    like white noise on a still background.

    Pixels that change by more than ``_NOISE_TRIM`` scales in either change moved (a door
    swinging behind the model, a passer-by) and are left out, twice, the scale taken again
    from the rest; they must be less than ``_NOISE_MAX_MOVERS`` of the pixels. White noise
    then gives each change a mean of 0 and two successive changes a correlation of −1/2
    (they share E_{t−1} with opposite signs). A slow pan or drift makes them alike
    (correlation towards +1) and a flicker shifts the mean: refused beyond
    ``_NOISE_MAX_MEAN`` scales or ``_NOISE_CORRELATION_TOL`` from −1/2."""
    scale = _robust_scale(np.abs(d1), 0.0)
    if not scale > 0:
        return 0.0
    for _ in range(2):
        still = (np.abs(d1) <= _NOISE_TRIM * scale) & (np.abs(d2) <= _NOISE_TRIM * scale)
        if still.sum() < max(_NOISE_MIN_PIXELS, (1.0 - _NOISE_MAX_MOVERS) * len(d1)):
            return float("nan")
        scale = _robust_scale(np.abs(d1[still]), 0.0)
        if not scale > 0:
            return 0.0
    a, b = d1[still], d2[still]
    if abs(float(np.mean(a, dtype=np.float64))) > _NOISE_MAX_MEAN * scale:
        return float("nan")
    # the correlation from robust scales: var(a ± b) = var a + var b ± 2 cov, so
    # (S₊² − S₋²) / (S₊² + S₋²) is cov / var for equal variances (a few pixels that moved
    # less than the trim shift the medians by their share only)
    plus = _robust_scale(np.abs(a + b), 0.0) ** 2
    minus = _robust_scale(np.abs(a - b), 0.0) ** 2
    if not plus + minus > 0:
        return float("nan")
    corr = (plus - minus) / (plus + minus)
    return scale if abs(corr + 0.5) <= _NOISE_CORRELATION_TOL else float("nan")


def _robust_scale(a: np.ndarray, floor: float) -> float:
    """σ = 1.4826 · median |r| of the absolute residuals ``a``, at least ``floor``."""
    return max(1.4826 * float(_median(a)), floor)


def _huber_weights(r: np.ndarray, k: float, floor: float) -> np.ndarray:
    """IRLS weights ``min(1, kσ/|r|)`` with σ the robust scale (:func:`_robust_scale`)."""
    if len(r) == 0:
        return np.ones(0)
    a = np.abs(r)
    sigma = _robust_scale(a, floor)
    if sigma <= 0:
        return np.ones(len(r))
    return np.where(a <= k * sigma, 1.0, k * sigma / np.maximum(a, 1e-30))


def _median(a: np.ndarray) -> float:
    """``np.median`` of a non-empty 1-D float array (the same value, NaN when it holds a
    NaN, without the overhead of the general function)."""
    n = len(a)
    k = n // 2
    if np.isnan(a).any():
        return np.float64(np.nan)
    p = np.partition(a, k)  # one kth: several cost five times as much
    return p[k] if n % 2 else (p[:k].max() + p[k]) / 2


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
    camera: Camera | Sequence[Camera],
    model: BodyModel,
    q0,
    *,
    constraints: Sequence[SiteConstraint] = (),
    options: TrackerOptions | None = None,
    callback: Callable[[int], None] | None = None,
    contacts: ContactOptions | None = None,
    checks: Sequence[SiteConstraint] = (),
) -> TrackResult:
    """Track an articulated body through a video with geometric constraints (eq. 9).

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3) or (T, H, W), uint8 or float brightness in
        [0, 1]; or any iterable of such frames (a video reader), which is not held in memory.
        With several cameras: a sequence of such clips, one per camera, all of T frames
    camera : Camera, calibrated, of size W x H; or a sequence of Cameras, one per clip of
        ``frames`` (every view's pixel rows are stacked in eq. 9; docs/tracker.md)
    model : BodyModel, the body; only its tracked joints move
    q0 : ndarray of shape (nq,), the pose in frame 0
    constraints : sequence of SiteConstraint, sites of ``model`` on world loci
    options : TrackerOptions, default ``TrackerOptions()``
    callback : callable, called with each frame index after that frame is done
    contacts : ContactOptions, optional, contacts found automatically (``geotrack.contacts``)
    checks : sequence of SiteConstraint, known loci checked every frame, not enforced
        (:class:`Tracker`)

    Returns
    -------
    TrackResult
    """
    check_cameras(camera)
    tracker = Tracker(camera, model, q0, constraints, options, contacts, checks)
    return drive(tracker, frames, callback)


def drive(tracker, frames, callback: Callable[[int], None] | None = None) -> TrackResult:
    """The per-frame driver every tracker shares: feed ``frames`` (an array or any iterable
    of frames; for a tracker of several cameras a sequence of such clips, one per camera)
    to ``tracker.step`` one by one, collect poses and diagnostics, close the tracker (also
    on error) and return the :class:`TrackResult`."""
    with tracker:
        if getattr(tracker, "multiview", False):
            frames = view_frames(frames, tracker.cameras)
        elif isinstance(frames, np.ndarray | list | tuple):
            frames = check_frames(frames, tracker.camera)
        qs, diags = [], []
        for frame in frames:
            result = tracker.step(frame)
            qs.append(result.qpos)
            diags.append(result.diagnostics)
            if callback is not None:
                callback(result.index)
    if not qs:
        raise GeoTrackError("frames must hold at least one frame; got 0")
    return track_result(np.stack(qs), diags)
