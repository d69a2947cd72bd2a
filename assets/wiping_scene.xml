<!--
  The wiping task: the follower wipes a whiteboard that lies flat on the table in front of it; the
  leader stands beside it in free space, where the operator's hand moves it.

  Why this pose (bimode_edu/whiteboard.py holds the numbers; tests/test_whiteboard.py checks them):
  the board's surface is z = 12 mm and its centre 0.20 m in front of the follower's base. The
  stroke is an arc of radius 0.19 m about Joint1's axis, swept by Joint1 (about +-0.45 rad) with
  the gripper pointing straight down: Joint2-4 keep one posture along the whole arc (about 0.37,
  -0.15, 1.35 rad, every joint at least 0.5 rad inside its limits). A vertical tool puts the press
  on Joint2 and Joint3 (lever arms 0.19 and 0.12 m) and none on Joint4, and gravity plus the firmest
  press stays under 40 % of the 4.1 Nm stall torque. The 24 x 36 cm board holds the swept band.

  The follower holds the cleaner: robot.load_model attaches cleaner.xml at the site follower/grip,
  as the <custom> entry below asks. Arms and pad collide with the environment only.
-->
<mujoco model="omx_wiping">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>
  <size memory="4M"/>

  <custom>
    <text name="mount:cleaner.xml" data="follower/grip"/>
  </custom>

  <asset>
    <model name="omx" file="omx_arm.xml"/>
    <material name="floor" rgba="0.55 0.6 0.65 1"/>
    <material name="board" rgba="0.97 0.97 0.95 1"/>
    <material name="board_frame" rgba="0.7 0.72 0.75 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.01" material="floor" contype="0" conaffinity="2"/>

    <frame name="leader_mount" pos="0 0.42 0">
      <attach model="omx" body="link1" prefix="leader/"/>
    </frame>
    <frame name="follower_mount" pos="0 0 0">
      <attach model="omx" body="link1" prefix="follower/"/>
    </frame>

    <!-- The whiteboard: melamine on a 12 mm slab, lying on the table; friction 0.3 with the felt
         (Coulomb friction on the pad is applied by bimode_edu.whiteboard; the contact is condim 1). -->
    <body name="whiteboard" pos="0.2 0 0.006">
      <geom name="board" type="box" size="0.12 0.18 0.006" material="board"
            contype="0" conaffinity="2" condim="1" friction="0.3 0.005 0.0001" solref="0.005 1"/>
      <geom name="board_frame_near" type="box" pos="-0.124 0 0.001" size="0.004 0.184 0.007"
            material="board_frame" contype="0" conaffinity="0" group="2"/>
      <geom name="board_frame_far" type="box" pos="0.124 0 0.001" size="0.004 0.184 0.007"
            material="board_frame" contype="0" conaffinity="0" group="2"/>
      <geom name="board_frame_left" type="box" pos="0 0.184 0.001" size="0.12 0.004 0.007"
            material="board_frame" contype="0" conaffinity="0" group="2"/>
      <geom name="board_frame_right" type="box" pos="0 -0.184 0.001" size="0.12 0.004 0.007"
            material="board_frame" contype="0" conaffinity="0" group="2"/>
      <site name="board_surface" pos="0 0 0.006" size="0.003" group="3"/>
    </body>
  </worldbody>
</mujoco>
