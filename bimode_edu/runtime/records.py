"""The shapes of the records the package publishes, checked when they are written and when read.

A published evaluation (``KEY-grid.json``, ``KEY-unseen.json``, ``KEY-posterior.json``), the
explorer's grid of rollouts (``KEY-explorer.json``) and a study's list of runs (``runs.json``)
are plain JSON. Their SHA-256 in an ``index.json`` tells that a file is the one published; these
checks tell that what it holds can be used: every key a reader takes is there, of the type and
length it expects, and every number that must be finite is. One function per record, used by the
writer (nothing is published that its own reader refuses) and by every reader (a damaged or
hand-edited file is refused in one line naming the file, the key and the value).

NaN has a meaning in an evaluation (a level at which no trial completed three strokes has no
mean; an axis without a line has no MDE, and says why in a ``note``), so it is accepted exactly
there and nowhere else.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class _Checker:
    """Refusals naming one file: ``FILE: KEY = VALUE; expected WHAT``."""

    def __init__(self, path: object) -> None:
        self.path = path

    def fail(self, key: str, value: Any, expected: str) -> None:
        raise ValueError(f"{self.path}: {key} = {_show(value)}; expected {expected}")

    def missing(self, key: str, expected: str) -> None:
        raise ValueError(f"{self.path}: no {key}; expected {expected}")

    def get(self, obj: Mapping, key: str, where: str, expected: str) -> Any:
        if key not in obj:
            self.missing(f"{where}{key}", expected)
        return obj[key]

    def mapping(self, obj: Mapping, key: str, where: str = "") -> Mapping:
        value = self.get(obj, key, where, "an object")
        if not isinstance(value, Mapping):
            self.fail(f"{where}{key}", value, "an object")
        return value

    def sequence(self, obj: Mapping, key: str, where: str = "", length: int | None = None) -> list:
        value = self.get(obj, key, where, "a list")
        if not isinstance(value, list):
            self.fail(f"{where}{key}", value, "a list")
        if length is not None and len(value) != length:
            self.fail(f"len({where}{key})", len(value), f"{length}")
        return value

    def number(
        self,
        value: Any,
        key: str,
        lo: float | None = None,
        hi: float | None = None,
        nan: bool = False,
        integer: bool = False,
    ) -> float:
        """``value`` as a number: finite (or NaN where ``nan``), within [lo, hi]."""
        kind = "an integer" if integer else "a number"
        rng = _range(lo, hi)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, value, f"{kind}{rng}")
        if integer and not float(value).is_integer():
            self.fail(key, value, f"{kind}{rng}")
        if math.isnan(value) and nan:
            return float(value)
        if not math.isfinite(value):
            self.fail(key, value, f"a finite number{rng}")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            self.fail(key, value, f"{kind}{rng}")
        return float(value)

    def numbers(self, values: list, key: str, **limits) -> None:
        for i, v in enumerate(values):
            self.number(v, f"{key}[{i}]", **limits)

    def field(self, obj: Mapping, key: str, where: str = "", **limits) -> float:
        return self.number(self.get(obj, key, where, "a number"), f"{where}{key}", **limits)

    def text(self, obj: Mapping, key: str, where: str = "") -> str:
        value = self.get(obj, key, where, "a text")
        if not isinstance(value, str):
            self.fail(f"{where}{key}", value, "a text")
        return value


def _range(lo: float | None, hi: float | None) -> str:
    if lo is not None and hi is not None:
        return f" in [{lo:g}, {hi:g}]"
    if lo is not None:
        return f" >= {lo:g}"
    return f" <= {hi:g}" if hi is not None else ""


def _show(value: Any) -> str:
    if isinstance(value, float):
        return (
            repr(value) if math.isfinite(value) else ("NaN" if math.isnan(value) else repr(value))
        )
    text = json.dumps(value, default=str)  # as the file writes it
    return text if len(text) <= 60 else text[:57] + "..."


def read_json(path: Path) -> Any:
    """The JSON of ``path``, or one line naming the file (unreadable, truncated, not JSON)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot be read ({err})") from err
    except ValueError as err:  # json.JSONDecodeError: truncated or not JSON
        raise ValueError(f"{path}: not valid JSON (truncated or damaged: {err})") from err


# --------------------------------------------------------------------------------------------
# One record each
# --------------------------------------------------------------------------------------------
def check_record(name: str, record: Any, path: object) -> Any:
    """Check the published record ``name`` (``KEY-KIND.json``) by its kind; returns it."""
    kind = name.rsplit("-", 1)[-1].removesuffix(".json") if name.endswith(".json") else ""
    checks = {
        "grid": check_evaluation,
        "unseen": check_unseen,
        "explorer": check_explorer,
        "posterior": check_posterior,
    }
    if kind not in checks:
        raise ValueError(
            f"{path}: a published record of kind {kind!r}; expected one of {sorted(checks)}"
        )
    if not isinstance(record, Mapping):
        raise ValueError(f"{path}: holds {type(record).__name__}; expected a JSON object")
    checks[kind](record, path)
    return record


