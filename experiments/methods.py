"""The registry of tracking methods compared by the experiments.

A method turns a rendered sequence into an estimated ``qpos`` trajectory. It may read only
what the tracker is allowed to know: the frames, the camera, the body model, the first
pose ``qpos[0]`` and the constraint description — never the later ground truth. Names
are stable ids (they are column values in every results table).

Adding a method is one line::

    register(Method("klt-constrained", "KLT features, model fit, constraints",
                    _baseline("klt", True)))

``Method.fn(ctx) -> MethodOutput``; ``ctx.callback(frame_index, run=0)`` must be called after
every frame (it drives the progress bar; ``run`` counts repeated passes over the video).
"""

from __future__ import annotations

import dataclasses
import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import geotrack
from geotrack.errors import GeoTrackError
from geotrack.estimate import estimate_surface
from geotrack.surfaces import Curve, Plane, SiteConstraint, locus_to_dict

__all__ = [
    "MethodContext",
    "MethodOutput",
    "Method",
    "METHODS",
    "register",
    "get_methods",
    "site_groups",
    "surface_family",
    "true_locus",
]


@dataclass(frozen=True)
class MethodContext:
    """Everything a method may use.

    Attributes
    ----------
    frames : ndarray of shape (T, H, W, 3) uint8
    camera : geotrack.Camera
    model : geotrack.BodyModel
    q0 : ndarray of shape (nq,)
        The first pose (the only ground truth a tracker reads).
    constraints : tuple of geotrack.SiteConstraint
        The scene's known constraint description.
    callback : callable(frame_index, run=0) or None
    weight_scale : float
        Multiplies every constraint weight (the weight ablation).
    options_overrides : dict
        ``dataclasses.replace`` keyword arguments applied to the method's TrackerOptions
        (the component ablation).
    """

    frames: np.ndarray
    camera: Any
    model: Any
    q0: np.ndarray
    constraints: tuple
    callback: Callable[..., None] | None = None
    weight_scale: float = 1.0
    options_overrides: dict = field(default_factory=dict)

    def scaled_constraints(self, constraints=None) -> tuple:
        cons = self.constraints if constraints is None else constraints
        return tuple(SiteConstraint(c.site, c.surface, c.weight * self.weight_scale) for c in cons)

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
    """

    qpos: np.ndarray
    seconds: np.ndarray
    status: tuple
    iterations: np.ndarray
    surfaces: tuple = ()
    note: str = ""


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    fn: Callable[[MethodContext], MethodOutput]


METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (names must be unique)."""
    if method.name in METHODS:
        raise GeoTrackError(f"method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def get_methods(names=None) -> list[Method]:
    """The methods called ``names`` (all registered ones if None), in the order given."""
    if names is None:
        return list(METHODS.values())
    unknown = [n for n in names if n not in METHODS]
    if unknown:
        raise GeoTrackError(f"unknown method(s) {unknown}; valid methods are {', '.join(METHODS)}")
    return [METHODS[n] for n in names]


def _from_track(result, surfaces=()) -> MethodOutput:
    diags = result.diagnostics
    return MethodOutput(
        qpos=np.asarray(result.qpos, dtype=float),
        seconds=np.array([float(getattr(d, "seconds", np.nan)) for d in diags]),
        status=tuple(
            getattr(getattr(d, "status", ""), "name", str(getattr(d, "status", ""))) for d in diags
        ),
        iterations=np.array([int(getattr(d, "iterations", -1)) for d in diags]),
        surfaces=tuple(surfaces),
    )


def _tracker(options: Callable[[], Any], use_constraints: bool):
    def fn(ctx: MethodContext) -> MethodOutput:
        cons = ctx.scaled_constraints() if use_constraints else ()
        result = geotrack.track(
            ctx.frames,
            ctx.camera,
            ctx.model,
            ctx.q0,
            constraints=cons,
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
    """Constraints grouped by site name, in first-appearance order."""
    groups: dict[str, list] = {}
    for c in constraints:
        groups.setdefault(c.site, []).append(c)
    return groups


def _flat_loci(loci) -> list:
    """The surfaces of a site's loci, a Curve split into its two surfaces."""
    flat = []
    for locus in loci:
        flat.extend([locus.a, locus.b] if isinstance(locus, Curve) else [locus])
    return flat


def surface_family(loci) -> str:
    """The estimate_surface family whose shape matches a site's true loci.

    One Plane → "plane", one Sphere → "sphere", one Cylinder → "cylinder", a Cylinder and
    a Plane (the door handle's arc) or a Curve of them → "circle".
    """
    kinds = sorted(type(s).__name__ for s in _flat_loci(loci))
    families = {
        ("Plane",): "plane",
        ("Sphere",): "sphere",
        ("Cylinder",): "cylinder",
        ("Cylinder", "Plane"): "circle",
    }
    if tuple(kinds) not in families:
        raise GeoTrackError(
            f"no surface family for constraint loci {kinds}; expected one Plane, Sphere or "
            f"Cylinder, or a Cylinder with a Plane"
        )
    return families[tuple(kinds)]


def true_locus(loci):
    """One locus for a site's list of loci (two surfaces → their Curve)."""
    if len(loci) == 1:
        return loci[0]
    if len(loci) == 2:
        return Curve(loci[0], loci[1])
    raise GeoTrackError(f"a site with {len(loci)} constraint loci is not supported (1 or 2)")


def _as_constraints(site: str, surface, weight: float) -> tuple:
    """SiteConstraint(s) for an estimated surface: a Curve is applied as its two surfaces."""
    if isinstance(surface, Curve):
        return (SiteConstraint(site, surface.a, weight), SiteConstraint(site, surface.b, weight))
    return (SiteConstraint(site, surface, weight),)


_ESTIMATE_WEIGHT = float(inspect.signature(estimate_surface).parameters["weight"].default)


def _estimated(ctx: MethodContext) -> MethodOutput:
    """Default tracker + surfaces estimated by geotrack.estimate_surface (section 3).

    The constraint weight is estimate_surface's own default (measured by its author: a
    weight that leaves the image evidence a say, so the trajectory-to-surface distance
    can tell good surfaces from bad), times ``ctx.weight_scale``. Sites on the same true
    locus (the skier's four ski points on one slope) share one estimated surface, fitted to
    the union of their trajectories; the family (plane, circle, ...) is what is taken
    from the constraint description, plus, for a circle, the normal of its plane: the door's
    description is "the horizontal plane at the handle's height" (paper, sec. 4.2), so the
    circle is known to be horizontal while its centre, radius and height are estimated. The
    start is a gradient-only run. Several such groups are estimated one after the other,
    each with the surfaces estimated before as known constraints. The method's result is
    one more track with every estimated surface at the scene's own weights (as
    "constrained" uses), so the two methods differ only in the surfaces. The time per frame
    is the total over all runs / T.
    """
    groups: dict[str, list] = {}
    for site, cons in site_groups(ctx.constraints).items():
        key = repr([locus_to_dict(c.surface) for c in cons])
        groups.setdefault(key, []).append((site, cons))
    options = ctx.options(geotrack.TrackerOptions())
    rounds: list[dict] = []
    notes: list[str] = []
    known: tuple = ()
    result = None
    t0 = time.perf_counter()
    for members in groups.values():
        sites = tuple(site for site, _ in members)
        loci = [c.surface for c in members[0][1]]
        weight = _ESTIMATE_WEIGHT * ctx.weight_scale
        family = surface_family(loci)
        direction = None
        if family == "circle":
            plane = next(locus for locus in _flat_loci(loci) if isinstance(locus, Plane))
            direction = plane.normal
        callback = None if ctx.callback is None else (lambda run, i: ctx.callback(i, run))
        est = estimate_surface(
            ctx.frames,
            ctx.camera,
            ctx.model,
            ctx.q0,
            site=sites if len(sites) > 1 else sites[0],
            family=family,
            direction=direction,
            weight=weight,
            options=options,
            constraints=known,
            callback=callback,
        )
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
                }
            )
        if est.surface is not None:
            known = known + tuple(c for s in sites for c in _as_constraints(s, est.surface, weight))
        result = est.track
        notes.append(f"{'+'.join(sites)}: {est.status.name} ({est.message})")
    if known:
        # The final track uses the estimated surfaces at the scene's own weights, so that
        # "estimated" differs from "constrained" only in the surfaces (section 3 estimates
        # with the lower weight that lets the images disagree with a wrong surface).
        scene_weight = {c.site: c.weight * ctx.weight_scale for c in ctx.constraints}
        final = tuple(SiteConstraint(c.site, c.surface, scene_weight[c.site]) for c in known)
        final_run = len(rounds) + len(groups)  # the progress bar's run label
        result = geotrack.track(
            ctx.frames,
            ctx.camera,
            ctx.model,
            ctx.q0,
            constraints=final,
            options=options,
            callback=None if ctx.callback is None else (lambda i: ctx.callback(i, final_run)),
        )
    out = dataclasses.replace(_from_track(result, rounds), note="; ".join(notes))
    total = time.perf_counter() - t0
    return dataclasses.replace(out, seconds=np.full(len(out.qpos), total / len(out.qpos)))


register(
    Method(
        "paper-gradient",
        "paper's literal method (TrackerOptions.paper()), gradient constraint only",
        _tracker(lambda: geotrack.TrackerOptions.paper(), False),
    )
)
register(
    Method(
        "paper-constrained",
        "paper's literal method + the scene's constraints (eq. 9)",
        _tracker(lambda: geotrack.TrackerOptions.paper(), True),
    )
)
register(
    Method(
        "gradient",
        "robust default tracker, gradient constraint only",
        _tracker(lambda: geotrack.TrackerOptions(), False),
    )
)
register(
    Method(
        "constrained",
        "robust default tracker + the scene's known constraints",
        _tracker(lambda: geotrack.TrackerOptions(), True),
    )
)
register(
    Method(
        "estimated",
        "robust default tracker + surfaces estimated during tracking "
        "(section 3, from a gradient-only start)",
        _estimated,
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
    )
)
register(Method("klt", "baseline: KLT features, then model fit", _baseline("klt", False)))
register(
    Method(
        "klt-constrained",
        "baseline: KLT features + model fit + the scene's constraints",
        _baseline("klt", True),
    )
)
