"""The command line: bench prints JSON; teleop writes its artefacts; bad input fails."""

from __future__ import annotations

import json
import os

import pytest

from bimode_edu.cli import main
from bimode_edu.runtime import files

BENCH_KEYS = {
    "sim_steps_per_s_raw",
    "sim_steps_per_s_controlled",
    "controller_overhead_ratio",
    "real_time_factor",
    "batched_env_steps_per_s",
    "episode_real_time_factor",
    "train_samples_per_s",
    "infer_ms_batch1",
    "infer_ms_batch45",
    "train_step_ms_1_thread",
    "train_step_ms_2_threads",
    "pool_train_samples_per_s",
}


def test_bench_json(capsys):
    argv = ["bench", "--json", "--steps", "40", "--repeats", "1", "--no-rollouts", "--no-export"]
    argv.append("--no-collect")  # a minute or two of the 45 demonstrations, not this test's
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert BENCH_KEYS <= set(result)
    for key in BENCH_KEYS:
        assert 0 < result[key] < float("inf"), key
    # What the numbers must say of each other (not how fast they are: two timings taken one after
    # the other on a shared machine can come out in either order, 16361 against 11545 steps/s once)
    ratio = result["sim_steps_per_s_controlled"] / result["sim_steps_per_s_raw"]
    assert result["controller_overhead_ratio"] == pytest.approx(ratio)


def test_bench_rollout_timings(quick_run):
    from bimode_edu.experiment.bench import rollout_timings

    result = rollout_timings(quick_run[1])
    assert {"rollout_1_wall_s", "rollout_45_wall_s"} <= set(result)
    # 45 rollouts side by side share the sim's batched ticks: far less than 45 x one rollout.
    assert (
        result["rollout_1_wall_s"] < result["rollout_45_wall_s"] < 45 * result["rollout_1_wall_s"]
    )


def test_ctrl_c_before_anything_was_kept_says_so_in_one_line(monkeypatch, capsys):
    from bimode_edu import cli

    def interrupted(args):
        raise KeyboardInterrupt

    for command, argv in (("_train", ["train", "--out", "somewhere"]), ("_wipe", ["wipe"])):
        monkeypatch.setattr(cli, command, interrupted)
        assert main(argv) == 130
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"bimode-edu {argv[0]}: interrupted; nothing of it was kept"]


def test_bench_rejects_bad_sizes(capsys):
    assert main(["bench", "--steps", "1"]) == 2
    assert "steps=1" in capsys.readouterr().err


