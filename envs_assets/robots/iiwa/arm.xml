<!--
  KUKA LBR iiwa 7 arm (7 joints) for dualarm_gym, from robosuite 1.5.2 (MIT licence, see
  ../LICENSE-robosuite and ../README.md): robosuite/models/assets/robots/iiwa/robot.xml.

  Kept from the source: the kinematic chain (body positions and orientations), every inertial,
  the joint axes, ranges and damping, the motors and their ctrlrange [N m] (the source cites KUKA's
  iiwa brochure for them), the collision geoms' offsets.
  Added from robosuite's Python model (robosuite/models/robots/robot_model.py, which fills in the
  joint attributes that robot.xml leaves unset when robosuite loads the robot): armature
  5/i kg m^2 for joint i and frictionloss 0.1 N m.
  Changed: the visual meshes are dropped; each link shows and carries its collision mesh reduced
  to its convex hull (meshes/*.stl); the geoms do not collide (in the dual-arm only the tool tips
  do; set contype/conaffinity of class "hull" to collide them). The empty "base" body and
  "fixed_base_link" are one body "base"; "right_hand" (the gripper mount) is "flange" with a site
  "flange". Names: joints j1..j7 (source joint_1..joint_7), motors a1..a7 (torq_j1..torq_j7),
  bodies base, link1..link7 (link_1..link_7). The camera, the "right_center" site, the gripper
  and the mount are left out.
  Angles in this file are in radians.
-->
<mujoco model="iiwa">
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
      <geom class="hull" mesh="link0"/>
      <body name="link1" pos="0 0 0.15">
        <inertial pos="0 -0.03 0.12" quat="0.428904 0.562175 -0.562175 0.428904" mass="3.4525"
                  diaginertia="0.0218946 0.02183 0.00663837"/>
        <joint name="j1" axis="0 0 1" range="-2.96706 2.96706" damping="0.1" armature="5.0" frictionloss="0.1"/>
        <geom class="hull" mesh="link1" pos="0 0 0.0075"/>
        <body name="link2" pos="0 0 0.19" quat="0 0 0.707107 0.707107">
          <inertial pos="0.0003 0.059 0.042" quat="0.701371 0.0898824 0.0898824 0.701371" mass="3.4821"
                    diaginertia="0.02179 0.0217049 0.00684512"/>
          <joint name="j2" axis="0 0 1" range="-2.0944 2.0944" damping="0.1" armature="2.5" frictionloss="0.1"/>
          <geom class="hull" mesh="link2"/>
          <body name="link3" pos="0 0.21 0" quat="0 0 0.707107 0.707107">
            <inertial pos="0 0.03 0.13" quat="0.56292 0.427927 -0.427927 0.56292" mass="4.05623"
                      diaginertia="0.0321488 0.03204 0.00799117"/>
            <joint name="j3" axis="0 0 1" range="-2.96706 2.96706" damping="0.1" armature="1.6666666667" frictionloss="0.1"/>
            <geom class="hull" mesh="link3" pos="0 0 -0.026"/>
            <body name="link4" pos="0 0 0.19" quat="0.707107 0.707107 0 0">
              <inertial pos="0 0.067 0.034" quat="0.991887 -0.127124 0 0" mass="3.4822"
                        diaginertia="0.02178 0.0216947 0.00684029"/>
              <joint name="j4" axis="0 0 1" range="-2.0944 2.0944" damping="0.1" armature="1.25" frictionloss="0.1"/>
              <geom class="hull" mesh="link4"/>
              <body name="link5" pos="0 0.21 0" quat="0 0 0.707107 0.707107">
                <inertial pos="0.0001 0.021 0.076" quat="0.365352 0.605407 -0.605407 0.365352" mass="2.1633"
                          diaginertia="0.0131987 0.01287 0.0036293"/>
                <joint name="j5" axis="0 0 1" range="-2.96706 2.96706" damping="0.1" armature="1.0" frictionloss="0.1"/>
                <geom class="hull" mesh="link5" pos="0 0 -0.026"/>
                <body name="link6" pos="0 0.0607 0.19" quat="0.707107 0.707107 0 0">
                  <inertial pos="0 0.0006 0.0004" quat="0.996112 0.088097 0 0" mass="2.3466"
                            diaginertia="0.006509 0.00631585 0.00447015"/>
                  <joint name="j6" axis="0 0 1" range="-2.0944 2.0944" damping="0.1" armature="0.8333333333" frictionloss="0.1"/>
                  <geom class="hull" mesh="link6"/>
                  <body name="link7" pos="0 0.081 0.0607" quat="0 0 0.707107 0.707107">
                    <inertial pos="0 0 0.02" quat="0.923068 0 0 0.384636" mass="3.129"
                              diaginertia="0.0152362 0.0140538 0.002872"/>
                    <joint name="j7" axis="0 0 1" range="-3.05433 3.05433" damping="0.1" armature="0.7142857143" frictionloss="0.1"/>
                    <geom class="hull" mesh="link7" pos="0 0 -0.0005"/>
                    <!-- the source's gripper mount "right_hand" -->
                    <body name="flange" pos="0 0 0.044" quat="0 0 0 1">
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
    <motor name="a1" joint="j1" ctrlrange="-176 176"/>
    <motor name="a2" joint="j2" ctrlrange="-176 176"/>
    <motor name="a3" joint="j3" ctrlrange="-110 110"/>
    <motor name="a4" joint="j4" ctrlrange="-110 110"/>
    <motor name="a5" joint="j5" ctrlrange="-110 110"/>
    <motor name="a6" joint="j6" ctrlrange="-40 40"/>
    <motor name="a7" joint="j7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
