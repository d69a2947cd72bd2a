"""What a person sees around long work: one line before a command builds what it was not asked
for by name (the dataset, a policy), and no progress bar in a log or a pipe."""

from __future__ import annotations

import subprocess
import sys

from bimode_edu.data import collect
from bimode_edu.learning import train
from bimode_edu.learning.model import PolicyConfig


def test_a_missing_dataset_is_announced_before_it_is_collected(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    calls = []
    monkeypatch.setattr(collect, "collect", lambda folder, *a, **k: calls.append(folder))
    folder = collect.ensure_dataset(5, progress=True, jobs=2)
    line = capsys.readouterr().err.strip()
    assert calls == [folder] and "\n" not in line
    assert "The 45 demonstrations" in line and str(folder) in line and "on 2 core(s)" in line
    assert "about 2 min" in line  # 45 x 4 s of one core over 2 cores: 90 s
    collect.ensure_dataset(5, progress=False, jobs=2)  # asked to be quiet: nothing said
    assert capsys.readouterr().err == ""


def test_a_missing_policy_is_announced_before_it_is_trained(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(train, "ensure_dataset", lambda *a, **k: tmp_path / "data" / ("0" * 16))
    trained = []
    monkeypatch.setattr(train, "train", lambda config, data, out, **k: trained.append(out))
    config = PolicyConfig.named("bimode", "cpu")
    train.ensure_policy(config, seed=2, progress=True, retrain=True)
    line = capsys.readouterr().err.strip()
    assert len(trained) == 1 and "\n" not in line
    assert line.startswith("bimode (cpu preset, seed 2): the cache has no finished run for")
    assert f"({config.steps} steps, about" in line and str(trained[0]) in line


def _quiet_in_a_pipe(argv: list[str]) -> subprocess.CompletedProcess:
    done = subprocess.run(
        [sys.executable, "-m", "bimode_edu.cli", *argv], capture_output=True, text=True, check=True
    )
    for bar in ("\r", "tick/s", "step/s", "it/s", "demo/s"):
        assert bar not in done.stderr, (argv[0], done.stderr[-300:])
    return done


def test_a_wiping_trial_writes_no_bar_into_a_pipe(tmp_path):
    """A log or a pipe gets the result line, not a progress bar's carriage returns."""
    done = _quiet_in_a_pipe(["wipe", "--speed", "1", "--out", str(tmp_path)])
    assert "3 strokes" in done.stdout


def test_teleop_and_train_write_no_bar_into_a_pipe(small, tmp_path):
    """(collect and reproduce: their own stop tests read their stderr the same way.)"""
    _quiet_in_a_pipe(["teleop", "--quick", "--out", str(tmp_path / "teleop")])
    argv = ["train", "--preset", "quick", "--steps", "20", "--dataset", str(small)]
    _quiet_in_a_pipe([*argv, "--out", str(tmp_path / "train")])


def test_two_collects_into_one_folder_take_turns(tmp_path):
    """The second waits for the first (saying so in one line) and then finds every episode
    finished, instead of simulating all of them again."""
    import json
    import os
    import time

    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
    out = tmp_path / "demos"
    argv = [sys.executable, "-m", "bimode_edu.cli", "collect", "--quick", "--out", str(out)]
    first = subprocess.Popen([*argv, "--jobs", "1"], env=env, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not (out / "plan.json").is_file():  # the first holds the lock and has started
            assert first.poll() is None and time.monotonic() < deadline, "the first never started"
            time.sleep(0.2)
        second = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    finally:
        first.wait(timeout=600)
    assert first.returncode == 0 and second.returncode == 0, second.stderr[-500:]
    assert f"another process is making the demonstrations in {out}; waiting" in second.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["episodes"]) == 9
    assert manifest["wall_s_this_run"] < 5.0, manifest["wall_s_this_run"]  # nothing left to do


def _leverage_report(departure: dict[str, tuple[float, float]]) -> dict:
    """A teacher-forced report whose departure (demonstrated, predicted) per speed command is
    ``departure``; every other phase as demonstrated."""
    commands = list(departure)

    def phase(values: dict[str, tuple[float, float]]) -> dict:
        return {
            "by_command": {
                c: {"demonstrated": d, "predicted": p, "ratio": p / d}
                for c, (d, p) in values.items()
            },
            "leverage": 2.0,
            "demonstrated_leverage": 2.0,
        }

    cruise = {c: (0.1 * (1 + i), 0.1 * (1 + i)) for i, c in enumerate(commands)}
    press = {c: (0.3 * (1 + i), 0.3 * (1 + i)) for i, c in enumerate(commands)}
    return {
        "on": "training",
        "chunk_fidelity": {
            "by_speed": {c: {"ratio_0.5s": 1.0, "ratio_0.1s": 1.0} for c in commands},
            "all": {"l1": 0.1},
        },
        "directive_leverage": {
            "temporal": {"departure": phase(departure), "cruise": phase(cruise)},
            "physical": {"press": phase(press), "stroke": phase(press)},
        },
    }


def test_a_ratio_over_a_near_zero_demonstration_is_not_shown():
    """The quick preset's standing start moves 0.0002 rad: predicted over it read -601."""
    from bimode_edu.evaluation.results import teacher_forced_markdown, teacher_forced_summary

    report = _leverage_report({"0": (0.0002, -0.12), "0.5": (0.05, 0.06), "1": (0.2, 0.19)})
    row = {"label": "Bi-MoDe", "preset": "cpu", "teacher_forced": teacher_forced_summary([report])}
    text = teacher_forced_markdown([row])
    line = next(x for x in text.splitlines() if x.startswith("| Bi-MoDe") and "1.20" in x)
    assert line.split(" | ")[1] == "—" and "-600" not in text
    assert "— (departure, speed 0): the demonstrated value is near zero" in text
    quick = teacher_forced_markdown([{**row, "preset": "quick"}])
    assert "Not shown for the quick preset" in quick and "1.20" not in quick


def test_the_train_line_shows_no_leverage_it_cannot_mean():
    from bimode_edu.evaluation.results import teacher_forced_line

    report = _leverage_report({"0": (0.0002, -0.12), "0.5": (0.05, 0.06), "1": (0.2, 0.19)})
    line = teacher_forced_line(report, "cpu")
    assert "departure by speed command 0: —, 0.5: 1.20, 1: 0.95" in line
    quick = teacher_forced_line(report, "quick")
    assert "departure" not in quick and "not shown" in quick
