<!--
  OpenManipulator-X (ROBOTIS), one arm, built from primitive geometry.

  Kinematics, masses and centres of mass follow the published ROBOTIS description (see
  DESIGN.md section 3). Every body carries an explicit <inertial>, so the visual/collision
  primitives below carry no mass of their own.

  Joint5 is the gripper motor shaft (rad). The two fingers slide along the local y axis and are
  coupled to it by joint equalities (rack and pinion, 0.015 m per rad), so that all five joints are
  measured and driven in the same units (rad, Nm) as on the real robot.

  Actuators: Dynamixel XM430-W350, stall torque 4.1 Nm at 12 V, gear ratio 353.5:1. The rotor's
  reflected inertia is given through `armature` (J_rotor * N^2, about 4e-3 kg m^2) and its viscous
  loss through `damping`; both are part of the robot model that the observers know.
-->
<mujoco model="omx_arm">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="omx">
      <joint armature="0.004" damping="0.02"/>
      <geom contype="2" conaffinity="0" group="1" density="0" condim="3" friction="0.3 0.005 0.0001"/>
      <motor ctrllimited="true" ctrlrange="-4.1 4.1"/>
      <default class="omx_visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="finger">
        <joint type="slide" axis="0 1 0" armature="0.0" damping="0.5"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="omx_white" rgba="0.85 0.85 0.88 1"/>
    <material name="omx_dark" rgba="0.15 0.15 0.17 1"/>
    <material name="omx_tip" rgba="0.9 0.4 0.1 1"/>
  </asset>

  <worldbody>
    <!-- link1: base plate with the Joint1 servo; fixed to wherever the arm is attached. -->
    <body name="link1" childclass="omx">
      <inertial pos="0.0003 0 -0.0001" mass="0.0791" diaginertia="1.3e-4 1.3e-4 1.0e-4"/>
      <geom class="omx_visual" type="box" pos="0.012 0 0.0085" size="0.04 0.035 0.0085" material="omx_dark"/>

      <!-- link2: the yaw turret carrying the Joint2 servo. -->
      <body name="link2" pos="0.012 0 0.017">
        <joint name="joint1" axis="0 0 1" range="-3.14159 3.14159"/>
        <inertial pos="-0.0003 0.0005 0.0474" mass="0.0984" diaginertia="3.45e-5 3.27e-5 1.89e-5"/>
        <geom class="omx_visual" type="cylinder" pos="0 0 0.025" size="0.016 0.025" material="omx_dark"/>
        <geom class="omx_visual" type="box" pos="0 0 0.055" size="0.014 0.024 0.012" material="omx_white"/>

        <!-- link3: upper arm (0.1302 m, tilted 10.62 deg forward). -->
        <body name="link3" pos="0 0 0.0595">
          <joint name="joint2" axis="0 1 0" range="-1.5 1.5"/>
          <inertial pos="0.0103 0.0004 0.1017" mass="0.1385" diaginertia="3.31e-4 3.43e-4 6.03e-5"/>
          <geom type="capsule" fromto="0 0 0 0.024 0 0.128" size="0.015" material="omx_white"/>

          <!-- link4: forearm. -->
          <body name="link4" pos="0.024 0 0.128">
            <joint name="joint3" axis="0 1 0" range="-1.5 1.4"/>
            <inertial pos="0.0909 0.0004 0.0002" mass="0.1327" diaginertia="3.07e-5 2.42e-4 2.52e-4"/>
            <geom type="capsule" fromto="0 0 0 0.124 0 0" size="0.015" material="omx_white"/>

            <!-- link5: wrist servo and gripper palm; the end effector lies 0.126 m from Joint4. -->
            <body name="link5" pos="0.124 0 0">
              <joint name="joint4" axis="0 1 0" range="-1.7 1.97"/>
              <inertial pos="0.0442 0 0.0089" mass="0.1433" diaginertia="8.09e-5 7.60e-5 9.31e-5"/>
              <geom type="box" pos="0.04 0 0.008" size="0.03 0.022 0.018" material="omx_dark"/>
              <geom class="omx_visual" type="box" pos="0.076 0 0" size="0.006 0.03 0.012" material="omx_white"/>
              <site name="ee" pos="0.126 0 0" size="0.005" rgba="1 0.3 0 1" group="3"/>
              <!-- Where a held tool's grip point sits, between the fingers (tools attach here). -->
              <site name="grip" pos="0.102 0 0" size="0.004" rgba="0.2 0.8 0.2 1" group="3"/>
              <geom name="tip" type="sphere" pos="0.126 0 0" size="0.008" material="omx_tip"/>

              <!-- Joint5: the gripper servo's shaft; its small body carries the pinion. -->
              <body name="gripper_pinion" pos="0.07 0 0">
                <joint name="joint5" axis="1 0 0" range="-0.667 1.267"/>
                <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
              </body>
              <body name="finger_l" pos="0.0817 0.021 0">
                <joint name="finger_l" class="finger" range="-0.010 0.019"/>
                <inertial pos="0.02 0 0" mass="0.032" diaginertia="4e-6 4e-6 2e-6"/>
                <geom class="omx_visual" type="box" pos="0.02 0.003 0" size="0.022 0.003 0.010" material="omx_dark"/>
              </body>
              <body name="finger_r" pos="0.0817 -0.021 0">
                <joint name="finger_r" class="finger" axis="0 -1 0" range="-0.010 0.019"/>
                <inertial pos="0.02 0 0" mass="0.032" diaginertia="4e-6 4e-6 2e-6"/>
                <geom class="omx_visual" type="box" pos="0.02 -0.003 0" size="0.022 0.003 0.010" material="omx_dark"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint joint1="finger_l" joint2="joint5" polycoef="0 0.015 0 0 0" solref="0.004 1"/>
    <joint joint1="finger_r" joint2="joint5" polycoef="0 0.015 0 0 0" solref="0.004 1"/>
  </equality>

  <actuator>
    <motor name="joint1" joint="joint1" class="omx"/>
    <motor name="joint2" joint="joint2" class="omx"/>
    <motor name="joint3" joint="joint3" class="omx"/>
    <motor name="joint4" joint="joint4" class="omx"/>
    <motor name="joint5" joint="joint5" class="omx"/>
  </actuator>
</mujoco>
