"""Walk scene: a person walks a few steps on flat ground; each stance foot stays planted.

The floor is the plane ``z = 0`` (``walk.xml``). The person walks straight along a seeded
heading with alternating steps and double-support phases. Gait (flat-foot stance, simple
and exact): a foot lands flat (heel and toe touch down together), stays still while in
stance, and leaves flat (heel and toe lift together). While a foot is in stance its
``heel_X`` and ``toe_X`` sites (X = l, r; body.xml) sit exactly at that step's landing
points on the floor and its lateral axis is horizontal (the sole lies on the floor), by IK
to 1e-9 m.

Timing: touchdown ``k`` (alternating feet) at ``T_k = phase + k * step_period``; each foot
swings for ``swing_fraction * step_period`` before its touchdown, so both feet are down
for ``(1 - swing_fraction) * step_period`` after every touchdown. In swing the toe moves
from the previous landing to the next one with a minimum-jerk (quintic) progress
``s(u) = 10u³ - 15u⁴ + 6u⁵`` and rises by ``16 H u²(1 - u)²`` (``u`` = swing phase, ``H`` =
clearance at mid-swing): zero speed at lift-off and touchdown, the foot slowing smoothly as
it lands, and close to the floor it rises faster than it moves forward. The foot pitches
toes-down about the toe early in the swing (up to 20 degrees at u = 0.25, the heel higher
than the toe; a stand-in for push-off that keeps the ankle inside its range) and is flat
again well before it lands; its lateral axis stays horizontal.

Motion: key trajectories (pelvis progress splined through the midpoints of the feet at
every touchdown, lateral sway toward the stance foot, vertical bob, pelvis rotation and
list; trunk counter-rotation; arms swinging against the legs) give a reference pose; the
IK moves the root and the legs (hips, knees, ankles) as little as possible from it so that
both feet are exactly where the gait puts them (stance feet at their landing points,
swing feet on their prescribed paths); the root weighs 10 times a leg joint there, so the
pelvis keeps to its reference. Arms, spine, neck and wrists keep their key values. Flat
feet have no heel rise, so the trailing ankle reaches its 30 degree dorsiflexion limit
around lift-off on some seeds (the IK keeps every joint in range).

Camera: static, ahead of the walker and to one side, 35-50 degrees from the heading and
2.0-2.6 m high (a 3/4 view from slightly above, so that the far leg and arm show between
the near ones), fitted to frame the whole walk.

The motion is a function of time: a render of n frames is the first n frames of a longer
one with the same seed (the camera is fitted to max(n, 240) frames).

The truth (``constraints``): for every stance phase k of each foot,
``SiteConstraint(site, FixedPoint(p_k), active=mask_k)`` for its heel and toe, ``mask_k``
the frames of that stance (:func:`stance_schedule` reads the schedule back). What a user
knows (``prior``): the four sole sites touch one horizontal plane, the floor.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from pathlib import Path

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import CubicSpline, PchipInterpolator  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.prior import SurfacePrior  # noqa: E402
from geotrack.surfaces import FixedPoint, SiteConstraint  # noqa: E402
from sim_scenes import _ik, _render, _scene, body  # noqa: E402
from sim_scenes._contacts import check_no_penetration  # noqa: E402
from sim_scenes._scene import Motion, check_params  # noqa: E402

__all__ = [
    "DEFAULTS",
    "MAX_FRAMES",
    "FOOT_SITES",
    "WalkParams",
    "Footstep",
    "params",
    "footsteps",
    "foot_sites",
    "stance_schedule",
    "scene_xml",
    "build",
]

XML_PATH = Path(__file__).with_name("walk.xml")
# 60 fps: at 30 fps a swinging foot moves up to 19 px a frame at 640x480 (seed 0), beyond
# what the tracker follows (with the true contacts it lost the walker at the first touch-
# down after a lost swing); at 60 fps 9 px, and the same walk (4 s, 7-8 steps) holds.
# Gait laboratories film at 60-200 fps.
DEFAULTS = {"n_frames": 240, "width": 640, "height": 480, "fps": 60.0}
MAX_FRAMES = 600  # the footsteps and the camera fit are planned for <= 10 s

FOOT_SITES = body.FOOT_SITES
_SIDES = ("l", "r")
_LEFT = {"l": 1.0, "r": -1.0}  # the side's sign along the walker's left axis

_LEGS = tuple(
    f"{j}_{s}"
    for s in _SIDES
    for j in ("hip_flex", "hip_abd", "hip_rot", "knee", "ankle_flex", "ankle_inv")
)
_IK_JOINTS = ("root",) + _LEGS

# body.xml: hip joint in the pelvis frame (left; the right one mirrored), segment lengths,
# and the foot: sole 0.08 m below the ankle, sole centre 0.05 m ahead of it, heel and toe
# sites 0.14 m behind and ahead of the sole centre.
_HIP = np.array([0.0, 0.09, -0.06])
_THIGH, _SHANK = 0.42, 0.40
_ANKLE_HEIGHT = 0.08
_SOLE_AHEAD = 0.05
_HALF_FOOT = 0.14
# Reference hip-to-ankle distance of the stance legs, metres (0.82 straight; 0.817: the
# knee bent ~10 degrees), and the pelvis's sway toward the stance foot (m) and list (deg).
_LEG_REACH = 0.817
_SWAY = 0.025
_ROLL_DEG = 3.0
# IK weight of the root's distance from its reference (per metre and radian; the leg
# joints weigh 1): the pelvis follows its smooth reference and the legs take up the rest.
_ROOT_WEIGHT = 10.0

# Peak toe-down pitch of the swing foot (the flat-foot stance ends flat, so this stands in
# for push-off: it keeps the ankle inside its 30 degree dorsiflexion limit in early swing).
_SWING_PITCH_DEG = 20.0
_PITCH_PEAK = 0.25**2 * 0.75**6  # max of u²(1 - u)⁶, at u = 0.25
# Reference pelvis progress at a touchdown: this far behind the midpoint of the two soles
# (the ankles are 0.05 m behind the soles' centres, and a trailing foot kept flat until
# lift-off needs the hips back over it).
_PELVIS_BACK = 0.09
_N_STEPS = 32  # touchdowns planned: from 4 before t = 0 to past MAX_FRAMES at any cadence
_FIRST = -4  # index of the first planned touchdown (k = _FIRST ... _FIRST + _N_STEPS - 1)
_PLAN_FRAMES = DEFAULTS["n_frames"]
# Target image correlation length of the body noise at 640x480 (docs/facts.md: 1.5-3.5 px
# tracks best), as the ski scene.
_TEXTURE_PX = 3.0


@dataclass(frozen=True)
class WalkParams:
    """Seeded scene parameters (angles in degrees, lengths in metres, times in seconds)."""

    step_length: float
    step_jitter: tuple
    step_period: float
    swing_fraction: float
    stance_width: float
    toe_out_deg: float
    heading_deg: float
    swing_height: float
    arm_swing_deg: float
    pelvis_yaw_deg: float
    first_side: str
    phase: float
    cam_distance: float
    cam_azimuth_deg: float
    cam_side: float
    cam_height: float


def params(seed: int, **overrides) -> WalkParams:
    """The seeded variation: step length, cadence, stance width, heading, swing height, arm
    swing, camera placement. Keyword overrides replace single fields, e.g.
    ``params(0, step_length=0.5)``."""
    p = check_params(WalkParams, _seeded(seed), overrides, "walk")
    if not 0.0 < p.swing_fraction < 1.0:
        raise GeoTrackError(
            f"swing_fraction must be in (0, 1) (below 1 leaves double support); "
            f"got {p.swing_fraction!r}"
        )
    return p


def _seeded(seed: int) -> WalkParams:
    rng = np.random.default_rng([int(seed), 0x3A1C])
    period = float(rng.uniform(0.55, 0.65))  # 92-109 steps per minute
    return WalkParams(
        step_length=float(rng.uniform(0.38, 0.48)),
        step_jitter=tuple(float(v) for v in np.clip(rng.normal(0, 0.015, _N_STEPS), -0.03, 0.03)),
        step_period=period,
        swing_fraction=float(rng.uniform(0.77, 0.82)),
        stance_width=float(rng.uniform(0.19, 0.24)),
        toe_out_deg=float(rng.uniform(3.0, 8.0)),
        heading_deg=float(rng.uniform(-30.0, 30.0)),
        swing_height=float(rng.uniform(0.05, 0.10)),
        arm_swing_deg=float(rng.uniform(12.0, 25.0)),
        pelvis_yaw_deg=float(rng.uniform(3.0, 6.0)),
        first_side=str(rng.choice(_SIDES)),
        phase=float(rng.uniform(0.0, period)),
        cam_distance=float(rng.uniform(5.5, 6.5)),
        cam_azimuth_deg=float(rng.uniform(35.0, 50.0)),
        cam_side=float(rng.choice([-1.0, 1.0])),
        cam_height=float(rng.uniform(2.0, 2.6)),
    )


def scene_xml() -> str:
    """The floor environment MJCF."""
    return XML_PATH.read_text()


# -- footsteps ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Footstep:
    """One landing: the foot (``side``), touchdown and lift-off times (s; lift-off is inf
    for a stance that outlasts the plan) and the heel and toe points (3,) on the floor."""

    side: str
    touchdown_s: float
    liftoff_s: float
    heel: np.ndarray
    toe: np.ndarray

    @property
    def sole(self) -> np.ndarray:
        return (self.heel + self.toe) / 2


def _axes(p: WalkParams) -> tuple[np.ndarray, np.ndarray]:
    psi = np.radians(p.heading_deg)
    return np.array([np.cos(psi), np.sin(psi), 0.0]), np.array([-np.sin(psi), np.cos(psi), 0.0])


def _foot_yaw(p: WalkParams, side: str) -> float:
    return np.radians(p.heading_deg + _LEFT[side] * p.toe_out_deg)


def footsteps(p: WalkParams) -> tuple[Footstep, ...]:
    """Every planned landing, in time order (touchdown k = 0 at ``p.phase``; the first four
    are before t = 0, so both feet have landed before the clip starts)."""
    forward, left = _axes(p)
    other = {"l": "r", "r": "l"}
    swing_s = p.swing_fraction * p.step_period
    progress = np.cumsum(p.step_length + np.asarray(p.step_jitter))
    progress -= progress[-_FIRST]  # touchdown 0 lands at progress 0
    steps = []
    for j in range(_N_STEPS):
        k = j + _FIRST
        side = p.first_side if k % 2 == 0 else other[p.first_side]
        yaw = _foot_yaw(p, side)
        f = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        sole = progress[j] * forward + _LEFT[side] * p.stance_width / 2 * left
        t_down = p.phase + k * p.step_period
        # this foot's next touchdown is k + 2; it lifts off one swing earlier
        t_up = t_down + 2 * p.step_period - swing_s if j + 2 < _N_STEPS else np.inf
        steps.append(Footstep(side, t_down, t_up, sole - _HALF_FOOT * f, sole + _HALF_FOOT * f))
    return tuple(steps)


def _swing_progress(u):
    """Minimum-jerk progress 0 -> 1 and the height profile 0 -> 1 -> 0 of a swing phase u."""
    return 10 * u**3 - 15 * u**4 + 6 * u**5, 16 * u**2 * (1 - u) ** 2


def foot_sites(p: WalkParams, steps, t: float) -> dict:
    """Where each foot is at time ``t`` (s): side -> (heel (3,), toe (3,), index into
    ``steps`` of its stance, or -1 in swing)."""
    swing_s = p.swing_fraction * p.step_period
    out = {}
    for side in _SIDES:
        mine = [j for j, s in enumerate(steps) if s.side == side]
        current = [j for j in mine if steps[j].touchdown_s <= t]
        if not current:
            raise GeoTrackError(f"walk: time {t} s is before the planned footsteps")
        j = current[-1]
        step = steps[j]
        if t <= step.liftoff_s:
            out[side] = (step.heel, step.toe, j)
            continue
        nxt = steps[mine[mine.index(j) + 1]]
        u = (t - step.liftoff_s) / swing_s
        s, h = _swing_progress(u)
        toe = step.toe + s * (nxt.toe - step.toe) + np.array([0.0, 0.0, p.swing_height * h])
        # toes down early in the swing, pitched about the toe (which keeps the clearance)
        pitch = np.radians(_SWING_PITCH_DEG) * u**2 * (1 - u) ** 6 / _PITCH_PEAK
        yaw = _foot_yaw(p, side)
        f = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
        out[side] = (toe - 2 * _HALF_FOOT * f, toe, -1)
    return out


def stance_schedule(seq_or_motion) -> dict:
    """The true contact schedule of a walk Sequence or Motion: site -> bool array (T,),
    True in the frames where a FixedPoint constraint on that site is active."""
    n = len(seq_or_motion.qpos)
    out = {s: np.zeros(n, dtype=bool) for s in FOOT_SITES}
    for c in seq_or_motion.constraints:
        if isinstance(c.surface, FixedPoint) and c.site in out:
            out[c.site] |= np.ones(n, bool) if c.active is None else c.active[:n]
    return out


# -- key trajectories -----------------------------------------------------------------------
def _pelvis_planar(p: WalkParams, steps, t: np.ndarray) -> dict:
    """Reference pelvis at times ``t`` (s), all but its height: position in the floor plane
    (T, 3) with z = 0, yaw and roll (rad), and the gait signals ``lead`` (+1 when the left
    foot has just landed ahead, -1 the right; peaks at each touchdown) and ``stance`` (+1
    in the middle of the left foot's single support, -1 the right's)."""
    forward, left = _axes(p)
    period, swing_s = p.step_period, p.swing_fraction * p.step_period
    first = steps[-_FIRST]
    sign = _LEFT[first.side]
    lead = sign * np.cos(np.pi * (t - first.touchdown_s) / period)
    stance = sign * np.cos(np.pi * (t - first.touchdown_s - period + swing_s / 2) / period)
    times = np.array([s.touchdown_s for s in steps[1:]])
    mids = np.array([(a.sole + b.sole) @ forward / 2 for a, b in zip(steps[:-1], steps[1:])])
    progress = CubicSpline(times, mids - _PELVIS_BACK, bc_type="natural")(t)
    return {
        "xy": progress[:, None] * forward + _SWAY * stance[:, None] * left,
        "yaw": np.radians(p.heading_deg) - np.radians(p.pelvis_yaw_deg) * lead,
        "roll": np.radians(_ROLL_DEG) * stance,  # the swing side drops
        "lead": lead,
    }


def _pelvis_height(p: WalkParams, steps, t: np.ndarray) -> np.ndarray:
    """Reference pelvis height (T,), metres: a spline through knots at every touchdown,
    lift-off and middle of single support, where the highest hip stands a leg of
    :data:`_LEG_REACH` from its stance foot's ankle (the longest horizontal reach decides;
    the pelvis is lowest as a foot lands, highest over the stance foot)."""
    swing_s = p.swing_fraction * p.step_period
    knots, stance_sets = [], []
    for j in range(1, len(steps) - 2):
        lift = steps[j + 1].touchdown_s - swing_s  # steps[j - 1] lifts off
        knots += [steps[j].touchdown_s, lift, (lift + steps[j + 1].touchdown_s) / 2]
        stance_sets += [(j - 1, j), (j - 1, j), (j,)]
    knots = np.array(knots)
    planar = _pelvis_planar(p, steps, knots)
    heights = []
    for i, members in enumerate(stance_sets):
        rot = _rotation(planar["yaw"][i], planar["roll"][i])
        z = []
        for j in members:
            hip = planar["xy"][i] + rot @ (_HIP * [1, _LEFT[steps[j].side], 1])
            ankle = _ankle(steps[j].heel, steps[j].toe)
            reach = np.linalg.norm((ankle - hip)[:2])
            if reach >= _LEG_REACH:
                raise GeoTrackError(
                    f"walk: a stance foot is {reach:.2f} m from the hip (step_length "
                    f"{p.step_length:g} m); the legs reach {_LEG_REACH} m: take shorter steps"
                )
            z.append(ankle[2] + np.sqrt(_LEG_REACH**2 - reach**2) - hip[2])
        heights.append(min(z))
    # shape-preserving (no dip below the knots that would bend the stance knees more)
    return PchipInterpolator(knots, heights)(t)


def _keys(p: WalkParams, steps, t: np.ndarray) -> dict:
    """Reference trajectories at times ``t`` (s): pelvis position and angles, upper body."""
    planar = _pelvis_planar(p, steps, t)
    yaw_osc = planar["yaw"] - np.radians(p.heading_deg)
    roll = planar["roll"]
    first = steps[-_FIRST]
    # the arms swing against the legs, 50 ms behind them: + = right arm forward
    arm = np.radians(p.arm_swing_deg) * _LEFT[first.side]
    arm = arm * np.cos(np.pi * (t - 0.05 - first.touchdown_s) / p.step_period)
    ones = np.ones_like(t)
    pelvis = planar["xy"].copy()
    pelvis[:, 2] = _pelvis_height(p, steps, t)
    return {
        "pelvis": pelvis,
        "yaw": planar["yaw"],
        "roll": roll,
        "joints": {
            "spine_flex": np.radians(4.0) * ones,
            "spine_lat": -0.7 * roll,
            "spine_rot": -1.5 * yaw_osc,  # the chest turns against the pelvis
            "neck_flex": np.radians(8.0) * ones,
            "neck_rot": 0.5 * yaw_osc,  # the head looks ahead
            "shoulder_flex_l": np.radians(3.0) - arm,
            "shoulder_flex_r": np.radians(3.0) + arm,
            "shoulder_abd_l": np.radians(7.0) * ones,
            "shoulder_abd_r": np.radians(7.0) * ones,
            "elbow_l": np.radians(18.0) - 0.4 * arm,
            "elbow_r": np.radians(18.0) + 0.4 * arm,
        },
    }


def _ankle(heel, toe) -> np.ndarray:
    """The ankle joint (3,) of a foot with its heel and toe sites at ``heel``, ``toe``."""
    f = (toe - heel) / np.linalg.norm(toe - heel)
    up = np.cross(np.cross(f, [0.0, 0.0, 1.0]), f)  # the foot's up axis (lateral horizontal)
    return heel + (_HALF_FOOT - _SOLE_AHEAD) * f + _ANKLE_HEIGHT * up / np.linalg.norm(up)


def _rotation(yaw: float, roll: float) -> np.ndarray:
    cz, sz, cx, sx = np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ rx


def _leg_reference(hip, rot, heel, toe) -> dict:
    """Sagittal-plane two-link estimate of one leg's angles reaching the foot with heel and
    toe at ``heel``, ``toe`` (3,) from a hip at ``hip`` (3,) of a pelvis rotated ``rot``.
    Only a starting point: the IK makes it exact."""
    f = rot.T @ ((toe - heel) / np.linalg.norm(toe - heel))
    v = rot.T @ (_ankle(heel, toe) - hip)
    d = float(np.clip(np.linalg.norm(v), 0.3, 0.815))
    knee = np.pi - np.arccos((_THIGH**2 + _SHANK**2 - d**2) / (2 * _THIGH * _SHANK))
    alpha = np.arccos((_THIGH**2 + d**2 - _SHANK**2) / (2 * _THIGH * d))
    hip_flex = np.arctan2(v[0], -v[2]) + alpha
    pitch = np.arctan2(f[2], np.hypot(f[0], f[1]))  # toes up
    return {
        "hip_flex": hip_flex,
        "knee": knee,
        "ankle_flex": pitch + knee - hip_flex,
        "yaw": np.arctan2(f[1], f[0]),
        "abd": np.arctan2(v[1], -v[2]),
    }


def _reference(model, data, p: WalkParams, keys: dict, feet: dict, i: int) -> np.ndarray:
    pos = keys["pelvis"][i]
    rot = _rotation(keys["yaw"][i], keys["roll"][i])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    data.qpos[:] = model.qpos0
    data.joint("root").qpos[:] = np.concatenate([pos, quat])
    for side in _SIDES:
        e = _LEFT[side]
        heel, toe, _ = feet[side]
        leg = _leg_reference(pos + rot @ (_HIP * [1, e, 1]), rot, heel, toe)
        abd = e * leg["abd"]
        data.joint(f"hip_flex_{side}").qpos[0] = leg["hip_flex"]
        data.joint(f"knee_{side}").qpos[0] = leg["knee"]
        data.joint(f"ankle_flex_{side}").qpos[0] = leg["ankle_flex"]
        data.joint(f"hip_abd_{side}").qpos[0] = abd
        data.joint(f"ankle_inv_{side}").qpos[0] = abd
        data.joint(f"hip_rot_{side}").qpos[0] = e * leg["yaw"]
    for name, values in keys["joints"].items():
        data.joint(name).qpos[0] = values[i]
    return data.qpos.copy()


@functools.lru_cache(maxsize=4)
def _solve(p: WalkParams, n: int, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact qpos (n, nq) of the first n frames, and the stance index (n, 2) of each
    foot (l, r) per frame (an index into :func:`footsteps`, -1 in swing); read-only."""
    model = _render.compile_xml(body.body_xml(), "walk body_xml")
    data = mujoco.MjData(model)
    steps = footsteps(p)
    t = np.arange(n) / fps
    if t[-1] >= steps[-3].touchdown_s:
        raise GeoTrackError(
            f"walk: {n} frames at {fps:g} fps outlast the {_N_STEPS} planned steps of "
            f"{p.step_period:g} s; use fewer frames or a longer step_period"
        )
    keys = _keys(p, steps, t)
    flats = [_ik.Flat(f"toe_{s}", (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)) for s in _SIDES]
    qpos = np.empty((n, model.nq))
    stance = np.empty((n, 2), dtype=int)
    previous = None
    for i in range(n):
        feet = foot_sites(p, steps, t[i])
        q_ref = _reference(model, data, p, keys, feet, i)
        targets = [
            SiteConstraint(f"{site}_{s}", FixedPoint(point))
            for s in _SIDES
            for site, point in zip(("heel", "toe"), feet[s][:2], strict=True)
        ]
        res = _ik.solve_ik(
            model,
            q_ref,
            targets,
            joints=_IK_JOINTS,
            flats=flats,
            q_init=previous,
            weights={"root": _ROOT_WEIGHT},
        )
        if res.status is not _ik.IKStatus.CONVERGED:
            raise GeoTrackError(
                f"walk IK failed at frame {i} (residual {res.max_residual:.3g} m); "
                f"this seed's gait is out of reach: try another seed"
            )
        qpos[i] = previous = res.qpos
        stance[i] = [feet[s][2] for s in _SIDES]
    qpos.flags.writeable = False
    stance.flags.writeable = False
    return qpos, stance


