"""Closed-loop rollouts: the trained policy takes the leader's place and drives the follower.

Every 10 ms (the policy's 100 Hz) the policy reads the follower's state as the dataset records it
(encoder angle, observer velocity, RFOB torque, (15,)), averaged over the last 10 ms exactly as
the training inputs are (:func:`~bimode_edu.data.dataset.period_mean`), and predicts a chunk of the
leader's next k states (k, 15). At 1 kHz the follower's bilateral law
(:class:`~bimode_edu.control.bilateral.FollowerController`) tracks the predicted leader angle and
velocity and applies the force channel with the predicted leader torque, each interpolated
linearly between the 100 Hz samples (paper, "Inference"). The leader arm in the scene
becomes a puppet that shows the prediction.

Two ways to turn chunks into a reference (``execution``):

* ``"ensemble"`` (ACT's temporal ensembling): query every step; the reference for a step is the
  weighted mean of every chunk that predicted it, weights exp(-m i) with i = 0 for the oldest.
  ACT uses m = 0.01 (older chunks weigh more); m < 0 weighs the newer ones more.
* ``"chunk"``: query every k steps and play each chunk out open loop.

The default was chosen by measurement with the cpu-preset Bi-MoDe policy (training seed 0) on
the 9 conditions x rollout seeds 100-104, which the evaluation (seeds 0-4) never uses: by task
success, then by the mean of the two MDEs. Plain chunks completed 45/45 (MDE 0.047 temporal,
0.046 physical); ACT's ensembling with m = 0.01 45/45 (0.068, 0.083), m = 0 40/45 and m = -0.05
40/45, the failures all slow strokes that stalled at an end (README, "Closed-loop rollouts";
``bimode-edu rollout --grid --first-seed 100``).

A directive in [0, 1] on each axis maps to the latent command z_c by piecewise-linear
interpolation between the checkpoint's per-level medians, so levels never demonstrated can be
asked for. A rollout stops once three strokes are complete (plus the demonstrations' final hold),
or at its time limit: by default 1.5 x the longest training demonstration.
"""

from __future__ import annotations

import itertools
import math
import os
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..control.bilateral import BilateralConfig, FollowerController
from ..control.robot import N_JOINTS
from ..control.sim import BilateralSim
from ..data.dataset import ticks_per_step
from ..learning.policy import TrainedPolicy
from ..runtime.pool import torch_threads
from ..task.demonstrator import HOLD, draw_operator, start_pose
from ..task.directives import (
    LEVELS,
    N_STROKES,
    check_directive,
    grid_trials,
    speed_batches,
)
from ..task.episode import Episode, TaskProbe, TrialRecord, split_batch
from ..task.metrics import detect_strokes, summarise_levels
from ..task.record import FOLLOWER, JOINT1
from ..task.whiteboard import SCENE, STROKE_AMPLITUDE, initial_pose

EXECUTIONS = ("ensemble", "chunk")
#: Chosen by measurement on rollout seeds the evaluation does not use (module docstring).
DEFAULT_EXECUTION = "chunk"
#: Temporal-ensembling rate m (per policy step) of ``execution="ensemble"``: weights exp(-m i),
#: i = 0 for the oldest chunk; ACT's 0.01 favours old predictions.
ENSEMBLE_M = 0.01
#: Time limit of a rollout, as a multiple of the longest training demonstration.
TIME_LIMIT_FACTOR = 1.5
#: The cleaner is kept on the board if the pad touches it for this share of the sweeping.
CONTACT_SHARE = 0.9
#: A stroke goes from one end to the other and back: Joint1 swings at least this share of the
#: demonstrations' nominal 2 x STROKE_AMPLITUDE (0.9 rad).
MIN_SWING_FRACTION = 0.8


