"""Throughput of the simulator, controller, training and rollouts, measured in one run
(``bimode-edu bench``).

``episode_real_time_factor`` is simulated seconds per wall second of one whole wiping trial
(moderate speed and force, about 14 s simulated), everything included. ``collect_45_wall_s`` is
the wall time of one whole ``collect`` of the 45 demonstrations (process pool over the cores,
files written), measured once. ``train_samples_per_s``, ``infer_ms_batch1`` and
``infer_ms_batch45`` are the cpu-preset policy's training throughput (one process, one thread)
and one inference pass; ``train_step_ms_1_thread`` and ``train_step_ms_2_threads`` one training
step with one and two intra-op threads, and ``pool_train_samples_per_s`` the aggregate training
throughput of one one-thread job per core in the worker pool (what ``reproduce`` runs).
``evaluate_one_wall_s`` is one whole evaluation of a checkpoint (45 rollouts, one thread).
``rollout_1_wall_s`` is one 6 s closed-loop rollout (what a slider move costs) and
``rollout_45_wall_s`` 45 rollouts of the slowest condition side by side.

Each measurement is the median of ``repeats`` timed runs after one warm-up. All start from the same
pose (the free-motion pose of ``teleop``) so raw and controlled physics do comparable work.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from .. import __version__
from ..control.sim import BilateralSim
from ..control.teleop import FREE_PITCH, FREE_TIP, free_motion, pose_for_tip
from ..data.collect import ensure_dataset
from ..data.dataset import export_lerobot, load_dataset
from ..runtime import presets
from ..task.episode import run_episode


def _median_rate(work: Callable[[], float], repeats: int) -> float:
    """Median over ``repeats`` of units/s, where ``work()`` returns the units it did."""
    work()  # warm-up: caches, lazy allocations
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        units = work()
        rates.append(units / (time.perf_counter() - start))
    return float(np.median(rates))


def run_benchmarks(
    steps: int = 4000,
    repeats: int = 5,
    n_batched: int = 45,
    with_rollouts: bool = True,
    with_export: bool = True,
    with_collect: bool = True,
) -> dict[str, object]:
    """Every measurement, in one dict; ``steps`` ticks per timed run (1 ms each).
    ``with_rollouts`` needs the cpu-preset Bi-MoDe policy: loaded from the cache, or trained
    first (minutes); ``with_export`` the 45 demonstrations (cached, or collected first);
    ``with_collect`` times one whole collection of the 45 (a minute or two)."""
    if steps < 10 or repeats < 1 or n_batched < 1:
        raise ValueError(
            f"steps={steps}, repeats={repeats}, n_batched={n_batched}: "
            "expected steps >= 10, repeats >= 1, n_batched >= 1"
        )
    sim = _simulation_rates(steps, repeats, n_batched, with_collect)
    # The pool's measurement runs for steps / 200 s (20 s at the default 4000 steps).
    policy = {**_policy_timings(repeats), **_pool_throughput(max(2.0, steps / 200))}
    rollouts = {}
    if with_rollouts:
        from ..learning.model import PolicyConfig
        from ..learning.policy import TrainedPolicy
        from ..learning.train import ensure_policy

        cpu_policy = TrainedPolicy(ensure_policy(PolicyConfig.named("bimode", "cpu")))
        rollouts = {**rollout_timings(cpu_policy), **evaluation_timing(cpu_policy)}
    export = export_timings() if with_export else {}
    return {
        **sim,
        **policy,
        **rollouts,
        **export,
        "steps_per_run": steps,
        "repeats": repeats,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "bimode_edu": __version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def _simulation_rates(
    steps: int, repeats: int, n_batched: int, with_collect: bool = True
) -> dict[str, float]:
    """Physics alone, with the controller, batched, a teleoperation run, a wiping trial and the
    whole collection (see the module docstring)."""
    q0 = pose_for_tip(FREE_TIP, FREE_PITCH)
    pose = np.stack([q0, q0])
    single = BilateralSim(n_envs=1)
    model, data = single.model, single.datas[0]

    def raw() -> float:
        single.reset(pose)
        data.ctrl[single.index.actuator.ravel()] = single.controller.tau_ref[0].ravel()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        return steps

    def controlled() -> float:
        single.reset(pose)
        for _ in range(steps):
            single.step()
        return steps

    batched = BilateralSim(n_envs=n_batched)

    def batch() -> float:
        batched.reset(pose)
        for _ in range(steps // 4):
            batched.step()
        return n_batched * (steps // 4)

    duration = max(steps * single.config.dt, 1.0)  # the experiment needs its first second

    def teleop_run() -> float:
        free_motion(duration=duration)
        return duration

    def episode() -> float:
        # One moderate/moderate wiping trial: operator, controller, contact, friction and ink.
        return run_episode(0.5, 0.5, seed=0).time[-1] + single.config.dt

    def collect_all() -> float:
        import tempfile

        from ..data.collect import collect

        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            n = presets.DEMOS_PER_CONDITION["cpu"]
            collect(tmp, demos_per_condition=n, seed=0, progress=False)
            return time.perf_counter() - start

    raw_rate = _median_rate(raw, repeats)
    ctrl_rate = _median_rate(controlled, repeats)
    return {
        "sim_steps_per_s_raw": raw_rate,
        "sim_steps_per_s_controlled": ctrl_rate,
        "controller_overhead_ratio": ctrl_rate / raw_rate,
        "real_time_factor": _median_rate(teleop_run, repeats),
        "batched_env_steps_per_s": _median_rate(batch, repeats),
        "batched_n_envs": n_batched,
        "episode_real_time_factor": _median_rate(episode, repeats),
        **({"collect_45_wall_s": collect_all()} if with_collect else {}),
    }


def _training_step(steps: int = 5):
    """(step function, samples per call) of the cpu-preset policy on a random batch of its shape."""
    import torch

    from ..learning.model import BiModePolicy, PolicyConfig, losses
    from ..learning.train import make_optimizer

    torch.manual_seed(0)
    config = PolicyConfig.named("bimode", "cpu")
    model = BiModePolicy(config)
    optim = make_optimizer(model)
    b = config.batch_size
    batch = {
        "state": torch.randn(b, 15),
        "actions": torch.randn(b, config.chunk, 15),
        "pad": torch.zeros(b, config.chunk, dtype=torch.bool),
        "labels": torch.rand(b, 2),
    }

    def step() -> float:
        for _ in range(steps):
            optim.zero_grad(set_to_none=True)
            losses(model, batch)["loss"].backward()
            optim.step()
        return steps * b

    return model, step, b


def _steps_job(seconds: float, report=None) -> dict[str, float]:
    """Worker of :func:`_pool_throughput`: cpu-preset training steps for ``seconds``."""
    _, step, _ = _training_step()
    step()  # warm-up
    samples, start = 0.0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        samples += step()
    return {"samples": samples, "wall_s": time.perf_counter() - start}


def _pool_throughput(seconds: float = 20.0) -> dict[str, float]:
    """Aggregate cpu-preset training samples/s of one job per core in the worker pool, each with
    the canonical one thread: what ``reproduce``'s train stage runs at."""
    from ..runtime.pool import Job, default_workers, run_jobs

    workers = default_workers(os.cpu_count() or 1)
    jobs = [Job(f"steps {i}", _steps_job, (seconds,)) for i in range(workers)]
    results = run_jobs(jobs, workers)
    rate = sum(r["samples"] / r["wall_s"] for r in results.values())
    return {"pool_train_samples_per_s": rate, "pool_workers": workers}


