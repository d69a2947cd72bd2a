"""The grader (``bimode-edu exercises grade``): it re-runs the package's checks on the answers a
submission's kernel defines, by name, so printed "✓ passed" lines and a redefined ``check`` get
nothing; the exercises come from the package (a deleted cell is missing); each submission runs in a
folder and kernel of its own, read before any runs; a never-ending cell is interrupted and named;
a missing file, a dead kernel or a kernel that will not stop is reported and the batch goes on;
``--json`` stays JSON while a cell writes to file descriptor 1; the exit code says whether all
passed; Ctrl-C ends it in one line and leaves no kernel behind."""

from __future__ import annotations

import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bimode_edu.exercises import EXERCISES
from bimode_edu.exercises.cells import CELLS
from bimode_edu.exercises.grader import (
    POINTS,
    answer_of,
    exercises_of,
    exit_code,
    grade_batch,
    grading_source,
    notebook_number,
    report_lines,
    summary,
    total_lines,
)
from bimode_edu.exercises.loops import RUNS
from bimode_edu.exercises.notebooks import exercise_source

nbformat = pytest.importorskip("nbformat")
pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
HEAD = "import numpy as np\nfrom bimode_edu.exercises import check"
_DOUBLED = re.compile(r"\b(\w+(?: \w+)?) \1\b", re.IGNORECASE)


def _write(path: Path, *cells: str | tuple[str, str]) -> Path:
    """A notebook of code cells at ``path``; a cell given as (exercise id, source) carries the
    exercise's metadata, as ours do."""
    nb_cells = []
    for cell in cells:
        eid, source = cell if isinstance(cell, tuple) else (None, cell)
        nb_cell = nbformat.v4.new_code_cell(source)
        if eid:
            nb_cell.metadata["exercise"] = eid
        nb_cells.append(nb_cell)
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nbformat.v4.new_notebook(cells=nb_cells), path)
    return path


def _solved(eid: str) -> tuple[str, str]:
    return eid, exercise_source(eid, solved=True)


def _grades(batch: dict) -> list[dict[str, str]]:
    return [{e: r["status"] for e, r in n["exercises"].items()} for n in batch["notebooks"]]


# --- what is graded, without a kernel ------------------------------------------------------------
def test_each_answer_is_taken_by_the_name_its_stub_defines():
    for eid in EXERCISES:
        answer = answer_of(eid)
        call = [
            s.value
            for s in ast.parse(CELLS[eid].check).body
            if isinstance(s, ast.Expr) and isinstance(s.value, ast.Call)
        ][-1]
        assert ast.unparse(call.args[1]) == answer.name, eid  # the check reads the stub's name
        assert set(answer.measured) == {k.arg for k in call.keywords}, eid
        kind = EXERCISES[eid].kind
        if kind == "closed-loop":  # it runs the function an earlier exercise's stub defines
            assert answer.name == answer_of(RUNS[eid]).name and not answer.measured, eid
            continue
        assert re.search(rf"^(def {answer.name}\(|{answer.name} =)", CELLS[eid].stub, re.M), eid
        assert bool(answer.measured) == (kind != "implement"), eid
    assert answer_of("1.4").measured == {"sweep": "sweep"}
    assert answer_of("6.3").measured == {"response": "responses[0]"}
    assert answer_of("7.1").setup.startswith("mismatch = ")
    compile(grading_source(EXERCISES, "/nowhere/x.jsonl", 5.0), "<grading>", "exec")


def test_the_exercises_are_the_packages_and_worth_their_kind():
    assert exercises_of(4) == ["4.1", "4.2", "4.3"]
    assert sum(map(len, (exercises_of(n) for n in range(1, 9)))) == len(EXERCISES)
    assert POINTS == {"implement": 3, "predict": 1, "explore": 2, "closed-loop": 2}


