"""What a scene module provides, and how a scene's motion becomes a rendered Sequence.

A scene is a module ``sim_scenes/<name>.py`` with an MJCF file ``<name>.xml`` of its
environment, exposing

- ``DEFAULTS``: dict with ``n_frames``, ``width``, ``height``, ``fps``;
- ``build(*, n_frames, width, height, fps, seed) -> Motion``: the body MJCF, the exact
  body trajectory, the camera, the constraints that hold in every frame (the truth) and
  the prior (what a user knows of them without measuring, geotrack.SurfacePrior).

:func:`render_motion_impl` turns a Motion (or a user's trajectory) into a Sequence.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
from dataclasses import dataclass, field

from geotrack import _gl

_gl.select_backend()  # before mujoco is imported

import numpy as np  # noqa: E402

from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from sim_scenes import _render, body  # noqa: E402
from sim_scenes.sequence import Sequence  # noqa: E402

_log = logging.getLogger(__name__)

__all__ = [
    "Motion",
    "render_motion_impl",
    "check_qpos",
    "noise_length",
    "check_n_frames",
    "check_smooth",
    "first_valid",
    "check_params",
    "REFERENCE_MUJOCO",
    "check_reference_mujoco",
]

#: The MuJoCo version the registered scenes' seeds are defined with (``constraints.txt``
#: pins it). A seed's scene depends on it: the door's reach is solved clear of the door
#: with MuJoCo's geom distances, and a seed whose first draw fails a check takes the next
#: draw. With MuJoCo 4.2.0 the door's joints move by 13-14 mrad (seeds 1 and 100) and seed
#: 0 becomes another opening (its first draw passes there and failed with 4.0.1); the lift,
#: ski and walk are unchanged (tests/sim_scenes/reference_scenes.json).
REFERENCE_MUJOCO = "4.0.1"


@functools.lru_cache(maxsize=1)
def check_reference_mujoco() -> bool:
    """Log a warning (once per process) when this MuJoCo is not :data:`REFERENCE_MUJOCO`:
    a registered scene's seed may then be another scene than the one ``results/`` was made
    from. True when it is the reference."""
    import mujoco  # after the backend was chosen (above)

    if mujoco.__version__ == REFERENCE_MUJOCO:
        return True
    _log.warning(
        "MuJoCo %s is not the version the scenes' seeds are defined with (%s): a seed may "
        "give another scene than results/ was made from; install the pinned versions with "
        "pip install -c constraints.txt -e .",
        mujoco.__version__,
        REFERENCE_MUJOCO,
    )
    return False


#: Image rows of the scenes' default resolution, at which their texture scale is set.
REFERENCE_HEIGHT = 480


@dataclass(frozen=True, eq=False)
class Motion:
    """A scene's content before rendering.

    Attributes
    ----------
    scene_xml : str
        Environment MJCF (no body, no camera); merged with ``body_xml`` for rendering.
    body_xml : str
        The tracked body's self-contained MJCF.
    qpos : ndarray of shape (T, nq_body)
        Body-model trajectory.
    camera : geotrack.Camera
        The static camera.
    constraints : tuple of geotrack.SiteConstraint
        The true loci (hold exactly in every frame).
    tracked_joints : tuple of str
    params : dict
        Scene parameters (JSON-ready) recorded in ``Sequence.config``.
    env_qpos : dict of str -> ndarray of shape (T,) or (T, width)
        Trajectories of environment joints (e.g. a door hinge), by joint name.
    prior : tuple of geotrack.SurfacePrior
        What a user can honestly state about the constraints: which sites share a
        surface, its family, known directions; no measured value.
    up : tuple of 3 floats
        The subject's vertical axis, about which the extra cameras of
        ``render(n_cameras=N)`` are placed (ski: the slope normal, so that every camera
        stays as high above the snow as the first).
    view_azimuths_deg : tuple of 4 floats
        Azimuths of the cameras 1..4 of ``render(n_cameras=N)`` about ``up`` through the
        first camera's target (the first is 0); a scene with walls puts them where they see
        the subject (the door: :data:`sim_scenes.door.VIEW_AZIMUTHS_DEG`).
    """

    scene_xml: str
    body_xml: str
    qpos: np.ndarray
    camera: Camera
    constraints: tuple = ()
    tracked_joints: tuple = ()
    params: dict = field(default_factory=dict)
    env_qpos: dict = field(default_factory=dict)
    prior: tuple = ()
    up: tuple = (0.0, 0.0, 1.0)
    view_azimuths_deg: tuple = (0.0, 90.0, -90.0, 180.0)


def noise_length(camera: Camera, qpos, texture_px: float) -> float:
    """The texture noise length (m, for body.set_noise_length) that the body, at its mean
    distance from ``camera`` over the trajectory ``qpos`` (T, nq; free root first), shows
    with image correlation length ``texture_px`` at the default resolution (480 rows), so
    that a scene is the same world at every resolution."""
    f_ref = camera.fy * REFERENCE_HEIGHT / camera.height
    distance = float(np.mean(camera.to_camera(np.asarray(qpos)[:, :3])[:, 2]))
    return texture_px * distance / f_ref


def check_n_frames(scene: str, n_frames: int, max_frames: int, fps: float, what: str) -> None:
    """Refuse a clip longer than the ``max_frames`` a scene's ``what`` is planned for."""
    if n_frames > max_frames:
        raise GeoTrackError(
            f"the {scene} scene has at most {max_frames} frames ({what} is planned for "
            f"{max_frames / fps:.0f} s); got n_frames={n_frames}"
        )


