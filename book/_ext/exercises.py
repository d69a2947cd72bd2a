"""Sphinx extension: the book shows every notebook with its exercises solved, each solution's
code folded away behind a toggle (``hide-input``) labelled "Show solution" / "Hide solution"
(each solution cell's ``mystnb.code_prompt_show`` / ``code_prompt_hide``, set by
:mod:`bimode_edu.exercises.notebooks`; other folded cells keep MyST-NB's label), its check's
"passed" visible.

The notebooks as committed (``notebooks/``) are the students' versions, every exercise blank;
this extension writes their solved versions (:func:`bimode_edu.exercises.notebooks.write_versions`)
into ``book/notebooks/`` when the build starts, before Sphinx reads a page, so the book executes
and shows those. ``book/notebooks/`` is generated, never edited (and not committed).

``BIMODE_EDU_BOOK_SOLUTIONS=0`` builds the book without the solutions: every exercise blank, as
students get it (each check then says "not done yet"), for a course that hands the book out.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from bimode_edu.exercises.notebooks import write_versions

BOOK = Path(__file__).resolve().parents[1]
NOTEBOOKS = BOOK.parent / "notebooks"
SOLVED = BOOK / "notebooks"


#: Set to 0 (or no/false/off) to build the book with every exercise blank.
SOLUTIONS_ENV = "BIMODE_EDU_BOOK_SOLUTIONS"


def with_solutions() -> bool:
    """Whether the book shows the solutions (the default) or every exercise blank."""
    value = os.environ.get(SOLUTIONS_ENV, "1").strip().lower()
    if value in ("1", "true", "yes", "on", ""):
        return True
    if value in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"{SOLUTIONS_ENV}={value!r}: expected 1/yes (solutions shown) or 0/no")


def write_solved() -> list[Path]:
    """The solved notebooks (or, with ``BIMODE_EDU_BOOK_SOLUTIONS=0``, the blank ones), written
    afresh into book/notebooks/ (a leftover link removed)."""
    if SOLVED.is_symlink() or SOLVED.is_file():
        SOLVED.unlink()
    elif SOLVED.is_dir():
        shutil.rmtree(SOLVED)
    return write_versions(NOTEBOOKS, SOLVED, solved=with_solutions())


def setup(app):
    write_solved()  # at setup: before the table of contents is read
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
