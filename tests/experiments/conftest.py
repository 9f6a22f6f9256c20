"""Shared fixtures: a synthetic Sequence (no rendering) and test-only oracle methods.

Two oracle methods stand in for trackers: one returns the truth, one the truth shifted by
10 mm along world x, so every metric has a known value.
"""

import numpy as np
import pytest

from experiments import methods as registry
from geotrack import Camera, Cylinder, Plane, SiteConstraint, SurfacePrior
from sim_scenes import Sequence
from sim_scenes.body import body_xml

T = 6
SHIFT_M = 0.01


def _camera() -> Camera:
    # 4 m in front of the body along −y world, looking at +y; vision frame x right, y down
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    eye = np.array([0.0, -4.0, 1.0])
    K = np.array([[60.0, 0.0, 31.5], [0.0, 60.0, 23.5], [0.0, 0.0, 1.0]])
    return Camera(K, R, -R @ eye, 64, 48)


@pytest.fixture
def sequence():
    import mujoco

    xml = body_xml()
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    qpos = np.tile(model.qpos0, (T, 1))
    for t in range(T):
        data.qpos[:] = model.qpos0
        data.joint("root").qpos[:3] = [0.05 * t, 0.0, 1.0]
        data.joint("knee_l").qpos[0] = 0.1 * t
        data.joint("elbow_r").qpos[0] = 0.2 + 0.05 * t
        qpos[t] = data.qpos
    names = [model.joint(i).name for i in range(model.njnt)]
    constraints = (
        SiteConstraint("grip_r", Cylinder([0.0, 0.5, 0.0], [0.0, 0.0, 1.0], 0.7)),
        SiteConstraint("grip_r", Plane([0.0, 0.0, 1.0], 1.0)),
    )
    return Sequence(
        frames=np.zeros((T, 48, 64, 3), np.uint8),
        qpos=qpos,
        joint_names=names,
        fps=30.0,
        camera=_camera(),
        body_xml=xml,
        scene_xml=xml,
        constraints=constraints,
        tracked_joints=tuple(names),
        config={"scene": "synthetic", "n_frames": T, "seed": 0},
        prior=(SurfacePrior("grip_r", "circle", direction=(0.0, 0.0, 1.0)),),
    )


@pytest.fixture
def oracles(sequence):
    def truth(ctx):
        for i in range(T):
            ctx.callback(i)
        return registry.MethodOutput(
            sequence.qpos.copy(), np.full(T, 0.002), ("OK",) * T, np.ones(T, int)
        )

    def shifted(ctx):
        q = sequence.qpos.copy()
        q[:, 0] += SHIFT_M  # root x
        return registry.MethodOutput(q, np.full(T, 0.004), ("OK",) * T, np.ones(T, int))

    added = [
        registry.register(registry.Method("oracle-truth", "test only", truth)),
        registry.register(registry.Method("oracle-shift", "test only", shifted)),
    ]
    yield [m.name for m in added]
    for m in added:
        del registry.METHODS[m.name]
