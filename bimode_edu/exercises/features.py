"""Exercises of notebook 03 (the demonstrations' features, the reference lines, MDE)."""

from __future__ import annotations

import numpy as np

from ..task.metrics import Strokes, fit_line, mde, physical_feature
from .checker import Case, Exercise, compare_cases

_RNG = np.random.default_rng(11)
_LEVELS15 = np.repeat([0.0, 0.5, 1.0], 5)


# --- 3.1 the physical feature ---------------------------------------------------------------------
def _physical_reference(time, press_torques, boundaries):
    strokes = Strokes(np.asarray(boundaries, dtype=float), np.zeros(0), np.zeros(0))
    return physical_feature(time, press_torques, strokes, n=len(boundaries) - 1)


def _press_trace(skew: bool):
    t = np.arange(0.0, 10.0, 0.01)
    base = np.stack([0.30 + 0.05 * np.sin(t), 0.42 + 0.04 * np.cos(2 * t)], axis=1)
    if skew:  # press spikes at each turn: the median ignores them, the mean does not
        base[(t % 3.0) < 0.15] += np.array([1.5, 0.8])
    return t, base


PHYSICAL_CASES = [
    Case((*_press_trace(False), [0.5, 3.5, 6.5, 9.5]), "three strokes of a smooth press"),
    Case((*_press_trace(True), [0.5, 3.5, 6.5, 9.5]), "three strokes with a spike at each turn"),
    Case((*_press_trace(True), [1.0, 5.0, 9.0]), "two strokes of unequal press per joint"),
]

PHYSICAL_FEATURE = Exercise(
    id="3.1",
    title="the physical feature",
    kind="implement",
    teaches="the median press of Joint2 and Joint3 per stroke, averaged: robust to turns",
    check_answer=lambda fn: compare_cases(fn, _physical_reference, PHYSICAL_CASES),
    hint="for each stroke take the samples with boundary[k] <= t < boundary[k+1], the MEDIAN of "
    "each joint's column over them (axis 0), then average everything (strokes and the two joints)",
    reference=_physical_reference,
)


# --- 3.2 the reference line -----------------------------------------------------------------------
def _line_reference(levels, features):
    line = fit_line(np.asarray(levels, dtype=float), np.asarray(features, dtype=float))
    return line.slope, line.intercept, line.spread


LINE_CASES = [
    Case(([0, 0, 0.5, 0.5, 1, 1], [6.1, 5.9, 4.0, 4.2, 2.0, 1.8]), "two trials per level"),
    Case(
        ([0, 0, 0, 0, 0.5, 1], [6.0, 6.2, 5.8, 6.4, 4.1, 1.9]),
        "four slow trials, one of each other",
    ),
    Case(
        (
            np.repeat([0.0, 0.5, 1.0], 5),
            0.7 * np.repeat([0.0, 0.5, 1.0], 5) + _RNG.normal(0, 0.05, 15),
        ),
        "fifteen demonstrations",
    ),
]

REFERENCE_LINE = Exercise(
    id="3.2",
    title="the reference line and R",
    kind="implement",
    teaches="a line through the group means of each level, and R: the range of all trials",
    check_answer=lambda fn: compare_cases(fn, _line_reference, LINE_CASES),
    hint="first the mean feature of each commanded level, then the least-squares line through "
    "those three points (not through every trial: levels with more trials would pull it); "
    "R = max - min over the individual trials",
    reference=_line_reference,
)


# --- 3.3 MDE --------------------------------------------------------------------------------------
def _mde_reference(a, b, c, d, spread):
    return float(mde(a, b, c, d, spread))


MDE_CASES = [
    Case((-4.0, 6.0, -4.0, 6.0, 4.6), "a policy on the reference line: 0"),
    Case((-4.0, 6.0, -3.0, 6.0, 4.6), "a slope off by 1"),
    Case((0.68, 0.02, 0.50, 0.10, 0.83), "slope and intercept off together"),
]

MDE_EXERCISE = Exercise(
    id="3.3",
    title="the modifier deviation error",
    kind="implement",
    teaches="MDE: how far a policy's line lies from the demonstrations', in units of R",
    check_answer=lambda fn: compare_cases(fn, _mde_reference, MDE_CASES),
    hint="sqrt(((a - c) / R)^2 + ((b - d) / R)^2): both differences divided by the same R "
    "(the paper's normalisation; dividing by a and b is the original, ill-conditioned one)",
    reference=_mde_reference,
)

EXERCISES = [PHYSICAL_FEATURE, REFERENCE_LINE, MDE_EXERCISE]
