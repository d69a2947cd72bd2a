"""The demonstration dataset: loading and checking it, 1 kHz -> 100 Hz, normalisation, ACT samples.

* :func:`load_dataset` reads ``manifest.json`` and every episode it lists, checking each file's size
  and SHA-256 against the manifest; a missing, extra, truncated or corrupt file raises an error
  naming it. Nothing is ever skipped silently.
* 1 kHz -> 100 Hz (the policy's rate) needs a low-pass first: plain decimation would fold the
  observer velocity's and the RFOB torque's encoder flicker (hundreds of Hz) into the band the
  policy sees. The two sides of a sample get different filters:
  - the policy's *input* (follower state) is :func:`period_mean`, the mean over the last control
    period (10 ticks). It is causal, so a rollout computes exactly the same thing on line: the
    policy never sees a signal at inference that training did not show it;
  - the *targets* (leader states) go through :func:`downsample`: a zero-phase windowed-sinc FIR
    (Hamming, 121 taps, cutoff 35 Hz, about -50 dB from 48 Hz on), then every 10th sample. A
    zero-phase filter looks ahead, which is fine for targets: they exist only in training.
* :class:`Normalizer` holds per-dimension mean and std from the training episodes (std floored at
  1e-2), stored with every checkpoint.
* :class:`ChunkDataset` yields ACT-style samples: the follower's state at step t (15,), the
  leader's next k states t+1..t+k (k, 15) with a padding mask past the episode's end, and labels.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..runtime.cache import DATASET_FORMAT
from ..runtime.files import sha256_file
from .lerobot import (
    RATES,
    EpisodeFrames,
    LeRobotFormatError,
    check_new_folder,
    is_lerobot,
    read_lerobot,
    task_text,
    write_lerobot,
)
from .resample import (
    FIR_CUTOFF_HZ,
    FIR_TAPS,
    POLICY_RATE_HZ,
    at_policy_rate,
    downsample,
    lowpass_taps,
    period_mean,
    ticks_per_step,
)
from .storage import EpisodeData, EpisodeFileError, read_episode

#: The resampling (:mod:`~bimode_edu.data.resample`) is re-exported here, where readers look for it.
__all__ = [
    "FIR_CUTOFF_HZ",
    "FIR_TAPS",
    "POLICY_RATE_HZ",
    "STD_FLOOR",
    "ChunkDataset",
    "DatasetError",
    "Demonstrations",
    "Normalizer",
    "at_policy_rate",
    "downsample",
    "export_lerobot",
    "load_dataset",
    "lowpass_taps",
    "period_mean",
    "ticks_per_step",
]

#: Floor of the normalisation std: a nearly constant dimension (the gripper) is not blown up.
STD_FLOOR = 1e-2


class DatasetError(ValueError):
    """The dataset folder does not hold what its manifest says."""


@dataclass
class Demonstrations:
    """A checked dataset: its manifest and its episodes (1 kHz), in manifest order."""

    root: Path
    manifest: dict
    episodes: list[EpisodeData]
    _digest: str | None = field(default=None, init=False, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def digest(self) -> str:
        """SHA-256 of what was recorded: each episode's directives, seed, time and both arms'
        (T, 15) channels, in order. The dataset key names the recipe; this names the numbers it
        produced (a file's own SHA-256 also covers its compression, which depends on the zlib
        of the h5py that wrote it)."""
        if self._digest is None:
            h = hashlib.sha256()
            for e in self.episodes:
                h.update(json.dumps([e.y_temp, e.y_phys, e.seed]).encode())
                for a in (e.time, e.follower, e.leader):
                    h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
            self._digest = h.hexdigest()
        return self._digest

    @property
    def labels(self) -> np.ndarray:
        """(N, 2) directives (y_temp, y_phys) per episode."""
        return np.array([e.labels for e in self.episodes])

    def split(self, val_per_condition: int = 1, seed: int = 0) -> tuple[list[int], list[int]]:
        """Train / validation episode indices, ``val_per_condition`` held out of each condition."""
        labels = [tuple(x) for x in self.labels]
        rng = np.random.default_rng(seed)
        train, val = [], []
        for cond in sorted(set(labels)):
            idx = [i for i, lab in enumerate(labels) if lab == cond]
            if val_per_condition and val_per_condition >= len(idx):
                raise ValueError(
                    f"val_per_condition = {val_per_condition}: condition {cond} has only "
                    f"{len(idx)} episodes, at least one must stay for training"
                )
            held = (
                set(rng.choice(idx, size=val_per_condition, replace=False).tolist())
                if (val_per_condition)
                else set()
            )
            train += [i for i in idx if i not in held]
            val += sorted(held)
        return sorted(train), sorted(val)


def load_dataset(root: str | os.PathLike) -> Demonstrations:
    """Load every episode of the dataset in ``root`` after checking it against its manifest; a
    LeRobotDataset v3.0 folder (``meta/info.json``) with bimode-edu's features is read by
    :func:`~bimode_edu.data.lerobot.read_lerobot`."""
    root = Path(root)
    if is_lerobot(root):
        try:
            manifest, episodes = read_lerobot(root)
        except LeRobotFormatError as err:
            raise DatasetError(str(err)) from err
        return Demonstrations(root, manifest, episodes)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        hint = (
            " (plan.json is there: an unfinished collection; run collect again)"
            if (root / "plan.json").is_file()
            else ""
        )
        raise DatasetError(f"{manifest_path}: no manifest{hint}")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as err:
        raise DatasetError(f"{manifest_path}: not valid JSON ({err})") from err
    if not isinstance(manifest, dict) or manifest.get("format") != DATASET_FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else manifest
        raise DatasetError(f"{manifest_path}: format {found!r}, expected {DATASET_FORMAT!r}")
    for key in ("dataset_key", "config_hash"):
        if not isinstance(manifest.get(key), str):
            raise DatasetError(f"{manifest_path}: {key} = {manifest.get(key)!r}; expected a text")
    entries = manifest.get("episodes")
    if not isinstance(entries, list) or not entries:
        raise DatasetError(f"{manifest_path}: lists no episodes")
    need = {"file": str, "bytes": int, "sha256": str, "y_temp": float, "y_phys": float, "seed": int}
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise DatasetError(f"{manifest_path}: episodes[{i}] is {entry!r}; expected an object")
        for key, kind in need.items():
            value = entry.get(key)
            ok = isinstance(value, (int, float) if kind is float else kind)
            if not ok or isinstance(value, bool):
                raise DatasetError(
                    f"{manifest_path}: episodes[{i}].{key} = {value!r}; expected a {kind.__name__}"
                )
    listed = [e["file"] for e in entries]
    twice = sorted({f for f in listed if listed.count(f) > 1})
    if twice:
        raise DatasetError(f"{manifest_path}: {twice[0]} is listed twice; each episode once")
    on_disk = {p.name for p in root.glob("episode_*.hdf5")}
    extra = sorted(on_disk - set(listed))
    if extra:
        raise DatasetError(f"{root / extra[0]}: episode file not in the manifest")
    episodes = []
    for entry in manifest["episodes"]:
        path = root / entry["file"]
        if not path.is_file():
            raise DatasetError(f"{path}: listed in the manifest but missing")
        if path.stat().st_size != entry["bytes"] or sha256_file(path) != entry["sha256"]:
            raise DatasetError(
                f"{path}: size or SHA-256 differs from the manifest (changed or "
                "truncated since it was collected)"
            )
        try:
            ep = read_episode(path)
        except EpisodeFileError as err:
            raise DatasetError(str(err)) from err
        if (ep.y_temp, ep.y_phys, ep.seed) != (entry["y_temp"], entry["y_phys"], entry["seed"]):
            raise DatasetError(f"{path}: labels or seed differ from the manifest")
        if ep.config_hash != manifest["config_hash"]:
            raise DatasetError(
                f"{path}: configuration {ep.config_hash}, manifest {manifest['config_hash']}"
            )
        episodes.append(ep)
    return Demonstrations(root, manifest, episodes)


def export_lerobot(
    out: str | os.PathLike,
    dataset: str | os.PathLike | Demonstrations,
    rate: int = POLICY_RATE_HZ,
    progress=None,
) -> Path:
    """The demonstrations of ``dataset`` (a folder, or loaded) as a LeRobotDataset v3.0 folder
    ``out``
    (:func:`~bimode_edu.data.lerobot.write_lerobot`). At ``rate`` 100 (Hz) each frame is what the
    policy sees, through the same filters as training (:func:`at_policy_rate`), so a LeRobot
    policy trained on it learns from what Bi-MoDe learns from; at 1000 the 1 kHz recording as
    stored. ``progress(n)``: called after each episode."""
    if rate not in RATES:
        raise ValueError(f"rate = {rate!r}: expected one of {list(RATES)} (Hz)")
    check_new_folder(out)  # before loading anything
    demos = dataset if isinstance(dataset, Demonstrations) else load_dataset(dataset)

    def recordings():
        for ep in demos.episodes:
            if ep.rate_hz == rate:
                follower, leader = ep.follower, ep.leader
            elif rate == POLICY_RATE_HZ:
                _, follower, leader = at_policy_rate(ep)
            else:
                raise ValueError(
                    f"rate = {rate} Hz: {demos.root} holds {ep.rate_hz:g} Hz episodes; "
                    "a recording is not resampled upwards"
                )
            yield EpisodeFrames(follower, leader, ep.labels, task_text(*ep.labels))

    return write_lerobot(out, recordings(), rate, progress=progress)


@dataclass
class Normalizer:
    """Per-dimension mean and std (floored) of the follower state and the leader action."""

    state_mean: np.ndarray  # (15,)
    state_std: np.ndarray  # (15,)
    action_mean: np.ndarray  # (15,)
    action_std: np.ndarray  # (15,)

    @classmethod
    def fit(cls, states: list[np.ndarray], actions: list[np.ndarray]) -> Normalizer:
        s, a = np.concatenate(states), np.concatenate(actions)
        return cls(
            s.mean(0), np.maximum(s.std(0), STD_FLOOR), a.mean(0), np.maximum(a.std(0), STD_FLOOR)
        )

    def to_dict(self) -> dict[str, list[float]]:
        return {k: np.asarray(v).tolist() for k, v in vars(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalizer:
        arrays = {
            k: np.asarray(d[k], dtype=float)
            for k in ("state_mean", "state_std", "action_mean", "action_std")
        }
        for k, v in arrays.items():
            if v.shape != (15,) or not np.isfinite(v).all():
                raise ValueError(f"normaliser {k} has shape {v.shape}: expected 15 finite values")
        if (arrays["state_std"] <= 0).any() or (arrays["action_std"] <= 0).any():
            raise ValueError("normaliser std must be positive")
        return cls(**arrays)

    def state(self, x):
        return (x - self.state_mean) / self.state_std

    def action(self, x):
        return (x - self.action_mean) / self.action_std

    def unaction(self, x):
        return x * self.action_std + self.action_mean


class ChunkDataset(torch.utils.data.Dataset):
    """ACT samples from 100 Hz episodes; every array is prepared once, as float32 tensors.

    Item i: ``state`` (15,) follower at step t, ``actions`` (k, 15) leader at t+1..t+k (padded
    with the last step past the end), ``pad`` (k,) True where padded, ``labels`` (2,), ``episode``.
    :meth:`batch` gathers many items at once by tensor indexing (no per-sample Python).
    """

    def __init__(
        self, demos: Demonstrations, indices: list[int], chunk: int, normalizer: Normalizer
    ) -> None:
        if chunk < 1:
            raise ValueError(f"chunk = {chunk}: expected a positive number of steps")
        self.chunk, self.normalizer = chunk, normalizer
        states, actions, labels, owner, steps = [], [], [], [], []
        for i in indices:
            _, follower, leader = at_policy_rate(demos.episodes[i])
            n = len(follower)
            states.append(normalizer.state(follower))
            # Leader padded with its last state, k steps beyond the end.
            actions.append(
                normalizer.action(np.concatenate([leader, np.repeat(leader[-1:], chunk, 0)]))
            )
            labels.append(demos.episodes[i].labels)
            owner.append(np.full(n, len(owner)))
            steps.append(np.arange(n))
        self._lengths = torch.tensor([len(s) for s in states])
        offsets = np.concatenate([[0], np.cumsum([len(a) for a in actions])[:-1]])
        self._state = torch.tensor(np.concatenate(states), dtype=torch.float32)
        self._action = torch.tensor(np.concatenate(actions), dtype=torch.float32)
        self._labels = torch.tensor(np.array(labels), dtype=torch.float32)
        self._owner = torch.tensor(np.concatenate(owner))
        self._step = torch.tensor(np.concatenate(steps))
        self._offset = torch.tensor(offsets)
        self.episode_indices = list(indices)

    def __len__(self) -> int:
        return len(self._state)

    def batch(
        self, idx: torch.Tensor, device: torch.device | str | None = None
    ) -> dict[str, torch.Tensor]:
        """Items ``idx`` (B,): state (B, 15), actions (B, k, 15), pad (B, k), labels (B, 2);
        gathered on the CPU and moved to ``device`` when one is given."""
        idx = torch.as_tensor(idx, dtype=torch.long)
        owner, step = self._owner[idx], self._step[idx]
        ahead = step[:, None] + 1 + torch.arange(self.chunk)  # (B, k) steps t+1..t+k
        rows = self._offset[owner][:, None] + ahead
        out = {
            "state": self._state[idx],
            "actions": self._action[rows],
            "pad": ahead >= self._lengths[owner][:, None],
            "labels": self._labels[owner],
            "episode": owner,
        }
        if device is not None and torch.device(device).type != "cpu":
            out = {k: v.to(device, non_blocking=True) for k, v in out.items()}
        return out

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = self.batch(torch.tensor([i]))
        return {k: v[0] for k, v in item.items()}