def _rows(c: _Checker, record: Mapping) -> None:
    """An evaluation's trials: directives in [0, 1], a stroke count, features finite or NaN
    (a trial with fewer than three strokes has none), success a yes or no."""
    rows = c.sequence(record, "rows")
    for i, row in enumerate(rows):
        at = f"rows[{i}]."
        if not isinstance(row, Mapping):
            c.fail(at[:-1], row, "an object")
        for key in ("y_temp", "y_phys"):
            c.field(row, key, at, lo=0.0, hi=1.0)
        c.field(row, "seed", at, lo=0, integer=True)
        c.field(row, "strokes", at, lo=0, integer=True)
        for key in ("temporal", "physical"):
            c.field(row, key, at, nan=True)
        if not isinstance(c.get(row, "success", at, "true or false"), bool):
            c.fail(f"{at}success", row["success"], "true or false")


def _axes(c: _Checker, record: Mapping) -> None:
    """Per axis: the MDE and slope ratio, finite where the axis has a line, NaN with a note
    where it has none; the line's slope, intercept and R > 0."""
    axes = c.mapping(record, "axes")
    for axis in ("temporal", "physical"):
        entry = c.mapping(axes, axis, "axes.")
        at = f"axes.{axis}."
        line = entry.get("line")
        has_line = isinstance(line, Mapping)
        c.field(entry, "mde", at, lo=0.0, nan=not has_line)
        c.field(entry, "slope_ratio", at, nan=not has_line)  # (negative: a reversed dial)
        if has_line:
            c.field(line, "a", f"{at}line.")
            c.field(line, "b", f"{at}line.")
            c.field(line, "R", f"{at}line.", lo=0.0)
            if line["R"] <= 0:
                c.fail(f"{at}line.R", line["R"], "R > 0 (the demonstrations' range)")
        elif line is not None:
            c.fail(f"{at}line", line, "an object, or null with a note")
        elif not isinstance(entry.get("note"), str):
            c.missing(f"{at}note", "a note saying why the axis has no line")


def check_evaluation(record: Mapping, path: object) -> None:
    """A published evaluation of one policy on the grid of trained levels (Table II's cell)."""
    c = _Checker(path)
    _rows(c, record)
    _axes(c, record)
    c.field(record, "tsr", lo=0.0, hi=1.0)
    n = c.field(record, "n", lo=1, integer=True)
    c.field(record, "successes", lo=0, hi=n, integer=True)
    if len(record["rows"]) != n:
        c.fail("len(rows)", len(record["rows"]), f"n ({int(n)})")


def check_unseen(record: Mapping, path: object) -> None:
    """A published evaluation at levels never demonstrated: per axis and unseen level the
    feature's mean (NaN where no trial has one) against the reference line, and the MDE and
    slope ratio with the unseen levels and over the trained ones (NaN where there is no line)."""
    c = _Checker(path)
    _rows(c, record)
    c.numbers(c.sequence(record, "levels"), "levels", lo=0.0, hi=1.0)
    axes = c.mapping(record, "axes")
    trained = c.mapping(record, "trained")
    for axis in ("temporal", "physical"):
        entry = c.mapping(axes, axis, "axes.")
        at = f"axes.{axis}."
        for level, stats in c.mapping(entry, "per_level", at).items():
            where = f'{at}per_level["{level}"].'
            if not isinstance(stats, Mapping):
                c.fail(where[:-1], stats, "an object")
            c.field(stats, "n", where, lo=0, integer=True)
            c.field(stats, "reference", where)
            for key in ("mean", "std"):
                c.field(stats, key, where, nan=True)
        with_unseen = c.mapping(entry, "with_unseen", at)
        own = c.mapping(trained, axis, "trained.")
        for block, where in ((with_unseen, f"{at}with_unseen."), (own, f"trained.{axis}.")):
            c.field(block, "mde", where, lo=0.0, nan=True)
            c.field(block, "slope_ratio", where, nan=True)


def check_posterior(record: Mapping, path: object) -> None:
    """A study's measurement of z_u's posterior (every number finite)."""
    c = _Checker(path)
    for key in ("l1_training", "l1_zu_zero", "l1_inference", "shift", "kl_u", "kl_c"):
        c.field(record, key)
    for key in ("zu_mean_abs", "zu_sigma", "zu_spread"):
        c.field(record, key, lo=0.0)
    for key in ("kl_u_per_dim", "zu_spread_per_dim"):
        c.numbers(c.sequence(record, key), key)