def _policy_timings(repeats: int) -> dict[str, float]:
    """cpu-preset policy: one training step (ms) with one intra-op thread (the canonical count of
    every training, :mod:`~bimode_edu.runtime.pool`) and with two, the training samples per second
    of one process with one thread, and one inference forward pass (ms) for 1 and 45 environments
    (median of ``repeats`` x 20 calls)."""
    import torch

    from ..learning.model import PolicyConfig
    from ..runtime.pool import torch_threads

    model, step, b = _training_step()
    out = {}
    for threads in (1, 2):
        with torch_threads(threads):
            rate = _median_rate(step, repeats)
        out[f"train_step_ms_{threads}_thread{'s' * (threads > 1)}"] = 1e3 * b / rate
        if threads == 1:
            out["train_samples_per_s"] = rate
    config = PolicyConfig.named("bimode", "cpu")
    model.eval()
    for n in (1, 45):
        state, z = torch.randn(n, 15), torch.randn(n, config.latent_c)

        def infer(state=state, z=z) -> float:
            for _ in range(20):
                model.act(state, z)
            return 20

        out[f"infer_ms_batch{n}"] = 1e3 / _median_rate(infer, repeats)
    return out


def rollout_timings(policy=None) -> dict[str, float]:
    """Closed loop with the cached cpu-preset Bi-MoDe policy: one 6 s rollout as the slider runs
    it (15 fps of animation frames), and 45 rollouts of the slowest condition side by side, each
    until its three strokes are done or its time limit (wall seconds, one timed run each).
    ``policy``: a checkpoint path or TrainedPolicy instead of the cached cpu-preset one."""
    from ..evaluation.rollout import run_rollout, run_rollouts
    from ..learning.model import PolicyConfig
    from ..learning.policy import TrainedPolicy
    from ..learning.train import ensure_policy

    if policy is None:
        policy = ensure_policy(PolicyConfig.named("bimode", "cpu"))
    policy = policy if isinstance(policy, TrainedPolicy) else TrainedPolicy(policy)
    run_rollout(policy, 0.5, 0.5, seed=0, duration=0.5, fps=0)  # warm-up
    start = time.perf_counter()
    run_rollout(policy, 0.5, 0.5, seed=0, duration=6.0, fps=15)
    one = time.perf_counter() - start
    start = time.perf_counter()
    batch = run_rollouts(policy, [(0.0, 0.5, s) for s in range(45)], fps=0)
    out = {
        "rollout_1_wall_s": one,
        "rollout_45_wall_s": time.perf_counter() - start,
        "rollout_45_simulated_s": float(max(r.time[-1] for r in batch)),
    }
    return out


