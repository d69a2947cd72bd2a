"""However the library is started, work that needs the worker pool finishes: a script without a
main guard, a ``python -`` here-document, ``python -m``, a script that makes ``spawn`` the default
start method (as on macOS and Windows), and a notebook. Each collects a small dataset into an
empty cache, which starts the pool; before the workers started without the caller's ``__main__``,
the first four hung (each worker re-ran the script and waited on its parent's lock) or died."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: The whole script a newcomer might write: no ``if __name__ == "__main__":`` guard.
SCRIPT = """\
{prelude}from bimode_edu.data.collect import ensure_dataset

folder = ensure_dataset(demos_per_condition=1, seed={seed}, jobs=2, progress=False)
print("DATASET", folder)
"""
#: Seconds a run may take: 9 demonstrations on two workers take about 10 s.
TIMEOUT_S = 240


def _env(tmp_path: Path) -> dict:
    return {**os.environ, "BIMODE_EDU_CACHE": str(tmp_path / "cache"), "PYTHONUNBUFFERED": "1"}


def _check(run: subprocess.CompletedProcess, tmp_path: Path) -> None:
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-2000:]
    assert "waiting" not in out, out[-2000:]  # no worker queued behind its parent's lock
    line = next(x for x in run.stdout.splitlines() if x.startswith("DATASET "))
    manifest = json.loads((Path(line.split(" ", 1)[1]) / "manifest.json").read_text())
    assert len(manifest["episodes"]) == 9


def _run(args: list[str], tmp_path: Path, **kw) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(
            args,
            env=_env(tmp_path),
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
            **kw,
        )
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"{' '.join(args)} hung for {TIMEOUT_S} s: {(err.stderr or '')[-1000:]}")


@pytest.mark.parametrize("how", ["script", "stdin", "module", "spawn-default"], ids=lambda how: how)
def test_a_script_without_a_main_guard_finishes(tmp_path, how):
    seed = {"script": 11, "stdin": 12, "module": 13, "spawn-default": 14}[how]
    prelude = (
        "import multiprocessing\nmultiprocessing.set_start_method('spawn', force=True)\n"
        if how == "spawn-default"
        else ""
    )
    code = SCRIPT.format(prelude=prelude, seed=seed)
    if how == "stdin":
        run = _run([sys.executable, "-"], tmp_path, input=code)
    elif how == "module":
        (tmp_path / "wipe_study.py").write_text(code)
        run = _run([sys.executable, "-m", "wipe_study"], tmp_path, cwd=tmp_path)
    else:
        (tmp_path / "study.py").write_text(code)
        run = _run([sys.executable, str(tmp_path / "study.py")], tmp_path)
    _check(run, tmp_path)


def test_a_notebook_collects_through_the_pool(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))  # the kernel inherits it
    nb = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell(SCRIPT.format(prelude="", seed=15))]
    )
    nbclient.NotebookClient(nb, timeout=TIMEOUT_S, kernel_name="python3").execute()
    text = "".join(o.get("text", "") for o in nb.cells[0].outputs)
    folder = next(x for x in text.splitlines() if x.startswith("DATASET ")).split(" ", 1)[1]
    assert len(json.loads((Path(folder) / "manifest.json").read_text())["episodes"]) == 9


def test_a_job_defined_in_the_main_script_is_refused_at_once():
    from bimode_edu.runtime.pool import Job, run_jobs

    def fn(report=None):
        return 1

    fn.__module__ = "__main__"
    with pytest.raises(ValueError, match="defined in the __main__ script"):
        run_jobs([Job("a", fn), Job("b", fn)], workers=2)
