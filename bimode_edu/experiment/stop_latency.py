"""How long each long command takes to stop after Ctrl-C or SIGTERM (``bimode-edu bench --stops``).

:func:`stop_after` starts one ``bimode-edu`` command in its own session, waits until it is doing
its long work (a file appears, then a pause), sends the signal as a terminal would (Ctrl-C:
SIGINT to the whole process group, workers included; ``kill``: SIGTERM to the command alone)
and times the exit. :func:`stop_latencies` does that for every long command, from a cold cache
(the command first collects the dataset, or trains) and, where the published policies make it
possible, from a warm one.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..runtime.cache import CACHE_ENV

#: Seconds a stop may take on a two-core machine at load average 5 (the tests hold every stop to
#: it; the target, met on an idle machine, is 2 s).
BOUND_S = 10.0


@dataclass
class Stop:
    """One measured stop: the signal, how long the exit took (s), its code and its stderr."""

    name: str
    signal: str
    latency_s: float
    returncode: int | None
    stderr: str
    leftover_pids: list[int] = field(default_factory=list)

    @property
    def last_line(self) -> str:
        lines = [line for line in self.stderr.splitlines() if line.strip()]
        return lines[-1] if lines else ""

    @property
    def noisy(self) -> bool:
        """True if the stop printed Python's noise: a traceback, an "Exception ignored" notice
        or a bare KeyboardInterrupt."""
        lines = self.stderr.splitlines()
        return any(w in self.stderr for w in ("Traceback", "Exception ignored")) or any(
            line.strip() == "KeyboardInterrupt" for line in lines
        )


def wait_for(condition: Callable[[], bool], proc: subprocess.Popen, limit_s: float) -> None:
    """Poll ``condition`` until it holds; raise if ``proc`` exits first or ``limit_s`` passes."""
    deadline = time.monotonic() + limit_s
    while not condition():
        if proc.poll() is not None:
            raise RuntimeError(f"the command exited ({proc.returncode}) before it was ready")
        if time.monotonic() > deadline:
            raise TimeoutError(f"not ready within {limit_s:.0f} s")
        time.sleep(0.05)


def stop_after(
    name: str,
    argv: list[str],
    ready: Callable[[], bool] | None,
    env: dict[str, str],
    sig: str = "SIGINT",
    pause_s: float = 2.0,
    ready_limit_s: float = 600.0,
    exit_limit_s: float = 300.0,
    ready_on_stderr: str | None = None,
) -> Stop:
    """Run ``bimode-edu ARGV``; once ``ready()`` (and, if given, once its stderr shows
    ``ready_on_stderr``: a condition the work itself reports, such as its progress bar) and
    ``pause_s`` more, send ``sig`` (SIGINT to the process group, as Ctrl-C; SIGTERM to the
    command, as ``kill``) and time its exit."""
    import threading

    command = [sys.executable, "-m", "bimode_edu.cli", *argv]
    proc = subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group, as a shell job
        preexec_fn=_as_from_a_terminal,
    )
    chunks: list[bytes] = []  # stderr as it comes (a thread reads it, so a pipe never fills)
    reader = threading.Thread(target=_read_into, args=(proc.stderr, chunks), daemon=True)
    reader.start()

    def condition() -> bool:
        if ready is not None and not ready():
            return False
        return ready_on_stderr is None or ready_on_stderr in _text(chunks)

    try:
        wait_for(condition, proc, ready_limit_s)
        time.sleep(pause_s)
        if proc.poll() is not None:
            reader.join(timeout=exit_limit_s)
            err = _text(chunks)
            return Stop(name, "none (it finished first)", float("nan"), proc.returncode, err)
        start = time.monotonic()
        if sig == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=exit_limit_s)
        latency = time.monotonic() - start
        reader.join(timeout=exit_limit_s)
        err = _text(chunks)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    deadline = time.monotonic() + 3.0  # what is still there then is left behind
    while _group_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    return Stop(name, sig, latency, proc.returncode, err, _group_members(proc.pid))


def _read_into(stream, chunks: list[bytes]) -> None:
    """Append what the binary ``stream`` gives to ``chunks`` as it comes, until it closes."""
    for piece in iter(lambda: stream.read1(4096), b""):
        chunks.append(piece)


def _text(chunks: list[bytes]) -> str:
    return b"".join(chunks).decode("utf-8", errors="replace")


def _as_from_a_terminal() -> None:
    """In the child before it starts: Ctrl-C as a terminal's foreground job gets it. (A job
    started with ``&`` by a script inherits SIGINT ignored, and Python then never raises
    KeyboardInterrupt: a measurement from there would time a command that cannot hear it.)"""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _group_members(pgid: int) -> list[int]:
    """Processes still in process group ``pgid`` (Linux /proc; empty elsewhere)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            found.append(int(stat.parent.name))
    return found


def _exists(pattern: str, root: Path) -> Callable[[], bool]:
    return lambda: any(root.glob(pattern))


