"""Door scene (paper, section 4.2): a person pulls a door open by its knob with the right hand.

The door (``door.xml``) hangs on a vertical hinge through the world origin and closes a
doorway in the wall ``y = 0``; a positive ``door_hinge`` angle swings it toward the person
(y < 0). The knob centre is at horizontal distance ``radius`` from the hinge axis and at
height ``handle_height``, so the right hand's grip site ``grip_r`` runs on the circle arc

    |p_xy - hinge_xy| = radius  (Cylinder, axis z)   and   p_z = handle_height  (Plane)

and the door angle *is* the hand's angle around the axis: the knob is put exactly on
``grip_r`` in every frame by IK of the right arm (polished to ~1e-13 m, accepted <= 1e-7 m).

Geometry: the person stands on the hinge side, ahead of the swinging door (so the door
never sweeps through the body): 0.72 m from the hinge, 26 degrees beyond the door's final
angle, feet fixed, facing the latch side. A standard 0.8 m door cannot be opened 60-90
degrees with fixed feet (the knob's chord is ~1 m, beyond the arm's reach at knob height
0.4 m below the shoulder); this 0.6 m door can, with the torso leaning forward to reach the
knob and back while pulling.

Motion: the door angle follows a C2 quintic ease from 0 to ``open_deg``. Reference postures
of the torso (spine flex/lateral/rotation, bounded to a moderate lean) and the right arm are
solved at 13 key door angles by a collision-aware least-squares fit (reach the knob, keep
>= 12 mm between the body and the door and between the arm and the trunk, lean as little
as possible) and splined over the opening progress; the right arm is then solved exactly
per frame with sim_scenes._ik (the torso joins in, least-norm, in the rare frame where the
arm alone falls short between keys). Legs, left arm and neck are constant. A seed whose
draw fails a check (reach, interpenetration, a joint jumping > 5 degrees between frames)
is re-drawn deterministically (``params(seed, attempt)``, recorded in the config).

The motion is a function of time: a render of n frames is the first n frames of a longer
one with the same seed (the camera is fitted to max(n, 100) frames).

What a user knows (``prior``): the hand runs on a circle whose plane is horizontal (the
paper's "horizontal plane at the handle's height"); its centre, radius and height are the
truth (``constraints``), for surface estimation to find.

Variant ``door-full`` (:func:`whole_body`): the same rendered sequence with every joint
tracked (free root and all hinges), and the planted feet as what they are, fixed points:
the heel and toe sites stay at their frame-0 positions (exactly: the root and the legs
never move), which a user knows from the given first pose. Chosen by measurement on dev
seeds 0-5 at 640x480, 100 frames (2026-12-15, ``evaluate_sequence(whole_body(seq,
feet=...), methods=["constrained"])``): with the feet, MPJPE over all 15 bodies was lower
on every seed (median 1.05 mm, range 0.95-1.56, against 1.87 mm, 1.65-4.11, without) and
the root position error fell from 1.6 to 0.05 mm RMS, while the hand's error rose slightly
(median 1.6 mm against 1.1 mm; worse on 3 of the 6 seeds).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.prior import SurfacePrior  # noqa: E402
from geotrack.surfaces import Cylinder, FixedPoint, Plane, SiteConstraint  # noqa: E402
from sim_scenes import _ik, _render, _scene, body  # noqa: E402
from sim_scenes._contacts import check_no_penetration  # noqa: E402
from sim_scenes._scene import Motion, check_smooth, first_valid  # noqa: E402

__all__ = [
    "DEFAULTS",
    "MAX_FRAMES",
    "GRIP_SITE",
    "HINGE_JOINT",
    "TRACKED_JOINTS",
    "FOOT_SITES",
    "DoorParams",
    "params",
    "scene_xml",
    "door_angles",
    "grip_targets",
    "constraints",
    "prior",
    "grasp_pairs",
    "stance",
    "solve",
    "build",
    "whole_body",
]

XML_PATH = Path(__file__).with_name("door.xml")
DEFAULTS = {"n_frames": 100, "width": 640, "height": 480, "fps": 30.0}
MAX_FRAMES = 300

GRIP_SITE = "grip_r"
HINGE_JOINT = "door_hinge"
HINGE_POINT = (0.0, 0.0, 0.0)  # the hinge axis is the world z axis

_SPINE = ("spine_flex", "spine_lat", "spine_rot")
_ARM = (
    "shoulder_flex_r",
    "shoulder_abd_r",
    "shoulder_rot_r",
    "elbow_r",
    "wrist_flex_r",
    "wrist_dev_r",
)
# Legs, left arm and neck are held constant, so a tracker leaves them (and the root) at q0.
TRACKED_JOINTS = _SPINE + _ARM
# The planted feet's contact points (body.xml): fixed in door-full. sole_* lies on the
# heel-toe line, so it would add no row the two do not already give.
FOOT_SITES = body.FOOT_SITES
#: Azimuths of the cameras of ``render("door", n_cameras=N)`` (``Motion.view_azimuths_deg``).
#: The wall stands on one side of the person: the default +90° camera looks at its back
#: (seed 0: no pixel of the person) and the tracker's model does not know the wall. So the
#: second camera turns 45° toward the wall side, where it sees the arm and the handle, the
#: third 90° to the other side, the fourth 45° to that side (frames checked by eye on seeds
#: 0 and 7).
VIEW_AZIMUTHS_DEG = (0.0, 45.0, -90.0, -45.0)

# Door geometry (metres): panel 0.6 x 0.04 x 2.0 with a 1 cm gap at the hinge; the knob
# centre sits 8 cm in from the free edge and 6 cm in front of the person-side face.
_DOOR_WIDTH = 0.6
_GAP = 0.01
_KNOB_INSET = 0.08
_KNOB_OUT = 0.06
_KNOB_RADIUS = 0.03

# Where the person stands: ahead of the swing on the hinge side, at _STANCE_RADIUS from the
# hinge and _STANCE_AHEAD_DEG beyond the door's final angle (so the door never reaches the
# body), facing _STANCE_TURN_DEG to the left of the knob's mid-arc position. Found by a
# search over placements: reachable for 60-90 degrees with the least lean.
_STANCE_RADIUS = 0.72
_STANCE_AHEAD_DEG = 26.0
_STANCE_TURN_DEG = 30.0
_PELVIS_HEIGHT = 0.96  # body.xml: soles at z = 0 with every joint at 0

# Constant posture of the joints that do not move (degrees).
_STILL_DEG = {
    "shoulder_flex_l": 8.0,
    "shoulder_abd_l": 6.0,
    "elbow_l": 15.0,
    "neck_flex": 12.0,
    "neck_rot": -20.0,
}

# Collision-aware key-posture fit (see _key_postures).
_N_KEYS = 13
_CLEARANCE = 0.012  # metres kept between body and door geoms (except the grasp)
_W_REACH, _W_CLEAR, _W_SPINE, _W_ARM, _W_SMOOTH = 1e4, 900.0, 0.3, 0.1, 0.3
_ARM_REST_DEG = {"shoulder_flex_r": 40.0, "elbow_r": 40.0}
_SPINE_DEG = {"spine_flex": (-25.0, 55.0), "spine_lat": (-15.0, 15.0), "spine_rot": (-15.0, 40.0)}
# Largest change of a tracked joint between frames (degrees): key postures that jump
# between local solutions show up here, and the attempt is rejected.
_MAX_STEP_DEG = 5.0
_MAX_ATTEMPTS = 8
_TRUNK = ("pelvis", "abdomen", "chest", "neck", "head", "thigh_l", "thigh_r")
_ARM_BODY_PAIRS = {
    "upper_arm_r": ("pelvis", "neck", "head", "thigh_l", "thigh_r"),  # torso is its parent
    "lower_arm_r": _TRUNK,
    "hand_r": _TRUNK,
}

_ENV_GEOMS = frozenset(
    {
        "floor",
        "wall_hinge_side",
        "wall_latch_side",
        "wall_lintel",
        "wall_back",
        "door_panel",
        "handle_rose",
        "handle_neck",
        "handle_knob",
    }
)
_RIGHT_ARM_GEOMS = frozenset({"upper_arm_r", "lower_arm_r", "hand_r"})

# IK residual accepted, metres: the solver polishes to ~1e-13 m, but near the wrist's limits
# its last step can stop at a few 1e-9 m; the constraints are promised to 1e-6 m.
_IK_TOL = 1e-7

_PLAN_FRAMES = DEFAULTS["n_frames"]
_TEXTURE_PX = 2.5  # image correlation length of the noise at 640x480 (docs/facts.md: 1.5-3.5)


@dataclass(frozen=True)
class DoorParams:
    """Seeded scene parameters (angles in degrees, lengths in metres, times in seconds)."""

    open_deg: float
    t_open: float
    duration: float
    handle_height: float
    cam_distance: float
    cam_azimuth_deg: float
    cam_height: float

    @property
    def knob_local(self) -> np.ndarray:
        """Knob centre (3,) in the door frame (hinge angle 0 = world), metres."""
        return np.array([_GAP + _DOOR_WIDTH - _KNOB_INSET, -_KNOB_OUT, self.handle_height])

    @property
    def radius(self) -> float:
        """Horizontal distance of the knob centre from the hinge axis, metres."""
        return float(np.hypot(*self.knob_local[:2]))


def params(seed: int, attempt: int = 0) -> DoorParams:
    """The seeded variation: opening angle, timing, handle height, camera placement.

    ``attempt`` > 0 draws a fresh set for the same seed; :func:`build` uses the first
    attempt whose motion passes every check (reach, contacts, smoothness).
    """
    rng = np.random.default_rng([int(seed), 0xD00, int(attempt)])
    return DoorParams(
        open_deg=float(rng.uniform(60.0, 90.0)),
        t_open=float(rng.uniform(0.25, 0.6)),
        duration=float(rng.uniform(2.0, 2.5)),
        handle_height=float(rng.uniform(1.03, 1.08)),
        cam_distance=float(rng.uniform(3.0, 3.4)),
        cam_azimuth_deg=float(rng.uniform(-8.0, 8.0)),
        cam_height=float(rng.uniform(1.7, 2.1)),
    )


def scene_xml(p: DoorParams, *, noise_length: float | None = None) -> str:
    """The door environment MJCF for ``p``; ``noise_length`` (m) scales its textures."""
    root = ET.parse(XML_PATH).getroot()
    if noise_length is not None:
        body.set_noise_length(root, noise_length)
    geoms = {g.get("name"): g for g in root.iter("geom")}
    w, half = _DOOR_WIDTH, _DOOR_WIDTH / 2
    geoms["door_panel"].set("pos", f"{_GAP + half:.6g} 0.02 1.01")
    geoms["door_panel"].set("size", f"{half:.6g} 1.0 0.02")
    opening = _GAP + w + 0.02  # doorway width: panel plus 1 cm gaps at both edges
    geoms["wall_latch_side"].set("pos", f"{opening + 1.3:.6g} 0.05 1.2")
    geoms["wall_lintel"].set("pos", f"{opening / 2 - 0.02:.6g} 0.05 2.22")
    geoms["wall_lintel"].set("size", f"{opening / 2 + 0.03:.6g} 0.18 0.05")
    kx, ky, kz = p.knob_local
    geoms["handle_rose"].set("pos", f"{kx:.17g} -0.005 {kz:.17g}")
    geoms["handle_neck"].set(
        "fromto", f"{kx:.17g} -0.01 {kz:.17g} {kx:.17g} {ky + 0.02:.17g} {kz:.17g}"
    )
    geoms["handle_knob"].set("pos", f"{kx:.17g} {ky:.17g} {kz:.17g}")
    geoms["handle_knob"].set("size", f"{_KNOB_RADIUS}")
    site = next(s for s in root.iter("site") if s.get("name") == "handle")
    site.set("pos", f"{kx:.17g} {ky:.17g} {kz:.17g}")
    return body.to_string(root)


def door_angles(p: DoorParams, t) -> np.ndarray:
    """Hinge angle (rad) at times ``t`` (s): a C2 quintic ease from 0 to ``open_deg``."""
    u = np.clip((np.asarray(t, dtype=float) - p.t_open) / p.duration, 0.0, 1.0)
    return np.radians(p.open_deg) * u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def grip_targets(p: DoorParams, angles) -> np.ndarray:
    """World knob centres (T, 3), metres, at hinge angles (T,) rad (axis -z: clockwise)."""
    a = np.asarray(angles, dtype=float).reshape(-1)
    kx, ky, kz = p.knob_local
    c, s = np.cos(a), np.sin(a)
    return np.stack([kx * c + ky * s, -kx * s + ky * c, np.full_like(a, kz)], axis=1)


def constraints(p: DoorParams) -> tuple[SiteConstraint, SiteConstraint]:
    """The hand's locus: the cylinder around the hinge axis and the handle-height plane."""
    return (
        SiteConstraint(GRIP_SITE, Cylinder(HINGE_POINT, (0.0, 0.0, 1.0), p.radius)),
        SiteConstraint(GRIP_SITE, Plane((0.0, 0.0, 1.0), p.handle_height)),
    )


