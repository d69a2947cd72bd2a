"""The bilateral pair: tracking, action-reaction, RFOB vs truth, gravity, limits, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bimode_edu.control import teleop
from bimode_edu.control.bilateral import BilateralConfig
from bimode_edu.control.gravity import GravityModel
from bimode_edu.control.hand import ImpedanceHand
from bimode_edu.control.robot import ArmIndex, load_model, set_arm_pose
from bimode_edu.control.sim import BilateralSim, SimulationDiverged, contact_torque

LOAD_JOINTS = [1, 2]  # Joint2 and Joint3 bear the contact


def test_free_motion_tracking(free_run):
    """Operator swings Joint1 at up to 1 rad/s: follower error RMS <= 0.01 rad on every joint."""
    speed = free_run.metrics["leader_joint1_peak_speed_rad_s"]
    assert 0.85 <= speed <= 1.1, "the experiment should move Joint1 at about 1 rad/s"
    rms = np.array(free_run.metrics["tracking_rms_rad"])
    assert (rms <= 0.01).all(), rms
    assert (rms > 0).all(), "tracking error exactly zero means the follower is not simulated"


def test_steady_contact_force_balance(press_run):
    """RMS(tau_l + tau_f) <= 10 % of RMS contact torque on Joint2 and Joint3."""
    contact = np.array(press_run.metrics["contact_torque_rms_nm"])
    assert (contact[LOAD_JOINTS] > 0.3).all(), "the follower should press on the block"
    ratio = np.array(press_run.metrics["force_balance_ratio"])[LOAD_JOINTS]
    assert (ratio <= 0.10).all(), ratio


def test_rfob_agrees_with_contact_ground_truth(press_run):
    err = np.array(press_run.metrics["rfob_relative_error"])[LOAD_JOINTS]
    assert (err <= 0.10).all(), err


def test_operator_feels_the_contact(press_run):
    """In steady contact the hand's torque on the leader balances what the follower exerts."""
    rec = press_run.recording
    mask = rec.window(*press_run.window)
    hand = rec.hand[mask, 0][:, LOAD_JOINTS].mean(0)
    truth = rec.contact[mask, 0][:, LOAD_JOINTS].mean(0)
    np.testing.assert_allclose(hand, truth, rtol=0.05)


def test_contact_ground_truth_sign_on_a_known_load():
    """The tip pushed into the block: J^T F from mj_contactForce has the RFOB's sign."""
    m = load_model()
    d = mujoco.MjData(m)
    idx = ArmIndex.of(m)
    q = teleop.pose_for_tip(teleop.PRESS_TIP, teleop.PRESS_PITCH)
    set_arm_pose(m, d, idx, np.stack([q, q]))
    assert d.ncon > 0, "the press pose should put the tip into the block"
    tau = contact_torque(m, d, idx, arm=1)
    # Pushing down on a block in front of the shoulder gives positive pitch torque (y axis).
    assert tau[1] > 0 and tau[2] > 0


def _poses_in_free_space(n: int, seed: int) -> np.ndarray:
    """Random poses (n, 2, 5), the leader's equal to the follower's, clear of block and floor."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 2, 5))
    side = rng.choice([-1.0, 1.0], size=(n, 1))  # pointing sideways: away from the block
    q[:, :, 0] = side * rng.uniform(1.2, 2.0, size=(n, 1))
    q[:, :, 1] = rng.uniform(-0.6, 0.5, size=(n, 1))
    q[:, :, 2] = rng.uniform(-0.6, 0.2, size=(n, 1))
    q[:, :, 3] = rng.uniform(-0.8, 0.8, size=(n, 1))
    q[:, :, 4] = rng.uniform(0.0, 1.0, size=(n, 1))
    return q


def _settle_and_hold(sim: BilateralSim, q: np.ndarray, duration: float = 1.5):
    """Cold start at ``q`` (the arms sag until the DOB catches them); the hand holds the leader."""
    sim.reset(q, warm=False)
    target = np.repeat(q[None, :, 0], int(duration / sim.config.dt), axis=0)  # (T, n, 5)
    return sim.run(duration, ImpedanceHand(target))


def test_gravity_model_reaction_is_zero_at_rest_ideal_encoders():
    """Held still at several poses, no contact: |tau_hat| <= 0.02 Nm on every joint, every tick."""
    q = _poses_in_free_space(6, seed=1)
    sim = BilateralSim(n_envs=6, config=BilateralConfig(encoder_resolution=0.0))
    rec = _settle_and_hold(sim, q)
    assert all(d.ncon == 0 for d in sim.datas)
    moved = np.abs(rec.theta_true - q).max()
    assert moved > 1e-3, "a cold start should disturb the arms (else the test proves nothing)"
    rest = rec.window(1.0)
    assert np.abs(rec.velocity[rest]).max() < 0.02, "the pair should be at rest"
    assert np.abs(rec.tau[rest]).max() <= 0.02


def test_a_wrong_gravity_model_shows_at_rest():
    """The same check fails when the RFOB's gravity model is 10 % off: the test has teeth."""
    q = _poses_in_free_space(6, seed=1)
    sim = BilateralSim(n_envs=6, config=BilateralConfig(encoder_resolution=0.0))
    sim.controller._gravity._weights *= 1.1
    rec = _settle_and_hold(sim, q)
    assert np.abs(rec.tau[rec.window(1.0)]).max() > 0.02