def check_smooth(scene: str, model, qpos, joints, limit_deg: float) -> None:
    """Raise GeoTrackError if one of the hinge ``joints`` of the body ``model`` moves more
    than ``limit_deg`` between two frames of ``qpos`` (T, nq): key postures jumping
    between local solutions, or an IK switching branches."""
    adr = [model.joint(j).qposadr[0] for j in joints]
    step = np.degrees(np.abs(np.diff(np.asarray(qpos)[:, adr], axis=0)))
    if step.size and step.max() > limit_deg:
        t, j = np.unravel_index(np.argmax(step), step.shape)
        raise GeoTrackError(
            f"{scene} motion jumps: {joints[j]} moves {step[t, j]:.1f} deg between "
            f"frames {t} and {t + 1} (limit {limit_deg} deg)"
        )


def check_params(cls, seeded, overrides: dict, what: str):
    """``seeded`` (a frozen dataclass of type ``cls``) with ``overrides`` replacing single
    fields; an unknown field name raises GeoTrackError naming the known ones."""
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise GeoTrackError(f"unknown {what} parameters {unknown}; known: {known}")
    return dataclasses.replace(seeded, **overrides)


def first_valid(scene: str, seed: int, attempts: int, draw, make):
    """The first seeded draw whose motion passes a scene's checks.

    ``draw(seed, attempt)`` gives the parameters of attempt 0, 1, ...; ``make(params)``
    solves and checks the motion, raising GeoTrackError when a check fails. Returns
    ``(attempt, params, make(params))``; after ``attempts`` failures raises GeoTrackError
    listing them.
    """
    failures = []
    for attempt in range(attempts):
        p = draw(seed, attempt)
        try:
            return attempt, p, make(p)
        except GeoTrackError as err:
            failures.append(f"attempt {attempt}: {err}")
    raise GeoTrackError(
        f"{scene} scene: no valid motion for seed {seed} in {attempts} attempts "
        f"({'; '.join(failures)}); try another seed"
    )


#: Most cameras of a render: the scene's own, then (by default, ``Motion.view_azimuths_deg``)
#: one on each side and one opposite.
MAX_CAMERAS = 4