def check_explorer(record: Mapping, path: object) -> None:
    """The explorer's grid: a rollout per point of the grid squared, each with traces of one
    length, frames of 12 numbers and one time each; every number finite (a feature a rollout
    does not have is null)."""
    c = _Checker(path)
    grid = c.sequence(record, "grid")
    c.numbers(grid, "grid", lo=0.0, hi=1.0)
    if len(grid) < 2 or any(b <= a for a, b in itertools.pairwise(grid)):
        c.fail("grid", grid, "at least two increasing directives")
    points = c.mapping(record, "points")
    board = c.mapping(record, "board")
    dots = c.sequence(board, "dots", "board.")
    for i, dot in enumerate(dots):
        if not isinstance(dot, list) or len(dot) != 2:
            c.fail(f"board.dots[{i}]", dot, "[x, y] (m)")
        c.numbers(dot, f"board.dots[{i}]")
    for key in ("center", "half", "pad_half"):
        c.numbers(c.sequence(board, key, "board.", length=2), f"board.{key}")
    wanted = [f"{a:g},{b:g}" for a in grid for b in grid]
    for key in wanted:
        if key not in points:
            c.missing(f'points["{key}"]', f"a rollout at each of the {len(wanted)} grid points")
    for key in wanted:
        at = f'points["{key}"].'
        point = points[key]
        if not isinstance(point, Mapping):
            c.fail(at[:-1], point, "an object")
        c.numbers(c.sequence(point, "directive", at, length=2), f"{at}directive", lo=0, hi=1)
        _trace(c, point, at)
        frames = c.sequence(point, "frames", at)
        for i, frame in enumerate(frames):
            if not isinstance(frame, list) or len(frame) != 12:
                c.fail(f"{at}frames[{i}]", frame, "12 numbers (the top view's points)")
            c.numbers(frame, f"{at}frames[{i}]")
        times = c.sequence(point, "frame_time", at, length=len(frames))
        c.numbers(times, f"{at}frame_time", lo=0.0)
        wiped = c.sequence(point, "wiped_at", at, length=len(dots))
        c.numbers(wiped, f"{at}wiped_at", lo=-1, hi=max(len(frames) - 1, -1), integer=True)
        features = c.mapping(point, "features", at)
        for name, value in features.items():
            if value is not None:
                c.number(value, f"{at}features.{name}")
    demos = c.mapping(record, "demonstrations")
    for key, demo in demos.items():
        at = f'demonstrations["{key}"].'
        if not isinstance(demo, Mapping):
            c.fail(at[:-1], demo, "an object")
        _trace(c, demo, at)
    reference = c.mapping(record, "reference")
    for axis in ("temporal", "physical"):
        line = c.mapping(reference, axis, "reference.")
        for key in ("a", "b"):
            c.field(line, key, f"reference.{axis}.")
        c.field(line, "R", f"reference.{axis}.", lo=0.0)


def _trace(c: _Checker, entry: Mapping, at: str) -> None:
    """Time, Joint1 and press of one trial: lists of one length, every number finite."""
    t = c.sequence(entry, "t", at)
    for key in ("t", "joint1", "press"):
        c.numbers(c.sequence(entry, key, at, length=len(t)), f"{at}{key}")


#: The format of a study's ``runs.json`` (written by :mod:`~bimode_edu.experiment.study`).
RUNS_FORMAT = "bimode-edu-study/1"
#: The files an index lists beside its evaluations (``files``), each with its check.
FILES = {"runs.json": lambda record, path: check_runs(record, path)}


def check_runs(record: Any, path: object, study_format: str = RUNS_FORMAT) -> Mapping:
    """A study's ``runs.json``: its format and, per run, the configuration, the training inputs,
    z_u's KL weight, the seed and the policy's digest its measurements are keyed by."""
    c = _Checker(path)
    if not isinstance(record, Mapping):
        raise ValueError(f"{path}: holds {type(record).__name__}; expected a JSON object")
    if record.get("format") != study_format:
        c.fail("format", record.get("format"), repr(study_format))
    policies = c.mapping(record, "policies")
    for label, run in policies.items():
        at = f'policies["{label}"].'
        if not isinstance(run, Mapping):
            c.fail(at[:-1], run, "an object")
        for key in ("cache", "configuration", "inputs", "digest"):
            c.text(run, key, at)
        c.field(run, "seed", at, lo=0, integer=True)
        c.field(run, "w_kl_u", at, lo=0.0)
        if len(run["digest"]) != 64 or any(ch not in "0123456789abcdef" for ch in run["digest"]):
            c.fail(f"{at}digest", run["digest"], "a SHA-256 in 64 hex digits")
    return policies
