"""Exercises of notebooks 06 (the closed loop), 07 (the ablation) and 08 (the evaluation)."""

from __future__ import annotations

import numpy as np

from ..evaluation.rollout import ChunkExecutor
from ..task.directives import interpolate_command
from ..task.metrics import mde_terms_original
from .checker import AnswerError, Case, Exercise, Said, a_number, compare_cases
from .words import names, yes_or_no


# --- 6.1 a temporal-ensembling step ---------------------------------------------------------------
def _ensemble_reference(predictions, m):
    """What ChunkExecutor("ensemble") plays at a step that n earlier chunks predicted:
    ``predictions`` (n, 15), the oldest chunk's first."""
    p = np.asarray(predictions, dtype=float)
    n = len(p)
    ex = ChunkExecutor(1, n, "ensemble", m)
    for step in range(n):  # the chunk of step `step` predicts steps step+1 .. step+n
        chunk = np.zeros((1, n, 15))
        chunk[0, n - 1 - step] = p[step]  # its entry for step n
        ex.add(step, chunk)
    return ex.target(n)[0]


_RNG = np.random.default_rng(13)
ENSEMBLE_CASES = [
    Case((_RNG.normal(size=(4, 15)), 0.0), "m = 0: the plain average of 4 chunks"),
    Case((_RNG.normal(size=(4, 15)), 0.5), "m = 0.5: the oldest weighs most"),
    Case((_RNG.normal(size=(10, 15)), 0.1), "10 overlapping chunks, m = 0.1"),
    Case((_RNG.normal(size=(1, 15)), 0.3), "one chunk only: its own prediction"),
    Case((_RNG.normal(size=(15, 15)), 0.2), "15 chunks, as many as the dimensions, m = 0.2"),
    Case((_RNG.normal(size=(5, 15)), 2.0), "m = 2: the oldest outweighs the rest"),
]


def _ensemble_draws(rng):
    cases = []
    for _ in range(3):
        n, m = int(rng.integers(1, 25)), float(rng.uniform(0.0, 1.5))
        cases.append(Case((rng.normal(size=(n, 15)), m), f"{n} chunks, m = {m:.3g}"))
    return cases


ENSEMBLE_RETURNS = ("ensembled reference (15,)",)
ENSEMBLE_STEP = Exercise(
    id="6.1",
    title="one step of temporal ensembling",
    kind="implement",
    teaches="ACT's ensembling: the chunks that predicted this step, weighted exp(-m i)",
    check_answer=lambda fn: compare_cases(
        fn,
        _ensemble_reference,
        ENSEMBLE_CASES,
        names=ENSEMBLE_RETURNS,
        draw=_ensemble_draws,
        key="6.1",
    ),
    hint="the weight depends on a prediction's row and is largest for the OLDEST (row 0); the "
    "result is a weighted MEAN over the rows, for each of the 15 dimensions: mind what the "
    "weights add up to",
    reference=_ensemble_reference,
    returns=ENSEMBLE_RETURNS,
)


# --- 6.2 the command between two levels -----------------------------------------------------------
def _interpolate_reference(commands, y):
    return float(interpolate_command(np.asarray(commands, dtype=float)[None], [y])[0])


INTERPOLATE_CASES = [
    Case(([1.0, -0.5, -1.5], 0.0), "at a level: its command"),
    Case(([1.0, -0.5, -1.5], 0.25), "half-way between 0 and 0.5"),
    Case(([1.0, -0.5, -1.5], 0.9), "between 0.5 and 1"),
    Case(([-1.2, 0.1, 0.3], 0.6), "a rising command"),
    Case(([1.0, -0.5, -1.5], 1.0), "at the upper end, y = 1"),
    Case(([1.0, -0.5, -1.5], 0.5), "at the middle level, y = 0.5"),
    Case(([0.2, -1.0, 0.6], 0.8), "a command that falls, then rises"),
    Case((np.array([0.4, 0.9, 1.1]), 0.1), "the commands as an array, y = 0.1"),
]


def _interpolate_draws(rng):
    cases = []
    for _ in range(3):
        commands = rng.normal(0.0, 1.0, 3)
        y = float(rng.choice([0.0, 0.5, 1.0])) if rng.random() < 0.25 else float(rng.uniform())
        said = ", ".join(f"{c:.3g}" for c in commands)
        cases.append(Case((commands.tolist(), y), f"commands [{said}], y = {y:.3g}"))
    return cases


INTERPOLATE_RETURNS = ("latent command z_c",)
INTERPOLATE = Exercise(
    id="6.2",
    title="a command between the levels",
    kind="implement",
    teaches="an unseen directive's z_c: linear between the two nearest levels' medians",
    check_answer=lambda fn: compare_cases(
        fn,
        _interpolate_reference,
        INTERPOLATE_CASES,
        names=INTERPOLATE_RETURNS,
        draw=_interpolate_draws,
        key="6.2",
    ),
    hint="piecewise linear over the levels 0, 0.5 and 1: which two levels lie around y, and how "
    "far is y from each? Not the nearest level's command: that snaps the dial to three positions",
    reference=_interpolate_reference,
    returns=INTERPOLATE_RETURNS,
)


