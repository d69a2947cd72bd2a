"""Training a policy on the demonstrations, with resumable checkpoints and latent commands.

``train(config, dataset_dir, out)`` reads the checked dataset, holds one demonstration of each
condition out for validation (when there are at least two), fits the normaliser on the training
episodes, and runs AdamW. Every sample is a tensor prepared once (``ChunkDataset``); a step draws
its indices from a seeded generator. ``out/checkpoint.pt`` is rewritten atomically every
``checkpoint_every`` steps with everything needed to continue bit-identically (weights, optimiser,
step, both random states, the loss log); ``resume=True`` continues from it. At the end the latent
commands (the median posterior-mean z_c of the training samples at each label level, per axis) are
computed and stored; :mod:`bimode_edu.learning.policy` reads a checkpoint back.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..data.augment import RadiusShift
from ..data.collect import ensure_dataset
from ..data.dataset import ChunkDataset, Normalizer, at_policy_rate, load_dataset
from ..runtime import cache, presets
from ..runtime.cache import CHECKPOINT_FORMAT
from ..runtime.files import check_output_dir, provenance, write_json
from ..runtime.interrupts import check, keeping
from ..runtime.pool import torch_threads
from ..runtime.settings import about, announce, bar_disable
from ..task.directives import LEVELS, N_CONDITIONS, level_indices
from .fidelity import directive_map, teacher_forced_report
from .model import BiModePolicy, PolicyConfig, losses
from .policy import (
    CHECKPOINT,
    TrainedPolicy,
    _load_weights,
    _save,
    finished,
    install_published,
    load_checkpoint,
)


def resolve_device(device: str | torch.device) -> torch.device:
    """``device`` ("cpu", "cuda", "cuda:1", "mps") checked: an unknown name or an accelerator this
    machine lacks is refused with the devices it has."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(
            f"device = {device!r}: expected a torch device such as 'cpu' or 'cuda'"
        ) from err
    have = (
        ["cpu"]
        + (["cuda"] if torch.cuda.is_available() else [])
        + (["mps"] if torch.backends.mps.is_available() else [])
    )
    if dev.type not in have:
        raise ValueError(f"device = {device!r}: this machine has {', '.join(have)}")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(
            f"device = {device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)"
        )
    return dev


def _device_of(model: BiModePolicy) -> torch.device:
    return next(model.parameters()).device


#: Validation uses every VAL_STRIDE-th held-out sample (every 80 ms): neighbouring 10 ms samples
#: are nearly the same chunk, and the loss over every 8th is within 1 % of the full pass at a
#: tenth of its cost (engineering notes).
VAL_STRIDE = 8


def _evaluate(
    model: BiModePolicy, data: ChunkDataset, batch: int = 512, stride: int = VAL_STRIDE
) -> dict[str, float]:
    """Mean losses over every ``stride``-th sample of a dataset in eval mode (posterior mean, no
    dropout)."""
    model.eval()
    device = _device_of(model)
    sums: dict[str, float] = {}
    n = 0
    every = torch.arange(0, len(data), stride)
    with torch.no_grad():
        for start in range(0, len(every), batch):
            idx = every[start : start + batch]
            out = losses(model, data.batch(idx, device))
            for k, v in out.items():
                sums[k] = sums.get(k, 0.0) + float(v) * len(idx)
            n += len(idx)
    model.train()
    return {k: v / n for k, v in sums.items()}


@torch.no_grad()
def posterior_means(model: BiModePolicy, data: ChunkDataset, batch: int = 256):
    """(z_c (N, S), labels (N, 2), episode (N,)): the encoder's posterior-mean z_c of every
    sample of ``data``, in eval mode, on the CPU. One pass serves both the latent commands and
    their classification check. The model's train/eval mode is restored afterwards.
    ``batch``: 256 samples' activations stay in a core's cache (cpu preset: 10 s per pass
    against 16 s at 1024, with the same posterior means bit for bit)."""
    was_training = model.training
    model.eval()
    device = _device_of(model)
    zs, labels, owners = [], [], []
    for start in range(0, len(data), batch):
        b = data.batch(torch.arange(start, min(start + batch, len(data))), device)
        mu, _ = model.encode_posterior(b["state"], b["actions"], b["pad"])
        zs.append(mu[:, : model.config.latent_c].cpu())
        labels.append(b["labels"].cpu())
        owners.append(b["episode"].cpu())
    model.train(was_training)
    return torch.cat(zs), torch.cat(labels), torch.cat(owners)


