<!--
  Experiment II: the dual-arm robot before a cabinet with two hinged doors (front face y = 0.65 m).
  Door 1 (x < 0, hinge at its outer edge x = -0.75) has a vertical handle that the right arm's
  gripper holds through the weld "grasp" (switched on at grasp by the task); door 2 (x > 0, hinge at
  x = 0.75) is pressed shut against its stop by the left arm's stylus. Both open toward the robot.
-->
<mujoco model="dualarm_cabinet">
  <include file="robot.xml"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <default>
    <default class="door">
      <geom type="box" contype="1" conaffinity="2" friction="0.3 0.005 0.0001" rgba="0.75 0.7 0.6 1"
            solref="0.01 1" solimp="0 0.9 0.005"/>
      <joint type="hinge" limited="true" range="0 90" damping="2.0" armature="0.05"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -1.5 3" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
    <body name="cabinet" pos="0 0.65 0">
      <geom name="cabinet_carcass" type="box" size="0.8 0.25 0.5" pos="0 0.27 0.7" rgba="0.55 0.45 0.35 1"/>
      <body name="door1" pos="-0.75 0.0 0.9">
        <joint name="door1_hinge" class="door" axis="0 0 -1"/>
        <inertial pos="0.35 0.01 0" mass="3.0" diaginertia="0.15 0.2 0.05"/>
        <geom name="door1_panel" class="door" size="0.345 0.01 0.3" pos="0.35 0.01 0"/>
        <body name="door1_handle" pos="0.4 -0.08 0">
          <inertial pos="0 0 0" mass="0.2" diaginertia="0.001 0.001 0.0001"/>
          <geom name="door1_handle_bar" type="capsule" size="0.012 0.08" rgba="0.3 0.3 0.3 1"/>
          <geom type="capsule" size="0.008" fromto="0 0 0.07 0 0.08 0.07" rgba="0.3 0.3 0.3 1"/>
          <geom type="capsule" size="0.008" fromto="0 0 -0.07 0 0.08 -0.07" rgba="0.3 0.3 0.3 1"/>
        </body>
      </body>
      <body name="door2" pos="0.75 0.0 0.9">
        <joint name="door2_hinge" class="door" axis="0 0 1"/>
        <inertial pos="-0.35 0.01 0" mass="3.0" diaginertia="0.15 0.2 0.05"/>
        <geom name="door2_panel" class="door" size="0.345 0.01 0.3" pos="-0.35 0.01 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <!-- the gripper's grasp of door 1's handle; the task sets its relative pose and activates it -->
    <weld name="grasp" body1="right_tool" body2="door1_handle" active="false" solref="0.005 1"/>
  </equality>
</mujoco>
