"""One demonstration per HDF5 file, in ACT's episode layout (what imitation-learning tools read).

Layout of ``episode_XXX.hdf5`` (all datasets float64, T samples at the controller's rate
``rate_hz``, 1 kHz, gzip-compressed)::

    /time                        (T,)     s
    /observations/qpos           (T, 5)   follower encoder angle, Joint1..Joint5 (rad)
    /observations/qvel           (T, 5)   follower observer velocity (rad/s)
    /observations/effort         (T, 5)   follower RFOB reaction torque (Nm)
    /action                      (T, 15)  leader angle, velocity, torque: what the follower tracks
    /ground_truth/contact_force  (T, 3)   N, the pad's force on the board (never a model input)
    /ground_truth/wiped          (T,)     share of the ink wiped so far

    attrs: format, sim (True), rate_hz, y_temp, y_phys, seed, stroke_times (4,) s,
           plan (the operator's drawn parameters, JSON), config_hash, bimode_edu

``/observations/qpos``, ``qvel`` and ``/action`` are the names ACT's loaders (and LeRobot's ALOHA
conversion, which also reads ``effort``) expect; a bilateral dataset's action is the leader's state.
Files are built in memory, written to a temporary name and renamed, so a file is complete or absent.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..runtime.cache import EPISODE_FORMAT
from ..runtime.files import atomic_write
from ..task.record import FOLLOWER, Trial

_ARRAYS = {
    "time": (),
    "observations/qpos": (5,),
    "observations/qvel": (5,),
    "observations/effort": (5,),
    "action": (15,),
    "ground_truth/contact_force": (3,),
    "ground_truth/wiped": (),
}
_ATTRS = ("format", "rate_hz", "y_temp", "y_phys", "seed", "stroke_times", "plan", "config_hash")


class EpisodeFileError(ValueError):
    """An episode file is missing, truncated, corrupt, or not what the manifest says."""


@dataclass
class EpisodeData(Trial):
    """One stored demonstration (1 kHz); ``follower`` and ``leader`` are (T, 15): angle, velocity,
    torque of Joint1..Joint5 (named views: :class:`~bimode_edu.task.record.Trial`)."""

    time: np.ndarray  # (T,) s
    follower: np.ndarray  # (T, 15)
    leader: np.ndarray  # (T, 15)
    contact_force: np.ndarray  # (T, 3) N, ground truth
    wiped: np.ndarray  # (T,)
    y_temp: float
    y_phys: float
    seed: int
    stroke_times: np.ndarray  # (4,) s, the operator's plan
    rate_hz: float  # samples per second (the controller's 1 kHz)
    plan: dict = field(repr=False)
    config_hash: str = ""
    path: Path | None = None

    def state(self, arm: int) -> np.ndarray:
        """One arm's recorded state (T, 15)."""
        return self.follower if arm == FOLLOWER else self.leader

    @property
    def dt(self) -> float:
        """Seconds between samples (the controller's period)."""
        return 1.0 / self.rate_hz


#: The fewest samples an episode may hold: two policy steps (at 100 Hz) of the 1 kHz recording.
MIN_SAMPLES = 2


def check_episode(ep: EpisodeData, where: object) -> EpisodeData:
    """Refuse, in one line naming ``where`` (a file, an episode of one), an episode a policy
    cannot be trained on or measured against: directives outside [0, 1], arrays of the wrong
    shape or not finite, too few samples, or times that do not advance at its rate."""
    for name, y in (("y_temp", ep.y_temp), ("y_phys", ep.y_phys)):
        if not (np.isfinite(y) and 0.0 <= y <= 1.0):
            raise EpisodeFileError(f"{where}: {name} = {y!r}: expected a directive in [0, 1]")
    n = len(ep.time)
    for name, x in (("follower state", ep.follower), ("leader action", ep.leader)):
        if np.shape(x) != (n, 15):
            raise EpisodeFileError(f"{where}: {name} has shape {np.shape(x)}, expected ({n}, 15)")
        if not np.isfinite(x).all():
            frame = int(np.argwhere(~np.isfinite(x))[0, 0])
            raise EpisodeFileError(f"{where}: {name} holds NaN or inf (first at frame {frame})")
    rate = ep.rate_hz
    if not (np.isfinite(rate) and rate > 0):
        raise EpisodeFileError(f"{where}: rate {rate!r} Hz: expected a positive number")
    ticks = max(1, int(round(rate / 100.0)))  # samples per 100 Hz policy step
    if n < MIN_SAMPLES * ticks:
        raise EpisodeFileError(
            f"{where}: {n} samples at {rate:g} Hz; an episode needs at least "
            f"{MIN_SAMPLES * ticks} (two steps of the 100 Hz policy)"
        )
    step = np.diff(np.asarray(ep.time, dtype=float))
    bad = np.flatnonzero(~(np.abs(step - 1.0 / rate) <= 0.01 / rate))
    if len(bad):
        i = int(bad[0])
        raise EpisodeFileError(
            f"{where}: time goes from {ep.time[i]:.6g} to {ep.time[i + 1]:.6g} s at sample {i}; "
            f"at {rate:g} Hz it advances {1.0 / rate:g} s per sample"
        )
    return ep


