"""The scripted operator (demonstrator): a person wiping through the leader at a set pace and force.

Given directives (y_temp, y_phys) in [0, 1]^2 and a seed, :func:`plan_trial` draws one person-like
trial (its pace, force, sweep amplitude, radius and tremor) and schedules it:

    rest -> lower the pad onto the board -> lean in (press ramp) -> settle
         -> three strokes (one end to the other and back) -> hold

The hand is an impedance to that moving target plus a press on the leader's end effector:

    tau_hand = K (q_d(t) - q) + B (dq_d(t) - dq) + J_ee(q)^T (0, 0, -F(t))

It acts on the leader only (``qfrc_applied`` from the leader's true state); the board's reaction
reaches it only through the bilateral loop. The level maps are linear:

    stroke duration  T(y_temp) = T_slow + (T_fast - T_slow) y_temp      (6 / 4 / 2 s at 0 / 0.5 / 1)
    press force      F(y_phys) = F_weak + (F_strong - F_weak) y_phys     (N)

Each half stroke of Joint1 is a sweep: a smooth speed-up over ``REVERSAL`` s, a steady cruise, and a
smooth slow-down over ``REVERSAL`` s into the other end (:func:`sweep_profile`), so the pad turns
quickly at each end at every pace, as rhythmic wiping does. (A minimum-jerk movement per half
stroke, the shape of a discrete reach, dwells at each end: at the slow pace Joint1 moves less than
one encoder count in the first 0.2 s of a stroke, and a policy that sees only the state cannot
tell the moment to go on; notebook 06 shows the stall this caused.)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from ..control.robot import N_JOINTS
from .directives import N_STROKES, check_directive
from .whiteboard import HOVER_HEIGHT, STROKE_AMPLITUDE, STROKE_RADIUS, initial_pose, wiping_pose

#: Seconds per stroke (out and back) at y_temp = 0 (slow) and 1 (fast).
STROKE_DURATION_SLOW, STROKE_DURATION_FAST = 6.0, 2.0
#: Press force (N) at y_phys = 0 and 1: a touch that barely keeps the pad on the board, and a firm
#: press that uses about a third of the motors' stall torque with gravity (about 1.5 of 4.1 Nm).
FORCE_WEAK, FORCE_STRONG = 0.3, 4.5
#: Phase durations (s) before and after the strokes.
REST, LOWER, PRESS_RAMP, SETTLE, HOLD = 0.3, 0.6, 0.4, 0.3, 0.5
#: Seconds to speed up from (or slow down into) each end of a half stroke, at every pace.
REVERSAL = 0.25

#: Hand impedance per joint: a relaxed human hand (about 500 N/m at 0.2 m is 20 Nm/rad) guiding
#: Joint1-3, a loose grip on the wrist and the gripper (Nm/rad, Nm s/rad).
OPERATOR_STIFFNESS = np.array([20.0, 20.0, 20.0, 4.0, 1.0])
OPERATOR_DAMPING = np.array([0.6, 0.6, 0.6, 0.1, 0.05])

#: Person-to-person / trial-to-trial variability (coefficients of variation, or SD where stated).
PACE_CV = 0.04  # a trial's overall pace
STROKE_CV = 0.02  # each stroke's duration within a trial
FORCE_CV = 0.08  # a trial's mean press force
#: Within a trial the press wanders about its aim and comes back: a mean-reverting
#: (Ornstein-Uhlenbeck) path with this standard deviation (fraction of the force) and time
#: constant (s). The return toward the aim is what the demonstrations show a policy about holding
#: a press. (A wander of the radius as small as 0.5 mm already lifts the weakest press off the
#: board for 6 % of a stroke, so the radius is held.)
FORCE_WANDER, FORCE_WANDER_TAU = 0.06, 0.7
AMPLITUDE_CV = 0.04  # the sweep's half-angle
RADIUS_SD = 0.003  # m, where along the radius the person wipes
#: Physiological tremor, 8-12 Hz: Joint1 jitter (rad; 0.3 mm at the pad), press ripple (fraction).
TREMOR_BAND = (8.0, 12.0)
TREMOR_ANGLE = 0.0015
TREMOR_FORCE = 0.03


def stroke_duration(y_temp: float) -> float:
    """Nominal seconds per stroke at directive ``y_temp`` in [0, 1] (1.0 = fast)."""
    return STROKE_DURATION_SLOW + (STROKE_DURATION_FAST - STROKE_DURATION_SLOW) * y_temp


def press_force(y_phys: float) -> float:
    """Nominal press force (N) at directive ``y_phys`` in [0, 1] (1.0 = strong)."""
    return FORCE_WEAK + (FORCE_STRONG - FORCE_WEAK) * y_phys


@dataclass(frozen=True)
class TrialPlan:
    """One trial as the operator means it: directives, seed, drawn parameters and schedule (s)."""

    y_temp: float
    y_phys: float
    seed: int
    stroke_durations: tuple[float, ...]  # s, one per stroke
    force: float  # N, the trial's mean press
    amplitude: float  # rad, half-sweep of Joint1
    radius: float  # m
    tremor_freq: tuple[float, ...]  # Hz
    tremor_phase: tuple[float, ...]  # rad
    wander_seed: int  # draws the press's wander path

    @property
    def stroke_start(self) -> float:
        """Time (s) the first stroke begins."""
        return REST + LOWER + PRESS_RAMP + SETTLE

    @property
    def stroke_times(self) -> np.ndarray:
        """Planned stroke boundaries (N_STROKES + 1,) s: start of the first, end of each."""
        return self.stroke_start + np.concatenate([[0.0], np.cumsum(self.stroke_durations)])

    @property
    def duration(self) -> float:
        """Length (s) of the whole trial."""
        return float(self.stroke_times[-1] + HOLD)

    def to_dict(self) -> dict:
        return asdict(self)

    def trajectory(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hand target per tick: angles (T, 5) rad, velocities (T, 5) rad/s, press (T,) N."""
        n = int(round(self.duration / dt))
        t = np.arange(n) * dt
        up = wiping_pose(-self.amplitude, self.radius, HOVER_HEIGHT)
        down = wiping_pose(-self.amplitude, self.radius, 0.0)
        q = np.tile(up, (n, 1))
        dq = np.zeros((n, N_JOINTS))

        # Lower the pad onto the board (minimum jerk, joint space).
        s, ds = _min_jerk((t - REST) / LOWER)
        q += s[:, None] * (down - up)
        dq += (ds / LOWER)[:, None] * (down - up)

        # Strokes: Joint1 from -A to +A and back, one sweep per half stroke.
        bounds = self.stroke_times
        for k, period in enumerate(self.stroke_durations):
            for half, (a, b) in enumerate(((-1.0, 1.0), (1.0, -1.0))):
                t0 = bounds[k] + half * period / 2
                mask = (t >= t0) & (t < t0 + period / 2)
                s, ds = sweep_profile(t[mask] - t0, period / 2)
                q[mask, 0] = self.amplitude * (a + (b - a) * s)
                dq[mask, 0] = self.amplitude * (b - a) * ds

        # Tremor on Joint1 (zero-mean, 8-12 Hz).
        for f, phase in zip(self.tremor_freq, self.tremor_phase, strict=True):
            w = 2 * np.pi * f
            q[:, 0] += TREMOR_ANGLE / len(self.tremor_freq) * np.sin(w * t + phase)
            dq[:, 0] += TREMOR_ANGLE / len(self.tremor_freq) * w * np.cos(w * t + phase)

        # Press: ramp in after the pad lands, the wander and a tremor ripple on top.
        force_wander = press_wander(self.wander_seed, t)
        ramp, _ = _min_jerk((t - REST - LOWER) / PRESS_RAMP)
        ripple = sum(
            np.sin(2 * np.pi * f * t + p + 1.0)
            for f, p in zip(self.tremor_freq, self.tremor_phase, strict=True)
        )
        wobble = 1.0 + FORCE_WANDER * force_wander + TREMOR_FORCE / len(self.tremor_freq) * ripple
        push = self.force * ramp * wobble
        return q, dq, push


