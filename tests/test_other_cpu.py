"""The published policies work on a CPU that rounds differently from the one they were made on.

The test plays another x86-64 CPU in a subprocess with an empty cache: OpenBLAS's Sandy Bridge
kernels (``OPENBLAS_CORETYPE``), numpy without its SIMD levels above the baseline
(``NPY_DISABLE_CPU_FEATURES``) and torch's plain kernels (``ATEN_CPU_CAPABILITY=default``) — the
knobs that made the same recipe collect other numbers before ``bimode_edu.runtime.repeatable``.
There it collects the 45 demonstrations (which must be the published run's, number for number),
runs the
README's main command on the published evaluations, and evaluates a published policy; a dataset
of another seed is still refused.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from bimode_edu.learning.policy import INDEX_FILE, published_dirs

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in ("x86_64", "amd64"),
    reason="the emulated CPUs are x86-64 ones (OpenBLAS core types, numpy's x86 SIMD levels)",
)

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "book" / "results" / "cpu"


def _other_cpu(cache: Path) -> dict:
    """The environment of a process that computes as another CPU would."""
    from numpy._core import _multiarray_umath as umath

    above_baseline = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]
    return {
        **os.environ,
        "BIMODE_EDU_CACHE": str(cache),
        "OPENBLAS_CORETYPE": "Sandybridge",
        "NPY_DISABLE_CPU_FEATURES": " ".join(above_baseline),
        "ATEN_CPU_CAPABILITY": "default",
    }


def _cli(args: list[str], env: dict, timeout: int = 900) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "bimode_edu.cli", *args, "--no-progress"],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


def _published() -> tuple[Path, dict]:
    root = next(p for p in published_dirs("cpu") if (p / INDEX_FILE).is_file())
    return root, json.loads((root / INDEX_FILE).read_text())["policies"]


def test_another_cpu_collects_the_published_demonstrations_and_uses_the_policies(tmp_path):
    env = _other_cpu(tmp_path / "cache")
    probe = subprocess.run(
        [sys.executable, "-c", "import torch; print(torch.backends.cpu.get_cpu_capability())"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert probe.stdout.strip() == "DEFAULT"  # the knob took: torch computes as another CPU

    # The README's main command, on the published evaluations, from an empty cache.
    out = tmp_path / "results"
    argv = ["reproduce", "--preset", "cpu", "--seeds", "3", "--published-evaluations"]
    run = _cli([*argv, "--out", str(out)], env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "note:" not in run.stderr and "error" not in run.stderr, run.stderr[-3000:]
    ours = json.loads((out / "cpu" / "table.json").read_text())
    committed = json.loads((COMMITTED / "table.json").read_text())
    for key in ("rows", "reference", "demonstrations", "dataset_key"):
        assert ours[key] == committed[key], key

    # The demonstrations it collected are the published run's, number for number.
    from bimode_edu.data.dataset import load_dataset

    dataset = next((tmp_path / "cache" / "datasets").glob("*/manifest.json")).parent
    digest = load_dataset(dataset).digest
    root, policies = _published()
    for name in policies:
        state = json.loads((root / name / "config.json").read_text())["checkpoint"]
        assert state["dataset_digest"] == digest, name

    # A published policy evaluates there (short rollouts: the check is what is tested).
    bimode = next(n for n, p in policies.items() if p["configuration"] == "bimode")
    argv = ["evaluate", "--checkpoint", str(root / bimode), "--seeds", "1", "--time-limit", "3"]
    run = _cli([*argv, "--out", str(tmp_path / "evaluate")], env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "note:" not in run.stderr, run.stderr[-2000:]

    # A dataset of another seed is refused, in one line, before any rollout.
    other = tmp_path / "other-seed"
    collect = _cli(["collect", "--quick", "--seed", "1", "--out", str(other)], env)
    assert collect.returncode == 0, collect.stderr[-2000:]
    run = _cli([*argv, "--dataset", str(other), "--out", str(tmp_path / "refused")], env)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "trained on dataset" in lines[0], run.stderr[-2000:]
