"""The two directives, their levels and the task's stroke count: the vocabulary every stage
shares, defined once.

A directive is a number in [0, 1] on each axis: ``y_temp`` (0 slow ... 1 fast) and ``y_phys``
(0 weak ... 1 strong). The demonstrations, the training labels and the evaluation use the paper's
three levels of each, 3 x 3 = 9 conditions, always listed speed-major (every force level at the
slowest speed first). A trained policy turns a directive into its latent command z_c by
interpolating between per-level medians (:func:`interpolate_command`), so levels never
demonstrated can be asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, TypeVar

import numpy as np

#: The paper's directive levels: slow / moderate / fast and weak / moderate / strong.
LEVELS = (0.0, 0.5, 1.0)
SPEED_NAMES = {0.0: "slow", 0.5: "moderate", 1.0: "fast"}
FORCE_NAMES = {0.0: "weak", 0.5: "moderate", 1.0: "strong"}
#: The 3 x 3 conditions of the demonstrations and of the evaluation.
N_CONDITIONS = len(LEVELS) ** 2
#: Strokes in one trial (the paper's task): what the operator performs and the metrics count.
N_STROKES = 3


class Axis(NamedTuple):
    """One axis of the evaluation: the trial feature it measures, the directive that should set
    it, the other directive (which should not), and the feature's unit."""

    feature: str
    directive: str
    other: str
    unit: str


#: The paper's two axes: the stroke duration follows y_temp, the press torque follows y_phys.
AXES = (Axis("temporal", "y_temp", "y_phys", "s"), Axis("physical", "y_phys", "y_temp", "Nm"))

#: One trial of a grid: (y_temp, y_phys, seed).
Trial = tuple[float, float, int]
T = TypeVar("T", bound=Sequence)


def check_directive(name: str, value: object) -> float:
    """A directive must be a real number in [0, 1]; raise a ValueError naming it otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r}: expected a number in [0, 1]")
    v = float(value)
    if not np.isfinite(v) or not 0.0 <= v <= 1.0:
        raise ValueError(f"{name} = {value!r}: expected a number in [0, 1]")
    return v


def conditions(levels: Sequence[float] = LEVELS) -> list[tuple[float, float]]:
    """Every (y_temp, y_phys) pair of ``levels``, speed-major."""
    return [(yt, yp) for yt in levels for yp in levels]


def grid_trials(seeds: Sequence[int] = (0,), levels: Sequence[float] = LEVELS) -> list[Trial]:
    """Every condition of ``levels`` with every seed: (y_temp, y_phys, seed), speed-major."""
    return [(yt, yp, int(s)) for yt, yp in conditions(levels) for s in seeds]


def speed_batches(trials: Sequence[T]) -> list[list[T]]:
    """``trials`` (each starting with y_temp) grouped by speed, speeds in order of first
    appearance: trials at one speed last about as long, so a batch simulates little past the end
    of its shorter trials."""
    speeds = dict.fromkeys(t[0] for t in trials)
    return [[t for t in trials if t[0] == yt] for yt in speeds]


def nearest_level(y: float, levels: Sequence[float] = LEVELS) -> float:
    """The level closest to a directive y in [0, 1]."""
    return float(min(levels, key=lambda v: abs(v - y)))


def level_index(y: float, levels: Sequence[float] = LEVELS) -> int:
    """Index into ``levels`` of the level nearest y (0, 0.5, 1 -> 0, 1, 2)."""
    return int(np.argmin([abs(v - y) for v in levels]))


def level_indices(labels, levels: Sequence[float] = LEVELS):
    """:func:`level_index` of every label of a tensor (..., S) -> long tensor (..., S)."""
    import torch

    grid = torch.as_tensor(levels, dtype=labels.dtype, device=labels.device)
    return (labels[..., None] - grid).abs().argmin(dim=-1)


def commands_at_levels(commands, labels, levels: Sequence[float] = LEVELS):
    """The latent commands of labelled samples: ``commands`` (S, L) per axis and level,
    ``labels`` (B, S) at levels -> (B, S)."""
    import torch

    index = level_indices(labels, levels)
    return torch.stack([commands[s, index[:, s]] for s in range(commands.shape[0])], dim=1)


def interpolate_command(
    commands: np.ndarray, y: Sequence[float], levels: Sequence[float] = LEVELS
) -> np.ndarray:
    """z_c (S,) for directives ``y`` (S,) in [0, 1] from ``commands`` (S, L): piecewise-linear
    between the level medians, held at the nearest level beyond them. A level without a command
    (NaN: no training demonstration had it) is skipped."""
    grid = np.asarray(levels, dtype=float)
    out = []
    for s, command in enumerate(np.asarray(commands, dtype=float)):
        ok = np.isfinite(command)
        out.append(np.interp(y[s], grid[ok], command[ok]))
    return np.array(out)