def press_wander(seed: int, t: np.ndarray) -> np.ndarray:
    """A unit-std Ornstein-Uhlenbeck path (time constant FORCE_WANDER_TAU) sampled at times ``t``
    (s). Drawn at 100 Hz from ``seed`` over a fixed 60 s, so a trial's path does not depend on its
    length (nor on its directives)."""
    rng = np.random.default_rng([int(seed), 0x0A11])
    dt, n = 0.01, 6001
    a = math.exp(-dt / FORCE_WANDER_TAU)  # not np.exp: its SIMD loop rounds per CPU
    noise = rng.standard_normal(n)
    path = np.empty(n)
    path[0] = noise[0]  # start in the stationary distribution
    for i in range(1, n):
        path[i] = a * path[i - 1] + np.sqrt(1 - a * a) * noise[i]
    return np.interp(t, np.arange(n) * dt, path)


def sweep_profile(t: np.ndarray, duration: float, ramp: float = REVERSAL):
    """Progress s(t) in [0, 1] and ds/dt (1/s) of one half stroke lasting ``duration`` s: speed
    rises smoothly (3x^2 - 2x^3) over ``ramp`` s, cruises, and falls over the last ``ramp`` s
    (the ramp shrinks to a third of the half stroke when that is shorter)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, duration)
    ta = min(ramp, duration / 3)
    v = 1.0 / (duration - ta)  # cruise speed of a unit displacement

    def rise(x):  # integral of the smooth step from 0 to x, and the step itself
        x2 = x * x  # products, not x**3: np.power's SIMD loop rounds per CPU
        return x2 * x - x2 * x2 / 2, 3 * x2 - 2 * x2 * x

    up, down = t < ta, t > duration - ta
    s = v * (ta / 2 + t - ta)
    ds = np.full_like(t, v)
    p, r = rise(t[up] / ta)
    s[up], ds[up] = v * ta * p, v * r
    p, r = rise((duration - t[down]) / ta)
    s[down], ds[down] = 1.0 - v * ta * p, v * r
    return s, ds


def _min_jerk(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk blend s(x) = 10x^3 - 15x^4 + 6x^5 on [0, 1] (clamped) and ds/dx."""
    x = np.clip(x, 0.0, 1.0)
    x2 = x * x  # products, not x**3: np.power's SIMD loop rounds per CPU
    return x2 * x * (10 - 15 * x + 6 * x2), 30 * x2 * (1 - x) ** 2