def sampling_rate(dt: float) -> int:
    """Samples per second of a recording every ``dt`` s (1000 at the controller's 1 ms)."""
    return int(round(1.0 / dt))


def write_episode(path: str | os.PathLike, episode, config_hash: str) -> Path:
    """Store an :class:`~bimode_edu.task.episode.Episode` at ``path`` atomically; returns the
    path."""
    path = Path(path)
    arrays = {
        "time": episode.time,
        "observations/qpos": episode.theta[:, 1],
        "observations/qvel": episode.velocity[:, 1],
        "observations/effort": episode.tau[:, 1],
        "action": episode.leader,
        "ground_truth/contact_force": episode.contact_force,
        "ground_truth/wiped": episode.wiped,
    }
    # The file is built in memory (HDF5's core driver) and written in one go: on a full disk
    # HDF5's own close can fail inside the C library, a plain write fails cleanly. The image is
    # byte for byte what HDF5 writes to disk directly.
    f = h5py.File(f"{path.name}.in-memory", "w", driver="core", backing_store=False)
    try:
        for name, value in arrays.items():
            f.create_dataset(
                name,
                data=np.asarray(value, dtype=np.float64),
                compression="gzip",
                compression_opts=4,
                shuffle=True,
            )
        f.attrs.update(
            {
                "format": EPISODE_FORMAT,
                "sim": True,
                "rate_hz": sampling_rate(episode.dt),
                "y_temp": episode.plan.y_temp,
                "y_phys": episode.plan.y_phys,
                "seed": episode.plan.seed,
                "stroke_times": np.asarray(episode.stroke_times, dtype=np.float64),
                "plan": json.dumps(episode.plan.to_dict()),
                "config_hash": config_hash,
                "bimode_edu": __version__,
            }
        )
        f.flush()
        image = f.id.get_file_image()
    finally:
        f.close()
    atomic_write(path, image)
    return path


def read_episode(path: str | os.PathLike) -> EpisodeData:
    """Load and check one episode file; any defect raises :class:`EpisodeFileError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeFileError(f"{path}: episode file is missing")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != EPISODE_FORMAT:
                raise EpisodeFileError(
                    f"{path}: format {f.attrs.get('format')!r}, expected {EPISODE_FORMAT!r}"
                )
            missing = [a for a in _ATTRS if a not in f.attrs]
            if missing:
                raise EpisodeFileError(f"{path}: attributes {missing} are missing")
            data = {}
            for name in _ARRAYS:
                if name not in f:
                    raise EpisodeFileError(f"{path}: dataset /{name} is missing")
                data[name] = f[name][()]
            attrs = {k: f.attrs[k] for k in _ATTRS}
    except EpisodeFileError:
        raise
    except (OSError, KeyError, ValueError) as err:  # truncated or corrupt HDF5
        raise EpisodeFileError(f"{path}: cannot be read as an HDF5 episode ({err})") from err
    n = len(data["time"])
    for name, tail in _ARRAYS.items():
        if data[name].shape != (n, *tail):
            raise EpisodeFileError(
                f"{path}: /{name} has shape {data[name].shape}, expected {(n, *tail)}"
            )
        if not np.isfinite(data[name]).all():
            raise EpisodeFileError(f"{path}: /{name} holds NaN or inf")
    if n < 2:
        raise EpisodeFileError(f"{path}: only {n} samples")
    follower = np.concatenate(
        [data["observations/qpos"], data["observations/qvel"], data["observations/effort"]], axis=1
    )
    episode = EpisodeData(
        time=data["time"],
        follower=follower,
        leader=data["action"],
        contact_force=data["ground_truth/contact_force"],
        wiped=data["ground_truth/wiped"],
        y_temp=float(attrs["y_temp"]),
        y_phys=float(attrs["y_phys"]),
        seed=int(attrs["seed"]),
        stroke_times=np.asarray(attrs["stroke_times"], dtype=float),
        rate_hz=float(attrs["rate_hz"]),
        plan=json.loads(attrs["plan"]),
        config_hash=str(attrs["config_hash"]),
        path=path,
    )
    return check_episode(episode, path)
