"""Prompt, truthful stops (bimode_edu.runtime.interrupts, bimode_edu.runtime.pool): Ctrl-C, SIGTERM
and a failing job stop the pool at once; the last line says exactly what was kept; nothing leaks.

Every wait here is for a condition (a file, a line) under a generous limit, and every promptness
bound is several times what a stop takes on a two-core machine at load average 5, so that the
tests hold on a busy machine."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bimode_edu.cli import main
from bimode_edu.experiment.stop_latency import BOUND_S, stop_after, wait_for
from bimode_edu.runtime import interrupts
from bimode_edu.runtime.pool import Job, run_jobs

CLI = [sys.executable, "-m", "bimode_edu.cli"]


def _sleep(seconds: float, report=None) -> float:
    """A job that takes ``seconds``, reporting as it goes."""
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        time.sleep(0.05)
        if report is not None:
            report(1)
    return seconds


def _fill_disk(after: float, stamp: str, report=None) -> None:
    """A job that fails as a full disk would, after ``after`` s, noting when (in ``stamp``)."""
    time.sleep(after)
    Path(stamp).write_text(repr(time.time()))
    raise OSError(errno.ENOSPC, "No space left on device", "episode_003.hdf5")


def test_the_first_failing_job_stops_the_others_at_once(tmp_path):
    """A full disk in one worker ends the pool while the other's job has a minute left: the error
    reaches the parent within the bound of the failure (not of the pool's start, which is
    seconds of imports on a busy machine)."""
    stamp = tmp_path / "failed-at"
    jobs = [Job("long", _sleep, (60.0,)), Job("full", _fill_disk, (0.5, str(stamp)))]
    jobs.append(Job("then", _sleep, (9.0,)))
    with pytest.raises(OSError, match="No space left") as caught:
        run_jobs(jobs, workers=2, uses_torch=False)
    assert time.time() - float(stamp.read_text()) < BOUND_S
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == "episode_003.hdf5"
    assert any("in the worker running full" in note for note in caught.value.__notes__)


def test_pool_results_come_back_in_full_and_each_as_it_ends():
    seen = []
    jobs = [Job(f"j{i}", _sleep, (0.1 * i,)) for i in range(5)]
    results = run_jobs(jobs, workers=2, on_result=lambda key, r: seen.append(key))
    assert results == {f"j{i}": pytest.approx(0.1 * i) for i in range(5)}
    assert sorted(seen) == sorted(results)


def test_an_interrupt_swallowed_in_a_callback_still_stops_the_work(capsys):
    """Ctrl-C arriving in a ``__del__`` (where Python can only print "Exception ignored" and go
    on): no notice is printed, and the next check raises it."""
    import threading

    class Dropped:
        def __del__(self) -> None:
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            deadline = time.monotonic() + 30
            while not interrupts.stop_requested() and time.monotonic() < deadline:
                pass  # the handler runs here, inside __del__, at the next bytecode

    # As a terminal starts a command: SIGINT heard (a test run started with `&` ignores it, and
    # handle_signals rightly keeps it so).
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with interrupts.handle_signals():
            Dropped()
            assert interrupts.stop_requested()
            with pytest.raises(KeyboardInterrupt):
                interrupts.check()
    finally:
        signal.signal(signal.SIGINT, before)
    assert "Exception ignored" not in capsys.readouterr().err
    interrupts.reset()


def test_the_line_names_what_each_finished_and_stopped_block_kept(monkeypatch, capsys):
    from bimode_edu import cli

    def builds_then_stops(args):
        with interrupts.keeping(lambda: "45 of the 45 demonstrations in D"):
            pass
        with interrupts.keeping(lambda: None):  # nothing new
            pass
        with interrupts.keeping(interrupts.covering(lambda: "2 finished trainings in P")):
            with interrupts.keeping(lambda: "spoken for by the outer block"):
                raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_rollout", builds_then_stops)
    assert main(["rollout", "--out", "x"]) == 130
    line = capsys.readouterr().err.strip()
    assert line == (
        "bimode-edu rollout: interrupted; kept 45 of the 45 demonstrations in D; "
        "2 finished trainings in P; continue with: bimode-edu rollout --out x"
    )
    monkeypatch.setattr(cli, "_rollout", lambda args: (_ for _ in ()).throw(KeyboardInterrupt))
    assert main(["rollout", "--out", "x"]) == 130  # the first command's words are forgotten
    assert "nothing of it was kept" in capsys.readouterr().err


def test_an_interrupted_training_names_the_checkpoint_it_kept(small, tmp_path, monkeypatch, capsys):
    from bimode_edu.learning import train
    from bimode_edu.learning.policy import load_checkpoint

    real_fit = train._fit

    def stopped_after_a_checkpoint(run, config, train_set, val_set, every, stop_after, *rest):
        real_fit(run, config, train_set, val_set, every, 6, *rest)  # ends after step 6's save
        raise KeyboardInterrupt  # as Ctrl-C during step 7

    monkeypatch.setattr(train, "_fit", stopped_after_a_checkpoint)
    out = tmp_path / "run"
    argv = ["train", "--preset", "quick", "--steps", "20", "--dataset", str(small)]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 130
    step = load_checkpoint(out / "checkpoint.pt")["step"]
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"kept the checkpoint at step {step} of 20 in {out}; continue with:" in line
    assert line.endswith("--resume")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_a_collect_promptly_and_names_the_episodes_it_kept(tmp_path):
    """Ctrl-C (SIGINT to the process group, workers included) while both workers simulate: the
    command ends within the bound, its one line counts the episode files on disk, no worker is
    left, and neither it nor its workers ever held a named semaphore (which kill -9 would leak)."""
    out = tmp_path / "demos"
    argv = ["collect", "--out", str(out), "--demos-per-condition", "1", "--jobs", "2"]
    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
    semaphores: set[str] = set()

    def ready() -> bool:  # an episode is written and another is being simulated
        semaphores.update(_mapped_semaphores())
        return any(out.glob("episode_*.hdf5"))

    stop = stop_after("collect", argv, ready, env, "SIGINT", pause_s=0.5, ready_limit_s=600)
    assert stop.returncode == 130, stop.stderr
    assert stop.latency_s < BOUND_S, stop
    assert not stop.noisy and len(stop.stderr.strip().splitlines()) == 1, stop.stderr
    assert "\r" not in stop.stderr  # no bar in a pipe
    files = sorted(out.glob("episode_*.hdf5"))
    again = "bimode-edu " + " ".join(argv)
    assert stop.last_line == (
        f"bimode-edu collect: interrupted; kept {len(files)} of the 9 demonstrations in {out}; "
        f"continue with: {again}"
    )
    assert stop.leftover_pids == [], [_cmdline(p) for p in stop.leftover_pids]
    assert not list(out.glob(".episode_*.tmp"))
    assert semaphores == set(), f"named semaphores {semaphores}"
    done = subprocess.run([*CLI, *argv], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert len(json.loads((out / "manifest.json").read_text())["episodes"]) == 9


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return f"{pid} (gone)"


def _mapped_semaphores() -> set[str]:
    """Named semaphores (/dev/shm/sem.*) mapped by any process whose command line runs
    bimode_edu or a multiprocessing worker of it."""
    found = set()
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            cmd = (proc / "cmdline").read_bytes()
            if b"bimode_edu" not in cmd and b"multiprocessing" not in cmd:
                continue
            maps = (proc / "maps").read_text()
        except OSError:
            continue
        found |= {line.split()[-1] for line in maps.splitlines() if "/dev/shm/sem." in line}
    return found


def test_sigterm_stops_a_command_as_ctrl_c_does(tmp_path):
    """``kill PID`` (SIGTERM to the command alone) during a wiping trial: one line, code 130.

    The signal goes as the trial's own progress bar first appears, with the whole simulation
    still ahead (the slowest trial: 20,617 ticks, 1.4 s on a two-core AMD EPYC; a pause after
    setting up would meet a finished trial on a machine twice as fast)."""
    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache"), "BIMODE_EDU_PROGRESS": "1"}
    argv = ["wipe", "--speed", "0", "--force", "1", "--out", str(tmp_path / "w")]
    stop = stop_after("wipe", argv, None, env, "SIGTERM", pause_s=0, ready_on_stderr="1 trial:")
    assert stop.returncode == 130, stop
    assert stop.latency_s < BOUND_S and not stop.noisy, stop
    assert stop.last_line == "bimode-edu wipe: interrupted; nothing of it was kept"


_LATE_STOP = """
import atexit, os, signal, sys, time
from bimode_edu import cli