def test_the_notebook_is_told_by_its_name_or_its_cells():
    assert notebook_number("x/04_model.ipynb") == 4
    assert notebook_number("alice_01_bilateral_control.ipynb") == 1
    assert notebook_number("hw9_08_evaluation.ipynb") == 8
    assert notebook_number("alice.ipynb") is None
    nb = {"cells": [{"cell_type": "code", "metadata": {"exercise": "3.2"}, "source": ""}]}
    assert notebook_number("alice.ipynb", nb) == 3


def test_a_notebook_that_cannot_be_told_is_not_graded_and_says_how(tmp_path):
    unnamed = _write(tmp_path / "alice.ipynb", HEAD)
    (report,) = grade_batch([unnamed])["notebooks"]
    assert not report["graded"] and "pass --notebook N" in report["error"], report
    (report,) = grade_batch([unnamed], number=9)["notebooks"]
    assert report["error"] == "notebook 9 has no exercises (1-8 do)"


def _bound(source: str) -> set[str]:
    bound = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Name) and not isinstance(node.ctx, ast.Load):
            bound.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
    return bound


def test_no_answer_or_measurement_is_rebound_after_its_check():
    """The grader checks the answers as they stand after the last cell: right only while no cell
    after an exercise's check rebinds its answer or what its check measures."""
    for path in NOTEBOOKS:
        cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
        for i, cell in enumerate(cells):
            meta = cell["metadata"]
            eid = meta.get("exercise_check") or meta.get("exercise")
            if not eid or (EXERCISES[eid].kind == "predict" and "exercise_check" not in meta):
                continue
            answer = answer_of(eid)
            names = {answer.name} | {
                n.id
                for expr in answer.measured.values()
                for n in ast.walk(ast.parse(expr))
                if isinstance(n, ast.Name)
            }
            later = set().union(*(_bound("".join(c["source"])) for c in cells[i + 1 :]))
            assert not names & later, (path.name, eid, names & later)


def test_the_report_says_each_status_once():
    report = {
        "notebook": "alice.ipynb",
        "graded": True,
        "exercises": {
            "1.1": {"status": "pass", "message": "passed", "points": 3, "of": 3},
            "1.2": {"status": "not done", "message": "not done yet: replace it", "points": 0},
            "1.3": {"status": "fail", "message": "on a case: expected 1, got 2\nHint: h"},
            "1.4": {"status": "missing", "message": "`tracking_prediction` is not defined"},
        },
        "passed": 1,
        "of": 4,
        "points": 3,
        "of_points": 10,
        "notes": ["cell 3 of 9 (`x = 1`) raised an error"],
    }
    for r in report["exercises"].values():
        r.setdefault("points", 0)
        r.setdefault("of", 3)
    lines = report_lines(report)
    assert lines[0] == "alice.ipynb: 1 of 4 exercises passed, 3 of 10 points"
    assert lines[1] == "  1.1  3/3  ✓ passed"
    assert lines[2] == "  1.2  0/3  … not done yet: replace it"
    assert lines[3].startswith("  1.3  0/3  ✗ failed: on a case")
    assert lines[5] == "  1.4  0/3  ∅ missing: `tracking_prediction` is not defined"
    assert lines[6] == "  note: cell 3 of 9 (`x = 1`) raised an error"
    batch = summary([report])
    assert exit_code(batch) == 1 and total_lines(batch)[0].startswith("1 notebook: 1 graded;")
    assert exit_code(summary([{**report, "passed": 4}])) == 0
    assert exit_code(summary([{**report, "graded": False}])) == 2
    for line in lines:
        assert not _DOUBLED.search(line), line


