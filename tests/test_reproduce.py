"""The Table II record and markdown, and `bimode-edu reproduce --preset quick` end to end."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from bimode_edu.cli import main
from bimode_edu.evaluation import results
from bimode_edu.experiment.reproduce import QUICK_NOTE, Experiment, load_results
from bimode_edu.learning.policy import load_checkpoint

REFERENCE = {
    "temporal": {"a": -4.0, "b": 6.0, "R": 4.3},
    "physical": {"a": 0.7, "b": 0.03, "R": 0.8},
}


def fake_evaluation(seed: int, phys_mde: float, successes: int = 45, key: str = "k") -> dict:
    axis = {"mde": phys_mde, "slope_ratio": 1.0 - phys_mde, "mde_original": 2 * phys_mde}
    return {
        "train_seed": seed,
        "n": 45,
        "tsr": successes / 45,
        "successes": successes,
        "three_strokes": 45,
        "reference": REFERENCE,
        "dataset_key": key,
        "axes": {"physical": axis, "temporal": {**axis, "mde": 0.1}},
        "interference": {
            "physical_by_speed": {"fraction": 0.05},
            "temporal_by_force": {"fraction": -0.02},
        },
    }


def test_table_aggregates_seeds_in_the_papers_order():
    evals = {
        name: [fake_evaluation(0, 0.1), fake_evaluation(1, 0.3, successes=43)]
        for name in ("bimode", "baseline")
    }
    record = results.table(evals)
    assert [r["configuration"] for r in record["rows"]] == ["baseline", "bimode"]
    row = record["rows"][0]
    assert row["physical"]["mde"]["mean"] == pytest.approx(0.2)
    assert row["physical"]["mde"]["std"] == pytest.approx(np.std([0.1, 0.3], ddof=1))
    assert row["successes"]["per_seed"] == [45, 43]
    text = results.markdown(record)
    assert "0.200 ± 0.141" in text and "44.0 ± 1.4 / 45" in text
    assert "Table II of the paper" in text and "0.036" in text


def test_the_response_table_names_the_worst_point_of_every_seed():
    from bimode_edu.evaluation.protocol import directive_response, response_trials

    def response(dead_zone: float) -> dict:  # at force 0.25 the press is dead_zone (Nm)
        rows = [
            {
                "y_temp": yt,
                "y_phys": yp,
                "temporal": -4.0 * yt + 6.0,
                "physical": 0.03 + (dead_zone if 0 < yp < 0.5 else 0.7 * yp),
            }
            for yt, yp, _ in response_trials([0])
        ]
        return directive_response(rows, REFERENCE)

    evals = {"bimode": [fake_evaluation(0, 0.1), fake_evaluation(1, 0.1)]}
    record = results.table(evals, responses={"bimode": [response(0.0), response(0.175)]})
    summary = record["rows"][0]["response"]["physical"]
    # seed 0: 0.7 x 0.25 = 0.175 Nm short at 0.25 (0.219 R); seed 1 on the line there
    assert summary["worst_error_R"]["per_seed"] == pytest.approx([0.175 / 0.8, 0.0], abs=1e-12)
    assert summary["worst_error_R_max"] == pytest.approx(0.175 / 0.8)
    assert summary["worst_at"][0] == [0.25, 0.0]
    assert summary["curves"]["0.5"]["error_R"][1] == pytest.approx(-0.175 / 0.8 / 2)
    text = results.markdown(record)
    assert "## Directive response" in text and "(max 0.22)" in text
    assert "| speed 0.5 | 0.030 (+0.00) | 0.117 (-0.11) |" in text  # Bi-MoDe's curves, seed mean


def test_a_seed_without_a_line_is_counted_not_averaged():
    s = results.spread([0.1, float("nan"), 0.3])
    assert s["mean"] == pytest.approx(0.2) and s["n_missing"] == 1


def test_evaluations_against_different_references_are_refused():
    evals = {"bimode": [fake_evaluation(0, 0.1)], "baseline": [fake_evaluation(0, 0.1, key="x")]}
    with pytest.raises(ValueError, match="reference lines differ"):
        results.table(evals)


def test_plan_rejects_bad_presets_and_seeds(capsys):
    with pytest.raises(ValueError, match="preset 'huge'"):
        Experiment("huge")
    with pytest.raises(ValueError, match="seeds = 0"):
        Experiment("quick", 0)
    assert main(["reproduce", "--preset", "quick", "--seeds", "0", "--no-progress"]) == 2
    assert "argument --seeds: 0: expected an integer >= 1" in capsys.readouterr().err


def test_reproduce_quick_writes_every_artefact(tmp_path):
    """The whole experiment at the quick preset (minutes; shares the cache and its lock with
    the notebooks, so whichever runs first does the work)."""
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--no-progress"]) == 0
    folder = tmp_path / "quick"
    head = (folder / "table.md").read_text().split("\n\n")
    assert head[1] + "\n\n" == QUICK_NOTE  # under the title: what quick results are
    for name in (
        "table.md",
        "table.json",
        "metrics.json",
        "provenance.json",
        "adherence.png",
        "profiles.png",
        "seeds.png",
        "unseen.png",
        "response.png",
        "interference.png",
        "rollout_force_0.html",
        "rollout_force_0.5.html",
        "rollout_force_1.html",
    ):
        assert (folder / name).stat().st_size > 500, name
    for name in ("table.json", "metrics.json", "provenance.json"):  # standard JSON: no NaN
        json.loads((folder / name).read_text(), parse_constant=pytest.fail)
    record = load_results(folder)
    assert [r["configuration"] for r in record["rows"]] == list(results.DISPLAY_NAMES)
    for row in record["rows"]:  # every configuration's directive response, from its unseen study
        assert set(row["response"]) == {"temporal", "physical"}, row["configuration"]
    text = (folder / "table.md").read_text()
    assert "## Directive response" in text
    # an untrained policy's command leverage means nothing: no figures, a line saying why
    leverage = text.split("## Command leverage")[1].split("\n## ")[0]
    assert "Not shown for the quick preset" in leverage and "| Bi-MoDe |" not in leverage
    # A panel with nothing to draw says so in its title (quick policies rarely wipe).
    from bimode_edu.plots.results import plot_seed_spread

    fig = plot_seed_spread(record)
    panels = [(a, m) for a in ("physical", "temporal") for m in ("mde", "slope_ratio")]
    for ax, (axis, metric) in zip(fig.axes, panels, strict=True):
        empty = not any(
            np.isfinite(np.asarray(r[axis][metric]["per_seed"], float)).any()
            for r in record["rows"]
        )
        assert ("nothing measured" in ax.get_title()) == empty, ax.get_title()
    prov = record["provenance"]
    stages = {"dataset", "train", "evaluate", "unseen", "showcase", "explorer", "report"}
    assert set(prov["stages"]) == stages
    for name in ("unseen", "showcase", "explorer"):  # made in the evaluate stage's pool
        assert prov["stages"][name]["ran_beside"] == "evaluate"
        assert prov["stages"][name]["wall_s"] == prov["stages"]["evaluate"]["wall_s"]
    assert prov["preset"] == "quick" and prov["training_seeds"] == [0]
    assert prov["stages"]["unseen"]["items"] == 4  # one study per checkpoint
    assert len(prov["checkpoints"]) == 4 and prov["machine"]["cpus"] >= 1
    # The run's policies, published beside its results and recorded in its provenance.
    index = json.loads((folder / "policies" / "index.json").read_text())["policies"]
    assert index == prov["published_policies"]
    assert sorted(index) == sorted(c["cache"] for c in prov["checkpoints"].values())
    assert all((folder / "policies" / n / "model.safetensors").is_file() for n in index)
    evaluations = json.loads((folder / "policies" / "index.json").read_text())["evaluations"]
    # each policy's evaluation and unseen study, and the static explorer's grid
    kinds = sorted(n.rsplit("-", 1)[1] for n in evaluations)
    assert kinds == ["explorer.json"] + ["grid.json"] * 4 + ["unseen.json"] * 4
    assert prov["published_evaluations"] is False  # measured in this run
    for name in evaluations:  # no machine's path in what is published
        text = (folder / "policies" / "evaluations" / name).read_text()
        assert str(tmp_path) not in text and '"/' not in text, name
    assert (
        "<canvas" in (folder / "rollout_force_1.html").read_text()
        or "meshcat" in (folder / "rollout_force_1.html").read_text()
    )
    # a second run finds every stage in the cache
    assert main(["reproduce", "--preset", "quick", "--out", str(tmp_path), "--no-progress"]) == 0
    stages = load_results(folder)["provenance"]["stages"]
    for name in ("train", "evaluate", "unseen", "showcase"):
        assert stages[name]["from_cache"] == stages[name]["items"], name


def test_a_terminated_reproduce_says_what_it_kept_and_continues(tmp_path):
    from bimode_edu.experiment.stop_latency import BOUND_S, wait_for

    """SIGTERM during the train stage of a quick reproduction from an empty cache: one line, exit
    code 130, no traceback and no worker left behind; the same command then finishes the job."""
    import signal
    import subprocess
    import sys
    import time

    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
    cli = [sys.executable, "-m", "bimode_edu.cli"]
    command = [*cli, "reproduce", "--preset", "quick", "--out", str(tmp_path / "results")]
    proc = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
    policies = tmp_path / "cache" / "policies"
    # A training has written a checkpoint: a condition, under a limit generous on a busy machine.
    wait_for(lambda: any(policies.glob("*/checkpoint.pt")), proc, limit_s=900)
    proc.send_signal(signal.SIGTERM)
    start = time.monotonic()
    err = proc.communicate(timeout=120)[1]
    assert time.monotonic() - start < BOUND_S, err
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert "\r" not in err and "step/s" not in err  # no bar in a pipe
    last = err.strip().splitlines()[-1]
    assert "continue with: bimode-edu reproduce --preset quick" in last
    assert "kept 9 of the 9 demonstrations in " in last, last  # collected by this run
    time.sleep(1)
    assert _processes_with(str(tmp_path / "cache")) == []  # no worker outlived its parent
    stopped = []  # what the rerun must say of each training the signal stopped midway
    for path in policies.glob("*/checkpoint.pt"):
        state = load_checkpoint(path)
        if 0 < state["step"] < state["config"]["steps"]:
            stopped.append(
                f"train: resuming {state['config']['name']} seed {state['seed']} from "
                f"{state['step']} / {state['config']['steps']}"
            )
    assert stopped, "the signal came when no training was midway"
    steps = sorted(int(line.split(" from ")[1].split(" / ")[0]) for line in stopped)
    at = ", ".join(map(str, steps))
    assert f"{len(steps)} stopped at step{'s' * (len(steps) > 1)} {at} of " in last, last
    again = subprocess.run(command, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "results" / "quick" / "table.json").is_file()
    for line in stopped:  # said even where the output is a log, not a terminal
        assert line in again.stderr, again.stderr


def _processes_with(text: str) -> list[int]:
    """Processes whose environment holds ``text`` (Linux /proc; empty elsewhere)."""
    from pathlib import Path

    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if text.encode() in environ.read_bytes():
                found.append(int(environ.parent.name))
        except OSError:
            continue
    return found
