"""The columns of a recorded state, named once: the arms of a (T, 2, 5) array, the channels of
a (T, 15) state, and the joints the paper's features read (:mod:`~bimode_edu.task.record` gives
the views; :mod:`~bimode_edu.task.metrics` the features)."""

from __future__ import annotations

#: The two arms, as indexed in (T, 2, 5) arrays and in ``Trial.state``.
LEADER, FOLLOWER = 0, 1
#: The three channels of a recorded state (T, 15), five joints each: rad, rad/s, Nm.
ANGLE, VELOCITY, TORQUE = slice(0, 5), slice(5, 10), slice(10, 15)
#: The joint a stroke sweeps (the base yaw), and the pitch joints that press the pad down: the
#: paper's features read the follower's Joint1 angle and its Joint2/Joint3 torques.
JOINT1, PRESS = 0, slice(1, 3)