def prior() -> tuple[SurfacePrior]:
    """What a user knows: the grip runs on a circle with a horizontal plane (sec. 4.2)."""
    return (SurfacePrior((GRIP_SITE,), "circle", direction=(0.0, 0.0, 1.0)),)


def grasp_pairs() -> frozenset:
    """Geom pairs in contact by design (the hand closed around the knob)."""
    return frozenset({frozenset({"hand_r", "handle_knob"}), frozenset({"hand_r", "handle_neck"})})


# -- key postures ---------------------------------------------------------------------------
def stance(p: DoorParams) -> tuple[np.ndarray, float]:
    """Root position (2,), metres, world xy, and heading (rad from +x) of the person."""
    ahead = np.radians(p.open_deg + _STANCE_AHEAD_DEG)
    xy = _STANCE_RADIUS * np.array([np.cos(ahead), -np.sin(ahead)])
    mid = grip_targets(p, [np.radians(p.open_deg) / 2])[0, :2]
    yaw = np.arctan2(*(mid - xy)[::-1]) + np.radians(_STANCE_TURN_DEG)
    return xy, float(yaw)


def _base_pose(model: mujoco.MjModel, p: DoorParams) -> np.ndarray:
    """The body's constant posture: root at the stance, still joints at _STILL_DEG."""
    data = mujoco.MjData(model)
    xy, yaw = stance(p)
    data.joint("root").qpos[:] = [
        *xy,
        _PELVIS_HEIGHT,
        np.cos(yaw / 2),
        0.0,
        0.0,
        np.sin(yaw / 2),
    ]
    for name, deg in _STILL_DEG.items():
        data.joint(name).qpos[0] = np.radians(deg)
    return data.qpos.copy()


