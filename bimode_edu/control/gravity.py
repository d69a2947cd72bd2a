"""The gravity model the reaction force observer subtracts, identified from the MuJoCo model.

A real bilateral system compensates gravity with a model of the arm, not with a force sensor.
Ours is the arm's gravity *regressor*: for a base-yaw joint followed by parallel horizontal pitch
joints (the OpenManipulator-X), the holding torque of every joint is an exact linear combination
of ``cos`` and ``sin`` of the cumulative pitch angles

    G_i(q) = sum_{j >= i} ( A_j cos(phi_j) + B_j sin(phi_j) ),   phi_j = q_2 + ... + q_j,

with constant coefficients (masses times centre-of-mass offsets). We identify the coefficients
by least squares from MuJoCo's own inverse dynamics at random poses, exactly as one identifies
base inertial parameters on hardware, and check that the fit is exact (residual < 1e-9 Nm).
Evaluating the regressor is a few vectorised numpy operations per 1 kHz tick for all arms at once.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..runtime.repeatable import lstsq, matmul
from .robot import N_JOINTS, ArmIndex, joint_limits, set_arm_pose

#: Which of the five joints are the parallel pitch joints whose angles add up (Joint2..Joint4).
PITCH_JOINTS = (1, 2, 3)
_FIT_TOLERANCE = 1e-9  # Nm: the regressor is exact, so anything larger means a different robot


class GravityModel:
    """Holding torque ``G(q)`` (Nm) of both arms at encoder angles ``q`` (..., 2, 5) rad."""

    def __init__(self, weights: np.ndarray) -> None:
        n_pitch = len(PITCH_JOINTS)
        # (5, 2P): maps joint angles to [phi_1..phi_P, phi_1..phi_P]; the -pi/2 turns cos into sin.
        cum = np.zeros((N_JOINTS, n_pitch))
        for col in range(n_pitch):
            cum[list(PITCH_JOINTS[: col + 1]), col] = 1.0
        self._angle_map = np.concatenate([cum, cum], axis=1)
        self._phase = np.concatenate([np.zeros(n_pitch), np.full(n_pitch, -np.pi / 2)])
        self.weights = np.asarray(
            weights, dtype=float
        )  # (2, 2P, 5): per arm, basis -> joint torque

    @classmethod
    def identify(
        cls, model: mujoco.MjModel, index: ArmIndex, n_poses: int = 64, seed: int = 0
    ) -> GravityModel:
        """Fit the regressor to ``qfrc_bias`` at rest over random poses within the joint limits."""
        rng = np.random.default_rng(seed)
        limits = joint_limits(model, index)  # (2, 5, 2)
        data = mujoco.MjData(model)
        poses = rng.uniform(limits[..., 0], limits[..., 1], size=(n_poses, 2, N_JOINTS))
        torques = np.empty_like(poses)
        for k, q in enumerate(poses):
            set_arm_pose(model, data, index, q)  # at rest: qfrc_bias is gravity alone
            torques[k] = data.qfrc_bias[index.dof]
        probe = cls(np.zeros((2, 2 * len(PITCH_JOINTS), N_JOINTS)))
        basis = probe.basis(poses)  # (K, 2, 2P)
        # Not np.linalg.lstsq: LAPACK rounds per CPU, and these weights enter every RFOB tick.
        weights = np.stack([lstsq(basis[:, a], torques[:, a]) for a in range(2)])
        fitted = cls(weights)
        residual = np.abs(fitted(poses) - torques).max()
        if residual > _FIT_TOLERANCE:
            raise ValueError(
                f"gravity regressor does not fit this model (max residual {residual:.2e} Nm > "
                f"{_FIT_TOLERANCE:.0e} Nm): the arm is not a vertical yaw joint followed by "
                "parallel horizontal pitch joints"
            )
        return fitted

    def basis(self, q: np.ndarray) -> np.ndarray:
        """Regressor features [cos(phi), sin(phi)], shaped (..., 2, 2P)."""
        return np.cos(matmul(q, self._angle_map) + self._phase)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Holding torque (Nm), shaped like ``q`` (..., 2, 5)."""
        return matmul(self.basis(q)[..., None, :], self.weights)[..., 0, :]

    def evaluator(self, n_envs: int) -> GravityEvaluator:
        """A preallocated evaluator for the 1 kHz loop (two small matrix products)."""
        return GravityEvaluator(self, n_envs)


class GravityEvaluator:
    """``G(q)`` for (n_envs, 2, 5) arrays into a reused buffer: the hot-path form of the model."""

    def __init__(self, model: GravityModel, n_envs: int) -> None:
        n_basis = model._angle_map.shape[1]
        # Both arms side by side: (10, 2B) angle map and (2B, 10) block-diagonal weights.
        self._angles = np.zeros((2 * N_JOINTS, 2 * n_basis))
        self._weights = np.zeros((2 * n_basis, 2 * N_JOINTS))
        for a in range(2):
            rows, cols = (
                slice(a * N_JOINTS, (a + 1) * N_JOINTS),
                slice(a * n_basis, (a + 1) * n_basis),
            )
            self._angles[rows, cols] = model._angle_map
            self._weights[cols, rows] = model.weights[a]
        self._phase = np.tile(model._phase, 2)
        self._feat = np.zeros((n_envs, 2 * n_basis))
        self.out = np.zeros((n_envs, 2, N_JOINTS))
        self._out_flat = self.out.reshape(n_envs, 2 * N_JOINTS)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Holding torque (Nm) at ``q`` (n_envs, 2, 5); the returned buffer is reused next call."""
        # einsum rather than BLAS: the same result for an environment at any batch size.
        np.einsum("ik,kj->ij", q.reshape(len(q), -1), self._angles, out=self._feat)
        self._feat += self._phase
        np.cos(self._feat, out=self._feat)
        np.einsum("ik,kj->ij", self._feat, self._weights, out=self._out_flat)
        return self.out
