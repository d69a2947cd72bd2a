"""The checker behind every exercise: it runs a student's answer on a set of cases and says pass,
"not done yet", or which case failed (expected against got) with a hint, never a traceback.

An :class:`Exercise` is one of four kinds:

* ``implement``: the answer is a function the library has; each :class:`Case` calls it and
  compares what it returns with the reference (the library's own function) within a tolerance;
* ``predict``: the answer is a number or a word written down *before* the cell that measures it
  runs; the check compares it with what the measurement gives;
* ``explore``: the answer is a value the student found (a directive, a level); the check runs
  the library on it and compares the outcome with the goal;
* ``closed-loop``: the answer is the function of an earlier implement-exercise, which the check
  runs inside the real system (the bilateral pair, the demonstrations, a rollout, Table II:
  :mod:`~bimode_edu.exercises.loops`) beside the library's own run; it passes when the closed
  system behaves as the library's does. It has a time limit of its own (``time_limit_s``).

Why a checker of our own and not otter-grader or nbgrader: both grade notebooks assigned from a
master (otter's ``grader.check`` needs the tests an ``otter assign`` run writes beside the
notebook; nbgrader its course database and a release step), while our notebooks are executed as
committed by the book and by CI, must run to their end with every exercise unsolved, and compare
answers with the library's own functions on cases drawn from the simulation. The checks here are
plain functions of the package, tested against reference solutions and wrong answers
(``tests/test_exercises.py``); ``bimode-edu exercises grade`` applies the same checks to
submitted notebooks.

What a check guards against, besides a wrong formula (issue 44):

* an answer tuned to the fixed cases: each implement-check also draws a few cases from a seed of
  the student's own (:func:`student`, the environment variable ``BIMODE_EDU_STUDENT``; unset,
  one fixed seed, so that tests and the book are reproducible);
* an answer that changes its arguments: every call gets deep copies, and the cases' arrays are
  read-only, so that the shared case data never change;
* an answer that never returns: a time limit (:data:`TIME_LIMIT_S`, ``BIMODE_EDU_TIME_LIMIT``)
  on the whole check, see :func:`within_time_limit`;
* an answer that raises anything, ``sys.exit()``'s SystemExit included: one line naming the
  exception and the case (a KeyboardInterrupt, the notebook's stop button, still stops);
* the right numbers as text, or None from a forgotten ``return``: the type is checked before the
  value, and the message says what came;
* float32: an answer or a case in float32 is compared with float32's tolerance
  (:data:`FLOAT32_RTOL`); a value that differs shows the digits where it does, and by how much;
* a predict or explore number that is NaN, infinite, a bool or text (:func:`a_number`).
"""

from __future__ import annotations

import contextvars
import copy
import hashlib
import html
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The kinds of exercise.
KINDS = ("implement", "predict", "explore", "closed-loop")
#: The kinds whose answer is a function.
FUNCTION_KINDS = ("implement", "closed-loop")

#: Seconds one check (all its cases together) may take before it says that the answer "did not
#: return"; the environment variable ``BIMODE_EDU_TIME_LIMIT`` (seconds, 0 for none) overrides it.
TIME_LIMIT_S = 10.0
TIME_LIMIT_VARIABLE = "BIMODE_EDU_TIME_LIMIT"
#: The environment variable whose text seeds the cases a check draws for one student (a teacher
#: may set it per student, e.g. to the name of the submitted notebook); unset or empty, every
#: check draws the cases of :data:`DEFAULT_STUDENT`.
STUDENT_VARIABLE = "BIMODE_EDU_STUDENT"
DEFAULT_STUDENT = "bimode-edu"
#: The relative tolerance of a value in float32 (about 100 of its rounding steps, 1.2e-7 each):
#: used when the answer returns float32 values or a case gives it float32 arrays; the absolute
#: tolerance is the same fraction of the case's largest expected value.
FLOAT32_RTOL = 1e-5


