"""Collecting the demonstrations: 9 conditions x n trials, stepped side by side, resumable.

``collect(out)`` writes into ``out``:

* ``plan.json`` first: the dataset key and every planned trial (name, directives, seed), so that a
  second run into the same folder knows what it is finishing (or refuses a different dataset);
* ``episode_XXX.hdf5``, one per trial (layout in :mod:`bimode_edu.data.storage`), each written
  atomically as soon as its batch is done: a killed run loses at most the batches in flight;
* ``manifest.json`` last: labels, seeds, file sizes and SHA-256, the configuration hash, the
  package version and git commit; a folder without it is an unfinished collection;
* ``reference.json``: per-trial features and the reference lines (a, b, R) of both axes.

Each condition's trials run as one batch (one batched controller call per tick); batches run in a
process pool over the CPU cores. A trial is bit-identical whether it runs alone or in a batch, so
a resumed collection equals an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..runtime import cache
from ..runtime.cache import DATASET_FORMAT, EPISODE_FORMAT
from ..runtime.files import check_output_dir, provenance, sha256_file, write_json
from ..runtime.interrupts import keeping
from ..runtime.pool import Job, run_jobs
from ..runtime.repeatable import libraries
from ..runtime.settings import about, announce, bar_disable
from ..task.directives import LEVELS, N_CONDITIONS, conditions

#: Bytes an episode file takes per sample (gzip'd float64; 121-125 measured on the
#: cached datasets), rounded up: the free-space check before a collection starts.
BYTES_PER_SAMPLE = 130


def config_hash() -> str:
    """Hash of everything that shapes a demonstration: controller, operator, task and the MJCF."""
    from ..control.bilateral import BilateralConfig
    from ..control.robot import asset_path
    from ..task import demonstrator, whiteboard

    def constants(module) -> dict:
        return {k: v for k, v in vars(module).items() if k.isupper()}

    config = asdict(BilateralConfig())
    return cache.digest(
        {
            "episode_format": EPISODE_FORMAT,
            "controller": {k: v for k, v in config.items() if not k.startswith("_")},
            "operator": constants(demonstrator),
            "task": constants(whiteboard),
            "assets": {
                name: sha256_file(asset_path(name))
                for name in ("omx_arm.xml", "cleaner.xml", "wiping_scene.xml")
            },
        }
    )


def trial_seed(base_seed: int, condition: int, repetition: int) -> int:
    """The operator seed of one trial, derived from the collection's seed (SeedSequence)."""
    return int(np.random.SeedSequence([base_seed, condition, repetition]).generate_state(1)[0])


@dataclass(frozen=True)
class CollectPlan:
    """What a collection holds: ``demos_per_condition`` trials of each of the 9 conditions."""

    demos_per_condition: int = 5
    seed: int = 0

    def __post_init__(self) -> None:
        n, s = self.demos_per_condition, self.seed
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 100:
            raise ValueError(f"demos_per_condition = {n!r}: expected an integer in 1..100")
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"seed = {s!r}: expected a non-negative integer")

    def trials(self) -> list[dict]:
        """Every trial in collection order: condition-major (speed, then force), then repetition."""
        out = []
        for c, (yt, yp) in enumerate(conditions()):
            for r in range(self.demos_per_condition):
                i = len(out)
                out.append(
                    {
                        "file": f"episode_{i:03d}.hdf5",
                        "y_temp": yt,
                        "y_phys": yp,
                        "seed": trial_seed(self.seed, c, r),
                        "condition": c,
                        "repetition": r,
                    }
                )
        return out

    def bytes_needed(self, trials: list[dict] | None = None) -> int:
        """About how many bytes the episode files of ``trials`` (default all) take on disk."""
        from ..control.bilateral import BilateralConfig
        from ..task.demonstrator import plan_trial

        trials = self.trials() if trials is None else trials
        seconds = sum(plan_trial(t["y_temp"], t["y_phys"], t["seed"]).duration for t in trials)
        return int(seconds / BilateralConfig().dt * BYTES_PER_SAMPLE)

    def key(self) -> str:
        """The dataset's identity: configuration hash plus this plan (names the cache folder)."""
        return cache.digest(
            {
                "config": config_hash(),
                "n": self.demos_per_condition,
                "seed": self.seed,
                "format": DATASET_FORMAT,
            }
        )


