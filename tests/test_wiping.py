"""The wiping demonstrations have the paper's properties: pace and force follow the directives,
each independently, along the same path, with the pad on the board and the ink wiped.

The figures are measured on 9 conditions x 3 seeds (the ``demo_grid`` fixture). The same seeds are
used at every condition, so a difference between conditions is what the directives command.
"""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.task.directives import LEVELS
from bimode_edu.task.episode import joint_limit_fraction
from bimode_edu.task.metrics import summarise_levels

TARGET_STROKE_S = {0.0: 6.0, 0.5: 4.0, 1.0: 2.0}
#: Path tolerance across force levels (same seed and speed): Joint1 half-sweep within 4 %, the
#: Joint2-4 posture within 5 mrad (about 1 mm at the pad). The hand (K = 20 Nm/rad on Joint1)
#: lags its target by the pad's friction torque over K, mu F r / K: up to 13 mrad (3 % of the
#: half-sweep) at the strongest press; a quick reversal leaves it no time to catch up at the
#: ends, so a firmer press sweeps a little less (measured: at most 2.8 % at the fast pace).
AMPLITUDE_TOL, POSTURE_TOL = 0.04, 0.005


def _by(rows, **fixed):
    return [r for r in rows if all(r[k] == v for k, v in fixed.items())]


def _sweep(row) -> tuple[float, np.ndarray]:
    """Joint1 half-sweep (rad) and median Joint2-4 posture (rad) of the follower in the strokes."""
    ep, b = row["episode"], row["strokes"].boundaries
    m = ep.window(b[0], b[-1])
    j1 = ep.theta[m, 1, 0]
    return 0.5 * (j1.max() - j1.min()), np.median(ep.theta[m, 1, 1:4], axis=0)


def test_every_trial_completes_three_strokes(demo_grid):
    assert all(r["strokes"].count == 3 for r in demo_grid)


@pytest.mark.parametrize("level", LEVELS)
def test_stroke_duration_per_speed_level(demo_grid, level):
    durations = [r["temporal"] for r in _by(demo_grid, y_temp=level)]
    assert np.mean(durations) == pytest.approx(TARGET_STROKE_S[level], rel=0.15)


def test_physical_feature_rises_with_force_and_spans_the_papers_range(demo_grid):
    table = summarise_levels(demo_grid)["physical"]
    means = [table[v]["mean"] for v in LEVELS]
    assert means[0] < means[1] < means[2]
    assert 0.5 <= means[2] - means[0] <= 1.0, means
    # Weak: contact barely maintained, a small fraction of the strong press.
    assert 0.0 < means[0] < 0.15 * means[2]


def test_weak_contact_is_barely_maintained_but_maintained(demo_grid):
    for r in _by(demo_grid, y_phys=0.0):
        ep = r["episode"]
        normal = ep.contact_normal[
            ep.window(r["strokes"].boundaries[0], r["strokes"].boundaries[-1])
        ]
        assert np.median(normal) < 0.5  # N: a light touch
        assert ep.stroke_contact(r["strokes"].boundaries).min() >= 0.95


def test_pad_stays_on_the_board_and_wipes_the_ink(demo_grid):
    for r in demo_grid:
        ep = r["episode"]
        contact = ep.stroke_contact(r["strokes"].boundaries)
        assert contact.min() >= 0.95, (r["y_temp"], r["y_phys"], r["seed"], contact)
        assert ep.wiped_fraction >= 0.90


def test_path_does_not_depend_on_the_force_level(demo_grid):
    for y_temp in LEVELS:
        for seed in (0, 1, 2):
            sweeps = [_sweep(r) for r in _by(demo_grid, y_temp=y_temp, seed=seed)]
            amplitude = np.array([a for a, _ in sweeps])
            posture = np.array([p for _, p in sweeps])
            assert np.ptp(amplitude) <= AMPLITUDE_TOL * amplitude.mean(), amplitude
            assert np.ptp(posture, axis=0).max() <= POSTURE_TOL, posture


def test_modifiers_are_independent(demo_grid):
    physical = summarise_levels(demo_grid)["physical"]
    span = physical[1.0]["mean"] - physical[0.0]["mean"]
    for seed in (0, 1, 2):
        for y_temp in LEVELS:  # only y_phys changes: stroke duration moves < 5 %
            d = [r["temporal"] for r in _by(demo_grid, y_temp=y_temp, seed=seed)]
            assert np.ptp(d) < 0.05 * np.mean(d), d
        for y_phys in LEVELS:  # only y_temp changes: physical feature moves < 10 % of its range
            f = [r["physical"] for r in _by(demo_grid, y_phys=y_phys, seed=seed)]
            assert np.ptp(f) < 0.10 * span, f


def test_no_torque_saturation_or_joint_limit(demo_grid):
    for r in demo_grid:
        ep = r["episode"]
        assert ep.saturation_fraction() < 0.01
        assert joint_limit_fraction(ep) < 0.01


def test_record_holds_what_a_real_system_records(demo_grid):
    ep = demo_grid[0]["episode"]
    n = len(ep.time)
    assert ep.theta.shape == ep.velocity.shape == ep.tau.shape == (n, 2, 5)
    assert ep.leader.shape == ep.follower.shape == (n, 15)
    assert ep.contact_force.shape == (n, 3) and ep.wiped.shape == (n,)
    assert np.all(np.diff(ep.wiped) >= 0), "wiped ink does not come back"
    # Encoder angles are quantised to 4096 counts per turn; the ground truth is not.
    counts = ep.theta / (2 * np.pi / 4096)
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    assert not np.allclose(ep.theta_true, ep.theta)
    # The detected strokes agree with the operator's schedule within 50 ms.
    assert np.allclose(demo_grid[0]["strokes"].boundaries, ep.stroke_times, atol=0.05)
