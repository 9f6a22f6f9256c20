"""Ski scene (paper, section 4.1): a skier descends a slope with turns; the skis stay on it.

The slope is the plane ``n·x = 0``, ``n = (sin a, 0, cos a)``, falling toward +x (fall line
``d = (cos a, 0, -sin a)``, lateral ``l = (0, 1, 0)``). The skis belong to the feet of the
body model (``body_xml`` of this scene), with contact sites ``ski_l_tip``, ``ski_l_tail``,
``ski_r_tip``, ``ski_r_tail`` on their undersides. In every frame those four sites lie on
the slope and each ski's lateral axis is parallel to it (flat skis), by IK to 1e-9 m.

Motion: cubic-spline key trajectories of a non-periodic descent: lateral turn apexes at
seeded times and offsets, speed with a seeded acceleration, knee/hip flexion deepest at the
apexes, upper-body counter-rotation against the skis' heading, lean into the turns, an arm
swing reaching forward for the next pole plant. The IK then moves the root and the legs
(hips, knees, ankles) as little as possible to put the skis exactly on the snow.

The motion is a function of time: a render of n frames is the first n frames of a longer
one with the same seed (the camera is fitted to max(n, 140) frames).

What a user knows (``prior``): the four ski sites stay on one plane, the slope. Its
inclination is not known: the paper initialises the slope from model fitting on a few
frames and re-estimates it (sec. 4.1), so the prior states no direction.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from geotrack.prior import SurfacePrior  # noqa: E402
from geotrack.surfaces import Plane, SiteConstraint  # noqa: E402
from sim_scenes import _ik, _render, _scene, body  # noqa: E402
from sim_scenes._contacts import check_no_penetration  # noqa: E402
from sim_scenes._scene import Motion  # noqa: E402

__all__ = [
    "DEFAULTS",
    "MAX_FRAMES",
    "SKI_SITES",
    "TRACKED_JOINTS",
    "SkiParams",
    "params",
    "slope_plane",
    "body_xml",
    "build",
]

XML_PATH = Path(__file__).with_name("ski.xml")
DEFAULTS = {"n_frames": 140, "width": 640, "height": 480, "fps": 30.0}
MAX_FRAMES = 300  # the slope, the path and the camera fit are planned for <= 10 s

SKI_SITES = ("ski_l_tip", "ski_l_tail", "ski_r_tip", "ski_r_tail")

_LEGS = tuple(
    f"{j}_{s}"
    for s in ("l", "r")
    for j in ("hip_flex", "hip_abd", "hip_rot", "knee", "ankle_flex", "ankle_inv")
)
_ARMS = tuple(
    f"{j}_{s}"
    for s in ("l", "r")
    for j in ("shoulder_flex", "shoulder_abd", "shoulder_rot", "elbow")
)
_SPINE = ("spine_flex", "spine_lat", "spine_rot")
# Neck and wrists are held constant in this scene, so a tracker leaves them at q0.
TRACKED_JOINTS = ("root",) + _SPINE + _ARMS + _LEGS
_IK_JOINTS = ("root",) + _LEGS

# Ski geometry in the foot frame: body.xml's sole is 0.08 m below the ankle and the boot is
# centred at x = 0.05; the ski (1.6 m x 0.1 m x 0.02 m) is centred under the boot.
_SKI_HALF = (0.8, 0.05, 0.01)
_SKI_X, _SKI_Z = 0.05, -0.09
_UNDERSIDE = _SKI_Z - _SKI_HALF[2]

# Body proportions used for the reference pelvis height (body.xml).
_HIP_DROP, _THIGH, _SHANK = 0.06, 0.42, 0.40
# Leg flexion: hip θ, knee (1 + k) θ, ankle k θ keeps the shank tilt k θ under the body
# and the ankle inside its 30° dorsiflexion limit at θ <= 33°.
_ANKLE = 0.85
_G = 9.81

_PLAN_FRAMES = DEFAULTS["n_frames"]
# Target image correlation length of the body noise at 640x480 (docs/facts.md: 1.5-3.5 px tracks
# best), set through NOISE_LENGTH_PER_REPEAT; measured per part at 640x480, seed 0: 1.1-3.9
# px, mean 2.2 (thin capsules and the skis at grazing angles come out finer).
_TEXTURE_PX = 3.0


@dataclass(frozen=True)
class SkiParams:
    """Seeded scene parameters (angles in degrees, lengths in metres, times in seconds)."""

    slope_deg: float
    speed: float
    accel: float
    turn_times: tuple
    turn_offsets: tuple
    flex_apex_deg: tuple
    stance: float
    cam_distance: float
    cam_azimuth_deg: float
    cam_height: float


def params(seed: int, **overrides) -> SkiParams:
    """The seeded variation: slope angle, speed, turn timing and size, camera placement.

    Keyword overrides replace single fields, e.g. ``params(0, slope_deg=25.0)``.
    """
    return _scene.check_params(SkiParams, _seeded(seed), overrides, "ski")


def _seeded(seed: int) -> SkiParams:
    rng = np.random.default_rng([int(seed), 0x5C1])
    first = rng.uniform(0.3, 0.9)
    gaps = rng.uniform(1.25, 1.8, size=10)
    times = np.concatenate([[first - gaps[0]], first + np.concatenate([[0], np.cumsum(gaps[1:])])])
    sign = rng.choice([-1.0, 1.0])
    offsets = sign * (-1.0) ** np.arange(len(times)) * rng.uniform(0.2, 0.35, size=len(times))
    return SkiParams(
        slope_deg=float(rng.uniform(16.0, 24.0)) if seed else 20.0,
        speed=float(rng.uniform(1.0, 1.25)),
        accel=float(rng.uniform(-0.1, 0.0)),
        turn_times=tuple(float(t) for t in times),
        turn_offsets=tuple(float(o) for o in offsets),
        flex_apex_deg=tuple(float(f) for f in rng.uniform(27.0, 33.0, size=len(times))),
        stance=float(rng.uniform(0.22, 0.28)),
        cam_distance=float(rng.uniform(8.0, 9.0)),
        cam_azimuth_deg=float(rng.uniform(-10.0, 10.0)),
        cam_height=float(rng.uniform(0.9, 1.4)),
    )


def slope_plane(slope_deg: float) -> Plane:
    """The slope as a geotrack Plane (world frame)."""
    a = np.radians(slope_deg)
    return Plane([np.sin(a), 0.0, np.cos(a)], 0.0)


def body_xml(*, noise_length: float | None = None) -> str:
    """The body model with the skis rigidly attached to the feet (self-contained MJCF)."""
    root = body.load_body()
    if noise_length is not None:
        body.set_noise_length(root, noise_length)
    asset = root.find("asset")
    ET.SubElement(
        asset,
        "texture",
        name="tex_ski",
        type="2d",
        builtin="flat",
        width="64",
        height="64",
        rgb1="0.35 0.0 0.1",
        mark="random",
        random="0.5",
        markrgb="1.0 0.6 0.75",
    )
    rep = body.NOISE_LENGTH_PER_REPEAT / noise_length if noise_length else 3.0
    ET.SubElement(
        asset,
        "material",
        name="mat_ski",
        texture="tex_ski",
        texuniform="true",
        texrepeat=f"{rep:.6g} {rep:.6g}",
        specular="0",
        shininess="0",
    )
    hx, hy, hz = _SKI_HALF
    for side in ("l", "r"):
        foot = next(b for b in root.iter("body") if b.get("name") == f"foot_{side}")
        ET.SubElement(
            foot,
            "geom",
            name=f"ski_{side}",
            type="box",
            pos=f"{_SKI_X} 0 {_SKI_Z}",
            size=f"{hx} {hy} {hz}",
            material="mat_ski",
        )
        for end, x in (("tip", _SKI_X + hx), ("tail", _SKI_X - hx)):
            ET.SubElement(
                foot, "site", name=f"ski_{side}_{end}", pos=f"{x} 0 {_UNDERSIDE}", size="0.01"
            )
    return body.to_string(root)


def scene_xml(slope_deg: float) -> str:
    """The slope environment MJCF, inclined by ``slope_deg``."""
    root = ET.parse(XML_PATH).getroot()
    half = np.radians(slope_deg) / 2
    geom = next(g for g in root.iter("geom") if g.get("name") == "slope")
    geom.set("quat", f"{np.cos(half):.17g} 0 {np.sin(half):.17g} 0")
    return body.to_string(root)


# -- key trajectories -----------------------------------------------------------------------
def _keys(p: SkiParams, t: np.ndarray) -> dict:
    """Reference trajectories at times ``t`` (s): path, heading, lean and joint angles."""
    a = np.radians(p.slope_deg)
    fall = np.array([np.cos(a), 0.0, -np.sin(a)])
    lateral = np.array([0.0, 1.0, 0.0])
    normal = np.array([np.sin(a), 0.0, np.cos(a)])
    times = np.asarray(p.turn_times)
    lat = CubicSpline(times, np.asarray(p.turn_offsets), bc_type="natural")
    # Deepest flexion at the apexes, most extended at the transitions between them.
    mids = (times[:-1] + times[1:]) / 2
    flex_t = np.concatenate([times, mids])
    flex_v = np.concatenate([p.flex_apex_deg, np.full(len(mids), 18.0)])
    order = np.argsort(flex_t)
    flex = CubicSpline(flex_t[order], np.radians(flex_v[order]), bc_type="natural")

    s, sd, sdd = p.speed * t + 0.5 * p.accel * t**2, p.speed + p.accel * t, np.full_like(t, p.accel)
    y, yd, ydd = lat(t), lat(t, 1), lat(t, 2)
    path = s[:, None] * fall + y[:, None] * lateral
    heading = np.arctan2(yd, sd)  # angle from the fall line toward +y (left), rad
    speed2 = sd**2 + yd**2
    curvature = (sd * ydd - yd * sdd) / speed2**1.5
    lean = -0.6 * np.arctan(curvature * speed2 / _G)  # into the turn (negative roll = left)
    swing = -yd / np.max(np.abs(lat(np.linspace(times[0], times[-1], 400), 1)))
    theta = flex(t)
    return {
        "fall": fall,
        "lateral": lateral,
        "normal": normal,
        "path": path,
        "heading": heading,
        "lean": lean,
        "theta": theta,
        "joints": {
            "spine_flex": np.radians(12.0) + 0.4 * theta,
            "spine_lat": -0.5 * lean,
            "spine_rot": np.clip(-0.7 * heading, np.radians(-40), np.radians(40)),
            "neck_flex": np.full_like(t, np.radians(12.0)),
            "shoulder_flex_l": np.radians(25.0 + 15.0 * swing),
            "shoulder_flex_r": np.radians(25.0 - 15.0 * swing),
            "shoulder_abd_l": np.radians(20.0 + 3.0 * swing),
            "shoulder_abd_r": np.radians(20.0 - 3.0 * swing),
            "shoulder_rot_l": np.radians(5.0 * swing),
            "shoulder_rot_r": np.radians(-5.0 * swing),
            "elbow_l": np.radians(55.0 + 10.0 * swing),
            "elbow_r": np.radians(55.0 - 10.0 * swing),
            "wrist_flex_l": np.full_like(t, np.radians(10.0)),
            "wrist_flex_r": np.full_like(t, np.radians(10.0)),
        },
    }


def _pelvis_frame(keys: dict, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Reference pelvis position (3,) and rotation (3, 3) at frame ``i``."""
    fall, lateral, normal = keys["fall"], keys["lateral"], keys["normal"]
    psi, lean, theta = keys["heading"][i], keys["lean"][i], keys["theta"][i]
    forward = np.cos(psi) * fall + np.sin(psi) * lateral
    # Skiers stand between perpendicular to the slope and upright.
    up = normal + 0.6 * np.array([0.0, 0.0, 1.0])
    up = up - (up @ forward) * forward
    up /= np.linalg.norm(up)
    up = np.cos(lean) * up + np.sin(lean) * np.cross(forward, up)
    left = np.cross(up, forward)
    rot = np.stack([forward, left, up], axis=1)
    height = _HIP_DROP + _THIGH * np.cos(theta) + _SHANK * np.cos(_ANKLE * theta) - _UNDERSIDE
    return keys["path"][i] + height * up, rot