def _run_batch(trials: list[dict], out: str, chash: str, report=None) -> list[dict]:
    """Worker: simulate one batch side by side, write each episode file, return their entries."""
    from ..task.episode import run_episodes
    from .storage import write_episode

    episodes = run_episodes([(t["y_temp"], t["y_phys"], t["seed"]) for t in trials], fps=0.0)
    entries = []
    for t, ep in zip(trials, episodes, strict=True):
        path = write_episode(Path(out) / t["file"], ep, chash)
        entries.append(
            {
                **t,
                "samples": len(ep.time),
                "bytes": path.stat().st_size,
                "sha256": sha256_file(path),
            }
        )
    return entries


def _finished(path: Path, trial: dict, chash: str) -> dict | None:
    """The manifest entry of an episode file already on disk, if it is complete and this trial's."""
    from .storage import EpisodeFileError, read_episode

    if not path.is_file():
        return None
    try:
        ep = read_episode(path)
    except EpisodeFileError:
        return None  # half-written by an older version or damaged: redo it
    if (ep.y_temp, ep.y_phys, ep.seed, ep.config_hash) != (
        trial["y_temp"],
        trial["y_phys"],
        trial["seed"],
        chash,
    ):
        return None
    return {
        **trial,
        "samples": len(ep.time),
        "bytes": path.stat().st_size,
        "sha256": sha256_file(path),
    }


def collect(
    out: str | os.PathLike,
    demos_per_condition: int = 5,
    seed: int = 0,
    jobs: int | None = None,
    progress: bool = True,
    report: Callable[[int], None] | None = None,
) -> Path:
    """Collect (or finish collecting) the dataset in ``out``; returns the manifest's path.

    ``jobs`` worker processes (default: the CPU count, at most one per condition); ``jobs=1``
    runs in this process. ``report(done)`` is told how many demonstrations are on disk, after
    each batch (another command's progress bar). Raises ``ValueError`` if ``out`` holds a
    different dataset.
    """
    plan = CollectPlan(demos_per_condition, seed)
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs = {jobs!r}: expected a positive number of worker processes")
    out = Path(out)
    # Two collects into one folder take turns (a lock in the cache, keyed by the folder): the
    # second finds the first's episodes finished instead of simulating them again.
    with cache.lock("collect", out.resolve(), what=f"the demonstrations in {out}"):
        return _collect(out, plan, jobs, progress, report)


def _collect(out: Path, plan: CollectPlan, jobs, progress: bool, report) -> Path:
    """:func:`collect`'s work, under its lock."""
    key, chash, trials = plan.key(), config_hash(), plan.trials()
    planned = _start_folder(out, plan, key, chash, trials)
    start = time.perf_counter()
    done = {}
    for t in trials:
        entry = _finished(out / t["file"], t, chash)
        if entry is not None:
            done[t["file"]] = entry
    todo = [t for t in trials if t["file"] not in done]
    batches = [[t for t in todo if t["condition"] == c] for c in range(N_CONDITIONS)]
    batches = [b for b in batches if b]
    bar = tqdm(
        total=len(trials),
        initial=len(done),
        disable=bar_disable(progress),
        unit="demo",
        desc="collecting",
    )

    def finished(entries: list[dict]) -> None:
        for entry in entries:
            done[entry["file"]] = entry
        bar.update(len(entries))
        if report is not None:
            report(len(done))

    def kept() -> str | None:  # the episode files on disk now; those renamed in are complete
        on_disk = sum((out / t["file"]).is_file() for t in trials)
        if on_disk > len(found):
            return f"{on_disk} of the {len(trials)} demonstrations in {out}"
        if planned:  # a first run stopped before its first batch: only the plan is there
            return f"the plan of the {len(trials)} demonstrations in {out} (none finished yet)"
        return None  # nothing new since this run started

    found = set(done)
    try:
        with keeping(kept):
            _run_batches(batches, out, chash, jobs, finished)
    finally:
        bar.close()
    entries = [done[t["file"]] for t in trials]
    write_reference(out, entries)
    return write_json(out / "manifest.json", _manifest(plan, key, chash, entries, start))


def _start_folder(out: Path, plan: CollectPlan, key: str, chash: str, trials: list[dict]) -> bool:
    """Make ``out`` ready to collect into: refuse another dataset's folder, drop files a killed
    worker left half-written, check the free space, and write ``plan.json`` on a first run
    (then True)."""
    plan_path = out / "plan.json"
    old = _read_plan(plan_path) if plan_path.exists() else None
    if old is not None and old.get("dataset_key") != key:
        raise ValueError(
            f"{out} holds another dataset (key {old.get('dataset_key')}, this one {key}): "
            "choose another --out or empty that folder"
        )
    for stale in out.glob(".episode_*.tmp"):  # left by a killed worker mid-write
        stale.unlink(missing_ok=True)
    todo = [t for t in trials if not (out / t["file"]).is_file()]
    check_output_dir(out, need_bytes=plan.bytes_needed(todo) + (1 << 20))
    out.mkdir(parents=True, exist_ok=True)
    if old is None:
        write_json(
            plan_path, {"dataset_key": key, "config_hash": chash, "trials": trials, **asdict(plan)}
        )
    return old is None


