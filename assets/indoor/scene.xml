<!-- Indoor scene: floor, lights, top-down camera and the robot. The scenario (walls, doorways,
     objects, docking table) is added by sa_gym.envs.indoor.model.build_model with MjSpec. -->
<mujoco model="indoor_scene">
  <include file="robot.xml"/>
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="1280" offheight="1280"/>
    <quality shadowsize="0"/>
  </visual>
  <default>
    <default class="static">
      <default class="static_collision">
        <geom contype="0" conaffinity="1" group="1" friction="0.3 0.005 0.0001" condim="3"/>
      </default>
    </default>
  </default>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.82 0.82 0.78" rgb2="0.74 0.74 0.70" width="64" height="64"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="1 1" texuniform="true"/>
    <material name="wall_mat" rgba="0.55 0.35 0.65 1"/>
    <material name="object_mat" rgba="0.25 0.45 0.85 1"/>
    <material name="table_mat" rgba="0.35 0.65 0.35 1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 12" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="floor_mat" contype="0" conaffinity="0" group="0"/>
  </worldbody>
</mujoco>
