<!--
  Truck-loading scene: the excavator (included), the ground, a dump truck with a bed and a soil
  pile. Nominal layout = defaults of sa_gym.envs.excavator.model.SceneLayout (the model
  builder moves the truck and resizes the pile through mujoco.MjSpec; reset() randomises both).

  The pile is visual only: soil is analytic (sa_gym.envs.excavator.soil); its ellipsoid is the
  shape the soil model uses for the pile surface. Ground and truck geoms are "world_collision":
  they collide with the arm's "arm_collision" geoms and with nothing else.
-->
<mujoco model="excavator_truck_loading">
  <include file="excavator.xml"/>

  <statistic center="0.3 0.25 0.15" extent="0.9"/>
  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <quality shadowsize="0"/>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <default class="scene">
      <default class="world_collision">
        <geom contype="2" conaffinity="1" group="1" condim="3" friction="0.8 0.005 0.0001"/>
      </default>
      <default class="scene_visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="ground_tex" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.55 0.5 0.42" rgb2="0.5 0.45 0.38"/>
    <material name="ground_mat" texture="ground_tex" texrepeat="8 8" reflectance="0"/>
    <material name="truck_body" rgba="0.75 0.15 0.12 1"/>
    <material name="truck_bed" rgba="0.55 0.55 0.58 1"/>
    <material name="truck_tyre" rgba="0.08 0.08 0.08 1"/>
    <material name="pile_mat" rgba="0.5 0.36 0.22 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 2.0" dir="-0.2 0.2 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="false"/>
    <camera name="overview" pos="1.25 -0.75 0.95" xyaxes="0.55 0.835 0 -0.45 0.3 0.84" fovy="50"/>
    <camera name="operator" pos="0.03 0.07 0.34" xyaxes="0 -1 0 0.45 0 0.9" fovy="75"/>
    <geom name="ground" class="world_collision" type="plane" size="3 3 0.05" material="ground_mat"/>
    <geom name="pile" class="scene_visual" type="ellipsoid" pos="0.5 0 0" size="0.26 0.26 0.14" material="pile_mat"/>

    <!-- bed centre at the body origin, bed length along x, cab at -x -->
    <body name="truck" pos="0 0.5 0" childclass="scene">
      <geom name="truck_bed_floor" class="world_collision" type="box" pos="0 0 0.11" size="0.19 0.11 0.01" material="truck_bed"/>
      <geom name="truck_wall_left" class="world_collision" type="box" pos="0 0.1 0.165" size="0.19 0.01 0.045" material="truck_bed"/>
      <geom name="truck_wall_right" class="world_collision" type="box" pos="0 -0.1 0.165" size="0.19 0.01 0.045" material="truck_bed"/>
      <geom name="truck_wall_front" class="world_collision" type="box" pos="-0.18 0 0.165" size="0.01 0.09 0.045" material="truck_bed"/>
      <geom name="truck_tailgate" class="world_collision" type="box" pos="0.18 0 0.165" size="0.01 0.09 0.045" material="truck_bed"/>
      <geom name="truck_chassis_collision" class="world_collision" type="box" pos="-0.065 0 0.05" size="0.245 0.11 0.05" group="3" rgba="0.8 0.3 0.3 0.4"/>
      <geom name="truck_cab" class="world_collision" type="box" pos="-0.25 0 0.1" size="0.06 0.09 0.07" material="truck_body"/>
      <geom name="truck_chassis" class="scene_visual" type="box" pos="-0.05 0 0.06" size="0.26 0.06 0.03" material="truck_body"/>
      <geom name="truck_wheel_front" class="scene_visual" type="cylinder" pos="-0.24 0 0.035" quat="0.7071068 0.7071068 0 0" size="0.035 0.095" material="truck_tyre"/>
      <geom name="truck_wheel_mid" class="scene_visual" type="cylinder" pos="0.02 0 0.035" quat="0.7071068 0.7071068 0 0" size="0.035 0.095" material="truck_tyre"/>
      <geom name="truck_wheel_rear" class="scene_visual" type="cylinder" pos="0.11 0 0.035" quat="0.7071068 0.7071068 0 0" size="0.035 0.095" material="truck_tyre"/>
      <geom name="truck_soil" class="scene_visual" type="box" pos="0 0 0.121" size="0.17 0.085 0.001" material="pile_mat"/>
      <site name="truck_bed_center" pos="0 0 0.12" group="4" size="0.006"/>
    </body>
  </worldbody>
</mujoco>
