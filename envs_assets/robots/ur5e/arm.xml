<!--
  Universal Robots UR5e arm (6 joints) for dualarm_gym, from robosuite 1.5.2 (MIT licence, see
  ../LICENSE-robosuite and ../README.md): robosuite/models/assets/robots/ur5e/robot.xml.

  Kept from the source: the kinematic chain (body positions and orientations), every inertial,
  the joint axes, ranges, damping and frictionloss, the motors and their ctrlrange [N m] (the
  source cites Universal Robots' maximum joint torques for them), the collision geoms (the small
  box on the last link too).
  Added from robosuite's Python model (robosuite/models/robots/robot_model.py, which fills in the
  joint attributes that robot.xml leaves unset when robosuite loads the robot): armature
  5/i kg m^2 for joint i.
  Changed: the visual meshes are dropped; each link shows and carries its collision mesh reduced
  to its convex hull (meshes/*.stl; the source's are already convex, so these are the same
  shapes); the geoms do not collide (in the dual-arm only the tool tips do; set
  contype/conaffinity of class "hull" to collide them). The empty "base" body and
  "fixed_base_link" are one body "base"; "right_hand" (the gripper mount) is "flange" with a site
  "flange". Names: joints j1..j6 (source shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2,
  wrist_3 _joint), motors a1..a6 (torq_j1..torq_j6), bodies base, link1..link6 (shoulder_link,
  upper_arm_link, forearm_link, wrist_1_link, wrist_2_link, wrist_3_link). The camera, the
  "right_center" site, the gripper and the mount are left out.
  Angles in this file are in radians.
-->
<mujoco model="ur5e">
  <compiler angle="radian" meshdir="meshes" autolimits="true"/>

  <default>
    <default class="hull">
      <geom type="mesh" contype="0" conaffinity="0" group="1" density="0" rgba="0.6 0.6 0.62 1"/>
    </default>
  </default>

  <asset>
    <mesh name="base" file="base.stl"/>
    <mesh name="shoulder" file="shoulder.stl"/>
    <mesh name="upperarm" file="upperarm.stl"/>
    <mesh name="forearm" file="forearm.stl"/>
    <mesh name="wrist1" file="wrist1.stl"/>
    <mesh name="wrist2" file="wrist2.stl"/>
    <mesh name="wrist3" file="wrist3.stl"/>
  </asset>

  <worldbody>
    <body name="base">
      <geom class="hull" mesh="base"/>
      <body name="link1" pos="0 0 0.163">
        <inertial pos="0 0 0" mass="3.7" diaginertia="0.0102675 0.0102675 0.00666"/>
        <joint name="j1" axis="0 0 1" range="-6.28319 6.28319" damping="0.001" armature="5.0" frictionloss="0.01"/>
        <geom class="hull" mesh="shoulder"/>
        <body name="link2" pos="0 0.138 0" quat="0.707107 0 0.707107 0">
          <inertial pos="0 0 0.2125" mass="8.393" diaginertia="0.133886 0.133886 0.0151074"/>
          <joint name="j2" axis="0 1 0" range="-6.28319 6.28319" damping="0.001" armature="2.5" frictionloss="0.01"/>
          <geom class="hull" mesh="upperarm"/>
          <body name="link3" pos="0 -0.131 0.425">
            <inertial pos="0 0 0.196" mass="2.275" diaginertia="0.0311796 0.0311796 0.004095"/>
            <joint name="j3" axis="0 1 0" range="-3.14159 3.14159" damping="0.001" armature="1.6666666667" frictionloss="0.01"/>
            <geom class="hull" mesh="forearm"/>
            <body name="link4" pos="0 0 0.392" quat="0.707107 0 0.707107 0">
              <inertial pos="0 0.127 0" mass="1.219" diaginertia="0.0025599 0.0025599 0.0021942"/>
              <joint name="j4" axis="0 1 0" range="-6.28319 6.28319" damping="0.001" armature="1.25" frictionloss="0.01"/>
              <geom class="hull" mesh="wrist1"/>
              <body name="link5" pos="0 0.127 0">
                <inertial pos="0 0 0.1" mass="1.219" diaginertia="0.0025599 0.0025599 0.0021942"/>
                <joint name="j5" axis="0 0 1" range="-6.28319 6.28319" damping="0.001" armature="1.0" frictionloss="0.01"/>
                <geom class="hull" mesh="wrist2"/>
                <body name="link6" pos="0 0 0.1">
                  <inertial pos="0 0.0771683 0" quat="0.707107 0 0 0.707107" mass="0.1889"
                            diaginertia="0.000132134 9.90863e-05 9.90863e-05"/>
                  <joint name="j6" axis="0 1 0" range="-6.28319 6.28319" damping="0.001" armature="0.8333333333" frictionloss="0.01"/>
                  <geom class="hull" mesh="wrist3"/>
                  <geom class="hull" type="box" size="0.005 0.005 0.005" pos="0 0.09 0" quat="0.707107 0 0 0.707107"/>
                  <!-- the source's gripper mount "right_hand" -->
                  <body name="flange" pos="0 0.098 0" quat="0.707 -0.707 0 0">
                    <site name="flange" size="0.005"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="a1" joint="j1" ctrlrange="-150 150"/>
    <motor name="a2" joint="j2" ctrlrange="-150 150"/>
    <motor name="a3" joint="j3" ctrlrange="-150 150"/>
    <motor name="a4" joint="j4" ctrlrange="-28 28"/>
    <motor name="a5" joint="j5" ctrlrange="-28 28"/>
    <motor name="a6" joint="j6" ctrlrange="-28 28"/>
  </actuator>
</mujoco>
