<!--
  A small whiteboard cleaner, held by the follower's gripper (rigidly: it is welded to link5).

  Its frame is the gripper's "grip" site: x along the tool (away from the wrist), y across the
  fingers, z in the arm's plane. robot.load_model attaches this file at follower/grip for the
  scenes that ask for it (MJCF's <attach> cannot reach inside an arm that is itself attached).

  The handle (visual) sits between the fingers; the felt pad is the only collision geom. With the
  gripper pointing straight down, the pad lies flat: 4 cm wide across the sweep, 7 cm long along
  the arm's radius, its face 4.6 cm beyond the grip point. Masses: handle 30 g, pad 10 g.
-->
<mujoco model="cleaner">
  <compiler angle="radian"/>
  <asset>
    <material name="cleaner_handle" rgba="0.15 0.35 0.75 1"/>
    <material name="cleaner_felt" rgba="0.35 0.35 0.38 1"/>
  </asset>
  <worldbody>
    <body name="cleaner">
      <geom name="handle" type="box" pos="0.014 0 0" size="0.022 0.014 0.03" mass="0.03"
            material="cleaner_handle" contype="0" conaffinity="0" group="2"/>
      <!-- Felt on melamine: mu = 0.3, applied by bimode_edu.whiteboard (the contact itself is
           frictionless, condim 1: see there why); solref 5 ms (5 timesteps): a firm contact. -->
      <geom name="pad" type="box" pos="0.042 0 0" size="0.004 0.02 0.035" mass="0.01"
            material="cleaner_felt" contype="2" conaffinity="0" group="1" condim="1"
            friction="0.3 0.005 0.0001" solref="0.005 1"/>
      <!-- Centre of the pad's face: the point the wiping poses put on the board. -->
      <site name="pad" pos="0.046 0 0" size="0.004" rgba="1 0.3 0 1" group="3"/>
    </body>
  </worldbody>
</mujoco>
