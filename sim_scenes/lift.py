"""Lift scene: a person squats at a box, takes it by its two side handles and stands up with it.

The box (``lift.xml``) stands on the floor ``z = 0`` in front of the person, who faces +x;
it rides a vertical slide joint ``box_lift`` (its height above the floor), so each handle
centre moves on a vertical line. The left handle (+y) is at ``(handle_x, +handle_y)``,
the right one at ``(handle_x, -handle_y)``, and the grip sites are put exactly on them in
every frame:

    grip_l on  x = handle_x  and  y = +handle_y   (a Curve of two vertical planes)
    grip_r on  x = handle_x  and  y = -handle_y

The feet are planted for the whole clip: the heel and toe sites of both feet stay at
their frame-0 positions (FixedPoints), the soles flat on the floor.

Motion: the clip starts in the squat with both hands on the handles and the box on the
floor; after a seeded pause the box rises by ``lift_m`` (C2 quintic ease), is held, and is
lowered part of the way again (``lower_m``). The body's reference posture is a linear
blend, by the lift progress ``box height / lift_m``, of a seeded squat (knee flexion set by
the squat depth, trunk leaning forward) and a nearly upright stance holding the box in
front; every frame is then solved exactly with sim_scenes._ik over every joint (free root
and all hinges) as the pose nearest the reference that puts the four foot sites on their
points, keeps both feet flat and puts both grip sites on the handles (residuals polished
to ~1e-15 m, accepted <= 1e-7 m). A seed whose draw fails a check (reach, geoms
interpenetrating, a joint jumping > 5 degrees between frames) is re-drawn
deterministically (``params(seed, attempt)``, recorded in the config).

The motion is a function of time: a render of n frames is the first n frames of a longer
one with the same seed (the camera is fitted to max(n, 100) frames).

What a user knows (``prior``): the feet are planted, so their sites stay where the given
first pose puts them ("point"). That each hand moves on a vertical line has no family in
geotrack.prior (plane, sphere, cylinder, circle, point), so the grips have no prior; the
true lines are in ``constraints`` (what the "constrained" methods are told).

Every joint is tracked (like ``door-full``).

Measured (2026-12-15, dev seeds 0 and 1, 640x480, 100 frames, ``experiments.run lift
--methods gradient,constrained``): with these constraints the default tracker keeps the
foot sites within 0.04 mm of their points and the grips within 0.03 mm of their lines;
MPJPE 3.57 and 7.46 mm, against 45.0 and 60.6 mm gradient-only. Two points per foot leave
its roll about the heel-toe line free, and the far foot rolls (seed 1: the far shank 92 mm
off at the last frame, its heel and toe on their points); a third sole point per foot, off
that line, fixed too gave 1.65 and 6.19 mm (an experiment, not the scene's constraints).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.prior import SurfacePrior  # noqa: E402
from geotrack.surfaces import Curve, FixedPoint, Plane, SiteConstraint  # noqa: E402
from sim_scenes import _ik, _render, _scene, body  # noqa: E402
from sim_scenes._contacts import check_no_penetration  # noqa: E402
from sim_scenes._scene import Motion, check_smooth, first_valid  # noqa: E402

__all__ = [
    "DEFAULTS",
    "MAX_FRAMES",
    "FOOT_SITES",
    "GRIP_SITES",
    "HANDLE_SITES",
    "LIFT_JOINT",
    "LiftParams",
    "params",
    "scene_xml",
    "box_heights",
    "foot_points",
    "constraints",
    "prior",
    "grasp_pairs",
    "solve",
    "build",
]

XML_PATH = Path(__file__).with_name("lift.xml")
DEFAULTS = {"n_frames": 100, "width": 640, "height": 480, "fps": 30.0}
MAX_FRAMES = 300

FOOT_SITES = body.FOOT_SITES
GRIP_SITES = ("grip_l", "grip_r")
HANDLE_SITES = ("handle_l", "handle_r")  # of lift.xml's box, where the grips are put
LIFT_JOINT = "box_lift"

# Box geometry (metres): each handle is a bar along x, _HANDLE_GAP out from the box's side
# face and _HANDLE_BELOW below its top edge, held by two posts at its ends.
_HANDLE_GAP = 0.04
_HANDLE_BELOW = 0.05
_HANDLE_HALF_LENGTH = 0.1
_BAR_RADIUS = 0.014
_POST_RADIUS = 0.012

# Largest change of a joint between frames (degrees), and how often a seed is re-drawn.
_MAX_STEP_DEG = 5.0
_MAX_ATTEMPTS = 8
# IK residual accepted, metres (the solver polishes to ~1e-15 m; promised: 1e-6 m).
_IK_TOL = 1e-7

_ARMS = frozenset(f"{g}_{s}" for s in "lr" for g in ("upper_arm", "lower_arm", "hand"))
_LEGS = frozenset(f"{g}_{s}" for s in "lr" for g in ("thigh", "shank", "foot"))
_UPPER = frozenset({"chest", "neck", "head"})

_PLAN_FRAMES = DEFAULTS["n_frames"]
_TEXTURE_PX = 2.5  # image correlation length of the noise at 640x480 (docs/facts.md: 1.5-3.5)


@dataclass(frozen=True)
class LiftParams:
    """Seeded scene parameters (angles in degrees, lengths in metres, times in seconds)."""

    hold_s: float
    lift_s: float
    top_hold_s: float
    lower_s: float
    lift_m: float
    lower_m: float
    handle_x: float
    box_half_width: float
    box_half_depth: float
    box_height: float
    squat_deg: float
    trunk_deg: float
    stance_deg: float
    cam_distance: float
    cam_azimuth_deg: float
    cam_height: float

    @property
    def handle_y(self) -> float:
        """Distance of each handle centre from the box's mid-plane y = 0, metres."""
        return self.box_half_width + _HANDLE_GAP

    @property
    def handle_z(self) -> float:
        """Height of the handle centres with the box on the floor, metres."""
        return self.box_height - _HANDLE_BELOW


