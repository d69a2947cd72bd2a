"""Exercises that close the loop (issue 44): a student's function from an earlier exercise of the
same notebook runs inside the real system, beside the library's own, and passes when the closed
system behaves as the library's does, not only when a few numbers match.

======  ==========================================  =============================================
id      what runs                                   passes when
======  ==========================================  =============================================
1.5     1.2's ``observer_step`` as both arms' DOB   free-motion tracking, the contact's force
        and RFOB: free motion, then contact         balance and the follower's reaction torque
                                                    match the library's observers' run
1.6     1.3's ``follower_command`` as the           the same, against the library's law
        follower's law: free motion and contact
2.3     2.1's ``count_strokes`` on every            the count equals the library's on every trial
        demonstration of the dataset
3.4     3.1's ``physical_feature`` on every         every trial's feature, and the line through
        demonstration (the library's strokes)       them, match the library's
3.5     3.2's ``reference_line`` on the             a, b and R of both axes match the library's
        demonstrations' features
6.4     6.1's ``ensemble_step`` as the rollout's    it completes the library's strokes, and the
        temporal ensembling (published Bi-MoDe)     follower and its features match
7.3     7.2's ``main_effect`` on the committed      every main effect equals the library's
        run's Table II
======  ==========================================  =============================================

Each has a helper a notebook calls (``run = pair_with(observer_step=observer_step)``) that runs
the loop and returns a :class:`LoopRun`, whose :meth:`LoopRun.figure` draws the student's run
beside the library's; the check runs the helper again. While the earlier function is still its
stub (it raises NotImplementedError) the helper runs the library's side only, the figure shows
that, and the check says "not done yet". Quick mode (``BIMODE_EDU_QUICK=1``) runs shorter
teleoperation runs, the 9 demonstrations of one trial per condition and a 3 s rollout of the
quick preset's policy, through the same code.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..runtime.settings import quick_mode
from . import closed_loop, control, features
from .checker import (
    AnswerError,
    Exercise,
    Said,
    TimeLimitExceeded,
    _copies,
    _kind_of,
    _numbers,
    compare,
    describe_error,
)

#: Seconds a closed-loop check may take (it runs the system twice: the student's, the library's).
LOOP_TIME_LIMIT_S = 90.0


class _NotYet(Exception):
    """The student's earlier function is still its stub."""


class _Broke(Exception):
    """The student's function raised, or returned what the loop cannot use."""


def _guarded(fn: Callable, name: str, earlier: str, check_out: Callable | None = None):
    """``fn`` as the loop calls it: on copies of its arguments; its NotImplementedError a
    :class:`_NotYet`, any other exception (SystemExit too) or an unusable result a
    :class:`_Broke` naming the call; the stop button and the time limit go through."""
    calls = [0]

    def call(*args):
        calls[0] += 1
        try:
            out = fn(*_copies(args))
        except (KeyboardInterrupt, TimeLimitExceeded):
            raise
        except NotImplementedError as err:
            raise _NotYet(
                f"solve exercise {earlier} first (your {name} still raises NotImplementedError)"
            ) from err
        except BaseException as err:
            raise _Broke(
                f"your {name} raised {describe_error(err)} on its call {calls[0]}"
            ) from err
        if check_out is not None:
            problem = check_out(out, *args)
            if problem:
                raise _Broke(f"your {name} returned {problem} on its call {calls[0]}")
        return out

    return call


def _array_of(shape: tuple[int, ...], what: str):
    """A result check: ``what`` (one array, or a tuple of them) broadcastable to ``shape``."""

    def one(value) -> str:
        a, why = _numbers(value)
        if a is None:
            return why
        if not np.isfinite(a).all():
            return f"{_kind_of(value)} holding NaN or inf"
        try:
            np.broadcast_to(a, shape)
        except ValueError:
            return f"an array of shape {a.shape} where {shape} was expected"
        return ""

    def check(out, *args) -> str:
        if what == "pair":
            if not isinstance(out, (tuple, list)) or len(out) != 2:
                return f"{_kind_of(out)}; expected two values (new state, estimate)"
            return next((f"{p} in {_kind_of(out)}" for p in map(one, out) if p), "")
        return one(out)

    return check