def stop_latencies(
    progress: Callable[[str], None] | None = None,
    only: set[str] | None = None,
    each: Callable[[Stop], None] | None = None,
) -> list[Stop]:
    """Every long command (or those named in ``only``) stopped midway, each in a fresh temporary
    folder and cache (the warm ones share one cache holding the 45 demonstrations, collected
    once); ``each(stop)`` as each is measured."""

    say = progress or (lambda line: None)
    stops = []
    with tempfile.TemporaryDirectory(prefix="bimode-stops-") as tmp:
        root = Path(tmp)
        base = dict(os.environ)
        warm = {**base, CACHE_ENV: str(root / "warm")}
        datasets = root / "warm" / "datasets"

        def cold(name: str) -> dict[str, str]:
            return {**base, CACHE_ENV: str(root / f"{name}-cache")}

        scenarios = [
            (
                "collect",
                ["collect", "--out", str(root / "collect")],
                "SIGINT",
                lambda: _exists("plan.json", root / "collect")(),
                cold("collect"),
            ),
            (
                "collect (kill)",
                ["collect", "--out", str(root / "collect-kill")],
                "SIGTERM",
                lambda: _exists("plan.json", root / "collect-kill")(),
                cold("collect-kill"),
            ),
            (
                "rollout (collects first)",
                ["rollout", "--out", str(root / "r-cold")],
                "SIGINT",
                _exists("datasets/*/plan.json", root / "r-cold-cache"),
                cold("r-cold"),
            ),
            (
                "reproduce quick",
                ["reproduce", "--preset", "quick", "--out", str(root / "rep")],
                "SIGINT",
                _exists("policies/*/checkpoint.pt", root / "rep-cache"),
                cold("rep"),
            ),
            (
                "reproduce quick (kill)",
                ["reproduce", "--preset", "quick", "--out", str(root / "rep-kill")],
                "SIGTERM",
                _exists("policies/*/checkpoint.pt", root / "rep-kill-cache"),
                cold("rep-kill"),
            ),
            ("wipe", ["wipe", "--out", str(root / "wipe")], "SIGINT", (root / "wipe").exists, base),
            (
                "teleop",
                ["teleop", "--out", str(root / "teleop")],
                "SIGINT",
                (root / "teleop").exists,
                base,
            ),
        ]

        def measure(name, argv, ready, env, sig, pause_s) -> None:
            if only is not None and name not in only:
                return
            say(f"stopping {name} ...")
            stops.append(stop_after(name, argv, ready, env, sig, pause_s=pause_s))
            if each is not None:
                each(stops[-1])

        for name, argv, sig, ready, env in scenarios:  # (wipe, teleop: their --out is made once
            measure(name, argv, ready, env, sig, 4.0)  # the arguments are checked)
        if only is not None and not only & set(_WARM):
            return stops
        say("collecting the 45 demonstrations for the warm cases ...")
        cli = [sys.executable, "-m", "bimode_edu.cli"]
        collect = [*cli, "collect", "--out", str(datasets / _dataset_key())]
        subprocess.run(collect, env=warm, check=True, capture_output=True)
        for name, argv, ready in _warm_scenarios(root, warm):
            measure(name, argv(), ready, warm, "SIGINT", _WARM[name])
    return stops


def _warm_scenarios(root: Path, env: dict[str, str]) -> list[tuple]:
    """(name, argv(), ready) of the cases that need the 45 demonstrations in the cache ``env``
    names; ``argv`` is called just before the case runs."""

    def evaluate() -> list[str]:  # the published Bi-MoDe as installed in the cache by rollout
        def installed() -> list[Path]:
            return sorted((Path(env[CACHE_ENV]) / "published").glob("bimode-cpu-*/checkpoint.pt"))

        if not installed():
            cli = [sys.executable, "-m", "bimode_edu.cli", "rollout", "--out", str(root / "r0")]
            subprocess.run(cli, env=env, check=True, capture_output=True)
        return ["evaluate", "--checkpoint", str(installed()[0]), "--out", str(root / "evaluate")]

    train = ["train", "--preset", "quick", "--steps", "5000", "--out", str(root / "train")]
    grid = ["rollout", "--grid", "--seeds", "1", "--out", str(root / "grid")]
    return [
        ("train quick", lambda: train, _exists("checkpoint.pt", root / "train")),
        ("rollout", lambda: ["rollout", "--out", str(root / "rollout")], lambda: True),
        ("rollout --grid", lambda: grid, lambda: True),
        ("evaluate", evaluate, lambda: True),
    ]


#: The cases that need the 45 demonstrations (and the published policy), and the seconds each
#: runs before the signal: past loading, into the long work.
_WARM = {"train quick": 2.0, "rollout": 8.0, "rollout --grid": 8.0, "evaluate": 8.0}


def _dataset_key() -> str:
    from ..data.collect import CollectPlan
    from ..runtime import presets

    return CollectPlan(presets.DEMOS_PER_CONDITION["cpu"], 0).key()
