"""Sphinx extension: the kernels that execute the book's notebooks start and stop quietly.

MyST-NB executes each notebook through nbclient with jupyter_client's ``AsyncKernelManager``, and
offers no setting for it: nbclient looks the class up as ``jupyter_client.AsyncKernelManager`` when
it starts a kernel, so this extension puts its own subclass there (in the build's process only).
Two of that manager's defaults made every book build print alarming lines that said nothing about
the notebooks:

* it connects over TCP, and ipykernel 7 warns "Kernel is running over TCP without encryption" once
  per notebook. Here the kernels use IPC (local Unix sockets beside the connection file in
  Jupyter's runtime folder), which ipykernel recommends and which nothing off this machine reaches;
* before asking a kernel to shut down it sends SIGINT (``KernelManager._async_shutdown_kernel``),
  and a kernel still finishing its last request (matplotlib's inline backend drawing the last
  cell's figure) reports "ERROR | KeyboardInterrupt caught in kernel" — after every cell has
  succeeded. Here the shutdown is asked for without that interrupt; a kernel that does not answer
  is still killed after jupyter_client's wait, and an interrupt on a cell timeout is unchanged.
"""

from __future__ import annotations

import jupyter_client

from bimode_edu.ui.kernels import QuietKernelManager as BookKernelManager


def setup(app):
    jupyter_client.AsyncKernelManager = BookKernelManager
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
