"""Estimating a constraint surface during tracking (paper, section 3).

The paper starts from a surface that contains the constrained point's trajectory — fitted
to the site positions of a few key-frame poses, or to the trajectory of a gradient-only
tracking run — and then alternates

1. track the sequence with the surface as constraint (eq. 9),
2. fit a new surface to the site's new trajectory,

for as long as the mean distance between the tracked trajectory and the surface it was
tracked with keeps decreasing. The argument (sec. 3, step 3): a wrong surface conflicts with
the image constraints (eq. 4), so the least-squares solution of eq. (9) leaves the site off
the surface; as the surface approaches the true one both constraints can be met and the
distance shrinks. The surface of the round with the smallest distance is returned with
that round's tracking.

This only works if the constraint weight leaves the image evidence a say: with a very
large weight every surface is met exactly and the distance no longer tells good surfaces
from bad ones — it can keep falling while the surface slides along a poorly determined
direction (a short arc's centre/radius trade-off). And the alternation cannot remove what
the images do not contradict: a tracker's slow drift in weakly observed directions ends up
in the surface (measured: a palm's ~4 mm drift tilted a fitted plane by ~1.2°).

Nothing here reads ground truth: the inputs are the frames, the camera, the body model, the
first pose and the constraint *family*.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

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
from geotrack.surfaces import Curve, Cylinder, Plane, SiteConstraint, Sphere, _unit

__all__ = ["EstimateStatus", "EstimateRound", "SurfaceEstimate", "FAMILIES", "estimate_surface"]

_log = logging.getLogger(__name__)

FAMILIES = ("plane", "sphere", "cylinder", "circle")


class EstimateStatus(enum.Enum):
    """Why the alternation stopped."""

    CONVERGED = "converged"
    """The trajectory-to-surface distance stopped decreasing (sec. 3, step 3)."""
    MAX_ROUNDS = "max_rounds"
    """It was still decreasing after ``max_rounds`` constrained tracking runs."""
    DEGENERATE = "degenerate"
    """A trajectory did not determine a surface of the family (e.g. a site that hardly
    moved); the best surface so far, if any, is returned."""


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
        ``surface``, metres: the paper's stopping quantity.
    fit_rms_m : float
        RMS distance of the points ``surface`` was fitted to (the previous trajectory or the
        key poses), metres; NaN for a surface given as ``initial``.
    track : TrackResult
        The run's result.
    """

    index: int
    surface: object
    mean_distance_m: float
    max_distance_m: float
    fit_rms_m: float
    track: object


@dataclass(frozen=True, eq=False)
class SurfaceEstimate:
    """Result of :func:`estimate_surface`.

    Attributes
    ----------
    surface : Plane, Sphere, Cylinder, Curve or None
        The estimated surface (world frame, metres): the surface of the round with the
        smallest trajectory-to-surface distance. ``Curve(Cylinder, Plane)`` for
        ``family="circle"``. None only if no surface could ever be fitted (status
        DEGENERATE at the start).
    track : TrackResult
        Tracking with ``surface`` as constraint (or the unconstrained start run if
        ``surface`` is None).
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
    """

    surface: object
    track: object
    rounds: tuple[EstimateRound, ...]
    status: EstimateStatus
    best_round: int
    initial_source: str
    initial_track: object
    message: str

    @property
    def distances(self) -> np.ndarray:
        """Mean trajectory-to-surface distance of each round, shape (n_rounds,), metres."""
        return np.array([r.mean_distance_m for r in self.rounds])

    @property
    def surfaces(self) -> tuple:
        """The surface each round was tracked with."""
        return tuple(r.surface for r in self.rounds)


# -- validation ---------------------------------------------------------------------------
def _sites(site, model) -> tuple[str, ...]:
    sites = (site,) if isinstance(site, str) else tuple(site)
    if not sites or not all(isinstance(s, str) for s in sites):
        raise GeoTrackError(
            f"site must be a site name or a non-empty sequence of names; got {site!r}"
        )
    model.site_ids(sites)  # unknown names raise, listing the model's sites
    return sites


