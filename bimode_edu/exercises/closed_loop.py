"""Exercises of notebooks 06 (the closed loop), 07 (the ablation) and 08 (the evaluation)."""

from __future__ import annotations

import numpy as np

from ..evaluation.rollout import ChunkExecutor
from ..task.directives import interpolate_command
from ..task.metrics import mde_terms_original
from .checker import Case, Exercise, compare_cases
from .words import names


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
]

ENSEMBLE_STEP = Exercise(
    id="6.1",
    title="one step of temporal ensembling",
    kind="implement",
    teaches="ACT's ensembling: the chunks that predicted this step, weighted exp(-m i)",
    check_answer=lambda fn: compare_cases(fn, _ensemble_reference, ENSEMBLE_CASES),
    hint="weights exp(-m i) with i = 0 for the OLDEST prediction (row 0), then a weighted mean "
    "over the rows: sum(w_i p_i) / sum(w_i), per dimension",
    reference=_ensemble_reference,
)


# --- 6.2 the command between two levels -----------------------------------------------------------
def _interpolate_reference(commands, y):
    return float(interpolate_command(np.asarray(commands, dtype=float)[None], [y])[0])


INTERPOLATE_CASES = [
    Case(([1.0, -0.5, -1.5], 0.0), "at a level: its command"),
    Case(([1.0, -0.5, -1.5], 0.25), "half-way between 0 and 0.5"),
    Case(([1.0, -0.5, -1.5], 0.9), "between 0.5 and 1"),
    Case(([-1.2, 0.1, 0.3], 0.6), "a rising command"),
]

INTERPOLATE = Exercise(
    id="6.2",
    title="a command between the levels",
    kind="implement",
    teaches="an unseen directive's z_c: linear between the two nearest levels' medians",
    check_answer=lambda fn: compare_cases(fn, _interpolate_reference, INTERPOLATE_CASES),
    hint="the levels are 0, 0.5, 1: find the two around y and mix their commands linearly "
    "(not the nearest one's: that snaps the dial to three positions)",
    reference=_interpolate_reference,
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
    y = float(answer)
    if not 0.0 <= y <= 1.0:
        return "the force directive", "a directive in [0, 1]", y
    got = response_at(response, y)
    if abs(got - goal) > within:
        return (
            f"the press at y_phys = {y:g} (speed 0.5), read from the response study",
            f"{goal:g} Nm +- {within:g}",
            f"{got:.3f} Nm",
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
]

MAIN_EFFECT = Exercise(
    id="7.2",
    title="a factor's main effect",
    kind="implement",
    teaches="the 2 x 2 ablation as two factors: average over the other factor",
    check_answer=lambda fn: compare_cases(fn, main_effect_reference, EFFECT_CASES),
    hint="decoder conditioning: (decoder-conditioned + bimode) / 2 - (baseline + no-zu) / 2; "
    "z_u: (baseline + decoder-conditioned) / 2 - (no-zu + bimode) / 2",
    reference=main_effect_reference,
)


# --- 8.1 implement: the original MDE's terms ------------------------------------------------------
def _original_reference(a, b, c, d):
    s, i = mde_terms_original(a, b, c, d)
    return float(s), float(i)


ORIGINAL_CASES = [
    Case((-4.0, 6.0, -3.0, 6.5), "the temporal axis"),
    Case((0.68, 0.02, 0.60, 0.05), "the physical axis: an intercept near zero"),
]

ORIGINAL_MDE = Exercise(
    id="8.1",
    title="the original MDE's two terms",
    kind="implement",
    teaches="why dividing by the reference's own slope and intercept is ill-conditioned",
    check_answer=lambda fn: compare_cases(fn, _original_reference, ORIGINAL_CASES),
    hint="|a - c| / |a| and |b - d| / |b|: relative to the REFERENCE line (a, b), not to the "
    "policy's (c, d); with b near 0 the second term explodes",
    reference=_original_reference,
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
    if abs(float(answer) - want) > within:
        return f"the reference line's stroke duration at y_temp = {level:g}", want, answer
    return None


NEW_LEVEL = Exercise(
    id="8.2",
    title="a level never demonstrated",
    kind="explore",
    teaches="the reference line predicts a directive's feature between the levels",
    check_answer=_new_level_check,
    hint="the temporal reference line is duration = a y + b: reference['temporal'].slope and "
    ".intercept (a Line), at y = 0.75",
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
    text = str(answer).strip().lower()
    said = text in ("yes", "true", "y") or answer is True
    if said != measured:
        return "Bi-MoDe's temporal MDE below the baseline's here", measured, answer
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