def params(seed: int, attempt: int = 0) -> LiftParams:
    """The seeded variation: timing, box size and handle spacing, squat depth, camera.

    ``attempt`` > 0 draws a fresh set for the same seed; :func:`build` uses the first
    attempt whose motion passes every check (reach, contacts, smoothness).
    """
    rng = np.random.default_rng([int(seed), 0x11F7, int(attempt)])
    side = rng.choice([-1.0, 1.0])  # the camera in front, to the person's left or right
    return LiftParams(
        hold_s=float(rng.uniform(0.2, 0.45)),
        lift_s=float(rng.uniform(1.5, 1.9)),
        top_hold_s=float(rng.uniform(0.15, 0.35)),
        lower_s=float(rng.uniform(0.6, 0.8)),
        lift_m=float(rng.uniform(0.55, 0.62)),
        lower_m=float(rng.uniform(0.08, 0.15)),
        handle_x=float(rng.uniform(0.39, 0.43)),
        box_half_width=float(rng.uniform(0.17, 0.2)),
        box_half_depth=float(rng.uniform(0.1, 0.12)),
        box_height=float(rng.uniform(0.36, 0.42)),
        squat_deg=float(rng.uniform(72.0, 84.0)),
        trunk_deg=float(rng.uniform(52.0, 62.0)),
        stance_deg=float(rng.uniform(5.0, 9.0)),
        cam_distance=float(rng.uniform(3.0, 3.4)),
        cam_azimuth_deg=float(side * rng.uniform(25.0, 40.0)),
        cam_height=float(rng.uniform(2.0, 2.5)),
    )