def _fitter(family: str, direction, loss: str, f_scale: float) -> Callable[..., SurfaceFit]:
    if family not in FAMILIES:
        raise GeoTrackError(f"family must be one of {', '.join(FAMILIES)}; got {family!r}")
    d = None if direction is None else _unit(direction, "direction")
    if family == "sphere" and d is not None:
        raise GeoTrackError("direction has no meaning for family='sphere'; leave it None")
    loss, f_scale = _robust(loss, f_scale)  # fail before the first tracking run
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


def _trajectory(qpos, model, sites) -> np.ndarray:
    """Site positions of every frame, stacked: ((T * k), 3), metres, world frame."""
    return np.concatenate([model.site_positions(model.check_qpos(q), sites) for q in qpos])


def _constraints(surface, sites, weight) -> tuple[SiteConstraint, ...]:
    parts = (surface.a, surface.b) if isinstance(surface, Curve) else (surface,)
    return tuple(SiteConstraint(s, part, weight) for s in sites for part in parts)


# -- the alternation ------------------------------------------------------------------------
def estimate_surface(
    frames,
    camera,
    model,
    q0,
    *,
    site: str | Sequence[str],
    family: str,
    initial=None,
    weight: float = 0.3,
    options=None,
    max_rounds: int = 10,
    key_poses=None,
    direction=None,
    constraints: Sequence[SiteConstraint] = (),
    rtol: float = 0.01,
    loss: str = "soft_l1",
    f_scale: float = 0.01,
    callback: Callable[[int, int], None] | None = None,
    anchor_first: bool = True,
) -> SurfaceEstimate:
    """Estimate a constraint surface and the motion together (sec. 3).

    Parameters
    ----------
    frames : ndarray of shape (T, H, W, 3), uint8
        The video, as for :func:`geotrack.track`.
    camera : Camera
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
    initial : Plane, Sphere, Cylinder or Curve(Cylinder, Plane), optional
        A first surface; skips the start run.
    weight : float
        Weight ``w_i`` of every constraint row (eq. 9), relative to the pixel block (see
        :class:`geotrack.SiteConstraint`). Keep it moderate (module docstring): on the test
        arm's door-like circle, w = 0.3 moved the hinge axis from 7.7 to 3.4 mm off and the
        radius error from 7.4 to 0.9 mm, while w = 1 let the circle slide to 14 mm / 13 mm
        with the distance still falling (tests/geotrack/test_estimate.py).
    options : TrackerOptions, optional
        Tracker options for every run.
    max_rounds : int
        Largest number of constrained tracking runs.
    key_poses : array_like of shape (K, nq), optional
        Poses of key frames from model fitting; the first surface is fitted to their site
        positions (used only when ``initial`` is None).
    direction : array_like of shape (3,), optional
        A known direction, world frame: for "plane" the fixed normal (only the offset is
        estimated); for "circle" the fixed normal of the circle's plane, i.e. the cylinder
        axis (the door: ``(0, 0, 1)``, a horizontal plane at handle height around a
        vertical hinge); for "cylinder" a hint for the axis, refined. Not for "sphere".
    constraints : sequence of SiteConstraint
        Other, known constraints applied in every run (including the start run).
    rtol : float
        The distance "decreases" only if it falls by more than this fraction.
    loss, f_scale
        Robust loss and its scale in metres for the surface fits (:mod:`geotrack.fitting`).
    callback : callable, optional
        ``callback(run, frame_index)`` after every tracked frame; ``run`` is 0 for the
        start run and k ≥ 1 for the k-th constrained run.
    anchor_first : bool
        The first pose ``q0`` is known, so every fit also passes through the sites' frame-0
        positions, weighted as much as the whole tracked trajectory. Without it a surface
        fitted to a drifting start run can miss the hand's known first position, and the
        constraint then pulls the hand off it in frame 1.

    Returns
    -------
    SurfaceEstimate

    Raises
    ------
    GeoTrackError
        Bad arguments, or ``key_poses`` that do not determine a surface of the family.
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
        initial=initial,
        weight=weight,
        options=options,
        max_rounds=max_rounds,
        key_poses=key_poses,
        direction=direction,
        constraints=constraints,
        rtol=rtol,
        loss=loss,
        f_scale=f_scale,
        callback=callback,
        anchor_first=anchor_first,
    )


def _estimate(
    track_fn,
    frames,
    camera,
    model,
    q0,
    *,
    site,
    family,
    initial,
    weight,
    options,
    max_rounds,
    key_poses,
    direction,
    constraints,
    rtol,
    loss,
    f_scale,
    callback,
    anchor_first=True,
) -> SurfaceEstimate:
    """:func:`estimate_surface` with the tracking function passed in."""
    sites = _sites(site, model)
    fit_points = _fitter(family, direction, loss, f_scale)
    q0 = model.check_qpos(q0, "q0")
    anchor = _trajectory(q0[None], model, sites) if anchor_first else np.empty((0, 3))

    def fit(points):
        # The first pose is known exactly, so the surface passes through the sites' frame-0
        # positions: they count as much as the whole tracked trajectory in every fit.
        repeats = max(1, len(points) // max(1, len(anchor)))
        return fit_points(np.concatenate([points, np.repeat(anchor, repeats, axis=0)]))

    if isinstance(max_rounds, bool) or not isinstance(max_rounds, int | np.integer):
        raise GeoTrackError(f"max_rounds must be an integer >= 1; got {max_rounds!r}")
    if max_rounds < 1:
        raise GeoTrackError(f"max_rounds must be >= 1; got {max_rounds}")
    if not (np.isfinite(rtol) and 0 <= rtol < 1):
        raise GeoTrackError(f"rtol must be in [0, 1); got {rtol!r}")
    extra = tuple(constraints)
    if not all(isinstance(c, SiteConstraint) for c in extra):
        raise GeoTrackError("constraints must be a sequence of geotrack.SiteConstraint")
    if not (np.isfinite(weight) and weight > 0):
        raise GeoTrackError(f"weight must be a positive number; got {weight!r}")

    def run(index, surface):
        cons = extra if surface is None else extra + _constraints(surface, sites, weight)
        cb = None if callback is None else (lambda i: callback(index, i))
        return track_fn(frames, camera, model, q0, constraints=cons, options=options, callback=cb)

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
                None, initial_track, (), status, 0, source, initial_track, message
            )
        surface, fit_rms = first.surface, first.rms

    rounds: list[EstimateRound] = []
    status, message = EstimateStatus.MAX_ROUNDS, ""
    for index in range(1, max_rounds + 1):
        result = run(index, surface)
        points = _trajectory(result.qpos, model, sites)
        dist = surface.distance(points)
        rounds.append(
            EstimateRound(index, surface, float(dist.mean()), float(dist.max()), fit_rms, result)
        )
        if len(rounds) > 1 and rounds[-1].mean_distance_m >= (1 - rtol) * min(
            r.mean_distance_m for r in rounds[:-1]
        ):
            status = EstimateStatus.CONVERGED
            message = (
                f"trajectory-to-surface distance stopped decreasing at round {index} "
                f"({rounds[-1].mean_distance_m * 1e3:.3g} mm)"
            )
            break
        if index == max_rounds:
            break
        try:
            refit = fit(points)
        except DegenerateFitError as exc:
            status = EstimateStatus.DEGENERATE
            message = f"round {index}'s trajectory gives no {family}: {exc}"
            break
        surface, fit_rms = refit.surface, refit.rms
    if status is EstimateStatus.MAX_ROUNDS:
        message = (
            f"trajectory-to-surface distance still decreasing after max_rounds={max_rounds} "
            f"({rounds[-1].mean_distance_m * 1e3:.3g} mm); raise max_rounds"
        )
    if status is not EstimateStatus.CONVERGED:
        _log.warning("estimate_surface: %s", message)
    best = min(rounds, key=lambda r: r.mean_distance_m)
    return SurfaceEstimate(
        best.surface, best.track, tuple(rounds), status, best.index, source, initial_track, message
    )
