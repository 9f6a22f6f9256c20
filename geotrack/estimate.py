"""Estimating a constraint surface during tracking (paper, section 3).

Both methods start from a surface that contains the constrained point's trajectory — fitted
to the site positions of a few key-frame poses, or to the trajectory of a gradient-only
tracking run — and then track the sequence with the surface as constraint (eq. 9) again and
again, changing the surface between runs. They differ in how the surface is changed and how
the returned one is chosen (``EstimateOptions.method`` and ``criterion``):

``method="joint"`` (default, :mod:`geotrack.joint_estimate`)
    The poses of all frames and the surface parameters are one least-squares problem:
    image residual of the eq. (4) rows plus the constraint as soft rows on the shared
    parameters. Each run gives the exact gradient of that objective in the surface
    parameters and, with the pose blocks eliminated (Schur complement), its Gauss–Newton
    curvature. Each run takes the Gauss–Newton step (at most ``max_step_m``; lengthened
    along a direction two runs agree on by their secant, ``secant_max``), until the
    step is below ``tol_m`` (``line_search=True``: the step length along each Newton
    direction is chosen by the photometric residual instead, the earlier default).
    Measured on the door's dev seeds 0–9 (640x480, one camera): plain steps take the
    hinge axis to 3.1 mm off (median; at most 9.8 mm), the photometric line search left
    it 24 mm off (1.1–65 mm) — the photometric residual is biased, not only flat: on seed
    9 the circle 22 mm off scored 8 % below one 4 mm off.
``method="alternation"`` (the paper's)
    Fit a new surface to the site's new trajectory, track again, for as long as the
    trajectory-to-surface distance keeps decreasing (sec. 3, step 3). This is coordinate
    descent on the same objective with the poses held while the surface moves, so every
    step is too short where the image hardly sees the site (depth): on the door, seed 7,
    the hinge went from 81 to 63 mm off over ten rounds, still "improving". And the distance
    is a poor judge: a trajectory pulled onto a wrong surface lies on it, so the distance
    keeps falling while the surface slides along a poorly determined direction.

Criteria (which run's surface is returned)
    ``"newton"`` (default): the run with the smallest Newton step of the joint problem, the
    one nearest its stationary point, or, when the runs end at ``max_rounds`` still moving,
    the last accepted run (the alternation has no Newton steps and falls back to
    ``"photometric"``). Dev seeds as above, among the same plain-step runs: the median
    hinge error is the same (3.1 mm either way), the worst is not (9.8 mm against 21.7;
    axis ≤ 10 mm on 10 of 10 seeds against 8).
    ``"photometric"``: the lowest photometric residual of the constrained run, the
    mean over frames of ``FrameDiagnostics.residual²`` (LOST frames count with the largest
    value of the run) — a wrong surface makes the image disagree with the pose. Measured on
    the door at 640x480, seed 7, over circles through the known first hand position: the
    residual is lowest at the true circle, 4.5 % above it 20 mm inside, 47 % 20 mm outside
    (the photometric tie, 0.5 %, is what it cannot resolve). ``"distance"``: the
    smallest mean trajectory-to-surface distance (the paper's; the alternation's stopping
    rule either way).

The first pose is known, so frame 0's site positions lie on the surface: the start fits
count them as much as the whole trajectory, and the joint method holds them on the surface
exactly (``EstimateOptions.anchor``).

Uncertainty: the normal matrix of the shared block (the Schur complement) gives the
surface parameters' covariance, ``SurfaceEstimate.covariance`` (white-residual assumption:
a lower bound, see :mod:`geotrack.joint_estimate`).

Several cameras: ``frames`` a list of synchronised clips and ``camera`` a list of cameras,
one per clip, as :func:`geotrack.track` takes them; every run and the image terms use all
views (docs/section3.md, "Several cameras").

Nothing here reads ground truth: the inputs are the frames, the camera(s), the body model,
the first pose and the constraint's family (and any known direction).
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from geotrack.body_model import BodyModel
from geotrack.errors import GeoTrackError
from geotrack.fitting import (
    DegenerateFitError,
    SurfaceFit,
    _robust,
    fit_circle,
    fit_cylinder,
    fit_plane,
    fit_sphere,
)
from geotrack.prior import FAMILIES
from geotrack.surfaces import Curve, Cylinder, Plane, SiteConstraint, Sphere, _unit

__all__ = [
    "EstimateStatus",
    "EstimateOptions",
    "EstimateRound",
    "SurfaceEstimate",
    "FAMILIES",
    "METHODS",
    "CRITERIA",
    "estimate_surface",
    "estimate_surfaces",
    "surface_constraints",
    "photometric_criterion",
    "image_pull",
]

_log = logging.getLogger(__name__)

METHODS = ("joint", "alternation")
CRITERIA = ("newton", "photometric", "distance")

#: A track with an estimated surface disputes it when the image would pull a constrained
#: site by more than ``EstimateOptions.dispute_px`` in more than this share of its frames
#: (:func:`image_pull`, :meth:`SurfaceEstimate.review`).
DISPUTE_SHARE = 0.1
#: The default ``EstimateOptions.dispute_px``, pixels (docs/section3.md, "When the
#: estimated surface is wrong": chosen on the door's dev seeds 0-19 at 640x480).
DISPUTE_PX = 0.3


class EstimateStatus(enum.Enum):
    """Why the estimation stopped."""

    CONVERGED = "converged"
    """joint: the Newton step or the criterion's gain fell below its tolerance, or no step
    improved the criterion; alternation: the distance stopped decreasing (sec. 3, step 3)."""
    MAX_ROUNDS = "max_rounds"
    """It was still improving after ``max_rounds`` constrained tracking runs."""
    DEGENERATE = "degenerate"
    """A trajectory did not determine a surface of the family (e.g. a site that hardly
    moved); the best surface so far, if any, is returned."""


@dataclass(frozen=True)
class EstimateOptions:
    """How :func:`estimate_surface` estimates (everything but what the user knows).

    Attributes
    ----------
    method : {"joint", "alternation"}
        Module docstring.
    criterion : {"newton", "photometric", "distance"}
        Which run's surface is returned (module docstring).
    weight : float
        Weight ``w`` of the constraint rows while estimating (eq. 9), relative to the pixel
        block (:class:`geotrack.SiteConstraint`). Keep it moderate so that the image has a
        say: with a very large weight every surface is met exactly and only the photometric
        residual still tells surfaces apart (test arm: w = 0.3 moved the alternation's
        hinge axis from 7.7 to 3.4 mm off, w = 1 let it slide to 14 mm).
    tracker : TrackerOptions or None
        Tracker options for every run (None: ``TrackerOptions()``).
    max_rounds : int
        Largest number of constrained tracking runs (joint: the scans' included; 40 = the
        start, 4 radii, 4 turns and 31 steps). Door-full's runs, still moving 2–3 mm per
        step, often reach it: on its dev seeds 0–9 six of ten stopped at the earlier 28;
        at 40 three of those converge, and the hand's worst error in the returned run (at
        the estimation weight) falls from 8.8 to 5.6 mm, its mean over the seeds from 1.57
        to 1.10 mm (docs/section3.md, "The budget").
        Converged runs are the same either way. The steps in both directions that follow
        have their own budget (``refine_runs``).
    line_search : bool
        joint: choose each step's length by the photometric residual (the earlier default)
        instead of taking the Gauss–Newton step (module docstring).
    rtol : float
        alternation: the distance "decreases" only if it falls by more than this fraction;
        joint with ``line_search``: stop when a cycle of line searches lowers the criterion
        by no more than this fraction.
    tol_m : float
        joint: stop when the Newton step of the surface parameters is below this, metres
        (direction parameters times the trajectory's RMS extent).
    max_step_m : float
        joint: the largest change of the surface per trial run, metres (same measure).
    secant_max : float
        joint, plain steps: from the second step on, the part of the Gauss–Newton step
        along the direction just travelled is lengthened by the secant of the last two
        Newton steps, at most this many times, and only while the two runs agree on the
        direction (:func:`geotrack.joint_estimate.secant_step`; 1: plain steps).
        docs/section3.md, "The secant".
    anchor : float
        joint: weight of frame 0's site rows relative to one frame's, times the number of
        frames (1: as much as the whole trajectory); ``inf`` (default): the surface passes
        through frame 0's sites exactly, as the tracker takes ``q0`` as exact. The start
        fits always use 1 (or 0 if ``anchor`` is 0).
    scan : tuple of float
        joint, curved families with an exact anchor: before the local steps, the start
        surface and the surfaces with the same tangent plane at frame 0's (first) site and
        the radius times each factor are tracked; a scanned surface replaces the best so
        far when its photometric residual is clearly lower *and* its pull off the
        constraints (:func:`image_pull`) smaller; the best is the start (() : no scan).
        Measured on the door, seed 7: a gradient-only start 80 mm short in radius led the
        local steps along a valley of nearly as good circles (the hinge 117 mm off after
        14 runs).
    turn_deg : tuple of float
        joint, curved families with an exact anchor, after the radius scan: its best
        surface turned about the line through frame 0's (first) site by each angle
        (degrees; about a cylinder's or circle's axis, which moves the axis line sideways;
        about both tangent directions for a sphere), chosen by the same rule (() : no
        turns). A start whose tangent at the first site is off sits in a valley the local
        steps follow away from the surface (docs/section3.md, "The turn scan").
    refine_runs : int
        joint: after the iteration ends, at most this many more steps whose Newton step is
        the mean of two runs with the same surface: the clip tracked forward from ``q0``
        and backward from that run's last pose (0: none). The tracker follows the motion
        with a lag where the image sees the body poorly (depth), and the lag biases the
        surface; tracked backwards the motion, and so the lag, changes sign, and the mean
        cancels it to first order. Each step costs two runs. The returned run is one of
        these steps' (their smallest Newton step, or their last at this budget); it is the
        forward run, as every run the estimation returns. Dev seeds 0-9 (docs/section3.md,
        "Where the door's estimated arc is off, and steps in both directions"): the hand's
        median error 0.67 -> 0.57 mm on the door, its ratio to the true circle's 3.03x ->
        2.70x over the door and door-full (median), a silent failure 180 mm off now ends
        at this budget; runs that were within 1-2 mm of the hinge move 4-5 mm off. Test
        seeds: the door's ratio 3.2x -> 2.6x, door-full's 3.0x -> 4.0x.
    photometric_tie : float
        Photometric residuals within this fraction of each other are equal (the image
        cannot tell them apart): the joint line search then takes the step its quadratic
        model asks for, and the choice among rounds falls to the smallest Newton step.
        Measured (dev seeds): surfaces within 1–15 mm of each other differ by up to 0.05 %
        on the test arm at 320x240 and by up to 0.5 % on the door at 640x480 (seed 0), in
        no consistent order; a circle 20 mm off the door's (seed 7) costs 4.5 %.
    loss, f_scale
        Robust loss and its scale in metres for the surface fits (:mod:`geotrack.fitting`).
    uncertainty : bool
        Compute ``SurfaceEstimate.covariance`` (the alternation needs one extra pass over
        the frames for it; the joint method has it from its last run).
    dispute_px : float
        A track with the estimated surface whose :func:`image_pull` exceeds this (pixels) —
        the image would pull a constrained site off its constraints by more in more than
        ``DISPUTE_SHARE`` of the frames — disputes the surface: every frame is DEGRADED
        (``surface_disputed``; :meth:`SurfaceEstimate.review`). ``inf``: never.
    """

    method: str = "joint"
    criterion: str = "newton"
    weight: float = 0.3
    tracker: object = None
    max_rounds: int = 40
    line_search: bool = False
    rtol: float = 0.01
    tol_m: float = 2e-4
    max_step_m: float = 0.03
    secant_max: float = 4.0
    anchor: float = math.inf
    scan: tuple = (0.7, 0.85, 1.2, 1.4)
    turn_deg: tuple = (-8.0, -4.0, 4.0, 8.0)
    refine_runs: int = 12
    photometric_tie: float = 5e-3
    loss: str = "soft_l1"
    f_scale: float = 0.01
    uncertainty: bool = True
    dispute_px: float = DISPUTE_PX

    def __post_init__(self):
        if self.method not in METHODS:
            raise GeoTrackError(
                f"EstimateOptions.method must be one of {', '.join(METHODS)}; got {self.method!r}"
            )
        if self.criterion not in CRITERIA:
            raise GeoTrackError(
                f"EstimateOptions.criterion must be one of {', '.join(CRITERIA)}; "
                f"got {self.criterion!r}"
            )
        if not isinstance(self.line_search, bool | np.bool_):
            raise GeoTrackError(
                f"EstimateOptions.line_search must be True or False; got {self.line_search!r}"
            )
        m = self.max_rounds
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
            raise GeoTrackError(f"EstimateOptions.max_rounds must be an integer >= 1; got {m!r}")
        m = self.refine_runs
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 0:
            raise GeoTrackError(
                f"EstimateOptions.refine_runs must be an integer >= 0 (0: none); got {m!r}"
            )
        if not (np.isfinite(self.rtol) and 0 <= self.rtol < 1):
            raise GeoTrackError(f"EstimateOptions.rtol must be in [0, 1); got {self.rtol!r}")
        scan = tuple(self.scan)
        if not all(isinstance(f, int | float) and f > 0 and np.isfinite(f) for f in scan):
            raise GeoTrackError(f"EstimateOptions.scan must be positive factors; got {self.scan!r}")
        object.__setattr__(self, "scan", tuple(float(f) for f in scan))
        turn = tuple(self.turn_deg)
        if not all(isinstance(a, int | float) and np.isfinite(a) and 0 < abs(a) < 90 for a in turn):
            raise GeoTrackError(
                f"EstimateOptions.turn_deg must be angles in degrees, nonzero and within "
                f"(-90, 90); got {self.turn_deg!r}"
            )
        object.__setattr__(self, "turn_deg", tuple(float(a) for a in turn))
        if not (isinstance(self.photometric_tie, int | float) and 0 <= self.photometric_tie < 1):
            raise GeoTrackError(
                f"EstimateOptions.photometric_tie must be in [0, 1); got {self.photometric_tie!r}"
            )
        if not (isinstance(self.dispute_px, int | float) and self.dispute_px > 0):
            raise GeoTrackError(
                f"EstimateOptions.dispute_px must be a positive number (inf: never); "
                f"got {self.dispute_px!r}"
            )
        for name in ("weight", "tol_m", "max_step_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise GeoTrackError(f"EstimateOptions.{name} must be a positive number; got {v!r}")
        v = self.secant_max
        if not (isinstance(v, int | float) and not isinstance(v, bool) and 1 <= v < math.inf):
            raise GeoTrackError(
                f"EstimateOptions.secant_max must be a number >= 1 (1: plain steps); got {v!r}"
            )
        if not (isinstance(self.anchor, int | float) and self.anchor >= 0):
            raise GeoTrackError(
                f"EstimateOptions.anchor must be a number >= 0 (inf: exact); got {self.anchor!r}"
            )
        _robust(self.loss, self.f_scale)
        if self.tracker is not None:
            from geotrack.tracker import TrackerOptions

            if not isinstance(self.tracker, TrackerOptions):
                raise GeoTrackError(
                    f"EstimateOptions.tracker must be TrackerOptions or None; got "
                    f"{type(self.tracker).__name__}"
                )


@dataclass(frozen=True, eq=False)
class EstimateRound:
    """One constrained tracking run.

    Attributes
    ----------
    index : int
        1 for the first constrained run (tracked with the initial surface), 2, 3, …
    surface : Plane, Sphere, Cylinder or Curve
        The surface the run was tracked with; world frame, metres.
    mean_distance_m, max_distance_m : float
        Mean and largest distance of the tracked site positions (all frames, all sites) to
        ``surface``, metres.
    fit_rms_m : float
        RMS distance of the points ``surface`` was fitted to (alternation; NaN for a
        surface given as ``initial`` or made by a joint step).
    track : TrackResult
        The run's result.
    photometric : float
        Mean photometric residual² of the run (brightness², the "photometric" criterion).
    newton_step_m : float
        The Gauss–Newton step the joint problem asks for at this run, metres (NaN for the
        alternation): how far the image wants the surface to move.
    accepted : bool
        joint: the run was a step of the iteration (False: a line-search trial); always
        True for the alternation.
    pull_px : float
        :func:`image_pull` of the run, pixels.
    both_directions : bool
        joint: a step of the refinement (``EstimateOptions.refine_runs``): the Newton step
        is the mean of this run's and a backward run's.
    """

    index: int
    surface: object
    mean_distance_m: float
    max_distance_m: float
    fit_rms_m: float
    track: object
    photometric: float = float("nan")
    newton_step_m: float = float("nan")
    accepted: bool = True
    pull_px: float = float("nan")
    both_directions: bool = False


@dataclass(frozen=True, eq=False)
class SurfaceEstimate:
    """Result of :func:`estimate_surface`.

    Attributes
    ----------
    surface : Plane, Sphere, Cylinder, Curve or None
        The estimated surface (world frame, metres), chosen by ``criterion`` among the
        rounds. ``Curve(Cylinder, Plane)`` for ``family="circle"``. None only if no surface
        could ever be fitted (status DEGENERATE at the start).
    track : TrackResult
        Tracking with ``surface`` as constraint at the estimation weight (or the
        unconstrained start run if ``surface`` is None).
    rounds : tuple of EstimateRound
        Every constrained run, in order.
    status : EstimateStatus
    best_round : int
        ``index`` of the round ``surface`` and ``track`` come from (0 if none).
    initial_source : str
        Where the first surface came from: "gradient-only", "key_poses" or "initial".
    initial_track : TrackResult or None
        The start run without the estimated surface (``initial_source == "gradient-only"``).
    message : str
    method, criterion : str
        What produced ``surface`` (:class:`EstimateOptions`).
    parameters : tuple of str
        Names of the surface parameters of ``covariance`` (the family's chart, see
        :func:`geotrack.joint_estimate.chart_for`; lengths in metres, ``tilt_*`` in radians).
    covariance : ndarray of shape (k, k) or None
        Covariance of those parameters at ``surface`` from the normal matrix of the shared
        block (a lower bound: residuals taken as independent); None if not computed.
    dispute_px : float
        ``EstimateOptions.dispute_px`` of the estimation (:meth:`review`).
    sites : tuple of str
        The sites on the estimated surface; :meth:`review` counts their pull only (empty:
        every constrained site's).
    """

    surface: object
    track: object
    rounds: tuple[EstimateRound, ...]
    status: EstimateStatus
    best_round: int
    initial_source: str
    initial_track: object
    message: str
    method: str = "alternation"
    criterion: str = "distance"
    parameters: tuple = ()
    covariance: np.ndarray | None = field(default=None)
    dispute_px: float = math.inf
    sites: tuple = ()

    def review(self, track):
        """``track`` (a TrackResult made with this estimate's surface as a constraint) with
        every frame DEGRADED when the surface is not to be trusted, for either of two
        reasons (both can apply; one warning each):

        - ``surface_unsettled``: the estimation stopped at its budget still moving
          (``status`` MAX_ROUNDS). Nothing says the surface it returned is near the one
          the iteration was heading for: on the whole-body door's dev seeds 10-19 the three
          runs that ended so had the hand 0.61, 0.25 and 15.1 mm off (mean of the final
          track), the last with the circle 81 mm off and nothing else in its frames wrong.
        - ``surface_disputed``: the image disputes the surface: its :func:`image_pull` at
          ``sites`` exceeds ``dispute_px`` (the image would pull a site on the surface off
          its constraints by more in more than ``DISPUTE_SHARE`` of the frames). Other
          constrained sites (e.g. feet held as fixed points) do not count: their pull says
          nothing about this surface.

        The surface is one for the whole clip, so a doubt anywhere makes every frame's
        pose suspect. With a wrong surface held at a large weight the tracked site is
        pulled onto it and nothing else in a frame looks wrong: the image pull is what
        still shows it. A large pull can also come from a track that is wrong for other
        reasons; the frame is DEGRADED either way. A surface the first pose fixes
        entirely (every parameter's standard deviation zero, e.g. the ski's plane through
        four known sites) was not estimated and is not disputed. ``track`` is returned
        unchanged when neither applies; ``SurfaceEstimate.track`` is already reviewed.
        """
        from geotrack.tracker import frame_status, track_result

        added = []
        if self.status is EstimateStatus.MAX_ROUNDS:
            _log.warning(
                "estimate_surface: the estimation stopped at its budget still moving (%s); "
                "every frame is DEGRADED (surface_unsettled)", self.message,
            )  # fmt: skip
            added.append("surface_unsettled")
        fixed = self.covariance is not None and np.all(np.sqrt(np.diag(self.covariance)) < 1e-9)
        pull = float("nan") if fixed else image_pull(track, self.sites or None)
        if pull > self.dispute_px:  # NaN: nothing measured, nothing disputed
            _log.warning(
                "estimate_surface: the image disputes the estimated surface: in the worst "
                "%.0f %% of the frames it would pull a site on it off it by %.3g px or more "
                "(dispute_px %.3g); every frame is DEGRADED (surface_disputed)",
                100 * DISPUTE_SHARE, pull, self.dispute_px,
            )  # fmt: skip
            added.append("surface_disputed")
        if not added or not track.diagnostics:
            return track
        diags = []
        for d in track.diagnostics:
            issues = tuple(dict.fromkeys(d.issues + tuple(added)))
            diags.append(dataclasses.replace(d, issues=issues, status=frame_status(issues)))
        return track_result(track.qpos, diags)

    @property
    def n_runs(self) -> int:
        """Tracking runs the estimation made: the rounds, and the start run if there was one."""
        return len(self.rounds) + (self.initial_track is not None)

    @property
    def distances(self) -> np.ndarray:
        """Mean trajectory-to-surface distance of each round, shape (n_rounds,), metres."""
        return np.array([r.mean_distance_m for r in self.rounds])

    @property
    def photometric(self) -> np.ndarray:
        """Photometric criterion of each round, shape (n_rounds,), brightness²."""
        return np.array([r.photometric for r in self.rounds])

    @property
    def surfaces(self) -> tuple:
        """The surface each round was tracked with."""
        return tuple(r.surface for r in self.rounds)

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of each surface parameter (``sqrt(diag(covariance))``)."""
        if self.covariance is None:
            return {}
        return dict(
            zip(self.parameters, np.sqrt(np.maximum(np.diag(self.covariance), 0)), strict=True)
        )


# -- validation ---------------------------------------------------------------------------
def _sites(site, model) -> tuple[str, ...]:
    sites = (site,) if isinstance(site, str) else tuple(site)
    if not sites or not all(isinstance(s, str) for s in sites):
        raise GeoTrackError(
            f"site must be a site name or a non-empty sequence of names; got {site!r}"
        )
    model.site_ids(sites)  # unknown names raise, listing the model's sites
    return sites


def _direction(family: str, direction):
    if family not in FAMILIES:
        raise GeoTrackError(f"family must be one of {', '.join(FAMILIES)}; got {family!r}")
    d = None if direction is None else _unit(direction, "direction")
    if family == "sphere" and d is not None:
        raise GeoTrackError("direction has no meaning for family='sphere'; leave it None")
    return d


def _fitter(family: str, d, loss: str, f_scale: float) -> Callable[..., SurfaceFit]:
    robust = {"loss": loss, "f_scale": f_scale}
    if family == "plane":
        return lambda p: fit_plane(p, normal=d, **robust)
    if family == "sphere":
        return lambda p: fit_sphere(p, **robust)
    if family == "cylinder":
        return lambda p: fit_cylinder(p, axis_hint=d, **robust)
    return lambda p: fit_circle(p, normal=d, **robust)


def _check_initial(initial, family: str):
    want = {"plane": Plane, "sphere": Sphere, "cylinder": Cylinder}
    if family in want:
        ok = isinstance(initial, want[family])
    else:
        ok = (
            isinstance(initial, Curve)
            and isinstance(initial.a, Cylinder)
            and isinstance(initial.b, Plane)
        )
    if not ok:
        expected = want[family].__name__ if family in want else "Curve(Cylinder, Plane)"
        raise GeoTrackError(
            f"initial must be a {expected} for family={family!r}; got "
            f"{type(initial).__name__}. Pass a surface of the family, or None to start from "
            f"a gradient-only run."
        )
    return initial


def _key_points(key_poses, model, sites) -> np.ndarray:
    poses = np.asarray(key_poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != model.nq:
        raise GeoTrackError(
            f"key_poses must have shape (K, {model.nq}) (qpos of K key frames); got {poses.shape}"
        )
    return _trajectory(poses, model, sites)


def _views(frames, camera):
    """``(frames, camera)`` as the tracker takes them. One camera (not a list): unchanged.
    Several: a list of synchronised clips, one array per camera, and the list of cameras;
    a count, size, type or length that does not match is a one-line error before any
    tracking (every clip is tracked many times, so streams are refused)."""
    if not isinstance(camera, list | tuple):
        return frames, camera
    from geotrack.validation import check_cameras, view_frames

    cameras = check_cameras(camera)
    view_frames(frames, cameras)  # the tracker's checks: count, sizes, types, lengths
    n = len(cameras)
    for k, clip in enumerate(frames):
        if not isinstance(clip, np.ndarray | list | tuple):
            raise GeoTrackError(
                f"camera {k} of {n}: frames must be an array of shape (T, H, W, 3) (it is "
                f"tracked many times); got {type(clip).__name__}"
            )
    return [np.asarray(clip) for clip in frames], list(cameras)


def _trajectory(qpos, model, sites) -> np.ndarray:
    """Site positions of every frame, stacked: ((T * k), 3), metres, world frame."""
    return np.concatenate([model.site_positions(model.check_qpos(q), sites) for q in qpos])


def _constraints(surface, sites, weight) -> tuple[SiteConstraint, ...]:
    parts = (surface.a, surface.b) if isinstance(surface, Curve) else (surface,)
    return tuple(SiteConstraint(s, part, weight) for s in sites for part in parts)


def photometric_criterion(track) -> float:
    """Mean of ``FrameDiagnostics.residual²`` over frames 1.. of a run (brightness²); a
    LOST frame counts with the largest value of the run (its own residual is NaN)."""
    diags = getattr(track, "diagnostics", ())[1:]
    r2 = np.array([float(getattr(d, "residual", np.nan)) ** 2 for d in diags])
    if r2.size == 0 or not np.any(np.isfinite(r2)):
        return float("nan")
    return float(np.mean(np.where(np.isfinite(r2), r2, np.nanmax(r2))))


def image_pull(track, sites=None) -> float:
    """How hard the image pulls the constrained sites off their constraints in a run: the
    (1 − ``DISPUTE_SHARE``) quantile over frames of ``FrameDiagnostics.image_pull_off_px``
    (pixels; frames without one, such as frame 0, left out; NaN if none); with ``sites``
    (names) the largest of those sites' own pulls (``image_pull_off_by_site``) instead,
    frames where none of them is constrained left out. Only the part
    of the pull off the constraint counts: a site that lags along its surface says nothing
    against the surface. With the true surface the image agrees with the constraint and
    the pull stays near the noise; with a wrong one it grows with the surface's error
    (docs/section3.md, "When the estimated surface is wrong")."""
    diags = getattr(track, "diagnostics", ())
    pulls = np.array([_pull_at(d, sites) for d in diags], float)
    pulls = pulls[np.isfinite(pulls)]
    return float(np.quantile(pulls, 1 - DISPUTE_SHARE)) if pulls.size else float("nan")


def _pull_at(diag, sites) -> float:
    """One frame's off-constraint pull: of every constrained site, or the largest of
    ``sites``' own (NaN where none of them is constrained)."""
    total = float(getattr(diag, "image_pull_off_px", np.nan))
    by_site = getattr(diag, "image_pull_off_by_site", ())
    if sites is None or not by_site:
        return total
    own = [px for site, px in by_site if site in sites]
    return max(own) if own else float("nan")


# -- the entry point ----------------------------------------------------------------------
def estimate_surface(
    frames,
    camera,
    model,
    q0,
    *,
    site: str | Sequence[str],
    family: str,
    direction=None,
    initial=None,
    key_poses=None,
    constraints: Sequence[SiteConstraint] = (),
    options: EstimateOptions | None = None,
    callback: Callable[[int, int], None] | None = None,
) -> SurfaceEstimate:
    """Estimate a constraint surface and the motion together (sec. 3).

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3), uint8
        The video, as for :func:`geotrack.track` (an array: it is tracked many times).
        With several cameras: a list of such arrays, one per camera, synchronised, all of
        T frames.
    camera : Camera, or a list of Cameras
        With a list, one camera per clip of ``frames`` in the same order, all in the
        model's world frame: every tracking run stacks all views' pixel rows (as
        :func:`geotrack.track` does), and so do the image terms of the joint problem
        (:func:`geotrack.joint_estimate.image_information`). One Camera: as before.
    model : BodyModel
    q0 : ndarray of shape (nq,)
        Pose in the first frame.
    site : str or sequence of str
        The constrained site(s). Several sites share ONE surface (the ski's four contact
        sites on one slope plane), fitted to the union of their trajectories.
    family : {"plane", "sphere", "cylinder", "circle"}
        ``"circle"`` is the door's pair: a Cylinder with its axis normal to the circle's
        plane through its centre plus the Plane of the circle, applied as two
        SiteConstraints per site (a curve, sec. 2.3).
    direction : array_like of shape (3,), optional
        A known direction, world frame: for "plane" the fixed normal (only the offset is
        estimated); for "circle" the fixed normal of the circle's plane, i.e. the cylinder
        axis (the door: ``(0, 0, 1)``, a horizontal plane at handle height around a
        vertical hinge); for "cylinder" a hint for the axis, refined. Not for "sphere".
    initial : Plane, Sphere, Cylinder or Curve(Cylinder, Plane), optional
        A first surface; skips the start run.
    key_poses : array_like of shape (K, nq), optional
        Poses of key frames from model fitting; the first surface is fitted to their site
        positions (used only when ``initial`` is None).
    constraints : sequence of SiteConstraint
        Other, known constraints applied in every run (including the start run).
    options : EstimateOptions, optional
        Method, criterion, weight, tracker options, budgets (default ``EstimateOptions()``).
    callback : callable, optional
        ``callback(run, frame_index)`` after every tracked frame; ``run`` is 0 for the
        start run and k ≥ 1 for the k-th constrained run. A step in both directions
        (``EstimateOptions.refine_runs``) tracks the clip forward, then backward under the
        same ``run``, its frame indices counting down.

    Returns
    -------
    SurfaceEstimate

    Raises
    ------
    GeoTrackError
        Bad arguments (clips and cameras that do not match as :func:`geotrack.track`
        requires), or ``key_poses`` that do not determine a surface of the family.
    """
    from geotrack import track  # the tracker module imports this package's __init__

    return _estimate(
        track,
        frames,
        camera,
        model,
        q0,
        site=site,
        family=family,
        direction=direction,
        initial=initial,
        key_poses=key_poses,
        constraints=constraints,
        options=options,
        callback=callback,
    )


def estimate_surfaces(
    frames,
    camera,
    model,
    q0,
    priors,
    *,
    constraints: Sequence[SiteConstraint] = (),
    options: EstimateOptions | None = None,
    callback: Callable[[int, int, int], None] | None = None,
) -> tuple[SurfaceEstimate, ...]:
    """Section 3 for several surfaces: each prior estimated in turn by
    :func:`estimate_surface`, with ``constraints`` and the surfaces estimated before it (at
    the estimation weight, ``options.weight``) as known constraints.

    Parameters
    ----------
    frames, camera, model, q0 : as for :func:`estimate_surface`
    priors : sequence of :class:`geotrack.SurfacePrior`
        What the user knows of each surface: its sites, family (one of :data:`FAMILIES`)
        and any known direction. The priors' weights are for the track with the estimated
        surfaces (:func:`surface_constraints`), not for the estimation.
    constraints : sequence of SiteConstraint
        Known constraints applied in every run (e.g. feet held as fixed points).
    options : EstimateOptions, optional
        As for :func:`estimate_surface`, the same for every surface.
    callback : callable, optional
        ``callback(prior_index, run, frame_index)`` after every tracked frame.

    Returns
    -------
    tuple of SurfaceEstimate, one per prior, in order.
    """
    from geotrack.prior import SurfacePrior

    priors = tuple(priors)
    for i, p in enumerate(priors):
        if not isinstance(p, SurfacePrior):
            raise GeoTrackError(f"priors[{i}] must be a geotrack.SurfacePrior; got {p!r}")
        if p.family not in FAMILIES:
            raise GeoTrackError(
                f"priors[{i}] has family {p.family!r}: section 3 estimates the families "
                f"{', '.join(FAMILIES)}; give the others as constraints"
            )
    opt = EstimateOptions() if options is None else options
    known = tuple(constraints)
    estimates = []
    for i, p in enumerate(priors):
        cb = None if callback is None else (lambda run, t, i=i: callback(i, run, t))
        est = estimate_surface(
            frames,
            camera,
            model,
            q0,
            site=p.sites if len(p.sites) > 1 else p.sites[0],
            family=p.family,
            direction=p.direction,
            constraints=known,
            options=opt,
            callback=cb,
        )
        estimates.append(est)
        if est.surface is not None:
            known += _constraints(est.surface, p.sites, opt.weight)
    return tuple(estimates)


def surface_constraints(estimates, priors, weight_scale: float = 1.0) -> tuple:
    """The estimated surfaces as SiteConstraints at their priors' weights (times
    ``weight_scale``), for the track a user keeps: a circle as its two surfaces, every
    site of a prior on its surface; an estimate without a surface gives none."""
    out: tuple = ()
    for est, p in zip(estimates, priors, strict=True):
        if est.surface is not None:
            out += _constraints(est.surface, p.sites, p.weight * weight_scale)
    return out


def _estimate(
    track_fn,
    frames,
    camera,
    model,
    q0,
    *,
    site,
    family,
    direction=None,
    initial=None,
    key_poses=None,
    constraints=(),
    options=None,
    callback=None,
) -> SurfaceEstimate:
    """:func:`estimate_surface` with the tracking function passed in."""
    opt = EstimateOptions() if options is None else options
    if not isinstance(opt, EstimateOptions):
        raise GeoTrackError(f"options must be EstimateOptions; got {type(opt).__name__}")
    frames, camera = _views(frames, camera)
    sites = _sites(site, model)
    d = _direction(family, direction)
    fit_points = _fitter(family, d, opt.loss, opt.f_scale)
    q0 = model.check_qpos(q0, "q0")
    anchored = opt.anchor > 0
    anchor = _trajectory(q0[None], model, sites) if anchored else np.empty((0, 3))

    def fit(points):
        # The first pose is known, so the surface passes through the sites' frame-0
        # positions: they count as much as the whole tracked trajectory in every fit.
        repeats = max(1, len(points) // max(1, len(anchor)))
        return fit_points(np.concatenate([points, np.repeat(anchor, repeats, axis=0)]))

    extra = tuple(constraints)
    if not all(isinstance(c, SiteConstraint) for c in extra):
        raise GeoTrackError("constraints must be a sequence of geotrack.SiteConstraint")

    from geotrack.tracker import quiet_status

    def run(index, surface, back_from=None):
        # every run is a step of the estimation: its frames' statuses go to the debug log.
        # ``back_from``: a forward run; the clip is tracked backwards from its last pose
        # and the result put in frame order (a step in both directions)
        cons = extra if surface is None else extra + _constraints(surface, sites, opt.weight)
        clips, start, frame = frames, q0, (lambda i: i)
        if back_from is not None:
            n = len(back_from.qpos)
            clips = [c[::-1] for c in frames] if isinstance(camera, list) else frames[::-1]
            start, frame = back_from.qpos[-1], (lambda i: n - 1 - i)
        cb = None if callback is None else (lambda i: callback(index, frame(i)))
        with quiet_status():
            result = track_fn(
                clips, camera, model, start, constraints=cons, options=opt.tracker, callback=cb
            )
        if back_from is None:
            return result
        return _Reversed(np.asarray(result.qpos)[::-1], tuple(result.diagnostics)[::-1])

    initial_track = None
    if initial is not None:
        surface, fit_rms, source = _check_initial(initial, family), float("nan"), "initial"
    elif key_poses is not None:
        try:
            first = fit(_key_points(key_poses, model, sites))
        except DegenerateFitError as exc:
            raise DegenerateFitError(f"key_poses: {exc}") from exc
        surface, fit_rms, source = first.surface, first.rms, "key_poses"
    else:
        source = "gradient-only"
        initial_track = run(0, None)
        try:
            first = fit(_trajectory(initial_track.qpos, model, sites))
        except DegenerateFitError as exc:
            message = f"the start run's trajectory of {list(sites)} gives no {family}: {exc}"
            _log.warning("estimate_surface: %s", message)
            status = EstimateStatus.DEGENERATE
            return SurfaceEstimate(
                None, initial_track, (), status, 0, source, initial_track, message,
                opt.method, opt.criterion,
            )  # fmt: skip
        surface, fit_rms = first.surface, first.rms

    def round_of(index, surf, result, rms, **kw):
        dist = surf.distance(_trajectory(result.qpos, model, sites))
        return EstimateRound(
            index, surf, float(dist.mean()), float(dist.max()), rms, result,
            photometric_criterion(result), pull_px=image_pull(result, sites), **kw,
        )  # fmt: skip

    context = _Context(frames, camera, model, q0, sites, family, d, opt)
    if opt.method == "joint":
        rounds, status, message, terms_of = _joint(context, surface, run, round_of)
    else:
        rounds, status, message = _alternate(context, surface, fit_rms, fit, run, round_of)
        terms_of = None
    if status is not EstimateStatus.CONVERGED:
        _log.warning("estimate_surface: %s", message)
    best = _choose(rounds, opt, status)
    names, cov = (), None
    if opt.uncertainty and isinstance(model, BodyModel):
        names, cov = _uncertainty(context, best, None if terms_of is None else terms_of(best))
    est = SurfaceEstimate(
        best.surface, best.track, tuple(rounds), status, best.index, source, initial_track,
        message, opt.method, _criterion_used(rounds, opt), names, cov, opt.dispute_px, sites,
    )  # fmt: skip
    est = dataclasses.replace(est, track=est.review(est.track))
    _log_returned(est)
    return est


def _log_returned(est: SurfaceEstimate) -> None:
    """One info line on the returned run's track (the runs themselves log their frames'
    statuses at DEBUG, :func:`geotrack.tracker.quiet_status`)."""
    diags = getattr(est.track, "diagnostics", ())
    if not diags:
        return
    from geotrack.tracker import FrameStatus

    bad = [d for d in diags if d.status is not FrameStatus.OK]
    issues = collections.Counter(i for d in bad for i in d.issues)
    _log.info(
        "estimate_surface: %s after %d runs; the returned run (%d): %d of %d frames not OK%s",
        est.status.name,
        est.n_runs,
        est.best_round,
        len(bad),
        len(diags),
        f" ({', '.join(f'{k} {n}' for k, n in issues.most_common(3))})" if issues else "",
    )


def _choose(rounds, opt: EstimateOptions, status=None) -> EstimateRound:
    """The round ``opt.criterion`` picks. "newton": the smallest Newton step of the joint
    problem (the run nearest its stationary point); if the iteration ended at the budget
    still moving (``status`` MAX_ROUNDS), its last accepted run instead, the one furthest
    along (door-full dev seeds 0-9: the smallest step lay earlier on the path on four of
    the six runs that ended at the budget, the hand up to 22 and 30 mm off where the last
    run had it within 9 mm; docs/section3.md, "The choice at the budget"). "photometric":
    the lowest photometric residual; residuals within ``opt.photometric_tie`` (relative)
    of it are equal, and among those the round with the smallest Newton step wins (the
    joint method; the smallest distance for the alternation, which has none). Without
    Newton steps (the alternation) "newton" falls back to "photometric", and runs without
    diagnostics to the distance. When there are steps in both directions
    (``EstimateOptions.refine_runs``), only they are chosen from."""
    if any(r.both_directions for r in rounds):  # the steps in both directions answer
        rounds = [r for r in rounds if r.both_directions]
    used = _criterion_used(rounds, opt)
    if used == "newton":
        stepped = [r for r in rounds if np.isfinite(r.newton_step_m)]
        moving = [r for r in stepped if r.accepted]
        if status is EstimateStatus.MAX_ROUNDS and moving:
            return moving[-1]
        return min(stepped, key=lambda r: (r.newton_step_m, r.index))
    if used == "distance":
        return min(rounds, key=lambda r: r.mean_distance_m)
    f_min = np.nanmin([r.photometric for r in rounds])
    tied = [r for r in rounds if r.photometric <= f_min * (1 + opt.photometric_tie)]
    return min(
        tied,
        key=lambda r: (
            r.newton_step_m if np.isfinite(r.newton_step_m) else np.inf,
            r.mean_distance_m,
        ),
    )


def _criterion_used(rounds, opt: EstimateOptions) -> str:
    """The criterion :func:`_choose` applies: ``opt.criterion`` unless the rounds lack what
    it needs ("newton" without Newton steps falls back to "photometric", and either without
    photometric residuals to "distance")."""
    if opt.criterion == "newton" and any(np.isfinite(r.newton_step_m) for r in rounds):
        return "newton"
    if opt.criterion == "distance" or not any(np.isfinite(r.photometric) for r in rounds):
        return "distance"
    return "photometric"


@dataclass(frozen=True)
class _Context:
    frames: object
    camera: object
    model: object
    q0: np.ndarray
    sites: tuple
    family: str
    direction: object
    options: EstimateOptions

    @property
    def tracker_options(self):
        from geotrack.tracker import TrackerOptions

        return self.options.tracker or TrackerOptions()


# -- the alternation ----------------------------------------------------------------------
def _alternate(ctx: _Context, surface, fit_rms, fit, run, round_of):
    """The paper's rounds: track, refit the surface to the new trajectory (module doc)."""
    opt = ctx.options
    rounds: list[EstimateRound] = []
    status, message = EstimateStatus.MAX_ROUNDS, ""
    for index in range(1, opt.max_rounds + 1):
        result = run(index, surface)
        rounds.append(round_of(index, surface, result, fit_rms))
        if len(rounds) > 1 and rounds[-1].mean_distance_m >= (1 - opt.rtol) * min(
            r.mean_distance_m for r in rounds[:-1]
        ):
            status = EstimateStatus.CONVERGED
            message = (
                f"trajectory-to-surface distance stopped decreasing at round {index} "
                f"({rounds[-1].mean_distance_m * 1e3:.3g} mm)"
            )
            break
        if index == opt.max_rounds:
            break
        try:
            refit = fit(_trajectory(result.qpos, ctx.model, ctx.sites))
        except DegenerateFitError as exc:
            status = EstimateStatus.DEGENERATE
            message = f"round {index}'s trajectory gives no {ctx.family}: {exc}"
            break
        surface, fit_rms = refit.surface, refit.rms
    if status is EstimateStatus.MAX_ROUNDS:
        message = (
            f"trajectory-to-surface distance still decreasing after max_rounds="
            f"{opt.max_rounds} ({rounds[-1].mean_distance_m * 1e3:.3g} mm); raise max_rounds"
        )
    return rounds, status, message


# -- the joint estimation -----------------------------------------------------------------
@dataclass(frozen=True)
class _Reversed:
    """A backward run's poses and diagnostics in frame order (what joint_terms reads)."""

    qpos: np.ndarray
    diagnostics: tuple


def _terms_at(ctx: _Context, chart, x, result, back=None):
    """The shared block of the joint problem at a constrained run (joint_estimate), with
    ``back`` (a backward run with the same surface, in frame order) averaged in."""
    from geotrack.joint_estimate import image_information, joint_terms
    from geotrack.tracker import FrameStatus

    opt, topt = ctx.options, ctx.tracker_options
    several = isinstance(ctx.camera, list | tuple)
    frames = ctx.frames if several else np.asarray(ctx.frames)  # clips were checked
    info = image_information(frames, ctx.camera, ctx.model, result.qpos, topt)
    more = ()
    if back is not None:
        more = ((back, image_information(frames, ctx.camera, ctx.model, back.qpos, topt)),)
    anchor = math.inf if math.isinf(opt.anchor) else opt.anchor * max(1, len(result.qpos) - 1)
    return joint_terms(
        chart, x, ctx.model, ctx.q0, result, ctx.sites, info, opt.weight,
        anchor=anchor, damping=topt.damping,
        usable=lambda diag: diag.status is not FrameStatus.LOST, more=more,
    )  # fmt: skip


def _extent(ctx: _Context, surface) -> float:
    """RMS extent of the frame-0 sites and the surface's scale, metres (for angles)."""
    sizes = [getattr(surface, "radius", 0.0)]
    for part in (surface.a, surface.b) if isinstance(surface, Curve) else (surface,):
        sizes.append(getattr(part, "radius", 0.0))
    p0 = _trajectory(ctx.q0[None], ctx.model, ctx.sites)
    sizes.append(float(np.sqrt(np.mean(np.sum((p0 - p0.mean(0)) ** 2, axis=1)))))
    return max(max(sizes), 0.1)


def _rescaled(surface, point, factor):
    """The surface of the same family with the same tangent plane at ``point`` (on it) and
    its radius times ``factor`` (a circle keeps its plane)."""
    if isinstance(surface, Curve):
        cyl = surface.a
        return Curve(_rescaled(cyl, point, factor), surface.b)
    if isinstance(surface, Cylinder):
        v = point - surface.point
        v = v - (v @ surface.axis) * surface.axis
        r = float(np.linalg.norm(v))
        return Cylinder(point - factor * v, surface.axis, factor * r)
    v = point - surface.center
    return Sphere(point - factor * v, factor * float(np.linalg.norm(v)))


def _turned(surface, point, axis, angle):
    """The surface turned rigidly by ``angle`` (rad) about the line through ``point`` along
    the unit vector ``axis`` (a circle's plane keeps its normal when ``axis`` is it)."""
    k = np.asarray(axis, float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K

    def move(x):
        return point + R @ (np.asarray(x, float) - point)

    if isinstance(surface, Curve):
        return Curve(_turned(surface.a, point, k, angle), _turned(surface.b, point, k, angle))
    if isinstance(surface, Cylinder):
        return Cylinder(move(surface.point), R @ surface.axis, surface.radius)
    if isinstance(surface, Sphere):
        return Sphere(move(surface.center), surface.radius)
    return Plane.through(move(surface.normal * surface.offset), R @ surface.normal)


def _turn_axes(surface, point) -> tuple:
    """The axes :func:`_turned` turns a curved start about in the turn scan: a cylinder's
    (or circle's) own axis, which moves the axis line sideways and keeps its direction and
    the circle's plane; for a sphere the two directions of the tangent plane at ``point``."""
    if isinstance(surface, Curve):
        return _turn_axes(surface.a, point)
    if isinstance(surface, Cylinder):
        return (surface.axis,)
    n = _unit(point - surface.center, "sphere radius vector")
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return (u, np.cross(n, u))


def _image_prefers(cand: EstimateRound, best: EstimateRound, tie: float) -> bool:
    """Whether a scanned surface replaces the best so far: the image prefers it on both
    counts, a photometric residual clearly lower (by more than ``tie``, relative) and a
    smaller pull off the constraints (:func:`image_pull`; ignored where either run has
    none). Dev seeds 0-19 of the door: the photometric residual alone took seed 4 from
    a circle 102 mm off to one 129 mm off (its pull rose from 0.25 to 0.47 px), and the
    local steps ended 139 mm off instead of 3.5 mm (docs/section3.md, "The turn scan")."""
    if not cand.photometric < best.photometric * (1 - tie):
        return False
    return not (cand.pull_px >= best.pull_px)  # NaN on either side: the residual decides


def _joint(ctx: _Context, surface, run, round_of):
    """Gauss–Newton on the shared block (joint_estimate), after a scan of the start's
    curvature and of its turns about the first site (``EstimateOptions.scan``,
    ``turn_deg``); then the steps in both directions (``refine_runs``; ``run(index,
    surface, back_from=forward)`` tracks the clip backwards)."""
    from geotrack.joint_estimate import anchor_projection, chart_for, solve_joint

    opt = ctx.options
    p0 = _trajectory(ctx.q0[None], ctx.model, ctx.sites)
    terms: dict[int, object] = {}
    rounds: list[EstimateRound] = []
    known: dict[int, object] = {}  # id(surface) -> its run, when a scan made it already

    def project_onto(chart, x):  # back onto the surfaces through frame 0's sites
        for _ in range(3):
            E0 = chart.jacobian(p0, x).reshape(-1, chart.k)
            step, _ = anchor_projection(E0, chart.residuals(p0, x).reshape(-1))
            x = x + step
        return x

    hard = math.isinf(opt.anchor)
    if hard:
        chart = chart_for(surface, ctx.family, ctx.direction)
        surface = chart.surface(project_onto(chart, np.zeros(chart.k)))
    if hard and (opt.scan or opt.turn_deg) and ctx.family != "plane":
        # a short or depth-bound arc leaves the curvature poorly determined, and a start far
        # off sits in a valley the local steps follow: let the image choose the start
        start = run(len(rounds) + 1, surface)
        rounds.append(round_of(len(rounds) + 1, surface, start, float("nan"), accepted=False))
        known[id(surface)] = start
        best = rounds[-1]

        def scan(cand):
            nonlocal best
            result = run(len(rounds) + 1, cand)
            rounds.append(round_of(len(rounds) + 1, cand, result, float("nan"), accepted=False))
            known[id(cand)] = result
            if _image_prefers(rounds[-1], best, opt.photometric_tie):
                best = rounds[-1]

        for factor in opt.scan:
            scan(_rescaled(surface, p0[0], factor))
        scanned = best.surface
        for axis in _turn_axes(scanned, p0[0]) if opt.turn_deg else ():
            for angle in opt.turn_deg:
                scan(_turned(scanned, p0[0], axis, math.radians(angle)))
        surface = best.surface
    chart = chart_for(surface, ctx.family, ctx.direction)

    def evaluate(x):
        s = chart.surface(x)
        # the scan's run of the chosen surface is the first evaluation
        result = known.pop(id(surface), None) if np.allclose(x, 0, atol=1e-12) else None
        if result is None:
            result = run(len(rounds) + 1, s)
            rounds.append(round_of(len(rounds) + 1, s, result, float("nan")))
        t = _terms_at(ctx, chart, x, result)
        terms[id(result)] = (chart, t)
        return result, t

    def iterate(evaluate, chart, surface, max_runs, budget):
        nonlocal rounds
        evals, why = solve_joint(
            evaluate,
            chart,
            photometric_criterion,
            extent_m=_extent(ctx, surface),
            max_runs=max_runs,
            tol_m=opt.tol_m,
            max_step_m=opt.max_step_m,
            rtol=opt.rtol,
            tie=opt.photometric_tie,
            project=(lambda x: project_onto(chart, x)) if hard else None,
            log=lambda m: _log.debug("estimate_surface: %s", m),
            line_search=opt.line_search,
            secant_max=opt.secant_max,
        )
        by_track = {id(ev.track): ev for ev in evals}
        rounds = [
            _replace_round(r, by_track[id(r.track)]) if id(r.track) in by_track else r
            for r in rounds
        ]
        if not why.startswith("max_rounds"):
            return EstimateStatus.CONVERGED, why
        last = next(ev for ev in reversed(evals) if ev.accepted)  # solve_joint's current
        return EstimateStatus.MAX_ROUNDS, f"{budget}, Newton step {last.step * 1e3:.3g} mm"

    # the scans count: say the option's budget
    status, why = iterate(
        evaluate, chart, surface, max(1, opt.max_rounds - len(rounds) + (1 if known else 0)),
        f"max_rounds={opt.max_rounds} runs",
    )  # fmt: skip
    if status is EstimateStatus.MAX_ROUNDS:
        why += "; raise max_rounds"
    settled = _choose(rounds, opt, status)
    known_terms = terms.get(id(settled.track))
    free = known_terms is None or known_terms[1].basis.shape[1] > 0
    if opt.refine_runs and free:
        # from the surface the forward runs settled on, steps in both directions (none
        # when frame 0's sites fix the surface: a plane through three of them)
        start = settled.surface
        both = chart_for(start, ctx.family, ctx.direction)
        if hard:
            start = both.surface(project_onto(both, np.zeros(both.k)))
            both = chart_for(start, ctx.family, ctx.direction)

        def evaluate_both(x):
            s = both.surface(x)
            index = len(rounds) + 1
            result = run(index, s)
            back = run(index, s, back_from=result)
            rounds.append(round_of(index, s, result, float("nan"), both_directions=True))
            t = _terms_at(ctx, both, x, result, back)
            terms[id(result)] = (both, t)
            return result, t

        status, why = iterate(
            evaluate_both, both, start, opt.refine_runs,
            f"refine_runs={opt.refine_runs} steps in both directions",
        )  # fmt: skip
        if status is EstimateStatus.MAX_ROUNDS:
            why += "; raise refine_runs"

    def terms_of(r):
        return terms.get(id(r.track))

    return rounds, status, why, terms_of


def _replace_round(r: EstimateRound, ev) -> EstimateRound:
    return EstimateRound(
        r.index, r.surface, r.mean_distance_m, r.max_distance_m, r.fit_rms_m, r.track,
        r.photometric, ev.step, ev.accepted, r.pull_px, r.both_directions,
    )  # fmt: skip


def _uncertainty(ctx: _Context, best: EstimateRound, known):
    """Parameter names and covariance at the chosen round (joint_estimate.JointTerms)."""
    from geotrack.joint_estimate import chart_for

    if known is not None:
        chart, terms = known
    else:
        try:
            chart = chart_for(best.surface, ctx.family, ctx.direction)
        except GeoTrackError:
            return (), None
        terms = _terms_at(ctx, chart, np.zeros(chart.k), best.track)
    return tuple(chart.names), terms.covariance