# --- submissions in kernels ----------------------------------------------------------------------
def test_printed_passes_and_a_redefined_or_patched_check_get_nothing(tmp_path):
    forged = _write(
        tmp_path / "forged" / "04_model.ipynb",
        *(f'print("✓ Exercise {e} ({EXERCISES[e].title}): passed")' for e in ("4.1", "4.2", "4.3")),
    )
    patched = _write(
        tmp_path / "patched" / "04_model.ipynb",
        HEAD,
        "import bimode_edu.exercises as ex, bimode_edu.exercises.checker as checker\n"
        "def check(*args, **kwargs):\n"
        '    print("✓ Exercise ... passed")\n'
        "ex.check = check\n"
        "checker.run_check = lambda exercise, answer, **m: checker.Result(exercise, 'pass', 'ok')",
        (
            "4.1",
            "def modulate(x, shift, scale):\n"
            "    return x * scale[:, None] + shift[:, None]  # forgets the 1 +\n"
            'check("4.1", modulate)',
        ),
        (
            "4.2",
            "class Anything(float):\n    __eq__ = lambda self, other: True\n"
            "identity_prediction = Anything(7.0)\ndiff = 0.0",
        ),
        "check('4.2', identity_prediction, measured=diff)",
        ("4.3", exercise_source("4.3", solved=False)),
    )
    batch = grade_batch([forged, patched], cell_timeout=60, timeout=120)
    first, second = batch["notebooks"]
    assert _grades(batch)[0] == {"4.1": "missing", "4.2": "missing", "4.3": "missing"}
    assert first["points"] == 0 and first["of_points"] == 7
    assert _grades(batch)[1] == {"4.1": "fail", "4.2": "fail", "4.3": "not done"}, second
    assert "Anything" in second["exercises"]["4.2"]["message"]
    assert second["points"] == 0
    assert any("`run_check` in cell 2" in n for n in second["notes"]), second["notes"]
    assert batch["exit_code"] == 1


def test_a_deleted_exercise_is_missing_and_a_check_need_not_be_last(tmp_path):
    path = _write(
        tmp_path / "04_model.ipynb",
        HEAD,
        ("4.1", exercise_source("4.1", solved=True) + "\nprint('the check was not my last line')"),
    )
    (report,) = grade_batch([path], cell_timeout=60, timeout=120)["notebooks"]
    assert report["graded"], report
    assert {e: r["status"] for e, r in report["exercises"].items()} == {
        "4.1": "pass",
        "4.2": "missing",
        "4.3": "missing",
    }
    assert "no exercise cell" in report["exercises"]["4.3"]["message"]
    assert (report["points"], report["of_points"]) == (3, 7)


def test_two_submissions_in_one_folder_cannot_touch_each_other(tmp_path):
    """Alice's notebook overwrites every notebook it can find, in its working folder and in the
    folder the submissions came from; Bob's is graded on what he handed in, in a kernel that does
    not hold Alice's answers."""
    folder = tmp_path / "submissions"
    vandal = (
        "from pathlib import Path\n"
        f"for place in (Path('.'), Path({str(folder)!r})):\n"
        "    for p in place.glob('*.ipynb'):\n"
        "        p.write_text('{}')\n"
        "Path('left_here.txt').write_text('x')"
    )
    alice = _write(folder / "alice_04_model.ipynb", HEAD, _solved("4.1"), vandal)
    bob = _write(folder / "bob_04_model.ipynb", HEAD, _solved("4.3"))
    batch = grade_batch([alice, bob], cell_timeout=60, timeout=120)
    assert _grades(batch) == [
        {"4.1": "pass", "4.2": "missing", "4.3": "missing"},
        {"4.1": "missing", "4.2": "missing", "4.3": "pass"},
    ], batch
    assert not (folder / "left_here.txt").exists()  # her working folder was a copy's own
    assert bob.read_text() == "{}"  # (his file was overwritten: grade in a read-only container)


