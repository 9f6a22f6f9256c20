"""The registry of tracking methods compared by the experiments.

A method turns a rendered sequence into an estimated ``qpos`` trajectory. It may read only
what a real user has: the frames, the camera, the body model, the first pose ``qpos[0]``
and either the constraint description (``ctx.constraints``, the true loci: what the
"constrained" methods are told) or the prior (``ctx.prior``: which sites share a surface,
its family, known directions; what surface estimation starts from) — never the later
ground truth. ``Method.reads`` declares which of the two a method reads;
tests/experiments/test_honest.py runs every method with the others made unreadable.
Names are stable ids (they are column values in every results table).

Adding a method is one line::

    register(Method("klt-constrained", "KLT features, model fit, constraints",
                    _baseline("klt", True), reads=CONSTRAINTS))

``Method.fn(ctx) -> MethodOutput``; ``ctx.callback(frame_index, run=0)`` must be called after
every frame (it drives the progress bar; ``run`` counts repeated passes over the video).

Several cameras: a method registered with ``views=True`` takes, for a render of N > 1
cameras, ``ctx.frames`` as a tuple of N clips and ``ctx.camera`` as a tuple of N cameras
(the convention of ``geotrack.track``); with one camera it gets one clip and one Camera as
always. :func:`get_methods` refuses the others for N > 1.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import geotrack
from geotrack.errors import GeoTrackError
from geotrack.estimate import EstimateOptions
from geotrack.surfaces import Curve, FixedPoint, SiteConstraint

__all__ = [
    "MethodContext",
    "MethodOutput",
    "Method",
    "METHODS",
    "register",
    "get_methods",
    "CONSTRAINTS",
    "PRIOR",
    "site_groups",
    "true_locus",
]


@dataclass(frozen=True)
class MethodContext:
    """Everything a method may use.

    Attributes
    ----------
    frames : ndarray of shape (T, H, W, 3) uint8, or a tuple of them
        The video; with several cameras (only for a method with ``views``) one clip per
        camera, synchronised, in the order of ``camera``.
    camera : geotrack.Camera, or a tuple of them
        The calibrated camera; with several cameras one per clip of ``frames``.
    model : geotrack.BodyModel
    q0 : ndarray of shape (nq,)
        The first pose (the only ground truth a tracker reads).
    constraints : tuple of geotrack.SiteConstraint
        The scene's known constraint description (the true loci).
    prior : tuple of geotrack.SurfacePrior
        What a user knows about the surfaces without their values (sec. 3).
    callback : callable(frame_index, run=0) or None
    weight_scale : float
        Multiplies every constraint weight (the weight ablation).
    options_overrides : dict
        ``dataclasses.replace`` keyword arguments applied to the method's TrackerOptions
        (the component ablation).
    fps : float
        The video's frame rate (a user knows it from the video file).
    """

    frames: np.ndarray
    camera: Any
    model: Any
    q0: np.ndarray
    constraints: tuple
    prior: tuple = ()
    callback: Callable[..., None] | None = None
    weight_scale: float = 1.0
    options_overrides: dict = field(default_factory=dict)
    fps: float = 30.0

    def scaled_constraints(self, constraints=None) -> tuple:
        cons = self.constraints if constraints is None else constraints
        return tuple(dataclasses.replace(c, weight=c.weight * self.weight_scale) for c in cons)

    def options(self, base):
        if not self.options_overrides:
            return base
        names = {f.name for f in dataclasses.fields(base)}
        unknown = sorted(set(self.options_overrides) - names)
        if unknown:
            raise GeoTrackError(
                f"TrackerOptions has no field(s) {unknown}; its fields are {sorted(names)}"
            )
        return dataclasses.replace(base, **self.options_overrides)


@dataclass(frozen=True)
class MethodOutput:
    """What a method returns.

    Attributes
    ----------
    qpos : ndarray of shape (T, nq)
    seconds : ndarray of shape (T,)
        Wall-clock time per frame (frame 0, the given pose, may be 0).
    status : tuple of str, length T
        Per-frame solver status names ("" where a method has none).
    iterations : ndarray of shape (T,), int (−1 where a method has none)
    surfaces : tuple of dict
        For surface-estimating methods: one dict per (surface, round) with keys ``site``
        (the sites sharing the surface joined by "+"),
        ``round``, ``distance_m`` and ``surface`` (a geotrack locus); else empty.
    note : str
        A method's own summary (the surface estimation's stop status and message).
    diagnostics : dict of str to ndarray of shape (T,)
        The tracker's per-frame evidence (``geotrack.FrameDiagnostics`` fields other than
        the ones above; tuples joined by "|"), for the loss-detector study.
    """

    qpos: np.ndarray
    seconds: np.ndarray
    status: tuple
    iterations: np.ndarray
    surfaces: tuple = ()
    note: str = ""
    diagnostics: dict = field(default_factory=dict)


#: ``Method.reads`` values: the context fields beyond frames, camera, model and q0.
CONSTRAINTS = frozenset({"constraints"})
PRIOR = frozenset({"prior"})


@dataclass(frozen=True)
class Method:
    """A registered method: ``fn(ctx)`` reads ``ctx.constraints`` / ``ctx.prior`` only if
    named in ``reads`` (checked by tests/experiments/test_honest.py); with ``views`` it also
    tracks several cameras at once (``ctx.frames`` and ``ctx.camera`` tuples, one per
    camera), without it one camera only."""

    name: str
    description: str
    fn: Callable[[MethodContext], MethodOutput]
    reads: frozenset = frozenset()
    views: bool = False


METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (names must be unique)."""
    if method.name in METHODS:
        raise GeoTrackError(f"method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def get_methods(names=None, *, n_cameras: int = 1) -> list[Method]:
    """The methods called ``names`` (all registered ones if None), in the order given.

    With ``n_cameras`` > 1 only methods with ``views`` qualify: None means all of those,
    and a named method without ``views`` is an error naming it and the ones that qualify.
    """
    if names is None:
        return [m for m in METHODS.values() if m.views or n_cameras == 1]
    unknown = [n for n in names if n not in METHODS]
    if unknown:
        raise GeoTrackError(f"unknown method(s) {unknown}; valid methods are {', '.join(METHODS)}")
    single = [n for n in names if n_cameras > 1 and not METHODS[n].views]
    if single:
        several = [m.name for m in METHODS.values() if m.views]
        raise GeoTrackError(
            f"method(s) {', '.join(single)} track one camera only; with {n_cameras} cameras "
            f"use {', '.join(several)} (e.g. --methods gradient,constrained)"
        )
    return [METHODS[n] for n in names]


_OWN_COLUMNS = ("status", "seconds", "iterations")


def _diagnostic_columns(diags) -> dict:
    """Per-frame columns of every FrameDiagnostics field (tuples joined by "|")."""
    if not diags or not dataclasses.is_dataclass(diags[0]):
        return {}
    cols = {}
    for f in dataclasses.fields(diags[0]):
        if f.name in _OWN_COLUMNS:
            continue
        values = [getattr(d, f.name, None) for d in diags]
        if isinstance(values[0], tuple):
            values = ["|".join(map(str, v or ())) for v in values]
        cols[f.name] = np.array(values)
    return cols


def _from_track(result, surfaces=()) -> MethodOutput:
    diags = result.diagnostics
    return MethodOutput(
        diagnostics=_diagnostic_columns(diags),
        qpos=np.asarray(result.qpos, dtype=float),
        seconds=np.array([float(getattr(d, "seconds", np.nan)) for d in diags]),
        status=tuple(
            getattr(getattr(d, "status", ""), "name", str(getattr(d, "status", ""))) for d in diags
        ),
        iterations=np.array([int(getattr(d, "iterations", -1)) for d in diags]),
        surfaces=tuple(surfaces),
    )


def _tracker(options: Callable[[], Any], use_constraints: bool, check: bool = False):
    """geotrack.track with ``options()``; one camera or several (``ctx.frames`` and
    ``ctx.camera`` are passed on as they are: geotrack.track takes both forms). ``check``:
    the scene's constraints go in as ``checks`` (reported, not enforced)."""

    def fn(ctx: MethodContext) -> MethodOutput:
        result = geotrack.track(
            ctx.frames,
            ctx.camera,
            ctx.model,
            ctx.q0,
            constraints=ctx.scaled_constraints() if use_constraints else (),
            checks=tuple(ctx.constraints) if check else (),
            options=ctx.options(options()),
            callback=ctx.callback,
        )
        return _from_track(result)

    return fn


def _baseline(name: str, use_constraints: bool):
    """A ``geotrack.baselines.BASELINES`` entry (flow or features, then a model fit)."""

    def fn(ctx: MethodContext) -> MethodOutput:
        from geotrack.baselines import BASELINES

        cons = ctx.scaled_constraints() if use_constraints else ()
        result = BASELINES[name](
            ctx.frames, ctx.camera, ctx.model, ctx.q0, constraints=cons, callback=ctx.callback
        )
        return _from_track(result)

    return fn


# -- section 3: surfaces estimated during tracking ---------------------------------------


def site_groups(constraints) -> dict[str, list]:
    """Constraints grouped by site name, in first-appearance order (for scoring)."""
    groups: dict[str, list] = {}
    for c in constraints:
        groups.setdefault(c.site, []).append(c)
    return groups


def true_locus(loci):
    """One locus for a site's list of loci (two surfaces → their Curve), for scoring."""
    if len(loci) == 1:
        return loci[0]
    if len(loci) == 2:
        return Curve(loci[0], loci[1])
    raise GeoTrackError(f"a site with {len(loci)} constraint loci is not supported (1 or 2)")


def _fixed_at_start(ctx: MethodContext, prior) -> tuple:
    """A "point" prior's sites fixed where the given first pose puts them."""
    points = ctx.model.site_positions(ctx.q0, prior.sites)
    weight = prior.weight * ctx.weight_scale
    return tuple(
        SiteConstraint(s, FixedPoint(p), weight) for s, p in zip(prior.sites, points, strict=True)
    )


_ESTIMATE_WEIGHT = EstimateOptions().weight


def contact_options(ctx: MethodContext, **changes) -> geotrack.ContactOptions | None:
    """Automatic contacts for the scene's "contact" prior (None without one): its sites,
    the video's frame rate, and the ground with the prior's upward normal through the
    lowest of the sites at the given first pose (a foot on the ground in frame 0)."""
    priors = [p for p in ctx.prior if p.family == "contact"]
    if not priors:
        return None
    if len(priors) > 1:
        raise GeoTrackError(
            f"{len(priors)} 'contact' priors; give every contact site in one (one ground)"
        )
    (prior,) = priors
    ground = None
    if prior.direction is not None:
        n = np.asarray(prior.direction)
        heights = ctx.model.site_positions(ctx.q0, prior.sites) @ n
        ground = geotrack.Plane(n, float(np.min(heights)))
    weight = prior.weight * ctx.weight_scale
    return geotrack.ContactOptions(prior.sites, ctx.fps, ground, weight=weight, **changes)


def _estimated(ctx: MethodContext) -> MethodOutput:
    """Default tracker + surfaces estimated by geotrack.estimate_surface (section 3).

    Reads the prior only (``ctx.prior``), never ``ctx.constraints``: each SurfacePrior
    gives the sites sharing one surface (the skier's four ski points on one slope, fitted
    to the union of their trajectories), its family and any known direction (the door's
    circle is known to be horizontal — "the horizontal plane at the handle's height",
    paper sec. 4.2 — while its centre, radius and height are estimated). A "point" prior
    (planted feet) is no estimate: its sites are fixed where ``q0`` puts them, in every run.

    Several cameras: ``ctx.frames`` and ``ctx.camera`` (tuples, one per view) go to
    estimate_surface and to the final track as they are; every run uses all views.

    The estimation is estimate_surface's default (``EstimateOptions()``: the joint
    estimation of the poses and the surface by Gauss–Newton steps on the surface, the
    surface of the run nearest the joint problem's stationary point), with its constraint
    weight — one that leaves the image evidence a say — times ``ctx.weight_scale``. The
    start is a gradient-only run. Several surfaces are estimated one after the other, each
    with the surfaces estimated before as known constraints (geotrack.estimate_surfaces).
    The method's result is one more track with every estimated surface at the prior's
    weight (the user's trust in the fact, as the scene's constraints carry for
    "constrained"), so that with the scenes' equal weights the two methods differ only in
    the surfaces. The note names the method and criterion and the surface parameters'
    standard deviations. The final track is reviewed by each estimate
    (:meth:`geotrack.SurfaceEstimate.review`): where the image disputes an estimated
    surface, every frame is DEGRADED. The time per frame is the total over all runs / T.
    """
    fixed = tuple(c for p in ctx.prior if p.family == "point" for c in _fixed_at_start(ctx, p))
    contacts = contact_options(ctx)
    surfaces = [p for p in ctx.prior if p.family not in ("point", "contact")]
    options = ctx.options(geotrack.TrackerOptions())
    t0 = time.perf_counter()
    callback = None if ctx.callback is None else (lambda _, run, i: ctx.callback(i, run))
    estimates = geotrack.estimate_surfaces(
        ctx.frames,
        ctx.camera,
        ctx.model,
        ctx.q0,
        surfaces,
        constraints=fixed,
        options=EstimateOptions(weight=_ESTIMATE_WEIGHT * ctx.weight_scale, tracker=options),
        callback=callback,
    )
    final = geotrack.surface_constraints(estimates, surfaces, ctx.weight_scale)
    rounds: list[dict] = []
    notes: list[str] = []
    for prior, est in zip(surfaces, estimates, strict=True):
        sites = prior.sites
        for r in est.rounds:  # one row per shared surface; "a+b" names its sites
            rounds.append(
                {
                    "site": "+".join(sites),
                    "round": r.index,
                    "distance_m": r.mean_distance_m,
                    "max_distance_m": r.max_distance_m,
                    "surface": r.surface,
                    "best": r.index == est.best_round,
                    "status": est.status.name,
                    "photometric": r.photometric,
                    "newton_step_m": r.newton_step_m,
                    "accepted": r.accepted,
                    "pull_px": r.pull_px,
                    "both_directions": r.both_directions,
                    "method": est.method,
                    "criterion": est.criterion,
                }
            )
        std = ", ".join(
            f"{k} {1e3 * v:.2g} {'mrad' if k.startswith('tilt') else 'mm'}"
            for k, v in est.std.items()
        )
        notes.append(
            f"{'+'.join(sites)}: {est.status.name} ({est.method}, {est.criterion}: "
            f"{est.message}{'; std ' + std if std else ''})"
        )
    if contacts is not None:
        notes.append(f"contacts found during the final track: {', '.join(contacts.sites)}")
    elif not surfaces:
        notes.append("no surface in the prior to estimate: tracked with the known points only")
    # The final track uses the estimated surfaces at the prior's weights (section 3
    # estimates with the lower weight that lets the images disagree with a wrong surface).
    final_run = len(rounds) + len(surfaces)  # the progress bar's run label
    result = geotrack.track(
        ctx.frames,
        ctx.camera,
        ctx.model,
        ctx.q0,
        constraints=fixed + final,
        options=options,
        callback=None if ctx.callback is None else (lambda i: ctx.callback(i, final_run)),
        contacts=contacts,
    )
    for est in estimates:  # a surface the image disputes makes every frame DEGRADED
        if est.surface is not None:
            result = est.review(result)
    out = dataclasses.replace(_from_track(result, rounds), note="; ".join(notes))
    total = time.perf_counter() - t0
    return dataclasses.replace(out, seconds=np.full(len(out.qpos), total / len(out.qpos)))


register(
    Method(
        "paper-gradient",
        "paper's literal method (TrackerOptions.paper()), gradient constraint only",
        _tracker(lambda: geotrack.TrackerOptions.paper(), False),
        views=True,
    )
)
register(
    Method(
        "paper-constrained",
        "paper's literal method + the scene's constraints (eq. 9)",
        _tracker(lambda: geotrack.TrackerOptions.paper(), True),
        reads=CONSTRAINTS,
        views=True,
    )
)
register(
    Method(
        "gradient",
        "robust default tracker, gradient constraint only (the scene's constraints are "
        "checked, not enforced)",
        _tracker(lambda: geotrack.TrackerOptions(), False, check=True),
        reads=CONSTRAINTS,
        views=True,
    )
)
register(
    Method(
        "constrained",
        "robust default tracker + the scene's known constraints",
        _tracker(lambda: geotrack.TrackerOptions(), True),
        reads=CONSTRAINTS,
        views=True,
    )
)
register(
    Method(
        "estimated",
        "robust default tracker + surfaces estimated during tracking "
        "(section 3, from a gradient-only start)",
        _estimated,
        reads=PRIOR,
        views=True,
    )
)
register(
    Method(
        "dis-medium",
        "baseline: OpenCV DIS (medium) dense flow, then model fit",
        _baseline("dis-medium", False),
    )
)
register(
    Method(
        "dis-medium-constrained",
        "baseline: DIS (medium) flow + model fit + the scene's constraints",
        _baseline("dis-medium", True),
        reads=CONSTRAINTS,
    )
)
register(Method("klt", "baseline: KLT features, then model fit", _baseline("klt", False)))
register(
    Method(
        "klt-constrained",
        "baseline: KLT features + model fit + the scene's constraints",
        _baseline("klt", True),
        reads=CONSTRAINTS,
    )
)
