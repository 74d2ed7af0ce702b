<!--
  A user's dual-arm in a table scene, with names of its own (docs/robots.md, "Bring your own
  dual-arm"): two 6-joint arms ("arm_a", "arm_b", with a spherical wrist), each with a torque motor
  per joint, an F/T sensor at its flange and a stylus whose tip touches the table. The task's
  surface keeps the table task's name, "table_top". Figures are round numbers, not a real arm's.
-->
<mujoco model="toy_dual_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <default>
    <geom contype="0" conaffinity="0" density="0" rgba="0.6 0.6 0.65 1"/>
    <joint type="hinge" damping="0.5" armature="0.1" range="-3.1 3.1"/>
    <motor ctrlrange="-150 150" gear="1"/>
  </default>
  <worldbody>
    <light pos="0 -1 3" dir="0 0.3 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.85 0.85 0.85 1"/>
    <geom name="table_top" type="box" size="0.7 0.45 0.02" pos="0 0.45 0.73" contype="1" conaffinity="2"
          friction="0.3 0.005 0.0001" solref="0.01 1" solimp="0 0.9 0.005" rgba="0.6 0.45 0.3 1"/>
    <body name="arm_a_base" pos="-0.3 0.15 0.75">
      <geom type="cylinder" size="0.06 0.04" pos="0 0 0.04"/>
      <body name="arm_a_l1" pos="0 0 0.08">
        <joint name="arm_a_shoulder_pan"/>
        <inertial pos="0 0 0.05" mass="3" diaginertia="0.01 0.01 0.008"/>
        <geom type="capsule" size="0.045" fromto="0 0 0 0 0 0.1"/>
        <body name="arm_a_l2" pos="0 0 0.1">
          <joint name="arm_a_shoulder_lift" axis="0 1 0"/>
          <inertial pos="0 0 0.17" mass="3" diaginertia="0.035 0.035 0.005"/>
          <geom type="capsule" size="0.04" fromto="0 0 0 0 0 0.35"/>
          <body name="arm_a_l3" pos="0 0 0.35">
            <joint name="arm_a_elbow" axis="0 1 0"/>
            <inertial pos="0 0 0.15" mass="2" diaginertia="0.016 0.016 0.003"/>
            <geom type="capsule" size="0.035" fromto="0 0 0 0 0 0.3"/>
            <body name="arm_a_l4" pos="0 0 0.3">
              <joint name="arm_a_wrist_1" axis="0 1 0"/>
              <inertial pos="0 0 0" mass="0.8" diaginertia="0.001 0.001 0.001"/>
              <geom type="sphere" size="0.04"/>
              <body name="arm_a_l5">
                <joint name="arm_a_wrist_2" axis="1 0 0"/>
                <inertial pos="0 0 0.03" mass="0.6" diaginertia="0.001 0.001 0.001"/>
                <body name="arm_a_l6" pos="0 0 0.06">
                  <joint name="arm_a_wrist_3" axis="0 0 1"/>
                  <inertial pos="0 0 0.01" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
                  <geom type="cylinder" size="0.035 0.01" pos="0 0 0.01"/>
                  <body name="arm_a_tool" pos="0 0 0.02">
                    <site name="arm_a_ft" size="0.01"/>
                    <inertial pos="0 0 0.05" mass="0.4" diaginertia="0.0006 0.0006 0.0002"/>
                    <geom type="cylinder" size="0.035 0.015" pos="0 0 0.015"/>
                    <geom type="capsule" size="0.008" fromto="0 0 0.03 0 0 0.11"/>
                    <geom name="arm_a_tip" type="sphere" size="0.015" pos="0 0 0.11" contype="2" conaffinity="1"
                          condim="3" friction="0.3 0.005 0.0001" solref="0.01 1" solimp="0 0.9 0.005"/>
                    <site name="arm_a_tcp" pos="0 0 0.11" size="0.012"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="arm_b_base" pos="0.3 0.15 0.75">
      <geom type="cylinder" size="0.06 0.04" pos="0 0 0.04"/>
      <body name="arm_b_l1" pos="0 0 0.08">
        <joint name="arm_b_shoulder_pan"/>
        <inertial pos="0 0 0.05" mass="3" diaginertia="0.01 0.01 0.008"/>
        <geom type="capsule" size="0.045" fromto="0 0 0 0 0 0.1"/>
        <body name="arm_b_l2" pos="0 0 0.1">
          <joint name="arm_b_shoulder_lift" axis="0 1 0"/>
          <inertial pos="0 0 0.17" mass="3" diaginertia="0.035 0.035 0.005"/>
          <geom type="capsule" size="0.04" fromto="0 0 0 0 0 0.35"/>
          <body name="arm_b_l3" pos="0 0 0.35">
            <joint name="arm_b_elbow" axis="0 1 0"/>
            <inertial pos="0 0 0.15" mass="2" diaginertia="0.016 0.016 0.003"/>
            <geom type="capsule" size="0.035" fromto="0 0 0 0 0 0.3"/>
            <body name="arm_b_l4" pos="0 0 0.3">
              <joint name="arm_b_wrist_1" axis="0 1 0"/>
              <inertial pos="0 0 0" mass="0.8" diaginertia="0.001 0.001 0.001"/>
              <geom type="sphere" size="0.04"/>
              <body name="arm_b_l5">
                <joint name="arm_b_wrist_2" axis="1 0 0"/>
                <inertial pos="0 0 0.03" mass="0.6" diaginertia="0.001 0.001 0.001"/>
                <body name="arm_b_l6" pos="0 0 0.06">
                  <joint name="arm_b_wrist_3" axis="0 0 1"/>
                  <inertial pos="0 0 0.01" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
                  <geom type="cylinder" size="0.035 0.01" pos="0 0 0.01"/>
                  <body name="arm_b_tool" pos="0 0 0.02">
                    <site name="arm_b_ft" size="0.01"/>
                    <inertial pos="0 0 0.05" mass="0.4" diaginertia="0.0006 0.0006 0.0002"/>
                    <geom type="cylinder" size="0.035 0.015" pos="0 0 0.015"/>
                    <geom type="capsule" size="0.008" fromto="0 0 0.03 0 0 0.11"/>
                    <geom name="arm_b_tip" type="sphere" size="0.015" pos="0 0 0.11" contype="2" conaffinity="1"
                          condim="3" friction="0.3 0.005 0.0001" solref="0.01 1" solimp="0 0.9 0.005"/>
                    <site name="arm_b_tcp" pos="0 0 0.11" size="0.012"/>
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
    <motor name="arm_a_m1" joint="arm_a_shoulder_pan"/>
    <motor name="arm_a_m2" joint="arm_a_shoulder_lift"/>
    <motor name="arm_a_m3" joint="arm_a_elbow"/>
    <motor name="arm_a_m4" joint="arm_a_wrist_1"/>
    <motor name="arm_a_m5" joint="arm_a_wrist_2"/>
    <motor name="arm_a_m6" joint="arm_a_wrist_3"/>
    <motor name="arm_b_m1" joint="arm_b_shoulder_pan"/>
    <motor name="arm_b_m2" joint="arm_b_shoulder_lift"/>
    <motor name="arm_b_m3" joint="arm_b_elbow"/>
    <motor name="arm_b_m4" joint="arm_b_wrist_1"/>
    <motor name="arm_b_m5" joint="arm_b_wrist_2"/>
    <motor name="arm_b_m6" joint="arm_b_wrist_3"/>
  </actuator>
  <sensor>
    <force name="arm_a_ft_force" site="arm_a_ft"/>
    <torque name="arm_a_ft_torque" site="arm_a_ft"/>
    <force name="arm_b_ft_force" site="arm_b_ft"/>
    <torque name="arm_b_ft_torque" site="arm_b_ft"/>
  </sensor>
</mujoco>
