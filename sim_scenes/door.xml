<!--
  Door scene environment: a floor, a wall with a doorway and a door on a vertical hinge.

  World frame: z up, the wall lies in the plane y = 0 and the person stands at y < 0.
  The door body's origin is on the hinge axis at floor level; with the hinge at angle 0 the
  door closes the doorway, spanning x = 0 ... door width. A positive hinge angle swings it
  open toward the person (clockwise seen from above, hence axis 0 0 -1).
  sim_scenes.door edits this tree in code: hinge position, door width, handle placement,
  texture scale. The knob centre is the door's "handle" site: the person's grip_r site is
  put exactly on it in every frame.
  Every surface carries high-contrast random-noise texture (docs/facts.md: std >= 30/255,
  1.5-3.5 px correlation length) so it is trackable and gives the tracker real background.
-->
<mujoco model="door_scene">
  <compiler angle="degree" autolimits="true"/>

  <asset>
    <texture name="tex_floor" type="2d" builtin="flat" width="64" height="64" rgb1="0.45 0.42 0.38" mark="random" random="0.5" markrgb="0.85 0.82 0.75"/>
    <texture name="tex_wall" type="2d" builtin="flat" width="64" height="64" rgb1="0.55 0.6 0.68" mark="random" random="0.5" markrgb="0.92 0.94 0.98"/>
    <texture name="tex_door" type="2d" builtin="flat" width="64" height="64" rgb1="0.45 0.28 0.12" mark="random" random="0.5" markrgb="0.9 0.75 0.5"/>
    <texture name="tex_handle" type="2d" builtin="flat" width="64" height="64" rgb1="0.2 0.2 0.22" mark="random" random="0.5" markrgb="0.95 0.95 0.95"/>
    <material name="mat_floor" texture="tex_floor" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_wall" texture="tex_wall" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_door" texture="tex_door" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_handle" texture="tex_handle" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="0 -2 4" dir="0.3 0.5 -1" diffuse="0.4 0.4 0.4" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="5 5 0.1" material="mat_floor"/>
    <!-- Wall in the plane y = 0 (0.1 m thick, behind it y > 0), doorway x = 0 ... 0.84.
         Boxes are turned (zaxis 0 1 0, size = half width, half height, half thickness) so
         their large faces lie in the local x-y plane, where a 2D texture maps without
         streaks; the back wall gives the view through the doorway a texture too. -->
    <geom name="wall_hinge_side" type="box" pos="-1.3 0.05 1.2" zaxis="0 1 0" size="1.27 1.2 0.05" material="mat_wall"/>
    <geom name="wall_latch_side" type="box" pos="2.17 0.05 1.2" zaxis="0 1 0" size="1.3 1.2 0.05" material="mat_wall"/>
    <geom name="wall_back" type="box" pos="0.4 2.5 1.5" zaxis="0 1 0" size="3 1.5 0.05" material="mat_wall"/>
    <geom name="wall_lintel" type="box" pos="0.42 0.05 2.22" zaxis="0 1 0" size="0.45 0.18 0.05" material="mat_wall"/>

    <body name="door" pos="0 0 0">
      <joint name="door_hinge" type="hinge" axis="0 0 -1" range="-5 120"/>
      <geom name="door_panel" type="box" pos="0.41 0.02 1.01" zaxis="0 1 0" size="0.4 1.0 0.02" material="mat_door"/>
      <geom name="handle_rose" type="cylinder" pos="0.7 -0.005 1.02" zaxis="0 1 0" size="0.03 0.005" material="mat_handle"/>
      <geom name="handle_neck" type="capsule" fromto="0.7 -0.01 1.02 0.7 -0.04 1.02" size="0.012" material="mat_handle"/>
      <geom name="handle_knob" type="sphere" pos="0.7 -0.06 1.02" size="0.03" material="mat_handle"/>
      <site name="handle" pos="0.7 -0.06 1.02" size="0.005"/>
    </body>
  </worldbody>
</mujoco>