@dataclass
class LoopRun:
    """A closed loop run with a student's function, beside the library's run of the same loop.

    ``library`` and ``yours`` are what each run gave (``yours`` None when it could not run);
    ``error`` says why not ("solve exercise 1.2 first ..." while the earlier exercise is its
    stub, ``not_done``; or what the function raised or returned)."""

    exercise: str
    library: Any
    yours: Any = None
    error: str = ""
    not_done: bool = False
    draw: Callable[[LoopRun], Any] | None = field(default=None, repr=False)

    def figure(self):
        """A matplotlib figure of the student's run (blue) beside the library's (grey)."""
        return self.draw(self)

    def __repr__(self) -> str:
        state = "ran" if self.yours is not None else f"did not run ({self.error})"
        return f"LoopRun(exercise {self.exercise}: {state})"


def _run(exercise: str, library: Any, yours: Callable[[], Any], draw) -> LoopRun:
    """The student's side of a loop (``yours()``), caught: a stub or an error is recorded."""
    run = LoopRun(exercise, library, draw=draw)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a saturating law: the metrics say it
            run.yours = yours()
    except _NotYet as err:
        run.error, run.not_done = str(err), True
    except _Broke as err:
        run.error = str(err)
    except (KeyboardInterrupt, TimeLimitExceeded):
        raise
    except Exception as err:  # the system itself gave up (the pair diverged, a safety stop)
        run.error = f"the loop stopped: {describe_error(err)}"
    return run


def _verdict(run: LoopRun) -> None:
    """Raise what a check says of a run that did not run: not done, or a failure."""
    if run.not_done:
        raise NotImplementedError(run.error)
    if run.yours is None:
        raise AnswerError(run.error)


def _differs(what: str, want, got, rtol: float, atol: float, unit: str):
    """(what, expected, got) when ``got`` is not ``want`` within the tolerance, else None."""
    problem = compare(np.asarray(want, dtype=float), np.asarray(got, dtype=float), rtol, atol)
    if problem is None:
        return None
    return f"{what} ({unit}){problem[0]}", problem[1], problem[2]


# --- 1.5 and 1.6: the bilateral pair ---
def _durations() -> tuple[float, float]:
    """Seconds of free motion and of contact (quick mode: as notebook 01's quick runs)."""
    return (2.0, 2.5) if quick_mode() else (4.0, 3.0)


def _pair(controller=None) -> dict:
    from ..control import teleop
    from ..control.bilateral import BilateralController

    controller = controller or BilateralController
    free_s, press_s = _durations()
    free = teleop.free_motion(duration=free_s, controller=controller)
    contact = teleop.press(duration=press_s, push=2.0, controller=controller)
    return {"free": free, "press": contact}


@functools.lru_cache(maxsize=2)
def _library_pair(quick: bool) -> dict:
    return _pair()


def pair_metrics(runs: dict) -> dict[str, np.ndarray]:
    """What a pair run is judged by, per joint: free-motion tracking RMS (mrad), and in steady
    contact the RMS of tau_l + tau_f, the follower's mean reaction torque (Nm) and the tracking
    RMS (mrad)."""
    from ..control.teleop import tracking_rms

    free, contact = runs["free"], runs["press"]
    rec, mask = contact.recording, contact.recording.window(*contact.window)
    tau = rec.tau[mask, 0]
    err = rec.theta_true[mask, 0, 0] - rec.theta_true[mask, 0, 1]
    return {
        "free motion: tracking RMS": 1e3 * tracking_rms(free.recording, free.window[0]),
        "contact: RMS of tau_l + tau_f": np.sqrt(np.mean((tau[:, 0] + tau[:, 1]) ** 2, axis=0)),
        "contact: follower's mean reaction torque": tau[:, 1].mean(axis=0),
        "contact: tracking RMS": 1e3 * np.sqrt(np.mean(err**2, axis=0)),
    }


#: How far a student's pair may be from the library's: 5 % and a floor (an exact answer differs
#: in the last bits of its arithmetic only).
PAIR_TOLERANCE = {"rtol": 0.05, "mrad": 0.05, "Nm": 0.005}


def _pair_check(run: LoopRun):
    _verdict(run)
    want, got = pair_metrics(run.library), pair_metrics(run.yours)
    for key in want:
        unit = "mrad per joint" if "tracking" in key else "Nm per joint"
        atol = PAIR_TOLERANCE["mrad" if "mrad" in unit else "Nm"]
        problem = _differs(key, want[key], got[key], PAIR_TOLERANCE["rtol"], atol, unit)
        if problem:
            return problem
    return None


