"""Filesystem faults and bad arguments: one line naming the argument or path, exit code 2, before
any work starts, and nothing partial or temporary left behind."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from bimode_edu.cli import main
from bimode_edu.runtime import files

REPO = Path(__file__).resolve().parents[1]


def _leftovers(folder: Path) -> list[str]:
    """Temporary files (ours or h5py's) under ``folder``."""
    return [p.name for p in folder.rglob("*") if p.name.endswith(".tmp") or ".probe-" in p.name]


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line, got {len(lines)}:\n{err}"
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Make every long piece of work fail loudly, so a test shows that a refusal came first."""

    def started(*args, **kwargs):
        raise AssertionError("work started before the arguments were checked")

    import bimode_edu.control.teleop as teleop
    import bimode_edu.data.collect as collect
    import bimode_edu.experiment.reproduce as reproduce
    import bimode_edu.learning.train as train
    import bimode_edu.task.episode as episode

    heavy = [
        (episode, "run_episode"),
        (episode, "run_episodes"),
        (collect, "ensure_dataset"),
        (train, "ensure_policy"),
        (train, "train"),
        (reproduce, "reproduce"),
        (teleop, "free_motion"),
    ]
    for module, name in heavy:
        monkeypatch.setattr(module, name, started)
    monkeypatch.setattr(collect, "_run_batch", started)


# ----------------------------------------------------------------------------- the output folder
@pytest.mark.parametrize(
    "argv",
    [
        ["wipe"],
        ["teleop"],
        ["collect"],
        ["train", "--preset", "quick"],
        ["rollout", "--time-limit", "5"],
        ["reproduce", "--preset", "quick"],
    ],
    ids=lambda a: a[0],
)
def test_an_out_that_is_a_file_is_refused_before_any_work(argv, tmp_path, capsys, no_work):
    target = tmp_path / "afile"
    target.write_text("keep me")
    assert main([*argv, "--out", str(target), "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--out {target}: exists and is not a folder" in line
    assert target.read_text() == "keep me"


@pytest.mark.parametrize(
    ("fault", "reason"),
    [(errno.EROFS, "Read-only file system"), (errno.EACCES, "Permission denied")],
)
@pytest.mark.parametrize(
    "argv", [["wipe"], ["collect"], ["train", "--preset", "quick"]], ids=lambda a: a[0]
)
def test_an_out_that_cannot_be_written_is_refused_before_any_work(
    argv, fault, reason, tmp_path, monkeypatch, capsys, no_work
):
    # As root, chmod does not bite and a read-only mount needs privileges: the probe is refused
    # as the kernel would refuse it.
    def refused(*args, dir=None, **kwargs):
        raise OSError(fault, os.strerror(fault), str(Path(dir) / ".bimode-edu-probe-x"))

    monkeypatch.setattr(files.tempfile, "mkstemp", refused)
    out = tmp_path / "deep" / "out"
    assert main([*argv, "--out", str(out), "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--out {out}: cannot be created (in {tmp_path}): {reason}" in line
    assert not (tmp_path / "deep").exists()


def test_check_output_dir_on_a_real_unwritable_folder(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into a read-only folder anyway; see the mocked tests above")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    with pytest.raises(files.OutputLocationError, match="cannot be written: Permission denied"):
        files.check_output_dir(locked)


def test_too_little_free_space_is_refused_before_collecting(tmp_path, monkeypatch, capsys, no_work):
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(files.shutil, "disk_usage", lambda p: usage._replace(free=3_000_000))
    out = tmp_path / "demos"
    assert main(["collect", "--out", str(out), "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--out {out}: 3.0 MB free, about" in line and "MB needed" in line
    assert not out.exists()


# ------------------------------------------------------------------------------------ disk full
def test_a_full_disk_while_writing_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    files.write_json(target, {"old": 1})

    def full(self, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(files.DiskFullError) as caught:
        files.write_json(target, {"new": 2})
    assert caught.value.filename == str(target) and "the disk is full" in str(caught.value)
    monkeypatch.undo()
    assert json.loads(target.read_text()) == {"old": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_collect_on_a_full_disk_ends_in_one_line_without_temp_files(tmp_path, monkeypatch, capsys):
    real = Path.write_bytes

    def full_for_episodes(self, data):
        if self.name.startswith(".episode_"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_for_episodes)
    out = tmp_path / "demos"
    argv = ["collect", "--out", str(out), "--demos-per-condition", "1", "--jobs", "1"]
    assert main([*argv, "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out / 'episode_000.hdf5'}: the disk is full" in line
    assert _leftovers(out) == [] and not list(out.glob("episode_*"))


def _mount_tmpfs(where: Path, size: str) -> bool:
    if os.geteuid() != 0 or not sys.platform.startswith("linux") or not shutil.which("mount"):
        return False
    where.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True
    )
    return done.returncode == 0


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_disk_that_fills_up_during_collect_on_a_real_tmpfs(jobs, tmp_path):
    """The disk fills (a ballast file) after the free-space check: h5py never writes to it, so
    nothing crashes (before: a segfault with --jobs 1, a broken pool with --jobs 2)."""
    mnt = tmp_path / "tmpfs"
    if not _mount_tmpfs(mnt, "32m"):
        pytest.skip("mounting a tmpfs needs root on Linux")
    try:
        out = mnt / "demos"
        env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
        cli = [sys.executable, "-m", "bimode_edu.cli"]
        options = ["--demos-per-condition", "1", "--jobs", jobs, "--no-progress"]
        command = [*cli, "collect", "--out", str(out), *options]
        proc = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 600  # a condition, with a limit generous on a busy machine
        while not (out / "plan.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        free = shutil.disk_usage(mnt).free
        (mnt / "ballast").write_bytes(b"\0" * (free - 500_000))  # leave 0.5 MB: one episode fails
        _, err = proc.communicate(timeout=900)
        assert proc.returncode == 2, err
        line = _one_line(err)
        assert "the disk is full" in line and "episode_" in line
        assert _leftovers(out) == []
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


# ------------------------------------------------------------------------- counts and arguments
@pytest.mark.parametrize(
    ("argv", "argument", "minimum"),
    [
        (["collect", "--demos-per-condition", "0"], "--demos-per-condition", 1),
        (["collect", "--jobs", "0"], "--jobs", 1),
        (["collect", "--jobs", "-3"], "--jobs", 1),
        (["collect", "--seed", "-1"], "--seed", 0),
        (["reproduce", "--jobs", "0"], "--jobs", 1),
        (["reproduce", "--seeds", "-2"], "--seeds", 1),
        (["rollout", "--seeds", "0", "--grid"], "--seeds", 1),
        (["evaluate", "--checkpoint", "x.pt", "--seeds", "0"], "--seeds", 1),
        (["train", "--steps", "0"], "--steps", 1),
        (["bench", "--repeats", "0"], "--repeats", 1),
        (["wipe", "--seed", "two"], "--seed", 0),
    ],
)
def test_zero_and_negative_counts_are_refused_with_the_allowed_range(
    argv, argument, minimum, capsys, no_work
):
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"argument {argument}:" in line and f"expected an integer >= {minimum}" in line
    assert f"(see bimode-edu {argv[0]} --help)" in line


@pytest.mark.parametrize("value", ["0", "-1", "inf", "nan", "soon"])
def test_a_time_limit_that_is_not_positive_is_refused_before_anything_is_built(
    value, tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    assert main(["rollout", f"--time-limit={value}", "--out", str(tmp_path / "r")]) == 2
    assert "argument --time-limit:" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "cache").exists() and not (tmp_path / "r").exists()


def test_an_unknown_device_is_refused_before_the_dataset_is_collected(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    for argv in (["train", "--device", "tpu"], ["reproduce", "--device", "tpu"]):
        assert main([*argv, "--out", str(tmp_path / "t"), "--no-progress"]) == 2
        assert "device = 'tpu'" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "cache").exists()


def test_library_collect_refuses_zero_jobs(tmp_path):
    from bimode_edu.data.collect import collect

    with pytest.raises(ValueError, match="jobs = 0: expected a positive number"):
        collect(tmp_path, demos_per_condition=1, jobs=0, progress=False)
    with pytest.raises(ValueError, match="demos_per_condition = 0"):
        collect(tmp_path, demos_per_condition=0, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_resume_with_nothing_to_resume_says_so_and_trains_from_scratch(small, tmp_path, capsys):
    out = tmp_path / "run"
    argv = "train --preset quick --steps 3 --resume --no-progress".split()
    argv += ["--dataset", str(small), "--out", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert (
        f"--resume: {out} holds no checkpoint.pt, so nothing to resume; training from step 0" in err
    )
    assert (out / "checkpoint.pt").is_file()


def test_a_resume_refusal_names_the_fields_that_differ(quick_run, small, tmp_path, capsys):
    config, path = quick_run
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(path, out / "checkpoint.pt")
    argv = "train --preset quick --steps 7 --seed 3 --resume --no-progress".split()
    argv += ["--out", str(out), "--dataset", str(small)]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out / 'checkpoint.pt'}: cannot resume, it was trained with" in line
    assert f"steps {config.steps}, not 7" in line and "seed 0, not 3" in line


def test_a_truncated_plan_is_refused_naming_the_file(tmp_path, capsys):
    out = tmp_path / "demos"
    out.mkdir()
    (out / "plan.json").write_text('{"dataset_key": "4866815a2')
    assert main(["collect", "--out", str(out), "--no-progress"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out / 'plan.json'}: not a readable plan" in line and "delete it" in line


# ---------------------------------------------------------------------------------- checkpoints
@pytest.fixture
def mismatched(quick_run, tmp_path) -> Path:
    """A checkpoint whose stored configuration says d_model is twice what its weights are."""
    import torch

    _, path = quick_run
    state = torch.load(path, weights_only=True)
    state["config"] = {**state["config"], "d_model": 2 * state["config"]["d_model"]}
    bad = tmp_path / "mismatch.pt"
    torch.save(state, bad)
    return bad


@pytest.mark.parametrize("command", ["evaluate", "rollout"])
def test_a_checkpoint_whose_weights_do_not_fit_its_config(
    command, mismatched, small, tmp_path, capsys
):
    out = tmp_path / "out"
    paths = ["--checkpoint", str(mismatched), "--dataset", str(small), "--out", str(out)]
    argv = [command, *paths, "--no-progress"]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{mismatched}: its weights do not fit its stored configuration (size mismatch" in line


@pytest.mark.parametrize("command", ["evaluate", "rollout"])
def test_a_missing_checkpoint_is_refused_naming_the_option(command, tmp_path, capsys, no_work):
    missing = tmp_path / "nope.pt"
    argv = [command, "--checkpoint", str(missing), "--out", str(tmp_path / "o"), "--no-progress"]
    assert main(argv) == 2
    assert f"--checkpoint {missing}: does not exist" in _one_line(capsys.readouterr().err)


def test_an_unexpected_exception_still_shows_its_traceback(monkeypatch):
    from bimode_edu import cli

    def bug(args):
        raise KeyError("a bug should look like a bug")

    monkeypatch.setattr(cli, "_wipe", bug)
    with pytest.raises(KeyError):
        main(["wipe", "--out", "somewhere"])


# ---------------------------------------------------------------------------- saturation, orphans
def test_a_saturating_controller_is_reported_in_the_recording_and_metrics(tmp_path, monkeypatch):
    from bimode_edu.control import teleop
    from bimode_edu.control.bilateral import BilateralConfig
    from bimode_edu.control.sim import ControllerSaturationWarning

    with pytest.warns(ControllerSaturationWarning, match=r"sat at the 4.1 Nm limit on \d"):
        run = teleop.free_motion(duration=1.0, config=BilateralConfig(kp=1e7))
    assert run.metrics["saturation_fraction"] > 0.5 and len(run.recording.warnings) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", ControllerSaturationWarning)
        calm = teleop.free_motion(duration=1.0)
    assert calm.recording.warnings == [] and calm.metrics["saturation_fraction"] < 0.5

    stiff = teleop.free_motion

    def free_motion(**kwargs):
        return stiff(**kwargs, config=BilateralConfig(kp=1e7))

    monkeypatch.setattr(teleop, "free_motion", free_motion)
    out = tmp_path / "teleop"
    with pytest.warns(ControllerSaturationWarning):
        assert main(["teleop", "--quick", "--no-progress", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["warnings"]) == 1 and metrics["warnings"][0].startswith("free motion: ")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_collect_workers_die_with_a_killed_parent(tmp_path):
    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
    cli = [sys.executable, "-m", "bimode_edu.cli"]
    options = "--demos-per-condition 1 --jobs 2 --no-progress".split()
    command = [*cli, "collect", "--out", str(tmp_path / "demos"), *options]
    proc = subprocess.Popen(command, env=env, stderr=subprocess.DEVNULL)
    workers: list[str] = []
    deadline = time.monotonic() + 600
    while len(workers) < 2 and time.monotonic() < deadline:  # the two workers (and a tracker)
        time.sleep(0.2)
        found = subprocess.run(
            ["pgrep", "-f", "-P", str(proc.pid), "multiprocessing"], capture_output=True, text=True
        )
        workers = found.stdout.split()
    assert len(workers) >= 2, "the pool did not start"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        alive = [w for w in workers if _alive(int(w))]
        if not alive:
            break
        time.sleep(0.2)
    for w in alive:
        os.kill(int(w), signal.SIGKILL)
    assert alive == [], f"workers {alive} outlived their parent"


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "zombie" not in status and "(dead)" not in status


_HOLD_LOCK = """
import sys, time
from pathlib import Path
from bimode_edu.runtime.files import file_lock

lock, log, go = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
def note(word):
    with open(log, "a") as f:
        f.write(f"{word} {time.monotonic():.3f}\\n")
with file_lock(lock, waiting=lambda: note("waiting")):
    note("locked")
    deadline = time.monotonic() + 120
    while not go.exists() and time.monotonic() < deadline:  # hold until told to let go
        time.sleep(0.05)
    note("released")
"""


def test_the_cache_lock_makes_a_second_process_wait_for_the_first(tmp_path):
    """Two processes take the same lock (runtime.files.file_lock, the cache's lock): the second is
    told it waits, and holds the lock only after the first let it go, never both at once."""
    lock, first, second = tmp_path / "locks" / "x.lock", tmp_path / "first", tmp_path / "second"
    run = [sys.executable, "-c", _HOLD_LOCK, str(lock)]
    go = tmp_path / "go"

    def until(log: Path, word: str, proc: subprocess.Popen) -> None:
        deadline = time.monotonic() + 120
        while not (log.exists() and word in log.read_text()):
            assert proc.poll() is None and time.monotonic() < deadline, f"never {word}"
            time.sleep(0.05)

    a = subprocess.Popen([*run, str(first), str(go)])
    until(first, "locked", a)
    b = subprocess.Popen([*run, str(second), str(go)])
    until(second, "waiting", b)  # the first still holds it: the second says so and waits
    time.sleep(0.5)
    assert "locked" not in second.read_text()
    go.touch()
    assert a.wait(timeout=120) == 0 and b.wait(timeout=120) == 0

    def at(log: Path) -> dict[str, float]:
        return {w: float(t) for w, t in (line.split() for line in log.read_text().splitlines())}

    one, two = at(first), at(second)
    assert "waiting" not in one and "waiting" in two, (one, two)
    assert two["locked"] >= one["released"], (one, two)


def test_resume_onto_an_unreadable_checkpoint_is_refused_before_the_dataset(
    quick_run, tmp_path, capsys, no_work
):
    """``train --resume`` reads the checkpoint it is to go on from before any work (an empty
    cache would first collect the demonstrations, half a minute): here one cut short."""
    _, path = quick_run
    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.pt").write_bytes(path.read_bytes()[:20000])
    argv = ["train", "--preset", "quick", "--out", str(out), "--resume"]
    assert main(argv) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith(
        f"bimode-edu train: error: {out / 'checkpoint.pt'}: cannot be read as a checkpoint ("
    ), line


def test_resume_with_another_seed_is_refused_before_the_dataset(
    quick_run, tmp_path, capsys, no_work
):
    _, path = quick_run
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(path, out / "checkpoint.pt")
    argv = ["train", "--preset", "quick", "--steps", "40", "--seed", "3", "--out", str(out)]
    assert main([*argv, "--resume"]) == 2
    line = capsys.readouterr().err.strip()
    assert line == (
        f"bimode-edu train: error: {out / 'checkpoint.pt'}: cannot resume, it was trained with "
        "seed 0, not 3"
    )
