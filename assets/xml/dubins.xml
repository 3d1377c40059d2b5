<!-- mjrisk Dubins-style car: slide joints x, y and a yaw hinge. The collision geom is a disc-like sphere
     (radius 0.1, set by the scene builder; hidden in group 3), so the immediate risk depends on position only;
     the car-shaped geoms are visual (no contacts) and fit inside the collision radius. -->
<mujoco model="dubins">
  <worldbody>
    <body name="body" pos="0 0 0.5">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="collision" type="sphere" size="0.1" mass="1" condim="1" group="3" rgba="0.95 0.45 0.1 0.3"/>
      <geom name="chassis" type="box" size="0.085 0.048 0.025" pos="0 0 0.02" contype="0" conaffinity="0" mass="0" rgba="0.95 0.45 0.1 1"/>
      <geom name="cabin" type="box" size="0.035 0.036 0.02" pos="-0.01 0 0.06" contype="0" conaffinity="0" mass="0" rgba="0.25 0.25 0.3 1"/>
      <geom name="nose" type="box" size="0.012 0.03 0.012" pos="0.075 0 0.05" contype="0" conaffinity="0" mass="0" rgba="1 0.95 0.4 1"/>
      <geom name="wheel_fl" type="cylinder" size="0.02 0.01" pos="0.05 0.055 0" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_fr" type="cylinder" size="0.02 0.01" pos="0.05 -0.055 0" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_rl" type="cylinder" size="0.02 0.01" pos="-0.05 0.055 0" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_rr" type="cylinder" size="0.02 0.01" pos="-0.05 -0.055 0" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