def _reference(model, data, keys, i, p: SkiParams) -> np.ndarray:
    pos, rot = _pelvis_frame(keys, i)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    data.qpos[:] = model.qpos0
    data.joint("root").qpos[:] = np.concatenate([pos, quat])
    theta = keys["theta"][i]
    abd = np.arctan2(p.stance / 2 - 0.09, _THIGH + _SHANK)
    for s in ("l", "r"):
        data.joint(f"hip_flex_{s}").qpos[0] = theta
        data.joint(f"knee_{s}").qpos[0] = (1 + _ANKLE) * theta
        data.joint(f"ankle_flex_{s}").qpos[0] = _ANKLE * theta
        data.joint(f"hip_abd_{s}").qpos[0] = abd
        data.joint(f"ankle_inv_{s}").qpos[0] = abd
    for name, values in keys["joints"].items():
        data.joint(name).qpos[0] = values[i]
    return data.qpos.copy()


def _solve(p: SkiParams, n: int, fps: float) -> tuple[mujoco.MjModel, np.ndarray]:
    """Body model and the exact qpos (n, nq) of the first n frames."""
    model = _render.compile_xml(body_xml(), "ski body_xml")
    data = mujoco.MjData(model)
    keys = _keys(p, np.arange(n) / fps)
    plane = slope_plane(p.slope_deg)
    constraints = [SiteConstraint(s, plane) for s in SKI_SITES]
    flats = [_ik.Flat(f"ski_{s}_tip", (0.0, 1.0, 0.0), tuple(plane.normal)) for s in ("l", "r")]
    qpos = np.empty((n, model.nq))
    previous = None
    for i in range(n):
        q_ref = _reference(model, data, keys, i, p)
        res = _ik.solve_ik(
            model, q_ref, constraints, joints=_IK_JOINTS, flats=flats, q_init=previous
        )
        if res.status is not _ik.IKStatus.CONVERGED:
            raise GeoTrackError(
                f"ski IK failed at frame {i} (residual {res.max_residual:.3g} m); "
                f"this seed's motion is out of reach: try another seed"
            )
        qpos[i] = previous = res.qpos
    return model, qpos


