"""Two teleoperation experiments with the simple hand: free motion, and pressing on the block.

They are the evidence that the bilateral pair works: in free motion the follower tracks the leader
(theta_l - theta_f -> 0); pressing on the block, the operator feels the contact
(tau_l + tau_f -> 0) and the follower's RFOB agrees with the true contact torque J^T F.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .bilateral import BilateralConfig, BilateralController
from .hand import ImpedanceHand
from .kinematics import solve_ik
from .robot import N_JOINTS, ArmIndex, load_model
from .sim import BilateralSim, Recording

#: Tip goals (m, world) and tool pitch (rad) of the two experiments; the block's top is z = 0.08 m.
FREE_TIP, FREE_PITCH = (0.20, 0.0, 0.20), 0.6
ABOVE_TIP, PRESS_TIP, PRESS_PITCH = (0.25, 0.0, 0.13), (0.25, 0.0, 0.07), 0.8


def pose_for_tip(tip: tuple[float, float, float], pitch: float) -> np.ndarray:
    """Joint angles (5,) rad putting the end effector at ``tip`` (m) with tool ``pitch`` (rad)."""
    model = load_model()
    return solve_ik(model, ArmIndex.of(model), np.asarray(tip), np.zeros(N_JOINTS), pitch=pitch)


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


@dataclass
class TeleopRun:
    """One experiment: its recording, the window the figures use, and the figures (per joint)."""

    name: str
    recording: Recording
    window: tuple[float, float]  # s, the steady part the metrics average over
    metrics: dict[str, list[float] | float]

    def summary(self) -> str:
        """The metrics, one line each, joints in order."""
        lines = [f"{self.name} (window {self.window[0]:.1f}-{self.window[1]:.1f} s)"]
        for key, value in self.metrics.items():
            text = (
                " ".join(f"{v:8.4f}" for v in value) if isinstance(value, list) else f"{value:.4f}"
            )
            lines.append(f"  {key:28s} {text}")
        return "\n".join(lines)


def tracking_rms(rec: Recording, start: float = 0.2, env: int = 0) -> np.ndarray:
    """RMS of theta_l - theta_f (rad, true angles) per joint over t >= ``start``; shape (5,)."""
    mask = rec.window(start)
    err = rec.theta_true[mask, env, 0] - rec.theta_true[mask, env, 1]
    return _rms(err)


def force_balance(rec: Recording, window: tuple[float, float], env: int = 0) -> np.ndarray:
    """RMS(tau_l + tau_f) / RMS(true contact torque) per joint in ``window``; shape (5,)."""
    if rec.contact is None:
        raise ValueError("the recording has no contact ground truth: run with contact_truth=True")
    mask = rec.window(*window)
    residual = rec.tau[mask, env, 0] + rec.tau[mask, env, 1]
    truth = _rms(rec.contact[mask, env])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(truth > 0, _rms(residual) / truth, np.nan)


def rfob_error(rec: Recording, window: tuple[float, float], env: int = 0) -> np.ndarray:
    """|mean(tau_f) - mean(J^T F)| / |mean(J^T F)| per joint in ``window``; shape (5,)."""
    if rec.contact is None:
        raise ValueError("the recording has no contact ground truth: run with contact_truth=True")
    mask = rec.window(*window)
    est, truth = rec.tau[mask, env, 1].mean(0), rec.contact[mask, env].mean(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(truth) > 1e-6, np.abs(est - truth) / np.abs(truth), np.nan)


def check_push(push: float) -> None:
    """The operator's push must be a force in [0, 20] N (the arm saturates near 10 N)."""
    if (
        not isinstance(push, (int, float, np.floating))
        or not np.isfinite(push)
        or not 0 <= push <= 20
    ):
        raise ValueError(f"push = {push!r} N: expected a number with 0 <= push <= 20")


def free_motion(
    duration: float = 4.0,
    speed: float = 1.0,
    config: BilateralConfig | None = None,
    progress: bool = False,
    controller: Callable = BilateralController,
) -> TeleopRun:
    """The hand swings the leader's Joint1 (peak speed about ``speed`` rad/s) and nods Joint2/3.

    ``controller``: the 1 kHz law, as :class:`~bimode_edu.control.sim.BilateralSim` takes it
    (the closed-loop exercises pass one with a student's observer or law hooked in)."""
    if not 0 < speed <= 2.0:
        raise ValueError(f"speed = {speed!r} rad/s: expected 0 < speed <= 2")
    if not duration >= 0.5:
        raise ValueError(f"duration = {duration!r} s: expected at least 0.5 s")
    q0 = pose_for_tip(FREE_TIP, FREE_PITCH)
    sim = BilateralSim(config=config, controller=controller)
    sim.reset(np.stack([q0, q0]))
    t = np.arange(int(round(duration / sim.config.dt))) * sim.config.dt
    omega = 2.0  # rad/s
    ramp = np.clip(t / 1.0, 0.0, 1.0)
    ramp = ramp * ramp * (3 - 2 * ramp)  # a smooth second to get going
    target = np.tile(q0, (len(t), 1))
    target[:, 0] += ramp * speed / omega * np.sin(omega * t)
    target[:, 1] += ramp * 0.15 * np.sin(1.3 * t)
    target[:, 2] -= ramp * 0.15 * np.sin(1.3 * t)
    rec = sim.run(duration, ImpedanceHand(target), progress=progress)
    window = (0.2, duration)
    leader_speed = np.abs(rec.velocity[rec.window(*window), 0, 0, 0]).max()
    metrics: dict[str, list[float] | float] = {
        "tracking_rms_rad": tracking_rms(rec, window[0]).tolist(),
        "tracking_max_rad": np.abs(
            rec.theta_true[rec.window(*window), 0, 0] - rec.theta_true[rec.window(*window), 0, 1]
        )
        .max(0)
        .tolist(),
        "leader_joint1_peak_speed_rad_s": float(leader_speed),
        "saturation_fraction": float(rec.saturation_fraction()[0]),
    }
    return TeleopRun("free motion", rec, window, metrics)


