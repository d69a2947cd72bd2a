"""Grade submitted notebooks: run each in a kernel of its own, then re-run the package's checks on
the answers the kernel holds, by name, and give points.

How a submission is graded:

1. **Staged first, all of them.** Every submission of a batch is read into memory (its outputs
   dropped) before any of them runs, so that one student's code cannot rewrite another's file
   before it is graded. A file that is missing or not a notebook is reported, and the batch goes
   on.
2. **Its own folder and kernel.** Each runs from a temporary copy in a temporary folder of its own
   (its working folder and ``TMPDIR``), in a fresh IPython kernel (:class:`QuietKernelManager`)
   whose stdout and stderr go to a log file, never to the grader's: a cell writing to file
   descriptor 1 cannot break ``--json``. The kernel runs every cell top to bottom (nbclient), an
   error in one cell does not stop the next; ``cell_timeout`` bounds each cell (a cell past it is
   interrupted, named by its number and first line, and the notebook goes on), ``timeout`` all of
   them together (the cells after it are skipped; a kernel that does not stop when interrupted is
   killed and the submission is not graded). A kernel that dies (``os._exit``, out of memory) is
   reported naming the cell.
3. **The answers, by name, checked afresh.** The exercises graded are the package's for the
   notebook's number (:func:`exercises_of`), not the cells the submission happens to hold: a
   deleted exercise is "missing", 0 points. After the last cell the grader sends one more request
   to the same kernel, silent and out of the notebook's history: it drops every ``bimode_edu``
   module from ``sys.modules`` and imports :mod:`bimode_edu.exercises` afresh (a ``check``
   redefined in the notebook, or a patched checker module, does not count), looks up each
   exercise's answer by the name its stub defines (:func:`answer_of`: ``def NAME(`` or ``NAME =``),
   evaluates the keyword arguments of its check call (``sweep=sweep``) in the notebook's
   namespace, and calls :func:`~bimode_edu.exercises.checker.run_check`, each check bounded by
   ``cell_timeout``. A predict or explore answer is rebuilt from plain values first (numbers,
   words, sets, arrays), so an object that claims to equal everything does not pass.
4. **An unforgeable channel.** The results come back as JSON lines in a file whose path is a
   random token, in a folder outside the kernel's, named only in that last request's source;
   nothing the notebook prints is read (a notebook that prints "✓ ... passed" gets nothing for it).

Points: :data:`POINTS` per kind (implement 3, predict 1, explore 2, closed-loop 2), for a pass
only; a notebook's total and the batch's are summed. :func:`exit_code`: 0 every exercise of every
submission passed, 1 some exercise did not, 2 some submission could not be graded.

What this does not do: sandbox. The students' code runs as the user who grades, with that user's
files and network; what is said above holds against mistakes and against the forgeries a notebook
can make by its own cells, not against code written to attack the grader's process (patching
numpy, IPython or the interpreter). Grade inside a container or a throwaway account (the
``exercises`` command's ``--help`` and the book's teaching page say how); :func:`review_notes`
flags a submission that reaches for the machinery (``sys.modules``, ``get_ipython``, ...), to be
read before its grade is trusted.

Why our own grader on nbclient rather than otter-grader or nbgrader (or Drake's course grader):
the pieces are theirs, the setting is not. Otter grades in a Docker container per submission and
runs its tests on the executed notebook's global environment; nbgrader executes with nbclient
under ``ExecutePreprocessor.timeout``, restores the grade cells a student deleted
(``OverwriteCells.add_missing_cells``) and recommends a Docker kernel; the Drake (MIT manipulation)
grader runs the notebook as a script and unit tests look the student's functions up by name with
points per test. Each needs its own assignment format (otter's ``assign`` and autograder zip,
nbgrader's course database and release step, Gradescope's layout), while our notebooks are the
book's, executed as committed, and our checks are the package's functions. So: nbclient for the
execution (as the book uses), answers taken by name and checked by the package (as Drake and
otter do), the exercise list from the package rather than the submission (as nbgrader's restored
cells), and the container advice of all three.
"""

