"""Run-time switches read from the environment."""

from __future__ import annotations

import os

QUICK_ENV = "BIMODE_EDU_QUICK"


def quick_mode() -> bool:
    """True when ``BIMODE_EDU_QUICK`` is set to 1/true/yes: CI-sized work through the same code."""
    value = os.environ.get(QUICK_ENV, "").strip().lower()
    if value in ("", "0", "false", "no", "off"):
        return False
    if value in ("1", "true", "yes", "on"):
        return True
    raise ValueError(f"{QUICK_ENV}={value!r}: expected 1/true/yes or 0/false/no")


PROGRESS_ENV = "BIMODE_EDU_PROGRESS"


def bar_disable(progress: bool) -> bool | None:
    """tqdm's ``disable`` for a long command's bar: off when not asked for; else shown where a
    person watches (a terminal, a Jupyter kernel) and quiet in a log or a pipe (``None``: tqdm
    checks for a terminal), unless ``BIMODE_EDU_PROGRESS=1`` asks for bars there too."""
    if not progress:
        return True
    if os.environ.get(PROGRESS_ENV, "").strip().lower() in ("1", "true", "yes", "on"):
        return False
    try:
        from IPython import get_ipython
    except ImportError:
        return None
    shell = get_ipython()
    return False if shell is not None and "IPKernelApp" in shell.config else None