class _Fit:
    """Least-squares posture of spine + right arm reaching the knob clear of the door."""

    def __init__(self, scene: mujoco.MjModel, body_model: mujoco.MjModel, q_base: np.ndarray):
        self.m, self.d = scene, mujoco.MjData(scene)
        self.joint_map = _render.JointMap(scene, body_model)
        self.q_scene = scene.qpos0.copy()
        self.joint_map.apply(q_base, self.q_scene)
        joints = _SPINE + _ARM
        self.adr = np.array([scene.joint(j).qposadr[0] for j in joints])
        lo = np.array([scene.joint(j).range[0] for j in joints])
        hi = np.array([scene.joint(j).range[1] for j in joints])
        # The torso may lean and turn only moderately (the joint ranges allow far more).
        self.lo = np.maximum(lo, np.radians([_SPINE_DEG[j][0] for j in _SPINE] + [-360] * 6))
        self.hi = np.minimum(hi, np.radians([_SPINE_DEG[j][1] for j in _SPINE] + [360] * 6))
        self.hinge = scene.joint(HINGE_JOINT).qposadr[0]
        self.site = scene.site(GRIP_SITE).id
        door = {
            scene.geom(n).id for n in ("door_panel", "handle_rose", "handle_neck", "handle_knob")
        }
        names = set(body.BODY_NAMES)
        grasp = grasp_pairs()
        self.pairs = [
            (g, h)
            for g in range(scene.ngeom)
            if scene.body(scene.geom_bodyid[g]).name in names
            for h in sorted(door)
            if frozenset({scene.geom(g).name, scene.geom(h).name}) not in grasp
        ]
        # The moving arm must stay clear of the rest of the body too.
        self.pairs += [
            (scene.geom(a).id, scene.geom(b).id)
            for a, others in _ARM_BODY_PAIRS.items()
            for b in others
        ]
        self.x_rest = np.zeros(len(joints))
        for name, deg in _ARM_REST_DEG.items():
            self.x_rest[joints.index(name)] = np.radians(deg)
        self._fromto = np.zeros(6)

    def _set(self, x, angle):
        q = self.q_scene.copy()
        q[self.adr] = x
        q[self.hinge] = angle
        self.d.qpos[:] = q
        mujoco.mj_kinematics(self.m, self.d)

    def clearances(self, x, angle) -> np.ndarray:
        self._set(x, angle)
        return np.array(
            [mujoco.mj_geomDistance(self.m, self.d, g, h, 0.2, self._fromto) for g, h in self.pairs]
        )

    def residuals(self, x, angle, target, x_prev):
        clear = self.clearances(x, angle)  # also sets the pose
        reach = _W_REACH * (self.d.site_xpos[self.site] - target)
        rest = x - self.x_rest
        return np.concatenate(
            [
                reach,
                _W_CLEAR * np.maximum(_CLEARANCE - clear, 0.0),
                _W_SPINE * rest[:3],
                _W_ARM * rest[3:],
                _W_SMOOTH * (x - x_prev),
            ]
        )

    def solve(self, angle, target, x_start):
        x0 = np.clip(x_start, self.lo, self.hi)
        fit = least_squares(
            self.residuals,
            x0,
            args=(angle, target, x0),
            bounds=(self.lo, self.hi),
            diff_step=1e-4,
            max_nfev=80,
        )
        return fit.x


