"""``bench --notebooks``: the table it writes, and the teaching page's copy of it."""

from __future__ import annotations

from pathlib import Path

import pytest

from bimode_edu.experiment.notebook_times import markdown_table, notebook_times

ROOT = Path(__file__).resolve().parents[1]


def test_the_table_names_each_notebook_its_two_times_their_sums_and_the_machine():
    times = {
        "01_a.ipynb": {"empty_cache_s": 10.4, "warm_s": 4.0},
        "02_b.ipynb": {"empty_cache_s": 20.0, "warm_s": 6.6},
    }
    assert markdown_table(times, "a test machine") == (
        "| notebook | from an empty cache | warm cache |\n"
        "|---|--:|--:|\n"
        "| `01_a` | 10 s | 4 s |\n"
        "| `02_b` | 20 s | 7 s |\n"
        "| all 2 | 30 s | 11 s |\n"
        "\nMeasured with `bimode-edu bench --notebooks` on a test machine.\n"
    )


def test_a_folder_without_notebooks_is_refused(tmp_path):
    with pytest.raises(ValueError, match=f"{tmp_path}: no numbered notebooks"):
        notebook_times(tmp_path)


def test_the_teaching_page_times_every_notebook_and_says_where():
    page = (ROOT / "book" / "teaching.md").read_text()
    section = page[page.index("## Time") : page.index("## The student and the solved versions")]
    for nb in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")):
        assert f"| `{nb.stem}` | " in section, nb.stem
    assert "Measured with `bimode-edu bench --notebooks` on a two-core AMD EPYC" in section