def evaluation_timing(policy) -> dict[str, float]:
    """One whole evaluation (9 conditions x 5 rollouts, batched by speed, and the teacher-forced
    checks) of ``policy`` with one torch thread, as a worker of ``reproduce`` runs it."""
    from ..evaluation.protocol import evaluate_policy, find_dataset
    from ..runtime.pool import torch_threads

    dataset = find_dataset(policy.checkpoint, policy.path)
    start = time.perf_counter()
    with torch_threads():
        evaluate_policy(policy.path, dataset)
    return {"evaluate_one_wall_s": time.perf_counter() - start}


def export_timings() -> dict[str, float]:
    """Seconds to export the 45 demonstrations as a LeRobotDataset v3.0 (at the policy's 100 Hz,
    through the training filters, and the 1 kHz recording) and to read the 100 Hz one back,
    with its size (MB). The dataset is loaded once, before the clocks start."""
    demos = load_dataset(ensure_dataset(presets.DEMOS_PER_CONDITION["cpu"], progress=False))
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (100, 1000):
            start = time.perf_counter()
            folder = export_lerobot(Path(tmp) / f"wipe-{rate}", demos, rate)
            out[f"lerobot_export_{rate}hz_s"] = time.perf_counter() - start
            size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
            out[f"lerobot_export_{rate}hz_mb"] = size / 1e6
        start = time.perf_counter()
        load_dataset(Path(tmp) / "wipe-100")
        out["lerobot_import_100hz_s"] = time.perf_counter() - start
    return out
