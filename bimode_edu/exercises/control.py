"""Exercises of notebook 01 (bilateral control) and 02 (the wiping task)."""

from __future__ import annotations

import itertools

import numpy as np

from ..control.bilateral import four_channel_law
from ..control.observers import PseudoDerivative, TorqueObserver
from ..task.demonstrator import stroke_duration
from ..task.metrics import detect_strokes
from .checker import AnswerError, Case, Exercise, Said, a_number, compare_cases
from .words import direction_of, read_direction

DT = 0.001  # s, the controller's period
_RNG = np.random.default_rng(7)


# --- 1.1 the pseudo-derivative --------------------------------------------------------------------
def _velocity_reference(lp, theta, g, dt):
    f = PseudoDerivative(g, dt, np.shape(theta))
    f._lp[...] = lp
    v = f.update(np.asarray(theta, dtype=float)).copy()
    return f._lp.copy(), v


VELOCITY_CASES = [
    Case((0.0, 0.01, 60.0, DT), "a first step from rest (lp 0, theta 0.01 rad, g 60 rad/s)"),
    Case((0.2, 0.25, 100.0, DT), "lp 0.2 rad, theta 0.25 rad, g 100 rad/s"),
    Case((_RNG.normal(size=5), _RNG.normal(size=5), 60.0, DT), "five joints at once (arrays)"),
    Case((0.1, 0.1, 60.0, DT), "at rest (theta = lp): no velocity"),
    Case((0.05, 0.02, 80.0, 0.002), "a falling angle at dt = 2 ms (lp 0.05 rad, theta 0.02 rad)"),
    Case((-0.3, 0.4, 150.0, 0.0005), "a large step at g = 150 rad/s, dt = 0.5 ms"),
]


def _angles(rng, shape: tuple[int, ...]):
    """Angles (rad) of one joint (a float) or of several (an array)."""
    return float(rng.uniform(-1.0, 1.0)) if shape == () else rng.uniform(-1.0, 1.0, shape)


def _joints(rng) -> tuple[tuple[int, ...], str]:
    """One joint (shape ()) or, half the time, 2 to 5 of them; and a word on which."""
    if rng.random() < 0.5:
        return (), "one joint"
    n = int(rng.integers(2, 6))
    return (n,), f"{n} joints (arrays)"


def _rates(rng) -> tuple[float, float]:
    """A cutoff g (rad/s) and a period dt (s) as the controller might use them."""
    return float(rng.uniform(20.0, 200.0)), float(rng.choice([0.0005, 0.001, 0.002]))


def _velocity_draws(rng):
    cases = []
    for _ in range(4):
        shape, joints = _joints(rng)
        lp, theta = _angles(rng, shape), _angles(rng, shape)
        g, dt = _rates(rng)
        if shape == ():
            joints = f"lp {lp:.3g} rad, theta {theta:.3g} rad"
        what = f"{joints}, g {g:.4g} rad/s, dt {dt * 1e3:g} ms"
        cases.append(Case((lp, theta, g, dt), what))
    return cases


VELOCITY_RETURNS = ("new low-pass state lp (rad)", "velocity (rad/s)")
VELOCITY_STEP = Exercise(
    id="1.1",
    title="the pseudo-derivative's step",
    kind="implement",
    teaches="the velocity estimate g s/(s+g) discretised by backward Euler",
    check_answer=lambda fn: compare_cases(
        fn,
        _velocity_reference,
        VELOCITY_CASES,
        names=VELOCITY_RETURNS,
        draw=_velocity_draws,
        key="1.1",
    ),
    hint="lp is a first-order low-pass of theta and the velocity its rate of change; backward "
    "Euler takes that rate at the NEW step: solve the update for the new lp, and use the new lp "
    "in the velocity too. Sign: a rising angle reads positive",
    reference=_velocity_reference,
    returns=VELOCITY_RETURNS,
)


# --- 1.2 the torque observer ----------------------------------------------------------------------
def _observer_reference(lp, u, velocity, jn, g, dt):
    shape = np.shape(np.asarray(u, dtype=float) + np.asarray(velocity, dtype=float))
    obs = TorqueObserver(g, jn, dt, shape)
    obs._lp[...] = lp
    jn_g_v = np.asarray(jn, dtype=float) * g * np.asarray(velocity, dtype=float)
    est = obs.update(np.broadcast_to(np.asarray(u, dtype=float), shape), jn_g_v).copy()
    return obs._lp.copy(), est