class ChunkExecutor:
    """Turns the policy's chunks into one leader reference per 100 Hz step, for B rollouts.

    Step n's chunk predicts steps n+1..n+k. ``"ensemble"``: every step's chunk is added to a ring
    of future steps with weight exp(-m (k-1-i)) for its entry i (the same, up to a factor that
    cancels, as ACT's exp(-m age rank) with the oldest chunk weighted 1). ``"chunk"``: a query
    every k steps, played out in full.

    ``ensemble`` (``"ensemble"`` only; None: the ring above): a function ``(predictions (n, 15),
    m) -> (15,)`` that makes each step's reference from the n predictions earlier chunks made
    for it, oldest first (exercise 6.1's ``ensemble_step``), called once per rollout and step;
    the closed-loop exercise 6.4 drives a rollout with a student's.
    """

    def __init__(
        self,
        n: int,
        k: int,
        execution: str = DEFAULT_EXECUTION,
        m: float = ENSEMBLE_M,
        ensemble: Callable | None = None,
    ) -> None:
        if execution not in EXECUTIONS:
            raise ValueError(f"execution = {execution!r}: expected one of {EXECUTIONS}")
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not np.isfinite(m):
            raise ValueError(f"ensemble m = {m!r}: expected a finite number")
        if ensemble is not None and execution != "ensemble":
            raise ValueError(f"an ensemble function is for execution 'ensemble', not {execution!r}")
        self.k, self.execution, self.m = k, execution, m
        self._ensemble = ensemble
        self._predictions: dict[int, list[np.ndarray]] = {}  # step -> [(B, 15)], oldest first
        self._num = np.zeros((n, k + 1, 15))  # ring over future steps
        self._den = np.zeros(k + 1)
        # (k,) entry i's weight; math.exp, not np.exp, whose SIMD loop rounds per CPU
        self._w = np.array([math.exp(-m * (k - 1 - i)) for i in range(k)])

    def wants_query(self, step: int) -> bool:
        return self.execution == "ensemble" or step % self.k == 0

    def add(self, step: int, chunk: np.ndarray) -> None:
        """Chunk (B, k, 15) predicted at ``step`` for steps step+1..step+k."""
        if self._ensemble is not None:
            for i in range(self.k):
                self._predictions.setdefault(step + 1 + i, []).append(chunk[:, i].copy())
            return
        slots = (step + 1 + np.arange(self.k)) % (self.k + 1)
        if self.execution == "chunk":
            self._num[:, slots] = chunk
            self._den[slots] = 1.0
        else:
            self._num[:, slots] += self._w[None, :, None] * chunk
            self._den[slots] += self._w

    def target(self, step: int) -> np.ndarray:
        """(B, 15) reference for ``step``; its slot is freed for step + k + 1."""
        if self._ensemble is not None:
            predicted = self._predictions.pop(step, None)
            if not predicted:
                raise RuntimeError(f"no chunk predicted step {step}")
            stacked = np.stack(predicted, axis=1)  # (B, n, 15), oldest first
            return np.stack([np.asarray(self._ensemble(p, self.m), dtype=float) for p in stacked])
        slot = step % (self.k + 1)
        if self._den[slot] <= 0:
            raise RuntimeError(f"no chunk predicted step {step}")
        out = self._num[:, slot] / self._den[slot]
        self._num[:, slot] = 0.0
        self._den[slot] = 0.0
        return out