def _rotation(axis, angle_deg: float) -> np.ndarray:
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(angle_deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def extra_cameras(motion: Motion, n_cameras: int, *, margin: float = 1.08) -> tuple:
    """The cameras 2..N of a render with ``n_cameras`` (deterministic: a function of the
    motion, hence of the scene's seed and clip).

    Camera k sits at the first camera's distance from its target (the point of its
    optical axis nearest the body's mean position over the clip), rotated about
    ``motion.up`` through the target by ``motion.view_azimuths_deg[k]``, with level image
    rows (world z up). Like the scenes' own cameras it is aimed at the centre of the
    body's angular extent over the clip and its field of view is fitted to that extent
    (``margin`` around it), since the subject's path looks wider from the side."""
    cam0 = motion.camera
    model = _render.compile_xml(motion.body_xml, "body_xml")
    pts, rad = _render.geom_spheres(model, np.asarray(motion.qpos, float))
    eye0, axis = cam0.center, cam0.R[2]
    target = eye0 + axis * float(axis @ (pts.mean(axis=0) - eye0))
    w, h = cam0.width, cam0.height
    out = []
    for k in range(1, n_cameras):
        eye = target + _rotation(motion.up, motion.view_azimuths_deg[k]) @ (eye0 - target)
        out.append(_render.frame_spheres(eye, target, pts, rad, width=w, height=h, margin=margin))
    return tuple(out)


def render_views(
    motion: Motion,
    cameras,
    *,
    body_separate: bool = True,
    shading: bool = True,
    progress: str | None = None,
) -> tuple:
    """RGB frames (T, H, W, 3) uint8 of ``motion`` from each of ``cameras`` (the same
    scene, lighting and trajectory as :func:`render_motion_impl`; no noise)."""
    body_model = _render.compile_xml(motion.body_xml, "body_xml")
    qpos = check_qpos(motion.qpos, body_model.nq, [])
    out = []
    for k, camera in enumerate(cameras):
        root = body.parse(motion.scene_xml, "scene_xml")
        if body_separate:
            root = body.merge(root, body.parse(motion.body_xml, "body_xml"))
        _render.add_camera(root, camera)
        model = _render.compile_xml(body.to_string(root), "scene_xml merged with body_xml")
        _render.set_lighting(model, shading)
        label = f"{progress} view {k + 1}" if progress else None
        with _render.SceneRenderer(model, body_model, camera.width, camera.height) as r:
            frames, _, _ = r.render_all(qpos, motion.env_qpos, progress=label)
        out.append(frames)
    return tuple(out)


def check_qpos(qpos, nq: int, joint_names) -> np.ndarray:
    """Validate a (T, nq) trajectory of the body model."""
    arr = np.asarray(qpos, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != nq or arr.shape[0] < 1:
        raise GeoTrackError(
            f"qpos must have shape (T, {nq}) for the body model with joints {list(joint_names)} "
            f"(free joint = 7 numbers); got shape {np.shape(qpos)}"
        )
    if not np.all(np.isfinite(arr)):
        raise GeoTrackError("qpos must be finite (found NaN or inf)")
    return arr


def render_motion_impl(
    motion: Motion,
    *,
    body_separate: bool = True,
    noise_sigma: float = 0.0,
    noise_seed: int = 0,
    shading: bool = True,
    fps: float = 30.0,
    config: dict | None = None,
    progress: str | None = None,
) -> Sequence:
    """Render ``motion`` into a Sequence (see sim_scenes.render_motion for the arguments)."""
    if not (np.isfinite(noise_sigma) and noise_sigma >= 0):
        raise GeoTrackError(f"noise_sigma must be >= 0 grey levels; got {noise_sigma!r}")
    if 0 < noise_sigma < 0.5:
        _log.warning(
            "noise_sigma=%g grey levels mostly rounds away in uint8 frames; it is in grey "
            "levels of 255 (e.g. 5 for about 2 %% of the range), not a fraction",
            noise_sigma,
        )
    if not (np.isfinite(fps) and fps > 0):
        raise GeoTrackError(f"fps must be > 0; got {fps!r}")
    scene_root = body.parse(motion.scene_xml, "scene_xml")
    body_model = _render.compile_xml(motion.body_xml, "body_xml")
    joint_names = [body_model.joint(j).name for j in range(body_model.njnt)]
    qpos = check_qpos(motion.qpos, body_model.nq, joint_names)
    site_names = [body_model.site(i).name for i in range(body_model.nsite)]
    for c in motion.constraints:
        if c.site not in site_names:
            raise GeoTrackError(f"constraint site {c.site!r} is not a site of body_xml")
    for p in motion.prior:
        unknown = [s for s in p.sites if s not in site_names]
        if unknown:
            raise GeoTrackError(f"prior sites {unknown} are not sites of body_xml")
    tracked = tuple(motion.tracked_joints) or tuple(joint_names)
    unknown = [j for j in tracked if j not in joint_names]
    if unknown:
        raise GeoTrackError(f"tracked_joints {unknown} are not body joints; known: {joint_names}")
    if body_separate:
        full = body.merge(scene_root, body.parse(motion.body_xml, "body_xml"))
    else:
        full = scene_root
    _render.add_camera(full, motion.camera)
    full_xml = body.to_string(full)
    scene_model = _render.compile_xml(full_xml, "scene_xml merged with body_xml")
    _render.set_lighting(scene_model, shading)
    w, h = motion.camera.width, motion.camera.height
    with _render.SceneRenderer(scene_model, body_model, w, h) as renderer:
        frames, depth, seg = renderer.render_all(qpos, motion.env_qpos, progress=progress)
    rng = np.random.default_rng([int(noise_seed), 0x5EED])
    frames = _render.add_noise(frames, float(noise_sigma), rng)
    cfg = {
        "n_frames": len(qpos),
        "width": w,
        "height": h,
        "fps": float(fps),
        "noise_sigma": float(noise_sigma),
        "shading": bool(shading),
    }
    cfg.update(config or {})
    cfg.update(motion.params)
    cfg = json.loads(json.dumps(cfg))  # JSON-normal (tuples -> lists) so it survives save/load
    return Sequence(
        frames=frames,
        qpos=qpos,
        joint_names=joint_names,
        fps=fps,
        camera=motion.camera,
        body_xml=motion.body_xml,
        scene_xml=full_xml,
        constraints=tuple(motion.constraints),
        tracked_joints=tracked,
        depth=depth,
        segmentation=seg,
        config=cfg,
        prior=tuple(motion.prior),
    )