OBSERVER_CASES = [
    Case((0.3, 0.3, 0.0, 0.01, 60.0, DT), "at rest holding 0.3 Nm: the estimate is 0.3 Nm"),
    Case((0.0, 0.5, 0.0, 0.01, 60.0, DT), "a step of 0.5 Nm at rest"),
    Case((0.1, 0.2, 0.8, 0.02, 60.0, DT), "moving at 0.8 rad/s (the momentum term matters)"),
    Case((0.0, -0.4, -1.5, 0.01, 100.0, DT), "moving the other way at g = 100 rad/s"),
    Case((0.2, 0.1, 1.2, 0.05, 80.0, 0.002), "jn 0.05 kg m^2 at dt = 2 ms, moving at 1.2 rad/s"),
    Case(
        (np.zeros(3), np.array([0.2, -0.1, 0.4]), np.array([0.5, -2.0, 0.0]), 0.01, 60.0, DT),
        "three joints at once (arrays)",
    ),
]


def _observer_draws(rng):
    cases = []
    for _ in range(4):
        shape, joints = _joints(rng)
        lp, u, v = _angles(rng, shape), _angles(rng, shape), 3.0 * _angles(rng, shape)
        jn, (g, dt) = float(rng.uniform(0.005, 0.06)), _rates(rng)
        if shape == ():
            joints = f"lp {lp:.3g} Nm, u {u:.3g} Nm, velocity {v:.3g} rad/s"
        what = f"{joints}, jn {jn:.3g} kg m^2, g {g:.4g} rad/s, dt {dt * 1e3:g} ms"
        cases.append(Case((lp, u, v, jn, g, dt), what))
    return cases


OBSERVER_RETURNS = ("new filter state lp (Nm)", "torque estimate (Nm)")
TORQUE_OBSERVER = Exercise(
    id="1.2",
    title="the DOB / RFOB step",
    kind="implement",
    teaches="tau_hat = g/(s+g)[u + Jn g v] - Jn g v: the observer both arms run",
    check_answer=lambda fn: compare_cases(
        fn,
        _observer_reference,
        OBSERVER_CASES,
        names=OBSERVER_RETURNS,
        draw=_observer_draws,
        key="1.2",
    ),
    hint="read the prompt's equation as two steps: 1.1's low-pass applied to the whole bracket "
    "(the momentum term included, not u alone), then the momentum term taken out again; the "
    "sign of that last term is the classic slip",
    reference=_observer_reference,
    returns=OBSERVER_RETURNS,
)


# --- 1.3 the follower's law -----------------------------------------------------------------------
def _follower_reference(kp, kd, kf, theta_l, theta_f, v_l, v_f, tau_l, tau_f, tau_dis_f):
    return four_channel_law(kp, kd, kf, theta_f, v_f, theta_l, v_l, tau_l, tau_f, tau_dis_f)


FOLLOWER_CASES = [
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.0, 0.0, 0.0, 0.0, 0.4), "aligned at rest: the DOB alone"),
    Case((2.0, 0.2, 0.5, 0.12, 0.10, 0.0, 0.0, 0.0, 0.0, 0.0), "the leader 0.02 rad ahead"),
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.5, 0.1, 0.0, 0.0, 0.0), "the leader faster"),
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.0, 0.0, -0.3, 0.5, 0.0), "in contact: tau_l + tau_f = 0.2"),
    Case(
        (3.0, 0.4, 0.8, -0.05, 0.02, -0.3, 0.2, 0.4, -0.1, -0.2),
        "every channel at once, the follower ahead and faster",
    ),
    Case(
        (2.0, 0.2, 0.5, 0.10, 0.10, 0.0, 0.0, 0.3, 0.0, 0.0), "the leader's reaction torque alone"
    ),
]

_FOLLOWER_ARGS = ("kp", "kd", "kf", "th_l", "th_f", "v_l", "v_f", "tau_l", "tau_f", "dis_f")


def _follower_draws(rng):
    cases = []
    for _ in range(4):
        gains = rng.uniform([0.5, 0.05, 0.1], [5.0, 0.8, 1.5])
        state = rng.uniform([-1, -1, -2, -2, -1, -1, -0.5], [1, 1, 2, 2, 1, 1, 0.5])
        args = tuple(float(v) for v in (*gains, *state))
        what = ", ".join(f"{k} {v:.3g}" for k, v in zip(_FOLLOWER_ARGS, args, strict=True))
        cases.append(Case(args, what))
    return cases


