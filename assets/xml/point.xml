<!-- mjrisk point mass: planar slide joints x, y and a sphere collision geom (radius 0.1, set by the scene builder).
     The body sits at mid-wall height so the sphere meets the walls' side faces only: collisions are planar. -->
<mujoco model="point">
  <worldbody>
    <body name="body" pos="0 0 0.5">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom name="collision" type="sphere" size="0.1" mass="1" condim="1" rgba="0.12 0.42 0.92 1"/>
    </body>
  </worldbody>
</mujoco>
