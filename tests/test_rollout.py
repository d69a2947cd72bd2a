"""Closed-loop rollouts: the follower's half of the law, chunk execution, directives, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bimode_edu.control.bilateral import FollowerController
from bimode_edu.control.robot import ArmIndex, joint_limits, load_model
from bimode_edu.control.sim import BilateralSim
from bimode_edu.data.dataset import Normalizer
from bimode_edu.evaluation.rollout import (
    ChunkExecutor,
    replay_leader,
    run_rollout,
    run_rollouts,
)
from bimode_edu.learning.policy import TrainedPolicy, check_normalizer_fits
from bimode_edu.task.directives import LEVELS
from bimode_edu.task.episode import run_episode
from bimode_edu.task.whiteboard import SCENE, initial_pose


def test_replaying_the_recorded_leader_reproduces_the_demonstration():
    # The follower's law uses only the leader's recorded channels: feeding them back through
    # FollowerController must give the same follower, tick for tick.
    ep = run_episode(1.0, 0.5, seed=3, fps=0)
    again = replay_leader(ep)
    assert again.theta.shape == ep.theta.shape
    assert np.abs(again.theta[:, 1] - ep.theta[:, 1]).max() <= 1e-9
    assert np.abs(again.tau[:, 1] - ep.tau[:, 1]).max() <= 1e-9
    a, b = ep.features, again.features
    assert a["strokes"] == b["strokes"] == 3
    assert math.isclose(a["physical"], b["physical"], rel_tol=1e-9)


def test_temporal_ensembling_is_the_act_weighted_mean():
    k, m = 4, 0.3
    ex = ChunkExecutor(1, k, "ensemble", m)
    chunks = [np.full((1, k, 15), float(v)) + np.arange(k)[None, :, None] for v in (0, 10, 20)]
    for step, c in enumerate(chunks):
        ex.add(step, c)
    # Step 3 was predicted by chunk 0 (entry 2), chunk 1 (entry 1), chunk 2 (entry 0); ACT
    # weights exp(-m i) with i = 0 for the oldest.
    values = np.array([0 + 2, 10 + 1, 20 + 0], dtype=float)
    w = np.exp(-m * np.arange(3))
    ex.target(1), ex.target(2)
    assert np.allclose(ex.target(3), (w @ values) / w.sum())


def test_chunk_execution_plays_each_chunk_out():
    k = 3
    ex = ChunkExecutor(2, k, "chunk")
    assert [ex.wants_query(s) for s in range(7)] == [True, False, False, True, False, False, True]
    chunk = np.arange(2 * k * 15, dtype=float).reshape(2, k, 15)
    ex.add(0, chunk)
    for i in range(k):
        assert np.array_equal(ex.target(i + 1), chunk[:, i])
    with pytest.raises(RuntimeError, match="no chunk predicted step 4"):
        ex.target(4)
    with pytest.raises(ValueError, match="execution = 'receding'"):
        ChunkExecutor(1, k, "receding")


def test_directives_interpolate_between_the_level_medians(quick_run):
    _, path = quick_run
    policy = TrainedPolicy(path)
    c = policy.commands
    assert policy.directive_map is not None  # every finished run stores one
    for y in LEVELS:  # the map keeps every level at its own median
        assert np.allclose(policy.latent(y, y), [c[0, LEVELS.index(y)], c[1, LEVELS.index(y)]])
    policy.directive_map = None  # without it: linear between the medians
    assert np.allclose(
        policy.latent(0.25, 0.75), [(c[0, 0] + c[0, 1]) / 2, (c[1, 1] + c[1, 2]) / 2]
    )
    grid = np.linspace(0, 1, 5)
    policy.directive_map = {"grid": grid, "temporal": grid, "physical": grid**2}
    assert np.allclose(
        policy.latent(0.75, 0.5), [(c[0, 1] + c[0, 2]) / 2, c[1, 0] / 2 + c[1, 1] / 2]
    )
    for bad in (1.5, -0.1, float("nan"), "fast"):
        with pytest.raises(ValueError, match=r"y_temp = .*expected a number in \[0, 1\]"):
            policy.latent(bad, 0.5)


def test_rollouts_are_batched_and_deterministic(quick_run):
    _, path = quick_run
    policy = TrainedPolicy(path)
    trials = [(1.0, 0.0, 0), (0.0, 1.0, 1)]
    a = run_rollouts(policy, trials, duration=0.5, fps=10)
    b = run_rollouts(policy, trials, duration=0.5, fps=10)
    assert len(a) == 2
    for r, s in zip(a, b, strict=True):
        # A 40-step policy is barely trained: it may drive the follower into a safety stop.
        assert len(r.time) == 500 or r.safety_stop is not None
        assert r.theta.shape == (len(r.time), 2, 5) and 1 <= r.frames.shape[0] <= 5
        assert np.array_equal(r.theta, s.theta) and np.array_equal(r.tau, s.tau)
        assert np.isfinite(r.theta).all() and not r.stopped_early
        assert set(r.features) == {"strokes", "temporal", "physical"}
        assert not r.success  # half a second holds no three strokes
    # The leader slot holds the policy's reference, which moves once the policy has spoken.
    assert np.abs(np.diff(a[0].theta[:, 0], axis=0)).max() > 0
    # Ensembling queries every step (chunks, the default, every k): another trajectory.
    c = run_rollout(policy, 1.0, 0.0, seed=0, duration=0.5, fps=0, execution="ensemble")
    assert a[0].execution == "chunk" and c.execution == "ensemble"
    assert not np.array_equal(c.theta, a[0].theta)


def test_rollouts_refuse_bad_input(quick_run):
    _, path = quick_run
    policy = TrainedPolicy(path)
    with pytest.raises(ValueError, match=r"y_phys = nan: expected a number in \[0, 1\]"):
        run_rollout(policy, 0.5, float("nan"), duration=0.1)
    with pytest.raises(ValueError, match=r"y_temp = 2: expected a number in \[0, 1\]"):
        run_rollout(policy, 2, 0.5, duration=0.1)
    with pytest.raises(ValueError, match="duration = -1 s"):
        run_rollout(policy, 0.5, 0.5, duration=-1)
    with pytest.raises(ValueError, match="trials is empty"):
        run_rollouts(policy, [])
    with pytest.raises(ValueError, match="execution = 'open-loop'"):
        run_rollout(policy, 0.5, 0.5, duration=0.1, execution="open-loop")


def test_a_normalisation_from_another_robot_is_refused(quick_run):
    _, path = quick_run
    policy = TrainedPolicy(path)
    n = policy.normalizer
    model = load_model(SCENE)
    limits = joint_limits(model, ArmIndex.of(model))[1]  # (5, 2) rad, the follower
    start = n.state_mean[None].copy()
    check_normalizer_fits(n, limits, start)  # its own mean fits
    moved = Normalizer(n.state_mean.copy(), n.state_std, n.action_mean, n.action_std)
    moved.state_mean[1] = 2.5
    with pytest.raises(ValueError, match=r"normalisation mean of Joint2 is 2\.500 rad, outside"):
        check_normalizer_fits(moved, limits, start)
    far = start.copy()
    far[0, 12] = n.state_mean[12] + 20 * n.state_std[12]
    with pytest.raises(ValueError, match=r"20\.0 std from the training data in state dimension 12"):
        check_normalizer_fits(n, limits, far)


def test_a_safety_stop_freezes_one_follower_and_spares_the_others():
    sim = BilateralSim(n_envs=2, scene=SCENE, controller=FollowerController, safety_stop=True)
    sim.reset(np.stack([initial_pose(), initial_pose()]))
    ctrl = sim.controller
    ctrl.leader_theta[0, 0] += 1.5  # a wild reference for env 0: Joint1 1.5 rad away
    for _ in range(300):
        sim.step()
    assert sim.stopped_at[0] > 0 and sim.stopped_at[1] == -1
    assert not sim.active[0] and sim.active[1]
    frozen = sim.datas[0].qpos.copy()
    for _ in range(10):
        sim.step()
    assert np.array_equal(sim.datas[0].qpos, frozen)
    assert np.abs(sim.theta_true[1, 1] - initial_pose()[1]).max() < 0.01  # env 1 holds its pose


def test_rollouts_use_the_canonical_thread_count_and_restore_it(quick_run, monkeypatch):
    """A forward pass per 10 ms is too small to share between threads; a second thread waiting
    for a busy core made rollouts 9 x slower on a loaded machine."""
    import torch

    from bimode_edu.runtime.pool import THREADS

    _, path = quick_run
    policy = TrainedPolicy(path)
    seen = []
    predict = policy.predict

    def counting(state, z_c, z_u=None):
        seen.append(torch.get_num_threads())
        return predict(state, z_c, z_u)

    monkeypatch.setattr(policy, "predict", counting)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        run_rollout(policy, 0.5, 0.5, seed=0, duration=0.2, fps=0)
        assert seen and set(seen) == {THREADS}
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