# --- 6.3 explore: the force directive that presses 0.30 Nm ----------------------------------------
def response_at(response: dict, y: float, other: float = 0.5) -> float:
    """The press (Nm) the response study measured at force directive ``y``, read between its
    points (linearly), at the moderate speed."""
    curve = response["physical"]["curves"][f"{other:g}"]
    return float(np.interp(y, curve["directive"], curve["mean"]))


def _press_check(answer, response=None, goal=0.30, within=0.03):
    if response is None:
        raise NotImplementedError
    y = a_number(answer, "a force directive in [0, 1]")
    if not 0.0 <= y <= 1.0:
        return "the force directive", Said("a directive in [0, 1]"), y
    got = response_at(response, y)
    if abs(got - goal) > within:
        return (
            f"the press at y_phys = {y:g} (speed 0.5), read from the response study",
            Said(f"{goal:g} Nm +- {within:g}"),
            Said(f"{got:.3f} Nm"),
        )
    return None


PRESS_SEARCH = Exercise(
    id="6.3",
    title="press 0.30 Nm",
    kind="explore",
    teaches="reading the directive response: a dial means a directive for every press",
    check_answer=_press_check,
    hint="plot or print response['physical']['curves']['0.5'] (directive against mean press) "
    "and read where it crosses 0.30 Nm; the demonstrations' line a y + b gives a first guess",
    reference=None,  # read from the measured response: see solutions
)


# --- 7.1 predict: which configurations z_u sampling hurts -----------------------------------------
def _zu_check(answer, mismatch=None):
    if mismatch is None:
        raise NotImplementedError
    if not isinstance(answer, (str, list, tuple, set, frozenset)) or not all(
        isinstance(n, str) for n in ([answer] if isinstance(answer, str) else answer)
    ):
        raise AnswerError(
            f"the answer {answer!r} is not a set of names: write e.g. {{'bimode', 'no-zu'}}"
        )
    chosen = names(answer)
    measured = {name for name, m in mismatch.items() if m["shift"] > 1e-9}
    if chosen != measured:
        return (
            "the configurations whose chunks move when z_u is sampled instead of set to 0",
            sorted(measured),
            sorted(chosen),
        )
    return None


ZU_PREDICTION = Exercise(
    id="7.1",
    title="where sampling z_u matters",
    kind="predict",
    teaches="Factor B: only a decoder that is given z_u can be moved by it",
    check_answer=_zu_check,
    hint="which of the four configurations feed z_u into the encoder's latent token (use_zu)?",
    reference=("baseline", "decoder-conditioned"),
)


# --- 7.2 implement: a factor's main effect --------------------------------------------------------
FACTORS = {
    "decoder_conditioning": {"decoder-conditioned", "bimode"},
    "use_zu": {"baseline", "decoder-conditioned"},
}


def main_effect_reference(values: dict, factor: str) -> float:
    """A 2 x 2 factor's main effect on a metric: its mean over the two configurations that have
    it, minus the mean over the two that do not (``values``: configuration -> metric)."""
    with_it = [v for k, v in values.items() if k in FACTORS[factor]]
    without = [v for k, v in values.items() if k not in FACTORS[factor]]
    return float(np.mean(with_it) - np.mean(without))


_CELLS = {"baseline": 0.13, "no-zu": 0.11, "decoder-conditioned": 0.05, "bimode": 0.09}
EFFECT_CASES = [
    Case((_CELLS, "decoder_conditioning"), "decoder conditioning on the temporal MDE"),
    Case((_CELLS, "use_zu"), "z_u on the temporal MDE"),
    Case(
        (
            {"baseline": 1.0, "no-zu": 1.0, "decoder-conditioned": 3.0, "bimode": 3.0},
            "decoder_conditioning",
        ),
        "a pure effect of 2",
    ),
    Case(
        ({"bimode": 0.4, "decoder-conditioned": 0.1, "no-zu": 0.3, "baseline": 0.7}, "use_zu"),
        "the configurations in another order",
    ),
    Case(
        (
            {"baseline": 1.0, "no-zu": 2.0, "decoder-conditioned": 2.0, "bimode": 1.0},
            "decoder_conditioning",
        ),
        "an interaction only: no main effect",
    ),
    Case(
        ({"baseline": 0.2, "no-zu": 0.5, "decoder-conditioned": 0.1, "bimode": 0.6}, "use_zu"),
        "a negative effect of z_u",
    ),
]


def _effect_draws(rng):
    cases = []
    for _ in range(3):
        order = rng.permutation(sorted(_CELLS))
        values = {str(k): float(rng.uniform(0.0, 1.0)) for k in order}
        factor = str(rng.choice(sorted(FACTORS)))
        said = ", ".join(f"{k} {v:.3g}" for k, v in values.items())
        cases.append(Case((values, factor), f"{factor} on {{{said}}}"))
    return cases


