<!--
  Ski slope environment (the body and its skis are merged in by sim_scenes/ski.py).

  The slope is the plane through the world origin with normal (sin a, 0, cos a): it falls
  toward +x. ski.py sets the geom's quat for the seeded slope angle a. Mostly ambient light
  (headlight ambient, set by the renderer) plus one soft directional light without shadows.
-->
<mujoco model="ski_slope">
  <compiler angle="degree" autolimits="true"/>
  <visual>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <texture name="tex_sky" type="skybox" builtin="gradient" width="256" height="256" rgb1="0.35 0.55 0.85" rgb2="0.9 0.95 1.0"/>
    <texture name="tex_snow" type="2d" builtin="flat" width="128" height="128" rgb1="0.93 0.95 1.0" mark="random" random="0.35" markrgb="0.68 0.74 0.86"/>
    <material name="mat_snow" texture="tex_snow" texuniform="true" texrepeat="1.5 1.5" specular="0" shininess="0"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" castshadow="false" dir="0.4 0.3 -1" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
    <geom name="slope" type="plane" size="60 30 0.1" quat="1 0 0 0" material="mat_snow"/>
  </worldbody>
</mujoco>