def press(
    duration: float = 3.0,
    push: float = 2.0,
    config: BilateralConfig | None = None,
    progress: bool = False,
    controller: Callable = BilateralController,
) -> TeleopRun:
    """The hand lowers the leader until the follower meets the block, then leans on it (``push`` N).

    Approach over 1 s, push from 1.5 s; the steady window is the last second (at least 0.5 s).
    ``controller``: as :func:`free_motion`'s.
    """
    check_push(push)
    if duration < 2.0:
        raise ValueError(f"duration = {duration!r} s: expected at least 2 s (approach, settle)")
    above = pose_for_tip(ABOVE_TIP, PRESS_PITCH)
    below = pose_for_tip(PRESS_TIP, PRESS_PITCH)  # 1 cm under the block's top: never reached
    sim = BilateralSim(config=config, controller=controller)
    sim.reset(np.stack([above, above]))
    t = np.arange(int(round(duration / sim.config.dt))) * sim.config.dt
    s = np.clip(t / 1.0, 0.0, 1.0)[:, None]
    s = s * s * (3 - 2 * s)  # smooth approach
    target = above + s * (below - above)
    hand = ImpedanceHand(target, push=push, push_start=1.5)
    rec = sim.run(duration, hand, contact_truth=True, progress=progress)
    window = (max(1.5 + 0.5, duration - 1.0), duration)
    mask = rec.window(*window)
    metrics: dict[str, list[float] | float] = {
        "contact_torque_rms_nm": _rms(rec.contact[mask, 0]).tolist(),
        "force_balance_ratio": force_balance(rec, window).tolist(),
        "rfob_relative_error": rfob_error(rec, window).tolist(),
        "tracking_rms_rad": _rms(rec.theta_true[mask, 0, 0] - rec.theta_true[mask, 0, 1]).tolist(),
        "saturation_fraction": float(rec.saturation_fraction()[0]),
    }
    return TeleopRun("press on the block", rec, window, metrics)


__all__ = [
    "TeleopRun",
    "cutoff_sweep",
    "force_balance",
    "free_motion",
    "pose_for_tip",
    "press",
    "rfob_error",
    "tracking_rms",
]


def cutoff_sweep(
    cutoffs: tuple[float, ...] = (20.0, 40.0, 60.0, 100.0, 150.0),
    duration: float = 3.0,
) -> dict[str, list[float]]:
    """The observer-cutoff trade-off: tracking gets better, torque estimates noisier, as g grows.

    For each cutoff g (rad/s, used for the velocity filter, the DOB and the RFOB alike): the worst
    joint's free-motion tracking RMS (rad), and the RMS of tau_f - J^T F (Nm) on Joint2/Joint3 in
    steady contact, which is the encoder's quantisation noise seen through the observers.
    """
    tracking, noise = [], []
    for g in cutoffs:
        cfg = BilateralConfig(velocity_cutoff=g, dob_cutoff=g, rfob_cutoff=g)
        tracking.append(
            float(max(free_motion(duration=duration, config=cfg).metrics["tracking_rms_rad"]))
        )
        run = press(duration=max(duration, 2.5), config=cfg)
        rec, mask = run.recording, run.recording.window(*run.window)
        err = rec.tau[mask, 0, 1, 1:3] - rec.contact[mask, 0, 1:3]
        noise.append(float(_rms(err).max()))
    return {"cutoff_rad_s": list(cutoffs), "tracking_rms_rad": tracking, "rfob_noise_rms_nm": noise}


def teleop_record(free: TeleopRun, contact: TeleopRun, push: float) -> dict:
    """What the two teleoperation experiments measured, as ``bimode-edu teleop`` stores it: each
    run's metrics over its window, the push (N), the controller's configuration, and every
    warning the recordings raised."""
    from dataclasses import asdict

    from .bilateral import BilateralConfig

    config = {k: v for k, v in asdict(BilateralConfig()).items() if not k.startswith("_")}
    return {
        "free_motion": {"window_s": free.window, **free.metrics},
        "press": {"window_s": contact.window, "push_n": push, **contact.metrics},
        "controller_config": config,
        "warnings": [
            f"{run.name}: {line}" for run in (free, contact) for line in run.recording.warnings
        ],
    }
