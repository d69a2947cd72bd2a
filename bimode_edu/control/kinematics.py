"""Forward and inverse kinematics of one arm's end effector, on the MuJoCo model itself."""

from __future__ import annotations

import mujoco
import numpy as np

from ..runtime.repeatable import matmul, norm, solve
from .robot import N_JOINTS, ArmIndex, joint_limits, set_arm_pose


def tip_position(model: mujoco.MjModel, index: ArmIndex, q: np.ndarray, arm: int = 1) -> np.ndarray:
    """World position (m) of an arm's end-effector site at joint angles ``q`` (2, 5) rad."""
    data = mujoco.MjData(model)
    set_arm_pose(model, data, index, q)
    return data.site_xpos[index.ee_site[arm]].copy()


def solve_ik(
    model: mujoco.MjModel,
    index: ArmIndex,
    target: np.ndarray,
    q_init: np.ndarray,
    arm: int = 1,
    pitch: float | None = None,
    tol: float = 1e-6,
    max_iter: int = 200,
    site: int | None = None,
) -> np.ndarray:
    """Joint angles (5,) rad that put an arm's end effector (or ``site``) at ``target`` (3,) m.

    Damped least squares over Joint1..Joint4 (Joint5, the gripper, is kept). ``pitch`` (rad), if
    given, also fixes the tool's pitch q2 + q3 + q4 (e.g. to hold a cleaner flat on a board).
    Raises ``ValueError`` when the target is out of reach within the joint limits.
    """
    target = np.asarray(target, dtype=float)
    data = mujoco.MjData(model)
    q_both = np.zeros((2, N_JOINTS))
    q_both[arm] = np.asarray(q_init, dtype=float)
    limits = joint_limits(model, index)[arm]
    dofs = index.dof[arm, :4]
    site = index.ee_site[arm] if site is None else site
    jacp = np.zeros((3, model.nv))
    for _ in range(max_iter):
        set_arm_pose(model, data, index, q_both)
        err = target - data.site_xpos[site]
        mujoco.mj_jacSite(model, data, jacp, None, site)
        jac = jacp[:, dofs]
        if pitch is not None:
            err = np.append(err, pitch - q_both[arm, 1:4].sum())
            jac = np.vstack([jac, [0.0, 1.0, 1.0, 1.0]])
        if norm(err) < tol:
            return q_both[arm].copy()
        # Not np.linalg: LAPACK's kernels round per CPU, and every demonstration starts here.
        step = matmul(jac.T, solve(matmul(jac, jac.T) + 1e-6 * np.eye(len(err)), err))
        q_both[arm, :4] = np.clip(q_both[arm, :4] + step, limits[:4, 0], limits[:4, 1])
    raise ValueError(
        f"target {np.round(target, 4).tolist()} m (pitch {pitch}) is out of reach within the "
        f"joint limits: residual {norm(err):.2e} after {max_iter} iterations"
    )
