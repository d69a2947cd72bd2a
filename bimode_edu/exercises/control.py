"""Exercises of notebook 01 (bilateral control) and 02 (the wiping task)."""

from __future__ import annotations

import numpy as np

from ..control.bilateral import four_channel_law
from ..control.observers import PseudoDerivative, TorqueObserver
from ..task.demonstrator import stroke_duration
from ..task.metrics import detect_strokes
from .checker import Case, Exercise, compare_cases
from .words import direction_of, same_direction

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
]

VELOCITY_STEP = Exercise(
    id="1.1",
    title="the pseudo-derivative's step",
    kind="implement",
    teaches="the velocity estimate g s/(s+g) discretised by backward Euler",
    check_answer=lambda fn: compare_cases(fn, _velocity_reference, VELOCITY_CASES),
    hint="a = 1 / (1 + g dt); the new state is a lp + (1 - a) theta; the velocity is "
    "g (theta - new state): the angle minus its own low-pass, times g",
    reference=_velocity_reference,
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
]

TORQUE_OBSERVER = Exercise(
    id="1.2",
    title="the DOB / RFOB step",
    kind="implement",
    teaches="tau_hat = g/(s+g)[u + Jn g v] - Jn g v: the observer both arms run",
    check_answer=lambda fn: compare_cases(fn, _observer_reference, OBSERVER_CASES),
    hint="filter u + Jn g v (not u alone) with the same backward-Euler step as 1.1, then "
    "subtract Jn g v from the filtered value (a plus sign there is the classic error)",
    reference=_observer_reference,
)


# --- 1.3 the follower's law -----------------------------------------------------------------------
def _follower_reference(kp, kd, kf, theta_l, theta_f, v_l, v_f, tau_l, tau_f, tau_dis_f):
    return four_channel_law(kp, kd, kf, theta_f, v_f, theta_l, v_l, tau_l, tau_f, tau_dis_f)


FOLLOWER_CASES = [
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.0, 0.0, 0.0, 0.0, 0.4), "aligned at rest: the DOB alone"),
    Case((2.0, 0.2, 0.5, 0.12, 0.10, 0.0, 0.0, 0.0, 0.0, 0.0), "the leader 0.02 rad ahead"),
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.5, 0.1, 0.0, 0.0, 0.0), "the leader faster"),
    Case((2.0, 0.2, 0.5, 0.10, 0.10, 0.0, 0.0, -0.3, 0.5, 0.0), "in contact: tau_l + tau_f = 0.2"),
]

FOLLOWER_LAW = Exercise(
    id="1.3",
    title="the follower's half of the four-channel law",
    kind="implement",
    teaches="position channel toward the leader, force channel on tau_l + tau_f, DOB on top",
    check_answer=lambda fn: compare_cases(fn, _follower_reference, FOLLOWER_CASES),
    hint="kp (theta_l - theta_f) + kd (v_l - v_f) - kf (tau_l + tau_f) + tau_dis_f: the "
    "follower is pulled toward the leader, and the force channel drives the sum of the two "
    "reaction torques to zero (minus sign)",
    reference=_follower_reference,
)


# --- 1.4 predict: tracking against the cutoff -----------------------------------------------------
def _cutoff_check(answer, sweep=None):
    if sweep is None:
        raise NotImplementedError  # the measurement has not run yet
    rms = np.asarray(sweep["tracking_rms_rad"], dtype=float)
    measured = direction_of(rms[-1] - rms[0])
    if not same_direction(answer, measured):
        return (
            f"the worst tracking RMS from g = {sweep['cutoff_rad_s'][0]:g} to "
            f"{sweep['cutoff_rad_s'][-1]:g} rad/s",
            f"'{measured}' ({1e3 * rms[0]:.2f} -> {1e3 * rms[-1]:.2f} mrad)",
            answer,
        )
    return None


CUTOFF_PREDICTION = Exercise(
    id="1.4",
    title="tracking as the cutoff rises",
    kind="predict",
    teaches="the observer cutoff trades tracking (better with g) against torque noise (g^2)",
    check_answer=_cutoff_check,
    hint="a higher cutoff makes the DOB cancel disturbances faster: the follower holds the "
    "leader's angle more tightly",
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


STROKE_CASES = [
    Case(_sweep(3), "three clean strokes"),
    Case(_sweep(3, tremor=0.02), "three strokes with tremor around the midline"),
    Case(_sweep(1.5), "one and a half strokes (only one is complete)"),
    Case(_sweep(2, amplitude=0.02), "a wobble of 0.02 rad: no stroke at all"),
]

STROKE_COUNTER = Exercise(
    id="2.1",
    title="count the strokes in Joint1",
    kind="implement",
    teaches="a stroke is one end to the other and back: midline crossings with hysteresis",
    check_answer=lambda fn: compare_cases(fn, _stroke_reference, STROKE_CASES),
    hint="take the midline (max + min) / 2 and count a crossing only once the angle has gone "
    "past midline +- a quarter of the half-range (hysteresis: tremor cannot fake one); a stroke "
    "is a return crossing followed by the next outgoing one; a swing under 0.05 rad is none",
    reference=_stroke_reference,
)


# --- 2.2 predict: the stroke duration at a level between the demonstrated ones --------------------
def _duration_check(answer, episode=None):
    if episode is None:
        raise NotImplementedError
    got = float(answer)
    measured = episode.features["temporal"]
    nominal = stroke_duration(episode.y_temp)
    if abs(got - measured) > 0.3:
        return (
            f"the stroke duration at y_temp = {episode.y_temp:g} (nominal {nominal:g} s)",
            f"{measured:.2f} s, within 0.3 s",
            f"{got:g} s",
        )
    return None


DURATION_PREDICTION = Exercise(
    id="2.2",
    title="a stroke at speed 0.25",
    kind="predict",
    teaches="the temporal modifier is a linear map from y_temp to the stroke duration",
    check_answer=_duration_check,
    hint="the operator's stroke takes 6 s at y_temp = 0 and 2 s at 1, linearly in between "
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
