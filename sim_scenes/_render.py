"""Off-screen rendering of RGB, metric depth and body-part segmentation with MuJoCo.

A scene model is the environment MJCF merged with the body MJCF (sim_scenes.body.merge); the
camera is a geotrack.Camera written into the MJCF as ``<camera name="geotrack_view">``, so
``Camera.from_mujoco`` of the compiled model reproduces it exactly.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from geotrack import _gl

_gl.select_backend()  # before mujoco is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402

__all__ = [
    "CAMERA_NAME",
    "MAX_SIZE",
    "look_at",
    "frame_spheres",
    "orbit_camera",
    "add_camera",
    "set_lighting",
    "check_size",
    "compile_xml",
    "JointMap",
    "SceneRenderer",
    "add_noise",
]

CAMERA_NAME = "geotrack_view"
MAX_SIZE = 4096  # pixels per side; larger off-screen buffers exhaust llvmpipe memory

# Default lighting: mostly ambient plus the scene's one soft directional light.
_AMBIENT = 0.6


def look_at(eye, target, *, fovy: float, width: int, height: int, up=(0.0, 0.0, 1.0)) -> Camera:
    """A pinhole camera at ``eye`` (3,), metres, world, looking at ``target`` (3,).

    ``fovy`` is the vertical field of view in degrees; ``f = 0.5 H / tan(fovy / 2)`` and the
    principal point is the image centre ``(W/2 - 0.5, H/2 - 0.5)`` (MuJoCo's convention).
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise GeoTrackError("look_at: the view direction is parallel to up; choose another up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # vision frame: y down
    R = np.stack([x, y, z])
    f = 0.5 * height / np.tan(np.radians(fovy) / 2)
    K = np.array([[f, 0.0, width / 2 - 0.5], [0.0, f, height / 2 - 0.5], [0.0, 0.0, 1.0]])
    return Camera(K, R, -R @ eye, width, height)


def geom_spheres(model, qpos) -> tuple[np.ndarray, np.ndarray]:
    """Every geom's bounding sphere in every pose of ``qpos`` (T, nq): centres (T * ngeom, 3)
    and radii (T * ngeom,), the extent :func:`frame_spheres` frames."""
    data = mujoco.MjData(model)
    pts, rad = [], []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pts.append(data.geom_xpos.copy())
        rad.append(model.geom_rbound.copy())
    return np.concatenate(pts), np.concatenate(rad)


def frame_spheres(eye, target, pts, rad, *, width: int, height: int, margin: float) -> Camera:
    """A camera at ``eye`` that frames the spheres ``pts`` (N, 3) of radii ``rad`` (N,):
    aimed (three passes, from ``target``) at the centre of their angular bounding box, with
    the field of view fitted to it and ``margin`` around (1.0: touching the image border)."""
    for _ in range(3):
        cam = look_at(eye, target, fovy=40.0, width=width, height=height)  # fovy: unused here
        xc = cam.to_camera(pts)
        tx = np.concatenate([(xc[:, 0] - rad) / xc[:, 2], (xc[:, 0] + rad) / xc[:, 2]])
        ty = np.concatenate([(xc[:, 1] - rad) / xc[:, 2], (xc[:, 1] + rad) / xc[:, 2]])
        mid = np.array([(tx.min() + tx.max()) / 2, (ty.min() + ty.max()) / 2, 1.0])
        target = eye + cam.R.T @ mid
        half_x, half_y = (tx.max() - tx.min()) / 2, (ty.max() - ty.min()) / 2
    tan_half = margin * max(half_y, half_x * height / width)
    return look_at(
        eye, target, fovy=float(np.degrees(2 * np.arctan(tan_half))), width=width, height=height
    )


def orbit_camera(
    centre, azimuth_rad: float, distance: float, eye_height: float, pts, rad, **frame
) -> Camera:
    """A camera at horizontal ``distance`` from ``centre`` (3,) in the world direction
    ``azimuth_rad`` (from +x toward +y), ``eye_height`` above the floor, framing the
    spheres ``pts``, ``rad`` (:func:`frame_spheres`; ``frame``: its width, height, margin)."""
    eye = centre + distance * np.array([np.cos(azimuth_rad), np.sin(azimuth_rad), 0.0])
    eye[2] = eye_height
    return frame_spheres(eye, centre, pts, rad, **frame)


def check_size(width, height) -> tuple[int, int]:
    """Validate an image size, returning ``(width, height)`` as ints."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise GeoTrackError(f"{name} must be an integer number of pixels; got {value!r}")
        if not 8 <= value <= MAX_SIZE:
            raise GeoTrackError(
                f"{name} must be between 8 and {MAX_SIZE} pixels; got {value}. "
                f"Pass e.g. width=640, height=480"
            )
    return int(width), int(height)


def add_camera(root: ET.Element, camera: Camera) -> ET.Element:
    """Write ``camera`` into the MJCF tree as a fixed world camera (in place; returns root).

    MuJoCo renders square pixels with the principal point at the image centre, so the
    camera must have ``fx == fy`` and ``(cx, cy) = (W/2 - 0.5, H/2 - 0.5)``.
    """
    if not isinstance(camera, Camera):
        raise GeoTrackError(f"camera must be a geotrack.Camera; got {type(camera).__name__}")
    check_size(camera.width, camera.height)
    w, h = camera.width, camera.height
    if (
        abs(camera.fx - camera.fy) > 1e-9 * camera.fx
        or abs(camera.cx - (w / 2 - 0.5)) > 1e-9
        or abs(camera.cy - (h / 2 - 0.5)) > 1e-9
        or abs(camera.K[0, 1]) > 0
    ):
        raise GeoTrackError(
            "camera must have fx == fy, no skew and the principal point at the image centre "
            f"({w / 2 - 0.5}, {h / 2 - 0.5}) to be rendered by MuJoCo; got K={camera.K.tolist()}"
        )
    fovy = np.degrees(2 * np.arctan(0.5 * h / camera.fy))
    R = camera.R
    world = root.find("worldbody")
    if world is None:
        world = ET.SubElement(root, "worldbody")
    for old in world.findall("camera"):
        if old.get("name") == CAMERA_NAME:
            world.remove(old)
    xyaxes = np.concatenate([R[0], -R[1]])  # MuJoCo camera: x right, y up, looks along -z
    ET.SubElement(
        world,
        "camera",
        name=CAMERA_NAME,
        pos=" ".join(f"{v:.17g}" for v in camera.center),
        xyaxes=" ".join(f"{v:.17g}" for v in xyaxes),
        fovy=f"{fovy:.17g}",
    )
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    glob = visual.find("global")
    if glob is None:
        glob = ET.SubElement(visual, "global")
    glob.set("offwidth", str(max(w, int(glob.get("offwidth", 0)))))
    glob.set("offheight", str(max(h, int(glob.get("offheight", 0)))))
    return root


def set_lighting(model: mujoco.MjModel, shading: bool) -> None:
    """Default light (ambient 0.6 + the scene's lights) or, without shading, pure albedo.

    Pure albedo (docs/facts.md): headlight ambient 1, diffuse 0, specular 0, every light off,
    no specular or reflectance, no shadow map; then brightness constancy holds exactly.
    """
    hl = model.vis.headlight
    hl.diffuse[:] = 0.0
    hl.specular[:] = 0.0
    model.mat_specular[:] = 0.0
    model.mat_reflectance[:] = 0.0
    if shading:
        hl.ambient[:] = _AMBIENT
    else:
        hl.ambient[:] = 1.0
        model.light_active[:] = 0
        model.light_castshadow[:] = 0
        model.vis.quality.shadowsize = 0


def compile_xml(xml: str, what: str) -> mujoco.MjModel:
    """Compile an MJCF string, turning MuJoCo's error into a GeoTrackError naming ``what``."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        raise GeoTrackError(f"{what} does not compile as MJCF: {err}") from err


class JointMap:
    """Copies body-model qpos into a scene model's qpos by joint name."""

    def __init__(self, scene: mujoco.MjModel, body: mujoco.MjModel):
        src, dst = [], []
        for j in range(body.njnt):
            name = body.joint(j).name
            try:
                sj = scene.joint(name)
            except KeyError as err:
                raise GeoTrackError(f"body joint {name!r} is missing from the scene model") from err
            width = _qpos_width(body.jnt_type[j])
            src.extend(range(body.jnt_qposadr[j], body.jnt_qposadr[j] + width))
            dst.extend(range(sj.qposadr[0], sj.qposadr[0] + width))
        self.src = np.asarray(src, dtype=int)
        self.dst = np.asarray(dst, dtype=int)

    def apply(self, body_qpos: np.ndarray, scene_qpos: np.ndarray) -> None:
        scene_qpos[self.dst] = body_qpos[self.src]


def _qpos_width(jnt_type) -> int:
    return {
        mujoco.mjtJoint.mjJNT_FREE: 7,
        mujoco.mjtJoint.mjJNT_BALL: 4,
        mujoco.mjtJoint.mjJNT_SLIDE: 1,
        mujoco.mjtJoint.mjJNT_HINGE: 1,
    }[mujoco.mjtJoint(jnt_type)]


class SceneRenderer:
    """Renders one scene model from its ``geotrack_view`` camera.

    Parameters
    ----------
    scene : mujoco.MjModel
        Environment + body, with the camera added by :func:`add_camera`.
    body : mujoco.MjModel
        The body model alone; segmentation labels are its body ids.
    width, height : int
        Image size in pixels.
    """

    def __init__(self, scene: mujoco.MjModel, body: mujoco.MjModel, width: int, height: int):
        self.scene, self.body = scene, body
        self.width, self.height = width, height
        self.data = mujoco.MjData(scene)
        self.joint_map = JointMap(scene, body)
        # geom id of the scene model -> body id of the body model (-1: environment)
        geom_label = np.full(scene.ngeom + 1, -1, dtype=np.int32)
        for g in range(scene.ngeom):
            name = scene.body(scene.geom_bodyid[g]).name
            bid = mujoco.mj_name2id(body, mujoco.mjtObj.mjOBJ_BODY, name)
            geom_label[g] = bid if bid > 0 else -1
        self._geom_label = geom_label
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # sites are markers for constraints, not scenery
        try:
            self._renderer = mujoco.Renderer(scene, height, width)
        except (RuntimeError, ImportError, OSError, AttributeError, mujoco.FatalError) as err:
            raise _gl.gl_context_error(err) from err

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def set_pose(self, body_qpos: np.ndarray, env_qpos: dict | None = None) -> mujoco.MjData:
        """Set the scene state from body-model qpos and named environment joints; forward."""
        self.joint_map.apply(body_qpos, self.data.qpos)
        for name, value in (env_qpos or {}).items():
            self.data.joint(name).qpos[:] = value
        mujoco.mj_kinematics(self.scene, self.data)
        mujoco.mj_camlight(self.scene, self.data)
        return self.data

    def render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8, z-depth (H, W) float32 metres (inf on background) and
        segmentation (H, W) int32 body-model body ids (-1 background/environment)."""
        r = self._renderer
        r.update_scene(self.data, CAMERA_NAME, scene_option=self._option)
        rgb = r.render()
        r.enable_depth_rendering()
        depth = r.render()
        r.enable_segmentation_rendering()
        ids = r.render()
        r.disable_segmentation_rendering()
        # int(): comparing an array with the pybind enum itself runs per element in Python
        is_geom = ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
        seg = np.where(is_geom, self._geom_label[np.where(is_geom, ids[..., 0], -1)], -1)
        depth[ids[..., 0] < 0] = np.inf
        return rgb, depth, seg.astype(np.int32)

    def render_all(
        self, body_qpos: np.ndarray, env_qpos: dict | None = None, *, progress: str | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render a trajectory: body qpos (T, nq_body), env joints name -> (T, width).

        Returns frames (T, H, W, 3) uint8, depth (T, H, W) float32, seg (T, H, W) int32.
        """
        T = len(body_qpos)
        frames = np.empty((T, self.height, self.width, 3), np.uint8)
        depth = np.empty((T, self.height, self.width), np.float32)
        seg = np.empty((T, self.height, self.width), np.int32)
        steps = range(T)
        if progress:
            steps = tqdm(steps, desc=progress, unit="frame", leave=False)
        for t in steps:
            env = {k: np.asarray(v)[t] for k, v in (env_qpos or {}).items()}
            self.set_pose(body_qpos[t], env)
            frames[t], depth[t], seg[t] = self.render()
        return frames, depth, seg


def add_noise(frames: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Frames (T, H, W, 3) uint8 plus Gaussian noise of std ``sigma`` grey levels, rounded."""
    if sigma == 0:
        return frames
    # One frame at a time: the whole clip's float64 draw at once would be 8 bytes per
    # colour sample (10 GB of a worker's memory for 140 frames at 1280x960). The generator
    # gives the same values in chunks as in one draw, so the frames are the same.
    out = np.empty_like(frames, dtype=np.uint8)
    for t, frame in enumerate(frames):
        noisy = frame.astype(np.float32) + rng.normal(0.0, sigma, frame.shape).astype(np.float32)
        out[t] = np.clip(np.rint(noisy), 0, 255)
    return out
