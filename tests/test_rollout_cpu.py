"""The closed-loop claims of the cpu-preset Bi-MoDe policy (about half a minute of rollouts).

By default the committed run's published Bi-MoDe policy of training seed 0
(``book/results/cpu/policies/``); ``BIMODE_EDU_CPU_CHECKPOINT`` names another finished cpu-preset
Bi-MoDe checkpoint, e.g. the one ``bimode-edu train`` writes to ``out/train/checkpoint.pt``.
``bimode-edu rollout --grid`` measures the same figures and writes them to ``summary.json``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from bimode_edu.evaluation.rollout import rollout_grid, summarise_rollouts
from bimode_edu.learning.policy import INDEX_FILE, TrainedPolicy
from bimode_edu.task.directives import LEVELS

PUBLISHED = Path(__file__).resolve().parents[1] / "book" / "results" / "cpu" / "policies"


def _published_bimode() -> str | None:
    if not (PUBLISHED / INDEX_FILE).is_file():
        return None
    index = json.loads((PUBLISHED / INDEX_FILE).read_text())["policies"]
    names = [n for n, e in index.items() if (e["configuration"], e["seed"]) == ("bimode", 0)]
    return str(PUBLISHED / names[0]) if names else None


CHECKPOINT = os.environ.get("BIMODE_EDU_CPU_CHECKPOINT") or _published_bimode()
pytestmark = pytest.mark.skipif(
    not CHECKPOINT, reason="no published policies; set BIMODE_EDU_CPU_CHECKPOINT to a checkpoint"
)


@pytest.fixture(scope="module")
def grid():
    policy = TrainedPolicy(CHECKPOINT)
    assert policy.config.preset == "cpu" and policy.config.name == "bimode"
    return summarise_rollouts(rollout_grid(policy, seeds=range(5), fps=0))


#: How far the same 45 rollouts move on another CPU (s, Nm): torch picks other kernels (AVX-512,
#: AVX2, generic; another GEMM blocking), and the closed loop grows their rounding into contact
#: onsets and stroke times. Measured on one machine, four arithmetics of torch against the
#: published run (made on another): per trial at most 0.127 s and 0.0055 Nm, per level mean
#: 0.038 s and 0.0011 Nm, stroke counts never; the thread count changes no bit. The bounds are
#: about three times those; a level mean off by more is a change, not a CPU.
TRIAL_TOLERANCE = {"temporal": 0.4, "physical": 0.015}
LEVEL_TOLERANCE = {"temporal": 0.12, "physical": 0.0035}


@pytest.mark.skipif(
    CHECKPOINT != _published_bimode(), reason="a checkpoint of its own has no published evaluation"
)
def test_the_published_evaluation_is_what_these_rollouts_measure(grid):
    """The evaluation published beside the policy (which the notebooks and ``reproduce`` read
    instead of rolling out again) holds these rollouts: the same 45 trials and stroke counts,
    each feature within another CPU's rounding (:data:`TRIAL_TOLERANCE`) and each level's mean
    within :data:`LEVEL_TOLERANCE`. A change to the simulation or the rollout that moves them
    fails here until ``reproduce`` publishes a new run."""
    from bimode_edu.data.collect import ensure_dataset
    from bimode_edu.evaluation.protocol import evaluation_path
    from bimode_edu.experiment.reproduce import EVALUATION
    from bimode_edu.learning.policy import find_published_evaluation

    path = evaluation_path(CHECKPOINT, ensure_dataset(5, progress=False), EVALUATION["cpu"], "grid")
    published = find_published_evaluation(path.name, "cpu")
    assert published is not None, f"no published evaluation {path.name}"
    rows = {(r["y_temp"], r["y_phys"], r["seed"]): r for r in published["rows"]}
    assert len(rows) == len(grid["rows"]) == 45
    shifts = {("temporal", v): [] for v in LEVELS} | {("physical", v): [] for v in LEVELS}
    for ours in grid["rows"]:
        trial = (ours["y_temp"], ours["y_phys"], ours["seed"])
        theirs = rows[trial]
        assert ours["strokes"] == theirs["strokes"], trial
        for feature, level in (("temporal", ours["y_temp"]), ("physical", ours["y_phys"])):
            if theirs[feature] is None or ours[feature] != ours[feature]:  # no three strokes
                assert theirs[feature] is None or theirs[feature] != theirs[feature], trial
                continue
            shift = ours[feature] - theirs[feature]
            assert abs(shift) <= TRIAL_TOLERANCE[feature], (trial, feature, ours, theirs)
            shifts[feature, level].append(shift)
    for (feature, level), values in shifts.items():
        mean = sum(values) / max(len(values), 1)
        assert abs(mean) <= LEVEL_TOLERANCE[feature], (feature, level, mean, values)


def test_the_cpu_policy_completes_three_strokes_in_nine_of_ten_rollouts(grid):
    assert grid["n"] == 45
    assert grid["tsr"] >= 0.9, grid["tsr"]


def test_directives_move_the_features_monotonically(grid):
    t = [grid["levels"]["temporal"][v]["mean"] for v in LEVELS]
    p = [grid["levels"]["physical"][v]["mean"] for v in LEVELS]
    assert t[0] > t[1] > t[2], t
    assert p[0] < p[1] < p[2], p


def test_the_speed_directive_sets_the_pace(grid):
    """Stroke durations within 15 % of the operator's nominal 6 / 4 / 2 s per level (flat chunks
    once gave 3.2 / 2.5 / 2.0 s)."""
    from bimode_edu.task.demonstrator import stroke_duration

    for v in LEVELS:
        duration = grid["levels"]["temporal"][v]["mean"]
        assert abs(duration - stroke_duration(v)) <= 0.15 * stroke_duration(v), (v, duration)
