"""The checker behind every exercise: it runs a student's answer on a set of cases and says pass,
"not done yet", or which case failed (expected against got) with a hint, never a traceback.

An :class:`Exercise` is one of three kinds:

* ``implement``: the answer is a function the library has; each :class:`Case` calls it and
  compares what it returns with the reference (the library's own function) within a tolerance;
* ``predict``: the answer is a number or a word written down *before* the cell that measures it
  runs; the check compares it with what the measurement gives;
* ``explore``: the answer is a value the student found (a directive, a level); the check runs
  the library on it and compares the outcome with the goal.

Why a checker of our own and not otter-grader or nbgrader: both grade notebooks assigned from a
master (otter's ``grader.check`` needs the tests an ``otter assign`` run writes beside the
notebook; nbgrader its course database and a release step), while our notebooks are executed as
committed by the book and by CI, must run to their end with every exercise unsolved, and compare
answers with the library's own functions on cases drawn from the simulation. The checks here are
plain functions of the package, tested against reference solutions and wrong answers
(``tests/test_exercises.py``); ``bimode-edu exercises grade`` applies the same checks to
submitted notebooks.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The kinds of exercise.
KINDS = ("implement", "predict", "explore")


@dataclass(frozen=True)
class Case:
    """One call of an implement-exercise's function: its arguments and a few words on what the
    case is (shown when it fails)."""

    args: tuple
    what: str
    kwargs: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Exercise:
    """One exercise of a notebook. ``check_answer(answer)`` returns None when the answer is right,
    else (what failed, expected, got); ``reference`` is the right answer (a function for the
    implement kind), for tests and for the solved notebooks."""

    id: str  # "1.2": notebook 1, second exercise
    title: str
    kind: str
    teaches: str  # one line for the teacher's table
    check_answer: Callable[[Any], tuple[str, Any, Any] | None]
    hint: str
    reference: Any = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"exercise {self.id}: kind {self.kind!r}, expected one of {KINDS}")


@dataclass(frozen=True)
class Result:
    """What a check found: ``status`` is "pass", "not done" or "fail"; ``message`` says it in
    one or two lines. Shown as a coloured box in a notebook, as text elsewhere."""

    exercise: Exercise
    status: str
    message: str

    @property
    def passed(self) -> bool:
        return self.status == "pass"

    def __str__(self) -> str:
        mark = {"pass": "✓", "not done": "…", "fail": "✗"}[self.status]
        return f"{mark} Exercise {self.exercise.id} ({self.exercise.title}): {self.message}"

    def _repr_html_(self) -> str:
        colour = {"pass": "#1b7f3b", "not done": "#8a6d00", "fail": "#b00020"}[self.status]
        background = {"pass": "#e8f5ec", "not done": "#fff8e1", "fail": "#fdecee"}[self.status]
        text = html.escape(str(self)).replace("\n", "<br>")
        return (
            f'<div class="bimode-exercise bimode-exercise-{self.status.replace(" ", "-")}" '
            f'style="border-left: 4px solid {colour}; background: {background}; '
            f'padding: 0.4em 0.8em; font-family: sans-serif">{text}</div>'
        )

    def __repr__(self) -> str:
        return str(self)


def run_check(exercise: Exercise, answer: Any, **measured: Any) -> Result:
    """Check ``answer`` against ``exercise``; an unsolved answer (``...``, ``None``, or a
    function that raises NotImplementedError) is "not done"; any other error is a failure that
    says which error, never a traceback."""
    if answer is None or answer is Ellipsis:
        return Result(exercise, "not done", "not done yet: write your answer above, then run this")
    if exercise.kind != "implement" and measured and any(v is None for v in measured.values()):
        return Result(exercise, "not done", "not done yet: run the measuring cell first")
    try:
        problem = exercise.check_answer(answer, **measured)
    except NotImplementedError:
        why = "run the measuring cell first" if not measured else "replace the NotImplementedError"
        return Result(exercise, "not done", f"not done yet: {why}")
    except _StudentError as err:
        if isinstance(err.__cause__, NotImplementedError):
            return Result(exercise, "not done", "not done yet: replace the NotImplementedError")
        return Result(exercise, "fail", f"{err}\nHint: {exercise.hint}")
    if problem is None:
        return Result(exercise, "pass", "passed")
    what, expected, got = problem
    return Result(
        exercise,
        "fail",
        f"{what}: expected {_show(expected)}, got {_show(got)}\nHint: {exercise.hint}",
    )


class _StudentError(Exception):
    """The student's function raised: the message names the case and the error."""


def call(fn: Callable, case: Case) -> Any:
    """``fn(*case.args, **case.kwargs)``; an error it raises becomes one line naming the case."""
    try:
        return fn(*_copies(case.args), **case.kwargs)
    except NotImplementedError as err:
        raise _StudentError("not done") from err
    except Exception as err:
        raise _StudentError(
            f"on {case.what}, your function raised {type(err).__name__}: {err}"
        ) from err


def compare_cases(
    fn: Callable,
    reference: Callable,
    cases: Sequence[Case],
    rtol: float = 1e-9,
    atol: float = 1e-12,
) -> tuple[str, Any, Any] | None:
    """The first case on which ``fn`` and ``reference`` disagree beyond the tolerance (each
    value of a returned tuple compared in turn): (what, expected, got) of the part that differs;
    or None."""
    for case in cases:
        want = reference(*_copies(case.args), **case.kwargs)
        got = call(fn, case)
        problem = compare(want, got, rtol, atol)
        if problem is not None:
            where, w, g = problem
            return f"on {case.what}{where}", w, g
    return None


def compare(want: Any, got: Any, rtol: float, atol: float) -> tuple[str, Any, Any] | None:
    """None when ``got`` matches ``want`` (numbers and arrays within the tolerance, tuples part
    by part); else (where they part, e.g. ", value 2", the expected part, the part got)."""
    if isinstance(want, tuple):
        if not isinstance(got, (tuple, list)) or len(got) != len(want):
            return f", a tuple of {len(want)} values was expected", want, got
        for i, (w, g) in enumerate(zip(want, got, strict=True)):
            problem = compare(w, g, rtol, atol)
            if problem is not None:
                where, pw, pg = problem
                return f", value {i + 1}{where}", pw, pg
        return None
    if isinstance(want, str):
        return None if want == got else ("", want, got)
    w = np.asarray(want, dtype=float)
    try:
        g = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        return ", not a number or an array of numbers", want, got
    if g.shape != w.shape:
        return f", shape {g.shape} where {w.shape} was expected", w, g
    if not np.allclose(g, w, rtol=rtol, atol=atol, equal_nan=True):
        return "", w, g
    return None


def _copies(args: tuple) -> tuple:
    """The arguments, arrays copied: a student's function may change them in place."""
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


def _show(value: Any) -> str:
    """A value in a few characters: numbers to 4 significant digits, arrays by their first few."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = float(value)
    if isinstance(value, (float, np.floating)) and math.isfinite(value):
        return f"{value:.4g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(_show(v) for v in value) + ")"
    if isinstance(value, np.ndarray) or isinstance(value, list):
        a = np.asarray(value, dtype=float) if _numeric(value) else None
        if a is not None:
            flat = a.ravel()
            head = ", ".join(f"{v:.4g}" for v in flat[:4])
            more = ", ..." if flat.size > 4 else ""
            return f"array{tuple(a.shape)} [{head}{more}]"
    return repr(value)


def _numeric(value: Any) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True