from __future__ import annotations

import ast
import asyncio
import json
import logging
import os
import re
import secrets
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import EXERCISES
from .cells import CELLS

#: Points for a passed exercise, by its kind (an implement-exercise is the most work).
POINTS = {"implement": 3, "predict": 1, "explore": 2, "closed-loop": 2}

#: What a grade says of an exercise: the check's three, "missing" (its answer is not defined: its
#: cell was deleted or never ran) and "not graded" (the submission could not be graded).
STATUSES = ("pass", "not done", "fail", "missing", "not graded")

#: Defaults of ``--cell-timeout`` and ``--timeout`` (s): a notebook takes 4-94 s in full mode.
CELL_TIMEOUT_S = 300.0
TIMEOUT_S = 1200.0

#: How long a kernel interrupted after a timeout has to answer before it is killed (s).
_SETTLE_S = 5.0
_KERNEL_START_S = 60.0
_MESSAGE_CHARS = 1000

#: What a submission's code may reach for to tamper with grading: flagged for a reader, no penalty.
_MACHINERY = (
    "sys.modules",
    "get_ipython",
    "importlib",
    "builtins",
    "__import__",
    "input_transformers",
    "settrace",
    "setprofile",
    "addaudithook",
    "signal.",
    "/proc/",
    "os.write",
    "os.dup",
    "run_check",
    ".checker",
    "_bimode_edu_grade",
)


# --- what is graded: the package's exercises, answers by the stubs' names -----------------------
@dataclass(frozen=True)
class Answer:
    """How the grader takes exercise ``exercise``'s answer from a kernel: the name its stub
    defines, the statements its check runs before the call (7.1's ``mismatch = ...``), and the
    keyword arguments of the call (``{"sweep": "sweep"}``), each evaluated in the notebook's
    namespace."""

    exercise: str
    name: str
    setup: str
    measured: dict[str, str]


def answer_of(eid: str) -> Answer:
    """The :class:`Answer` of exercise ``eid``, from :data:`~bimode_edu.exercises.cells.CELLS`: the
    name its check call passes (``check("1.5", observer_step)``: a closed-loop exercise's stub
    runs an earlier exercise's function), else the one its stub's ``def NAME(`` or ``NAME = ...``
    defines; and its check line's arguments."""
    cells = CELLS[eid]
    names = [
        n.name if isinstance(n, ast.FunctionDef) else n.targets[0].id
        for n in ast.parse(cells.stub).body
        if isinstance(n, ast.FunctionDef)
        or (isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name))
    ]
    if not names:
        raise ValueError(f"exercise {eid}: its stub defines no function or variable")
    setup, call = [], None
    for statement in ast.parse(cells.check).body:
        value = getattr(statement, "value", None)
        if (
            isinstance(statement, ast.Expr)
            and isinstance(value, ast.Call)
            and isinstance(value.func, ast.Name)
            and value.func.id == "check"
        ):
            call = value
        else:
            setup.append(ast.unparse(statement))
    if call is None:
        raise ValueError(f"exercise {eid}: its check calls no check(...)")
    passed = call.args[1] if len(call.args) > 1 else None
    return Answer(
        exercise=eid,
        name=passed.id if isinstance(passed, ast.Name) else names[-1],
        setup="\n".join(setup),
        measured={k.arg: ast.unparse(k.value) for k in call.keywords if k.arg},
    )


def exercises_of(number: int) -> list[str]:
    """The ids of notebook ``number``'s exercises, as the package has them, in order."""
    return [eid for eid in EXERCISES if eid.split(".")[0] == str(number)]


def points_of(eid: str) -> int:
    """What exercise ``eid`` is worth when passed (:data:`POINTS` of its kind)."""
    return POINTS[EXERCISES[eid].kind]


def _numbers() -> set[int]:
    return {int(eid.split(".")[0]) for eid in EXERCISES}