def _key_postures(p: DoorParams, scene, body_model, q_base) -> tuple[np.ndarray, np.ndarray]:
    """Opening progress keys (K,) in [0, 1] and spine + arm postures (K, 9), rad."""
    fit = _Fit(scene, body_model, q_base)
    progress = np.linspace(0.0, 1.0, _N_KEYS)
    angles = progress * np.radians(p.open_deg)
    targets = grip_targets(p, angles)
    x = fit.x_rest.copy()
    keys = []
    for angle, target in zip(angles, targets, strict=True):
        x = fit.solve(angle, target, x)
        keys.append(x)
    return progress, np.array(keys)


# -- exact trajectory -----------------------------------------------------------------------
def solve(p: DoorParams, n: int, fps: float) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """Body model, exact body qpos (n, nq) and hinge angles (n,) rad of the first n frames."""
    body_model = _render.compile_xml(body.body_xml(), "door body_xml")
    scene = _render.compile_xml(_merged_xml(p), "door scene")
    q_base = _base_pose(body_model, p)
    progress_keys, keys = _key_postures(p, scene, body_model, q_base)
    reference = CubicSpline(progress_keys, keys, axis=0, bc_type="clamped")
    angles = door_angles(p, np.arange(n) / fps)
    targets = grip_targets(p, angles)
    adr = np.array([body_model.joint(j).qposadr[0] for j in _SPINE + _ARM])
    qpos = np.empty((n, body_model.nq))
    previous = None
    for i in range(n):
        q_ref = q_base.copy()
        q_ref[adr] = reference(angles[i] / np.radians(p.open_deg))
        grip = [SiteConstraint(GRIP_SITE, FixedPoint(targets[i]))]
        res = _ik.solve_ik(body_model, q_ref, grip, joints=_ARM, q_init=previous, tol=_IK_TOL)
        if res.status is not _ik.IKStatus.CONVERGED:
            # Between key postures the arm alone may fall short: let the torso give the
            # least extra lean that reaches (nearest to the reference in all nine joints).
            res = _ik.solve_ik(
                body_model, q_ref, grip, joints=_SPINE + _ARM, q_init=previous, tol=_IK_TOL
            )
        if res.status is not _ik.IKStatus.CONVERGED:
            raise GeoTrackError(
                f"door IK failed at frame {i} (residual {res.max_residual:.3g} m); "
                f"this seed's knob is out of reach: try another seed"
            )
        qpos[i] = previous = res.qpos
    return body_model, qpos, angles