def pair_with(observer_step: Callable | None = None, follower_law: Callable | None = None):
    """The bilateral pair's two teleoperation runs (free motion, then pressing on the block) with
    the student's ``observer_step`` (exercise 1.2) as every DOB and RFOB, or their
    ``follower_law`` (exercise 1.3's ``follower_command``) as the follower's law, beside the
    library's; a :class:`LoopRun` (``.figure()``)."""
    from ..control.bilateral import BilateralController

    if (observer_step is None) == (follower_law is None):
        raise ValueError("pass one of observer_step= (exercise 1.2) or follower_law= (1.3)")
    library = _library_pair(quick_mode())
    if observer_step is not None:
        eid, hook = (
            "1.5",
            {
                "observer_step": _guarded(
                    observer_step, "observer_step", "1.2", _array_of((1, 2, 2, 5), "pair")
                )
            },
        )
    else:
        eid, hook = (
            "1.6",
            {
                "follower_law": _guarded(
                    follower_law, "follower_command", "1.3", _array_of((1, 5), "one")
                )
            },
        )
    controller = functools.partial(BilateralController, **hook)
    return _run(eid, library, lambda: _pair(controller), _pair_figure)


def _pair_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    from ..plots.style import TRUTH

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    sides = [("library", run.library, "0.55", "-")]
    if run.yours is not None:
        sides.append(("yours", run.yours, "tab:blue", "--"))
    for name, runs, colour, ls in sides:
        rec = runs["free"].recording
        err = 1e3 * (rec.theta_true[:, 0, 0, :3] - rec.theta_true[:, 0, 1, :3])
        axes[0].plot(rec.time, err[:, 0], color=colour, ls=ls, lw=1, label=f"{name}: Joint1")
        axes[0].plot(rec.time, err[:, 1], color=colour, ls=ls, lw=1, alpha=0.5)
        rec = runs["press"].recording
        balance = rec.tau[:, 0, 0, 1:3] + rec.tau[:, 0, 1, 1:3]
        axes[1].plot(rec.time, balance[:, 0], color=colour, ls=ls, lw=1, label=f"{name}: Joint2")
        axes[1].plot(rec.time, balance[:, 1], color=colour, ls=ls, lw=1, alpha=0.5)
        axes[2].plot(rec.time, rec.tau[:, 0, 1, 1], color=colour, ls=ls, lw=1, label=name)
    rec = run.library["press"].recording
    axes[2].plot(rec.time, rec.contact[:, 0, 1], color=TRUTH, ls=":", lw=1.2, label="true J^T F")
    axes[0].set(
        title="free motion: θ_l − θ_f", xlabel="time (s)", ylabel="mrad (Joint1; Joint2 faint)"
    )
    axes[1].set(title="contact: τ_l + τ_f → 0", xlabel="time (s)", ylabel="Nm (Joint2; 3 faint)")
    axes[2].set(title="contact: follower's RFOB, Joint2", xlabel="time (s)", ylabel="Nm")
    for ax in axes:
        ax.legend(fontsize=7, loc="best")
    what = "observer" if run.exercise == "1.5" else "follower's law"
    fig.suptitle(
        f"Exercise {run.exercise}: your {what} in the pair (blue) beside the library's "
        f"(grey){'' if run.yours is not None else ' — ' + run.error}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


# --- 2.3, 3.4, 3.5: the demonstrations ---
@functools.lru_cache(maxsize=2)
def _demonstrations(per_condition: int) -> tuple:
    """The dataset's demonstrations (notebook 03's: 5 per condition, quick mode 1), and each
    one's library strokes and features."""
    from ..data.collect import ensure_dataset
    from ..data.dataset import load_dataset

    episodes = load_dataset(ensure_dataset(per_condition, progress=False)).episodes
    return tuple((e, e.strokes(), e.features) for e in episodes)


def demonstrations() -> tuple:
    """(episode, strokes, features) of every demonstration these checks use."""
    return _demonstrations(1 if quick_mode() else 5)


def _trial(e) -> str:
    """A demonstration in words: its file, directives and seed."""
    name = f"{e.path.name} " if e.path else ""
    return f"demonstration {name}(y_temp {e.y_temp:g}, y_phys {e.y_phys:g}, seed {e.seed})"


def _whole_number(out, *args) -> str:
    a, why = _numbers(out)
    if a is None:
        return why
    if a.ndim != 0 or not np.isfinite(a) or float(a) != round(float(a)):
        return f"{_kind_of(out)}; expected a whole number of strokes"
    return ""


def count_on_demonstrations(count_strokes: Callable) -> LoopRun:
    """The student's stroke counter (exercise 2.1) on every demonstration of the dataset (45;
    quick mode 9), beside the library's counts; a :class:`LoopRun`."""
    demos = demonstrations()
    library = [s.count for _, s, _ in demos]
    fn = _guarded(count_strokes, "count_strokes", "2.1", _whole_number)
    return _run(
        "2.3",
        library,
        lambda: [int(round(float(fn(e.time, e.joint1)))) for e, _, _ in demos],
        _count_figure,
    )


def _count_check(run: LoopRun):
    _verdict(run)
    for (e, _, _), want, got in zip(demonstrations(), run.library, run.yours, strict=True):
        if want != got:
            return f"the complete strokes of {_trial(e)}", want, got
    return None


def _count_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    demos = demonstrations()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 3.6), width_ratios=(1, 1.4))
    n = np.arange(len(demos))
    left.plot(n, run.library, "o", color="0.6", ms=8, label="library")
    worst = 0
    if run.yours is not None:
        left.plot(n, run.yours, "x", color="tab:blue", ms=7, label="yours")
        wrong = [i for i in n if run.yours[i] != run.library[i]]
        worst = wrong[0] if wrong else 0
    left.set(xlabel="demonstration", ylabel="complete strokes", title="strokes per demonstration")
    left.legend(fontsize=8)
    e, s, _ = demos[worst]
    right.plot(e.time, e.joint1, color="0.3", lw=1)
    for b in s.boundaries:
        right.axvline(b, color="0.6", ls=":", lw=1)
    yours = "" if run.yours is None else f", yours {run.yours[worst]}"
    right.set(
        xlabel="time (s)",
        ylabel="Joint1 (rad)",
        title=f"demonstration {worst}: library {run.library[worst]}{yours} (dotted: its strokes)",
    )
    fig.suptitle(
        f"Exercise 2.3: your stroke counter on the demonstrations"
        f"{'' if run.yours is not None else ' — ' + run.error}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def features_on_demonstrations(physical_feature: Callable) -> LoopRun:
    """The student's physical feature (exercise 3.1) on every demonstration, on the library's
    strokes, beside the library's; a :class:`LoopRun` of the two lists (NaN where a trial has
    fewer than three strokes)."""
    from ..task.directives import N_STROKES

    demos = demonstrations()
    library = [f["physical"] for _, _, f in demos]
    fn = _guarded(physical_feature, "physical_feature", "3.1", _array_of((), "one"))

    def yours():
        out = []
        for e, s, _ in demos:
            ok = s.count >= N_STROKES
            out.append(
                float(fn(e.time, e.press_torques, s.boundaries[: N_STROKES + 1]))
                if ok
                else math.nan
            )
        return out

    return _run("3.4", library, yours, _feature_figure)


#: Tolerance of a feature (Nm) and of a line's a, b, R computed by a student: the arithmetic may
#: differ (a sum's order), the numbers may not.
FEATURE_TOLERANCE = {"rtol": 1e-6, "atol": 1e-9}


def _feature_check(run: LoopRun):
    from ..task.metrics import fit_line

    _verdict(run)
    for (e, _, _), want, got in zip(demonstrations(), run.library, run.yours, strict=True):
        problem = _differs(
            f"the physical feature of {_trial(e)}", want, got, **FEATURE_TOLERANCE, unit="Nm"
        )
        if problem:
            return problem
    levels = [e.y_phys for e, _, _ in demonstrations()]
    mine, theirs = fit_line(levels, run.yours), fit_line(levels, run.library)
    for part, w, g in (
        ("a", theirs.slope, mine.slope),
        ("b", theirs.intercept, mine.intercept),
        ("R", theirs.spread, mine.spread),
    ):
        problem = _differs(
            f"the physical line's {part} through your features",
            w,
            g,
            **FEATURE_TOLERANCE,
            unit="Nm",
        )
        if problem:
            return problem
    return None


def _feature_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    from ..task.metrics import fit_line

    demos = demonstrations()
    levels = np.array([e.y_phys for e, _, _ in demos])
    fig, ax = plt.subplots(figsize=(6.5, 4))
    xs = np.linspace(0, 1, 2)
    sides = [("library", run.library, "0.55", "o", "-")]
    if run.yours is not None:
        sides.append(("yours", run.yours, "tab:blue", "x", "--"))
    for name, values, colour, marker, ls in sides:
        jitter = 0.015 if name == "yours" else -0.015
        ax.plot(levels + jitter, values, marker, color=colour, ls="none", label=f"{name}: trials")
        ok = np.isfinite(values)
        if ok.sum() > 1 and len(np.unique(levels[ok])) > 1:
            line = fit_line(levels[ok], np.asarray(values)[ok])
            ax.plot(
                xs,
                line(xs),
                color=colour,
                ls=ls,
                label=f"{name}: a {line.slope:.3f}, b {line.intercept:.3f}, R {line.spread:.3f}",
            )
    ax.set(xlabel="force directive y_phys", ylabel="physical feature (Nm)")
    ax.legend(fontsize=8)
    fig.suptitle(
        "Exercise 3.4: your physical feature on the demonstrations"
        f"{'' if run.yours is not None else chr(10) + run.error}",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


_AXES = (("temporal", "y_temp", "s per stroke"), ("physical", "y_phys", "Nm"))


def lines_of_demonstrations(reference_line: Callable) -> LoopRun:
    """The student's reference line (exercise 3.2) of both axes, on the demonstrations' (the
    library's) features, beside the library's lines; a :class:`LoopRun` of {axis: (a, b, R)}."""
    from ..task.metrics import fit_line

    demos = demonstrations()
    data = {}
    for axis, label, _ in _AXES:
        levels = np.array([getattr(e, label) for e, _, _ in demos])
        values = np.array([f[axis] for _, _, f in demos])
        ok = np.isfinite(values)
        data[axis] = (levels[ok], values[ok])
    library = {}
    for axis, (x, y) in data.items():
        line = fit_line(x, y)
        library[axis] = (line.slope, line.intercept, line.spread)
    fn = _guarded(reference_line, "reference_line", "3.2", _triple)

    def yours():
        return {axis: tuple(float(v) for v in fn(x, y)) for axis, (x, y) in data.items()}

    run = _run("3.5", library, yours, _line_figure)
    run.data = data  # type: ignore[attr-defined]
    return run


def _triple(out, *args) -> str:
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        return f"{_kind_of(out)}; expected three values (a, b, R)"
    for v in out:
        a, why = _numbers(v)
        if a is None or a.ndim != 0:
            return why or f"{_kind_of(v)} in {_kind_of(out)}; expected three numbers"
    return ""


def _line_check(run: LoopRun):
    _verdict(run)
    for axis, _, unit in _AXES:
        for i, part in enumerate(("a", "b", "R")):
            problem = _differs(
                f"the {axis} line's {part}",
                run.library[axis][i],
                run.yours[axis][i],
                **FEATURE_TOLERANCE,
                unit=unit,
            )
            if problem:
                return problem
    return None


def _line_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    xs = np.linspace(0, 1, 2)
    for ax, (axis, label, unit) in zip(axes, _AXES, strict=True):
        x, y = run.data[axis]  # type: ignore[attr-defined]
        ax.plot(x, y, "o", color="0.75", ms=4, label="demonstrations")
        a, b, r = run.library[axis]
        ax.plot(xs, a * xs + b, color="0.45", label=f"library: a {a:.3f}, b {b:.3f}, R {r:.3f}")
        if run.yours is not None:
            a, b, r = run.yours[axis]
            ax.plot(
                xs,
                a * xs + b,
                color="tab:blue",
                ls="--",
                label=f"yours: a {a:.3f}, b {b:.3f}, R {r:.3f}",
            )
        ax.set(xlabel=label, ylabel=f"{axis} feature ({unit})", title=f"{axis} reference line")
        ax.legend(fontsize=7)
    fig.suptitle(
        f"Exercise 3.5: your reference lines beside the library's"
        f"{'' if run.yours is not None else ' — ' + run.error}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


# --- 6.4: a rollout of the published policy ---
#: The rollout's directives and seed: fast and strong, as notebook 06's first rollout.
ROLLOUT = (1.0, 1.0, 0)


@functools.lru_cache(maxsize=2)
def _policy(quick: bool):
    """The published Bi-MoDe of training seed 0 (quick mode: the quick preset's, as notebook 06
    uses), from the cache or the published files."""
    from ..learning.model import PolicyConfig
    from ..learning.policy import TrainedPolicy
    from ..learning.train import ensure_policy
    from ..runtime.presets import DEMOS_PER_CONDITION

    preset = "quick" if quick else "cpu"
    config = PolicyConfig.named("bimode", preset)
    return TrainedPolicy(ensure_policy(config, 0, DEMOS_PER_CONDITION[preset], progress=False))


def _rollout(ensemble: Callable | None, quick: bool):
    from ..evaluation.rollout import ENSEMBLE_M, run_rollout

    y_temp, y_phys, seed = ROLLOUT
    return run_rollout(
        _policy(quick),
        y_temp,
        y_phys,
        seed,
        execution="ensemble",
        ensemble_m=ENSEMBLE_M,
        duration=3.0 if quick else None,
        fps=0.0,
        ensemble=ensemble,
    )


@functools.lru_cache(maxsize=2)
def _library_rollout(quick: bool):
    return _rollout(None, quick)


def rollout_with(ensemble_step: Callable) -> LoopRun:
    """One rollout of the published Bi-MoDe (fast and strong, seed 0; quick mode: 3 s of the
    quick preset's policy) with the student's temporal ensembling (exercise 6.1) turning its
    chunks into the reference, beside the library's ensembling; a :class:`LoopRun`."""
    quick = quick_mode()
    library = _library_rollout(quick)
    fn = _guarded(ensemble_step, "ensemble_step", "6.1", _array_of((15,), "one"))
    return _run("6.4", library, lambda: _rollout(fn, quick), _rollout_figure)


#: How far the student's rollout may be from the library's: the follower's angles (rad) at
#: every tick, and the features (s, Nm); an exact ensembling differs in rounding only.
ROLLOUT_TOLERANCE = {"angle_rad": 2e-3, "temporal_s": 0.02, "physical_nm": 0.005}


def _rollout_check(run: LoopRun):
    _verdict(run)
    lib, you = run.library, run.yours
    want, got = lib.first_strokes.count, you.first_strokes.count
    if want != got:
        return "the rollout's complete strokes (of 3)", want, got
    if lib.success != you.success:
        return "the rollout's success (three full strokes on the board)", lib.success, you.success
    n = min(len(lib.time), len(you.time))
    gap = np.abs(lib.angles()[:n] - you.angles()[:n]).max(axis=0)
    worst = int(np.argmax(gap))
    if gap[worst] > ROLLOUT_TOLERANCE["angle_rad"] or len(lib.time) != len(you.time):
        return (
            f"the follower's largest departure from the library's rollout (Joint{worst + 1}, rad)",
            Said(f"at most {ROLLOUT_TOLERANCE['angle_rad']:g} rad over {lib.time[-1]:.2f} s"),
            Said(f"{gap[worst]:.4g} rad over {you.time[-1]:.2f} s"),
        )
    for feature, unit, tol in (("temporal", "s", "temporal_s"), ("physical", "Nm", "physical_nm")):
        problem = _differs(
            f"the rollout's {feature} feature",
            lib.features[feature],
            you.features[feature],
            0.0,
            ROLLOUT_TOLERANCE[tol],
            unit,
        )
        if problem:
            return problem
    return None


def _rollout_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6))
    sides = [("library", run.library, "0.55", "-")]
    if run.yours is not None:
        sides.append(("yours", run.yours, "tab:blue", "--"))
    for name, r, colour, ls in sides:
        s = r.first_strokes
        axes[0].plot(
            r.time,
            r.joint1,
            color=colour,
            ls=ls,
            lw=1.2,
            label=f"{name}: {s.count} strokes, success {r.success}",
        )
        axes[1].plot(
            r.time,
            r.press_torques.mean(axis=1),
            color=colour,
            ls=ls,
            lw=1,
            label=f"{name}: physical {r.features['physical']:.3f} Nm",
        )
    axes[0].set(xlabel="time (s)", ylabel="Joint1 (rad)", title="the follower's sweep")
    axes[1].set(xlabel="time (s)", ylabel="Nm", title="press: mean of Joint2/3 reaction torque")
    for ax in axes:
        ax.legend(fontsize=8)
    y_temp, y_phys, seed = ROLLOUT
    fig.suptitle(
        f"Exercise 6.4: the policy under your ensembling (blue) and the library's (grey), "
        f"y_temp {y_temp:g}, y_phys {y_phys:g}, seed {seed}"
        f"{'' if run.yours is not None else ' — ' + run.error}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


# --- 7.3: the main effects of the committed Table II ---
#: Table II's metrics: name -> (the row's key, the metric's key or None).
TABLE_METRICS = {
    "task success rate": ("tsr", None),
    "temporal MDE": ("temporal", "mde"),
    "physical MDE": ("physical", "mde"),
    "temporal slope ratio": ("temporal", "slope_ratio"),
    "physical slope ratio": ("physical", "slope_ratio"),
}


def committed_table() -> dict:
    """The committed run's Table II (``book/results/cpu/table.json``; the wheel ships it as
    ``bimode_edu/published/cpu-table.json``)."""
    from ..runtime.files import PACKAGE
    from ..runtime.records import read_json

    for path in (
        PACKAGE / "published" / "cpu-table.json",
        PACKAGE.parent / "book" / "results" / "cpu" / "table.json",
    ):
        if path.is_file():
            return read_json(path)
    raise AnswerError(
        f"{PACKAGE}: the committed Table II is not here (neither published/cpu-table.json nor "
        "a source checkout's book/results/cpu/table.json)"
    )


def table_values(record: dict) -> dict[str, dict[str, float]]:
    """{metric (and "..., training seed N"): {configuration: value}} of Table II."""
    out: dict[str, dict[str, float]] = {}
    for name, (key, metric) in TABLE_METRICS.items():
        for row in record["rows"]:
            cell = row[key] if metric is None else row[key][metric]
            out.setdefault(name, {})[row["configuration"]] = float(cell["mean"])
            for i, v in enumerate(cell["per_seed"]):
                seed = row["train_seeds"][i]
                out.setdefault(f"{name}, training seed {seed}", {})[row["configuration"]] = float(v)
    return out


def effects_on_table(main_effect: Callable) -> LoopRun:
    """The student's main effect (exercise 7.2) of both factors on every metric of the committed
    Table II (means and each training seed's), beside the library's; a :class:`LoopRun` of
    {(metric, factor): effect}."""
    from .closed_loop import FACTORS, main_effect_reference

    values = table_values(committed_table())
    library = {(m, f): main_effect_reference(v, f) for m, v in values.items() for f in FACTORS}
    fn = _guarded(main_effect, "main_effect", "7.2", _array_of((), "one"))
    return _run(
        "7.3",
        library,
        lambda: {(m, f): float(fn(values[m], f)) for m, f in library},
        _effect_figure,
    )


def _effect_check(run: LoopRun):
    _verdict(run)
    for (metric, factor), want in run.library.items():
        problem = _differs(
            f"the main effect of {factor} on {metric}",
            want,
            run.yours[(metric, factor)],
            1e-9,
            1e-12,
            "the metric's unit",
        )
        if problem:
            return problem
    return None


def _effect_figure(run: LoopRun):
    import matplotlib.pyplot as plt

    from .closed_loop import FACTORS

    fig, axes = plt.subplots(1, len(FACTORS), figsize=(12, 3.6), sharey=True)
    names = list(TABLE_METRICS)
    x = np.arange(len(names))
    for ax, factor in zip(axes, FACTORS, strict=True):
        ax.bar(
            x - 0.2, [run.library[(n, factor)] for n in names], 0.4, color="0.6", label="library"
        )
        if run.yours is not None:
            ax.bar(
                x + 0.2,
                [run.yours[(n, factor)] for n in names],
                0.4,
                color="tab:blue",
                label="yours",
            )
        ax.axhline(0, color="0.3", lw=0.8)
        ax.set_xticks(x, names, rotation=20, fontsize=8)
        ax.set_title(f"main effect of {factor} (seed means)")
        ax.legend(fontsize=8)
    fig.suptitle(
        f"Exercise 7.3: your main effects on the committed Table II"
        f"{'' if run.yours is not None else ' — ' + run.error}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


# --- the exercises ---
def _loop(helper: Callable, judge: Callable) -> Callable:
    """A closed-loop exercise's check: run the loop with the answer, judge the run."""
    return lambda fn: judge(helper(fn))


PAIR_OBSERVER = Exercise(
    id="1.5",
    title="your observer in the pair",
    kind="closed-loop",
    teaches="the DOB makes each joint an inertia and the RFOB reads the contact, in the loop",
    check_answer=_loop(lambda fn: pair_with(observer_step=fn), _pair_check),
    hint="1.2's check passed yet the pair does not? Look at the shapes: the loop gives your "
    "function arrays (both observers of both arms at once) and a per-joint jn; every operation "
    "must work element by element",
    reference=control.TORQUE_OBSERVER.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
PAIR_LAW = Exercise(
    id="1.6",
    title="your law drives the follower",
    kind="closed-loop",
    teaches="the four channels in the loop: position tracks, force balances, the DOB holds",
    check_answer=_loop(lambda fn: pair_with(follower_law=fn), _pair_check),
    hint="the figure says which channel is off: free-motion tracking is the position and "
    "velocity channels, the contact's balance the force channel, and a sag under gravity the "
    "DOB term; the loop passes gains per joint (arrays) and (1, 5) arrays",
    reference=control.FOLLOWER_LAW.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
COUNT_DEMONSTRATIONS = Exercise(
    id="2.3",
    title="your counter on every demonstration",
    kind="closed-loop",
    teaches="a detector is only as good as on the real traces: 1 kHz, tremor, holds at the ends",
    check_answer=_loop(count_on_demonstrations, _count_check),
    hint="the figure shows the first demonstration where your count differs, with the library's "
    "stroke boundaries: look at where the trace starts, its holds at the ends and the final "
    "return, and at what a 1 kHz trace of 20000 samples asks of a loop",
    reference=control.STROKE_COUNTER.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
FEATURE_DEMONSTRATIONS = Exercise(
    id="3.4",
    title="your physical feature on every demonstration",
    kind="closed-loop",
    teaches="the feature on the real recordings, and the reference line it makes",
    check_answer=_loop(features_on_demonstrations, _feature_check),
    hint="the loop gives your function a demonstration's follower torques (T, 2) at 1 kHz and "
    "the first three strokes' boundaries (4,) as an array; the message names the trial: compare "
    "your feature there with the library's, stroke by stroke",
    reference=features.PHYSICAL_FEATURE.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
LINE_DEMONSTRATIONS = Exercise(
    id="3.5",
    title="your reference lines of the demonstrations",
    kind="closed-loop",
    teaches="the lines every MDE is measured against, drawn from the 45 demonstrations",
    check_answer=_loop(lines_of_demonstrations, _line_check),
    hint="the loop gives your function numpy arrays of levels and features, with the same number "
    "of trials per level; the figure shows both lines over the trials: a parallel shift is the "
    "intercept, a turn the slope, and R is read from the trials",
    reference=features.REFERENCE_LINE.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
ROLLOUT_ENSEMBLE = Exercise(
    id="6.4",
    title="your ensembling drives the policy",
    kind="closed-loop",
    teaches="temporal ensembling in the loop: the reference the follower's law tracks",
    check_answer=_loop(rollout_with, _rollout_check),
    hint="at the start a step has fewer predictions than later (1, 2, ... up to the chunk's "
    "length), and m is small (0.01); the figure shows where the follower leaves the library's "
    "sweep: from the start, or once the chunks overlap fully?",
    reference=closed_loop.ENSEMBLE_STEP.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)
TABLE_EFFECTS = Exercise(
    id="7.3",
    title="your main effects on Table II",
    kind="closed-loop",
    teaches="the ablation's two factors read off the committed run, metric by metric",
    check_answer=_loop(effects_on_table, _effect_check),
    hint="the loop gives your function the four configurations of each Table II metric as a "
    "dict (in the table's order) and a factor's name; the message names the metric and the "
    "factor where yours differs",
    reference=closed_loop.MAIN_EFFECT.reference,  # the library's own function: it passes
    time_limit_s=LOOP_TIME_LIMIT_S,
)

#: The closed-loop exercises, each after the earlier exercise it runs (notebook order).
EXERCISES = [
    PAIR_OBSERVER,
    PAIR_LAW,
    COUNT_DEMONSTRATIONS,
    FEATURE_DEMONSTRATIONS,
    LINE_DEMONSTRATIONS,
    ROLLOUT_ENSEMBLE,
    TABLE_EFFECTS,
]
#: Which earlier exercise's answer each one runs.
RUNS = {
    "1.5": "1.2",
    "1.6": "1.3",
    "2.3": "2.1",
    "3.4": "3.1",
    "3.5": "3.2",
    "6.4": "6.1",
    "7.3": "7.2",
}
