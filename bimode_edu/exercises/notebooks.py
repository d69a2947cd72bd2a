"""The exercises inside the notebooks: find them, and write the solved or the student version
(grading a submitted notebook is :mod:`~bimode_edu.exercises.grader`'s).

An exercise's code cell carries ``metadata["exercise"] = "1.1"`` and holds the stub followed by
its check (:mod:`~bimode_edu.exercises.cells`); a predict-exercise's check sits in a cell of its
own after the measurement (``metadata["exercise_check"]``). The solved version holds the
solution instead of the stub, its input folded away in the book (``hide-input``, its toggle
labelled "Show solution" / "Hide solution" by MyST-NB's cell-level ``mystnb.code_prompt_show`` /
``code_prompt_hide``, not "Show code cell source") and in JupyterLab (``jupyter.source_hidden``).
"""

from __future__ import annotations

import copy
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..runtime.files import DiskFullError, write_json
from . import EXERCISES
from .cells import CELLS

#: The book's toggle of a folded solution (MyST-NB's cell-level ``code_prompt_show`` / ``_hide``).
SOLUTION_PROMPTS = {"code_prompt_show": "Show solution", "code_prompt_hide": "Hide solution"}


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
    mystnb = {
        k: v for k, v in cell["metadata"].get("mystnb", {}).items() if k not in SOLUTION_PROMPTS
    }
    if solved:
        tags.append("hide-input")
        meta["source_hidden"] = True
        mystnb.update(SOLUTION_PROMPTS)
    cell["metadata"]["tags"] = tags
    for key, value in (("jupyter", meta), ("mystnb", mystnb)):
        if value:
            cell["metadata"][key] = value
        else:
            cell["metadata"].pop(key, None)
    cell["outputs"], cell["execution_count"] = [], None
    return cell


#: How each kind reads in a prompt.
KIND_WORDS = {
    "implement": "implement",
    "predict": "predict, then run",
    "explore": "explore",
    "closed-loop": "close the loop",
}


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
        cells.append(_with_source(c, exercise_source(str(eid), solved), solved) if eid else c)
    out["cells"] = cells
    return out


def write_versions(
    notebooks: str | os.PathLike,
    out: str | os.PathLike,
    solved: bool = True,
    force: bool = False,
) -> list[Path]:
    """Every notebook of the folder ``notebooks``, solved (or as students get them), into
    ``out``; returns the files written.

    All or nothing: every notebook is read and converted first (one that is not a readable
    notebook, or holds an exercise id that is not one of :data:`EXERCISES`, is refused naming
    it), then written into a temporary folder inside ``out`` and moved into place once all are
    written; a failure on the way (a full disk) leaves none of them. A notebook already in
    ``out`` is refused (a student's answers would be lost) unless ``force``."""
    src, dst = Path(notebooks), Path(out)
    paths = sorted(src.glob("*.ipynb"))
    if not paths:
        raise ValueError(f"{src}: no notebooks (*.ipynb) there")
    if dst.resolve() == src.resolve():
        raise ValueError(f"--out {dst}: the notebooks' own folder; choose another")
    there = [p.name for p in paths if (dst / p.name).exists()]
    if there and not force:
        raise ValueError(
            f"--out {dst} already holds {', '.join(there)}; choose an empty folder, or pass "
            "--force to overwrite them (nothing was written)"
        )
    versions = [(path.name, _converted(path, solved)) for path in paths]
    created = _first_missing(dst)
    dst.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=dst, prefix=".bimode-edu-notebooks.", suffix=".tmp"))
    moved: list[Path] = []
    at = 0  # the notebook being written
    try:
        for name, version in versions:
            write_json(tmp / name, version)
            at += 1
        for name, _ in versions:
            os.replace(tmp / name, dst / name)
            moved.append(dst / name)
    except BaseException as err:
        for path in moved:
            if path.name not in there:  # a notebook this run put there (an old one is gone)
                path.unlink(missing_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(dst, created)
        if isinstance(err, OSError) and err.errno == errno.ENOSPC:
            raise DiskFullError(
                errno.ENOSPC,
                f"the disk is full ({os.strerror(errno.ENOSPC)}) while writing "
                f"{versions[at][0]}, notebook {at + 1} of {len(versions)}; none of the "
                f"{len(versions)} notebooks was kept",
                str(dst),
            ) from err
        raise
    shutil.rmtree(tmp, ignore_errors=True)
    return moved


def _converted(path: Path, solved: bool) -> dict:
    """The notebook ``path``, solved (or blank); one that is not a readable notebook, or holds an
    unknown exercise id, is refused in one line naming it."""
    try:
        nb = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(
            f"{path}: not a readable notebook (not valid JSON: {err}); nothing was written"
        ) from err
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        raise ValueError(f"{path}: not a readable notebook (no list of cells); nothing was written")
    for cell in nb["cells"]:
        if not isinstance(cell, dict) or not isinstance(cell.get("metadata", {}), dict):
            raise ValueError(
                f"{path}: not a readable notebook (a cell is {cell!r:.40}); nothing was written"
            )
        eid = cell.get("metadata", {}).get("exercise")
        if eid and str(eid) not in CELLS:
            raise ValueError(
                f"{path}: a cell is exercise {eid!r}, not one of the {len(EXERCISES)} known "
                f"({', '.join(EXERCISES)}); nothing was written"
            )
    return solve_notebook(nb) if solved else student_notebook(nb)


def _first_missing(folder: Path) -> Path | None:
    """The outermost folder of ``folder``'s path that does not exist yet (None: it exists)."""
    missing = None
    while not folder.exists():
        missing, folder = folder, folder.parent
    return missing


def _remove_empty(folder: Path, up_to: Path | None) -> None:
    """Remove ``folder`` and its parents up to ``up_to`` (the folders this run created), where
    empty."""
    if up_to is None:
        return
    while True:
        try:
            folder.rmdir()
        except OSError:
            return
        if folder == up_to:
            return
        folder = folder.parent