@dataclass(frozen=True)
class Case:
    """One call of an implement-exercise's function: its arguments and a few words on what the
    case is (shown when it fails). Its numpy arrays are made read-only: each call gets copies."""

    args: tuple
    what: str
    kwargs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        _freeze(self.args)
        _freeze(self.kwargs)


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
    hint: str  # the idea to look at, never the formula: the solution is one click further
    reference: Any = None
    #: implement: what the function returns, each with its unit ("velocity (rad/s)"), one per
    #: value of a returned tuple; a failing case names the one that differs.
    returns: tuple[str, ...] = ()
    #: Seconds its check may take when ``BIMODE_EDU_TIME_LIMIT`` is not set; None:
    #: :data:`TIME_LIMIT_S` (a closed-loop check runs the system twice and takes longer).
    time_limit_s: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"exercise {self.id}: kind {self.kind!r}, expected one of {KINDS}")
        if self.kind == "implement" and not self.returns:
            raise ValueError(f"exercise {self.id}: name what its function returns (returns=)")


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
    function that raises NotImplementedError) is "not done"; anything else that goes wrong (an
    exception, a hang past the time limit, a value of the wrong type) is a failure that says
    what, in one line, never a traceback. Only a KeyboardInterrupt (the stop button) goes on."""
    if answer is None or answer is Ellipsis:
        return Result(exercise, "not done", "not done yet: write your answer above, then run this")
    if exercise.kind != "implement" and measured and any(v is None for v in measured.values()):
        return Result(exercise, "not done", "not done yet: run the measuring cell first")

    def fail(message: str) -> Result:
        return Result(exercise, "fail", f"{message}\nHint: {exercise.hint}")

    if exercise.kind in FUNCTION_KINDS and not callable(answer):
        return fail(f"expected a function (a def), got {_kind_of(answer)}")
    progress = _Progress()
    token = _PROGRESS.set(progress)
    try:
        problem = within_time_limit(
            lambda: exercise.check_answer(answer, **measured), progress, exercise.time_limit_s
        )
    except KeyboardInterrupt:
        raise
    except NotImplementedError as err:
        if exercise.kind == "closed-loop":  # the earlier exercise is still its stub
            return Result(exercise, "not done", f"not done yet: {err}")
        why = "run the measuring cell first" if not measured else "replace the NotImplementedError"
        return Result(exercise, "not done", f"not done yet: {why}")
    except _StudentError as err:
        if isinstance(err.__cause__, NotImplementedError):
            return Result(exercise, "not done", "not done yet: replace the NotImplementedError")
        return fail(str(err))
    except AnswerError as err:
        return fail(str(err))
    except TimeLimitExceeded as err:
        where = f"on {progress.case}, " if progress.case else ""
        return fail(f"{where}{err}")
    except BaseException as err:  # SystemExit and the like: reported, not raised
        where = f" (on {progress.case})" if progress.case else ""
        return fail(f"the check could not use your answer{where}: {describe_error(err)}")
    finally:
        _PROGRESS.reset(token)
    if problem is None:
        return Result(exercise, "pass", "passed")
    what, expected, got = problem
    return fail(f"{what}: expected {_show(expected)}, got {_show(got)}")


class _StudentError(Exception):
    """The student's function raised: the message names the case and the error."""


class AnswerError(Exception):
    """A predict or explore answer that is not of the kind asked (text for a number, NaN): the
    message says what came and what was expected."""


# --- the time limit ---------------------------------------------------------------------------
class TimeLimitExceeded(BaseException):
    """The check ran past its time limit. A BaseException, so that a student's ``except
    Exception`` around a loop does not swallow it."""


@dataclass
class _Progress:
    """Where a check is: the case being called (for a message), the alarm to stop."""

    case: str = ""
    alarm: _Alarm | None = None


_PROGRESS: contextvars.ContextVar[_Progress | None] = contextvars.ContextVar(
    "bimode_edu_check", default=None
)


