"""The book's configuration and its offline check (``book/_ext/offline.py``) on known pages."""

from __future__ import annotations

import importlib.util
import json
import os
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _offline():
    spec = importlib.util.spec_from_file_location("offline", ROOT / "book" / "_ext" / "offline.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_offline_check_finds_missing_files_and_network_loads(tmp_path):
    (tmp_path / "cpu").mkdir()
    (tmp_path / "cpu" / "scene.html").write_text("<html></html>")
    (tmp_path / "fig.png").write_bytes(b"\x89PNG")
    (tmp_path / "page.html").write_text(
        '<img src="fig.png"><img src="gone.png"><iframe src="cpu/scene.html#view"></iframe>'
        '<iframe src="cpu/other.html"></iframe><script src="https://cdn.example/x.js"></script>'
        '<link rel="stylesheet" href="//fonts.example/f.css"><a href="https://arxiv.org">paper</a>'
        '<a href="#top">top</a><a href="mailto:a@b.c">mail</a><img src="data:image/png;base64,AA">'
    )
    found = _offline().problems(tmp_path)
    assert len(found) == 4, found
    assert any("gone.png" in f and "missing file" in f for f in found)
    assert any("cpu/other.html" in f and "missing file" in f for f in found)
    assert any("cdn.example" in f and "network" in f for f in found)
    assert any("fonts.example" in f and "network" in f for f in found)


def test_the_toc_holds_every_notebook_and_the_results():
    toc = yaml.safe_load((ROOT / "book" / "_toc.yml").read_text())
    files = [c["file"] for part in toc["parts"] for c in part["chapters"]]
    notebooks = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert [f"notebooks/{n}" for n in notebooks] == [f for f in files if f.startswith("notebooks/")]
    assert len(notebooks) == 8 and "results" in files and toc["root"] == "intro"
    # book/notebooks/ is written at each build, the notebooks with their exercises solved
    config = yaml.safe_load((ROOT / "book" / "_config.yml").read_text())
    assert "exercises" in config["sphinx"]["local_extensions"]
    for name in ("table.md", "adherence.png", "rollout_force_0.5.html", "provenance.json"):
        assert (ROOT / "book" / "results" / "cpu" / name).is_file(), name


def test_book_kernels_run_over_ipc_and_are_not_interrupted_at_shutdown():
    import asyncio

    spec = importlib.util.spec_from_file_location("kernels", ROOT / "book" / "_ext" / "kernels.py")
    kernels = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(kernels)
    km = kernels.BookKernelManager()
    assert km.transport == "ipc" and Path(km.ip).is_absolute()  # no TCP warning, any cwd
    sent = []

    async def interrupt(self):
        sent.append(self.shutting_down)

    parent = kernels.BookKernelManager.__mro__[1]  # jupyter_client's AsyncKernelManager
    original = parent._async_interrupt_kernel
    parent._async_interrupt_kernel = interrupt
    try:
        km.shutting_down = True  # what jupyter_client sets before its interrupt-then-shutdown
        asyncio.run(km._async_interrupt_kernel())
        km.shutting_down = False  # a cell timeout still interrupts
        asyncio.run(km._async_interrupt_kernel())
    finally:
        parent._async_interrupt_kernel = original
    assert sent == [False]


def _extension(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "book" / "_ext" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_stalled_cell_is_named_with_the_kernels_stack_and_the_notebook_summarised(capfd):
    import nbformat

    timing = _extension("cell_timing")
    cell = nbformat.v4.new_code_cell
    nb = nbformat.v4.new_notebook(
        cells=[
            cell("x = 1"),
            nbformat.v4.new_markdown_cell("text"),
            cell("import time\ndef held_up():\n    time.sleep(4)\nheld_up()"),
            cell("print(sorted(k for k in globals() if not k.startswith('_')))"),
        ]
    )
    client = timing.TimedNotebookClient(nb, timeout=120, kernel_name="python3")
    client.stall_s = 2.0
    client.execute()
    err = capfd.readouterr().err
    assert "cell timing: cell 2 has run 2 s; the kernel's stacks" in err, err
    assert "in held_up" in err  # the kernel's own stack, from faulthandler
    summary = re.search(
        r"cell timing: kernel start [\d.]+ s; 3 code cells in ([\d.]+) s, "
        r"slowest cell 2 ([\d.]+) s.*; shutdown [\d.]+ s",
        err,
    )
    assert summary and float(summary.group(2)) >= 4.0, err
    # The dump's registration binds no names in the notebook's namespace.
    names = nb.cells[3].outputs[0]["text"]
    assert "faulthandler" not in names and "signal" not in names and "held_up" in names


def test_the_stall_report_signals_only_a_process_that_handles_sigusr1():
    import subprocess
    import sys

    timing = _extension("cell_timing")
    plain = subprocess.Popen(["sleep", "30"])
    handled = subprocess.Popen(
        [sys.executable, "-c", f"{timing.REGISTER_DUMP}; print(flush=True); input()"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    try:
        handled.stdout.readline()  # registered
        assert not timing.handles_sigusr1(plain.pid)
        assert timing.handles_sigusr1(handled.pid)
        assert not timing.handles_sigusr1(2**22 + 1)  # no such process
    finally:
        plain.kill()
        handled.kill()
        plain.wait()
        handled.wait()


def test_the_book_loads_its_extensions():
    config = yaml.safe_load((ROOT / "book" / "_config.yml").read_text())
    extensions = config["sphinx"]["local_extensions"]
    assert set(extensions) == {"exercises", "offline", "kernels", "cell_timing"}
    for name in extensions:
        app = _Recorder()
        meta = _extension(name).setup(app)
        assert meta["parallel_read_safe"] and meta["parallel_write_safe"], name
        if name == "offline":  # what it must hook: the page context (no Thebe), the final check
            assert {"html-page-context", "build-finished"} <= set(app.events), app.events


class _Recorder:
    """Stands in for Sphinx's app: remembers the events an extension connects to."""

    def __init__(self) -> None:
        self.events: list[str] = []

    def connect(self, event: str, handler) -> None:
        assert callable(handler)
        self.events.append(event)


EXECUTED = ROOT / "book" / "_build" / "jupyter_execute" / "notebooks"


@pytest.mark.skipif(
    not list(EXECUTED.glob("*.ipynb")) and not os.environ.get("BIMODE_EDU_REQUIRE_BROWSER"),
    reason="the book has not been built here (jupyter-book build book/ first)",
)
def test_the_built_books_cells_print_no_python_warnings():
    """What a reader sees: no cell of the executed book shows a Python warning (a
    RuntimeWarning of an empty mean, a UserWarning of torch), in full mode as CI builds it."""
    pages = sorted(EXECUTED.glob("*.ipynb"))
    assert len(pages) == 8, pages
    found = []
    for page in pages:
        for cell in json.loads(page.read_text())["cells"]:
            for out in cell.get("outputs", []):
                text = "".join(out.get("text", ""))
                found += [f"{page.name}: {m}" for m in re.findall(r"\w+Warning: [^\n]*", text)]
    assert not found, found


def test_the_teaching_page_lists_every_exercise_and_its_commands():
    from bimode_edu.exercises import EXERCISES

    page = (ROOT / "book" / "teaching.md").read_text()
    for eid, ex in EXERCISES.items():
        assert f"| {eid} |" in page and ex.title in page, eid
    for command in ("exercises solve", "exercises student", "exercises grade", "exercises list"):
        assert f"bimode-edu {command}" in page, command


def test_the_book_can_be_built_without_the_solutions(tmp_path, monkeypatch):
    """``BIMODE_EDU_BOOK_SOLUTIONS=0``: the book's notebooks are the students' (every exercise
    blank); the default shows the solutions; any other value is refused naming it."""
    ext = _extension("exercises")
    monkeypatch.setattr(ext, "SOLVED", tmp_path / "notebooks")
    monkeypatch.setenv("BIMODE_EDU_BOOK_SOLUTIONS", "0")
    written = ext.write_solved()
    stub = next(p for p in written if p.name.startswith("01_")).read_text()
    assert "raise NotImplementedError" in stub
    monkeypatch.delenv("BIMODE_EDU_BOOK_SOLUTIONS")
    solved = next(p for p in ext.write_solved() if p.name.startswith("01_")).read_text()
    assert "raise NotImplementedError" not in solved
    monkeypatch.setenv("BIMODE_EDU_BOOK_SOLUTIONS", "maybe")
    with pytest.raises(ValueError, match="BIMODE_EDU_BOOK_SOLUTIONS='maybe': expected"):
        ext.write_solved()
