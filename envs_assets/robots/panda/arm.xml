<!--
  Franka Emika Panda arm (7 joints) for dualarm_gym, from robosuite 1.5.2 (MIT licence, see
  ../LICENSE-robosuite and ../README.md): robosuite/models/assets/robots/panda/robot.xml.

  Kept from the source: the kinematic chain (body positions and orientations), every inertial,
  the joint axes, ranges and damping, the motors and their ctrlrange [N m].
  Added from robosuite's Python model (robosuite/models/robots/robot_model.py, which fills in the
  joint attributes that robot.xml leaves unset when robosuite loads the robot): armature
  5/i kg m^2 for joint i and frictionloss 0.1 N m.
  Changed: the visual meshes are dropped; each link shows and carries its collision mesh reduced
  to its convex hull (meshes/*.stl); the geoms do not collide (in the dual-arm only the tool tips
  do; set contype/conaffinity of class "hull" to collide them). The empty "base" body and "link0"
  are one body "base"; "right_hand" (the gripper mount) is "flange" with a site "flange".
  Names: joints j1..j7 (source joint1..joint7), motors a1..a7 (torq_j1..torq_j7), bodies
  base, link1..link7. The camera, the "right_center" site, the gripper and the mount are left out.
  Angles in this file are in radians.
-->
<mujoco model="panda">
  <compiler angle="radian" meshdir="meshes" autolimits="true"/>

  <default>
    <default class="hull">
      <geom type="mesh" contype="0" conaffinity="0" group="1" density="0" rgba="0.6 0.6 0.62 1"/>
    </default>
  </default>

  <asset>
    <mesh name="link0" file="link0.stl"/>
    <mesh name="link1" file="link1.stl"/>
    <mesh name="link2" file="link2.stl"/>
    <mesh name="link3" file="link3.stl"/>
    <mesh name="link4" file="link4.stl"/>
    <mesh name="link5" file="link5.stl"/>
    <mesh name="link6" file="link6.stl"/>
    <mesh name="link7" file="link7.stl"/>
  </asset>

  <worldbody>
    <body name="base">
      <inertial pos="0 0 0.05" mass="4" diaginertia="0.4 0.4 0.4"/>
      <geom class="hull" mesh="link0"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0 0 -0.07" mass="3" diaginertia="0.3 0.3 0.3"/>
        <joint name="j1" axis="0 0 1" range="-2.8973 2.8973" damping="0.1" armature="5.0" frictionloss="0.1"/>
        <geom class="hull" mesh="link1"/>
        <body name="link2" quat="0.707107 -0.707107 0 0">
          <inertial pos="0 -0.1 0" mass="3" diaginertia="0.3 0.3 0.3"/>
          <joint name="j2" axis="0 0 1" range="-1.7628 1.7628" damping="0.1" armature="2.5" frictionloss="0.1"/>
          <geom class="hull" mesh="link2"/>
          <body name="link3" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <inertial pos="0.04 0 -0.05" mass="2" diaginertia="0.2 0.2 0.2"/>
            <joint name="j3" axis="0 0 1" range="-2.8973 2.8973" damping="0.1" armature="1.6666666667" frictionloss="0.1"/>
            <geom class="hull" mesh="link3"/>
            <body name="link4" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <inertial pos="-0.04 0.05 0" mass="2" diaginertia="0.2 0.2 0.2"/>
              <joint name="j4" axis="0 0 1" range="-3.0718 -0.0698" damping="0.1" armature="1.25" frictionloss="0.1"/>
              <geom class="hull" mesh="link4"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0">
                <inertial pos="0 0 -0.15" mass="2" diaginertia="0.2 0.2 0.2"/>
                <joint name="j5" axis="0 0 1" range="-2.8973 2.8973" damping="0.1" armature="1.0" frictionloss="0.1"/>
                <geom class="hull" mesh="link5"/>
                <body name="link6" quat="0.707107 0.707107 0 0">
                  <inertial pos="0.06 0 0" mass="1.5" diaginertia="0.1 0.1 0.1"/>
                  <joint name="j6" axis="0 0 1" range="-0.0175 3.7525" damping="0.01" armature="0.8333333333" frictionloss="0.1"/>
                  <geom class="hull" mesh="link6"/>
                  <body name="link7" pos="0.088 0 0" quat="0.707107 0.707107 0 0">
                    <inertial pos="0 0 0.08" mass="0.5" diaginertia="0.05 0.05 0.05"/>
                    <joint name="j7" axis="0 0 1" range="-2.8973 2.8973" damping="0.01" armature="0.7142857143" frictionloss="0.1"/>
                    <geom class="hull" mesh="link7"/>
                    <!-- the source's gripper mount "right_hand", with its inertial -->
                    <body name="flange" pos="0 0 0.1065" quat="0.924 0 0 -0.383">
                      <inertial pos="0 0 0" mass="0.5" diaginertia="0.05 0.05 0.05"/>
                      <site name="flange" size="0.005"/>
                    </body>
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
    <motor name="a1" joint="j1" ctrlrange="-80 80"/>
    <motor name="a2" joint="j2" ctrlrange="-80 80"/>
    <motor name="a3" joint="j3" ctrlrange="-80 80"/>
    <motor name="a4" joint="j4" ctrlrange="-80 80"/>
    <motor name="a5" joint="j5" ctrlrange="-80 80"/>
    <motor name="a6" joint="j6" ctrlrange="-12 12"/>
    <motor name="a7" joint="j7" ctrlrange="-12 12"/>
  </actuator>
</mujoco>
