"""A body model on disk as public MJCF files are laid out: the main file, an OBJ mesh in a
``meshes/`` subfolder (found through ``<compiler meshdir>``) and a part in ``parts/`` pulled
in with ``<include>``. Written by the tests into a temporary folder.

The arm: a capsule upper arm (hinge yaw and pitch at the world origin) and an included hand,
a textured OBJ box (per-face UVs, so the noise texture maps onto it) on a wrist hinge,
with a ``tip`` site on its end.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HALF_M = (0.05, 0.04, 0.03)  # the box's half sizes, metres

MAIN_XML = """<mujoco model="mesh_arm">
  <compiler meshdir="meshes" angle="radian"/>
  <visual>
    <headlight ambient="1 1 1" diffuse="0 0 0" specular="0 0 0"/>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <mesh name="box" file="box.obj"/>
    <texture name="noise" type="2d" builtin="flat" width="32" height="32"
             rgb1="0.15 0.15 0.15" mark="random" random="0.5" markrgb="0.95 0.95 0.95"/>
    <material name="skin" texture="noise" texuniform="true" texrepeat="3 3" specular="0"/>
    <material name="box_skin" texture="noise" specular="0"/>
  </asset>
  <worldbody>
    <body name="upper">
      <joint name="shoulder_yaw" type="hinge" axis="0 0 1" range="-2 2" limited="true"/>
      <joint name="shoulder_pitch" type="hinge" axis="0 1 0" range="-2 2" limited="true"/>
      <geom name="upper" type="capsule" fromto="0 0 0 0.3 0 0" size="0.04" material="skin"/>
      <include file="parts/hand.xml"/>
    </body>
  </worldbody>
</mujoco>
"""

HAND_XML = """<mujoco>
  <body name="hand" pos="0.3 0 0">
    <joint name="wrist" type="hinge" axis="0 1 0" range="-2 2" limited="true"/>
    <geom name="hand" type="mesh" mesh="box" material="box_skin" pos="0.06 0 0"/>
    <site name="tip" pos="0.11 0 0"/>
  </body>
</mujoco>
"""

Q0 = np.array([0.2, 0.1, 0.5])


def box_obj(half=HALF_M) -> str:
    """OBJ text of a box with outward faces and a full [0, 1]² texture square per face."""
    verts = [(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    index = {v: i + 1 for i, v in enumerate(verts)}
    lines = [f"v {x * half[0]:g} {y * half[1]:g} {z * half[2]:g}" for x, y, z in verts]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    for axis in range(3):
        b1, b2 = [(1, 2), (2, 0), (0, 1)][axis]
        for sign in (-1, 1):
            quad = []
            for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                c = [0, 0, 0]
                c[axis], c[b1], c[b2] = sign, u, v
                quad.append(index[tuple(c)])
            if sign < 0:  # keep the winding counter-clockwise seen from outside
                quad = quad[::-1]
            lines.append(f"f {quad[0]}/1 {quad[1]}/2 {quad[2]}/3")
            lines.append(f"f {quad[0]}/1 {quad[2]}/3 {quad[3]}/4")
    return "\n".join(lines) + "\n"


def write_mesh_model(folder) -> Path:
    """Write the model's three files under ``folder``; returns the main file's path."""
    folder = Path(folder)
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    (folder / "parts").mkdir(exist_ok=True)
    (folder / "meshes" / "box.obj").write_text(box_obj())
    (folder / "parts" / "hand.xml").write_text(HAND_XML)
    main = folder / "arm.xml"
    main.write_text(MAIN_XML)
    return main


def mesh_motion(n_frames: int) -> np.ndarray:
    """A smooth trajectory (n_frames, 3), radians, starting at Q0."""
    t = np.arange(n_frames)[:, None] / 30.0
    return Q0 + np.array([0.25, 0.2, 0.4]) * np.sin(2 * np.pi * np.array([0.7, 0.9, 1.1]) * t / 2)
