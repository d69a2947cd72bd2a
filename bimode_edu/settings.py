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
