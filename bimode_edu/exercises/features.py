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


def _few_samples():
    """Three short strokes at 10 Hz, boundaries on samples, distinct torques in each."""
    t = np.arange(13) * 0.1
    press = np.stack([np.sin(3.0 * np.arange(13)), np.cos(5.0 * np.arange(13))], axis=1)
    return t, 0.3 + 0.1 * press, t[[1, 5, 9, 12]]


def _far_outside():
    t, press = _press_trace(False)
    press = press.copy()
    press[(t < 2.0) | (t >= 8.0)] = 5.0
    return t, press, [2.0, 5.0, 8.0]


def _press_at(rate: float, t0: float, boundaries):
    t = t0 + np.arange(int(3 * rate)) / rate
    press = np.stack([0.3 + 0.1 * np.sin(4.0 * t), 0.4 + 0.1 * np.cos(3.0 * t)], axis=1)
    return t, press, boundaries


PHYSICAL_CASES = [
    Case((*_press_trace(False), [0.5, 3.5, 6.5, 9.5]), "three strokes of a smooth press"),
    Case((*_press_trace(True), [0.5, 3.5, 6.5, 9.5]), "three strokes with a spike at each turn"),
    Case((*_press_trace(True), [1.0, 5.0, 9.0]), "two strokes of unequal press per joint"),
    Case((_press_trace(True)[0], -_press_trace(True)[1], [0.5, 3.5, 6.5, 9.5]), "a negative press"),
    Case(_few_samples(), "strokes of 4, 4 and 3 samples, one exactly on each boundary"),
    Case((*_press_trace(False), [0.5, 1.5, 8.5, 9.5]), "strokes of unequal length"),
    Case(_far_outside(), "samples before and after the strokes that read far off"),
    Case(_press_at(1000.0, 20.0, [20.25, 21.0, 22.75]), "1 kHz from t = 20 s"),
    Case((*_press_trace(True), [0.5, 3.5]), "one stroke"),
]


def _physical_draws(rng):
    cases = []
    for _ in range(3):
        rate, t0 = float(rng.choice([50.0, 100.0, 250.0, 1000.0])), float(rng.uniform(0.0, 30.0))
        time = t0 + np.arange(int(rng.integers(60, 1200))) / rate
        n = int(rng.integers(1, 5))
        edges = np.sort(rng.choice(np.arange(2, len(time) - 2), n + 1, replace=False))
        press = rng.normal(0.0, 0.05, (len(time), 2))
        for k in range(n):  # each stroke a press of its own, at times negative
            press[edges[k] : edges[k + 1]] += rng.uniform(-0.5, 1.0, 2)
        press[rng.random(len(time)) < 0.05] += 3.0 * rng.random(2)  # spikes
        what = f"{n} stroke{'s' if n > 1 else ''} at {rate:g} Hz from t = {t0:.3g} s"
        cases.append(Case((time, press, time[edges].tolist()), what))
    return cases


PHYSICAL_RETURNS = ("physical feature (Nm)",)
PHYSICAL_FEATURE = Exercise(
    id="3.1",
    title="the physical feature",
    kind="implement",
    teaches="the median press of Joint2 and Joint3 per stroke, averaged: robust to turns",
    check_answer=lambda fn: compare_cases(
        fn,
        _physical_reference,
        PHYSICAL_CASES,
        names=PHYSICAL_RETURNS,
        draw=_physical_draws,
        key="3.1",
    ),
    hint="first a MEDIAN per stroke and per joint (over the time axis of the (T, 2) array, a "
    "stroke's start included, its end not), only then one mean; the median is what makes the "
    "spikes at the turns harmless",
    reference=_physical_reference,
    returns=PHYSICAL_RETURNS,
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
    Case(
        ([1, 0, 0.5, 0, 1, 0.5, 0.5, 0, 1], [2.1, 6.2, 3.9, 5.8, 1.7, 4.3, 4.0, 6.0, 2.2]),
        "the trials in no order of level",
    ),
    Case(([0, 0, 1, 1, 1], [0.31, 0.29, 0.52, 0.50, 0.55]), "two levels only, 0 and 1"),
    Case(
        ([0, 0.25, 0.25, 1, 1], [6.0, 5.6, 5.4, 2.2, 1.8]), "levels 0, 0.25 and 1, unevenly spaced"
    ),
    Case(([0, 0.5, 1, 0, 0.5, 1], [6.0, 5.0, 2.0, 6.0, 5.0, 2.0]), "a middle level off the line"),
]


