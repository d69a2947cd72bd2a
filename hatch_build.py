"""Hatchling build hook: a wheel records the git commit it was built from.

It writes ``bimode_edu/_commit.txt`` into the wheel (the commit, and ``dirty`` when tracked files
had uncommitted changes), so that an installed package's ``provenance.json`` names its code even
when it runs outside a checkout. Built where git or the checkout is missing (an sdist), nothing is
written and provenance falls back as before.
"""

from __future__ import annotations

import os
import subprocess
import tempfile

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


def _git(root: str, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


class CommitHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict) -> None:
        commit = _git(self.root, "rev-parse", "HEAD")
        if not commit:
            return
        dirty = bool(_git(self.root, "status", "--porcelain", "--untracked-files=no"))
        fd, path = tempfile.mkstemp(prefix="bimode-edu-commit-", suffix=".txt")
        with os.fdopen(fd, "w") as f:
            f.write(commit + (" dirty" if dirty else "") + "\n")
        build_data["force_include"][path] = "bimode_edu/_commit.txt"
