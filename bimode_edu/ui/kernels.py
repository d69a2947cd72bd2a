"""A Jupyter kernel manager that starts and stops kernels quietly: the one the book's build and
``bimode-edu exercises grade`` execute notebooks with.

jupyter_client's defaults make every run print lines that say nothing about the notebooks: it
connects over TCP, and ipykernel 7 warns "Kernel is running over TCP without encryption" once per
kernel; and before asking a kernel to shut down it sends SIGINT, which a kernel still finishing its
last request reports as "KeyboardInterrupt caught in kernel". This manager uses IPC (local Unix
sockets beside the connection file in Jupyter's runtime folder), which ipykernel recommends and
which nothing off this machine reaches, and shuts down without that interrupt; a kernel that does
not answer is still killed after jupyter_client's wait, and an interrupt on a cell timeout is
unchanged.

The grader (:mod:`bimode_edu.exercises.grader`) also starts its kernels with their stdout and
stderr sent to a log file (``start_kernel(stdout=..., stderr=...)``, passed on to ``Popen``), so
that a cell writing to file descriptor 1 does not reach the grader's output, and ends each with
:meth:`QuietKernelManager.kill_now`: the kernel's whole process group killed at once, also while a
Ctrl-C unwinds.
"""

from __future__ import annotations

import os
import signal
import uuid
from pathlib import Path

from jupyter_client.manager import AsyncKernelManager
from traitlets import CaselessStrEnum


class QuietKernelManager(AsyncKernelManager):
    """A ``KernelManager`` over IPC that does not interrupt a kernel it is shutting down."""

    transport = CaselessStrEnum(["tcp", "ipc"], default_value="ipc", config=True)

    def _ip_default(self) -> str:
        # An absolute socket path: jupyter_client's default for IPC is relative ("kernel-ipc"),
        # and the kernel runs in the notebook's folder while this process does not.
        from jupyter_core.paths import jupyter_runtime_dir

        folder = Path(jupyter_runtime_dir())
        folder.mkdir(parents=True, exist_ok=True)
        return str(folder / f"bimode-{os.getpid()}-{uuid.uuid4().hex[:8]}-ipc")

    async def _async_interrupt_kernel(self) -> None:
        if self.shutting_down:  # the interrupt jupyter_client sends before every shutdown
            return
        await super()._async_interrupt_kernel()

    def kill_now(self) -> None:
        """Kill the kernel and every process left in its process group (SIGKILL), then remove its
        connection file and sockets. Synchronous, so that it runs even where no event loop does
        (a Ctrl-C unwinding); a kernel already gone is no error. jupyter_client starts each
        kernel in a session of its own, so the group is never this process's."""
        provisioner = self.provisioner
        process = getattr(provisioner, "process", None)
        pgid = getattr(provisioner, "pgid", None)
        if pgid and pgid != os.getpgrp() and hasattr(os, "killpg"):
            try:
                os.killpg(pgid, signal.SIGKILL)
            except OSError:
                pass
        if process is not None:
            try:
                process.kill()
                process.wait(timeout=5)
            except Exception:  # already reaped, or a process that will not die: nothing more to do
                pass
        self.cleanup_connection_file()
        self.cleanup_ipc_files()
