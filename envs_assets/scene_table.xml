<!-- Experiment I: the dual-arm robot and a table for the tool to press on. -->
<mujoco model="dualarm_table">
  <include file="robot.xml"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <worldbody>
    <light pos="0 -1.5 3" dir="0 0.5 -1" directional="true"/>
    <geom name="table_leg" type="box" size="0.04 0.04 0.39" pos="-0.3 0.55 0.39" rgba="0.5 0.38 0.25 1" contype="0" conaffinity="0"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
    <body name="table" pos="-0.3 0.55 0.8">
      <geom name="table_top" type="box" size="0.6 0.35 0.02" pos="0 0 -0.02" contype="1" conaffinity="2"
            friction="0.3 0.005 0.0001" solref="0.01 1" solimp="0 0.9 0.005" rgba="0.6 0.45 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
