<!--
  1/14-scale 345-class hydraulic excavator (4 DOF: swing, boom, stick, bucket).

  Nominal dimensions (metres) are the defaults of sa_gym.envs.excavator.model.ExcavatorGeometry,
  which rewrites every length below through mujoco.MjSpec when the model is built (see that
  module's docstring for the sources). The raw file compiles on its own with the same values.

  Conventions: base (undercarriage) frame = world frame, origin on the ground under the swing
  axis, x forward, z up. The three pitch hinges have axis (0, -1, 0), so a positive angle turns
  the link counter-clockwise in the side view (x right, z up): boom up, stick out, bucket open.
  At zero angles boom, stick and bucket (pin -> cutting edge) all point along +x.

  Classes: "visual" geoms (group 2) never collide; "arm_collision" geoms (group 3) collide only
  with the scene's "world_collision" geoms (ground, truck). The arm bodies are gravity
  compensated: the hydraulic cylinders hold the arm, a velocity servo per joint (with the
  first-order hydraulic lag as actuator dynamics) drives it.
-->
<mujoco model="excavator">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" integrator="implicitfast" cone="elliptic">
    <flag energy="disable"/>
  </option>

  <default>
    <default class="excavator">
      <joint damping="0.0" limited="true"/>
      <general ctrlrange="-1 1" ctrllimited="true" dyntype="filterexact" dynprm="0.15"
               gaintype="fixed" biastype="affine" forcelimited="true"/>
      <site group="4" size="0.006" rgba="1 0.2 0.2 1"/>
      <tendon width="0.007" rgba="0.75 0.75 0.78 1" limited="false"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="exc_yellow"/>
      </default>
      <default class="arm_collision">
        <geom contype="1" conaffinity="2" group="3" density="600" rgba="0.9 0.3 0.3 0.5"
              condim="3" friction="0.8 0.005 0.0001"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="exc_yellow" rgba="0.95 0.72 0.08 1" specular="0.3"/>
    <material name="exc_dark" rgba="0.18 0.18 0.2 1"/>
    <material name="exc_glass" rgba="0.35 0.5 0.6 0.8"/>
    <material name="exc_steel" rgba="0.45 0.45 0.48 1"/>
    <material name="exc_soil" rgba="0.45 0.32 0.2 1"/>
  </asset>

  <worldbody>
    <body name="undercarriage" childclass="excavator">
      <geom name="track_left" class="visual" type="box" pos="0 0.095 0.03" size="0.19 0.03 0.03" material="exc_dark"/>
      <geom name="track_right" class="visual" type="box" pos="0 -0.095 0.03" size="0.19 0.03 0.03" material="exc_dark"/>
      <geom name="car_body" class="visual" type="box" pos="0 0 0.05" size="0.12 0.07 0.02" material="exc_dark"/>
      <geom name="swing_bearing" class="visual" type="cylinder" pos="0 0 0.07" size="0.07 0.005" material="exc_steel"/>
      <site name="base_origin" pos="0 0 0"/>

      <body name="upper" pos="0 0 0.075" gravcomp="1">
        <inertial pos="-0.05 0 0.05" mass="8.0" diaginertia="0.06 0.08 0.1"/>
        <joint name="swing" armature="1.0" type="hinge" axis="0 0 1" range="-3.14159 3.14159"/>
        <geom name="house" class="visual" type="box" pos="-0.06 0 0.04" size="0.15 0.115 0.035"/>
        <geom name="counterweight" class="visual" type="box" pos="-0.2 0 0.045" size="0.05 0.115 0.04" material="exc_dark"/>
        <geom name="cab" class="visual" type="box" pos="0.03 0.07 0.115" size="0.055 0.045 0.045"/>
        <geom name="cab_window" class="visual" type="box" pos="0.086 0.07 0.125" size="0.002 0.04 0.03" material="exc_glass"/>
        <site name="boom_cylinder_base" pos="0.066 0 0.008"/>

        <body name="boom" pos="0.036 0 0.068" gravcomp="1">
          <joint name="boom" armature="1.0" type="hinge" axis="0 -1 0" range="-0.75 1.15"/>
          <geom name="boom_visual" class="visual" type="box" pos="0.245 0 0" size="0.245 0.018 0.022"/>
          <geom name="boom_collision" class="arm_collision" type="capsule" fromto="0 0 0 0.49 0 0" size="0.02"/>
          <site name="boom_cylinder_rod" pos="0.2 0 -0.03"/>
          <site name="stick_cylinder_base" pos="0.24 0 0.05"/>

          <body name="stick" pos="0.49 0 0" gravcomp="1">
            <joint name="stick" armature="0.5" type="hinge" axis="0 -1 0" range="-2.6 -0.45"/>
            <geom name="stick_visual" class="visual" type="box" pos="0.0975 0 0" size="0.1425 0.013 0.016"/>
            <geom name="stick_collision" class="arm_collision" type="capsule" fromto="0 0 0 0.24 0 0" size="0.015"/>
            <site name="stick_cylinder_rod" pos="-0.06 0 0.02"/>
            <site name="bucket_cylinder_base" pos="0.03 0 0.03"/>

            <body name="bucket" pos="0.24 0 0" gravcomp="1">
              <joint name="bucket" armature="0.2" type="hinge" axis="0 -1 0" range="-2.55 0.25"/>
              <geom name="bucket_bottom" class="visual" type="box" pos="0.068 0 0.07" size="0.068 0.055 0.004" material="exc_steel"/>
              <geom name="bucket_back" class="visual" type="box" pos="0.004 0 0.035" size="0.004 0.055 0.035" material="exc_steel"/>
              <geom name="bucket_side_left" class="visual" type="box" pos="0.068 0.053 0.035" size="0.068 0.002 0.035" material="exc_steel"/>
              <geom name="bucket_side_right" class="visual" type="box" pos="0.068 -0.053 0.035" size="0.068 0.002 0.035" material="exc_steel"/>
              <geom name="bucket_soil" class="visual" type="box" pos="0.068 0 0.05" size="0.06 0.05 0.001" material="exc_soil"/>
              <geom name="bucket_collision" class="arm_collision" type="box" pos="0.068 0 0.035" size="0.068 0.055 0.035"/>
              <site name="bucket_pin" pos="0 0 0"/>
              <site name="bucket_tip" pos="0.136 0 0"/>
              <site name="bucket_center" pos="0.068 0 0.035"/>
              <site name="bucket_cylinder_rod" pos="-0.0297 0 0.0186"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="boom_cylinder" class="excavator">
      <site site="boom_cylinder_base"/>
      <site site="boom_cylinder_rod"/>
    </spatial>
    <spatial name="stick_cylinder" class="excavator">
      <site site="stick_cylinder_base"/>
      <site site="stick_cylinder_rod"/>
    </spatial>
    <spatial name="bucket_cylinder" class="excavator">
      <site site="bucket_cylinder_base"/>
      <site site="bucket_cylinder_rod"/>
    </spatial>
  </tendon>

  <!-- lever u in [-1, 1] -> commanded joint velocity vmax*u, lagged by the filter (tau = dynprm);
       force = kv*vmax*act - kv*qdot, limited by the relief torque (forcerange). -->
  <actuator>
    <general name="swing_motor" class="excavator" joint="swing" gainprm="36" biasprm="0 0 -40" forcerange="-30 30"/>
    <general name="boom_valve" class="excavator" joint="boom" gainprm="36" biasprm="0 0 -60" forcerange="-40 40"/>
    <general name="stick_valve" class="excavator" joint="stick" gainprm="28" biasprm="0 0 -40" forcerange="-25 25"/>
    <general name="bucket_valve" class="excavator" joint="bucket" gainprm="24" biasprm="0 0 -20" forcerange="-12 12"/>
  </actuator>
</mujoco>