@dataclass(kw_only=True)
class Rollout(TrialRecord):
    """One closed-loop trial. As a demonstration's record, with the leader slot (arm 0) holding
    the policy's reference (what the follower's law used) and ``hand`` zero; it started from the
    pose of the seed's demonstrations (:func:`~bimode_edu.task.demonstrator.start_pose`)."""

    y_temp: float  # the directives asked for
    y_phys: float
    seed: int  # set the start pose
    z_c: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (S,) latent command
    execution: str = DEFAULT_EXECUTION
    time_limit: float = 0.0  # s
    stopped_early: bool = False  # True: three strokes done before the time limit
    safety_stop: float | None = None  # s: when the follower left the physical range, if it did
    wall_s: float = 0.0  # s, the batch's wall time

    @property
    def first_strokes(self):
        """The first three strokes the detector finds in the follower's Joint1."""
        return self.strokes(n_max=N_STROKES)

    @property
    def stroke_swings(self) -> np.ndarray:
        """(n,) rad: Joint1's range within each detected stroke (end to end is 2 x amplitude)."""
        b, j1 = self.first_strokes.boundaries, self.joint1
        return np.array([np.ptp(j1[self.window(lo, hi)]) for lo, hi in itertools.pairwise(b)])

    @property
    def sweep_contact(self) -> float:
        """Share of the time from the first stroke's departure to the last one's return (midline
        crossings) with the pad on the board; NaN before three strokes."""
        s = self.first_strokes
        if s.count < N_STROKES:
            return float("nan")
        return float(self.in_contact[self.window(s.up[0], s.down[N_STROKES - 1])].mean())

    @property
    def success(self) -> bool:
        """The paper's criterion, made measurable: three wiping strokes completed within the time
        limit, each from one end to the other and back (a Joint1 swing of at least
        :data:`MIN_SWING_FRACTION` of the demonstrated 2 x amplitude), with the cleaner kept on the
        board (touching it for :data:`CONTACT_SHARE` of the sweeping), and no safety stop."""
        if self.safety_stop is not None or self.first_strokes.count < N_STROKES:
            return False
        full = (self.stroke_swings >= MIN_SWING_FRACTION * 2 * STROKE_AMPLITUDE).all()
        return bool(full and self.sweep_contact >= CONTACT_SHARE)


def _done(t: np.ndarray, joint1: np.ndarray) -> bool:
    """Three strokes are complete and the final hold has been recorded after the last."""
    strokes = detect_strokes(t, joint1, n_max=N_STROKES)
    return strokes.count >= N_STROKES and t[-1] >= strokes.boundaries[-1] + HOLD


class PolicyLeader:
    """The policy as the leader of B followers: a reference every tick, a query every step.

    At tick 10 n + j the reference runs linearly from step n's target to step n+1's; after the
    tick that opens step n the follower's recorded state is fed to the policy, whose chunk gives
    (through the :class:`ChunkExecutor`) step n+1's target.
    """

    def __init__(
        self,
        policy: TrainedPolicy,
        z_c: np.ndarray,
        start: np.ndarray,
        per_step: int,
        execution: str = DEFAULT_EXECUTION,
        m: float = ENSEMBLE_M,
        zu_draws: np.random.Generator | None = None,
        ensemble: Callable | None = None,
    ) -> None:
        self.policy, self.z_c, self.per_step = policy, z_c, per_step
        self.executor = ChunkExecutor(len(z_c), policy.chunk, execution, m, ensemble)
        # z_u at inference: 0 (the paper's), or a new draw from the prior N(0, I) at every query
        self.zu_draws = zu_draws
        self.current = start.copy()  # (B, 15) the leader starts where the follower rests
        self.next = start.copy()

    def reference(self, tick: int) -> np.ndarray:
        step, j = divmod(tick, self.per_step)
        if j == 0 and step > 0:
            self.current = self.next  # the reference has reached this step's target
        return self.current + (j / self.per_step) * (self.next - self.current)

    def observe(self, tick: int, state: np.ndarray) -> None:
        """The follower's state (B, 15) after ``tick``; the policy's input at step n is the mean
        of the last control period, ticks 10 n - 9 .. 10 n (as :func:`~bimode_edu.data.dataset.
        period_mean` computes it for training; the first tick is held before the start)."""
        if tick == 0:
            self._period = np.repeat(state[:, None], self.per_step, axis=1)  # (B, 10, 15)
        self._period[:, tick % self.per_step] = state
        step, j = divmod(tick, self.per_step)
        if j:
            return
        if self.executor.wants_query(step):
            z_u = None
            if self.zu_draws is not None:
                z_u = self.zu_draws.standard_normal((len(self.z_c), self.policy.config.latent_u))
            state = self._period.mean(axis=1)
            self.executor.add(step, self.policy.predict(state, self.z_c, z_u))
        self.next = self.executor.target(step + 1)


