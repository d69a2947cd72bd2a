"""A simple model of the operator's hand on the leader: an impedance to a moving target plus a push.

The hand is physical: it acts on the leader through ``qfrc_applied`` from the leader's true state,
as a person's arm would, and never touches the follower. Joint space, per joint i:

    tau_hand_i = K_i (q_target_i(t) - q_i) - B_i dq_i  +  [J_tip(q)^T F_push(t)]_i

with F_push a force (N) on the leader's end effector, straight down, that switches on at
``push_start`` with a 50 ms ramp (a person leaning on the handle).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .robot import N_JOINTS

#: Hand stiffness (Nm/rad) and damping (Nm s/rad) per joint: a relaxed human grip on a small arm.
HAND_STIFFNESS = np.array([3.0, 10.0, 10.0, 3.0, 1.0])
HAND_DAMPING = np.array([0.3, 0.6, 0.6, 0.15, 0.05])


@dataclass
class ImpedanceHand:
    """Callable ``hand(sim, tick) -> (n_envs, 5)`` Nm on the leader joints (see module docstring).

    ``target`` is (T, n_envs, 5) or (T, 5) rad, one row per tick; past its end the last row holds.
    """

    target: np.ndarray
    stiffness: np.ndarray = field(default_factory=lambda: HAND_STIFFNESS.copy())
    damping: np.ndarray = field(default_factory=lambda: HAND_DAMPING.copy())
    push: float = 0.0  # N, downward on the leader's tip
    push_start: float = 0.0  # s
    push_ramp: float = 0.05  # s

    def __post_init__(self) -> None:
        self.target = np.asarray(self.target, dtype=float)
        if self.target.ndim == 2:
            self.target = self.target[:, None, :]
        if self.target.ndim != 3 or self.target.shape[-1] != N_JOINTS:
            raise ValueError(f"target has shape {self.target.shape}: expected (T, [n_envs,] 5)")
        if not np.isfinite(self.target).all():
            raise ValueError("hand target contains NaN or inf")
        for name in ("stiffness", "damping"):
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (N_JOINTS,))
            if (value < 0).any() or not np.isfinite(value).all():
                raise ValueError(f"hand {name} = {value.tolist()}: expected finite values >= 0")
            setattr(self, name, value.copy())
        if not np.isfinite(self.push):
            raise ValueError(f"push = {self.push!r} N: expected a finite force")
        self._jacp = None

    def __call__(self, sim, tick: int) -> np.ndarray:
        row = self.target[min(tick, len(self.target) - 1)]
        q, dq = sim.theta_true[:, 0], sim.qvel_true[:, 0]
        torque = self.stiffness * (row - q) - self.damping * dq
        t = tick * sim.config.dt
        if self.push != 0.0 and t >= self.push_start:
            scale = min(1.0, (t - self.push_start) / self.push_ramp) if self.push_ramp > 0 else 1.0
            torque += self._tip_push(sim, scale * self.push)
        return torque

    def _tip_push(self, sim, force: float) -> np.ndarray:
        """J^T (0, 0, -force) at each leader's end-effector site (n_envs, 5) Nm."""
        if self._jacp is None:
            self._jacp = np.zeros((3, sim.model.nv))
        site, dofs = sim.index.ee_site[0], sim.index.dof[0]
        out = np.empty((sim.n_envs, N_JOINTS))
        for e, data in enumerate(sim.datas):
            mujoco.mj_jacSite(sim.model, data, self._jacp, None, site)
            out[e] = -force * self._jacp[2, dofs]
        return out