def _merged_xml(p: DoorParams) -> str:
    return body.to_string(body.merge(body.parse(scene_xml(p)), body.load_body()))


def _counts(geom1: str, geom2: str) -> bool:
    """Whether an overlap of two geoms (by name) is an error in this scene.

    Body against environment (door, wall, floor) always is, except the hand closed around
    the knob; within the body only the moving right arm against the rest counts (the torso
    capsules of body.xml overlap the thighs by design at the hip).
    """
    if frozenset({geom1, geom2}) in grasp_pairs():
        return False
    env1, env2 = geom1 in _ENV_GEOMS, geom2 in _ENV_GEOMS
    if env1 != env2:
        return True
    return not env1 and (geom1 in _RIGHT_ARM_GEOMS) != (geom2 in _RIGHT_ARM_GEOMS)


def _check(p: DoorParams, body_model, qpos, angles) -> None:
    """Raise GeoTrackError if geoms interpenetrate or a tracked joint jumps."""
    scene = _render.compile_xml(_merged_xml(p), "door scene")
    check_no_penetration("door", scene, body_model, qpos, {HINGE_JOINT: angles}, _counts)
    check_smooth("door", body_model, qpos, TRACKED_JOINTS, _MAX_STEP_DEG)


# -- camera ---------------------------------------------------------------------------------
def _fit_camera(p: DoorParams, model, qpos, width: int, height: int) -> Camera:
    """A static camera behind the person's right shoulder (the door's open side), framing
    the whole body over the trajectory."""
    pts, rad = _render.geom_spheres(model, qpos)
    centre = pts.mean(axis=0)
    # Behind the person's right shoulder, looking at the hand between the body and the door.
    b = stance(p)[1] + np.radians(180.0 + 45.0 + p.cam_azimuth_deg)
    return _render.orbit_camera(
        centre, b, p.cam_distance, p.cam_height, pts, rad, width=width, height=height, margin=1.08
    )