# -- camera ---------------------------------------------------------------------------------
def _fit_camera(p: WalkParams, model, qpos, width: int, height: int) -> Camera:
    """A static camera ahead of the walker and to one side, above head height (a 3/4 view:
    the walker comes toward it obliquely), framing every geom over the trajectory."""
    pts, rad = _render.geom_spheres(model, qpos)
    centre = pts.mean(axis=0)
    b = np.radians(p.heading_deg + p.cam_side * p.cam_azimuth_deg)
    eye = centre + p.cam_distance * np.array([np.cos(b), np.sin(b), 0.0])
    eye[2] = p.cam_height
    return _render.frame_spheres(eye, centre, pts, rad, width=width, height=height, margin=1.06)


def _constraints(p: WalkParams, stance: np.ndarray, n_frames: int) -> tuple:
    """One heel and one toe FixedPoint per stance phase seen in the first ``n_frames``,
    active in exactly that stance's frames."""
    steps = footsteps(p)
    out = []
    for j, step in enumerate(steps):
        col = _SIDES.index(step.side)
        mask = stance[:n_frames, col] == j
        if mask.any():
            out.append(SiteConstraint(f"heel_{step.side}", FixedPoint(step.heel), active=mask))
            out.append(SiteConstraint(f"toe_{step.side}", FixedPoint(step.toe), active=mask))
    return tuple(out)


