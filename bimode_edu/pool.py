"""Independent jobs on every core: a process pool whose workers use one torch thread each, with
their progress relayed to one bar in the parent.

The trainings and evaluations of an experiment are independent, and at the cpu preset's size a
second intra-op thread buys a training step only about 1.4 x, while a second process doing other
work buys nearly 2 x. So the canonical thread count is one (:data:`THREADS`): every training and
every evaluation runs with one intra-op torch thread, whether in a worker or alone
(:func:`torch_threads`), and its result depends on its configuration and seed only, not on what
runs beside it.

:func:`run_jobs` runs a list of :class:`Job` in ``workers`` processes (``spawn``: nothing of the
parent's state leaks in), or in this process when ``workers`` is 1. A job's function is called
as ``fn(*args, report=report)``; ``report(done, note="")`` tells the parent how many of the job's
``size`` units (training steps, say) are done, and the bar shows the sum, with the running jobs
and their progress as its postfix. The bar is refreshed twice a second, so its elapsed time and
rate keep moving during long jobs.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

#: Intra-op torch threads of every training and evaluation (see the module docstring).
THREADS = 1
#: Seconds between refreshes of the bar while jobs run.
REFRESH_S = 0.5


@contextmanager
def torch_threads(n: int = THREADS) -> Iterator[None]:
    """Run the block with ``n`` intra-op torch threads, restoring the previous count after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass
class Job:
    """One independent piece of work: ``fn(*args, report=...)`` in a worker process.

    ``fn`` must be a module-level function (it is pickled by name). ``size`` units make up the
    job on the progress bar, ``done`` of them were done before it started (a resumed training).
    """

    key: str  # a name for the bar and for the result, e.g. "bimode seed 0"
    fn: Callable[..., Any]
    args: tuple = ()
    size: int = 1
    done: int = 0


def default_workers(n_jobs: int) -> int:
    """One worker per CPU core, no more than there are jobs."""
    return max(1, min(os.cpu_count() or 1, n_jobs))


def _check_workers(workers: object) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r}: expected a positive number of processes")
    return workers


def run_jobs(jobs: Sequence[Job], workers: int, bar=None, name: str = "jobs") -> dict[str, Any]:
    """Run ``jobs`` (in ``workers`` processes, or here when 1) and return their results by key.

    ``bar`` (a tqdm bar whose total is the jobs' summed size, or None) follows their progress;
    a job that resumes is announced as ``name: resuming KEY from DONE / SIZE``.
    The first job that raises cancels the ones not started and re-raises in the parent.
    """
    workers = _check_workers(workers)
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError(f"job keys must be unique: {keys}")
    progress = {j.key: j.done for j in jobs}
    running: set[str] = set()
    state = _BarState(bar, jobs, progress, running)
    notes = state.notes
    if bar is not None:
        for job in jobs:
            if 0 < job.done < job.size:  # a stopped training: say where it picks up, even in a log
                bar.write(
                    f"{name}: resuming {job.key} from {job.done} / {job.size}", file=sys.stderr
                )
    if workers == 1 or len(jobs) <= 1:
        results = {}
        with torch_threads():
            for job in jobs:
                running.add(job.key)
                state.show()

                def report(done: int, note: str = "", key: str = job.key) -> None:
                    progress[key], notes[key] = done, note
                    state.show(throttle=True)

                results[job.key] = job.fn(*job.args, report=report)
                progress[job.key] = job.size
                running.discard(job.key)
                state.show()
        return results
    return _run_in_pool(jobs, workers, state, progress, running)


def _run_in_pool(jobs, workers, state, progress, running) -> dict[str, Any]:
    notes = state.notes
    context = get_context("spawn")
    # Progress from the workers, through a pipe each worker receives when it starts. (A pipe, not
    # a multiprocessing.Queue: its semaphores would outlive workers stopped by Ctrl-C. Messages
    # are a few dozen bytes, so each send is one atomic write even with several writers.)
    reader, writer = context.Pipe(duplex=False)
    pool = ProcessPoolExecutor(
        min(workers, len(jobs)),
        mp_context=context,
        initializer=_init_worker,
        initargs=(writer, os.getpid()),
    )
    futures: dict[Future, str] = {
        pool.submit(_call, job.fn, job.args, job.key): job.key for job in jobs
    }
    results = {}
    pending = set(futures)
    try:
        while pending:
            finished, pending = wait(pending, timeout=REFRESH_S, return_when=FIRST_COMPLETED)
            _drain(reader, progress, running, notes)
            for future in finished:
                key = futures[future]
                results[key] = future.result()  # re-raises a worker's error here
                progress[key] = next(j.size for j in jobs if j.key == key)
                running.discard(key)
            state.show()
    except BaseException:
        # Ctrl-C, SIGTERM or a job's error: stop every worker now rather than wait for the jobs
        # they are running (a training's last checkpoint is complete on disk, written atomically).
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        reader.close()
        writer.close()
    pool.shutdown(wait=True)
    return results


def _drain(reader, progress: dict, running: set, notes: dict) -> None:
    while reader.poll():
        key, done, note = reader.recv()
        progress[key], notes[key] = done, note
        running.add(key)


_PROGRESS = None  # a worker's end of the progress pipe


def _init_worker(progress, parent: int) -> None:
    """A worker: the canonical thread count; Ctrl-C is the parent's to handle (it stops the
    workers); and on Linux the worker dies with its parent, even a parent killed with -9."""
    import signal

    import torch

    global _PROGRESS
    _PROGRESS = progress
    torch.set_num_threads(THREADS)
    # tqdm guards its bars with a multiprocessing lock, a semaphore that a worker stopped by the
    # parent would leak; a worker's bars are off anyway, so a thread lock does.
    import threading

    from tqdm.std import tqdm

    tqdm.set_lock(threading.RLock())
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def die_with_parent(parent: int) -> None:
    """In a worker process of ``parent`` (its pid): on Linux, be killed when the parent dies, even
    by ``kill -9`` (which gives the parent no chance to stop its workers); and exit at once if it
    died already, while this worker was still starting. Elsewhere a no-op."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent:  # orphaned before the line above: adopted by another process
            os._exit(1)


def _call(fn, args, key):
    """In a worker: run one job, relaying its progress to the parent."""
    _PROGRESS.send((key, 0, ""))

    def report(done: int, note: str = "") -> None:
        _PROGRESS.send((key, int(done), str(note)[:40]))

    return fn(*args, report=report)


class _BarState:
    """Keeps a bar's count and postfix in step with the jobs' progress."""

    def __init__(self, bar, jobs: Sequence[Job], progress: dict, running: set) -> None:
        self.bar, self.progress, self.running = bar, progress, running
        self.size = {j.key: j.size for j in jobs}
        self.notes: dict[str, str] = {}  # each job's last word (a training's loss)
        self._last = 0.0

    def show(self, throttle: bool = False) -> None:
        if self.bar is None:
            return
        now = time.monotonic()
        if throttle and now - self._last < REFRESH_S:
            return
        self._last = now
        self.bar.n = sum(min(v, self.size[k]) for k, v in self.progress.items())
        parts = []
        for key in sorted(self.running):
            size = self.size[key]
            note = f" {self.notes[key]}" if self.notes.get(key) else ""
            parts.append((key if size <= 1 else f"{key} {self.progress[key]}/{size}") + note)
        self.bar.set_postfix_str(" · ".join(parts), refresh=False)
        self.bar.refresh()
