"""The exercises inside the notebooks: find them, write the solved or the student version, and
grade a submitted notebook.

An exercise's code cell carries ``metadata["exercise"] = "1.1"`` and holds the stub followed by
its check (:mod:`~bimode_edu.exercises.cells`); a predict-exercise's check sits in a cell of its
own after the measurement (``metadata["exercise_check"]``). The solved version holds the
solution instead of the stub, its input folded away in the book (``hide-input``) and in
JupyterLab (``jupyter.source_hidden``).
"""

from __future__ import annotations

import copy
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path

from ..runtime.files import write_json
from . import EXERCISES
from .cells import CELLS

#: The line a check prints, as a notebook's output holds it.
_RESULT = re.compile(r"^([✓…✗]) Exercise (\d+\.\d+) \(([^)]*)\): (.*)$")


def exercise_cells(nb: dict) -> Iterator[tuple[str, dict]]:
    """(exercise id, cell) of every exercise cell of a notebook (its JSON), in order."""
    for cell in nb["cells"]:
        eid = cell.get("metadata", {}).get("exercise")
        if cell["cell_type"] == "code" and eid:
            yield str(eid), cell


def _with_source(cell: dict, source: str, solved: bool) -> dict:
    cell = copy.deepcopy(cell)
    cell["source"] = source.splitlines(keepends=True)
    tags = [t for t in cell["metadata"].get("tags", []) if t != "hide-input"]
    meta = {k: v for k, v in cell["metadata"].get("jupyter", {}).items() if k != "source_hidden"}
    if solved:
        tags.append("hide-input")
        meta["source_hidden"] = True
    cell["metadata"]["tags"] = tags
    if meta:
        cell["metadata"]["jupyter"] = meta
    else:
        cell["metadata"].pop("jupyter", None)
    cell["outputs"], cell["execution_count"] = [], None
    return cell


#: How each kind reads in a prompt.
KIND_WORDS = {"implement": "implement", "predict": "predict, then run", "explore": "explore"}


def prompt_markdown(eid: str) -> str:
    """The prompt of exercise ``eid`` as its notebook shows it (under a heading of its section)."""
    exercise = EXERCISES[eid]
    return (
        f"**Exercise {eid}** ({KIND_WORDS[exercise.kind]}: {exercise.title}). {CELLS[eid].prompt}"
    )


def exercise_source(eid: str, solved: bool) -> str:
    """The code of exercise ``eid``'s cell: its stub (or solution), then its check, except for a
    predict-exercise, whose check has a cell of its own after the measurement."""
    cells = CELLS[eid]
    code = cells.solution if solved else cells.stub
    return code if EXERCISES[eid].kind == "predict" else f"{code}\n\n{cells.check}"


def solve_notebook(nb: dict) -> dict:
    """A copy of ``nb`` with every exercise solved (the book's version)."""
    return _version(nb, solved=True)


def student_notebook(nb: dict) -> dict:
    """A copy of ``nb`` with every exercise back to its stub (the committed version)."""
    return _version(nb, solved=False)


def _version(nb: dict, solved: bool) -> dict:
    out = copy.deepcopy(nb)
    cells = []
    for c in out["cells"]:
        eid = c.get("metadata", {}).get("exercise")
        cells.append(_with_source(c, exercise_source(eid, solved), solved) if eid else c)
    out["cells"] = cells
    return out


def write_versions(
    notebooks: str | os.PathLike, out: str | os.PathLike, solved: bool = True
) -> list[Path]:
    """Every notebook of the folder ``notebooks``, solved (or as students get them), into
    ``out``; returns the files written."""
    src, dst = Path(notebooks), Path(out)
    paths = sorted(src.glob("*.ipynb"))
    if not paths:
        raise ValueError(f"{src}: no notebooks (*.ipynb) there")
    if dst.resolve() == src.resolve():
        raise ValueError(f"--out {dst}: the notebooks' own folder; choose another")
    written = []
    for path in paths:
        nb = json.loads(path.read_text())
        version = solve_notebook(nb) if solved else student_notebook(nb)
        written.append(write_json(dst / path.name, version))
    return written


def results_of(nb: dict) -> dict[str, dict]:
    """The checks an executed notebook printed: exercise id -> {status, message}."""
    found = {}
    for cell in nb["cells"]:
        for output in cell.get("outputs", []):
            text = output.get("data", {}).get("text/plain", output.get("text", ""))
            text = "".join(text) if isinstance(text, list) else text
            for line in text.splitlines():
                m = _RESULT.match(line.strip().strip("'\""))
                if m:
                    status = {"✓": "pass", "…": "not done", "✗": "fail"}[m.group(1)]
                    found[m.group(2)] = {"status": status, "message": m.group(4)}
    return found


def grade(path: str | os.PathLike, timeout: int = 1200) -> dict:
    """Execute a submitted notebook (in a fresh kernel, in its own folder) and collect what every
    exercise's check said: {"notebook", "exercises": id -> {status, message}, "passed", "of"}."""
    import nbclient
    import nbformat

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such notebook")
    try:
        nb = nbformat.read(path, as_version=4)
    except Exception as err:
        raise ValueError(f"{path}: cannot be read as a notebook ({err})") from err
    expected = [eid for eid, _ in exercise_cells(nb)]
    from ..ui.kernels import QuietKernelManager

    client = nbclient.NotebookClient(
        nb,
        timeout=timeout,
        kernel_name="python3",
        allow_errors=True,
        kernel_manager_class=QuietKernelManager,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    found = results_of(nb)
    exercises = {
        eid: found.get(
            eid, {"status": "fail", "message": "its check did not run (an error above?)"}
        )
        for eid in expected
    }
    return {
        "notebook": str(path),
        "exercises": exercises,
        "passed": sum(r["status"] == "pass" for r in exercises.values()),
        "of": len(exercises),
    }
