"""Sphinx extension: the book shows every notebook with its exercises solved, each solution's
code folded away behind a toggle (``hide-input``) labelled "Show solution" / "Hide solution"
(each solution cell's ``mystnb.code_prompt_show`` / ``code_prompt_hide``, set by
:mod:`bimode_edu.exercises.notebooks`; other folded cells keep MyST-NB's label), its check's
"passed" visible.

The notebooks as committed (``notebooks/``) are the students' versions, every exercise blank;
this extension writes their solved versions (:func:`bimode_edu.exercises.notebooks.write_versions`)
into ``book/notebooks/`` when the build starts, before Sphinx reads a page, so the book executes
and shows those. ``book/notebooks/`` is generated, never edited (and not committed).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from bimode_edu.exercises.notebooks import write_versions

BOOK = Path(__file__).resolve().parents[1]
NOTEBOOKS = BOOK.parent / "notebooks"
SOLVED = BOOK / "notebooks"


def write_solved() -> list[Path]:
    """The solved notebooks, written afresh into book/notebooks/ (a leftover link removed)."""
    if SOLVED.is_symlink() or SOLVED.is_file():
        SOLVED.unlink()
    elif SOLVED.is_dir():
        shutil.rmtree(SOLVED)
    return write_versions(NOTEBOOKS, SOLVED, solved=True)


def setup(app):
    write_solved()  # at setup: before the table of contents is read
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
