<!--
  Walk scene environment: a flat floor, the plane z = 0, under a sky.

  World frame: z up. The person walks on the floor; sim_scenes.walk puts the soles of the
  stance feet exactly on it. The floor carries a random-noise texture (a fixed size in
  metres, texuniform) so that it reads as a surface and gives the tracker real background;
  its colours differ from the body's. Mostly ambient light (headlight ambient, set by the
  renderer) plus one soft directional light without shadows.
-->
<mujoco model="walk_floor">
  <compiler angle="degree" autolimits="true"/>
  <visual>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <texture name="tex_sky" type="skybox" builtin="gradient" width="256" height="256" rgb1="0.45 0.6 0.8" rgb2="0.9 0.93 0.97"/>
    <texture name="tex_floor" type="2d" builtin="flat" width="128" height="128" rgb1="0.55 0.5 0.4" mark="random" random="0.4" markrgb="0.85 0.8 0.68"/>
    <material name="mat_floor" texture="tex_floor" texuniform="true" texrepeat="0.5 0.5" specular="0" shininess="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" dir="0.3 0.4 -1" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
    <geom name="floor" type="plane" size="40 40 0.1" material="mat_floor"/>
  </worldbody>
</mujoco>