def build(*, n_frames: int, width: int, height: int, fps: float, seed: int) -> Motion:
    """The door scene's motion, camera and constraints (see sim_scenes._scene)."""
    _scene.check_n_frames("door", n_frames, MAX_FRAMES, fps, "the opening")
    plan = max(n_frames, _PLAN_FRAMES)

    def make(p: DoorParams):
        model, qpos, angles = solve(p, plan, fps)
        _check(p, model, qpos, angles)
        return model, qpos, angles

    attempt, p, (model, qpos, angles) = first_valid("door", seed, _MAX_ATTEMPTS, params, make)
    camera = _fit_camera(p, model, qpos, width, height)
    noise_length = _scene.noise_length(camera, qpos, _TEXTURE_PX)
    return Motion(
        scene_xml=scene_xml(p, noise_length=noise_length),
        body_xml=body.body_xml(noise_length=noise_length),
        qpos=qpos[:n_frames],
        camera=camera,
        constraints=constraints(p),
        tracked_joints=TRACKED_JOINTS,
        view_azimuths_deg=VIEW_AZIMUTHS_DEG,
        params={
            "door": asdict(p),
            "attempt": attempt,
            "hinge_point": list(HINGE_POINT),
            "radius_m": p.radius,
            "door_width_m": _DOOR_WIDTH,
            "noise_length_m": noise_length,
        },
        env_qpos={HINGE_JOINT: angles[:n_frames]},
        prior=prior(),
    )


def whole_body(seq, *, feet: bool = True):
    """The ``door-full`` variant of a rendered door Sequence: every joint tracked.

    The frames, the motion and the cache entry are the door's. With ``feet`` the heel
    and toe sites (:data:`FOOT_SITES`) are added as FixedPoints at their frame-0
    positions to the constraints (true: the root and legs never move) and as a "point"
    prior (known: the first pose is given, and the person stands still).
    """
    constraints, surface_prior = tuple(seq.constraints), tuple(seq.prior)
    if feet:
        model = _render.compile_xml(seq.body_xml, "door body_xml")
        data = mujoco.MjData(model)
        data.qpos[:] = seq.qpos[0]
        mujoco.mj_kinematics(model, data)
        constraints += tuple(
            SiteConstraint(s, FixedPoint(data.site(s).xpos.copy())) for s in FOOT_SITES
        )
        surface_prior += (SurfacePrior(FOOT_SITES, "point"),)
    return dataclasses.replace(
        seq,
        tracked_joints=tuple(seq.joint_names),
        constraints=constraints,
        prior=surface_prior,
        config={**seq.config, "scene": "door-full", "variant_of": "door", "planted_feet": feet},
    )
