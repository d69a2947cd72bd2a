"""The scripted operator: directive validation, seeded variability, and the hand it applies."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.task import demonstrator as op
from bimode_edu.task.episode import run_episode, run_episodes


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), float("inf"), "fast", None, True])
@pytest.mark.parametrize("name", ["y_temp", "y_phys"])
def test_bad_directive_is_named(name, bad):
    args = {"y_temp": 0.5, "y_phys": 0.5, name: bad}
    with pytest.raises(ValueError, match=rf"^{name} = .*expected a number in \[0, 1\]"):
        op.plan_trial(args["y_temp"], args["y_phys"], seed=0)


def test_episode_rejects_bad_directive_before_simulating():
    with pytest.raises(ValueError, match="y_phys = -1"):
        run_episode(0.5, -1)


@pytest.mark.parametrize("seed", [-1, 1.5, "0"])
def test_bad_seed(seed):
    with pytest.raises(ValueError, match="seed"):
        op.plan_trial(0.5, 0.5, seed)


def test_level_maps():
    assert [op.stroke_duration(y) for y in (0.0, 0.5, 1.0)] == [6.0, 4.0, 2.0]
    forces = [op.press_force(y) for y in (0.0, 0.5, 1.0)]
    assert forces[0] < forces[1] < forces[2] and forces[0] > 0


def test_seed_fixes_the_trial_and_draws_do_not_depend_on_directives():
    a, b = op.plan_trial(0.0, 1.0, 7), op.plan_trial(0.0, 1.0, 7)
    assert a == b
    c = op.plan_trial(1.0, 0.0, 7)  # same person, other directives
    assert c.amplitude == a.amplitude and c.radius == a.radius
    ratio = np.array(c.stroke_durations) / np.array(a.stroke_durations)
    assert np.allclose(ratio, op.STROKE_DURATION_FAST / op.STROKE_DURATION_SLOW)
    d = op.plan_trial(0.0, 1.0, 8)
    assert d.amplitude != a.amplitude and d.stroke_durations != a.stroke_durations


def test_trajectory_sweeps_three_strokes_and_presses():
    plan = op.plan_trial(1.0, 1.0, 0)
    dt = 0.001
    q, dq, push = plan.trajectory(dt)
    t = np.arange(len(q)) * dt
    assert q.shape == dq.shape == (len(t), 5) and push.shape == (len(t),)
    assert len(t) * dt == pytest.approx(plan.duration, abs=dt)
    # Velocity target is the derivative of the angle target (within the tremor's share).
    assert np.allclose(np.gradient(q[:, 0], dt), dq[:, 0], atol=0.05)
    # Joint1 visits each end once per stroke; the press is on only after the pad has landed.
    strokes = (t >= plan.stroke_times[0]) & (t < plan.stroke_times[-1])
    j1 = q[strokes, 0]
    assert j1.max() == pytest.approx(plan.amplitude, abs=3e-3)
    assert j1.min() == pytest.approx(-plan.amplitude, abs=3e-3)
    assert np.all(push[t < op.REST + op.LOWER] == 0)
    assert np.mean(push[strokes]) == pytest.approx(plan.force, rel=0.05)


def test_operator_acts_on_the_leader_only():
    from bimode_edu.control.sim import BilateralSim
    from bimode_edu.task.whiteboard import SCENE, initial_pose

    sim = BilateralSim(scene=SCENE)
    plan = op.plan_trial(0.5, 1.0, 0)
    sim.reset(initial_pose(-plan.amplitude))
    hand = op.ScriptedOperator([plan], sim.config.dt)
    for k in range(1500):  # into the press
        sim.step(hand(sim, k))
    applied = sim.datas[0].qfrc_applied
    assert np.abs(applied[sim.index.dof[0]]).max() > 0.05
    assert np.all(applied[sim.index.dof[1]] == 0.0)


def test_board_reaction_reaches_the_operator_through_the_loop():
    ep = run_episodes([(0.5, 1.0, 0)], fps=1.0)[0]
    m = ep.window(ep.stroke_times[0], ep.stroke_times[-1])
    tau_l, tau_f = ep.tau[m, 0, 1:3].mean(0), ep.tau[m, 1, 1:3].mean(0)
    assert np.all(tau_f > 0.4)  # Nm: pressing on the board loads Joint2 and Joint3
    assert np.all(np.abs(tau_l + tau_f) < 0.1 * tau_f), (tau_l, tau_f)  # action = reaction


def test_a_trial_is_bit_identical_alone_batched_and_repeated():
    fields = ("theta", "velocity", "tau", "tau_ref", "theta_true", "hand", "contact_force", "wiped")
    alone = run_episode(1.0, 0.5, seed=3, fps=1.0)
    again = run_episode(1.0, 0.5, seed=3, fps=1.0)
    batch = run_episodes([(1.0, 0.0, 1), (1.0, 0.5, 3), (0.5, 1.0, 2)], fps=1.0)
    for other in (again, batch[1]):
        for f in fields:
            assert np.array_equal(getattr(alone, f), getattr(other, f)), f
    other_seed = run_episode(1.0, 0.5, seed=4, fps=1.0)
    n = min(len(alone.time), len(other_seed.time))
    assert not np.array_equal(alone.theta[:n], other_seed.theta[:n])


def test_a_seed_draws_the_person_and_the_start_pose_whatever_the_directives():
    from bimode_edu.task.whiteboard import initial_pose

    for seed in (0, 7):
        person = op.draw_operator(seed)
        for y in ((0.0, 1.0), (1.0, 0.0), (0.3, 0.6)):
            plan = op.plan_trial(*y, seed)
            assert plan.amplitude == person.amplitude and plan.radius == person.radius
            assert (op.start_pose(seed) == initial_pose(-plan.amplitude)).all()
    with pytest.raises(ValueError, match="seed = -1"):
        op.start_pose(-1)