EFFECT_RETURNS = ("main effect (the metric's unit)",)
MAIN_EFFECT = Exercise(
    id="7.2",
    title="a factor's main effect",
    kind="implement",
    teaches="the 2 x 2 ablation as two factors: average over the other factor",
    check_answer=lambda fn: compare_cases(
        fn, main_effect_reference, EFFECT_CASES, names=EFFECT_RETURNS, draw=_effect_draws, key="7.2"
    ),
    hint="first split the four configurations by the factor (the 2 x 2 table: which two have "
    "decoder conditioning, which two are given z_u?), then compare the two halves' means: each "
    "half averages over the other factor",
    reference=main_effect_reference,
    returns=EFFECT_RETURNS,
)


# --- 8.1 implement: the original MDE's terms ------------------------------------------------------
def _original_reference(a, b, c, d):
    s, i = mde_terms_original(a, b, c, d)
    return float(s), float(i)


ORIGINAL_CASES = [
    Case((-4.0, 6.0, -3.0, 6.5), "the temporal axis"),
    Case((0.68, 0.02, 0.60, 0.05), "the physical axis: an intercept near zero"),
    Case((-4.0, 6.0, -5.0, 5.5), "a policy steeper than a negative reference slope"),
    Case((0.5, -0.3, 0.4, -0.1), "a negative reference intercept"),
    Case((0.68, 0.001, 0.60, 0.05), "an intercept of 0.001: the term explodes"),
]


def _original_draws(rng):
    cases = []
    for _ in range(3):
        a, b = (float(rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 5.0)) for _ in range(2))
        c, d = a + float(rng.normal(0.0, 1.0)), b + float(rng.normal(0.0, 1.0))
        what = f"a {a:.3g}, b {b:.3g}, c {c:.3g}, d {d:.3g}"
        cases.append(Case((a, b, c, d), what))
    return cases


ORIGINAL_RETURNS = ("slope term (dimensionless)", "intercept term (dimensionless)")
ORIGINAL_MDE = Exercise(
    id="8.1",
    title="the original MDE's two terms",
    kind="implement",
    teaches="why dividing by the reference's own slope and intercept is ill-conditioned",
    check_answer=lambda fn: compare_cases(
        fn,
        _original_reference,
        ORIGINAL_CASES,
        names=ORIGINAL_RETURNS,
        draw=_original_draws,
        key="8.1",
    ),
    hint="each term is a deviation's size relative to the REFERENCE line's own value (a for the "
    "slope, b for the intercept), not the policy's; look at what a b near 0 does to it",
    reference=_original_reference,
    returns=ORIGINAL_RETURNS,
)


# --- 8.2 explore: a new level's stroke duration from the line -------------------------------------
def _new_level_check(answer, reference=None, level=0.75, within=0.05):
    if reference is None:
        raise NotImplementedError
    line = reference["temporal"]
    slope, intercept = (
        (line["a"], line["b"]) if isinstance(line, dict) else (line.slope, line.intercept)
    )
    want = slope * level + intercept
    got = a_number(answer, "seconds per stroke")
    if abs(got - want) > within:
        return f"the reference line's stroke duration (s) at y_temp = {level:g}", want, got
    return None


NEW_LEVEL = Exercise(
    id="8.2",
    title="a level never demonstrated",
    kind="explore",
    teaches="the reference line predicts a directive's feature between the levels",
    check_answer=_new_level_check,
    hint="read the demonstrations' temporal reference line (reference['temporal'], a Line with "
    "a slope and an intercept) at the new level, y_temp = 0.75",
    reference=None,
)


# --- 8.3 explore: does the paper's ordering hold here? --------------------------------------------
def _ordering_check(answer, table=None):
    if table is None:
        raise NotImplementedError
    rows = {r["configuration"]: r for r in table["rows"]}
    measured = (
        rows["bimode"]["temporal"]["mde"]["mean"] < rows["baseline"]["temporal"]["mde"]["mean"]
    )
    said = yes_or_no(answer)
    if said is None:
        raise AnswerError(f"the answer {answer!r} is neither yes nor no: write 'yes' or 'no'")
    if said != measured:
        return (
            "is Bi-MoDe's temporal MDE below the baseline's here",
            "yes" if measured else "no",
            answer,
        )
    return None


ORDERING_PREDICTION = Exercise(
    id="8.3",
    title="the paper's temporal ordering",
    kind="explore",
    teaches="reading Table II: an ordering of means, before asking whether it is resolved",
    check_answer=_ordering_check,
    hint="compare the Temporal MDE column of Bi-MoDe and Baseline in the table above",
    reference=None,
)

EXERCISES = [
    ENSEMBLE_STEP,
    INTERPOLATE,
    PRESS_SEARCH,
    ZU_PREDICTION,
    MAIN_EFFECT,
    ORIGINAL_MDE,
    NEW_LEVEL,
    ORDERING_PREDICTION,
]