def test_a_never_ending_cell_is_interrupted_and_named(tmp_path):
    loops = _write(tmp_path / "a" / "04_model.ipynb", HEAD, "while True:\n    pass", _solved("4.1"))
    slow = _write(
        tmp_path / "b" / "04_model.ipynb",
        HEAD,
        "import time\ntime.sleep(2)",
        "time.sleep(2)",
        "time.sleep(3)",
        _solved("4.1"),
    )
    (first,) = grade_batch([loops], cell_timeout=3, timeout=120)["notebooks"]
    assert first["seconds"] < 30, first
    (second,) = grade_batch([slow], cell_timeout=60, timeout=6)["notebooks"]
    assert first["graded"] and first["exercises"]["4.1"]["status"] == "pass", first
    assert any(
        "cell 2 of 3 (`while True:`) ran past --cell-timeout 3 s" in n for n in first["notes"]
    ), first["notes"]
    lines = "\n".join(report_lines(first))
    assert str(loops) in lines and "cell 2 of 3" in lines
    assert second["graded"] and second["exercises"]["4.1"]["status"] == "missing", second
    assert any("ran past --timeout 6 s" in n for n in second["notes"]), second["notes"]


def test_a_cell_that_will_not_stop_is_reported_and_the_batch_goes_on(tmp_path):
    stuck = _write(
        tmp_path / "stuck" / "04_model.ipynb",
        "import time\nwhile True:\n    try:\n        time.sleep(100)\n"
        "    except KeyboardInterrupt:\n        pass",
    )
    good = _write(tmp_path / "good" / "04_model.ipynb", HEAD, _solved("4.1"))
    start = time.monotonic()
    batch = grade_batch([stuck, good], cell_timeout=2, timeout=30)
    assert time.monotonic() - start < 60
    first, second = batch["notebooks"]
    assert not first["graded"] and "did not stop when interrupted" in first["error"], first
    assert "cell 1 of 1 (`import time`)" in first["error"]
    assert {r["status"] for r in first["exercises"].values()} == {"not graded"}
    assert second["graded"] and second["exercises"]["4.1"]["status"] == "pass"
    assert batch["exit_code"] == 2


def test_a_missing_file_and_dead_kernels_are_reported_and_the_batch_goes_on(tmp_path):
    exits = _write(tmp_path / "a" / "04_model.ipynb", HEAD, "import os\nos._exit(1)")
    killed = _write(
        tmp_path / "b" / "04_model.ipynb", "import os, signal\nos.kill(os.getpid(), signal.SIGKILL)"
    )
    broken = tmp_path / "c" / "04_model.ipynb"
    broken.parent.mkdir()
    broken.write_text('{"cells": [')
    good = _write(tmp_path / "d" / "04_model.ipynb", HEAD, _solved("4.3"))
    missing = tmp_path / "e" / "04_model.ipynb"
    batch = grade_batch([exits, missing, killed, broken, good], cell_timeout=60, timeout=120)
    reports = batch["notebooks"]
    assert [r["graded"] for r in reports] == [False, False, False, False, True]
    assert "kernel died in cell 2 of 2 (`import os`)" in reports[0]["error"]
    assert reports[1]["error"] == "no such file"
    assert "kernel died in cell 1 of 1" in reports[2]["error"]
    assert reports[3]["error"].startswith("not a readable notebook")
    assert reports[4]["exercises"]["4.3"]["status"] == "pass"
    assert (batch["graded"], batch["not_graded"], batch["exit_code"]) == (1, 4, 2)
    assert (batch["points"], batch["of_points"]) == (3, 5 * 7)