def time_limit(default: float | None = None) -> float:
    """Seconds a check may take: ``BIMODE_EDU_TIME_LIMIT`` if set to a number, else ``default``
    (an exercise's own ``time_limit_s``) or :data:`TIME_LIMIT_S`; 0 or less: no limit."""
    fallback = float(TIME_LIMIT_S if default is None else default)
    text = os.environ.get(TIME_LIMIT_VARIABLE, "").strip()
    try:
        return float(text) if text else fallback
    except ValueError:
        return fallback


def within_time_limit(
    run: Callable[[], Any], progress: _Progress | None = None, default: float | None = None
) -> Any:
    """``run()``, stopped with :class:`TimeLimitExceeded` after :func:`time_limit` seconds
    (``default``: the exercise's own limit where the environment sets none).

    How: on POSIX (Linux, macOS) in the main thread, which is where a Jupyter kernel runs a cell,
    the call runs right there under ``signal.setitimer``; its SIGALRM raises in the student's
    code, which therefore really stops (a long numpy call is only interrupted when it returns),
    and the kernel is left clean. The timer repeats each second until the check ends, so that an
    answer that swallows one (a bare ``except:``) is stopped by the next; the handler and any
    timer set before (a grader's) are put back afterwards. Elsewhere (Windows, which has no
    setitimer, or a check run from another thread, e.g. a grader's pool) the call runs in a
    daemon worker thread that the check waits for: a thread cannot be killed, so the message
    says that it may still be running and that a kernel restart stops it.
    """
    limit = time_limit(default)
    if limit <= 0 or not math.isfinite(limit):
        return run()
    if hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread():
        try:
            return _under_alarm(run, limit, progress)
        except _NoAlarm:
            pass  # SIGALRM not ours to take here: fall back to a thread
    return _in_thread(run, limit)


class _NoAlarm(Exception):
    pass


class _Alarm:
    def __init__(self, limit: float) -> None:
        self.limit, self.armed = limit, False

    def __call__(self, signum, frame) -> None:
        if self.armed:
            raise TimeLimitExceeded(f"your function did not return within {self.limit:g} s")


def _under_alarm(run: Callable[[], Any], limit: float, progress: _Progress | None) -> Any:
    alarm = _Alarm(limit)
    try:
        previous = signal.signal(signal.SIGALRM, alarm)
    except (ValueError, OSError) as err:
        raise _NoAlarm from err
    # Someone else's timer (a grader's limit on the whole cell): paused meanwhile, and ours no
    # longer than what it had left; put back afterwards, less the time the check took.
    earlier = signal.setitimer(signal.ITIMER_REAL, 0)
    if earlier[0] > 0:
        alarm.limit = limit = min(limit, earlier[0])
    start = time.monotonic()
    if progress is not None:
        progress.alarm = alarm
    alarm.armed = True
    signal.setitimer(signal.ITIMER_REAL, limit, 1.0)
    try:
        return run()
    finally:
        alarm.armed = False
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous if previous is not None else signal.SIG_DFL)
        if earlier[0] > 0:
            left = max(earlier[0] - (time.monotonic() - start), 1e-3)
            signal.setitimer(signal.ITIMER_REAL, left, earlier[1])


def _in_thread(run: Callable[[], Any], limit: float) -> Any:
    box: dict[str, Any] = {}
    context = contextvars.copy_context()  # the same _Progress in the worker

    def work() -> None:
        try:
            box["value"] = context.run(run)
        except BaseException as err:  # handed to the waiting thread
            box["error"] = err

    worker = threading.Thread(target=work, name="bimode-edu check", daemon=True)
    worker.start()
    worker.join(limit)
    if worker.is_alive():
        raise TimeLimitExceeded(
            f"your function did not return within {limit:g} s; it may still be running in "
            "the background (restart the kernel if the notebook stays slow)"
        )
    if "error" in box:
        raise box["error"]
    return box["value"]