def scene_xml(p: LiftParams, *, noise_length: float | None = None) -> str:
    """The lift environment MJCF for ``p``; ``noise_length`` (m) scales its textures."""
    root = ET.parse(XML_PATH).getroot()
    if noise_length is not None:
        body.set_noise_length(root, noise_length)
    box = next(b for b in root.iter("body") if b.get("name") == "box")
    box.set("pos", f"{p.handle_x:.17g} 0 0")
    geoms = {g.get("name"): g for g in root.iter("geom")}
    hd, hw, hh = p.box_half_depth, p.box_half_width, p.box_height / 2
    geoms["box_body"].set("pos", f"0 0 {hh:.17g}")
    geoms["box_body"].set("size", f"{hd:.17g} {hw:.17g} {hh:.17g}")
    y, z, L = p.handle_y, p.handle_z, _HANDLE_HALF_LENGTH
    for s, sign in (("l", 1.0), ("r", -1.0)):
        geoms[f"handle_bar_{s}"].set(
            "fromto", f"{-L} {sign * y:.17g} {z:.17g} {L} {sign * y:.17g} {z:.17g}"
        )
        geoms[f"handle_bar_{s}"].set("size", f"{_BAR_RADIUS}")
        for end, x in (("back", -L), ("front", L)):
            post = geoms[f"handle_post_{s}_{end}"]
            post.set("fromto", f"{x} {sign * hw:.17g} {z:.17g} {x} {sign * y:.17g} {z:.17g}")
            post.set("size", f"{_POST_RADIUS}")
        site = next(t for t in root.iter("site") if t.get("name") == f"handle_{s}")
        site.set("pos", f"0 {sign * y:.17g} {z:.17g}")
    return body.to_string(root)


