"""One wiping trial at 1 kHz, recorded as a real system records it, plus ground truth for checking.

:func:`run_episodes` steps several trials side by side (one batched controller call per tick) and
returns one :class:`Episode` each; :func:`run_episode` runs one. The recorded channels are the
encoder angle, observer velocity and RFOB torque of both arms (what the dataset keeps); the ground
truth (contact force on the board, ink wiped, the operator's schedule) is kept apart.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..control.bilateral import BilateralConfig
from ..control.robot import joint_limits
from ..control.sim import BilateralSim, Recording, saturation_fraction, saturation_warnings
from .demonstrator import ScriptedOperator, TrialPlan, plan_trial
from .directives import LEVELS, grid_trials, speed_batches
from .record import FOLLOWER, LEADER, Trial
from .whiteboard import CONTACT_THRESHOLD, INK_EVERY, SCENE, BoardContact, initial_pose


@dataclass(kw_only=True)
class TrialRecord(Trial):
    """What one simulated trial recorded. Arrays are (T, 2, 5): time, arm (0 leader, 1 follower),
    joint; unless noted. The recorded states as (T, 15) and their named views:
    :class:`~bimode_edu.task.record.Trial`. :class:`Episode` (a demonstration) and
    :class:`~bimode_edu.evaluation.rollout.Rollout` (the policy driving) add what started them."""

    time: np.ndarray  # (T,) s
    theta: np.ndarray  # encoder angle (rad)
    velocity: np.ndarray  # observer velocity (rad/s)
    tau: np.ndarray  # RFOB reaction torque (Nm)
    tau_ref: np.ndarray  # torque command after saturation (Nm)
    theta_true: np.ndarray  # simulator angle (rad), ground truth
    hand: np.ndarray  # (T, 5) operator's torque on the leader (Nm)
    contact_force: np.ndarray  # (T, 3) N, world frame: force the pad exerts on the board
    wiped: np.ndarray  # (T,) share of the ink wiped so far
    frames: np.ndarray  # (F, nq) qpos for animation
    frame_time: np.ndarray  # (F,) s
    ink_frames: np.ndarray  # (F, n_dots) bool, dots still on the board at each frame
    ink_dots: np.ndarray = field(repr=False)  # (n_dots, 3) m
    config: BilateralConfig = field(repr=False, default_factory=BilateralConfig)

    @property
    def dt(self) -> float:
        return self.config.dt

    def state(self, arm: int) -> np.ndarray:
        """One arm's recorded state (T, 15): angle, velocity, torque of Joint1..Joint5."""
        return np.concatenate([self.theta[:, arm], self.velocity[:, arm], self.tau[:, arm]], axis=1)

    @property
    def leader(self) -> np.ndarray:  # (T, 15)
        return self.state(LEADER)

    @property
    def follower(self) -> np.ndarray:  # (T, 15)
        return self.state(FOLLOWER)

    @property
    def contact_normal(self) -> np.ndarray:
        """(T,) N, the pad's normal force on the board (the board is horizontal)."""
        return -self.contact_force[:, 2]

    @property
    def in_contact(self) -> np.ndarray:
        """(T,) bool: the pad touches the board with more than ``CONTACT_THRESHOLD`` N."""
        return self.contact_normal > CONTACT_THRESHOLD

    @property
    def wiped_fraction(self) -> float:
        """Share of the ink wiped by the end of the trial."""
        return float(self.wiped[-1])

    def window(self, start: float, stop: float = np.inf) -> np.ndarray:
        """Boolean mask (T,) of samples with start <= time < stop (s)."""
        return (self.time >= start) & (self.time < stop)

    def stroke_contact(self, boundaries: np.ndarray) -> np.ndarray:
        """Share of samples with the pad on the board within each stroke, (n,) for n + 1 bounds."""
        b = np.asarray(boundaries, dtype=float)
        return np.array(
            [self.in_contact[self.window(lo, hi)].mean() for lo, hi in itertools.pairwise(b)]
        )

    def saturation_fraction(self) -> float:
        """Share of ticks on which any joint's command sat at the torque limit."""
        return float(saturation_fraction(self.tau_ref, self.config.torque_limit))

    @property
    def warnings(self) -> list[str]:
        """What in this trial should not be trusted (a command saturated on most ticks)."""
        return saturation_warnings(self.tau_ref, self.config)


