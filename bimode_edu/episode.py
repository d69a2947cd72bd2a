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

from .bilateral import BilateralConfig
from .demonstrator import ScriptedOperator, TrialPlan, plan_trial
from .robot import joint_limits
from .sim import BilateralSim, saturation_fraction, saturation_warnings
from .whiteboard import CONTACT_THRESHOLD, INK_EVERY, SCENE, BoardContact, initial_pose


@dataclass
class Episode:
    """One trial. Arrays are (T, 2, 5): time, arm (0 leader, 1 follower), joint; unless noted."""

    plan: TrialPlan  # directives, seed, the operator's drawn parameters and schedule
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
    def labels(self) -> tuple[float, float]:
        """(y_temp, y_phys)."""
        return self.plan.y_temp, self.plan.y_phys

    @property
    def seed(self) -> int:
        return self.plan.seed

    @property
    def stroke_times(self) -> np.ndarray:
        """The operator's stroke boundaries (4,) s (ground truth; metrics detect their own)."""
        return self.plan.stroke_times

    @property
    def dt(self) -> float:
        return self.config.dt

    def state(self, arm: int) -> np.ndarray:
        """One arm's recorded state (T, 15): angle, velocity, torque of Joint1..Joint5."""
        return np.concatenate([self.theta[:, arm], self.velocity[:, arm], self.tau[:, arm]], axis=1)

    @property
    def leader_state(self) -> np.ndarray:  # (T, 15)
        return self.state(0)

    @property
    def follower_state(self) -> np.ndarray:  # (T, 15)
        return self.state(1)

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
        return np.array([self.in_contact[self.window(lo, hi)].mean() for lo, hi in
                         itertools.pairwise(b)])  # fmt: skip

    def saturation_fraction(self) -> float:
        """Share of ticks on which any joint's command sat at the torque limit."""
        return float(saturation_fraction(self.tau_ref, self.config.torque_limit))

    @property
    def warnings(self) -> list[str]:
        """What in this trial should not be trusted (a command saturated on most ticks)."""
        return saturation_warnings(self.tau_ref, self.config)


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
    board = BoardContact(sim)
    ink = board.ink
    operator = ScriptedOperator(plans, sim.config.dt)
    n_ticks = operator.n_ticks
    force = np.zeros((n_ticks, len(plans), 3))
    wiped = np.zeros((n_ticks, len(plans)))
    ink_frames: list[np.ndarray] = []

    def probe(sim: BilateralSim, k: int) -> None:
        board.update(sim, k)
        force[k] = board.force_on_board
        wiped[k] = ink.fraction_wiped if k % INK_EVERY == 0 else wiped[k - 1]

    def frame(sim: BilateralSim, i: int) -> None:
        ink_frames.append(ink.remaining.copy())

    rec = sim.run(
        n_ticks * sim.config.dt, operator, fps=fps, progress=progress, on_tick=probe,
        on_frame=frame, desc=f"{len(plans)} trial{'s' * (len(plans) > 1)}",
    )  # fmt: skip
    inks = np.asarray(ink_frames, dtype=bool).reshape(len(ink_frames), len(plans), len(ink.dots))
    episodes = []
    for e, plan in enumerate(plans):
        n = int(round(plan.duration / sim.config.dt))
        nf = int(np.searchsorted(rec.frame_time, plan.duration))
        episodes.append(
            Episode(
                plan=plan,
                time=rec.time[:n].copy(),
                theta=rec.theta[:n, e].copy(),
                velocity=rec.velocity[:n, e].copy(),
                tau=rec.tau[:n, e].copy(),
                tau_ref=rec.tau_ref[:n, e].copy(),
                theta_true=rec.theta_true[:n, e].copy(),
                hand=rec.hand[:n, e].copy(),
                contact_force=force[:n, e].copy(),
                wiped=wiped[:n, e].copy(),
                frames=rec.frames[:nf, e].copy(),
                frame_time=rec.frame_time[:nf].copy(),
                ink_frames=inks[:nf, e].copy(),
                ink_dots=ink.dots,
                config=sim.config,
            )
        )
    return episodes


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
    from .robot import ArmIndex, load_model

    model = load_model(SCENE)
    lim = joint_limits(model, ArmIndex.of(model))  # (2, 5, 2)
    q = episode.theta_true
    near = (q <= lim[..., 0] + margin) | (q >= lim[..., 1] - margin)
    return float(np.mean(np.any(near, axis=(1, 2))))


#: The paper's directive levels: slow / moderate / fast and weak / moderate / strong.
LEVELS = (0.0, 0.5, 1.0)


def grid_trials(
    seeds: Sequence[int] = (0,), levels: Sequence[float] = LEVELS
) -> list[tuple[float, float, int]]:
    """Every (y_temp, y_phys) pair of ``levels`` with every seed, speed-major order."""
    return [(yt, yp, int(s)) for yt in levels for yp in levels for s in seeds]


def run_grid(
    seeds: Sequence[int] = (0,),
    levels: Sequence[float] = LEVELS,
    fps: float = 30.0,
    progress: bool = False,
    config: BilateralConfig | None = None,
) -> list[Episode]:
    """All conditions x seeds, in :func:`grid_trials` order; one batch per speed level (trials in
    a batch last about as long, so little is simulated past a trial's end)."""
    trials = grid_trials(seeds, levels)
    episodes: list[Episode] = []
    for yt in levels:
        batch = [t for t in trials if t[0] == yt]
        episodes += run_episodes(batch, config=config, fps=fps, progress=progress)
    return episodes
