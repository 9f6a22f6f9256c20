<!--
  Lift scene environment: a floor, walls behind and beside the person and a box with two side handles on a
  vertical slide joint.

  World frame: z up; the person stands at the origin facing +x, the box in front of them.
  The box body's origin is at floor level under the box's centre; the slide joint
  "box_lift" (axis +z) is the box's height above the floor (0: resting on it). Each handle
  is a bar along x on one side of the box (left = +y), held by two short posts; its centre
  is the box's "handle_l" / "handle_r" site, where the person's grip site is put exactly in
  every frame, so each grip moves on the vertical line through its handle.
  sim_scenes.lift edits this tree in code: the box position and size, the handle spacing
  and height, texture scale. The values below are placeholders of the same shape.
  Every surface carries high-contrast random-noise texture (docs/facts.md: std >= 30/255,
  1.5-3.5 px correlation length) so it is trackable and gives the tracker real background.
-->
<mujoco model="lift_scene">
  <compiler angle="degree" autolimits="true"/>

  <asset>
    <texture name="tex_floor" type="2d" builtin="flat" width="64" height="64" rgb1="0.45 0.42 0.38" mark="random" random="0.5" markrgb="0.85 0.82 0.75"/>
    <texture name="tex_wall" type="2d" builtin="flat" width="64" height="64" rgb1="0.55 0.6 0.68" mark="random" random="0.5" markrgb="0.92 0.94 0.98"/>
    <texture name="tex_box" type="2d" builtin="flat" width="64" height="64" rgb1="0.5 0.32 0.1" mark="random" random="0.5" markrgb="0.95 0.85 0.55"/>
    <texture name="tex_handle" type="2d" builtin="flat" width="64" height="64" rgb1="0.2 0.2 0.22" mark="random" random="0.5" markrgb="0.95 0.95 0.95"/>
    <material name="mat_floor" texture="tex_floor" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_wall" texture="tex_wall" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_box" texture="tex_box" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
    <material name="mat_handle" texture="tex_handle" texuniform="true" texrepeat="2 2" specular="0" shininess="0"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="2 -2 4" dir="-0.3 0.5 -1" diffuse="0.4 0.4 0.4" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="5 5 0.1" material="mat_floor"/>
    <!-- Behind the person (x < 0); turned so its large faces lie in the local x-y plane,
         where a 2D texture maps without streaks. -->
    <geom name="wall_back" type="box" pos="-1.6 0 1.5" zaxis="1 0 0" size="1.5 3 0.05" material="mat_wall"/>
    <!-- Side walls, so that a camera to either side of the person sees texture behind. -->
    <geom name="wall_left" type="box" pos="1.4 3 1.5" zaxis="0 1 0" size="3 1.5 0.05" material="mat_wall"/>
    <geom name="wall_right" type="box" pos="1.4 -3 1.5" zaxis="0 1 0" size="3 1.5 0.05" material="mat_wall"/>

    <body name="box" pos="0.45 0 0">
      <joint name="box_lift" type="slide" axis="0 0 1" range="-0.1 1.5"/>
      <geom name="box_body" type="box" pos="0 0 0.2" size="0.13 0.2 0.2" material="mat_box"/>
      <geom name="handle_bar_l" type="capsule" fromto="-0.1 0.24 0.35 0.1 0.24 0.35" size="0.014" material="mat_handle"/>
      <geom name="handle_post_l_back" type="capsule" fromto="-0.1 0.2 0.35 -0.1 0.24 0.35" size="0.012" material="mat_handle"/>
      <geom name="handle_post_l_front" type="capsule" fromto="0.1 0.2 0.35 0.1 0.24 0.35" size="0.012" material="mat_handle"/>
      <geom name="handle_bar_r" type="capsule" fromto="-0.1 -0.24 0.35 0.1 -0.24 0.35" size="0.014" material="mat_handle"/>
      <geom name="handle_post_r_back" type="capsule" fromto="-0.1 -0.2 0.35 -0.1 -0.24 0.35" size="0.012" material="mat_handle"/>
      <geom name="handle_post_r_front" type="capsule" fromto="0.1 -0.2 0.35 0.1 -0.24 0.35" size="0.012" material="mat_handle"/>
      <site name="handle_l" pos="0 0.24 0.35" size="0.005"/>
      <site name="handle_r" pos="0 -0.24 0.35" size="0.005"/>
    </body>
  </worldbody>
</mujoco>