def build(
    *,
    n_frames: int,
    width: int,
    height: int,
    fps: float,
    seed: int,
    walk_params: WalkParams | None = None,
) -> Motion:
    """The walk scene's motion, camera and scheduled constraints (see sim_scenes._scene).

    ``walk_params`` (from :func:`params`) replaces the seeded ones.
    """
    _scene.check_n_frames("walk", n_frames, MAX_FRAMES, fps, "the footsteps")
    p = _seeded(seed) if walk_params is None else walk_params
    plan = max(n_frames, _PLAN_FRAMES)
    qpos, stance = _solve(p, plan, float(fps))
    model = _render.compile_xml(body.body_xml(), "walk body_xml")
    camera = _fit_camera(p, model, qpos, width, height)
    noise_length = _scene.noise_length(camera, qpos, _TEXTURE_PX)
    env = scene_xml()
    merged = _render.compile_xml(
        body.to_string(body.merge(body.parse(env), body.load_body())), "walk scene"
    )
    check_no_penetration("walk", merged, model, qpos)
    return Motion(
        scene_xml=env,
        body_xml=body.body_xml(noise_length=noise_length),
        qpos=np.array(qpos[:n_frames]),
        camera=camera,
        constraints=_constraints(p, stance, n_frames),
        tracked_joints=tuple(model.joint(j).name for j in range(model.njnt)),
        params={"walk": asdict(p), "noise_length_m": noise_length},
        prior=(SurfacePrior(FOOT_SITES, "contact", direction=(0.0, 0.0, 1.0)),),
    )
