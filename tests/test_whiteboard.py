"""The wiping scene: where the board is and why, the held cleaner, friction, and the ink."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bimode_edu.control.robot import TORQUE_LIMIT, ArmIndex, joint_limits, load_model, set_arm_pose
from bimode_edu.task.demonstrator import FORCE_STRONG
from bimode_edu.task.whiteboard import (
    INK_HALF_ANGLE,
    SCENE,
    STROKE_AMPLITUDE,
    STROKE_RADIUS,
    TOOL_PITCH,
    BoardContact,
    Ink,
    TaskGeometry,
    ink_layout,
    pad_normal_force,
    wiping_pose,
)


@pytest.fixture(scope="module")
def scene():
    model = load_model(SCENE)
    return model, ArmIndex.of(model), TaskGeometry.of(model)


def test_cleaner_is_held_by_the_follower_only(scene):
    model, _, geom = scene
    cleaner = model.body("follower/cleaner")
    assert model.body(int(cleaner.parentid[0])).name == "follower/link5"  # welded to the gripper
    assert model.body_mass[cleaner.id] == pytest.approx(0.04)  # kg
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "leader/cleaner") == -1
    assert geom.cleaner_geoms == (geom.pad_geom,)


def test_pad_lies_flat_on_the_board_along_the_whole_stroke(scene):
    model, index, geom = scene
    data = mujoco.MjData(model)
    limits = joint_limits(model, index)[1]
    for j1 in np.linspace(-1.2 * STROKE_AMPLITUDE, 1.2 * STROKE_AMPLITUDE, 7):
        q = wiping_pose(j1)
        set_arm_pose(model, data, index, np.stack([q, q]))
        pad = data.site_xpos[geom.pad_site]
        assert pad[2] == pytest.approx(geom.surface_z, abs=1e-6)
        assert np.hypot(*(pad[:2] - geom.axis)) == pytest.approx(STROKE_RADIUS, abs=1e-6)
        # The gripper points straight down, so the pad's face normal is vertical.
        normal = data.geom_xmat[geom.pad_geom].reshape(3, 3)[:, 0]
        assert normal @ [0, 0, -1] == pytest.approx(1.0, abs=1e-6)
        assert q[1:4].sum() == pytest.approx(TOOL_PITCH, abs=1e-6)
        # Inside the board and well inside every joint limit.
        assert np.all(np.abs(pad[:2] - geom.board_center[:2]) < geom.board_half - 0.02)
        margin = np.minimum(q - limits[:, 0], limits[:, 1] - q)
        assert margin[1:4].min() > 0.5


def test_press_loads_joint2_and_joint3_not_joint4_within_the_torque_limit(scene):
    model, index, geom = scene
    data = mujoco.MjData(model)
    q = wiping_pose(0.0)
    set_arm_pose(model, data, index, np.stack([q, q]))
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, geom.pad_site)
    per_newton = -jac[2, index.dof[1]]  # reaction torque per N pressed down (Nm/N)
    assert per_newton[1] > 0.15 and per_newton[2] > 0.1
    assert abs(per_newton[3]) < 1e-3  # vertical tool: the wrist carries no press
    gravity = np.abs(data.qfrc_bias[index.dof[1]])
    assert np.all(gravity + FORCE_STRONG * np.abs(per_newton) < 0.4 * TORQUE_LIMIT)


def test_ink_lies_in_the_swept_band(scene):
    _, _, geom = scene
    dots = ink_layout(geom)
    assert len(dots) > 100
    x, y = (dots[:, :2] - geom.axis).T
    r, a = np.hypot(x, y), np.arctan2(y, x)
    assert np.all(np.abs(r - STROKE_RADIUS) < geom.pad_half_length - 0.005)
    assert np.all(np.abs(a) <= INK_HALF_ANGLE + 1e-9)
    assert np.allclose(dots[:, 2], geom.surface_z)
    assert np.array_equal(dots, ink_layout(geom)), "the board's content is fixed"


def test_ink_is_wiped_only_under_the_pad(scene):
    model, index, geom = scene
    data = mujoco.MjData(model)
    q = wiping_pose(-INK_HALF_ANGLE)
    set_arm_pose(model, data, index, np.stack([q, q]))
    ink = Ink(geom, n_envs=2)
    ink.wipe([1], [None, data])
    assert ink.fraction_wiped[0] == 0.0
    assert 0.0 < ink.fraction_wiped[1] < 0.3
    local = (ink.dots - data.geom_xpos[geom.pad_geom]) @ data.geom_xmat[geom.pad_geom].reshape(3, 3)
    inside = (np.abs(local[:, 1]) <= geom.pad_half_width) & (
        np.abs(local[:, 2]) <= geom.pad_half_length
    )
    assert np.array_equal(~ink.remaining[1], inside)


def _slide(model, index, geom, friction_by_mujoco: bool, steps: int = 1500) -> np.ndarray:
    """Press the pad on the board with 2 N and sweep Joint1 (torque control, no bilateral loop)."""
    from bimode_edu.control.sim import BilateralSim

    sim = BilateralSim(scene=SCENE)
    m, d = sim.model, sim.datas[0]
    if friction_by_mujoco:
        m.geom_condim[[geom.pad_geom, geom.board_geom]] = 3
    board = BoardContact(sim, ink=False)
    q = wiping_pose(-0.3)
    set_arm_pose(m, d, sim.index, np.stack([q, q]))
    jac = np.zeros((3, m.nv))
    dofs = sim.index.dof[1]
    normal = []
    for k in range(steps):
        mujoco.mj_jacSite(m, d, jac, None, geom.pad_site)
        tau = d.qfrc_bias[dofs] - 2.0 * jac[2, dofs]
        tau[0] += 0.5 * ((0.4 if k > 300 else 0.0) - d.qvel[dofs[0]])
        tau[1:] += 5.0 * (q[1:] - d.qpos[sim.index.qpos[1, 1:]]) - 0.5 * d.qvel[dofs[1:]]
        d.ctrl[sim.index.actuator[1]] = tau
        mujoco.mj_step(m, d)
        if not friction_by_mujoco:
            board.update(sim, k)
        normal.append(pad_normal_force(d, geom))
    return np.array(normal[500:])


def test_mujoco_friction_makes_a_sliding_pad_hop_ours_does_not(scene):
    """Why the pad's friction is applied by BoardContact (see its docstring): with MuJoCo's own
    friction (condim 3) the sliding pad loses contact on a large share of ticks. If this starts
    failing because MuJoCo no longer does that, the native friction can come back."""
    model, index, geom = scene
    native = _slide(model, index, geom, friction_by_mujoco=True)
    ours = _slide(model, index, geom, friction_by_mujoco=False)
    assert np.mean(native > 0.02) < 0.8
    assert np.mean(ours > 0.02) == 1.0
    assert np.mean(ours) == pytest.approx(2.0, rel=0.05)


def test_friction_opposes_the_slip_with_mu(scene):
    from bimode_edu.control.sim import BilateralSim

    sim = BilateralSim(scene=SCENE)
    board = BoardContact(sim, ink=False)
    assert board.mu == pytest.approx(0.3)
    m, d = sim.model, sim.datas[0]
    q = wiping_pose(0.0)
    set_arm_pose(m, d, sim.index, np.stack([q, q]))
    d.qvel[sim.index.dof[1, 0]] = 0.5  # rad/s about Joint1: the pad slides along +y
    d.qpos[sim.index.qpos[1, 1]] += 0.002  # a little into the board
    mujoco.mj_forward(m, d)
    board.update(sim)
    n = board.normal[0]
    assert n > 0
    f = board.friction[0]
    assert f[1] < 0 and abs(f[0]) < 1e-3 * abs(f[1])
    assert np.linalg.norm(f) == pytest.approx(0.3 * n, rel=0.02)  # 0.1 m/s >> v_eps