def _line_draws(rng):
    cases = []
    for _ in range(3):
        grid = np.sort(
            rng.choice([0.0, 0.25, 0.5, 0.75, 1.0], int(rng.integers(2, 5)), replace=False)
        )
        levels = np.repeat(grid, rng.integers(1, 6, len(grid)))
        rng.shuffle(levels)
        slope, intercept = rng.uniform(-5.0, 5.0), rng.uniform(-1.0, 6.0)
        features = slope * levels + intercept + rng.normal(0.0, 0.3, len(levels))
        what = f"{len(levels)} trials at levels {', '.join(f'{v:g}' for v in grid)}"
        cases.append(Case((levels.tolist(), features), what))
    return cases


LINE_RETURNS = (
    "slope a (feature per unit level)",
    "intercept b (feature's unit)",
    "R (feature's unit)",
)
REFERENCE_LINE = Exercise(
    id="3.2",
    title="the reference line and R",
    kind="implement",
    teaches="a line through the group means of each level, and R: the range of all trials",
    check_answer=lambda fn: compare_cases(
        fn, _line_reference, LINE_CASES, names=LINE_RETURNS, draw=_line_draws, key="3.2"
    ),
    hint="the line goes through one point per level, its group mean, not through every trial "
    "(a level with more trials would pull it); R is the other way round: the full range of the "
    "individual trials, not of the means, and not their standard deviation",
    reference=_line_reference,
    returns=LINE_RETURNS,
)


# --- 3.3 MDE --------------------------------------------------------------------------------------
def _mde_reference(a, b, c, d, spread):
    return float(mde(a, b, c, d, spread))


MDE_CASES = [
    Case((-4.0, 6.0, -4.0, 6.0, 4.6), "a policy on the reference line: 0"),
    Case((-4.0, 6.0, -3.0, 6.0, 4.6), "a slope off by 1"),
    Case((0.68, 0.02, 0.50, 0.10, 0.83), "slope and intercept off together"),
    Case((-4.0, 6.0, -4.0, 7.5, 4.6), "an intercept off by 1.5, the slope right"),
    Case((0.68, 0.02, 0.60, 0.05, 0.25), "a narrow range, R = 0.25"),
    Case((1.0, 1.0, 2.0, 3.0, 2.0), "a policy above on both: negative deviations"),
]


def _mde_draws(rng):
    cases = []
    for _ in range(3):
        a, b = rng.uniform(-5.0, 5.0), rng.uniform(-1.0, 6.0)
        c, d = a + rng.normal(0.0, 1.0), b + rng.normal(0.0, 1.0)
        spread = rng.uniform(0.1, 5.0)
        args = tuple(float(v) for v in (a, b, c, d, spread))
        what = ", ".join(f"{k} {v:.3g}" for k, v in zip("abcdR", args, strict=True))
        cases.append(Case(args, what))
    return cases


MDE_RETURNS = ("MDE (dimensionless)",)
MDE_EXERCISE = Exercise(
    id="3.3",
    title="the modifier deviation error",
    kind="implement",
    teaches="MDE: how far a policy's line lies from the demonstrations', in units of R",
    check_answer=lambda fn: compare_cases(
        fn, _mde_reference, MDE_CASES, names=MDE_RETURNS, draw=_mde_draws, key="3.3"
    ),
    hint="two deviations, of the slopes and of the intercepts, each divided by the same R (the "
    "paper's normalisation, not the original's a and b), combined as the length of a 2-D vector",
    reference=_mde_reference,
    returns=MDE_RETURNS,
)

EXERCISES = [PHYSICAL_FEATURE, REFERENCE_LINE, MDE_EXERCISE]