def latent_commands(model: BiModePolicy, data: ChunkDataset, posterior=None) -> torch.Tensor:
    """(S, 3): per constrained dimension s, the median posterior-mean z_c,s of the samples whose
    label y_s is 0, 0.5 and 1 (paper, "Inference"). ``posterior``: :func:`posterior_means` of
    ``data`` if already computed."""
    mu, lab, _ = posterior if posterior is not None else posterior_means(model, data)
    return level_medians(mu, lab)


def level_medians(z: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """(S, 3): per constrained dimension s and level, the median of ``z[:, s]`` (N, S) over the
    samples whose label ``labels[:, s]`` (N, S) is that level; NaN where none is."""
    out = torch.full((z.shape[1], len(LEVELS)), float("nan"))
    for s in range(z.shape[1]):
        for j, level in enumerate(LEVELS):
            sel = (labels[:, s] - level).abs() < 1e-6
            if sel.any():
                out[s, j] = z[sel, s].median()
    return out


def command_counts(labels: torch.Tensor, latent_c: int) -> list[list[int]]:
    """(S, 3) how many training samples stand behind each latent command: those whose label y_s
    is that level (0 where none is: that command is NaN). ``labels``: (N, 2)."""
    return [
        [int(((labels[:, s] - level).abs() < 1e-6).sum()) for level in LEVELS]
        for s in range(latent_c)
    ]


def latent_classification(
    model: BiModePolicy, data: ChunkDataset, commands: torch.Tensor, posterior=None
) -> dict:
    """How well z_c separates the levels: per axis, the share whose posterior-mean z_c,s is
    nearest the median (command) of its own label level, counted over every training sample
    ("per_sample") and over demonstrations, each represented by the median z_c of its samples
    ("per_demonstration"). A short chunk at a stroke's turning point looks alike at every speed,
    so the per-sample figure of the temporal axis is the lower one."""
    z, lab, owner = posterior if posterior is not None else posterior_means(model, data)

    def accuracy(z, lab):
        nearest = (z[:, :, None] - commands[None]).abs().argmin(dim=2)  # (N, S)
        truth = level_indices(lab)  # levels 0, 0.5, 1 -> 0, 1, 2
        return (nearest == truth).float().mean(0).tolist()

    episodes = owner.unique()
    z_demo = torch.stack([z[owner == e].median(dim=0).values for e in episodes])
    lab_demo = torch.stack([lab[owner == e][0] for e in episodes])
    return {"per_sample": accuracy(z, lab), "per_demonstration": accuracy(z_demo, lab_demo)}


def make_optimizer(model: BiModePolicy) -> torch.optim.AdamW:
    """AdamW at the config's learning rate and weight decay; the fused kernel updates every
    parameter in one call (about 10 % of a CPU step saved)."""
    c = model.config
    return torch.optim.AdamW(model.parameters(), lr=c.lr, weight_decay=c.weight_decay, fused=True)


@torch_threads()  # the canonical thread count for the whole run (last paragraph below)
def train(
    config: PolicyConfig,
    dataset_dir: str | os.PathLike,
    out: str | os.PathLike,
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    eval_every: int | None = None,
    checkpoint_every: int | None = None,
    stop_after: int | None = None,
    device: str | torch.device = "cpu",
    episodes: Sequence[int] | None = None,
    report: Callable[..., None] | None = None,
) -> Path:
    """Train ``config`` on the dataset in ``dataset_dir``; returns ``out/checkpoint.pt``.

    ``episodes``: train on these demonstrations only, with no validation (e.g. overfitting one or
    two demonstrations, the classic first check that a model can learn what it is shown);
    default: all but one per condition, which are held out for validation.

    ``device`` ("cpu", "cuda", ...) holds the model and each batch; the sampling generator stays on
    the CPU, so the batches drawn are the same on every device, and the checkpoint is read on the
    CPU. A seed fixes a run on one device; CPU and GPU kernels differ in rounding.

    ``stop_after`` ends the run early at that step (as a kill would, after a checkpoint): used to
    show and test that resuming gives the same weights as an uninterrupted run.

    ``report(step, note)`` is called as the run goes (a parent process's progress bar; the note
    is the latest training loss). On the CPU a run
    uses :data:`~bimode_edu.runtime.pool.THREADS` intra-op threads, alone or beside others, so that
    a seed fixes it wherever it runs.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r}: expected a non-negative integer")
    dev = resolve_device(device)
    out = Path(out)
    ckpt_path = out / CHECKPOINT
    check_training_output(out, resume)
    check_output_dir(out, what="training output")
    demos = load_dataset(dataset_dir)
    train_set, val_set, header = _prepare(config, demos, episodes, seed, dev, dataset_dir)
    run = _Run(config, seed, dev, ckpt_path, header)
    if resume and ckpt_path.exists():
        run.restore(config, seed, demos.manifest["dataset_key"])
    if report is not None:
        report(run.step)
    every = {
        "log": max(1, config.steps // 50),  # training losses: 50 points per run
        "eval": eval_every or max(1, config.steps // 10),  # validation: 10 (it costs a pass)
        "checkpoint": checkpoint_every or max(1, config.steps // 10),
    }
    start_step = run.step

    def kept() -> str | None:  # the checkpoint this run wrote last (run.save is atomic)
        if run.saved_step is None or (run.saved_step == start_step and not run.finished):
            return None
        if run.finished:
            return f"the trained policy {ckpt_path}"
        return f"the checkpoint at step {run.saved_step} of {config.steps} in {out}"

    with keeping(kept):
        if _fit(run, config, train_set, val_set, every, stop_after, progress, report):
            _finish(run, train_set, train_set.normalizer, demos, out)
    return ckpt_path


class _Run:
    """One training run as a checkpoint holds it: the model, optimiser and sampling generator,
    the step reached, the loss log and the wall time so far; :meth:`save` writes it."""

    def __init__(
        self, config: PolicyConfig, seed: int, dev: torch.device, path: Path, header: dict
    ) -> None:
        torch.manual_seed(seed)
        self.model = BiModePolicy(config).to(dev)
        self.optim = make_optimizer(self.model)
        self.generator = torch.Generator().manual_seed(seed)
        self.step, self.log, self.wall = 0, [], 0.0
        self.dev, self.path, self.header = dev, path, header
        self.saved_step: int | None = None  # the step of the last checkpoint this run wrote
        self.finished = False  # the final checkpoint (with the latent commands) is written

    def save(self, final: dict | None = None) -> None:
        dev = self.dev
        state = {
            **self.header,
            "model": self.model.state_dict(),
            "optimizer": self.optim.state_dict(),
            "generator": self.generator.get_state(),
            "torch_rng": torch.get_rng_state(),
            **({"cuda_rng": torch.cuda.get_rng_state(dev)} if dev.type == "cuda" else {}),
            "step": self.step,
            "log": self.log,
            "wall_s": self.wall,
            **(final or {}),
        }
        _save(self.path, state)
        self.saved_step, self.finished = self.step, final is not None

    def restore(self, config: PolicyConfig, seed: int, dataset_key: str) -> None:
        """Continue from the checkpoint at :attr:`path`; refused, naming what differs, if it was
        trained with another configuration, seed, device or dataset."""
        state = resumable(self.path, config, seed, self.dev)
        dev = self.dev
        if state["dataset_key"] != dataset_key:
            raise ValueError(
                f"{self.path}: was trained on dataset {state['dataset_key']}, not {dataset_key}"
            )
        _load_weights(self.model, state["model"], self.path)
        self.optim.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        if dev.type == "cuda" and "cuda_rng" in state:
            torch.cuda.set_rng_state(state["cuda_rng"], dev)
        self.step, self.log, self.wall = state["step"], state["log"], state["wall_s"]


def resumable(
    path: Path, config: PolicyConfig, seed: int, device: str | torch.device = "cpu"
) -> dict:
    """The checkpoint at ``path`` if a training of ``config`` and ``seed`` on ``device`` can go
    on from it; refused, naming what differs (an unreadable file, another configuration, seed or
    device), otherwise. (The dataset is checked once it is loaded.)"""
    state = load_checkpoint(path)
    theirs = {**state["config"], "seed": state["seed"]}
    ours = {**config.to_dict(), "seed": seed}
    differ = [
        f"{k} {theirs.get(k)!r}, not {ours.get(k)!r}"
        for k in {**theirs, **ours}
        if theirs.get(k) != ours.get(k)
    ]
    if differ:
        raise ValueError(f"{path}: cannot resume, it was trained with {'; '.join(differ)}")
    kind = torch.device(device).type
    if state.get("device", "cpu") != kind:
        raise ValueError(
            f"{path}: was trained on {state.get('device', 'cpu')}, not {kind}; resume it on "
            "the same device"
        )
    return state


def check_training_output(
    out: str | os.PathLike,
    resume: bool,
    config: PolicyConfig | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> None:
    """Refuse, before any work, to train into a folder whose checkpoint is not to be resumed,
    saying what it holds and how to go on; with ``resume`` and ``config``, a checkpoint there
    that cannot be resumed (unreadable, another configuration, seed or device)."""
    path = Path(out) / CHECKPOINT
    if path.exists() and not resume:
        raise ValueError(f"{path} exists ({_describe_checkpoint(path)})")
    if path.exists() and resume and config is not None:
        resumable(path, config, seed, device)


def _describe_checkpoint(path: Path) -> str:
    """What a training output folder's checkpoint holds, and how to go on from it."""
    try:
        state = load_checkpoint(path)
    except ValueError:
        return "unreadable: delete it, or choose another --out, to train afresh"
    if "latent_commands" in state:
        return "a finished run: choose another --out, or delete it to train again"
    steps = state.get("config", {}).get("steps")
    return (
        f"a run stopped at step {state.get('step')} of {steps}, on dataset "
        f"{state.get('dataset_key')}: continue it with --resume (resume=True), or delete it "
        "(or choose another --out) to start over"
    )


def _check_trainable(demos, train_idx: list[int], where: object) -> None:
    """Refuse, before the first step, training episodes that could not give a policy: an axis
    whose directives never sit at a level (0, 0.5 or 1) has no latent command to run with."""
    labels = np.array([demos.episodes[i].labels for i in train_idx], dtype=float)
    for s, name in enumerate(("y_temp", "y_phys")):
        if not np.isclose(labels[:, s][:, None], np.asarray(LEVELS)[None]).any():
            found = sorted({float(v) for v in labels[:, s]})
            raise ValueError(
                f"{where}: no training demonstration has {name} at a level "
                f"{', '.join(f'{v:g}' for v in LEVELS)} (found {found[:5]}): a policy needs "
                "at least one level per directive for its latent command"
            )


def _split(demos, episodes: Sequence[int] | None, seed: int, where: object):
    """(training, held-out) episode indices: one demonstration per condition held out when
    there are at least two; ``episodes`` chosen: those, nothing held out."""
    if episodes is not None:
        return _chosen_episodes(episodes, len(demos), where), []
    per_condition = len(demos) // N_CONDITIONS
    return demos.split(val_per_condition=1 if per_condition >= 2 else 0, seed=seed)


def _prepare(config: PolicyConfig, demos, episodes, seed: int, dev: torch.device, where):
    """(training samples, held-out samples or None, the checkpoint's header): the split, the
    normaliser fitted on the training episodes, and what a checkpoint records of the run."""
    train_idx, val_idx = _split(demos, episodes, seed, where)
    _check_trainable(demos, train_idx, where)
    eps = [at_policy_rate(demos.episodes[i]) for i in train_idx]
    normalizer = Normalizer.fit([e[1] for e in eps], [e[2] for e in eps])
    train_set = ChunkDataset(demos, train_idx, config.chunk, normalizer)
    val_set = ChunkDataset(demos, val_idx, config.chunk, normalizer) if val_idx else None
    longest = max(len(demos.episodes[i].time) * demos.episodes[i].dt for i in train_idx)
    header = {
        "format": CHECKPOINT_FORMAT,
        "config": config.to_dict(),
        "seed": seed,
        "normalizer": normalizer.to_dict(),
        "dataset_key": demos.manifest["dataset_key"],
        "dataset_digest": demos.digest,  # the recorded numbers (the key names the recipe)
        "dataset_libraries": demos.manifest.get("libraries"),  # what collected them
        "device": dev.type,
        "train_episodes": train_idx,
        "val_episodes": val_idx,
        "longest_demonstration_s": longest,
        **provenance(),
    }
    return train_set, val_set, header


def _fit(
    run: _Run,
    config: PolicyConfig,
    train_set: ChunkDataset,
    val_set: ChunkDataset | None,
    every: dict[str, int],
    stop_after: int | None,
    progress: bool,
    report,
) -> bool:
    """AdamW steps from ``run.step`` to ``config.steps``, logging, validating and checkpointing
    as ``every`` says; False if ``stop_after`` ended the run first."""
    model, optim, dev = run.model, run.optim, run.dev
    shift = RadiusShift(train_set.normalizer, config.radius_shift) if config.radius_shift else None
    model.train()
    bar = tqdm(
        total=config.steps,
        initial=run.step,
        disable=bar_disable(progress),
        desc=config.name,
        unit="step",
    )
    start = time.perf_counter() - run.wall
    running: dict[str, float] = {}
    while run.step < config.steps:
        check()  # a Ctrl-C swallowed in a callback still stops the run
        idx = torch.randint(len(train_set), (config.batch_size,), generator=run.generator)
        batch = train_set.batch(idx, dev)
        out_l = losses(model, shift(batch) if shift else batch)
        optim.zero_grad(set_to_none=True)
        out_l["loss"].backward()
        optim.step()
        run.step += 1
        step = run.step
        for k, v in out_l.items():
            running[k] = running.get(k, 0.0) + float(v.detach())
        logged = step % every["log"] == 0 or step == config.steps
        if logged:
            n = every["log"] if step % every["log"] == 0 else step % every["log"]
            entry = {"step": step, **{f"train_{k}": v / n for k, v in running.items()}}
            if val_set is not None and (step % every["eval"] == 0 or step == config.steps):
                entry.update({f"val_{k}": v for k, v in _evaluate(model, val_set).items()})
            run.log.append(entry)
            running = {}
            bar.set_postfix(loss=f"{entry['train_loss']:.3f}")
        bar.update(1)
        if report is not None and logged:
            report(step, f"loss {run.log[-1]['train_loss']:.3f}")
        if step % every["checkpoint"] == 0 or step == config.steps:
            run.wall = time.perf_counter() - start
            run.save()
            if stop_after is not None and step >= stop_after and step < config.steps:
                bar.close()
                return False
    bar.close()
    run.wall = time.perf_counter() - start
    return True


def _finish(run: _Run, train_set: ChunkDataset, normalizer: Normalizer, demos, out: Path) -> None:
    """The finished run's latent commands, their classification check and the teacher-forced
    report, saved with the weights (and the loss log in ``losses.json``)."""
    model = run.model
    start = time.perf_counter() - run.wall
    posterior = posterior_means(model, train_set)
    commands = latent_commands(model, train_set, posterior)
    accuracy = latent_classification(model, train_set, commands, posterior)
    final = {
        "latent_commands": commands,
        "command_counts": command_counts(posterior[1], model.config.latent_c),
        "latent_accuracy": accuracy,
        "levels": list(LEVELS),
    }
    policy = _cpu_policy(model, normalizer, {**run.header, **final})
    final["directive_map"] = directive_map(policy, demos, run.header["train_episodes"])
    policy = _cpu_policy(model, normalizer, {**run.header, **final})
    final["teacher_forced"] = teacher_forced_report(
        policy, demos, run.header["val_episodes"], run.header["train_episodes"]
    )
    model.train()
    run.wall = time.perf_counter() - start
    run.save(final)
    write_json(
        out / "losses.json",
        {
            "log": run.log,
            "latent_accuracy": accuracy,
            "latent_commands": commands.tolist(),
            "teacher_forced": final["teacher_forced"],
            "wall_s": run.wall,
            "config": run.model.config.to_dict(),
            "seed": run.header["seed"],
        },
    )


def _cpu_policy(model: BiModePolicy, normalizer: Normalizer, state: dict):
    """The :class:`~bimode_edu.learning.policy.TrainedPolicy` a rollout would make of a finished
    run: a CPU copy of the model in eval mode, with the checkpoint dict ``state`` so far."""
    cpu = BiModePolicy(model.config)
    cpu.load_state_dict({k: v.cpu() for k, v in model.state_dict().items()})
    cpu.eval()
    return TrainedPolicy.from_parts(cpu, normalizer, state)


def _chosen_episodes(episodes: Sequence[int], n: int, where: object) -> list[int]:
    chosen = sorted(set(int(i) for i in episodes))
    if not chosen or chosen[0] < 0 or chosen[-1] >= n or len(chosen) != len(episodes):
        raise ValueError(
            f"episodes = {list(episodes)!r}: expected distinct indices of the "
            f"{n} demonstrations in {where}"
        )
    return chosen


def policy_dir(
    config: PolicyConfig, seed: int, dataset: str | os.PathLike, device: str | torch.device = "cpu"
) -> Path:
    """The cache folder of this configuration and seed trained on ``dataset``: keyed by the
    policy config, the seed, the dataset folder's key, the checkpoint format and, for an
    accelerator, the device type (a CPU run keeps the key it had before devices existed)."""
    key = {
        "config": config.to_dict(),
        "seed": seed,
        "dataset": Path(dataset).name,
        "format": CHECKPOINT_FORMAT,
    }
    kind = torch.device(device).type
    if kind != "cpu":
        key["device"] = kind
    return cache.path("policies", f"{config.name}-{config.preset}-{cache.digest(key)}")


def published_key(config: PolicyConfig, seed: int, dataset: str | os.PathLike) -> dict:
    """What a published policy must match to stand in for this training: the configuration,
    the seed and the dataset's key (the folder's name)."""
    return {"config": config.to_dict(), "seed": seed, "dataset_key": Path(dataset).name}


def ensure_policy(
    config: PolicyConfig,
    seed: int = 0,
    demos_per_condition: int = 5,
    progress: bool = True,
    device: str | torch.device = "cpu",
    report: Callable[..., None] | None = None,
    retrain: bool = False,
) -> Path:
    """The checkpoint of this configuration and seed on the cached dataset: a finished run from
    the cache; else, unless ``retrain``, the published policy of the same configuration, seed and
    dataset (:func:`~bimode_edu.learning.policy.install_published`); else trained (or resumed, if a
    run was stopped) into the cache (:func:`policy_dir`), the same weights on the same machine."""
    dev = resolve_device(device)
    dataset = ensure_dataset(demos_per_condition, progress=progress)
    out = policy_dir(config, seed, dataset, dev)
    path = out / CHECKPOINT
    if finished(path):
        return path
    if not retrain and dev.type == "cpu":
        published = install_published(out.name, config.preset, published_key(config, seed, dataset))
        if published is not None:
            return published

    def make(folder: Path) -> None:
        if path.is_file():
            try:
                load_checkpoint(path)
            except ValueError:  # unreadable (e.g. cut off mid-write by an old version): anew
                shutil.rmtree(folder)
        if progress:
            per_step = presets.STEP_S.get(config.preset) if dev.type == "cpu" else None
            how_long = f", {about(per_step * config.steps)} on one core" if per_step else ""
            why = "the cache has no finished run" + ("" if retrain else " and none is published")
            announce(
                f"{config.name} ({config.preset} preset, seed {seed}): {why} for this dataset, "
                f"so it is trained first ({config.steps} steps{how_long}) into {folder}; later "
                "calls reuse it, and a stopped run resumes."
            )
        train(
            config,
            dataset,
            folder,
            seed=seed,
            resume=path.is_file(),
            progress=progress,
            device=dev,
            report=report,
        )

    folder = cache.ensure("policies", out.name, make, ready=lambda f: finished(f / CHECKPOINT))
    return folder / CHECKPOINT
