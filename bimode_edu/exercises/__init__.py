"""Exercises that students solve in the notebooks and the package checks: 29 of them, each where
its notebook has just taught the idea (``bimode-edu exercises list`` and the book's "Teaching
with bimode-edu" page say which teaches what). Seven of them close the loop
(:mod:`~bimode_edu.exercises.loops`): a function the student wrote for an earlier exercise runs
inside the real system (the bilateral pair, the 45 demonstrations, a rollout of the published
policy, Table II) beside the library's own, and passes when the system behaves as the library's.

In a notebook::

    from bimode_edu.exercises import check

    def velocity_step(lp, theta, g, dt):
        raise NotImplementedError  # your code here

    check("1.1", velocity_step)  # ✓ passed, … not done yet, or ✗ which case failed, and a hint

A check never raises: an unsolved exercise is "not done yet" (so a notebook runs to its end as
committed), a wrong answer names the case, what was expected and what came, and gives a hint.
The reference solutions are in :mod:`bimode_edu.exercises.solutions`; ``bimode-edu exercises
solve`` writes the notebooks with every exercise solved (the book shows those, folded away).
"""

from __future__ import annotations

from typing import Any

from . import closed_loop, control, features, learning, loops
from .checker import Exercise, Result, run_check


def _notebook(e: Exercise) -> int:
    return int(e.id.split(".")[0])


#: Every exercise by its id ("1.1" ...), in notebook order (a closed-loop exercise after the
#: others of its notebook, whose functions it runs).
EXERCISES: dict[str, Exercise] = {
    e.id: e
    for e in sorted(
        (
            e
            for module in (control, features, learning, closed_loop, loops)
            for e in module.EXERCISES
        ),
        key=_notebook,
    )
}


def check(exercise_id: str, answer: Any, **measured: Any) -> Result:
    """Check ``answer`` to exercise ``exercise_id`` (``measured``: what a predict or explore
    exercise is compared with, e.g. ``sweep=sweep``). Returns the result, which a notebook shows
    as a coloured line."""
    exercise = EXERCISES.get(str(exercise_id))
    if exercise is None:
        raise ValueError(f"exercise {exercise_id!r}: expected one of {', '.join(EXERCISES)}")
    return run_check(exercise, answer, **measured)


__all__ = ["EXERCISES", "Exercise", "Result", "check"]
