"""One record of a trial, a demonstration and a rollout alike: its time and both arms' recorded
states, with named views, so that nothing outside this module indexes a column by number.

A recorded state is (T, 15): angle (rad), velocity (rad/s) and reaction torque (Nm) of
Joint1..Joint5, in that order: what the encoders and the observers of a real arm give. Arm 0 is
the leader (the operator's arm, or the policy's reference in a rollout), arm 1 the follower.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from .columns import ANGLE, FOLLOWER, JOINT1, LEADER, PRESS, TORQUE, VELOCITY

__all__ = ["ANGLE", "FOLLOWER", "JOINT1", "LEADER", "PRESS", "TORQUE", "VELOCITY", "Trial"]


class Trial:
    """Named views of one trial. A subclass has ``time`` (T,) s, ``y_temp`` and ``y_phys``, and
    ``state(arm)``: that arm's recorded state (T, 15). (A simulated trial's own (T, 2, 5) arrays
    keep their names, ``theta``, ``velocity``, ``tau``; these views are plural.)"""

    time: np.ndarray
    y_temp: float
    y_phys: float

    def state(self, arm: int) -> np.ndarray:
        raise NotImplementedError

    @property
    def labels(self) -> tuple[float, float]:
        """The directives (y_temp, y_phys) of the trial."""
        return self.y_temp, self.y_phys

    def angles(self, arm: int = FOLLOWER) -> np.ndarray:
        """(T, 5) rad: the encoder angles of one arm (the follower by default)."""
        return self.state(arm)[:, ANGLE]

    def velocities(self, arm: int = FOLLOWER) -> np.ndarray:
        """(T, 5) rad/s: the observer velocities of one arm."""
        return self.state(arm)[:, VELOCITY]

    def torques(self, arm: int = FOLLOWER) -> np.ndarray:
        """(T, 5) Nm: the reaction torques (RFOB) of one arm."""
        return self.state(arm)[:, TORQUE]

    @property
    def joint1(self) -> np.ndarray:
        """(T,) rad: the follower's Joint1, whose sweep the strokes are."""
        return self.angles(FOLLOWER)[:, JOINT1]

    @property
    def press_torques(self) -> np.ndarray:
        """(T, 2) Nm: the follower's Joint2 and Joint3 reaction torques, its press on the board."""
        return self.torques(FOLLOWER)[:, PRESS]

    def strokes(self, n_max: int | None = None):
        """The strokes the detector finds in the follower's Joint1
        (:func:`~bimode_edu.task.metrics.detect_strokes`)."""
        from .metrics import detect_strokes

        return detect_strokes(self.time, self.joint1, n_max=n_max)

    @cached_property
    def features(self) -> dict[str, float]:
        """Stroke count and the paper's two features of this trial: ``strokes``, ``temporal``
        (s per stroke), ``physical`` (Nm) (:func:`~bimode_edu.task.metrics.state_features`)."""
        from .metrics import state_features

        return state_features(self.time, self.state(FOLLOWER))
