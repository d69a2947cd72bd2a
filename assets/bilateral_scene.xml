<!--
  Bilateral teleoperation scene: a leader OpenManipulator-X in free space (the operator's side)
  and a follower beside it that can touch a fixed block (the environment).
  Both arms are the same asset, attached twice with name prefixes "leader/" and "follower/".
  Arms collide only with the environment (contype 2 / conaffinity 2), never with each other.
-->
<mujoco model="omx_bilateral">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>
  <size memory="2M"/>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <model name="omx" file="omx_arm.xml"/>
    <material name="floor" rgba="0.55 0.6 0.65 1"/>
    <material name="block" rgba="0.3 0.45 0.75 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="floor" contype="0" conaffinity="2"/>

    <frame name="leader_mount" pos="0 0.35 0">
      <attach model="omx" body="link1" prefix="leader/"/>
    </frame>
    <frame name="follower_mount" pos="0 0 0">
      <attach model="omx" body="link1" prefix="follower/"/>
    </frame>

    <!-- The follower's obstacle: a fixed block whose top face lies below the reachable tip. -->
    <body name="block" pos="0.25 0 0.04">
      <geom name="block" type="box" size="0.05 0.08 0.04" material="block"
            contype="0" conaffinity="2" friction="0.3 0.005 0.0001" solref="0.005 1"/>
    </body>
  </worldbody>
</mujoco>