class RecordedLeader:
    """Recorded leader channels (T, B, 15) at 1 kHz, replayed tick by tick (held at the end)."""

    def __init__(self, leader: np.ndarray) -> None:
        self.leader = np.asarray(leader, dtype=float)

    def reference(self, tick: int) -> np.ndarray:
        return self.leader[min(tick, len(self.leader) - 1)]

    def observe(self, tick: int, state: np.ndarray) -> None:
        pass


def _follower_state(ctrl: FollowerController, out: np.ndarray) -> np.ndarray:
    """The followers' recorded state (B, 15) into ``out``: angle, observer velocity, RFOB."""
    j1, j2 = N_JOINTS, 2 * N_JOINTS
    out[:, :j1], out[:, j1:j2] = ctrl.theta[:, 1], ctrl.velocity[:, 1]
    out[:, j2:] = ctrl.tau_reac[:, 1]
    return out


class _FollowerLoop:
    """What a closed loop adds to :meth:`BilateralSim.run`: each tick (:meth:`drive`) the leader
    source's reference goes into the follower law and onto the leader arm (a puppet showing
    it); after each tick (:meth:`on_tick`) the task probe samples, the source sees the
    follower's state, and every 0.5 s finished trials stop (``stop_when_done``)."""

    def __init__(
        self,
        sim: BilateralSim,
        leader,
        probe: TaskProbe,
        state: np.ndarray,
        n_ticks: int,
        stop_when_done: bool,
    ) -> None:
        self.sim, self.leader, self.probe, self.state = sim, leader, probe, state
        self.ctrl: FollowerController = sim.controller  # type: ignore[assignment]
        self.stop_when_done = stop_when_done
        self.end = np.full(sim.n_envs, n_ticks)  # tick at which each trial stopped
        self.joint1 = np.empty((n_ticks, sim.n_envs))  # follower Joint1 (rad): strokes' input
        self._puppet = sim.index.qpos[0], sim.index.dof[0]
        self._check_every = int(round(0.5 / sim.config.dt))

    def drive(self, sim: BilateralSim, k: int) -> None:
        ref, ctrl = self.leader.reference(k), self.ctrl  # (B, 15)
        ctrl.leader_theta[...] = ref[:, :N_JOINTS]
        ctrl.leader_velocity[...] = ref[:, N_JOINTS : 2 * N_JOINTS]
        ctrl.leader_torque[...] = ref[:, 2 * N_JOINTS :]
        q, dof = self._puppet
        for e, data in enumerate(sim.datas):
            data.qpos[q] = ref[e, :N_JOINTS]
            data.qvel[dof] = 0.0

    def on_tick(self, sim: BilateralSim, k: int) -> bool:
        self.probe.on_tick(sim, k)
        self.leader.observe(k, _follower_state(self.ctrl, self.state))
        self.joint1[k] = self.ctrl.theta[:, FOLLOWER, JOINT1]
        if not self.stop_when_done or (k + 1) % self._check_every:
            return False
        t = np.arange(k + 1) * sim.config.dt
        for e in np.nonzero(sim.active)[0]:
            if _done(t, self.joint1[: k + 1, e]):
                sim.active[e] = False
                self.end[e] = k + 1
        return not sim.active.any()