@dataclass(kw_only=True)
class Episode(TrialRecord):
    """One demonstration: the scripted operator's trial through the bilateral pair."""

    plan: TrialPlan  # directives, seed, the operator's drawn parameters and schedule

    @property
    def y_temp(self) -> float:
        return self.plan.y_temp

    @property
    def y_phys(self) -> float:
        return self.plan.y_phys

    @property
    def seed(self) -> int:
        return self.plan.seed

    @property
    def stroke_times(self) -> np.ndarray:
        """The operator's stroke boundaries (4,) s (ground truth; metrics detect their own)."""
        return self.plan.stroke_times

    def summary(self) -> dict:
        """What one demonstration did, in numbers: its directives and operator, the strokes the
        detector finds and both features, the pad's contact per stroke, the ink wiped, how often
        a command saturated, and what should not be trusted (``warnings``)."""
        strokes = self.strokes()
        return {
            "y_temp": self.y_temp,
            "y_phys": self.y_phys,
            "seed": self.seed,
            "operator": self.plan.to_dict(),
            "strokes_detected": strokes.count,
            "stroke_durations_s": strokes.durations.tolist(),
            "temporal_feature_s": self.features["temporal"],
            "physical_feature_nm": self.features["physical"],
            "contact_fraction_per_stroke": self.stroke_contact(strokes.boundaries).tolist(),
            "wiped_fraction": self.wiped_fraction,
            "saturation_fraction": self.saturation_fraction(),
            "warnings": self.warnings,
            "simulated_s": float(self.time[-1]),
        }

    def summary_line(self) -> str:
        """:meth:`summary` in one line, for a command or a widget's status."""
        s = self.summary()
        contact = min(s["contact_fraction_per_stroke"], default=float("nan"))
        return (
            f"{s['strokes_detected']} strokes of {s['temporal_feature_s']:.2f} s, physical "
            f"feature {s['physical_feature_nm']:.3f} Nm; pad on the board {100 * contact:.1f} % "
            f"of its least-touched stroke; ink wiped {100 * s['wiped_fraction']:.0f} %"
        )


class TaskProbe:
    """The task's ground truth of a batch, sampled while it runs (pass :meth:`on_tick` and
    :meth:`on_frame` to :meth:`BilateralSim.run`): the pad's force on the board ``force``
    (ticks, n, 3) N, the share of ink wiped ``wiped`` (ticks, n), the ink left at each frame."""

    def __init__(self, sim: BilateralSim, n_ticks: int) -> None:
        self.board = BoardContact(sim)
        self.ink = self.board.ink
        self.force = np.zeros((n_ticks, sim.n_envs, 3))
        self.wiped = np.zeros((n_ticks, sim.n_envs))
        self.ink_frames: list[np.ndarray] = []

    def on_tick(self, sim: BilateralSim, k: int) -> None:
        self.board.update(sim, k)
        self.force[k] = self.board.force_on_board
        self.wiped[k] = self.ink.fraction_wiped if k % INK_EVERY == 0 else self.wiped[k - 1]

    def on_frame(self, sim: BilateralSim, i: int) -> None:
        self.ink_frames.append(self.ink.remaining.copy())