def test_teleop_writes_plots_html_and_metrics(tmp_path, capsys):
    out = tmp_path / "teleop"
    assert main(["teleop", "--quick", "--no-progress", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "tracking.png",
        "force_balance.png",
        "teleop_free.html",
        "teleop_press.html",
        "metrics.json",
    } <= names
    assert not [n for n in names if n.endswith(".tmp")], "no temporary files are left behind"
    metrics = json.loads((out / "metrics.json").read_text())
    assert max(metrics["free_motion"]["tracking_rms_rad"]) <= 0.01
    assert metrics["controller_config"]["kp"] == 400.0
    html = (out / "teleop_press.html").read_text()
    assert "<html" in html.lower() and "animation" in html.lower()


def test_teleop_rejects_a_bad_push_before_running(tmp_path, capsys):
    out = tmp_path / "nothing"
    assert main(["teleop", "--push", "-3", "--out", str(out)]) == 2
    assert "push = -3.0 N" in capsys.readouterr().err
    assert not out.exists()


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    files.write_json(target, {"old": 1})

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        files.write_json(target, {"new": 2})
    assert json.loads(target.read_text()) == {"old": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_quick_mode_parsing(monkeypatch):
    from bimode_edu.runtime.settings import quick_mode

    monkeypatch.setenv("BIMODE_EDU_QUICK", "1")
    assert quick_mode()
    monkeypatch.setenv("BIMODE_EDU_QUICK", "0")
    assert not quick_mode()
    monkeypatch.setenv("BIMODE_EDU_QUICK", "maybe")
    with pytest.raises(ValueError, match="BIMODE_EDU_QUICK='maybe'"):
        quick_mode()


def test_wipe_writes_plot_html_and_summary(tmp_path, capsys):
    out = tmp_path / "wipe"
    assert main(["wipe", "--speed", "1", "--force", "0", "--no-progress", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"episode.png", "episode.html", "summary.json"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["strokes_detected"] == 3
    assert summary["temporal_feature_s"] == pytest.approx(2.0, rel=0.15)
    assert summary["operator"]["seed"] == 0


@pytest.mark.parametrize(
    ("flag", "value", "name"), [("--speed", "1.2", "y_temp"), ("--force", "nan", "y_phys")]
)
def test_wipe_rejects_bad_directives(flag, value, name, capsys, tmp_path):
    assert main(["wipe", flag, value, "--out", str(tmp_path / "x")]) == 2
    assert f"{name} = " in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_train_cli_rejects_unknown_configuration_and_preset(capsys):
    assert main(["train", "--config", "bimodal", "--preset", "quick"]) == 2
    err = capsys.readouterr().err
    assert "--config" in err and "'bimodal'" in err and "'bimode'" in err  # the choices named
    assert main(["train", "--preset", "tpu"]) == 2
    err = capsys.readouterr().err
    assert "--preset" in err and "'tpu'" in err and "'cpu'" in err


def test_train_cli_quick_run(small, tmp_path, capsys):
    out = tmp_path / "run"
    args = [*"train --preset quick --steps 12".split(), "--dataset", str(small), "--out", str(out)]
    assert main([*args, "--no-progress"]) == 0
    assert "latent levels recovered" in capsys.readouterr().out
    assert (out / "checkpoint.pt").is_file() and (out / "losses.json").is_file()
    assert main([*args, "--no-progress"]) == 2  # a finished run is not trained over
    err = capsys.readouterr().err
    assert "a finished run" in err and "--out" in err and str(out) in err


def test_train_cli_sets_the_training_inputs_and_refuses_bad_ones(small, tmp_path, capsys):
    from bimode_edu.learning.policy import load_checkpoint

    out = tmp_path / "copycat"
    args = ["train", "--preset", "quick", "--steps", "4", "--dataset", str(small)]
    off = ["--torque-noise", "0", "--velocity-scale-noise", "0", "--radius-shift", "0"]
    assert main([*args, *off, "--out", str(out), "--no-progress"]) == 0
    config = load_checkpoint(out / "checkpoint.pt")["config"]
    assert (config["torque_noise"], config["velocity_scale_noise"], config["radius_shift"]) == (
        0,
        0,
        0,
    )
    for bad in ("-1", "nan", "strong"):
        assert main([*args, "--torque-noise", bad, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert "--torque-noise" in err and bad in err and ">= 0" in err
    assert not (tmp_path / "x").exists()


def test_rollout_response_writes_the_curves_of_both_axes(quick_run, small, tmp_path, capsys):
    out = tmp_path / "response"
    args = ["rollout", "--checkpoint", str(quick_run[1]), "--dataset", str(small), "--response"]
    opts = ["--seeds", "1", "--first-seed", "100", "--time-limit", "0.5", "--no-progress"]
    assert main([*args, *opts, "--out", str(out)]) == 0
    assert "force directive: worst point" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["rows"]) == 21 and {r["seed"] for r in summary["rows"]} == {100}
    assert set(summary["response"]) == {"temporal", "physical"}
    assert (out / "response.png").stat().st_size > 10_000
    assert main([*args, "--grid", *opts, "--out", str(tmp_path / "both")]) == 2
    assert "--grid and --response" in capsys.readouterr().err


def test_provenance_names_the_commit_a_wheel_was_built_from(tmp_path, monkeypatch):
    """Outside a checkout an installed package reads the commit its wheel recorded; a checkout
    the package runs from wins over it."""
    package = tmp_path / "site-packages" / "bimode_edu"
    package.mkdir(parents=True)
    (package / "_commit.txt").write_text("0123abcd dirty\n")
    monkeypatch.setattr(files, "PACKAGE", package)
    monkeypatch.chdir(tmp_path)  # not a checkout either
    assert files.provenance()["git_commit"] == "0123abcd"
    (package / "_commit.txt").unlink()
    assert files.provenance()["git_commit"] is None


def test_the_wheel_records_its_commit(tmp_path):
    import shutil
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True)
    if shutil.which("git") is None or head.returncode != 0:
        pytest.skip("not built from a git checkout")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path),
            str(root),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("bimode_edu-*.whl")
    with zipfile.ZipFile(wheel) as z:
        recorded = z.read("bimode_edu/_commit.txt").decode().split()
    assert recorded[0] == head.stdout.strip()


def test_bars_show_on_a_terminal_stay_quiet_in_a_log_unless_asked(monkeypatch):
    from bimode_edu.runtime.settings import bar_disable

    monkeypatch.delenv("BIMODE_EDU_PROGRESS", raising=False)
    assert bar_disable(False) is True  # --no-progress
    assert bar_disable(True) is None  # tqdm decides: a terminal shows, a pipe or log does not
    monkeypatch.setenv("BIMODE_EDU_PROGRESS", "1")
    assert bar_disable(True) is False and bar_disable(False) is True


def test_the_recorded_command_names_no_machines_folder(tmp_path, monkeypatch):
    """Provenance records the command with paths under the current folder made relative."""
    from bimode_edu import cli

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "book" / "results"
    monkeypatch.setattr(cli.sys, "argv", ["bimode-edu", "reproduce", "--out", str(out)])
    assert cli._command_line() == "bimode-edu reproduce --out book/results"
    monkeypatch.setattr(cli.sys, "argv", ["bimode-edu", "reproduce", "--out", "/elsewhere/x"])
    assert cli._command_line() == "bimode-edu reproduce --out /elsewhere/x"  # as typed
