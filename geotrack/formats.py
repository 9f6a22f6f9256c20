"""The user's input files (``docs/own_data.md``): first pose, constraints, options, keypoints;
and the per-frame diagnostics table.

Every reader raises one :class:`GeoTrackError` line naming the file, the key and the fix.
The camera file is read by :meth:`geotrack.Camera.load`, the model by
:meth:`geotrack.BodyModel.from_file`.

``q0.json``
    ``{"qpos": [...]}`` (the model's nq numbers in qpos order) or
    ``{"joints": {"name": value, ...}}``: a hinge or slide joint is a number (rad or m), a
    ball joint 4 numbers (quaternion w, x, y, z), a free joint 7 (x, y, z in metres, then
    the quaternion w, x, y, z); joints not named keep the model's default (``qpos0``).
``constraints.json``
    a list of ``{"site": name, "type": "plane" | "sphere" | "cylinder" | "fixed_point" |
    "curve", <the locus constructor's parameters by name>, "weight": w}`` — plane: ``normal``
    (3) and ``offset`` (m), or ``normal`` and ``point``; sphere: ``center``, ``radius``;
    cylinder: ``point``, ``axis``, ``radius``; fixed_point: ``point``; curve: ``a`` and ``b``,
    two surfaces written the same way without ``site``/``weight``. ``weight`` is optional
    (default 1, relative to the pixel block of eq. 9).
``options.json``
    ``{"preset": "default" | "paper" | "legacy", <TrackerOptions field>: value, ...}``.
``priors.json``
    section 3, what is known of surfaces to estimate: a list of ``{"sites": [names] (or
    "site": name), "family": "plane" | "sphere" | "cylinder" | "circle", "direction":
    [x, y, z] (optional, a known direction, see :class:`geotrack.SurfacePrior`), "weight":
    w (optional, default 1: the track with the estimated surfaces)}``.
``estimate_options.json``
    ``{<EstimateOptions field>: value, ...}`` except ``tracker`` (that is ``options.json``).
``keypoints.json``
    ``{"name": [u, v], ...}``: image positions, pixels of the video's first frame, of sites
    or bodies (a body's point is its frame origin, the joint centre).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from geotrack.body_model import BodyModel
from geotrack.errors import GeoTrackError
from geotrack.estimate import FAMILIES, EstimateOptions
from geotrack.io import joint_spec, json_numbers, read_json, write_json
from geotrack.prior import SurfacePrior
from geotrack.surfaces import (
    Curve,
    Cylinder,
    FixedPoint,
    Plane,
    SiteConstraint,
    Sphere,
    locus_to_dict,
)
from geotrack.tracker import FrameDiagnostics, TrackerOptions

__all__ = [
    "load_q0",
    "q0_from_dict",
    "save_q0",
    "load_constraints",
    "constraints_from_list",
    "save_constraints",
    "load_options",
    "options_from_dict",
    "load_priors",
    "priors_from_list",
    "load_estimate_options",
    "estimate_options_from_dict",
    "load_keypoints",
    "keypoints_from_dict",
    "diagnostics_frame",
]

_WIDTH = {"free": 7, "ball": 4, "slide": 1, "hinge": 1}


# -- q0 --------------------------------------------------------------------------------------
def q0_from_dict(d, model: BodyModel, *, source: str = "q0") -> np.ndarray:
    """The first pose (nq,) from ``{"qpos": [...]}`` or ``{"joints": {...}}``."""
    if not isinstance(d, dict) or len(set(d) & {"qpos", "joints"}) != 1 or len(d) != 1:
        raise GeoTrackError(
            f'{source}: expected {{"qpos": [{model.nq} numbers]}} or '
            '{"joints": {"joint name": value, ...}}'
            f"; got {_short(d)}"
        )
    if "qpos" in d:
        q = json_numbers(d["qpos"], source, "qpos")
        if q.shape != (model.nq,):
            raise GeoTrackError(
                f"{source}: 'qpos' must hold {model.nq} numbers (the model's nq, joints "
                f"{model.joint_names} in qpos order); got {q.size}"
            )
        return _check_quaternions(q, model, source)
    joints = d["joints"]
    if not isinstance(joints, dict):
        raise GeoTrackError(f"{source}: 'joints' must be an object {{name: value}}")
    q = np.array(model.model.qpos0, dtype=float)
    spec = {name: (kind, adr) for name, kind, adr in joint_spec(model, model.joint_names)}
    for name, value in joints.items():
        if name not in spec:
            raise GeoTrackError(
                f"{source}: unknown joint {name!r} under 'joints'; the model's joints are "
                f"{model.joint_names}"
            )
        kind, adr = spec[name]
        v = json_numbers(value, source, f"joints.{name}").reshape(-1)
        if v.size != _WIDTH[kind]:
            what = {
                "free": "7 numbers (x, y, z in metres, quaternion w, x, y, z)",
                "ball": "4 numbers (quaternion w, x, y, z)",
                "hinge": "one number (radians)",
                "slide": "one number (metres)",
            }[kind]
            raise GeoTrackError(
                f"{source}: joints.{name} is a {kind} joint and needs {what}; got {v.size}"
            )
        q[adr : adr + v.size] = v
    return _check_quaternions(q, model, source)


def _check_quaternions(q: np.ndarray, model: BodyModel, source: str) -> np.ndarray:
    """Normalise free/ball quaternions; a zero quaternion is an error."""
    for name, kind, adr in joint_spec(model, model.joint_names):
        if kind in ("free", "ball"):
            s = slice(adr + 3, adr + 7) if kind == "free" else slice(adr, adr + 4)
            n = np.linalg.norm(q[s])
            if n < 1e-9:
                raise GeoTrackError(
                    f"{source}: the quaternion of joint {name!r} is zero; write w, x, y, z "
                    "with w = 1 for no rotation"
                )
            q[s] /= n
    return q


def load_q0(path, model: BodyModel) -> np.ndarray:
    """Read a ``q0.json`` file (module docstring) → qpos (nq,)."""
    return q0_from_dict(read_json(path, "q0"), model, source=str(path))


def save_q0(path, model: BodyModel, qpos) -> Path:
    """Write ``{"joints": {...}}`` for ``qpos`` (nq,) (readable by :func:`load_q0`)."""
    q = model.check_qpos(qpos)
    joints = {}
    for name, kind, adr in joint_spec(model, model.joint_names):
        v = q[adr : adr + _WIDTH[kind]]
        joints[name] = float(v[0]) if v.size == 1 else v.tolist()
    return write_json(path, {"joints": joints})


# -- constraints -----------------------------------------------------------------------------
_LOCI = {
    "plane": (Plane, ("normal", "offset")),
    "sphere": (Sphere, ("center", "radius")),
    "cylinder": (Cylinder, ("point", "axis", "radius")),
    "fixed_point": (FixedPoint, ("point",)),
    "curve": (Curve, ("a", "b")),
}


def _locus(d, where: str, *, surface_only: bool = False):
    if not isinstance(d, dict):
        raise GeoTrackError(f"{where}: expected an object with a 'type'; got {_short(d)}")
    kind = d.get("type")
    kinds = ["plane", "sphere", "cylinder"] if surface_only else list(_LOCI)
    if kind not in kinds:
        raise GeoTrackError(f"{where}: 'type' must be one of {kinds}; got {kind!r}")
    cls, params = _LOCI[kind]
    given = {k: v for k, v in d.items() if k not in ("type", "site", "weight")}
    if kind == "plane" and "point" in given and "offset" not in given:
        params = ("normal", "point")
    missing = [k for k in params if k not in given]
    extra = sorted(set(given) - set(params))
    if missing or extra:
        raise GeoTrackError(
            f"{where}: a {kind} takes {', '.join(params)}"
            + (" (or normal and point)" if kind == "plane" else "")
            + (f"; missing {missing}" if missing else "")
            + (f"; unknown {extra}" if extra else "")
        )
    try:
        if kind == "curve":
            return Curve(
                _locus(given["a"], f"{where}.a", surface_only=True),
                _locus(given["b"], f"{where}.b", surface_only=True),
            )
        if params == ("normal", "point"):
            return Plane.through(given["point"], given["normal"])
        return cls(**{k: _param(given[k], where, k) for k in params})
    except GeoTrackError as err:
        if str(err).startswith(where):
            raise
        raise GeoTrackError(f"{where}: {err}") from err


def _param(value, where: str, key: str):
    if isinstance(value, bool) or not isinstance(value, int | float | list):
        raise GeoTrackError(f"{where}: {key!r} must be a number or a list of numbers")
    return json_numbers(value, where, key) if isinstance(value, list) else float(value)


def _objects(items, source: str, what: str):
    """``enumerate(items)`` of a JSON list; anything else is an error naming ``what``."""
    if not isinstance(items, list):
        raise GeoTrackError(f"{source}: expected a list of {what}; got {_short(items)}")
    return enumerate(items)


def constraints_from_list(items, model: BodyModel, *, source: str = "constraints"):
    """Tuple of SiteConstraint from a list of dicts (module docstring); sites are checked
    against ``model``."""
    out = []
    for i, d in _objects(items, source, 'constraints [{"site": ..., "type": ..., ...}]'):
        where = f"{source}: item {i}"
        if not isinstance(d, dict) or "site" not in d:
            raise GeoTrackError(f"{where}: expected an object with 'site' and 'type'")
        site = d["site"]
        if site not in model.site_names:
            raise GeoTrackError(
                f"{where}: unknown site {site!r}; the model's sites are {model.site_names}"
            )
        where = f"{source}: item {i} (site {site!r})"
        weight = d.get("weight", 1.0)
        if isinstance(weight, bool) or not isinstance(weight, int | float) or weight < 0:
            raise GeoTrackError(f"{where}: 'weight' must be a number >= 0; got {weight!r}")
        out.append(SiteConstraint(site, _locus(d, where), float(weight)))
    return tuple(out)


def load_constraints(path, model: BodyModel) -> tuple[SiteConstraint, ...]:
    """Read a ``constraints.json`` file (module docstring)."""
    return constraints_from_list(read_json(path, "constraints"), model, source=str(path))


def save_constraints(path, constraints: Iterable[SiteConstraint]) -> Path:
    """Write constraints in the ``constraints.json`` format."""
    items = [{"site": c.site, **locus_to_dict(c.surface), "weight": c.weight} for c in constraints]
    return write_json(path, items)


# -- options ---------------------------------------------------------------------------------
_PRESETS = {
    "default": TrackerOptions,
    "paper": TrackerOptions.paper,
    "legacy": TrackerOptions.legacy,
}


def options_from_dict(d, *, source: str = "options") -> TrackerOptions:
    """TrackerOptions from ``{"preset": ..., field: value, ...}``."""
    if not isinstance(d, dict):
        raise GeoTrackError(f"{source}: expected a JSON object of TrackerOptions fields")
    d = dict(d)
    preset = d.pop("preset", "default")
    if preset not in _PRESETS:
        raise GeoTrackError(f"{source}: 'preset' must be one of {list(_PRESETS)}; got {preset!r}")
    names = [f.name for f in dataclasses.fields(TrackerOptions)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise GeoTrackError(
            f"{source}: unknown option(s) {unknown}; TrackerOptions fields are {names}"
        )
    try:
        return _PRESETS[preset](**d)
    except GeoTrackError as err:
        raise GeoTrackError(f"{source}: {err}") from err


def load_options(path) -> TrackerOptions:
    """Read an ``options.json`` file (module docstring)."""
    return options_from_dict(read_json(path, "options"), source=str(path))


# -- section 3: priors and estimation options ------------------------------------------------
def priors_from_list(items, model: BodyModel, *, source: str = "priors") -> tuple:
    """Tuple of SurfacePrior from a list of dicts (module docstring), for the families
    section 3 estimates; sites are checked against ``model``."""
    if isinstance(items, dict):
        items = [items]
    if items == []:
        raise GeoTrackError(f"{source}: the list of surface priors is empty; give at least one")
    out = []
    for i, d in _objects(items, source, 'surface priors [{"sites": [...], "family": ...}]'):
        where = f"{source}: item {i}"
        if not isinstance(d, dict):
            raise GeoTrackError(f"{where}: expected an object with 'sites' and 'family'")
        d = dict(d)
        if "site" in d and "sites" not in d:
            d["sites"] = [d.pop("site")]
        unknown = sorted(set(d) - {"sites", "family", "direction", "weight"})
        if unknown:
            raise GeoTrackError(
                f"{where}: unknown key(s) {unknown}; a prior has 'sites' (or 'site'), "
                "'family', 'direction' and 'weight'"
            )
        sites = d.get("sites")
        sites = [sites] if isinstance(sites, str) else sites
        if isinstance(sites, list):
            missing = [x for x in sites if x not in model.site_names]
            if missing:
                raise GeoTrackError(
                    f"{where}: unknown site(s) {missing}; the model's sites are {model.site_names}"
                )
        if d.get("family") in ("point", "contact"):
            raise GeoTrackError(
                f"{where}: family {d['family']!r} is not estimated; give fixed points in "
                f"--constraints (type fixed_point), or use one of {', '.join(FAMILIES)}"
            )
        if "family" in d and d["family"] not in FAMILIES:
            raise GeoTrackError(
                f"{where}: 'family' must be one of {', '.join(FAMILIES)}; got {d['family']!r}"
            )
        if "direction" in d and d["direction"] is not None:
            d["direction"] = tuple(json_numbers(d["direction"], where, "direction").reshape(-1))
        weight = d.get("weight", 1.0)
        if isinstance(weight, bool) or not isinstance(weight, int | float):
            raise GeoTrackError(f"{where}: 'weight' must be a number > 0; got {weight!r}")
        try:
            out.append(SurfacePrior.from_dict({**d, "sites": sites}))
        except GeoTrackError as err:
            raise GeoTrackError(f"{where}: {err}") from None
    taken = [s for p in out for s in p.sites]
    twice = sorted({s for s in taken if taken.count(s) > 1})
    if twice:
        raise GeoTrackError(f"{source}: site(s) {twice} in more than one prior; give each once")
    return tuple(out)


def load_priors(path, model: BodyModel) -> tuple:
    """Read a ``priors.json`` file (module docstring)."""
    return priors_from_list(read_json(path, "priors"), model, source=str(path))


def estimate_options_from_dict(d, tracker: TrackerOptions, *, source: str = "estimate options"):
    """EstimateOptions from ``{field: value, ...}`` (every field but ``tracker``, which is
    given)."""
    if not isinstance(d, dict):
        raise GeoTrackError(f"{source}: expected a JSON object of EstimateOptions fields")
    names = [f.name for f in dataclasses.fields(EstimateOptions) if f.name != "tracker"]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise GeoTrackError(
            f"{source}: unknown option(s) {unknown}; EstimateOptions fields are {names} "
            "(the tracker's options go in --options)"
        )
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}  # scan, turn_deg
    try:
        return EstimateOptions(**values, tracker=tracker)
    except (GeoTrackError, TypeError, ValueError) as err:
        raise GeoTrackError(f"{source}: {err}") from None


def load_estimate_options(path, tracker: TrackerOptions):
    """Read an ``estimate_options.json`` file (module docstring)."""
    return estimate_options_from_dict(
        read_json(path, "estimate options"), tracker, source=str(path)
    )


# -- keypoints -------------------------------------------------------------------------------
def keypoints_from_dict(d, model: BodyModel, *, source: str = "keypoints") -> dict:
    """``{name: (u, v)}`` checked against the model's sites and bodies."""
    if not isinstance(d, dict) or not d:
        raise GeoTrackError(
            f'{source}: expected an object {{"site or body name": [u, v], ...}} with at least '
            "one point"
        )
    names = set(model.site_names) | set(model.body_names)
    out = {}
    for name, uv in d.items():
        if name not in names:
            raise GeoTrackError(
                f"{source}: {name!r} is neither a site nor a body of the model; sites "
                f"{model.site_names}, bodies {model.body_names}"
            )
        p = json_numbers(uv, source, name).reshape(-1)
        if p.shape != (2,):
            raise GeoTrackError(f"{source}: {name!r} must be [u, v] (pixels); got {_short(uv)}")
        out[name] = (float(p[0]), float(p[1]))
    return out


def load_keypoints(path, model: BodyModel) -> dict:
    """Read a ``keypoints.json`` file (module docstring)."""
    return keypoints_from_dict(read_json(path, "keypoints"), model, source=str(path))


# -- diagnostics -----------------------------------------------------------------------------
def diagnostics_frame(diagnostics: Iterable[FrameDiagnostics]) -> pd.DataFrame:
    """One row per frame: ``frame``, ``status`` (OK / DEGRADED / LOST), ``issues`` (codes of
    ``geotrack.ISSUES`` joined by ``;``) and every other FrameDiagnostics field (tuples
    joined by ``;``)."""
    rows = []
    for t, d in enumerate(diagnostics):
        row = {"frame": t}
        for f in dataclasses.fields(d):
            v = getattr(d, f.name)
            if f.name == "status":
                v = v.name
            elif isinstance(v, tuple):
                v = ";".join(map(str, v))
            row[f.name] = v
        rows.append(row)
    df = pd.DataFrame(rows)
    front = ["frame", "status", "issues"]
    return df[front + [c for c in df.columns if c not in front]]


# -- helpers ---------------------------------------------------------------------------------
def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
