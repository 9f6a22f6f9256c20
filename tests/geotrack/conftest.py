"""A small textured test scene made with plain MuJoCo (independent of sim_scenes).

ARM_XML: a 5-DOF arm on a fixed base (shoulder yaw/pitch, elbow, wrist pitch/roll) with a
high-contrast noise texture under pure-albedo lighting (docs/facts.md: ambient headlight, no
diffuse/specular, no shadows), so brightness constancy holds exactly. A "palm" site sits on
the hand. FREE_XML: a free root with hinge, slide and ball joints for Jacobian checks.
"""

import numpy as np
import pytest

import geotrack
from geotrack.visibility import ModelRenderer

_VISUAL = """
  <visual>
    <headlight ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <texture name="noise" type="2d" builtin="flat" width="32" height="32"
             rgb1="0.15 0.15 0.15" mark="random" random="0.5" markrgb="0.95 0.95 0.95"/>
    <material name="skin" texture="noise" texuniform="true" texrepeat="3 3" specular="0"
              rgba="1 1 1 1"/>
  </asset>
"""

ARM_XML = f"""
<mujoco model="test_arm">
  <compiler angle="radian"/>
  {_VISUAL}
  <worldbody>
    <body name="upper" pos="0 0 0">
      <joint name="shoulder_yaw" type="hinge" axis="0 0 1" range="-2 2" limited="true"/>
      <joint name="shoulder_pitch" type="hinge" axis="0 1 0" range="-2 2" limited="true"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.05" material="skin"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-2.5 2.5" limited="true"/>
        <geom name="lower" type="capsule" fromto="0 0 0 0.25 0 0" size="0.04" material="skin"/>
        <body name="hand" pos="0.25 0 0">
          <joint name="wrist_pitch" type="hinge" axis="0 1 0"/>
          <joint name="wrist_roll" type="hinge" axis="1 0 0"/>
          <geom name="hand" type="capsule" fromto="0.02 0 0 0.13 0 0" size="0.035" material="skin"/>
          <site name="palm" pos="0.08 -0.035 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

FREE_XML = f"""
<mujoco model="test_free">
  <compiler angle="radian"/>
  {_VISUAL}
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" pos="0 0 -1"/>
    <body name="pelvis" pos="0 0 0">
      <freejoint name="root"/>
      <geom type="box" size="0.1 0.08 0.05" material="skin"/>
      <site name="top" pos="0.05 0.02 0.05"/>
      <body name="thigh" pos="0 0 -0.05">
        <joint name="hip" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04" material="skin"/>
        <body name="shank" pos="0 0 -0.3">
          <joint name="knee" type="hinge" axis="0 1 0" range="-2 0.1"/>
          <joint name="slide" type="slide" axis="0 0 1"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.035" material="skin"/>
          <site name="heel" pos="0.02 0 -0.3"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ARM_Q0 = np.array([0.3, -0.2, 0.6, 0.2, 0.1])


def look_at(eye, target, width, height, fovy_deg=45.0) -> geotrack.Camera:
    """A vision-convention camera at ``eye`` looking at ``target`` (world z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2)
    K = np.array([[f, 0, width / 2 - 0.5], [0, f, height / 2 - 0.5], [0, 0, 1]])
    return geotrack.Camera(K, R, -R @ eye, width, height)


@pytest.fixture(scope="session")
def arm():
    return geotrack.BodyModel.from_xml(ARM_XML)


@pytest.fixture(scope="session")
def free_body():
    return geotrack.BodyModel.from_xml(FREE_XML)


@pytest.fixture(scope="session")
def arm_camera():
    return look_at([0.3, -0.75, 0.3], [0.3, 0.0, 0.0], 160, 120)


def arm_motion(n_frames: int, speed: float = 1.0) -> np.ndarray:
    """A smooth arm trajectory (n_frames, 5), radians, starting at ARM_Q0."""
    t = np.arange(n_frames)[:, None] / 30.0
    amp = np.array([0.25, 0.2, 0.35, 0.4, 0.5]) * speed
    freq = np.array([0.7, 0.9, 1.1, 1.3, 0.8])
    return ARM_Q0 + amp * np.sin(2 * np.pi * freq * t / 2)


def render_clip(body: geotrack.BodyModel, camera: geotrack.Camera, qpos) -> np.ndarray:
    """Frames (T, H, W, 3) uint8 of ``body`` at each row of ``qpos``."""
    renderer = ModelRenderer(body, camera, multisample=True)
    try:
        return np.stack([renderer.rgb(q) for q in qpos])
    finally:
        renderer.close()


@pytest.fixture(scope="session")
def arm_clip(arm, arm_camera):
    """20 frames of the arm at 160x120 with the true qpos (ground truth for the test only)."""
    qpos = arm_motion(20)
    return render_clip(arm, arm_camera, qpos), qpos