def _run_batches(
    batches: list[list[dict]],
    out: Path,
    chash: str,
    jobs: int | None,
    finished: Callable[[list[dict]], None],
) -> None:
    """Simulate and write every batch, in this process (one job) or in the worker pool of
    ``jobs`` processes (:func:`~bimode_edu.runtime.pool.run_jobs`); ``finished(entries)`` after each
    batch. Ctrl-C, SIGTERM or a worker's error (e.g. a full disk) stops every batch at once: the
    episode files already renamed into place are kept, the rest redone on the next run."""
    if not batches:
        return
    workers = min(jobs or os.cpu_count() or 1, len(batches))
    work = [
        Job(f"condition {b[0]['condition']}", _run_batch, (b, str(out), chash)) for b in batches
    ]
    run_jobs(work, workers, on_result=lambda key, entries: finished(entries), uses_torch=False)


def _manifest(plan: CollectPlan, key: str, chash: str, entries: list[dict], start: float) -> dict:
    """``manifest.json``: the collection's identity, every episode file's entry, provenance."""
    from ..control.bilateral import BilateralConfig
    from .storage import sampling_rate

    return {
        "format": DATASET_FORMAT,
        "dataset_key": key,
        "config_hash": chash,
        **asdict(plan),
        "levels": list(LEVELS),
        "rate_hz": sampling_rate(BilateralConfig().dt),  # the episodes' controller
        "libraries": libraries(),  # what the numbers depend on besides this package's code
        "episodes": entries,
        "total_bytes": sum(e["bytes"] for e in entries),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "wall_s_this_run": time.perf_counter() - start,
        **provenance(),
    }


def _read_plan(path: Path) -> dict:
    """A collection folder's ``plan.json``; an unreadable one is refused, naming the file."""
    try:
        plan = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(
            f"{path}: not a readable plan ({err}); it is cut off or damaged: "
            "delete it to collect into this folder afresh"
        ) from err
    if not isinstance(plan, dict):
        raise ValueError(f"{path}: not a collection plan (a JSON object is expected)")
    return plan


def write_reference(out: Path, entries: list[dict]) -> Path:
    """``reference.json``: every trial's features and the demonstrations' two reference lines."""
    from ..task.metrics import reference_lines, state_features
    from .storage import read_episode

    rows = []
    for e in entries:
        ep = read_episode(out / e["file"])
        rows.append(
            {
                "file": e["file"],
                "y_temp": ep.y_temp,
                "y_phys": ep.y_phys,
                "seed": ep.seed,
                **state_features(ep.time, ep.follower),
            }
        )
    lines = reference_lines(rows)
    return write_json(
        out / "reference.json",
        {
            "trials": rows,
            "lines": {k: v.to_dict() for k, v in lines.items()},
            "paper": {"temporal": {"R": 4.643}, "physical": {"a": 0.679, "b": 0.024, "R": 0.830}},
        },
    )


#: One demonstration's compute (s of one core, this project's two-core machine): for estimates.
TRIAL_CPU_S = 4.0


def ensure_dataset(
    demos_per_condition: int = 5,
    seed: int = 0,
    progress: bool = True,
    jobs: int | None = None,
    report: Callable[[int], None] | None = None,
) -> Path:
    """The folder of the dataset for this plan, collected (or finished) if not complete yet
    (``report``: as in :func:`collect`)."""
    plan = CollectPlan(demos_per_condition, seed)

    def make(folder: Path) -> None:
        if progress:
            n = len(plan.trials())
            workers = jobs or os.cpu_count() or 1
            announce(
                f"The {n} demonstrations this needs are not in the cache yet: collecting them "
                f"first into {folder}, {about(TRIAL_CPU_S * n / workers)} on {workers} "
                "core(s); every later call reuses them (`bimode-edu collect` does it ahead)."
            )
        collect(folder, demos_per_condition, seed, jobs=jobs, progress=progress, report=report)

    return cache.ensure("datasets", plan.key(), make, ready=dataset_ready)


def dataset_ready(folder: Path) -> bool:
    """Whether ``folder`` holds a finished collection (its manifest is written last)."""
    return (folder / "manifest.json").is_file()