def test_gravity_model_reaction_at_rest_real_encoders():
    """With 4096-count encoders the reading flickers by a count; its mean stays within 0.02 Nm."""
    q = _poses_in_free_space(6, seed=2)
    sim = BilateralSim(n_envs=6)
    rec = _settle_and_hold(sim, q)
    assert all(d.ncon == 0 for d in sim.datas)
    rest = rec.window(1.0)
    assert np.abs(rec.tau[rest].mean(axis=0)).max() <= 0.02
    assert np.sqrt((rec.tau[rest] ** 2).mean()) <= 0.05, "quantisation noise should stay small"


def test_gravity_regressor_is_exact():
    m = load_model()
    idx = ArmIndex.of(m)
    gm = GravityModel.identify(m, idx, n_poses=32, seed=3)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(9)
    ev = gm.evaluator(1)
    for _ in range(10):
        q = rng.uniform(-1.2, 1.2, size=(2, 5))
        set_arm_pose(m, d, idx, q)
        np.testing.assert_allclose(gm(q), d.qfrc_bias[idx.dof], atol=1e-9)
        np.testing.assert_allclose(ev(q[None])[0], d.qfrc_bias[idx.dof], atol=1e-9)


def test_gravity_regressor_refuses_a_tilted_robot():
    m = load_model()
    m.opt.gravity[:] = [3.0, 0.0, -9.0]  # gravity with a horizontal part: not a level base
    with pytest.raises(ValueError, match="gravity regressor does not fit"):
        GravityModel.identify(m, ArmIndex.of(m))


def test_commands_never_exceed_the_stall_torque():
    run = teleop.press(duration=2.5, push=20.0)
    tau = run.recording.tau_ref
    assert np.abs(tau).max() <= 4.1 + 1e-12
    assert np.isclose(np.abs(tau).max(), 4.1), "a 20 N push should drive the motors to saturation"


@pytest.mark.parametrize("n_envs", [1, 2])
def test_nan_state_raises_naming_tick_and_joint(n_envs):
    sim = BilateralSim(n_envs=n_envs)
    q = teleop.pose_for_tip(teleop.FREE_TIP, teleop.FREE_PITCH)
    sim.reset(np.stack([q, q]))
    for _ in range(5):
        sim.step()
    env = n_envs - 1
    sim.datas[env].qpos[sim.index.qpos[1, 2]] = np.nan
    sim._read_sensors()
    with pytest.raises(
        SimulationDiverged, match=rf"tick 5 .*env {env}, follower/joint3: angle is not finite"
    ):
        sim.step()


def test_unstable_gains_raise_instead_of_returning_garbage():
    cfg = BilateralConfig(kp=2e6, kd=0.0, max_joint_speed=4.8)
    sim = BilateralSim(config=cfg)
    q = teleop.pose_for_tip(teleop.FREE_TIP, teleop.FREE_PITCH)
    q2 = np.stack([q, q])
    q2[0, 1] += 0.05  # start with a position error
    sim.reset(q2)
    with pytest.raises(
        SimulationDiverged,
        match=r"tick \d+ .*joint\d: speed reached .* \(speed limit 4\.80 rad/s\)",
    ):
        sim.run(1.0)


def test_batched_environments_match_single_ones():
    q = _poses_in_free_space(3, seed=5)
    batched = BilateralSim(n_envs=3)
    batched.reset(q)
    hand = np.array([[0.1, 0.2, -0.1, 0.05, 0.0], [0.0] * 5, [-0.2, 0.1, 0.1, 0.0, 0.0]])
    for _ in range(300):
        batched.step(hand)
    for e in range(3):
        single = BilateralSim(n_envs=1)
        single.reset(q[e])
        for _ in range(300):
            single.step(hand[e : e + 1])
        np.testing.assert_allclose(single.theta_true[0], batched.theta_true[e], atol=1e-9, rtol=0)


def test_bad_run_arguments():
    sim = BilateralSim()
    with pytest.raises(ValueError, match="duration = -1"):
        sim.run(-1)
    with pytest.raises(ValueError, match=r"q0 has shape \(3,\)"):
        sim.reset(np.zeros(3))
    with pytest.raises(ValueError, match="n_envs = 0"):
        BilateralSim(n_envs=0)
    with pytest.raises(ValueError, match="push = -1"):
        teleop.press(push=-1.0)
