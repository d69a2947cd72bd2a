"""Independent jobs on every core: a process pool whose workers use one torch thread each, with
their progress relayed to one bar in the parent.

The trainings and evaluations of an experiment are independent, and at the cpu preset's size a
second intra-op thread buys a training step far less than a second process doing other work
(the engineering notes measure both). So the canonical thread count is one (:data:`THREADS`):
every training and
every evaluation runs with one intra-op torch thread, whether in a worker or alone
(:func:`torch_threads`), and its result depends on its configuration and seed only, not on what
runs beside it.

:func:`run_jobs` runs a list of :class:`Job` in ``workers`` processes (``spawn``: nothing of the
parent's state leaks in), or in this process when ``workers`` is 1. The workers start without the
caller's ``__main__`` (:func:`_without_main`): a spawned process would otherwise run the caller's
script again, and a script without an ``if __name__ == "__main__":`` guard would start the same
work in every worker (and wait forever on the lock its parent holds). A job's function is called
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
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from multiprocessing import get_context
from multiprocessing.connection import wait as connection_wait
from typing import Any

from .interrupts import check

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


def run_jobs(
    jobs: Sequence[Job],
    workers: int,
    bar=None,
    name: str = "jobs",
    on_result: Callable[[str, Any], None] | None = None,
    uses_torch: bool = True,
) -> dict[str, Any]:
    """Run ``jobs`` (in ``workers`` processes, or here when 1) and return their results by key.

    ``bar`` (a tqdm bar whose total is the jobs' summed size, or None) follows their progress;
    a job that resumes is announced as ``name: resuming KEY from DONE / SIZE``;
    ``on_result(key, result)`` is called here as each job finishes. The first job that raises,
    Ctrl-C or SIGTERM stops the rest at once: jobs not started are cancelled and running workers
    are terminated (their work so far is lost; what a job writes, it writes atomically), and
    the error is raised here. ``uses_torch``: the workers import torch and set its canonical
    thread count when they start (a job that needs no torch spares them the import).
    """
    workers = _check_workers(workers)
    for job in jobs:
        if getattr(job.fn, "__module__", None) in ("__main__", "__mp_main__"):
            raise ValueError(
                f"job {job.key!r}: {job.fn.__qualname__} is defined in the __main__ script; "
                "a worker process imports the job's function by its module, so define it in "
                "a module of its own"
            )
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
        with torch_threads() if uses_torch else nullcontext():
            for job in jobs:
                running.add(job.key)
                state.show()

                def report(done: int, note: str = "", key: str = job.key) -> None:
                    check()  # a stop swallowed inside the job's work ends it here
                    progress[key], notes[key] = done, note
                    state.show(throttle=True)

                results[job.key] = job.fn(*job.args, report=report)
                if on_result is not None:
                    on_result(job.key, results[job.key])
                progress[job.key] = job.size
                running.discard(job.key)
                state.show()
        return results
    return _run_in_pool(jobs, workers, state, progress, running, on_result, uses_torch)


def _run_in_pool(jobs, workers, state, progress, running, on_result, uses_torch) -> dict:
    """The pool: ``workers`` spawned processes, each with a pipe of its own to the parent, over
    which it is handed one job at a time and sends back its progress and its result.

    Pipes and nothing else, on purpose: ``concurrent.futures`` and ``multiprocessing`` queues
    hold named semaphores (``/dev/shm/sem.mp-*``) that outlive a process group killed with -9,
    and a pool's shutdown waits for the jobs its workers run; here every stop is the parent's.
    """
    context = get_context("spawn")
    queue = list(jobs)  # not started yet, in order
    size = {j.key: j.size for j in jobs}
    results: dict[str, Any] = {}
    pool: list[_Worker] = []
    try:
        # Workers are born deaf to Ctrl-C (the parent's to handle), and without the caller's
        # script, which they do not need: every job is a function of this package.
        with _ctrl_c_held(), _without_main():
            for _ in range(min(workers, len(jobs))):
                pool.append(_Worker.start(context, uses_torch))
        for worker in pool:
            worker.hand(queue)
        while any(w.key is not None for w in pool):
            busy = [w for w in pool if w.key is not None]
            ready = connection_wait(
                [w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=REFRESH_S
            )
            check()  # a stop swallowed somewhere Python could not raise it
            for worker in busy:
                if worker.conn in ready or worker.conn.poll():
                    _receive(worker, queue, results, progress, running, state, size, on_result)
                elif worker.process.sentinel in ready:
                    raise RuntimeError(
                        f"the worker running {worker.key} died "
                        f"(exit code {worker.process.exitcode})"
                    )
            state.show()
    except BaseException:
        # Ctrl-C, SIGTERM or a job's error: stop every worker now rather than wait for the jobs
        # they are running (what a job writes, it writes atomically: a training's last
        # checkpoint, a demonstration's file, stay whole on disk).
        _stop(pool)
        raise
    for worker in pool:  # all done: each worker is told to end, and reaped
        worker.end()
    return results


def _receive(worker, queue, results, progress, running, state, size, on_result) -> None:
    """Everything ``worker`` has sent: progress, or its job's result (then it gets the next)."""
    while worker.key is not None and worker.conn.poll():
        try:
            kind, key, *payload = worker.conn.recv()
        except (EOFError, OSError):  # the worker is gone (killed, or crashed in C code)
            worker.process.join(timeout=5)
            raise RuntimeError(
                f"the worker running {worker.key} died (exit code {worker.process.exitcode})"
            ) from None
        if kind == "progress":
            progress[key], state.notes[key] = payload
            running.add(key)
        elif kind == "error":
            error, remote = payload
            if remote and hasattr(error, "add_note"):
                error.add_note(f"in the worker running {key}:\n{remote}")
            raise error
        else:
            results[key] = payload[0]
            progress[key] = size[key]
            running.discard(key)
            if on_result is not None:
                on_result(key, results[key])
            worker.hand(queue)


class _Worker:
    """One worker process and the parent's end of its pipe; ``key``: the job it runs, or None."""

    def __init__(self, process, conn) -> None:
        self.process, self.conn, self.key = process, conn, None

    @classmethod
    def start(cls, context, uses_torch: bool) -> _Worker:
        ours, theirs = context.Pipe(duplex=True)
        process = context.Process(
            target=_worker_main, args=(theirs, os.getpid(), uses_torch), daemon=True
        )
        process.start()
        theirs.close()
        return cls(process, ours)

    def hand(self, queue: list) -> None:
        """The next job of ``queue`` to this worker, or none: it is idle then."""
        self.key = None
        if queue:
            job = queue.pop(0)
            self.conn.send((job.fn, job.args, job.key))
            self.key = job.key

    def end(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


def _stop(pool: list[_Worker]) -> None:
    """Terminate every worker at once, not waiting for its job, and reap them all."""
    for worker in pool:
        if worker.process.is_alive():
            worker.process.terminate()
    for worker in pool:
        worker.process.join(timeout=5)
        if worker.process.is_alive():  # deaf to SIGTERM (stuck in C code): the sure way
            worker.process.kill()
            worker.process.join(timeout=5)
        worker.conn.close()


@contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Hold SIGINT back from this thread for the block, and deliver it after: the processes the
    block starts inherit the held signal, so a Ctrl-C while a worker is still starting (before
    it ignores SIGINT) prints no traceback from it."""
    import signal

    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


@contextmanager
def _without_main() -> Iterator[None]:
    """Start processes in the block as if ``__main__`` were an interactive session's.

    A ``spawn`` child first re-imports the parent's ``__main__`` (by its file, or by its module
    name under ``python -m``), which runs a script's top level again; Python's docs ask every
    script to guard that with ``if __name__ == "__main__":``. A script that does not would
    start this very work again in each worker. The workers run only this package's functions,
    so they are started without it: for the block, ``__main__`` shows no ``__file__`` and no
    ``__spec__``, which is how ``multiprocessing.spawn`` sees a notebook or a ``python -``
    session (and then imports nothing)."""
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if main and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        yield
    finally:
        if main is not None:
            main.__dict__.pop("__spec__", None)
            main.__dict__.update(saved)


_CONN = None  # a worker's end of its pipe to the parent


def _worker_main(conn, parent: int, uses_torch: bool) -> None:
    """A worker's life: the canonical thread count, deaf to Ctrl-C (the parent stops it), dead
    with its parent; then the jobs it is handed, one at a time, until it is told to end."""
    import signal
    import traceback

    global _CONN
    _CONN = conn
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)
    if uses_torch:
        import torch

        torch.set_num_threads(THREADS)
    # tqdm guards its bars with a multiprocessing lock, a named semaphore that a worker stopped
    # by the parent would leak; a worker's bars are off anyway, so a thread lock does.
    import threading

    from tqdm.std import tqdm

    tqdm.set_lock(threading.RLock())
    while True:
        try:
            task = conn.recv()
        except EOFError:  # the parent is gone
            return
        if task is None:
            return
        fn, args, key = task
        conn.send(("progress", key, 0, ""))

        def report(done: int, note: str = "", key: str = key) -> None:
            conn.send(("progress", key, int(done), str(note)[:40]))

        try:
            result = fn(*args, report=report)
        except BaseException as err:  # sent whole when it pickles, else as its text
            remote = traceback.format_exc()
            try:
                conn.send(("error", key, err, remote))
            except Exception:
                conn.send(("error", key, RuntimeError(f"{type(err).__name__}: {err}"), remote))
            continue
        try:
            conn.send(("result", key, result))
        except Exception as err:  # a result that does not pickle: say so, not just die
            message = f"the result of {key} cannot be sent back: {type(err).__name__}: {err}"
            conn.send(("error", key, RuntimeError(message), ""))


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