def split_batch(
    rec: Recording, probe: TaskProbe, ticks: Sequence[int], frames_until: Sequence[float]
) -> list[dict]:
    """One dict of :class:`TrialRecord` fields per environment of a batch: its first
    ``ticks[e]`` samples and its animation frames taken before ``frames_until[e]`` s (at least
    the first)."""
    n_dots = len(probe.ink.dots)
    inks = np.asarray(probe.ink_frames, dtype=bool).reshape(len(probe.ink_frames), -1, n_dots)
    out = []
    for e, (n, until) in enumerate(zip(ticks, frames_until, strict=True)):
        nf = max(1, int(np.searchsorted(rec.frame_time, until)))
        out.append(
            dict(
                time=rec.time[:n].copy(),
                **{
                    key: getattr(rec, key)[:n, e].copy()
                    for key in ("theta", "velocity", "tau", "tau_ref", "theta_true", "hand")
                },
                contact_force=probe.force[:n, e].copy(),
                wiped=probe.wiped[:n, e].copy(),
                frames=rec.frames[:nf, e].copy(),
                frame_time=rec.frame_time[:nf].copy(),
                ink_frames=inks[:nf, e].copy(),
                ink_dots=probe.ink.dots,
                config=rec.config,
            )
        )
    return out


def run_episodes(
    trials: Sequence[tuple[float, float, int]] | Sequence[TrialPlan],
    config: BilateralConfig | None = None,
    fps: float = 30.0,
    progress: bool = False,
) -> list[Episode]:
    """Run trials side by side; each is (y_temp, y_phys, seed) or a :class:`TrialPlan`.

    The batch runs as long as its longest trial; each episode is cut at its own end.
    """
    plans = [t if isinstance(t, TrialPlan) else plan_trial(*t) for t in trials]
    if not plans:
        raise ValueError("trials is empty: expected at least one (y_temp, y_phys, seed)")
    sim = BilateralSim(n_envs=len(plans), config=config, scene=SCENE)
    sim.reset(np.stack([initial_pose(-p.amplitude) for p in plans]))
    operator = ScriptedOperator(plans, sim.config.dt)
    probe = TaskProbe(sim, operator.n_ticks)
    rec = sim.run(
        operator.n_ticks * sim.config.dt,
        operator,
        fps=fps,
        progress=progress,
        on_tick=probe.on_tick,
        on_frame=probe.on_frame,
        desc=f"{len(plans)} trial{'s' * (len(plans) > 1)}",
    )
    ticks = [int(round(p.duration / sim.config.dt)) for p in plans]
    parts = split_batch(rec, probe, ticks, [p.duration for p in plans])
    return [Episode(plan=p, **part) for p, part in zip(plans, parts, strict=True)]


def run_episode(
    y_temp: float,
    y_phys: float,
    seed: int = 0,
    config: BilateralConfig | None = None,
    fps: float = 30.0,
    progress: bool = False,
) -> Episode:
    """One trial at directives (``y_temp``, ``y_phys``) in [0, 1] (1 = fast / strong)."""
    return run_episodes([(y_temp, y_phys, seed)], config=config, fps=fps, progress=progress)[0]


def joint_limit_fraction(episode: Episode, margin: float = 1e-3) -> float:
    """Share of ticks on which any joint of either arm was within ``margin`` rad of a limit."""
    from ..control.robot import ArmIndex, load_model

    model = load_model(SCENE)
    lim = joint_limits(model, ArmIndex.of(model))  # (2, 5, 2)
    q = episode.theta_true
    near = (q <= lim[..., 0] + margin) | (q >= lim[..., 1] - margin)
    return float(np.mean(np.any(near, axis=(1, 2))))


def run_grid(
    seeds: Sequence[int] = (0,),
    levels: Sequence[float] = LEVELS,
    fps: float = 30.0,
    progress: bool = False,
    config: BilateralConfig | None = None,
) -> list[Episode]:
    """All conditions x seeds, in :func:`~bimode_edu.task.directives.grid_trials` order; one batch
    per speed level (:func:`~bimode_edu.task.directives.speed_batches`)."""
    episodes: list[Episode] = []
    for batch in speed_batches(grid_trials(seeds, levels)):
        episodes += run_episodes(batch, config=config, fps=fps, progress=progress)
    return episodes
