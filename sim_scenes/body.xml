<!--
  Articulated adult human (1.75 m) for model-based tracking.

  World frame: z up; the body faces +x, its left is +y. In the default pose (all joints 0) the
  person stands upright, arms hanging, pelvis origin 0.96 m above the ground, soles at z = 0.
  Body frame origins are joint centres. Hinge conventions (positive angle):
    *_flex  : flexion (spine/neck bend forward, shoulder/hip raise the limb forward,
              wrist bends toward the palm, ankle = dorsiflexion, toes up)
    *_abd   : abduction (limb away from the mid-line); *_lat: spine/neck bend to the left
    *_rot   : rotation about the segment's long axis (left side: internal rotation negative)
    knee_*  : flexion (shank backward), elbow_*: flexion (forearm forward/up)
  Every part carries its own high-contrast random-noise texture (texuniform, so the texel is
  a fixed size in metres: image correlation length ~ 0.045 m / texrepeat, measured;
  sim_scenes.body.set_noise_length rescales it for a camera).
  Self-contained: no files, no defaults classes, compiles with MjModel.from_xml_string.
-->
<mujoco model="geotrack_body">
  <compiler angle="degree" autolimits="true"/>

  <asset>
    <texture name="tex_pelvis" type="2d" builtin="flat" width="64" height="64" rgb1="0.05 0.1 0.45" mark="random" random="0.5" markrgb="0.75 0.85 1.0"/>
    <texture name="tex_torso" type="2d" builtin="flat" width="66" height="66" rgb1="0.55 0.05 0.02" mark="random" random="0.5" markrgb="1.0 0.9 0.45"/>
    <texture name="tex_head" type="2d" builtin="flat" width="62" height="62" rgb1="0.35 0.2 0.1" mark="random" random="0.5" markrgb="1.0 0.85 0.7"/>
    <texture name="tex_upper_arm" type="2d" builtin="flat" width="60" height="60" rgb1="0.02 0.3 0.08" mark="random" random="0.5" markrgb="0.8 1.0 0.55"/>
    <texture name="tex_lower_arm" type="2d" builtin="flat" width="68" height="68" rgb1="0.35 0.02 0.4" mark="random" random="0.5" markrgb="1.0 0.75 1.0"/>
    <texture name="tex_hand" type="2d" builtin="flat" width="58" height="58" rgb1="0.3 0.2 0.0" mark="random" random="0.5" markrgb="1.0 0.95 0.3"/>
    <texture name="tex_thigh" type="2d" builtin="flat" width="70" height="70" rgb1="0.02 0.2 0.25" mark="random" random="0.5" markrgb="0.6 1.0 0.95"/>
    <texture name="tex_shank" type="2d" builtin="flat" width="56" height="56" rgb1="0.25 0.05 0.35" mark="random" random="0.5" markrgb="1.0 0.7 0.2"/>
    <texture name="tex_foot" type="2d" builtin="flat" width="72" height="72" rgb1="0.08 0.08 0.08" mark="random" random="0.5" markrgb="0.95 0.95 0.95"/>
    <material name="mat_pelvis" texture="tex_pelvis" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_torso" texture="tex_torso" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_head" texture="tex_head" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_upper_arm" texture="tex_upper_arm" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_lower_arm" texture="tex_lower_arm" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_hand" texture="tex_hand" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_thigh" texture="tex_thigh" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_shank" texture="tex_shank" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
    <material name="mat_foot" texture="tex_foot" texuniform="true" texrepeat="3 3" specular="0" shininess="0"/>
  </asset>

  <worldbody>
    <body name="pelvis" pos="0 0 0.96">
      <freejoint name="root"/>
      <geom name="pelvis" type="ellipsoid" size="0.12 0.16 0.11" material="mat_pelvis"/>
      <site name="pelvis" pos="0 0 0" size="0.01"/>

      <body name="torso" pos="0 0 0.08">
        <joint name="spine_flex" type="hinge" axis="0 1 0" range="-30 70"/>
        <joint name="spine_lat" type="hinge" axis="1 0 0" range="-35 35"/>
        <joint name="spine_rot" type="hinge" axis="0 0 1" range="-45 45"/>
        <geom name="abdomen" type="capsule" fromto="0 0 0.04 0 0 0.16" size="0.12" material="mat_torso"/>
        <geom name="chest" type="ellipsoid" pos="0 0 0.29" size="0.12 0.17 0.2" material="mat_torso"/>
        <site name="sternum" pos="0.12 0 0.3" size="0.01"/>

        <body name="head" pos="0 0 0.47">
          <joint name="neck_flex" type="hinge" axis="0 1 0" range="-50 70"/>
          <joint name="neck_rot" type="hinge" axis="0 0 1" range="-70 70"/>
          <geom name="neck" type="capsule" fromto="0 0 0 0 0 0.06" size="0.055" material="mat_head"/>
          <geom name="head" type="ellipsoid" pos="0.01 0 0.15" size="0.1 0.09 0.12" material="mat_head"/>
          <site name="head_top" pos="0.01 0 0.27" size="0.01"/>
        </body>

        <body name="upper_arm_l" pos="0 0.22 0.41">
          <joint name="shoulder_flex_l" type="hinge" axis="0 -1 0" range="-50 170"/>
          <joint name="shoulder_abd_l" type="hinge" axis="1 0 0" range="-20 160"/>
          <joint name="shoulder_rot_l" type="hinge" axis="0 0 1" range="-80 80"/>
          <geom name="upper_arm_l" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.05" material="mat_upper_arm"/>
          <body name="lower_arm_l" pos="0 0 -0.29">
            <joint name="elbow_l" type="hinge" axis="0 -1 0" range="0 150"/>
            <geom name="lower_arm_l" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.045" material="mat_lower_arm"/>
            <body name="hand_l" pos="0 0 -0.26">
              <joint name="wrist_flex_l" type="hinge" axis="-1 0 0" range="-70 80"/>
              <joint name="wrist_dev_l" type="hinge" axis="0 1 0" range="-30 20"/>
              <geom name="hand_l" type="ellipsoid" pos="0 0 -0.08" size="0.05 0.03 0.085" material="mat_hand"/>
              <site name="grip_l" pos="0 -0.015 -0.085" size="0.01"/>
            </body>
          </body>
        </body>

        <body name="upper_arm_r" pos="0 -0.22 0.41">
          <joint name="shoulder_flex_r" type="hinge" axis="0 -1 0" range="-50 170"/>
          <joint name="shoulder_abd_r" type="hinge" axis="-1 0 0" range="-20 160"/>
          <joint name="shoulder_rot_r" type="hinge" axis="0 0 -1" range="-80 80"/>
          <geom name="upper_arm_r" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.05" material="mat_upper_arm"/>
          <body name="lower_arm_r" pos="0 0 -0.29">
            <joint name="elbow_r" type="hinge" axis="0 -1 0" range="0 150"/>
            <geom name="lower_arm_r" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.045" material="mat_lower_arm"/>
            <body name="hand_r" pos="0 0 -0.26">
              <joint name="wrist_flex_r" type="hinge" axis="1 0 0" range="-70 80"/>
              <joint name="wrist_dev_r" type="hinge" axis="0 1 0" range="-30 20"/>
              <geom name="hand_r" type="ellipsoid" pos="0 0 -0.08" size="0.05 0.03 0.085" material="mat_hand"/>
              <site name="grip_r" pos="0 0.015 -0.085" size="0.01"/>
            </body>
          </body>
        </body>
      </body>

      <body name="thigh_l" pos="0 0.09 -0.06">
        <joint name="hip_flex_l" type="hinge" axis="0 -1 0" range="-30 120"/>
        <joint name="hip_abd_l" type="hinge" axis="1 0 0" range="-30 45"/>
        <joint name="hip_rot_l" type="hinge" axis="0 0 1" range="-45 45"/>
        <geom name="thigh_l" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.075" material="mat_thigh"/>
        <body name="shank_l" pos="0 0 -0.42">
          <joint name="knee_l" type="hinge" axis="0 1 0" range="0 150"/>
          <geom name="shank_l" type="capsule" fromto="0 0 0 0 0 -0.36" size="0.06" material="mat_shank"/>
          <body name="foot_l" pos="0 0 -0.4">
            <joint name="ankle_flex_l" type="hinge" axis="0 -1 0" range="-45 30"/>
            <joint name="ankle_inv_l" type="hinge" axis="-1 0 0" range="-25 30"/>
            <geom name="foot_l" type="box" pos="0.05 0 -0.035" size="0.14 0.055 0.045" material="mat_foot"/>
            <site name="sole_l" pos="0.05 0 -0.08" size="0.01"/>
            <site name="toe_l" pos="0.19 0 -0.08" size="0.01"/>
            <site name="heel_l" pos="-0.09 0 -0.08" size="0.01"/>
          </body>
        </body>
      </body>

      <body name="thigh_r" pos="0 -0.09 -0.06">
        <joint name="hip_flex_r" type="hinge" axis="0 -1 0" range="-30 120"/>
        <joint name="hip_abd_r" type="hinge" axis="-1 0 0" range="-30 45"/>
        <joint name="hip_rot_r" type="hinge" axis="0 0 -1" range="-45 45"/>
        <geom name="thigh_r" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.075" material="mat_thigh"/>
        <body name="shank_r" pos="0 0 -0.42">
          <joint name="knee_r" type="hinge" axis="0 1 0" range="0 150"/>
          <geom name="shank_r" type="capsule" fromto="0 0 0 0 0 -0.36" size="0.06" material="mat_shank"/>
          <body name="foot_r" pos="0 0 -0.4">
            <joint name="ankle_flex_r" type="hinge" axis="0 -1 0" range="-45 30"/>
            <joint name="ankle_inv_r" type="hinge" axis="1 0 0" range="-25 30"/>
            <geom name="foot_r" type="box" pos="0.05 0 -0.035" size="0.14 0.055 0.045" material="mat_foot"/>
            <site name="sole_r" pos="0.05 0 -0.08" size="0.01"/>
            <site name="toe_r" pos="0.19 0 -0.08" size="0.01"/>
            <site name="heel_r" pos="-0.09 0 -0.08" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