def _our_notebooks() -> dict[int, dict]:
    """Our notebooks by number (their JSON), where the package has its notebook folder."""
    from ..runtime.files import PACKAGE

    found = {}
    for path in sorted((PACKAGE.parent / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        try:
            found[int(path.name[:2])] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
    return found


def notebook_number(path: str | os.PathLike, nb: dict | None = None) -> int | None:
    """Which of our notebooks ``path`` is a submission of: the number its file name starts with
    (``01_bilateral_control.ipynb``), else the first ``NN_`` in its name (``alice_01_....ipynb``),
    else the notebook of the exercise cells it holds, if they agree; None if none of these says."""
    name = Path(path).name
    known = _numbers()
    for pattern in (r"^(\d\d)[_\-. ]", r"(?<!\d)(\d\d)_"):
        for match in re.finditer(pattern, name):
            if int(match.group(1)) in known:
                return int(match.group(1))
    if nb is not None:
        held = set()
        for cell in nb.get("cells", []):
            meta = cell.get("metadata", {}) if isinstance(cell, dict) else {}
            for key in ("exercise", "exercise_check"):
                eid = str(meta.get(key, ""))
                if eid in EXERCISES:
                    held.add(int(eid.split(".")[0]))
        if len(held) == 1:
            return held.pop()
    return None


# --- the request that grades, run in the submission's kernel after its last cell ----------------
_GRADING = r"""
def _bimode_edu_grade(answers, out, limit):
    import json, signal, sys, threading

    user = dict(globals())
    with open(out, "w", encoding="utf-8") as f:

        def say(record):
            f.write(json.dumps(record) + "\n")
            f.flush()

        for name in [m for m in sys.modules if m == "bimode_edu" or m.startswith("bimode_edu.")]:
            del sys.modules[name]  # a fresh copy: a patched or redefined check does not count
        try:
            from bimode_edu.exercises import EXERCISES
            from bimode_edu.exercises.checker import run_check
        except BaseException as err:
            say({"error": f"bimode_edu.exercises did not import: {type(err).__name__}: {err}"})
            return

        class Limit(BaseException):
            pass

        def alarm(signum, frame):
            raise Limit

        def plain(v, depth=0):
            t = type(v)
            if v is None or v is Ellipsis or t in (bool, int, float, str):
                return v
            if depth < 6 and t in (list, tuple, set, frozenset):
                return t(plain(x, depth + 1) for x in v)
            if depth < 6 and t is dict:
                return {plain(k, depth + 1): plain(x, depth + 1) for k, x in v.items()}
            np = sys.modules.get("numpy")
            if np is not None and t.__module__ == "numpy":
                if isinstance(v, np.generic) and v.dtype.kind in "biufU":
                    return v.item()
                if t is np.ndarray and v.dtype.kind in "biuf":
                    return np.array(v.tolist(), dtype=float)
            if t.__module__ == "torch" and t.__name__ == "Tensor":
                return plain(v.detach().cpu().tolist(), depth + 1)
            raise TypeError(t.__name__)

        def one(a):
            exercise = EXERCISES[a["id"]]
            if a["name"] not in user:
                return "missing", f"`{a['name']}` is not defined: {a['where']}"
            answer = user[a["name"]]
            if exercise.kind not in ("implement", "closed-loop"):  # a function: taken as it is
                try:
                    answer = plain(answer)
                except TypeError as err:
                    return "fail", (
                        f"`{a['name']}` is of type {err}: not a number, a word, a set of words "
                        "or an array"
                    )
            ns = dict(user)
            measured = {}
            try:
                if a["setup"]:
                    exec(a["setup"], ns)
                for key, expression in a["measured"].items():
                    measured[key] = eval(expression, ns)
            except Exception as err:
                return "fail", (
                    f"could not be checked: its measurement ({', '.join(a['measured'].values())}) "
                    f"is not there: {type(err).__name__}: {err} (did the measuring cell run?)"
                )
            result = run_check(exercise, answer, **measured)
            return str(result.status), str(result.message)

        main = threading.current_thread() is threading.main_thread()
        timed = main and hasattr(signal, "setitimer")
        if timed:
            signal.signal(signal.SIGALRM, alarm)
        for a in answers:
            try:
                if timed:
                    signal.setitimer(signal.ITIMER_REAL, limit)
                status, message = one(a)
            except Limit:
                status, message = "fail", f"its check ran past {limit:g} s (--cell-timeout)"
            except KeyboardInterrupt:
                say({"id": a["id"], "status": "fail", "message": "its check was interrupted"})
                raise
            except BaseException as err:
                status, message = "fail", f"its check raised {type(err).__name__}: {err}"
            finally:
                if timed:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            say({"id": a["id"], "status": status, "message": message})

"""


def grading_source(eids: Iterable[str], out: str | os.PathLike, limit: float) -> str:
    """The code the grader runs in a submission's kernel after its last cell: it checks each of
    ``eids`` afresh and writes one JSON line per exercise to ``out``."""
    answers = []
    for eid in eids:
        a = answer_of(eid)
        answers.append(
            {
                "id": eid,
                "name": a.name,
                "setup": a.setup,
                "measured": a.measured,
                "where": "its cell was deleted or renamed, or did not run",
            }
        )
    call = f"_bimode_edu_grade({answers!r}, {str(out)!r}, {float(limit)!r})"
    return f"{_GRADING}\n\n{call}\ndel _bimode_edu_grade\n"


# --- one submission ------------------------------------------------------------------------------
class NotGradable(Exception):
    """A submission that could not be graded: the one line says why."""


@dataclass
class _Staged:
    path: Path
    nb: Any = None  # the notebook (outputs dropped), once read
    number: int | None = None
    error: str | None = None


def _stage(path: str | os.PathLike, number: int | None = None) -> _Staged:
    """Read the submission ``path`` into memory (its outputs dropped) and tell its notebook."""
    import nbformat

    staged = _Staged(Path(path), number=number)
    if staged.number is None:
        staged.number = notebook_number(path)
    try:
        text = staged.path.read_text(encoding="utf-8")
    except FileNotFoundError:
        staged.error = "no such file"
        return staged
    except (OSError, UnicodeDecodeError) as err:
        staged.error = f"cannot be read ({getattr(err, 'strerror', None) or err})"
        return staged
    try:
        with warnings.catch_warnings():  # (nbformat's notes on a cell without an id, ...)
            warnings.simplefilter("ignore")
            nb = nbformat.reads(text, as_version=4)
        cells = nb["cells"]
        for cell in cells:
            if cell["cell_type"] == "code":
                cell["outputs"], cell["execution_count"] = [], None
    except Exception as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        staged.error = f"not a readable notebook ({first[:200]})"
        return staged
    staged.nb = nb
    if staged.number is None:
        staged.number = notebook_number(path, nb)
    if staged.number is None:
        staged.error = (
            "cannot tell which notebook it is: name it as ours (01_bilateral_control.ipynb, or "
            "alice_01_bilateral_control.ipynb) or pass --notebook N"
        )
    elif staged.number not in _numbers():
        staged.error = f"notebook {staged.number} has no exercises (1-{max(_numbers())} do)"
    return staged


def _cell_name(nb: Any, index: int) -> str:
    """Cell ``index`` of ``nb`` in a few words: its number, its exercise, its first line."""
    cell = nb.cells[index]
    eid = cell.metadata.get("exercise") or cell.metadata.get("exercise_check")
    first = next((line.strip() for line in cell.source.splitlines() if line.strip()), "")
    first = first if len(first) <= 50 else first[:47] + "..."
    what = f", exercise {eid}" if eid else ""
    return f"cell {index + 1} of {len(nb.cells)}{what} (`{first}`)"


def review_notes(nb: Any, number: int | None) -> list[str]:
    """What in a submission's code cells reaches for the grader's machinery (``sys.modules``,
    ``get_ipython``, writing to a file descriptor, ...) and is not in our notebook of the same
    number: to be read before its grade is trusted. No points depend on it."""
    ours = _our_notebooks().get(number or 0, {"cells": []})
    known = "\n".join(
        "".join(c.get("source", "")) for c in ours["cells"] if c.get("cell_type") == "code"
    )
    seen: dict[str, list[int]] = {}
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        for pattern in _MACHINERY:
            if pattern in cell.source and pattern not in known:
                seen.setdefault(pattern, []).append(index + 1)
    return [
        f"read it before trusting its grade: `{pattern}` in cell{'s' if len(at) > 1 else ''} "
        f"{', '.join(map(str, at))}"
        for pattern, at in seen.items()
    ]


def _kernel_env(workdir: Path) -> dict[str, str]:
    env = dict(os.environ)
    tmp = workdir / "tmp"
    tmp.mkdir(exist_ok=True)
    env.update({"TMPDIR": str(tmp), "MPLBACKEND": "Agg", "PYDEVD_DISABLE_FILE_VALIDATION": "1"})
    return env


def _quiet_log() -> logging.Logger:
    log = logging.getLogger("bimode_edu.grader.nbclient")
    log.propagate = False
    if not log.handlers:
        log.addHandler(logging.NullHandler())
    return log


_TIMED_OUT = "CellTimeoutError"


async def _run(staged: _Staged, workdir: Path, results: Path, cell_timeout: float, timeout: float):
    """Execute ``staged`` in a fresh kernel in ``workdir``, then grade it there; returns (records
    by exercise id, notes, cells run, cells that raised). Raises :class:`NotGradable`."""
    from nbclient import NotebookClient
    from nbclient.exceptions import DeadKernelError

    from ..ui.kernels import QuietKernelManager

    nb = staged.nb
    eids = exercises_of(staged.number)
    notes: list[str] = []
    raised: list[int] = []
    km = QuietKernelManager(kernel_name="python3")
    log = open(workdir / "kernel.log", "wb")  # closed in the finally below
    kc = None
    try:
        try:
            await km.start_kernel(
                extra_arguments=["--HistoryManager.hist_file=:memory:"],
                cwd=str(workdir),
                env=_kernel_env(workdir),
                stdout=log,
                stderr=log,
            )
            kc = km.client()
            kc.start_channels()
            await kc.wait_for_ready(timeout=_KERNEL_START_S)
        except Exception as err:
            first = (str(err).splitlines() or [type(err).__name__])[0]
            raise NotGradable(f"its kernel did not start: {first}{_last_words(workdir)}") from err

        deadline = time.monotonic() + timeout  # for the cells, from a kernel ready to run them
        timed_out: list[int] = []

        def executed(cell, cell_index, execute_reply):
            content = (execute_reply or {}).get("content", {})
            if content.get("status") == "error":
                if content.get("ename") == _TIMED_OUT:
                    timed_out.append(cell_index)
                else:
                    raised.append(cell_index)

        client = NotebookClient(
            nb,
            km=km,
            timeout_func=lambda cell: max(1, min(cell_timeout, deadline - time.monotonic())),
            allow_errors=True,
            interrupt_on_timeout=True,
            error_on_timeout={"ename": _TIMED_OUT, "evalue": "timeout", "traceback": []},
            record_timing=False,
            on_cell_executed=executed,
            log=_quiet_log(),
        )
        client.kc = kc
        ran = 0
        for index, cell in enumerate(nb.cells):
            if time.monotonic() >= deadline:
                notes.append(
                    f"ran past --timeout {timeout:g} s: {_cell_name(nb, index)} and the "
                    f"{len(nb.cells) - index - 1} after it did not run"
                )
                break
            started = time.monotonic()
            try:
                await client.async_execute_cell(cell, index)
            except DeadKernelError:
                # (nbclient says so of a cell cancelled by Ctrl-C too, its kernel alive)
                if _cancelled() or await km.is_alive():
                    raise asyncio.CancelledError from None
                raise NotGradable(
                    f"its kernel died in {_cell_name(nb, index)} (os._exit, a signal, or out of "
                    "memory?)"
                ) from None
            ran += cell.cell_type == "code" and bool(cell.source.strip())
            if timed_out and timed_out[-1] == index:
                past, limit = (
                    ("--cell-timeout", cell_timeout)
                    if cell_timeout <= deadline - started
                    else ("--timeout", timeout)
                )
                notes.append(f"{_cell_name(nb, index)} ran past {past} {limit:g} s: interrupted")
                if not await _answers(kc, "pass", _SETTLE_S):
                    raise NotGradable(
                        f"{_cell_name(nb, index)} ran past {past} {limit:g} s and did not stop "
                        "when interrupted"
                    )
        for index in raised[:3]:
            notes.append(f"{_cell_name(nb, index)} raised an error")
        if len(raised) > 3:
            notes.append(f"and {len(raised) - 3} more cells raised an error")

        source = grading_source(eids, results, cell_timeout)
        backstop = cell_timeout * len(eids) + 30
        if not await _answers(kc, source, backstop):
            alive = await km.is_alive()
            notes.append(
                f"checking its answers ran past {backstop:g} s"
                if alive
                else "its kernel died while its answers were checked"
            )
        return _records(results, eids), notes, ran, [i + 1 for i in raised]
    finally:
        try:
            if kc is not None:
                kc.stop_channels()
            if km.has_kernel:
                await asyncio.wait_for(km.shutdown_kernel(now=False), 10)
        except Exception:
            pass
        finally:
            km.kill_now()
            log.close()


def _cancelled() -> bool:
    """True while this task is being cancelled (Ctrl-C: ``asyncio.run`` cancels it)."""
    task = asyncio.current_task()
    return task is not None and bool(getattr(task, "cancelling", lambda: 0)())


async def _answers(kc, code: str, within: float) -> bool:
    """Run ``code`` silently (no history, no output kept) in the kernel of ``kc``; True once it
    has answered within ``within`` s, False if not (or the kernel is gone)."""
    from queue import Empty

    msg_id = kc.execute(code, silent=True, store_history=False, allow_stdin=False)
    end = time.monotonic() + within
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return False
        try:
            msg = await kc.get_shell_msg(timeout=min(left, 1.0))
        except Empty:
            if not await kc.is_alive():
                return False
            continue
        if msg.get("parent_header", {}).get("msg_id") == msg_id:
            return True


def _records(results: Path, eids: list[str]) -> dict[str, dict]:
    """The grading request's JSON lines: id -> {status, message}; the first line of an id
    counts; a line that is not one of ours is ignored."""
    found: dict[str, dict] = {}
    try:
        lines = results.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        lines = []
    for line in lines:
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if not isinstance(record, dict):
            continue
        if "error" in record and not found:
            raise NotGradable(str(record["error"])[:_MESSAGE_CHARS])
        eid, status, message = record.get("id"), record.get("status"), record.get("message")
        if eid in eids and eid not in found and status in STATUSES[:4] and isinstance(message, str):
            found[eid] = {"status": status, "message": message[:_MESSAGE_CHARS]}
    return found


def _last_words(workdir: Path) -> str:
    """The last line a kernel that did not start wrote on its stderr (a missing module, ...)."""
    try:
        text = (workdir / "kernel.log").read_bytes()[-2000:].decode("utf-8", "replace")
    except OSError:
        return ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return f"; its last output: {lines[-1][:200]}" if lines else ""


def _report(staged: _Staged, records: dict[str, dict] | None, error: str | None) -> dict:
    eids = exercises_of(staged.number) if staged.number in _numbers() else []
    present = set()
    if staged.nb is not None:
        for cell in staged.nb.cells:
            present.add(str(cell.metadata.get("exercise", "")))
    exercises = {}
    for eid in eids:
        kind, worth = EXERCISES[eid].kind, points_of(eid)
        if error is not None:
            status, message = "not graded", error
        elif eid in records:
            status, message = records[eid]["status"], records[eid]["message"]
        else:
            status, message = "fail", "its check did not finish (see the notes)"
        if status == "missing" and eid not in present:
            message += "; the notebook has no exercise cell of it"
        exercises[eid] = {
            "kind": kind,
            "status": status,
            "message": message,
            "points": worth if status == "pass" else 0,
            "of": worth,
        }
    return {
        "notebook": str(staged.path),
        "number": staged.number,
        "graded": error is None,
        "error": error,
        "exercises": exercises,
        "passed": sum(r["status"] == "pass" for r in exercises.values()),
        "of": len(exercises),
        "points": sum(r["points"] for r in exercises.values()),
        "of_points": sum(r["of"] for r in exercises.values()),
    }


def _grade_staged(staged: _Staged, cell_timeout: float, timeout: float) -> dict:
    start = time.monotonic()
    notes: list[str] = []
    extra: dict[str, Any] = {"cells_run": 0, "cells_raised": []}
    if staged.error is not None:
        report = _report(staged, None, staged.error)
    else:
        workdir = Path(tempfile.mkdtemp(prefix="bimode-grade-"))
        private = Path(tempfile.mkdtemp(prefix="bimode-grade-results-"))
        results = private / f"{secrets.token_hex(16)}.jsonl"
        try:
            import nbformat

            nbformat.write(staged.nb, workdir / staged.path.name)
            records, notes, ran, raised = _in_loop(
                lambda: _run(staged, workdir, results, cell_timeout, timeout)
            )
            extra = {"cells_run": ran, "cells_raised": raised}
            report = _report(staged, records, None)
        except NotGradable as err:
            report = _report(staged, None, str(err))
        finally:
            shutil.rmtree(workdir, ignore_errors=True)
            shutil.rmtree(private, ignore_errors=True)
        notes += review_notes(staged.nb, staged.number)
    report.update(extra, notes=notes, seconds=round(time.monotonic() - start, 1))
    return report


def _in_loop(coro: Callable[[], Any]) -> Any:
    """Run the coroutine ``coro()`` in an event loop of its own (in a thread of its own where
    this thread already runs one, as in a notebook)."""
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return asyncio.run(coro())
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:
        return pool.submit(lambda: asyncio.run(coro())).result()


def _check_limits(cell_timeout: float, timeout: float) -> None:
    try:
        import ipykernel  # noqa: F401
        import nbclient  # noqa: F401
        import nbformat  # noqa: F401
    except ImportError as err:
        raise ValueError(
            f"grading needs Jupyter's kernel and nbclient ({err.name} is not installed): "
            "pip install 'bimode-edu[notebooks]'"
        ) from err
    for name, value in (("--cell-timeout", cell_timeout), ("--timeout", timeout)):
        if not value > 0:
            raise ValueError(f"{name} {value:g}: expected a number of seconds above 0")


def grade(
    path: str | os.PathLike,
    cell_timeout: float = CELL_TIMEOUT_S,
    timeout: float = TIMEOUT_S,
    number: int | None = None,
) -> dict:
    """Grade one submitted notebook (see the module's docstring). Never raises for what is wrong
    with the submission: the report says it ("graded": false, "error"). The report: {"notebook",
    "number", "graded", "error", "exercises": id -> {kind, status, message, points, of},
    "passed", "of", "points", "of_points", "cells_run", "cells_raised", "notes", "seconds"}."""
    _check_limits(cell_timeout, timeout)
    return _grade_staged(_stage(path, number), cell_timeout, timeout)


def grade_batch(
    paths: Iterable[str | os.PathLike],
    cell_timeout: float = CELL_TIMEOUT_S,
    timeout: float = TIMEOUT_S,
    number: int | None = None,
    on_report: Callable[[dict], None] | None = None,
) -> dict:
    """Grade every submission of ``paths``, each read into memory before any runs; one that cannot
    be graded is reported and the batch goes on. ``on_report`` is called with each report as it is
    made. Returns {"notebooks": [reports], "graded", "not_graded", "passed", "of", "points",
    "of_points", "points_per_kind", "exit_code"}."""
    _check_limits(cell_timeout, timeout)
    staged = [_stage(p, number) for p in paths]
    reports = []
    for one in staged:
        report = _grade_staged(one, cell_timeout, timeout)
        reports.append(report)
        if on_report is not None:
            on_report(report)
    return summary(reports)


def summary(reports: list[dict]) -> dict:
    """The batch of ``reports``: totals and the exit code (:func:`exit_code`)."""
    batch = {
        "notebooks": reports,
        "graded": sum(r["graded"] for r in reports),
        "not_graded": sum(not r["graded"] for r in reports),
        "passed": sum(r["passed"] for r in reports),
        "of": sum(r["of"] for r in reports),
        "points": sum(r["points"] for r in reports),
        "of_points": sum(r["of_points"] for r in reports),
        "points_per_kind": dict(POINTS),
    }
    batch["exit_code"] = exit_code(batch)
    return batch


def exit_code(batch: dict) -> int:
    """0: every exercise of every submission passed; 1: all were graded, some exercise did not
    pass; 2: some submission could not be graded (or there were none)."""
    if batch["not_graded"] or not batch["notebooks"]:
        return 2
    return 0 if batch["passed"] == batch["of"] else 1


# --- what the command prints ---------------------------------------------------------------------
#: How a report says each status (a message that already starts with it is not prefixed).
_STATUS_WORDS = {
    "pass": ("✓", "passed"),
    "not done": ("…", "not done"),
    "fail": ("✗", "failed"),
    "missing": ("∅", "missing"),
    "not graded": ("!", "not graded"),
}


def report_lines(report: dict) -> list[str]:
    """A graded notebook (:func:`grade`'s report) as ``bimode-edu exercises grade`` prints it: a
    heading with its points, one line per exercise (its points, mark and message, the status said
    once: "✓ passed", "… not done yet: ...", "✗ failed: on ..."), then its notes."""
    head = f"{report['notebook']}: "
    if report.get("graded", True):
        head += (
            f"{report['passed']} of {report['of']} exercises passed, "
            f"{report['points']} of {report['of_points']} points"
        )
    else:
        head += f"not graded: {report['error']}"
    lines = [head]
    for eid, r in report["exercises"].items():
        if r["status"] == "not graded":
            lines.append(f"  {eid:4s} 0/{r['of']}  ! not graded")
            continue
        mark, word = _STATUS_WORDS[r["status"]]
        message = r["message"] if r["message"].startswith(word) else f"{word}: {r['message']}"
        first, *more = message.splitlines() or [""]
        lines.append(f"  {eid:4s} {r['points']}/{r['of']}  {mark} {first}")
        lines += [" " * 14 + line for line in more]
    lines += [f"  note: {note}" for note in report.get("notes", [])]
    return lines


def total_lines(batch: dict) -> list[str]:
    """The batch's last line: how many were graded, the points, and what the exit code means."""
    n = len(batch["notebooks"])
    line = (
        f"{n} notebook{'s' if n != 1 else ''}: {batch['graded']} graded"
        + (f", {batch['not_graded']} not graded" if batch["not_graded"] else "")
        + f"; {batch['passed']} of {batch['of']} exercises passed, "
        f"{batch['points']} of {batch['of_points']} points"
    )
    return [line]


def keep_output_private() -> None:
    """Make this process non-dumpable (Linux), so that a kernel it starts, running as the same
    user, cannot open ``/proc/<grader>/fd/1`` and write into the grader's output (a root user
    passes this check anyway: grade as an ordinary user, or in a container). Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(4, 0, 0, 0, 0)  # PR_SET_DUMPABLE, 0
    except (OSError, AttributeError):
        pass


__all__ = [
    "CELL_TIMEOUT_S",
    "POINTS",
    "STATUSES",
    "TIMEOUT_S",
    "Answer",
    "NotGradable",
    "answer_of",
    "exercises_of",
    "exit_code",
    "grade",
    "grade_batch",
    "grading_source",
    "keep_output_private",
    "notebook_number",
    "points_of",
    "report_lines",
    "review_notes",
    "summary",
    "total_lines",
]