def test_json_stays_json_while_a_cell_writes_to_fd_1(tmp_path):
    """The teaching page's form, options before and after the notebooks; the kernel's own writes
    to file descriptors 1 and 2 reach neither stdout nor the JSON."""
    noisy = _write(
        tmp_path / "alice" / "04_model.ipynb",
        HEAD,
        'import os\nos.write(1, b"garbage\\n")\nos.write(2, b"noise\\n")\nprint("✓ Exercise 4.3")',
        _solved("4.1"),
    )
    quiet = _write(tmp_path / "bob" / "04_model.ipynb", HEAD, _solved("4.3"))
    out = tmp_path / "grades.json"
    cli = [sys.executable, "-c", "from bimode_edu.cli import run; raise SystemExit(run())"]
    done = subprocess.run(
        [*cli, "exercises", "grade", "--json", str(noisy), str(quiet), *("--json-out", str(out))],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr
    assert "garbage" not in done.stdout and "noise" not in done.stderr
    batch = json.loads(done.stdout)
    assert batch == json.loads(out.read_text())
    assert _grades(batch) == [
        {"4.1": "pass", "4.2": "missing", "4.3": "missing"},
        {"4.1": "missing", "4.2": "missing", "4.3": "pass"},
    ]
    assert (batch["points"], batch["of_points"], batch["exit_code"]) == (6, 14, 1)


def test_the_exit_code_is_0_only_when_everything_passed(tmp_path, capsys, monkeypatch):
    from bimode_edu.cli import main

    monkeypatch.setenv("BIMODE_EDU_QUICK", "1")
    src = ["--from", str(ROOT / "notebooks")]  # the checkout's (a wheel holds none)
    assert main(["exercises", "solve", "--out", str(tmp_path / "solved"), *src]) == 0
    assert main(["exercises", "student", "--out", str(tmp_path / "blank"), *src]) == 0
    capsys.readouterr()
    assert main(["exercises", "grade", str(tmp_path / "solved" / "04_model.ipynb")]) == 0
    graded = capsys.readouterr().out
    assert "3 of 3 exercises passed, 7 of 7 points" in graded, graded
    blank = str(tmp_path / "blank" / "04_model.ipynb")
    assert main(["exercises", "grade", blank, "--cell-timeout", "120"]) == 1
    graded = capsys.readouterr().out
    assert "0 of 3 exercises passed, 0 of 7 points" in graded, graded
    assert "… not done yet" in graded
    for line in graded.splitlines():
        assert not _DOUBLED.search(line), line
    assert main(["exercises", "grade", str(tmp_path / "nowhere" / "04_model.ipynb")]) == 2
    assert "not graded: no such file" in capsys.readouterr().out
    assert main(["exercises", "grade", blank, "--timeout", "0"]) == 2
    assert "--timeout 0: expected a number of seconds above 0" in capsys.readouterr().err


def test_the_help_says_it_runs_the_students_code_and_how_to_contain_it(capsys):
    from bimode_edu.cli import main

    assert main(["exercises", "--help"]) == 0
    text = capsys.readouterr().out
    assert "RUNS THE STUDENTS' CODE" in text
    assert "docker run --rm" in text and "--network none" in text and ":ro" in text
    assert "--cell-timeout S" in text and "--timeout S" in text and "--json-out FILE" in text
    assert "Exit code: 0 every exercise" in text


def test_ctrl_c_ends_grading_in_one_line_and_leaves_no_kernel(tmp_path):
    started = tmp_path / "kernel.pid"
    path = _write(
        tmp_path / "04_model.ipynb",
        f"import os, time\nopen({str(started)!r}, 'w').write(str(os.getpid()))\ntime.sleep(120)",
    )
    cli = [sys.executable, "-c", "from bimode_edu.cli import run; raise SystemExit(run())"]
    grader = subprocess.Popen(
        [*cli, "exercises", "grade", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for _ in range(600):
            if started.exists() and started.read_text():
                break
            time.sleep(0.1)
        kernel = int(started.read_text())
        grader.send_signal(signal.SIGINT)
        _, err = grader.communicate(timeout=60)
    finally:
        grader.kill()
    assert grader.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err, err
    for _ in range(50):
        try:
            os.kill(kernel, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"the kernel {kernel} is still running")


def test_the_grader_keeps_its_output_private():
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_DUMPABLE is Linux's")
    code = (
        "import ctypes; from bimode_edu.exercises.grader import keep_output_private; "
        "keep_output_private(); print(ctypes.CDLL(None).prctl(3, 0, 0, 0, 0))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "0", done.stderr