def wipe(args):
    print("the work is done")
    # runs first at exit, before the interpreter's teardown: a stop that comes then
    atexit.register(lambda: (os.kill(os.getpid(), signal.SIGTERM), time.sleep(30)))
    return 0

cli._wipe = wipe
sys.argv = ["bimode-edu", "wipe", "--out", sys.argv[1]]
sys.exit(cli.run())
"""


def test_a_stop_after_the_work_has_ended_says_so_and_keeps_the_commands_exit_code(tmp_path):
    """SIGTERM while the process exits, its work done: not a silent -15 but the command's own
    code at once, with one line saying that what it wrote is complete."""
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", _LATE_STOP, str(tmp_path / "w")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done
    assert time.monotonic() - start < 25  # ended at the signal, not after the 30 s sleep
    assert done.stdout == "the work is done\n"
    assert done.stderr.strip() == (
        "bimode-edu wipe: SIGTERM came after its work had ended; everything it wrote is complete"
    )


def test_a_finished_command_exits_with_its_own_code_through_the_console_entry(tmp_path):
    """``run`` (the console script) ends the process itself after the exit handlers: the code is
    the command's, 0 after work and 2 after a refusal, and nothing is printed twice."""
    env = {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache")}
    ok = subprocess.run(
        [*CLI, "exercises", "list"], env=env, capture_output=True, text=True, timeout=300
    )
    assert ok.returncode == 0, ok.stderr
    bad = subprocess.run(
        [*CLI, "wipe", "--speed", "2"], env=env, capture_output=True, text=True, timeout=300
    )
    assert bad.returncode == 2 and bad.stderr.count("--speed") == 1, bad.stderr


def test_wait_for_says_why_it_gave_up():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    with pytest.raises(RuntimeError, match="exited"):
        wait_for(lambda: False, proc, 5)
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    with pytest.raises(TimeoutError, match="within 0 s"):
        wait_for(lambda: False, proc, 0.2)
    proc.kill()
    proc.wait()


def test_a_signal_the_process_was_started_deaf_to_stays_ignored():
    """A job a script starts with ``&`` ignores SIGINT; the command must not begin to hear it."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.handle_signals():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


def _crash(report=None) -> None:
    os.kill(os.getpid(), signal.SIGKILL)  # as a segfault in C code would end it


def test_a_worker_that_dies_is_named_and_stops_the_pool():
    jobs = [Job("crash", _crash), Job("long", _sleep, (60.0,))]
    start = time.monotonic()
    with pytest.raises(RuntimeError, match="the worker running crash died"):
        run_jobs(jobs, workers=2, uses_torch=False)
    assert time.monotonic() - start < 30.0  # not waiting for the other job's minute


def test_ctrl_c_while_importing_ends_in_one_line_and_a_real_import_error_does_not(
    monkeypatch, capsys
):
    """Ctrl-C during MuJoCo's import reaches us as ImportError("initialization failed")."""
    from bimode_edu import cli

    def interrupted_import():
        interrupts._on_signal_seen(signal.SIGINT)
        raise ImportError("initialization failed")

    monkeypatch.setattr(cli, "build_parser", interrupted_import)
    assert main(["wipe"]) == 130
    assert capsys.readouterr().err.strip() == (
        "bimode-edu: interrupted while starting; nothing was done"
    )

    def broken_import():
        raise ImportError("no module named mujoco")

    monkeypatch.setattr(cli, "build_parser", broken_import)
    with pytest.raises(ImportError, match="no module named"):
        main(["wipe"])


def _unpicklable(report=None):
    return lambda: None  # a lambda does not pickle


def test_a_result_that_cannot_be_sent_back_is_an_error_not_a_dead_worker():
    with pytest.raises(RuntimeError, match="the result of lam cannot be sent back"):
        run_jobs([Job("lam", _unpicklable), Job("other", _sleep, (0.1,))], workers=2)