def _closed_loop(
    starts,
    make_leader,
    limit: float,
    stop_when_done: bool,
    fps: float,
    config: BilateralConfig | None,
    progress: bool,
    desc: str,
    check=None,
) -> list[dict]:
    """Run followers from ``starts`` (B, 2, 5) rad under a leader source
    ``make_leader(start state (B, 15), ticks per policy step)``; one dict of :class:`Rollout`
    fields per trial. ``check(model, start state)`` may refuse the scene first."""
    sim = BilateralSim(
        n_envs=len(starts),
        config=config,
        scene=SCENE,
        controller=FollowerController,
        safety_stop=True,
    )
    sim.reset(np.stack(starts))
    state = _follower_state(sim.controller, np.empty((len(starts), 3 * N_JOINTS)))
    if check is not None:
        check(sim.model, state)
    dt = sim.config.dt
    n_ticks = int(round(limit / dt))
    probe = TaskProbe(sim, n_ticks)
    leader = make_leader(state.copy(), ticks_per_step(dt))
    loop = _FollowerLoop(sim, leader, probe, state, n_ticks, stop_when_done)
    rec = sim.run(
        limit,
        loop.drive,
        fps=fps,
        progress=progress,
        on_tick=loop.on_tick,
        on_frame=probe.on_frame,
        desc=desc,
        warn=False,
    )
    stopped = sim.stopped_at >= 0
    end = np.minimum(np.where(stopped, sim.stopped_at + 1, loop.end), len(rec.time))
    out = split_batch(rec, probe, end, end * dt)
    for e, part in enumerate(out):
        part["safety_stop"] = float(sim.stopped_at[e] * dt) if stopped[e] else None
        part["stopped_early"] = bool(end[e] < n_ticks and not stopped[e])
    return out


def _run_limit(policy: TrainedPolicy, duration: float | None, time_limit: float | None) -> float:
    """Seconds a batch of rollouts may run: ``duration``, else ``time_limit``, else
    :data:`TIME_LIMIT_FACTOR` x the policy's longest training demonstration."""
    for name, value in (("duration", duration), ("time_limit", time_limit)):
        if value is not None and (isinstance(value, bool) or not np.isfinite(value) or value <= 0):
            raise ValueError(f"{name} = {value!r} s: expected a positive number of seconds")
    if duration is not None:
        return float(duration)
    if time_limit is not None:
        return float(time_limit)
    if policy.longest_demonstration_s:
        return TIME_LIMIT_FACTOR * float(policy.longest_demonstration_s)
    raise ValueError(f"{policy.path}: no longest_demonstration_s recorded; pass time_limit")


def _checked(trial: Sequence) -> tuple[float, float, int]:
    """A rollout's (y_temp, y_phys, seed), each checked (a bad one raises, naming it)."""
    if len(trial) != 3:
        raise ValueError(f"trial {tuple(trial)!r}: expected (y_temp, y_phys, seed)")
    y_temp, y_phys, seed = trial
    draw_operator(seed)  # checks the seed
    return check_directive("y_temp", y_temp), check_directive("y_phys", y_phys), int(seed)


def run_rollouts(
    policy: TrainedPolicy | str | os.PathLike,
    trials: Sequence[tuple[float, float, int]],
    execution: str = DEFAULT_EXECUTION,
    ensemble_m: float = ENSEMBLE_M,
    time_limit: float | None = None,
    duration: float | None = None,
    fps: float = 30.0,
    config: BilateralConfig | None = None,
    progress: bool = False,
    zu: str = "zero",
    ensemble: Callable | None = None,
) -> list[Rollout]:
    """Rollouts side by side, one batched policy forward per 10 ms; each trial is
    (y_temp, y_phys, seed) with directives in [0, 1]. ``zu``: z_u at inference, "zero" (the
    paper's: the prior's mean) or "prior" (a draw from N(0, I) at every query, seeded by the
    trials' seeds: the train/inference mismatch the paper's Factor B is about).

    A rollout ends once it has completed three strokes and the final hold, or at ``time_limit``
    (s; default 1.5 x the longest training demonstration). ``duration`` (s) instead runs every
    rollout exactly that long. Deterministic for a given batch; a trial run in another batch
    may differ in the last bits of the policy's arithmetic. ``ensemble``: the function that
    ensembles each step's predictions (``execution="ensemble"``; see :class:`ChunkExecutor`).
    """
    policy = policy if isinstance(policy, TrainedPolicy) else TrainedPolicy(policy)
    if not trials:
        raise ValueError("trials is empty: expected at least one (y_temp, y_phys, seed)")
    trials = [_checked(t) for t in trials]  # each directive checked once, here
    z_c = np.stack([policy.command(yt, yp) for yt, yp, _ in trials])  # (B, S)
    ChunkExecutor(1, policy.chunk, execution, ensemble_m, ensemble)  # bad options fail first
    limit = _run_limit(policy, duration, time_limit)

    if zu not in ("zero", "prior"):
        raise ValueError(f"zu = {zu!r}: expected 'zero' or 'prior'")
    draws = None
    if zu == "prior":
        draws = np.random.default_rng([0x20_75, *(int(s) for _, _, s in trials)])

    def make_leader(start, per_step):
        return PolicyLeader(policy, z_c, start, per_step, execution, ensemble_m, draws, ensemble)

    started = _time.perf_counter()
    # One intra-op thread, as in the evaluation's workers: a forward pass every 10 ms is too small
    # to share, and a second thread waiting for a busy core slows a rollout many times over on a
    # loaded machine (engineering notes).
    with torch_threads():
        parts = _closed_loop(
            [start_pose(seed) for _, _, seed in trials],
            make_leader,
            limit,
            duration is None,
            fps,
            config,
            progress,
            f"{len(trials)} rollout{'s' * (len(trials) > 1)}",
            check=policy.check_scene,
        )
    wall = _time.perf_counter() - started
    out = []
    for e, ((y_temp, y_phys, seed), part) in enumerate(zip(trials, parts, strict=True)):
        r = Rollout(
            **part,
            y_temp=y_temp,
            y_phys=y_phys,
            seed=seed,
            z_c=z_c[e].copy(),
            execution=execution,
            time_limit=limit,
            wall_s=wall,
        )
        out.append(r)
    return out