@dataclass(frozen=True)
class OperatorDraw:
    """What a seed draws of the person: factors on the nominal pace and press, the sweep and the
    tremor. Independent of the directives, so that two trials with one seed and different
    directives differ only by what the directives command."""

    pace: float  # factor on every stroke's duration
    per_stroke: tuple[float, ...]  # factor on each stroke's duration
    force: float  # factor on the nominal press
    amplitude: float  # rad, half-sweep of Joint1
    radius: float  # m
    tremor_freq: tuple[float, ...]  # Hz
    tremor_phase: tuple[float, ...]  # rad
    wander_seed: int  # draws the press's wander path


def draw_operator(seed: int) -> OperatorDraw:
    """The person of ``seed`` (a non-negative integer)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected a non-negative integer")
    rng = np.random.default_rng([int(seed), 0xB1D0])

    def factor(cv: float, size: int | None = None) -> np.ndarray:
        return np.clip(1.0 + cv * rng.standard_normal(size), 1.0 - 3 * cv, 1.0 + 3 * cv)

    pace = factor(PACE_CV)
    per_stroke = factor(STROKE_CV, N_STROKES)
    force = factor(FORCE_CV)
    amplitude = STROKE_AMPLITUDE * factor(AMPLITUDE_CV)
    radius = STROKE_RADIUS + RADIUS_SD * float(np.clip(rng.standard_normal(), -3, 3))
    freq = rng.uniform(*TREMOR_BAND, size=3)
    phase = rng.uniform(0, 2 * np.pi, size=3)
    return OperatorDraw(
        pace=float(pace),
        per_stroke=tuple(float(f) for f in per_stroke),
        force=float(force),
        amplitude=float(amplitude),
        radius=float(radius),
        tremor_freq=tuple(float(f) for f in freq),
        tremor_phase=tuple(float(p) for p in phase),
        wander_seed=int(rng.integers(2**31)),
    )


def start_pose(seed: int) -> np.ndarray:
    """Both arms (2, 5) rad where a trial of ``seed`` starts: Joint1 at -amplitude, the pad
    hovering above the board (a rollout starts there too)."""
    return initial_pose(-draw_operator(seed).amplitude)


def plan_trial(y_temp: float, y_phys: float, seed: int) -> TrialPlan:
    """Draw one trial of the operator at directives (``y_temp``, ``y_phys``) from ``seed``
    (:func:`draw_operator`), and schedule it."""
    y_temp = check_directive("y_temp", y_temp)
    y_phys = check_directive("y_phys", y_phys)
    person = draw_operator(seed)
    durations = stroke_duration(y_temp) * person.pace * np.asarray(person.per_stroke)
    return TrialPlan(
        y_temp=y_temp,
        y_phys=y_phys,
        seed=int(seed),
        stroke_durations=tuple(float(d) for d in durations),
        force=float(press_force(y_phys) * person.force),
        amplitude=person.amplitude,
        radius=person.radius,
        tremor_freq=person.tremor_freq,
        tremor_phase=person.tremor_phase,
        wander_seed=person.wander_seed,
    )


class ScriptedOperator:
    """The operator's hand for ``n_envs`` trials at once: ``hand(sim, tick) -> (n, 5)`` Nm.

    Past the end of a trial the hand holds its last target and press.
    """

    def __init__(
        self,
        plans: list[TrialPlan],
        dt: float,
        stiffness: np.ndarray = OPERATOR_STIFFNESS,
        damping: np.ndarray = OPERATOR_DAMPING,
    ) -> None:
        if not plans:
            raise ValueError("plans is empty: expected at least one TrialPlan")
        self.plans = list(plans)
        parts = [p.trajectory(dt) for p in self.plans]
        n_ticks = max(len(q) for q, _, _ in parts)
        self.target = np.empty((n_ticks, len(parts), N_JOINTS))
        self.target_velocity = np.zeros_like(self.target)
        self.push = np.empty((n_ticks, len(parts)))
        for e, (q, dq, push) in enumerate(parts):
            self.target[:, e] = np.concatenate([q, np.repeat(q[-1:], n_ticks - len(q), axis=0)])
            self.target_velocity[: len(dq), e] = dq
            self.push[:, e] = np.concatenate([push, np.full(n_ticks - len(push), push[-1])])
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        self._jacp: np.ndarray | None = None
        self._out = np.empty((len(parts), N_JOINTS))

    @property
    def n_ticks(self) -> int:
        return len(self.target)

    def __call__(self, sim, tick: int) -> np.ndarray:
        k = min(tick, self.n_ticks - 1)
        q, dq = sim.theta_true[:, 0], sim.qvel_true[:, 0]
        out = self._out
        np.multiply(self.stiffness, self.target[k] - q, out=out)
        out += self.damping * (self.target_velocity[k] - dq)
        if self._jacp is None:
            self._jacp = np.zeros((3, sim.model.nv))
        site, dofs, jacp = sim.index.ee_site[0], sim.index.dof[0], self._jacp
        for e, data in enumerate(sim.datas):
            mujoco.mj_jacSite(sim.model, data, jacp, None, site)
            out[e] -= self.push[k, e] * jacp[2, dofs]  # J^T (0, 0, -F)
        return out
