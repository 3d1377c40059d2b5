<mujoco model="OneObstacle-point">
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
    <material name="floor" texture="grid" texrepeat="11 11"/>
    <material name="wall" specular="0" shininess="0" rgba="0.24 0.26 0.32 1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="5.5 5.5 0.1" pos="5.5 5.5 0" type="plane" contype="0" conaffinity="0" material="floor"/>
    <geom name="wall_0" size="0.5 1.5 0.5" pos="5.5 5.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_xlo" size="0.5 6.5 0.5" pos="-0.5 5.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_xhi" size="0.5 6.5 0.5" pos="11.5 5.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_ylo" size="5.5 0.5 0.5" pos="5.5 -0.5 0.5" type="box" condim="1" material="wall"/>
    <geom name="boundary_yhi" size="5.5 0.5 0.5" pos="5.5 11.5 0.5" type="box" condim="1" material="wall"/>
    <site name="start" size="0.18 0.005" pos="2 5 0.005" type="cylinder" rgba="0.55 0.55 0.6 0.9"/>
    <site name="goal" size="1.2 0.004" pos="9 5 0.004" type="cylinder" rgba="0.2 0.75 0.3 0.45"/>
    <site name="goal_center" size="0.08" pos="9 5 0.08" rgba="0.1 0.6 0.2 1"/>
    <camera name="top" quat="0.707107 0 0 0.707107" pos="5.5 5.5 17.1752"/>
    <light name="sun" castshadow="false" pos="5.5 5.5 22" diffuse="0.35 0.35 0.35" specular="0 0 0" type="directional"/>
    <body name="vehicle/body" pos="0 0 0.5">
      <joint name="vehicle/x" type="slide" axis="1 0 0"/>
      <joint name="vehicle/y" type="slide" axis="0 1 0"/>
      <geom name="vehicle/collision" size="0.1" condim="1" rgba="0.12 0.42 0.92 1" mass="1"/>
    </body>
  </worldbody>
</mujoco>