def _ease(u) -> np.ndarray:
    """C2 quintic ease from 0 to 1 over u in [0, 1] (0 before, 1 after)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def box_heights(p: LiftParams, t) -> np.ndarray:
    """The box's height above the floor (the ``box_lift`` joint), metres, at times ``t`` (s):
    at rest, lifted by ``lift_m``, held, lowered by ``lower_m``, at rest."""
    t = np.asarray(t, dtype=float)
    up = _ease((t - p.hold_s) / p.lift_s)
    down = _ease((t - p.hold_s - p.lift_s - p.top_hold_s) / p.lower_s)
    return p.lift_m * up - p.lower_m * down


def grip_targets(p: LiftParams, heights) -> np.ndarray:
    """Handle centres (T, 2, 3), metres (left, right), for box heights (T,), metres."""
    z = p.handle_z + np.asarray(heights, dtype=float).reshape(-1)
    out = np.empty((len(z), 2, 3))
    out[:, :, 0] = p.handle_x
    out[:, 0, 1], out[:, 1, 1] = p.handle_y, -p.handle_y
    out[:, :, 2] = z[:, None]
    return out


def _set(model, data, q, **deg) -> np.ndarray:
    """``q`` with joints set in degrees (``pitch``: the root's forward tilt about y)."""
    data.qpos[:] = q
    for name, value in deg.items():
        if name == "pitch":
            a = np.radians(value)
            data.joint("root").qpos[3:] = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
        else:
            data.joint(name).qpos[0] = np.radians(value)
    return data.qpos.copy()


def _legs(ankle_deg: float, thigh_deg: float, pitch_deg: float, stance_deg: float) -> dict:
    """Leg and root angles (degrees) of a symmetric squat with flat feet: the shank leans
    ``ankle_deg`` forward, the thigh ``thigh_deg`` from the vertical, the pelvis
    ``pitch_deg`` forward; hips abducted by ``stance_deg``, ankles everted to match."""
    out = {"pitch": pitch_deg}
    for s in "lr":
        out |= {
            f"hip_flex_{s}": thigh_deg + pitch_deg,
            f"knee_{s}": ankle_deg + thigh_deg,
            f"ankle_flex_{s}": ankle_deg,
            f"hip_abd_{s}": stance_deg,
            f"ankle_inv_{s}": stance_deg,
        }
    return out


def _arms(flex_deg: float, abd_deg: float, elbow_deg: float) -> dict:
    return {
        f"{j}_{s}": v
        for s in "lr"
        for j, v in (("shoulder_flex", flex_deg), ("shoulder_abd", abd_deg), ("elbow", elbow_deg))
    }


def _standing(model, p: LiftParams) -> np.ndarray:
    """Upright, feet apart by the stance angle, soles on the floor z = 0."""
    data = mujoco.MjData(model)
    q = _set(model, data, model.qpos0, **_legs(0.0, 0.0, 0.0, p.stance_deg))
    mujoco.mj_kinematics(model, data)
    q[2] -= min(data.site(s).xpos[2] for s in FOOT_SITES)
    return q


def foot_points(model, p: LiftParams) -> dict:
    """Where the foot sites stay (metres, world), the soles flat on the floor."""
    data = mujoco.MjData(model)
    data.qpos[:] = _standing(model, p)
    mujoco.mj_kinematics(model, data)
    return {s: data.site(s).xpos.copy() for s in FOOT_SITES}


def _references(model, p: LiftParams) -> tuple[np.ndarray, np.ndarray]:
    """Reference poses (nq,) of the squat at the box and of the stance holding it."""
    data = mujoco.MjData(model)
    base = _standing(model, p)
    pitch = 0.55 * p.trunk_deg  # the pelvis takes half the trunk's lean, the spine the rest
    squat = _set(
        model,
        data,
        base,
        **_legs(26.0, p.squat_deg, pitch, p.stance_deg),
        spine_flex=p.trunk_deg - pitch,
        neck_flex=-25.0,
        **_arms(60.0, 5.0, 15.0),
    )
    stand = _set(
        model,
        data,
        base,
        **_legs(4.0, 6.0, 4.0, p.stance_deg),
        spine_flex=8.0,
        neck_flex=10.0,
        **_arms(40.0, 5.0, 20.0),
    )
    return squat, stand


def _blend(model, a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """The pose a fraction ``w`` of the way from ``a`` to ``b`` (geodesic for the root)."""
    v = np.zeros(model.nv)
    mujoco.mj_differentiatePos(model, v, 1.0, a, b)
    q = a.copy()
    mujoco.mj_integratePos(model, q, v, w)
    return q


def constraints(p: LiftParams, points: dict) -> tuple:
    """The truth: the foot sites at ``points`` and each grip on its handle's vertical line."""
    feet = tuple(SiteConstraint(s, FixedPoint(points[s])) for s in FOOT_SITES)
    grips = tuple(
        SiteConstraint(
            site,
            Curve(Plane((1.0, 0.0, 0.0), p.handle_x), Plane((0.0, 1.0, 0.0), sign * p.handle_y)),
        )
        for site, sign in zip(GRIP_SITES, (1.0, -1.0), strict=True)
    )
    return feet + grips


def prior() -> tuple[SurfacePrior]:
    """What a user knows: the feet are planted (no prior family fits a vertical line)."""
    return (SurfacePrior(FOOT_SITES, "point"),)


def grasp_pairs() -> frozenset:
    """Geom pairs in contact by design (each hand closed around its handle bar)."""
    return frozenset({frozenset({f"hand_{s}", f"handle_bar_{s}"}) for s in "lr"})


def solve(p: LiftParams, n: int, fps: float) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """Body model, exact body qpos (n, nq) and box heights (n,), metres, of n frames."""
    model = _render.compile_xml(body.body_xml(), "lift body_xml")
    # Every joint but the neck's, which moves no constrained site: it follows the reference.
    joints = [model.joint(j).name for j in range(model.njnt) if "neck" not in model.joint(j).name]
    points = foot_points(model, p)
    feet = [SiteConstraint(s, FixedPoint(points[s])) for s in FOOT_SITES]
    flats = [_ik.Flat(f"toe_{s}", (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)) for s in "lr"]
    squat, stand = _references(model, p)
    heights = box_heights(p, np.arange(n) / fps)
    targets = grip_targets(p, heights)
    qpos = np.empty((n, model.nq))
    previous = None
    for i in range(n):
        q_ref = _blend(model, squat, stand, heights[i] / p.lift_m)
        grips = [
            SiteConstraint(s, FixedPoint(x)) for s, x in zip(GRIP_SITES, targets[i], strict=True)
        ]
        res = _ik.solve_ik(
            model, q_ref, feet + grips, joints=joints, flats=flats, q_init=previous, tol=_IK_TOL
        )
        if res.status is not _ik.IKStatus.CONVERGED:
            raise GeoTrackError(
                f"lift IK failed at frame {i} (residual {res.max_residual:.3g} m); "
                f"this seed's handles are out of reach: try another seed"
            )
        qpos[i] = previous = res.qpos
    return model, qpos, heights


def _merged_xml(p: LiftParams) -> str:
    return body.to_string(body.merge(body.parse(scene_xml(p)), body.load_body()))


def _counts(geom1: str, geom2: str) -> bool:
    """Whether an overlap of two geoms (by name) is an error in this scene.

    Body against environment always is, except each hand around its handle bar; within
    the body, an arm against anything but itself, the legs against each other and against
    the chest, neck and head (the torso capsules of body.xml overlap the thighs at the hip
    by design).
    """
    if frozenset({geom1, geom2}) in grasp_pairs():
        return False
    names = set(body.BODY_NAMES) | {"abdomen", "chest", "neck"}
    in1, in2 = geom1 in names, geom2 in names
    if in1 != in2:
        return True
    if not in1:
        return False
    side = {g: g[-1] for g in _ARMS | _LEGS}
    if geom1 in _ARMS or geom2 in _ARMS:
        return not (geom1 in _ARMS and geom2 in _ARMS and side[geom1] == side[geom2])
    if geom1 in _LEGS and geom2 in _LEGS:
        return side[geom1] != side[geom2]
    return bool({geom1, geom2} & _UPPER) and bool({geom1, geom2} & _LEGS)


def _check(p: LiftParams, body_model, qpos, heights) -> None:
    """Raise GeoTrackError if geoms interpenetrate or a joint jumps."""
    scene = _render.compile_xml(_merged_xml(p), "lift scene")
    check_no_penetration("lift", scene, body_model, qpos, {LIFT_JOINT: heights}, _counts)
    hinges = [body_model.joint(j).name for j in range(1, body_model.njnt)]
    check_smooth("lift", body_model, qpos, hinges, _MAX_STEP_DEG)


def _box_corners(p: LiftParams, heights) -> np.ndarray:
    """Corners (8 * 2, 3) of the box and its handles at its lowest and highest, metres."""
    hx = p.handle_x + np.array([-1, 1]) * max(p.box_half_depth, _HANDLE_HALF_LENGTH)
    hy = np.array([-1, 1]) * (p.handle_y + _BAR_RADIUS)
    out = []
    for z0 in (np.min(heights), np.max(heights)):
        hz = z0 + np.array([0.0, p.box_height])
        out.append(np.array(np.meshgrid(hx, hy, hz)).reshape(3, -1).T)
    return np.concatenate(out)


def _fit_camera(p: LiftParams, model, qpos, heights, width: int, height: int) -> Camera:
    """A static camera in front of the person, turned ``cam_azimuth_deg`` to one side and
    looking down from ``cam_height`` (a 3/4 front view: the far hand shows above the box;
    at 320x240, seeds 0 and 1, it covers 45-70 pixels against 30-40 from 1.7 m at 40
    degrees), framing the body and the box over the clip."""
    pts, rad = _render.geom_spheres(model, qpos)
    box = _box_corners(p, heights)
    pts, rad = np.concatenate([pts, box]), np.concatenate([rad, np.zeros(len(box))])
    centre = pts.mean(axis=0)
    b = np.radians(p.cam_azimuth_deg)
    return _render.orbit_camera(
        centre, b, p.cam_distance, p.cam_height, pts, rad, width=width, height=height, margin=1.08
    )


def build(*, n_frames: int, width: int, height: int, fps: float, seed: int) -> Motion:
    """The lift scene's motion, camera and constraints (see sim_scenes._scene)."""
    _scene.check_n_frames("lift", n_frames, MAX_FRAMES, fps, "the lift")
    plan = max(n_frames, _PLAN_FRAMES)

    def make(p: LiftParams):
        model, qpos, heights = solve(p, plan, fps)
        _check(p, model, qpos, heights)
        return model, qpos, heights

    attempt, p, (model, qpos, heights) = first_valid("lift", seed, _MAX_ATTEMPTS, params, make)
    camera = _fit_camera(p, model, qpos, heights, width, height)
    noise_length = _scene.noise_length(camera, qpos, _TEXTURE_PX)
    points = foot_points(model, p)
    return Motion(
        scene_xml=scene_xml(p, noise_length=noise_length),
        body_xml=body.body_xml(noise_length=noise_length),
        qpos=qpos[:n_frames],
        camera=camera,
        constraints=constraints(p, points),
        tracked_joints=tuple(model.joint(j).name for j in range(model.njnt)),
        params={
            "lift": asdict(p),
            "attempt": attempt,
            "handle_y_m": p.handle_y,
            "handle_z_m": p.handle_z,
            "noise_length_m": noise_length,
        },
        env_qpos={LIFT_JOINT: heights[:n_frames]},
        prior=prior(),
    )
