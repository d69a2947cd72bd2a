"""The directive vocabulary (levels, grid, batches, level <-> latent command) and the one
simulation loop's hooks (a drive, an on_tick that ends a run)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bimode_edu.control.sim import BilateralSim
from bimode_edu.data.dataset import ticks_per_step
from bimode_edu.task.directives import (
    LEVELS,
    N_CONDITIONS,
    check_directive,
    commands_at_levels,
    conditions,
    grid_trials,
    interpolate_command,
    level_index,
    level_indices,
    speed_batches,
)


def test_the_grid_is_speed_major_and_batches_keep_its_order():
    trials = grid_trials(seeds=(3, 4))
    assert len(trials) == 2 * N_CONDITIONS == 18
    assert trials[:3] == [(0.0, 0.0, 3), (0.0, 0.0, 4), (0.0, 0.5, 3)]
    assert conditions() == [(yt, yp) for yt in LEVELS for yp in LEVELS]
    batches = speed_batches(trials)
    assert [b[0][0] for b in batches] == list(LEVELS)
    assert [t for b in batches for t in b] == trials
    shuffled = [(1.0, 0.0, 0), (0.25, 0.5, 0), (1.0, 1.0, 0)]
    assert speed_batches(shuffled) == [[shuffled[0], shuffled[2]], [shuffled[1]]]


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "0.5", True, None])
def test_a_bad_directive_is_named(bad):
    with pytest.raises(ValueError, match=r"y_phys = .*expected a number in \[0, 1\]"):
        check_directive("y_phys", bad)


def test_interpolated_commands_hit_the_medians_and_skip_missing_levels():
    commands = np.array([[-1.0, 0.0, 2.0], [5.0, np.nan, 1.0]])  # (S, L)
    assert interpolate_command(commands, (0.0, 1.0)).tolist() == [-1.0, 1.0]
    assert interpolate_command(commands, (0.5, 0.5)).tolist() == [0.0, 3.0]  # NaN skipped
    assert interpolate_command(commands, (0.75, 0.0)).tolist() == [1.0, 5.0]


def test_level_indices_agree_with_the_scalar_lookup():
    labels = torch.tensor([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])
    assert level_indices(labels).tolist() == [[0, 2], [1, 1], [2, 0]]
    assert [level_index(v) for v in LEVELS] == [0, 1, 2]
    commands = torch.tensor([[10.0, 11.0, 12.0], [20.0, 21.0, 22.0]])
    assert commands_at_levels(commands, labels).tolist() == [[10, 22], [11, 21], [12, 20]]


def test_policy_steps_are_whole_control_periods():
    assert ticks_per_step(0.001) == 10
    with pytest.raises(ValueError, match="whole number of control ticks"):
        ticks_per_step(0.0003)


def test_run_ends_where_on_tick_says_and_calls_the_drive_every_tick():
    sim = BilateralSim(n_envs=2)
    driven, seen = [], []

    def drive(sim, k):
        driven.append(k)
        return None  # nothing pushes the leaders

    def on_tick(sim, k):
        seen.append(k)
        return k == 24  # stop after the 25th tick

    rec = sim.run(0.1, drive, fps=0.0, on_tick=on_tick)
    assert driven == seen == list(range(25))
    assert rec.theta.shape == (25, 2, 2, 5) and len(rec.time) == len(rec.hand) == 25
    assert sim.tick == 25 and np.isfinite(rec.tau).all()
    assert (rec.hand == 0).all()