# --- the seed of a student's drawn cases --------------------------------------------------------
def student() -> str:
    """The text that seeds the cases drawn for this student: ``BIMODE_EDU_STUDENT``, or
    :data:`DEFAULT_STUDENT` when it is unset or empty."""
    return os.environ.get(STUDENT_VARIABLE, "").strip() or DEFAULT_STUDENT


def drawn_rng(key: str) -> np.random.Generator:
    """The generator of exercise ``key``'s drawn cases for :func:`student`: the same student
    always draws the same cases, another student others (SHA-256 of the two, not ``hash()``,
    which changes with every Python process)."""
    digest = hashlib.sha256(f"{student()}\n{key}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def drawn_cases(draw: Callable[[np.random.Generator], Sequence[Case]], key: str) -> list[Case]:
    """The cases ``draw`` gives for this student, each labelled as drawn."""
    cases = list(draw(drawn_rng(key)))
    return [
        Case(c.args, f"drawn case {i + 1} of {len(cases)} ({c.what})", c.kwargs)
        for i, c in enumerate(cases)
    ]


# --- calling the student's function --------------------------------------------------------------
def call(fn: Callable, case: Case) -> Any:
    """``fn(*case.args, **case.kwargs)`` on deep copies; whatever it raises becomes one line
    naming the case (a KeyboardInterrupt excepted: the stop button must stop)."""
    progress = _PROGRESS.get()
    if progress is not None:
        progress.case = case.what
    try:
        return fn(*_copies(case.args), **_copies(case.kwargs))
    except KeyboardInterrupt:
        raise
    except TimeLimitExceeded as err:
        if progress is not None and progress.alarm is not None:
            progress.alarm.armed = False
        raise _StudentError(f"on {case.what}, {err}") from None
    except NotImplementedError as err:
        raise _StudentError("not done") from err
    except BaseException as err:  # SystemExit too: sys.exit() must not escape
        raise _StudentError(f"on {case.what}, your function raised {describe_error(err)}") from err


def describe_error(err: BaseException) -> str:
    """An exception in one line: its type and message (shortened), with a word on SystemExit."""
    text = " ".join(str(err).split())
    if len(text) > 160:
        text = text[:157] + "..."
    name = type(err).__name__
    said = f"{name}: {text}" if text else name
    if isinstance(err, SystemExit):
        said += " (sys.exit() or exit() ends the whole program: return the value instead)"
    return said


def compare_cases(
    fn: Callable,
    reference: Callable,
    cases: Sequence[Case],
    rtol: float = 1e-9,
    atol: float = 1e-12,
    names: Sequence[str] = (),
    draw: Callable[[np.random.Generator], Sequence[Case]] | None = None,
    key: str = "",
) -> tuple[str, Any, Any] | None:
    """The first case on which ``fn`` and ``reference`` disagree beyond the tolerance (each
    value of a returned tuple compared in turn): (what, expected, got) of the part that differs,
    named by ``names`` (the exercise's ``returns``: one name, or one per value of a tuple);
    or None. ``draw(rng)`` gives further cases, drawn for the student (:func:`drawn_rng` of
    ``key``, the exercise's id). Where the case's arguments or the answer hold float32 values,
    the tolerance is float32's (:data:`FLOAT32_RTOL`)."""
    every = list(cases) + (drawn_cases(draw, key) if draw is not None else [])
    for case in every:
        want = reference(*_copies(case.args), **_copies(case.kwargs))
        got = call(fn, case)
        r, a = rtol, atol
        if _low_precision(got) or _low_precision(case.args) or _low_precision(case.kwargs):
            scale = max(_magnitude(want), _magnitude(case.args), _magnitude(case.kwargs))
            r, a = max(rtol, FLOAT32_RTOL), max(atol, FLOAT32_RTOL * scale)
            a = max(a, 10.0 * _sensitivity(reference, case, want))
        problem = compare(want, got, r, a, names)
        if problem is not None:
            where, w, g = problem
            return f"on {case.what}{where}", w, g
    return None


def compare(
    want: Any, got: Any, rtol: float, atol: float, names: Sequence[str] = ()
) -> tuple[str, Any, Any] | None:
    """None when ``got`` matches ``want`` (numbers and arrays within the tolerance, tuples part
    by part); else (where they part, e.g. ", velocity (rad/s)", what was expected, what came:
    both as words). ``names``: the returned value's name, or one per value of a returned tuple
    (without them a part is "value N"). A number must come as a number (text, None or a bool
    does not), an array as an array of numbers of the expected shape."""
    names = (names,) if isinstance(names, str) else tuple(names)
    if isinstance(want, tuple):
        labels = names if len(names) == len(want) else [f"value {i + 1}" for i in range(len(want))]
        if not isinstance(got, (tuple, list)) or len(got) != len(want):
            where = f", {len(want)} values were expected ({', '.join(labels)})"
            return where, want, Said(_kind_of(got))
        for i, (w, g) in enumerate(zip(want, got, strict=True)):
            problem = compare(w, g, rtol, atol)
            if problem is not None:
                where, pw, pg = problem
                return f", {labels[i]}{where}", pw, pg
        return None
    if len(names) == 1:
        problem = compare(want, got, rtol, atol)
        return None if problem is None else (f", {names[0]}{problem[0]}", *problem[1:])
    if isinstance(want, str):
        return None if want == got else ("", want, got)
    w = np.asarray(want)
    g, why = _numbers(got)
    if g is None:
        return "", Said(_expected_kind(w)), Said(why)
    if g.shape != w.shape:
        return f", shape {g.shape} where {w.shape} was expected", w, g
    if w.dtype.kind == "b":
        if g.dtype.kind != "b" and not np.isin(g, (0, 1)).all():
            return "", Said(_expected_kind(w)), Said(f"{_kind_of(got)} {_show(g)}")
        g = g.astype(bool)
    elif g.dtype.kind == "b":
        return "", Said(_expected_kind(w)), Said(f"{_kind_of(got)} {_show(got)}")
    wf, gf = w.astype(float), g.astype(float)
    close = np.isclose(gf, wf, rtol=rtol, atol=atol, equal_nan=True)
    if close.all():
        return None
    return "", *_mismatch(wf, gf, close, rtol, atol)


# --- what a value is, in words ------------------------------------------------------------------
class Said(str):
    """Text that a message shows as it is (not as a repr)."""


def _numbers(value: Any) -> tuple[np.ndarray | None, str]:
    """(the value as an array, "") when it is a number or an array of numbers (a torch tensor
    too); else (None, what it is, in words)."""
    if value is None:
        return None, "None (a missing return?)"
    if isinstance(value, (str, bytes)):
        return None, f"{_kind_of(value)} {_short(repr(value))} (text, not a number)"
    if hasattr(value, "detach") and hasattr(value, "numpy"):  # a torch tensor
        try:
            value = value.detach().cpu()
            value = value.numpy() if value.dtype.itemsize >= 4 else value.float().numpy()
        except (TypeError, RuntimeError) as err:
            return None, f"a tensor numpy cannot read ({describe_error(err)})"
    try:
        a = np.asarray(value)
    except Exception:  # a ragged list and the like
        return None, f"{_kind_of(value)} that is not an array of numbers"
    if a.dtype.kind in "biuf":
        return a, ""
    if a.dtype.kind in "US":
        return None, f"{_kind_of(value)} holding text {_short(repr(value))} (text, not numbers)"
    if a.dtype.kind == "c":
        return None, f"{_kind_of(value)} of complex numbers"
    return None, f"{_kind_of(value)} that is not an array of numbers ({_short(repr(value))})"


def _kind_of(value: Any) -> str:
    """ "a str", "a tuple of 3", "an ndarray (5,) of float32": what a value is."""
    name = type(value).__name__
    article = "an" if name[:1].lower() in "aeiou" else "a"
    if value is None:
        return "None (a missing return?)"
    if isinstance(value, (tuple, list)):
        return f"{article} {name} of {len(value)}"
    if isinstance(value, np.ndarray):
        return f"an array {value.shape} of {value.dtype}"
    if isinstance(value, (str, bytes)):
        return f"{article} {name}"
    if isinstance(value, (bool, np.bool_)):
        return f"a bool {value}"
    if isinstance(value, (int, float, np.number)):
        return f"{article} {name} {_show(value)}"
    return f"{article} {name}"


def _expected_kind(w: np.ndarray) -> str:
    if w.dtype.kind == "b":
        return "True/False" if w.ndim == 0 else f"an array {w.shape} of True/False"
    return "a number" if w.ndim == 0 else f"an array {w.shape} of numbers"


def _short(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _mismatch(
    w: np.ndarray, g: np.ndarray, close: np.ndarray, rtol: float, atol: float
) -> tuple[Said, Said]:
    """(expected, got) in words where they differ: as many digits as it takes to see it, and by
    how much when four digits do not."""
    if w.ndim == 0:
        ws, gs, note = _pair(float(w), float(g), rtol, atol)
        return Said(ws), Said(gs + note)
    gap = np.where(close, -1.0, np.abs(np.nan_to_num(g - w, nan=np.inf, posinf=np.inf)))
    at = np.unravel_index(int(np.argmax(gap)), w.shape)
    ws, gs, note = _pair(float(w[at]), float(g[at]), rtol, atol)
    index = "[" + ", ".join(str(int(i)) for i in at) + "]"
    return Said(_show(w)), Said(f"{_show(g)}; at {index}: expected {ws}, got {gs}{note}")


def _pair(w: float, g: float, rtol: float, atol: float) -> tuple[str, str, str]:
    """Two numbers with the fewest digits (4 at least) that tell them apart, and a note of the
    difference and the tolerance when 4 digits do not."""
    for digits in range(4, 18):
        ws, gs = f"{w:.{digits}g}", f"{g:.{digits}g}"
        if ws != gs:
            break
    if digits == 4 or not (math.isfinite(w) and math.isfinite(g)):
        return ws, gs, ""
    diff, tol = abs(g - w), atol + rtol * abs(w)
    note = f" (differs by {diff:.2g}; the tolerance is {tol:.2g}"
    if diff <= FLOAT32_RTOL * max(abs(w), 1e-30) and tol < FLOAT32_RTOL * abs(w):
        note += ": float32 rounding? return the float32 values as they are, or use float64"
    return ws, gs, note + ")"


def _show(value: Any) -> str:
    """A value in a few characters: numbers to 4 significant digits, arrays by their first few."""
    if isinstance(value, Said):
        return str(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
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
    return _short(repr(value), 80)


def _numeric(value: Any) -> bool:
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return False
    return a.dtype.kind in "biuf"


# --- predict and explore: a number written down ---------------------------------------------------
def a_number(answer: Any, what: str) -> float:
    """A predict or explore answer that must be a number, as a float; :class:`AnswerError`
    saying what came when it is text, a bool, an array, NaN or an infinity. ``what``: the
    quantity with its unit ("seconds per stroke")."""
    if isinstance(answer, (bool, np.bool_)):
        raise AnswerError(f"the answer is {answer}, a bool; expected a number ({what})")
    if isinstance(answer, (str, bytes)):
        raise AnswerError(
            f"the answer is {_kind_of(answer)} {_short(repr(answer))}; expected a number "
            f"({what}): write it without quotes"
        )
    a, why = _numbers(answer)
    if a is None or a.dtype.kind not in "iuf":
        raise AnswerError(f"the answer is {why or _kind_of(answer)}; expected a number ({what})")
    if a.ndim != 0:
        raise AnswerError(f"the answer is {_kind_of(answer)}; expected one number ({what})")
    value = float(a)
    if math.isnan(value):
        raise AnswerError(f"NaN is not an answer: write the number you expect ({what})")
    if math.isinf(value):
        raise AnswerError(f"{value} is not an answer: write the finite number you expect ({what})")
    return value


# --- copies and precision -------------------------------------------------------------------------
def _copies(value: Any) -> Any:
    """Deep copies of a case's arguments (arrays, tensors, lists, dicts): a student's function may
    change them in place, and the reference must see them as they were."""
    return copy.deepcopy(value)


def _freeze(value: Any, depth: int = 0) -> None:
    """Make the numpy arrays in a case's arguments read-only (nested tuples, lists, dicts)."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif depth < 4 and isinstance(value, (tuple, list)):
        for v in value:
            _freeze(v, depth + 1)
    elif depth < 4 and isinstance(value, dict):
        for v in value.values():
            _freeze(v, depth + 1)


def _low_precision(value: Any, depth: int = 0) -> bool:
    """Whether a value holds floats of fewer than 64 bits (numpy or torch)."""
    if isinstance(value, (tuple, list)):
        return depth < 4 and any(_low_precision(v, depth + 1) for v in value[:64])
    if isinstance(value, dict):
        return depth < 4 and any(_low_precision(v, depth + 1) for v in value.values())
    dtype = getattr(value, "dtype", None)
    if isinstance(dtype, np.dtype):
        return dtype.kind == "f" and dtype.itemsize < 8
    return bool(getattr(dtype, "is_floating_point", False)) and getattr(dtype, "itemsize", 8) < 8


def _sensitivity(reference: Callable, case: Case, want: Any) -> float:
    """How far the reference moves when the case's floats are rounded to float32: what a float32
    answer may be off by where a difference of near-equal inputs cancels (0 when the reference
    cannot take the rounded inputs)."""
    try:
        moved = reference(*_rounded32(_copies(case.args)), **_rounded32(_copies(case.kwargs)))
        parts = zip(*(v if isinstance(v, tuple) else (v,) for v in (want, moved)), strict=True)
        gaps = [np.abs(np.asarray(w, dtype=float) - np.asarray(m, dtype=float)) for w, m in parts]
    except Exception:
        return 0.0
    finite = [g[np.isfinite(g)] for g in gaps]
    return max((float(g.max()) for g in finite if g.size), default=0.0)


def _rounded32(value: Any, depth: int = 0) -> Any:
    """The value with its floats rounded to float32's precision, each kept of its own type."""
    if isinstance(value, float):
        return float(np.float32(value))
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return value.astype(np.float32).astype(value.dtype)
    if hasattr(value, "detach") and getattr(value.dtype, "is_floating_point", False):
        return value.float().to(value.dtype)
    if depth < 4 and isinstance(value, (tuple, list)):
        return type(value)(_rounded32(v, depth + 1) for v in value)
    if depth < 4 and isinstance(value, dict):
        return {k: _rounded32(v, depth + 1) for k, v in value.items()}
    return value


def _magnitude(value: Any, depth: int = 0) -> float:
    """The largest finite magnitude of the floats in a value (nested tuples, lists, dicts)."""
    if isinstance(value, (tuple, list)) and depth < 4 and not _numeric_list(value):
        return max((_magnitude(v, depth + 1) for v in value), default=0.0)
    if isinstance(value, dict) and depth < 4:
        return max((_magnitude(v, depth + 1) for v in value.values()), default=0.0)
    if isinstance(value, (bool, int, str, bytes)) or value is None:
        return 0.0
    a, _ = _numbers(value)
    if a is None or a.dtype.kind != "f":
        return 0.0
    a = np.abs(a[np.isfinite(a)])
    return float(a.max()) if a.size else 0.0


def _numeric_list(value: Any) -> bool:
    return all(isinstance(v, (float, np.floating)) for v in value[:64]) and len(value) > 0
