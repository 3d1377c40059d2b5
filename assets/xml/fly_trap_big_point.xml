<mujoco model="FlyTrapBig-point">
  <compiler angle="radian"/>

  <option timestep="0.1" gravity="0 0 0"/>

  <visual>
    <global offwidth="1024" offheight="1024"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>

  <default>
    <default class="vehicle/main"/>
  </default>

  <asset>
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" rgb1="0.92 0.92 0.9" rgb2="0.84 0.85 0.83" width="64" height="64"/>
    <material name="floor" texture="grid" texrepeat="23 23"/>
    <material name="wall" specular="0" shininess="0" rgba="0.24 0.26 0.32 1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="11.5 11.5 0.1" pos="11.5 11.5 0" type="plane" contype="0" conaffinity="0" material="floor"/>
    <geom name="wall_0" size="0.5 1 0.5" pos="0.5 1 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_1" size="0.5 1 0.5" pos="0.5 22 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_2" size="0.5 5.5 0.5" pos="1.5 5.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_3" size="0.5 5.5 0.5" pos="1.5 17.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_4" size="4 0.5 0.5" pos="6 1.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_5" size="2 0.5 0.5" pos="4 10.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_6" size="2 0.5 0.5" pos="4 12.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_7" size="4 0.5 0.5" pos="6 21.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_8" size="0.5 2.5 0.5" pos="10.5 3.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_9" size="0.5 2.5 0.5" pos="10.5 19.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_10" size="0.5 2.5 0.5" pos="12.5 3.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_11" size="0.5 2.5 0.5" pos="12.5 19.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_12" size="4 0.5 0.5" pos="17 1.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_13" size="4 0.5 0.5" pos="17 21.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_14" size="2 0.5 0.5" pos="19 10.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_15" size="2 0.5 0.5" pos="19 12.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_16" size="0.5 5.5 0.5" pos="21.5 5.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_17" size="0.5 5.5 0.5" pos="21.5 17.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_18" size="0.5 1 0.5" pos="22.5 1 0.5" type="box" condim="1" material="wall"/>
    <geom name="wall_19" size="0.5 1 0.5" pos="22.5 22 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_xlo" size="0.5 12.5 0.5" pos="-0.5 11.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_xhi" size="0.5 12.5 0.5" pos="23.5 11.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_ylo" size="11.5 0.5 0.5" pos="11.5 -0.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_yhi" size="11.5 0.5 0.5" pos="11.5 23.5 0.5" type="box" condim="1" material="wall"/>
    <site name="start" size="0.18 0.005" pos="4 4 0.005" type="cylinder" rgba="0.55 0.55 0.6 0.9"/>
    <site name="goal" size="1.2 0.004" pos="4 18 0.004" type="cylinder" rgba="0.2 0.75 0.3 0.45"/>
    <site name="goal_center" size="0.08" pos="4 18 0.08" rgba="0.1 0.6 0.2 1"/>
    <camera name="top" quat="0.707107 0 0 0.707107" pos="11.5 11.5 31.6605"/>
    <light name="sun" castshadow="false" pos="11.5 11.5 46" diffuse="0.35 0.35 0.35" specular="0 0 0" type="directional"/>
    <body name="vehicle/body" pos="0 0 0.5">
      <joint name="vehicle/x" type="slide" axis="1 0 0"/>
      <joint name="vehicle/y" type="slide" axis="0 1 0"/>
      <geom name="vehicle/collision" size="0.1" condim="1" rgba="0.12 0.42 0.92 1" mass="1"/>
    </body>
  </worldbody>
</mujoco>
