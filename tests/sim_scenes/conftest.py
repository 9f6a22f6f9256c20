"""Shared small renders of the ski scene and exact-flow helpers for the scene tests.

Renders are small (160x120 for whole-sequence checks, 6 frames of 640x480 for image
checks) and go to a
per-session cache directory, so every config is rendered once per test session.
"""

import mujoco
import numpy as np
import pytest

import geotrack  # noqa: F401  (OpenGL backend before mujoco)
import sim_scenes


@pytest.fixture(scope="session")
def scene_cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("geotrack_cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("GEOTRACK_CACHE", str(path))
    yield path
    mp.undo()


@pytest.fixture(scope="session")
def ski_full(scene_cache):
    """All 140 default frames, seed 0, at 160x120 (a quarter of 640x480 per side)."""
    return sim_scenes.render("ski", width=160, height=120, seed=0)


@pytest.fixture(scope="session")
def ski_image(scene_cache):
    """6 frames, seed 0, at the default 640x480 for texture and camera checks."""
    return sim_scenes.render("ski", n_frames=6, seed=0)


def site_trajectory(model, qpos, site):
    """World positions (T, 3) of ``site`` of the MjModel ``model`` over ``qpos`` (T, nq)."""
    data = mujoco.MjData(model)
    out = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out.append(data.site(site).xpos.copy())
    return np.array(out)


def body_poses(seq):
    """Body frames over the sequence: positions (T, nbody, 3) and rotations (T, nbody, 3, 3)."""
    model = mujoco.MjModel.from_xml_string(seq.body_xml)
    data = mujoco.MjData(model)
    xpos, xmat = [], []
    for q in seq.qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        xpos.append(data.xpos.copy())
        xmat.append(data.xmat.reshape(-1, 3, 3).copy())
    return np.array(xpos), np.array(xmat)


def body_flow(seq):
    """Exact image motion of every visible body pixel from frame t to t+1, pixels.

    Each body pixel is back-projected with the ground-truth depth, carried rigidly with its
    body part from pose t to pose t+1 and projected again. Returns a list of (N_t,) arrays.
    """
    cam = seq.camera
    xpos, xmat = body_poses(seq)
    flows = []
    for t in range(seq.n_frames - 1):
        v, u = np.nonzero(seq.segmentation[t] >= 0)
        b = seq.segmentation[t][v, u]
        uv = np.stack([u, v], 1).astype(float)
        world = (cam.backproject(uv, seq.depth[t][v, u]) - cam.t) @ cam.R
        local = np.einsum("nji,nj->ni", xmat[t][b], world - xpos[t][b])
        moved = np.einsum("nij,nj->ni", xmat[t + 1][b], local) + xpos[t + 1][b]
        flows.append(np.linalg.norm(cam.project(moved) - uv, axis=1))
    return flows
