"""Interpenetration check: signed distances between geoms that MuJoCo would collide."""

from __future__ import annotations

from geotrack import _gl

_gl.select_backend()

import mujoco  # noqa: E402

__all__ = ["penetrations"]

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