FOLLOWER_RETURNS = ("follower's torque command (Nm)",)
FOLLOWER_LAW = Exercise(
    id="1.3",
    title="the follower's half of the four-channel law",
    kind="implement",
    teaches="position channel toward the leader, force channel on tau_l + tau_f, DOB on top",
    check_answer=lambda fn: compare_cases(
        fn,
        _follower_reference,
        FOLLOWER_CASES,
        names=FOLLOWER_RETURNS,
        draw=_follower_draws,
        key="1.3",
    ),
    hint="the position and velocity channels pull the follower TOWARD the leader (which "
    "difference has that sign?); the force channel drives the SUM of the two reaction torques "
    "to zero, so it opposes that sum; the DOB's estimate comes on top",
    reference=_follower_reference,
    returns=FOLLOWER_RETURNS,
)


# --- 1.4 predict: tracking against the cutoff -----------------------------------------------------
def _cutoff_check(answer, sweep=None):
    if sweep is None:
        raise NotImplementedError  # the measurement has not run yet
    rms = np.asarray(sweep["tracking_rms_rad"], dtype=float)
    measured = direction_of(rms[-1] - rms[0])
    said = read_direction(answer) if isinstance(answer, str) else None
    if said is None:
        raise AnswerError(f"the answer {answer!r} names no direction: write 'rises' or 'falls'")
    if said != measured:
        return (
            f"the worst tracking RMS from g = {sweep['cutoff_rad_s'][0]:g} to "
            f"{sweep['cutoff_rad_s'][-1]:g} rad/s",
            Said(f"'{measured}' ({1e3 * rms[0]:.2f} -> {1e3 * rms[-1]:.2f} mrad)"),
            answer,
        )
    return None


CUTOFF_PREDICTION = Exercise(
    id="1.4",
    title="tracking as the cutoff rises",
    kind="predict",
    teaches="the observer cutoff trades tracking (better with g) against torque noise (g^2)",
    check_answer=_cutoff_check,
    hint="what does a higher cutoff let the DOB do to the disturbances, and how fast? Then "
    "think of how closely the follower holds the leader's angle",
    reference="falls",
)


# --- 2.1 implement: a stroke counter --------------------------------------------------------------
def _stroke_reference(time, joint1):
    return detect_strokes(time, joint1).count


def _sweep(periods: float, amplitude: float = 0.45, tremor: float = 0.0, rate: float = 100.0):
    t = np.arange(0.0, 2.0 * periods + 1.0, 1.0 / rate)
    phase = np.clip(t - 0.5, 0.0, 2.0 * periods)
    rng = np.random.default_rng(3)
    x = -amplitude * np.cos(np.pi * phase) + tremor * rng.standard_normal(len(t))
    return t, x


def _path(ends, per_pass: float = 1.0, rate: float = 100.0, tremor: float = 0.0, seed: int = 3):
    """A Joint1 trace (time (T,) s, angle (T,) rad) through the turning points ``ends`` (rad):
    held 0.5 s at the first, a half cosine of ``per_pass`` s to each next one, held 0.5 s at
    the last; ``tremor``: the standard deviation (rad) of a noise on every sample."""
    n, hold = max(int(round(per_pass * rate)), 2), int(round(0.5 * rate))
    s = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, n + 1) / n))
    pieces = [np.full(hold, float(ends[0]))]
    pieces += [a + (b - a) * s for a, b in itertools.pairwise(ends)]
    x = np.concatenate([*pieces, np.full(hold, float(ends[-1]))])
    x = x + tremor * np.random.default_rng(seed).standard_normal(len(x))
    return np.arange(len(x)) / rate, x


def _glitched(trace, at: int, value: float):
    t, x = trace
    x = x.copy()
    x[at] = value
    return t, x


def _passes(low: float, high: float, n: int, upper_first: bool = False) -> list[float]:
    """The n + 1 turning points of n passes between two ends, from the lower (or upper) one."""
    first, second = (high, low) if upper_first else (low, high)
    return [first if i % 2 == 0 else second for i in range(n + 1)]


