"""``bimode-edu reproduce --study`` end to end at the quick preset (two seeds, one z_u weight
below the paper's): every run trained, measured and published; and the tables rebuilt from the
published measurements alone, in a fresh cache, with nothing trained or rolled out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bimode_edu.experiment import study
from bimode_edu.learning import policy

pytestmark = pytest.mark.slow


@pytest.fixture
def small_study(monkeypatch):
    monkeypatch.setattr(study, "ZU_SEEDS", 1)
    monkeypatch.setattr(study, "ZU_KL_WEIGHTS", (0.3, 0.003))


def test_the_study_runs_are_the_factors_crossed():
    runs = study.study_runs("quick", seeds=2)
    inputs = [r for r in runs if r.in_inputs_study]
    assert len(inputs) == 2 * 2 * 4 and len(
        {(json.dumps(r.config.to_dict(), sort_keys=True), r.seed) for r in runs}
    ) == len(runs)
    paper = [r for r in inputs if r.inputs == "paper"]
    assert all(r.config.torque_noise == 0.0 and r.config.radius_shift == 0.0 for r in paper)
    assert all(r.config.name == study.ZU_CONFIGURATION for r in runs if not r.in_inputs_study)
    with pytest.raises(ValueError, match="seeds = 0"):
        study.study_runs("quick", seeds=0)


def test_the_quick_study_writes_everything_and_rebuilds_from_what_it_published(
    small_study, tmp_path, monkeypatch
):
    record = study.run_study("quick", tmp_path / "first", progress=False, seeds=2)
    folder = tmp_path / "first" / "quick-study"
    for name in (
        "study.md",
        "study.json",
        "effects.png",
        "factors.png",
        "zu.png",
        "policies/runs.json",
    ):
        assert (folder / name).is_file(), name
    runs = study.study_runs("quick", seeds=2)
    assert set(record["provenance"]["policies"]) == {r.label for r in runs}
    assert set(record["table"]) == {"ours", "paper"}
    for rows in record["table"].values():
        assert set(rows) == set(study.CONFIGURATIONS)
        for m in rows.values():
            lo, hi = m["task tsr"]["ci"]
            assert 0 <= lo <= hi <= 45, m["task tsr"]
    # 2 inputs x 2 axes x (3 configurations against Bi-MoDe + 2 main effects)
    assert len(record["claims"]) == 20
    assert {c["verdict"] for c in record["claims"]} <= set(study.VERDICTS)
    # two seeds per cell: every claim also has its Welch t-interval over the seeds
    # (no interval where a cell has fewer than two seeds with a line: the quick preset's policies
    # may draw none on the physical axis; the claim is then not resolved over the seeds)
    for c in record["claims"]:
        lo, hi = c["seed_ci"]
        assert c["verdict_over_seeds"] in study.VERDICTS, c
        assert lo <= hi if np.isfinite(lo) else c["verdict_over_seeds"] == "not resolved", c
    counts = study.verdict_counts(record, "verdict_over_seeds")
    assert sum(sum(v.values()) for v in counts.values()) == 20
    assert "Welch t" in (folder / "study.md").read_text()
    assert set(record["zu"]) == {"0.3", "0.003"} and record["zu"]["0.003"]["seeds"] == 1
    # a weight against the paper's: the paper's weight against itself is exactly 0
    for axis in ("physical", "temporal"):
        itself = record["zu"]["0.3"]["minus_paper_weight"][axis]
        assert np.nan_to_num(itself["difference"]) == 0 and not itself["resolved"], itself
        assert "difference" in record["zu"]["0.003"]["minus_paper_weight"][axis]
    index = json.loads((folder / "policies" / "index.json").read_text())
    measured = record["provenance"]["measured_here"] + record["provenance"]["read"]
    assert len(index["evaluations"]) == measured

    # A fresh machine: an empty cache, the published folder, and --published-evaluations.
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "fresh-cache"))
    roots = [folder / "policies"]
    monkeypatch.setattr(policy, "published_dirs", lambda preset: roots)
    monkeypatch.setattr(study, "published_dirs", lambda preset: roots)
    again = study.run_study(
        "quick", tmp_path / "second", progress=False, seeds=2, published_evaluations=True
    )
    assert again["provenance"]["measured_here"] == 0
    assert not (tmp_path / "fresh-cache" / "policies").exists()  # nothing trained
    strip = ("provenance",)
    first = {k: v for k, v in record.items() if k not in strip}
    second = {k: v for k, v in again.items() if k not in strip}
    assert json.dumps(first, sort_keys=True, default=str) == json.dumps(
        second, sort_keys=True, default=str
    )


def test_a_study_of_too_many_seeds_is_refused_with_what_it_would_cost(capsys):
    from bimode_edu.cli import main

    assert main(["reproduce", "--study", "--study-seeds", "1000", "--out", "x"]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith(
        "bimode-edu reproduce: error: --study-seeds 1000: expected 1 to 100 (1000 seeds per "
        "cell would be 8006 trainings, about "
    ), line
    assert line.endswith(" days of training here)")


def test_a_study_says_what_it_will_train_how_long_it_takes_and_how_to_resume(tmp_path):
    from bimode_edu.experiment.study import cost_line, study_runs

    runs = study_runs("cpu", 2)
    checkpoints = {r.label: tmp_path / f"{r.label}-untrained" / "checkpoint.pt" for r in runs}
    line = cost_line(runs, checkpoints, "cpu", jobs=2)
    # 20 runs, 6000 steps at 0.15 s and 2-4 measurements of 40 s each, on two workers
    assert line.startswith("the study trains 20 policies (6000 steps each) and measures them: ")
    assert " h on 2 workers of this machine's " in line
    assert line.endswith(
        "Ctrl-C stops it, keeping every finished training and measurement; the same command "
        "goes on from there"
    )
    assert cost_line([], checkpoints, "cpu", jobs=2) is None
