"""Interpenetration check: signed distances between geoms that MuJoCo would collide, and
the per-frame check the scenes run on their motion."""

from __future__ import annotations

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402

from geotrack.errors import GeoTrackError  # noqa: E402
from sim_scenes._render import JointMap  # noqa: E402

__all__ = ["penetrations", "check_no_penetration"]

_MARGIN = 0.02  # metres: report every pair closer than this, so touching pairs show up


def penetrations(model: mujoco.MjModel, qpos, *, tol: float = 1e-6) -> list[tuple[str, str, float]]:
    """Geom pairs overlapping by more than ``tol`` metres at ``qpos`` (nq,).

    Uses MuJoCo's own collision filter (contype/conaffinity, parent-child exclusion) with a
    temporary margin, so pairs that merely touch (a ski on the snow) give distance ~0 and
    are not reported. Returns (geom 1, geom 2, signed distance in metres) per overlap.
    """
    margin = model.geom_margin.copy()
    model.geom_margin[:] = _MARGIN
    try:
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        out = []
        for c in data.contact[: data.ncon]:
            if c.dist < -tol:
                out.append((model.geom(c.geom1).name, model.geom(c.geom2).name, float(c.dist)))
        return out
    finally:
        model.geom_margin[:] = margin


def check_no_penetration(
    scene: str, model: mujoco.MjModel, body_model, qpos, env_qpos=None, counts=None
) -> None:
    """Raise GeoTrackError at the first frame where geoms of ``model`` overlap.

    ``model`` is the environment merged with the body; ``qpos`` (T, nq) the body model's
    trajectory and ``env_qpos`` (name -> (T,)) the environment joints'. ``counts(geom1,
    geom2)`` (names) says which overlaps are errors (default: all); ``scene`` names the
    scene in the message.
    """
    joint_map = JointMap(model, body_model)
    env = {model.joint(name).qposadr[0]: values for name, values in (env_qpos or {}).items()}
    for i in range(len(qpos)):
        q = model.qpos0.copy()
        joint_map.apply(qpos[i], q)
        for adr, values in env.items():
            q[adr] = values[i]
        bad = [b for b in penetrations(model, q) if counts is None or counts(*b[:2])]
        if bad:
            raise GeoTrackError(f"{scene} scene: geoms interpenetrate at frame {i}: {bad[:3]}")
