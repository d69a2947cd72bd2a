"""What a training step shows the policy beyond the recorded samples: the radius shift.

Every demonstration is wiped at its own radius (the operator's draw, ``demonstrator.RADIUS_SD``),
so its Joint2-4 posture tells which demonstration a state came from, and with four per condition,
its press and pace: a policy can look them up from where it is rather than read its command. In
closed loop such a policy drifts to the posture of a remembered demonstration and copies that
demonstration's press. A radius shift moves the follower's state and the leader's chunk of a
training sample together along the posture's radius direction (dq/dr, rad/m), as if the same
trial had been wiped a few millimetres further out or in: the posture then no longer names the
demonstration, while the leader still tracks the follower as it did.
"""

from __future__ import annotations

import numpy as np
import torch

from ..control.robot import N_JOINTS
from ..task.whiteboard import STROKE_RADIUS, wiping_pose
from .dataset import Normalizer


def radius_direction(radius: float = STROKE_RADIUS, step: float = 1e-3) -> np.ndarray:
    """(5,) rad/m: how the joint angles of the wiping posture (pad on the board, tool vertical)
    change per metre of radius, by central difference."""
    return (wiping_pose(0.0, radius + step) - wiping_pose(0.0, radius - step)) / (2 * step)


class RadiusShift:
    """Shifts a batch's follower angles (state) and leader angles (actions) by the posture
    change of a radius offset drawn per sample from N(0, ``std``^2) m, in normalised units."""

    def __init__(self, normalizer: Normalizer, std: float) -> None:
        d = radius_direction()
        self.std = float(std)
        self.state = torch.zeros(3 * N_JOINTS)
        self.action = torch.zeros(3 * N_JOINTS)
        self.state[:N_JOINTS] = torch.as_tensor(d / normalizer.state_std[:N_JOINTS])
        self.action[:N_JOINTS] = torch.as_tensor(d / normalizer.action_std[:N_JOINTS])

    def __call__(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``batch`` (state (B, 15), actions (B, k, 15), ...) shifted; drawn from torch's global
        generator (seeded by the training run and restored on resume)."""
        state = batch["state"]
        delta = self.std * torch.randn(state.shape[0], 1, device=state.device)  # (B, 1) m
        dev = state.device
        return {
            **batch,
            "state": state + delta * self.state.to(dev),
            "actions": batch["actions"] + delta[:, :, None] * self.action.to(dev),
        }
