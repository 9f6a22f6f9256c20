"""Synthetic MuJoCo scenes with exact ground truth for geotrack.

>>> import sim_scenes
>>> sim_scenes.names()
['door', 'door-full', 'lift', 'ski', 'walk']
>>> seq = sim_scenes.render("ski", n_frames=10, width=320, height=240)  # doctest: +SKIP

``render`` renders a registered scene (cached in ``$GEOTRACK_CACHE``); ``render_motion``
renders any body trajectory in any environment MJCF. Both return a :class:`Sequence`.

A *variant* is a registered scene made from another's rendered sequence by a function of
the base scene module (``door-full`` = ``door.whole_body(door)``: the same frames, every
joint tracked). It shares the base scene's cache entry, so it is never rendered twice.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging

from geotrack import _blas

_blas.pin_kernels()  # before numpy loads OpenBLAS: the scenes' IK depends on its kernels

import numpy as np  # noqa: E402

import geotrack  # noqa: E402, F401  (chooses the OpenGL backend before mujoco is imported)
from geotrack.camera import Camera  # noqa: E402
from geotrack.errors import GeoTrackError  # noqa: E402
from sim_scenes import _cache, _render, _scene  # noqa: E402
from sim_scenes._scene import MAX_CAMERAS, Motion, render_motion_impl  # noqa: E402
from sim_scenes.sequence import Sequence  # noqa: E402

__all__ = ["names", "render", "render_motion", "scene_module", "Sequence", "Motion"]

log = logging.getLogger(__name__)

# Registry: scene name -> module (module + MJCF of the same name, see sim_scenes._scene).
_SCENES = {
    "door": "sim_scenes.door",
    "lift": "sim_scenes.lift",
    "ski": "sim_scenes.ski",
    "walk": "sim_scenes.walk",
}
# Variants: name -> (base scene, function of the base module: Sequence -> Sequence).
_VARIANTS = {"door-full": ("door", "whole_body")}
_MAX_FRAMES = 10_000


def names() -> list[str]:
    """Names of the registered scenes and variants, sorted."""
    return sorted({**_SCENES, **_VARIANTS})


def scene_module(name: str):
    """The module implementing scene ``name`` (for a variant: its base scene's module)."""
    if name in _VARIANTS:
        name = _VARIANTS[name][0]
    if name not in _SCENES:
        raise GeoTrackError(f"unknown scene {name!r}; known scenes: {', '.join(names())}")
    return importlib.import_module(_SCENES[name])


def _check_int(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise GeoTrackError(f"{name} must be an integer; got {value!r}")
    if not low <= value <= high:
        raise GeoTrackError(f"{name} must be between {low} and {high}; got {value}")
    return int(value)


def render(
    name: str,
    *,
    n_frames: int | None = None,
    width: int | None = None,
    height: int | None = None,
    seed: int = 0,
    noise_sigma: float = 0.0,
    shading: bool = True,
    cache: bool = True,
    n_cameras: int = 1,
) -> Sequence:
    """Render registered scene ``name`` (see :func:`names`).

    Parameters
    ----------
    name : str
        Scene name, e.g. ``"ski"``, or a variant such as ``"door-full"`` (rendered as its
        base scene, then transformed; see the module docstring).
    n_frames, width, height : int, optional
        Defaults per scene (ski: 140 frames, 640x480; door, door-full, lift: 100 frames,
        640x480; walk: 240 frames at 60 fps, 640x480).
    seed : int
        Seeds the scene's variation (timing, geometry, camera placement) and the noise.
    noise_sigma : float
        Standard deviation of additive Gaussian image noise, grey levels (0-255).
    shading : bool
        True: ambient + one soft directional light; False: pure albedo (brightness
        constancy holds exactly).
    cache : bool
        Read/write the sequence in ``$GEOTRACK_CACHE`` (default ``~/.cache/geotrack``).
    n_cameras : int
        1 to 4 static cameras: the scene's own first, the others at its distance from the
        subject, rotated about the subject's vertical axis by 90, -90 and 180 degrees,
        each aimed at and framing the subject over the clip
        (:func:`sim_scenes._scene.extra_cameras`). ``seq.cameras`` / ``seq.views`` hold
        them all; the first camera's render is exactly the one-camera render (its depth
        and segmentation are the only ones kept).
    """
    module = scene_module(name)
    base, transform = _VARIANTS.get(name, (name, None))
    d = module.DEFAULTS
    n_frames = _check_int(
        "n_frames", d["n_frames"] if n_frames is None else n_frames, 1, _MAX_FRAMES
    )
    width, height = _render.check_size(
        d["width"] if width is None else width, d["height"] if height is None else height
    )
    seed = _check_int("seed", seed, 0, 2**32 - 1)
    n_cameras = _check_int("n_cameras", n_cameras, 1, MAX_CAMERAS)
    if not (np.isfinite(noise_sigma) and noise_sigma >= 0):
        raise GeoTrackError(f"noise_sigma must be >= 0 grey levels; got {noise_sigma!r}")
    same = dict(  # the settings the noisy and several-camera renders share with their source
        n_frames=n_frames, width=width, height=height, seed=seed, shading=shading, cache=cache
    )
    if noise_sigma > 0:
        # The noise is drawn after rendering (sim_scenes._scene), so a noisy sequence is
        # the noiseless render plus the same draw: derived here, not rendered or cached.
        clean = render(name, n_cameras=n_cameras, **same)
        rng = np.random.default_rng([seed, 0x5EED])
        frames = _render.add_noise(clean.frames, float(noise_sigma), rng)
        extra = tuple(  # each further camera its own draw
            _render.add_noise(v, float(noise_sigma), np.random.default_rng([seed, 0x5EED, k]))
            for k, v in enumerate(clean.extra_views, start=1)
        )
        return dataclasses.replace(
            clean,
            frames=frames,
            extra_views=extra,
            config={**clean.config, "noise_sigma": float(noise_sigma)},
        )
    config = {
        "scene": base,  # a variant is its base scene's render, and shares its cache entry
        "seed": seed,
        "n_frames": n_frames,
        "width": width,
        "height": height,
        "fps": float(d["fps"]),
        "noise_sigma": float(noise_sigma),
        "shading": bool(shading),
    }
    if n_cameras > 1:  # absent for one camera: its cache key stays what it was
        config["n_cameras"] = n_cameras
    path = _cache.path_for(config)
    seq = None
    if cache:
        _cache.remove_stale_temporary_files(path.parent)
    if cache and path.is_file():
        try:
            seq = Sequence.load(path)
        except GeoTrackError as err:  # damaged, truncated, empty or an older format
            log.warning("re-rendering: cached sequence %s is unreadable (%s)", path, err)
    if seq is None:
        _scene.check_reference_mujoco()
    if seq is None and n_cameras > 1:
        # the first camera is the one-camera render (from the cache when it is there)
        single = render(base, **same)
        motion = module.build(
            n_frames=n_frames, width=width, height=height, fps=d["fps"], seed=seed
        )
        cameras = _scene.extra_cameras(motion, n_cameras)
        views = _scene.render_views(motion, cameras, shading=shading, progress=f"render {base}")
        seq = dataclasses.replace(
            single,
            extra_views=views,
            extra_cameras=cameras,
            config={**single.config, "n_cameras": n_cameras},
        )
        if cache:
            seq.save(path)
    if seq is None:
        motion = module.build(
            n_frames=n_frames, width=width, height=height, fps=d["fps"], seed=seed
        )
        seq = render_motion_impl(
            motion,
            noise_sigma=noise_sigma,
            noise_seed=seed,
            shading=shading,
            fps=d["fps"],
            config=config,
            progress=f"render {base}",
        )
        if cache:
            seq.save(path)
    return seq if transform is None else getattr(module, transform)(seq)


def render_motion(
    scene_xml: str,
    qpos,
    camera: Camera,
    *,
    body_xml: str | None = None,
    noise_sigma: float = 0.0,
    shading: bool = True,
    env_qpos: dict | None = None,
    constraints=(),
    tracked_joints=None,
    fps: float = 30.0,
    noise_seed: int = 0,
    prior=(),
) -> Sequence:
    """Render a body trajectory in an environment.

    Parameters
    ----------
    scene_xml : str
        Environment MJCF. With ``body_xml=None`` it must already contain the body, and
        the whole model is the "body model" (segmentation labels its bodies).
    qpos : array_like of shape (T, nq)
        Trajectory of the model compiled from ``body_xml`` (or ``scene_xml``).
    camera : geotrack.Camera
        Static camera; needs fx == fy and the principal point at the image centre.
    body_xml : str, optional
        Self-contained body MJCF merged into ``scene_xml`` (names must not clash).
    noise_sigma : float
        Gaussian image noise, grey levels; drawn from ``noise_seed``.
    shading : bool
        As in :func:`render`.
    env_qpos : dict of str -> array of shape (T,) or (T, width), optional
        Trajectories of environment joints by name; others stay at their qpos0.
    constraints, tracked_joints, fps, prior
        Stored in the Sequence (tracked_joints default: every body joint; prior: tuple
        of geotrack.SurfacePrior).
    """
    motion = Motion(
        scene_xml=scene_xml,
        body_xml=scene_xml if body_xml is None else body_xml,
        qpos=qpos,
        camera=camera,
        constraints=tuple(constraints),
        tracked_joints=tuple(tracked_joints or ()),
        env_qpos=dict(env_qpos or {}),
        prior=tuple(prior),
    )
    return render_motion_impl(
        motion,
        body_separate=body_xml is not None,
        noise_sigma=noise_sigma,
        noise_seed=noise_seed,
        shading=shading,
        fps=fps,
        config={"scene": None, "seed": int(noise_seed)},
        progress="render",
    )