STROKE_CASES = [
    Case(_sweep(3), "three clean strokes"),
    Case(_sweep(3, tremor=0.02), "three strokes with tremor around the midline"),
    Case(_sweep(1.5), "one and a half strokes (only one is complete)"),
    Case(_sweep(2, amplitude=0.02), "a wobble of 0.02 rad: no stroke at all"),
    Case(_path(_passes(-0.05, 0.75, 6)), "three strokes about a midline at 0.35 rad, not 0"),
    Case(
        _path(_passes(-0.45, 0.45, 3, upper_first=True)),
        "one and a half strokes from the upper end",
    ),
    Case(
        _path(_passes(-0.6, 0.2, 6, upper_first=True), tremor=0.015),
        "three strokes from the upper end, with tremor",
    ),
    Case(
        _path([-0.45, 0.45, -0.45, 0.15, -0.45, 0.45, -0.45]),
        "a short stroke between two full ones",
    ),
    Case(_path(_passes(-0.04, 0.04, 6)), "a swing of 0.04 rad each side: under 0.05 rad, none"),
    Case(_path(_passes(-0.07, 0.07, 4)), "a swing of 0.07 rad each side: small, but two strokes"),
    Case(_glitched(_sweep(3), 350, 2.0), "three strokes and a glitch: one sample reads 2 rad"),
    Case(_path([0.3, -0.3]), "half a stroke (out only): none complete"),
    Case(_path(_passes(-0.4, 0.4, 4), rate=1000.0), "two strokes sampled at 1 kHz"),
]


def _stroke_draws(rng):
    cases = []
    for _ in range(3):
        half = (
            float(rng.uniform(0.15, 0.6))
            if rng.random() < 0.85
            else float(rng.uniform(0.01, 0.045))
        )
        mid = float(rng.uniform(-0.5, 0.5))
        n, upper = int(rng.integers(1, 9)), bool(rng.random() < 0.5)
        per_pass, rate = float(rng.uniform(0.5, 2.0)), float(rng.choice([50.0, 100.0, 200.0]))
        tremor = float(rng.uniform(0.0, 0.05)) * half
        t, x = _path(
            _passes(mid - half, mid + half, n, upper),
            per_pass,
            rate,
            tremor,
            seed=int(rng.integers(1 << 30)),
        )
        what = (
            f"{n} pass{'es' if n > 1 else ''} of {half:.3g} rad each side of {mid:.3g} rad "
            f"from the {'upper' if upper else 'lower'} end, {rate:g} Hz"
        )
        if rng.random() < 0.3:
            t, x = _glitched(
                (t, x),
                int(rng.integers(len(x))),
                mid + float(rng.choice([-3.0, 3.0])) * max(half, 0.1),
            )
            what += ", a glitch"
        cases.append(Case((t, x), what))
    return cases


STROKE_RETURNS = ("number of complete strokes",)
STROKE_COUNTER = Exercise(
    id="2.1",
    title="count the strokes in Joint1",
    kind="implement",
    teaches="a stroke is one end to the other and back: midline crossings with hysteresis",
    check_answer=lambda fn: compare_cases(
        fn, _stroke_reference, STROKE_CASES, names=STROKE_RETURNS, draw=_stroke_draws, key="2.1"
    ),
    hint="a crossing of the midline counts only once the angle is well past it (a band of a "
    "quarter of the half-range each side), so tremor cannot fake one; a stroke is out AND back, "
    "so count the completed returns; a swing under 0.05 rad is no stroke",
    reference=_stroke_reference,
    returns=STROKE_RETURNS,
)


# --- 2.2 predict: the stroke duration at a level between the demonstrated ones --------------------
def _duration_check(answer, episode=None):
    if episode is None:
        raise NotImplementedError
    got = a_number(answer, "seconds per stroke")
    measured = episode.features["temporal"]
    nominal = stroke_duration(episode.y_temp)
    if abs(got - measured) > 0.3:
        return (
            f"the stroke duration at y_temp = {episode.y_temp:g} (nominal {nominal:g} s)",
            Said(f"{measured:.2f} s, within 0.3 s"),
            Said(f"{got:g} s"),
        )
    return None


DURATION_PREDICTION = Exercise(
    id="2.2",
    title="a stroke at speed 0.25",
    kind="predict",
    teaches="the temporal modifier is a linear map from y_temp to the stroke duration",
    check_answer=_duration_check,
    hint="the duration is linear in y_temp between the prompt's two ends "
    "(demonstrator.stroke_duration); a person's pace then varies by a few per cent",
    reference=5.0,
)

EXERCISES = [
    VELOCITY_STEP,
    TORQUE_OBSERVER,
    FOLLOWER_LAW,
    CUTOFF_PREDICTION,
    STROKE_COUNTER,
    DURATION_PREDICTION,
]
