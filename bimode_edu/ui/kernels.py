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
"""

from __future__ import annotations

import os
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
