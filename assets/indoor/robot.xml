<!-- Holonomic indoor robot: planar base (x/y slides + yaw hinge), velocity-servoed, with a 2D
     laser range finder site. Included by scene.xml; sa_gym.envs.indoor.model adds the scenario.
     Footprint radius 0.25 m, height 0.35 m (see sa_gym.envs.indoor.scenario.ROBOT_RADIUS). -->
<mujoco model="holonomic_robot">
  <default>
    <default class="robot">
      <joint damping="1.0" armature="0.01"/>
      <default class="robot_visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="robot_collision">
        <geom contype="1" conaffinity="0" group="3" friction="0.3 0.005 0.0001" condim="3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="robot" pos="0 0 0" childclass="robot">
      <joint name="robot_x" type="slide" axis="1 0 0"/>
      <joint name="robot_y" type="slide" axis="0 1 0"/>
      <joint name="robot_yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0.15" mass="20" diaginertia="0.4 0.4 0.6"/>
      <geom name="robot_hull" class="robot_collision" type="cylinder" size="0.25 0.15" pos="0 0 0.175" rgba="0.2 0.4 0.8 1"/>
      <geom name="robot_top" class="robot_visual" type="cylinder" size="0.22 0.01" pos="0 0 0.34" rgba="0.9 0.9 0.9 1"/>
      <geom name="robot_heading" class="robot_visual" type="box" size="0.08 0.03 0.012" pos="0.14 0 0.345" rgba="0.9 0.2 0.2 1"/>
      <geom name="laser_housing" class="robot_visual" type="cylinder" size="0.04 0.03" pos="0.12 0 0.2" rgba="0.1 0.1 0.1 1"/>
      <site name="laser" pos="0 0 0.2" size="0.02" group="4"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="drive_x" joint="robot_x" kv="400" forcerange="-150 150" ctrlrange="-3 3"/>
    <velocity name="drive_y" joint="robot_y" kv="400" forcerange="-150 150" ctrlrange="-3 3"/>
    <velocity name="drive_yaw" joint="robot_yaw" kv="20" forcerange="-15 15" ctrlrange="-6 6"/>
  </actuator>
</mujoco>
