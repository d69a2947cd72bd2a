"""Run-time switches read from the environment."""

from __future__ import annotations

import os
import sys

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


def announce(line: str) -> None:
    """One line, before long work a command was not asked for by name (collecting the dataset,
    training a policy): what, why, roughly how long, how to avoid it. On stderr, beside the bars."""
    print(line, file=sys.stderr, flush=True)


def about(seconds: float) -> str:
    """A rough duration for :func:`announce`: "about 40 s", "about 12 min", "about 2.5 h",
    "about 6 days"."""
    if seconds < 90:
        return f"about {max(seconds, 1):.0f} s"
    if seconds < 5400:
        return f"about {seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"about {seconds / 3600:.1f} h"
    return f"about {seconds / 86400:.0f} days"
