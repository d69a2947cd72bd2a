"""Sphinx extension: the book build says where each notebook's time went, and shows a stall.

MyST-NB prints one figure per notebook ("Executed notebook in 313 s"), which cannot tell a kernel
that was slow to start from a cell that hung. In the build's process only, this puts a subclass of
nbclient's ``NotebookClient`` where ``nbclient.execute`` looks it up, which

* prints one line per notebook: the kernel's start (launch to first reply), its slowest cells and
  its shutdown, in seconds (cells are numbered from 0 over all cells, markdown included, as
  nbclient and the ``.ipynb`` file count them);
* when one cell has run for :data:`STALL_S` seconds (and every :data:`STALL_S` after), prints a
  line naming the cell and has the kernel write every thread's Python stack into the build's log:
  the kernel registers :mod:`faulthandler` for ``SIGUSR1`` when it starts, and the signal is sent
  only to a kernel whose handler for it is seen installed (``/proc/PID/status``), since an
  unhandled ``SIGUSR1`` would end the kernel.

Nothing about what a notebook computes changes; only the build's log says more.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import sys
import time
from pathlib import Path

import nbclient.client
from nbclient.client import NotebookClient
from nbclient.util import run_sync

#: A cell that runs this long (s) is reported with the kernel's stacks, and again every STALL_S.
STALL_S = 120.0
#: How many of a notebook's slowest cells its summary line names.
SLOWEST = 3

#: Run in the kernel as it starts (no names are bound in the notebook's namespace).
REGISTER_DUMP = (
    "__import__('faulthandler').register(__import__('signal').SIGUSR1, "
    "file=__import__('sys').__stderr__, all_threads=True)"
)


def _say(text: str) -> None:
    """One line in the build's log (stderr, where MyST-NB's own execution lines go)."""
    print(f"cell timing: {text}", file=sys.stderr, flush=True)


def _seconds(value: float | None) -> str:
    return "—" if value is None else f"{value:.1f} s"


def handles_sigusr1(pid: int) -> bool:
    """Whether process ``pid`` has a handler installed for SIGUSR1 (Linux ``SigCgt``)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    for line in status.splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGUSR1 - 1) & 1)
    return False


class TimedNotebookClient(NotebookClient):
    """A ``NotebookClient`` that times the kernel's start, each cell and the shutdown."""

    stall_s: float = STALL_S

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.extra_arguments = [*self.extra_arguments, f"--IPKernelApp.exec_lines={REGISTER_DUMP}"]
        self._cell_s: dict[int, float] = {}
        self._launched: float | None = None
        self._start_s: float | None = None
        self._shutdown_s: float | None = None

    def _kernel_pid(self) -> int | None:
        provisioner = getattr(self.km, "provisioner", None)
        pid = getattr(provisioner, "pid", None) or getattr(
            getattr(provisioner, "process", None), "pid", None
        )
        return pid if isinstance(pid, int) else None

    async def async_start_new_kernel(self, **kwargs) -> None:
        self._launched = time.monotonic()
        await super().async_start_new_kernel(**kwargs)

    async def async_start_new_kernel_client(self):
        try:
            return await super().async_start_new_kernel_client()
        finally:  # from the kernel's launch to its first reply
            self._start_s = time.monotonic() - (self._launched or time.monotonic())

    async def _watch(self, cell_index: int) -> None:
        ran = 0.0
        while True:
            await asyncio.sleep(self.stall_s)
            ran += self.stall_s
            pid = self._kernel_pid()
            dumped = pid is not None and handles_sigusr1(pid)
            _say(
                f"cell {cell_index} has run {ran:.0f} s"
                + (f"; the kernel's stacks (pid {pid}) follow" if dumped else "")
            )
            if dumped:
                with contextlib.suppress(OSError):  # it may have ended meanwhile
                    os.kill(pid, signal.SIGUSR1)

    async def async_execute_cell(self, cell, cell_index, execution_count=None, store_history=True):
        start = time.monotonic()
        watch = asyncio.ensure_future(self._watch(cell_index))
        try:
            return await super().async_execute_cell(
                cell, cell_index, execution_count=execution_count, store_history=store_history
            )
        finally:
            watch.cancel()
            if cell.cell_type == "code":
                self._cell_s[cell_index] = time.monotonic() - start

    async def _async_cleanup_kernel(self) -> None:
        start = time.monotonic()
        try:
            await super()._async_cleanup_kernel()
        finally:
            self._shutdown_s = time.monotonic() - start

    def summary(self) -> str:
        """Kernel start, slowest cells and shutdown, in seconds, as one line."""
        slow = sorted(self._cell_s.items(), key=lambda kv: -kv[1])[:SLOWEST]
        cells = ", ".join(f"cell {i} {s:.1f} s" for i, s in slow) or "none run"
        return (
            f"kernel start {_seconds(self._start_s)}; {len(self._cell_s)} code cells in "
            f"{sum(self._cell_s.values()):.1f} s, slowest {cells}; "
            f"shutdown {_seconds(self._shutdown_s)}"
        )

    async def async_execute(self, reset_kc: bool = False, **kwargs):
        try:
            return await super().async_execute(reset_kc=reset_kc, **kwargs)
        finally:
            _say(self.summary())

    # The base class binds its own coroutine here; bind this one.
    execute = run_sync(async_execute)


def setup(app):
    nbclient.client.NotebookClient = TimedNotebookClient
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