# -- camera ---------------------------------------------------------------------------------
def _extent_points(model, qpos) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) and radii (N,) bounding every geom over the trajectory."""
    data = mujoco.MjData(model)
    pts, rad = [], []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for g in range(model.ngeom):
            c, R = data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
                pts.append(c + (corners * model.geom_size[g]) @ R.T)
                rad.append(np.zeros(8))
            else:
                pts.append(c[None])
                rad.append([model.geom_rbound[g]])
    return np.concatenate(pts), np.concatenate(rad)


def _fit_camera(p: SkiParams, model, qpos, width: int, height: int) -> Camera:
    """A static camera downhill of the path that keeps every geom inside the image."""
    keys = _keys(p, np.zeros(1))
    fall, lateral, normal = keys["fall"], keys["lateral"], keys["normal"]
    pts, rad = _extent_points(model, qpos)
    centre = pts.mean(axis=0)
    b = np.radians(p.cam_azimuth_deg)
    eye = centre + p.cam_distance * (np.cos(b) * fall + np.sin(b) * lateral)
    eye = eye - (normal @ eye) * normal + p.cam_height * np.array([0.0, 0.0, 1.0])
    return _render.frame_spheres(eye, centre, pts, rad, width=width, height=height, margin=1.06)


def build(
    *,
    n_frames: int,
    width: int,
    height: int,
    fps: float,
    seed: int,
    ski_params: SkiParams | None = None,
) -> Motion:
    """The ski scene's motion, camera and constraints (see sim_scenes._scene).

    ``ski_params`` (from :func:`params`, e.g. another slope angle) replaces the seeded ones.
    """
    _scene.check_n_frames("ski", n_frames, MAX_FRAMES, fps, "the slope run")
    p = _seeded(seed) if ski_params is None else ski_params
    plan = max(n_frames, _PLAN_FRAMES)
    model, qpos = _solve(p, plan, fps)
    camera = _fit_camera(p, model, qpos, width, height)
    noise_length = _scene.noise_length(camera, qpos, _TEXTURE_PX)
    env = scene_xml(p.slope_deg)
    merged = _render.compile_xml(
        body.to_string(body.merge(body.parse(env), body.parse(body_xml()))), "ski scene"
    )
    check_no_penetration("ski", merged, model, qpos)
    plane = slope_plane(p.slope_deg)
    return Motion(
        scene_xml=env,
        body_xml=body_xml(noise_length=noise_length),
        qpos=qpos[:n_frames],
        camera=camera,
        constraints=tuple(SiteConstraint(s, plane) for s in SKI_SITES),
        tracked_joints=TRACKED_JOINTS,
        params={"ski": asdict(p), "noise_length_m": noise_length},
        prior=(SurfacePrior(SKI_SITES, "plane"),),
        up=tuple(float(v) for v in plane.normal),
    )
