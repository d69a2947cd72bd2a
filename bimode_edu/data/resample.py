"""1 kHz -> 100 Hz, the policy's rate: the causal period mean of the policy's input (the
follower's state) and the zero-phase anti-aliasing FIR of its targets (the leader's states).
:mod:`~bimode_edu.data.dataset` explains why the two sides differ; a rollout applies the same period
mean on line."""

from __future__ import annotations

import numpy as np

from ..runtime.repeatable import fir_decimate
from .storage import EpisodeData

#: The policy's rate and the resampling filter.
POLICY_RATE_HZ = 100
FIR_TAPS = 121
FIR_CUTOFF_HZ = 35.0


def lowpass_taps(
    rate_hz: float = 1000.0, cutoff_hz: float = FIR_CUTOFF_HZ, taps: int = FIR_TAPS
) -> np.ndarray:
    """Hamming-windowed sinc low-pass (unit DC gain), ``taps`` odd so that it is zero-phase."""
    if taps % 2 == 0 or not 0 < cutoff_hz < rate_hz / 2:
        raise ValueError(
            f"taps = {taps}, cutoff = {cutoff_hz} Hz: expected odd taps and "
            f"0 < cutoff < {rate_hz / 2} Hz"
        )
    n = np.arange(taps) - (taps - 1) / 2
    h = np.sinc(2 * cutoff_hz / rate_hz * n) * np.hamming(taps)
    return h / h.sum()


def downsample(x: np.ndarray, factor: int = 10, rate_hz: float = 1000.0) -> np.ndarray:
    """Anti-aliased decimation along axis 0: zero-phase FIR low-pass, then every ``factor``-th
    sample starting with the first. (T, ...) -> (ceil(T / factor), ...)."""
    x = np.asarray(x, dtype=float)
    h = lowpass_taps(rate_hz, min(FIR_CUTOFF_HZ, 0.7 * rate_hz / (2 * factor)))
    half = len(h) // 2
    flat = x.reshape(len(x), -1)
    padded = np.pad(flat, ((half, half), (0, 0)), mode="edge")  # hold the ends: no fake transient
    # Not np.convolve: its inner products go to BLAS, whose kernels round per CPU.
    out = fir_decimate(padded, h, factor, len(range(0, len(x), factor)))
    return out.reshape(len(out), *x.shape[1:])


def period_mean(x: np.ndarray, factor: int = 10) -> np.ndarray:
    """Causal decimation along axis 0: sample n is the mean of ticks factor n - factor + 1 ..
    factor n (the last control period; before the first tick the first sample is held).
    (T, ...) -> (ceil(T / factor), ...). A rollout averages its last ``factor`` ticks the same way.
    """
    x = np.asarray(x, dtype=float)
    if factor < 1:
        raise ValueError(f"factor = {factor}: expected a positive integer")
    padded = np.concatenate([np.repeat(x[:1], factor - 1, axis=0), x])
    total = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(padded, axis=0)])
    idx = np.arange(0, len(x), factor)
    return (total[idx + factor] - total[idx]) / factor


def ticks_per_step(dt: float) -> int:
    """Control ticks per policy step for a control period of ``dt`` s: 10 at 1 kHz, the policy
    running at :data:`POLICY_RATE_HZ`."""
    ratio = 1.0 / (POLICY_RATE_HZ * dt)
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-6:
        raise ValueError(
            f"dt = {dt!r} s: the policy's {POLICY_RATE_HZ} Hz needs a whole number "
            "of control ticks per step"
        )
    return n


def at_policy_rate(ep: EpisodeData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time (T',), follower (T', 15), leader (T', 15)) of one episode at 100 Hz: the follower
    as the policy's input (:func:`period_mean`), the leader as its target (:func:`downsample`).
    An episode recorded at 100 Hz (e.g. a LeRobot export) already is what the policy sees and is
    returned as it is."""
    rate = 1.0 / ep.dt
    factor = ticks_per_step(ep.dt)
    if factor == 1:
        return np.asarray(ep.time), np.asarray(ep.follower), np.asarray(ep.leader)
    return (
        ep.time[::factor],
        period_mean(ep.follower, factor),
        downsample(ep.leader, factor, rate),
    )