def replay_leader(episode: Episode, fps: float = 0.0) -> Episode:
    """Re-run a demonstration's follower with its recorded leader channels as the reference.

    The follower's law uses nothing of the leader but these channels, so this reproduces the
    demonstration's follower (a check that :class:`FollowerController` is the follower's half of
    the four-channel law, and that a policy predicting them exactly would succeed)."""
    leader = episode.leader[:, None]  # (T, 1, 15)
    start = initial_pose(-episode.plan.amplitude)
    parts = _closed_loop(
        [start],
        lambda start, per_step: RecordedLeader(leader),
        len(episode.time) * episode.dt,
        False,
        fps,
        episode.config,
        False,
        "replay",
    )
    part = parts[0]
    if part.pop("safety_stop") is not None:
        raise RuntimeError("the replayed follower left the physical range")
    part.pop("stopped_early")
    return Episode(plan=episode.plan, **part)


def run_rollout(
    policy: TrainedPolicy | str | os.PathLike,
    y_temp: float,
    y_phys: float,
    seed: int = 0,
    **kwargs,
) -> Rollout:
    """One rollout at directives (``y_temp``, ``y_phys``); keywords as :func:`run_rollouts`."""
    return run_rollouts(policy, [(y_temp, y_phys, seed)], **kwargs)[0]


def rollout_grid(
    policy: TrainedPolicy | str | os.PathLike,
    seeds: Sequence[int] = range(5),
    levels: Sequence[float] = LEVELS,
    progress: bool = False,
    **kwargs,
) -> list[Rollout]:
    """Every (y_temp, y_phys) of ``levels`` x ``seeds``, speed-major, one batch per speed level
    (:func:`~bimode_edu.task.directives.speed_batches`)."""
    policy = policy if isinstance(policy, TrainedPolicy) else TrainedPolicy(policy)
    out: list[Rollout] = []
    for batch in speed_batches(grid_trials(seeds, levels)):
        out += run_rollouts(policy, batch, progress=progress, **kwargs)
    return out


def summarise_rollouts(rollouts: Sequence[Rollout]) -> dict:
    """TSR and per-level features (mean, std, n), grouped as the demonstrations are."""
    rows = [
        {"y_temp": r.y_temp, "y_phys": r.y_phys, "seed": r.seed, **r.features} for r in rollouts
    ]
    return {
        "tsr": float(np.mean([r.success for r in rollouts])),
        "n": len(rollouts),
        "levels": summarise_levels(rows),
        "rows": rows,
    }
