"""The whole experiment from nothing: collect, train the 2 x 2 ablation, evaluate, report.

Stages (each with one progress bar, each resumable because its products are cached by their
configuration; a stopped run continues where it was):

1. ``dataset``: the 45 demonstrations (9 in the quick preset), :func:`collect.ensure_dataset`;
2. ``train``: the four configurations x the training seeds, :func:`train.ensure_policy`;
3. ``evaluate``: 9 conditions x rollouts of every checkpoint, :func:`evaluation.ensure_evaluation`,
   and in the same pool (recorded as stages of their own, "ran_beside" it):

   * ``unseen``: every checkpoint at never-demonstrated directives, :func:`evaluation.ensure_unseen`
     (with the evaluation, the directive response: :func:`evaluation.response_of`);
   * ``showcase``: Bi-MoDe rollouts for the joint-profile figure and one meshcat HTML per force
     level;
4. ``report``: ``results/<preset>/``: Table II (markdown, JSON), figures, provenance.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..data.collect import CollectPlan, dataset_ready, ensure_dataset
from ..data.dataset import load_dataset
from ..evaluation.protocol import (
    EvaluationSettings,
    check_policies_match,
    dataset_reference,
    demonstration_rows,
    ensure_evaluation,
    ensure_unseen,
    evaluation_key,
    evaluation_path,
    interference,
    response_of,
)
from ..evaluation.results import DISPLAY_NAMES, markdown, table, unseen_markdown
from ..evaluation.rollout import run_rollouts
from ..learning.model import PRESETS, PolicyConfig
from ..learning.policy import (
    CHECKPOINT,
    TrainedPolicy,
    check_published,
    find_published_evaluation,
    finished,
    install_published,
    load_checkpoint,
    publish,
)
from ..learning.train import ensure_policy, policy_dir, published_key, resolve_device
from ..runtime import cache, presets
from ..runtime.cache import SHOWCASE_FORMAT, cache_dir, cache_root
from ..runtime.files import (
    PACKAGE,
    atomic_write,
    provenance,
    save_figure,
    sha256_file,
    write_json,
)
from ..runtime.interrupts import covering, keeping
from ..runtime.pool import THREADS, Job, default_workers, run_jobs
from ..runtime.settings import announce, bar_disable
from ..ui.explorer import ensure_explorer, explorer_html, explorer_key
from ..ui.viz import episode_scene

#: Rollouts per condition and time limit of each preset's evaluation. The quick preset's policy
#: trains for seconds and does not wipe; its short limit keeps CI fast while running every stage.
EVALUATION = {p: EvaluationSettings(**v) for p, v in presets.EVALUATION.items()}
#: What the quick preset's numbers are (the first lines of its table.md).
QUICK_NOTE = (
    "**Quick preset: a check that every stage runs, not a result.** Its policies train for "
    "seconds on 9 demonstrations and are not expected to wipe (TSR 0 is normal); a cell with "
    "— has nothing to measure (no rollout completed three strokes at some level). Run "
    "`--preset cpu` for the experiment.\n\n"
)
#: Demonstrations per condition that each preset trains on.
DEMOS_PER_CONDITION = presets.DEMOS_PER_CONDITION
#: The showcase rollouts: the three speed directives at moderate force (angle profiles) and the
#: three force directives at moderate speed (torque profiles, and one meshcat HTML each).
SHOWCASE = ((0.0, 0.5), (1.0, 0.5), (0.5, 0.0), (0.5, 0.5), (0.5, 1.0))
#: Animation frames per second of the showcase's meshcat HTML (each file grows with it).
SHOWCASE_FPS = 15.0


@dataclass(frozen=True)
class Experiment:
    """What one reproduction runs: the size preset, the training seeds 0 .. seeds - 1, the
    device the trainings run on (rollouts and evaluation always run on the CPU, beside MuJoCo)
    and how many worker processes share the independent trainings and evaluations."""

    preset: str = "cpu"
    seeds: int = 1
    device: str = "cpu"
    jobs: int | None = None  # worker processes; None: one per core
    retrain: bool = False  # train every run rather than use the published policies
    # read the evaluations published with the published policies rather than roll them out
    published_evaluations: bool = False

    def __post_init__(self) -> None:
        presets.check(self.preset)
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ValueError(f"seeds = {self.seeds!r}: expected a positive integer")
        resolve_device(self.device)
        jobs = self.jobs
        if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
            raise ValueError(f"jobs = {self.jobs!r}: expected a positive number of processes")

    @property
    def workers(self) -> int:
        """Worker processes of the train and evaluate stages."""
        return self.jobs or default_workers(len(self.runs))

    @property
    def settings(self) -> EvaluationSettings:
        return EVALUATION[self.preset]

    @property
    def runs(self) -> list[tuple[str, int]]:
        """(configuration, training seed), in the paper's table order, seed-major."""
        return [(name, s) for s in range(self.seeds) for name in DISPLAY_NAMES]


def _machine() -> dict:
    import torch

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.cuda.is_available(),
    }


class _Stages:
    """Wall time of each stage of this run, and its products' own compute time (which a
    resumed run takes from the cache rather than spending again)."""

    def __init__(self) -> None:
        self.record: dict[str, dict] = {}

    def start(
        self,
        name: str,
        items: int,
        progress: bool,
        total: int | None = None,
        unit: str = "item",
        desc: str | None = None,
    ):
        """A stage of ``items`` products; its bar counts ``total`` units (default: the items)."""
        self.record[name] = {"wall_s": 0.0, "items": items, "from_cache": 0, "compute_s": 0.0}
        self._t = time.perf_counter()
        return tqdm(
            total=total or items, desc=desc or name, unit=unit, disable=bar_disable(progress)
        )

    def item(self, name: str, compute_s: float, cached: bool) -> None:
        r = self.record[name]
        r["compute_s"] += float(compute_s)
        r["from_cache"] += int(cached)

    def finish(self, name: str, bar) -> None:
        bar.close()
        self.record[name]["wall_s"] = time.perf_counter() - self._t

    def beside(self, name: str, host: str, compute_s: list[float], from_cache: int) -> None:
        """A stage whose products were made in ``host``'s pool: its wall time is the host's."""
        self.record[name] = {
            "wall_s": self.record[host]["wall_s"],
            "items": len(compute_s),
            "from_cache": from_cache,
            "compute_s": float(sum(compute_s)),
            "ran_beside": host,
        }


def _showcase(checkpoint: Path, dataset: Path, settings: EvaluationSettings, progress: bool):
    """Bi-MoDe rollouts at :data:`SHOWCASE` (cached): Joint2/3 traces and meshcat HTMLs."""
    kind = json.dumps([SHOWCASE_FORMAT, SHOWCASE_FPS, SHOWCASE])
    key = evaluation_key(checkpoint, dataset, settings, kind)
    cached = cache.path("evaluations", f"{key}-showcase") / "showcase.json"
    was_there = cached.is_file()

    def make(folder: Path) -> None:
        policy = TrainedPolicy(checkpoint)
        start = time.perf_counter()
        rollouts = run_rollouts(
            policy,
            [(yt, yp, 0) for yt, yp in SHOWCASE],
            fps=SHOWCASE_FPS,
            progress=progress,
            **settings.rollout_options(),
        )
        traces = {}
        for (yt, yp), r in zip(SHOWCASE, rollouts, strict=True):
            every = max(1, int(round(0.005 / r.dt)))  # 200 Hz is plenty for a figure
            traces[f"{yt:g},{yp:g}"] = {
                "time": r.time[::every].tolist(),
                "angle": r.angles()[::every, 0:3].tolist(),  # Joint1..3 (rad)
                "torque": _smooth_torque(r)[::every].tolist(),
                "features": r.features,
                "success": r.success,
            }
            if yt == 0.5:
                scene = episode_scene(r)
                try:
                    scene.save_html(folder / f"rollout_force_{yp:g}.html")
                finally:
                    scene.close()
        wall = time.perf_counter() - start
        write_json(
            folder / "showcase.json", {"format": SHOWCASE_FORMAT, "traces": traces, "wall_s": wall}
        )

    folder = cache.ensure(
        "evaluations", f"{key}-showcase", make, ready=lambda f: (f / "showcase.json").is_file()
    )
    return json.loads((folder / "showcase.json").read_text()), folder, was_there


def _run_key(name: str, seed: int) -> str:
    return f"{name} seed {seed}"


def _steps_done(checkpoint: Path, steps: int) -> int:
    """Training steps a cached (finished or stopped) run already holds."""
    if not checkpoint.is_file():
        return 0
    try:
        return min(int(load_checkpoint(checkpoint)["step"]), steps)
    except ValueError:  # unreadable: ensure_policy starts it over
        return 0


def _train_job(
    name: str, preset: str, seed: int, n_demos: int, device: str, retrain: bool, report=None
) -> str:
    """Worker: one training of the ablation (cached, resumed if stopped; published unless
    ``retrain``)."""
    config = PolicyConfig.named(name, preset)
    path = ensure_policy(
        config,
        seed=seed,
        demos_per_condition=n_demos,
        progress=False,
        device=device,
        report=report,
        retrain=retrain,
    )
    return str(path)


def _evaluate_job(
    checkpoint: str, dataset: str, settings: EvaluationSettings, published: bool, report=None
):
    """Worker: the paper's evaluation of one checkpoint (cached, or published)."""
    return ensure_evaluation(checkpoint, dataset, settings, published=published)


def _unseen_job(
    checkpoint: str, dataset: str, settings: EvaluationSettings, published: bool, report=None
):
    """Worker: the unseen-level study of one checkpoint (cached, or published), beside the line
    through its evaluation's trained levels (read from the cache, computed here if not there)."""
    return ensure_unseen(checkpoint, dataset, settings=settings, published=published)


def _showcase_job(checkpoint: str, dataset: str, settings: EvaluationSettings, report=None):
    """Worker: the showcase rollouts (cached); their folder as a string."""
    result, folder, cached = _showcase(Path(checkpoint), Path(dataset), settings, False)
    return result, str(folder), cached


def _explorer_job(
    checkpoint: str, dataset: str, settings: EvaluationSettings, published: bool, report=None
):
    """Worker: the static explorer's grid of rollouts of Bi-MoDe seed 0 (cached, or published)."""
    return ensure_explorer(checkpoint, dataset, settings, published=published)


def _smooth_torque(r) -> np.ndarray:
    from ..plots.style import smooth

    return smooth(r.press_torques, r.dt)


def _git_state() -> dict:
    import subprocess

    here = PACKAGE
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        dirty = bool(out.stdout.strip()) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        dirty = None
    return {**provenance(), "git_dirty": dirty}


def reproduce(
    preset: str = "cpu",
    seeds: int = 1,
    out: str | os.PathLike = "results",
    progress: bool = True,
    command: str | None = None,
    device: str = "cpu",
    jobs: int | None = None,
    retrain: bool = False,
    published_evaluations: bool = False,
) -> dict:
    """Run (or resume) the whole experiment and write ``out/<preset>/``, its policies and their
    evaluations published in ``out/<preset>/policies/``; returns the record written as
    ``table.json`` with the paths of every artefact under ``"files"``. The published policies of
    a matching configuration, seed and dataset stand in for trainings unless ``retrain``; their
    rollouts are measured again unless ``published_evaluations`` (then the evaluations published
    with them are read: the committed run's table in seconds). Two runs of one preset at once take
    turns (a lock in the cache); the second reuses the first's work."""
    plan = Experiment(preset, seeds, device, jobs, retrain, published_evaluations)
    check_published(preset)  # a damaged published file is named before any work
    with cache.lock("reproduce", preset):
        return _run(plan, Path(out), progress, command)


def _run(plan: Experiment, out: Path, progress: bool, command: str | None) -> dict:
    """:func:`reproduce`'s stages, under its lock, each timed into ``provenance.json``."""
    code = _git_state()  # the code that runs, before the run writes results into a checkout
    stages = _Stages()
    started = time.perf_counter()
    dataset, demos = _dataset_stage(plan, stages, progress)
    checkpoints = _train_stage(plan, dataset, stages, progress)
    # Every policy against these demonstrations, once, here: a refusal before any rollout, and
    # one line when they are the same recipe rounded differently (another platform's).
    note = check_policies_match(
        {_run_key(n, s): load_checkpoint(p) for (n, s), p in checkpoints.items()}, demos
    )
    if note is not None:
        announce(note)
    evaluations, unseen, show, show_dir, published = _evaluate_stage(
        plan, dataset, checkpoints, stages, progress
    )
    bar = stages.start("report", 1, progress)
    explorer = next(v for k, v in published.items() if k.endswith("-explorer.json"))
    record, files = _report(
        plan, demos, evaluations, unseen, show, show_dir, explorer, out / plan.preset
    )
    # The run's policies, published beside its results (weights only; policy.publish).
    policies = out / plan.preset / "policies"
    index = publish({p.parent.name: p for p in checkpoints.values()}, policies, published)
    files["policies/index.json"] = policies / "index.json"
    stages.finish("report", bar)
    prov = {
        **code,
        "command": command or " ".join(sys.argv),
        "preset": plan.preset,
        "training_seeds": list(range(plan.seeds)),
        "training_device": str(plan.device),
        "workers": plan.workers,
        "torch_threads_per_job": THREADS,
        "evaluation": plan.settings.to_dict(),
        # True: the evaluations were the published ones, read rather than measured in this run
        "published_evaluations": plan.published_evaluations,
        "dataset_key": demos.manifest["dataset_key"],
        "checkpoints": {
            f"{n}-s{s}": {
                "sha256": _sha(p),
                "cache": p.parent.name,
                "published": p.parent.parent.name == "published",  # not trained by this run
            }
            for (n, s), p in checkpoints.items()
        },
        "published_policies": index["policies"],
        "machine": _machine(),
        "stages": stages.record,
        "wall_s": time.perf_counter() - started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    path = out / plan.preset / "provenance.json"
    files["provenance.json"] = write_json(path, prov, strict=True)
    record["files"] = {k: str(v) for k, v in files.items()}
    record["provenance"] = prov
    return record


def _dataset_stage(plan: Experiment, stages: _Stages, progress: bool):
    """The preset's demonstrations, collected or from the cache: (folder, loaded dataset)."""
    n_demos = DEMOS_PER_CONDITION[plan.preset]
    n_trials = len(CollectPlan(n_demos).trials())
    bar = stages.start("dataset", 1, progress, total=n_trials, unit="demo")

    def collected(done: int) -> None:
        bar.n = done
        bar.refresh()

    cached = dataset_ready(cache.path("datasets", CollectPlan(n_demos).key()))
    dataset = ensure_dataset(n_demos, progress=False, report=collected)
    demos = load_dataset(dataset)
    stages.item("dataset", demos.manifest.get("wall_s_this_run", 0.0), cached)
    collected(n_trials)
    stages.finish("dataset", bar)
    return dataset, demos


def _train_jobs(
    runs, preset: str, dataset: Path, device: str, retrain: bool = False
) -> tuple[list[Job], set, dict[str, Path]]:
    """One pool job per (configuration, seed) of ``runs``, the runs already finished (in the
    cache or, unless ``retrain``, published: :func:`~bimode_edu.learning.train.ensure_policy`), and
    each job's checkpoint path by its key."""
    steps = PRESETS[preset]["steps"]
    jobs, cached_runs, paths = [], set(), {}
    for name, s in runs:
        config = PolicyConfig.named(name, preset)
        out = policy_dir(config, s, dataset, device)
        ckpt = out / CHECKPOINT
        if not finished(ckpt) and not retrain and device == "cpu":
            key = published_key(config, s, dataset)
            ckpt = install_published(out.name, preset, key) or ckpt
        if finished(ckpt):
            cached_runs.add((name, s))
        args = (name, preset, s, DEMOS_PER_CONDITION[preset], device, retrain)
        done = _steps_done(ckpt, steps)
        jobs.append(Job(_run_key(name, s), _train_job, args, size=steps, done=done))
        paths[_run_key(name, s)] = ckpt
    return jobs, cached_runs, paths


def _trainings_kept(jobs: list[Job], paths: dict[str, Path], steps: int):
    """What the trainings of ``jobs`` left in the cache: finished runs, and stopped ones at
    their last checkpoint (read from disk: :func:`~bimode_edu.runtime.interrupts.keeping`'s
    word)."""

    def describe() -> str | None:
        trained, stopped = 0, []
        for job in jobs:
            ckpt = paths[job.key]
            if job.done >= steps or not ckpt.is_file():
                continue  # finished before this run, or not begun
            try:
                state = load_checkpoint(ckpt)
            except ValueError:
                continue
            if "latent_commands" in state:
                trained += 1
            elif int(state["step"]) > job.done:
                stopped.append(int(state["step"]))
        parts = []
        if trained:
            parts.append(f"{trained} finished training{'s' * (trained > 1)}")
        if stopped:
            at = ", ".join(str(s) for s in sorted(stopped))
            parts.append(
                f"{len(stopped)} stopped at step{'s' * (len(stopped) > 1)} {at} of {steps} "
                "(resumed on the next run)"
            )
        return f"{' and '.join(parts)} in {cache_dir('policies')}" if parts else None

    return covering(describe)


def checkpoint_path(entry: dict) -> Path:
    """Where this machine's cache keeps the checkpoint of one of ``provenance["checkpoints"]``'s
    entries: a training's folder, or a published policy's as installed."""
    return cache.path("published" if entry.get("published") else "policies", entry["cache"]) / (
        CHECKPOINT
    )


def ensure_policies(
    runs: Sequence[tuple[str, int]],
    preset: str = "cpu",
    progress: bool = True,
    jobs: int | None = None,
    retrain: bool = False,
) -> dict[tuple[str, int], Path]:
    """The checkpoints of ``runs`` (configuration, training seed) of ``preset``, from the cache,
    published (unless ``retrain``), or trained (resumed) side by side in the worker pool, one per
    core, as ``reproduce`` trains them (the same cache, so either reuses the other's work); one
    bar counts their steps."""
    dataset = ensure_dataset(DEMOS_PER_CONDITION[preset], progress=progress)
    pool_jobs, _, ckpts = _train_jobs(runs, preset, dataset, "cpu", retrain)
    steps = PRESETS[preset]["steps"]
    todo = [j for j in pool_jobs if j.done < j.size]  # the bar counts only steps still to run
    if todo:
        total = sum(j.size for j in todo)
        bar = tqdm(total=total, desc="train", unit="step", disable=bar_disable(progress))
        try:
            with keeping(_trainings_kept(todo, ckpts, steps)):
                workers = jobs or default_workers(len(todo))
                run_jobs(todo, workers, bar, name="train")
        finally:
            bar.close()
    return {(name, s): ckpts[_run_key(name, s)] for name, s in runs}


def _train_stage(plan: Experiment, dataset: Path, stages: _Stages, progress: bool) -> dict:
    """Every (configuration, seed) trained or from the cache, side by side in the worker pool:
    their checkpoints' paths."""
    preset, runs = plan.preset, plan.runs
    steps = PRESETS[preset]["steps"]
    jobs, cached_runs, ckpts = _train_jobs(runs, preset, dataset, plan.device, plan.retrain)
    todo = [j for j in jobs if j.done < j.size]  # finished (cached or published): not counted
    total = sum(j.size for j in todo)
    bar = stages.start("train", len(runs), progress and bool(todo), total=total, unit="step")
    if not todo and progress:
        announce(f"train: all {len(runs)} policies are {_whence(jobs, ckpts)}; nothing to train")
    # Trainings on an accelerator share it one after another; CPU trainings take a core each.
    with keeping(_trainings_kept(todo, ckpts, steps)):
        run_jobs(todo, plan.workers if plan.device == "cpu" else 1, bar, name="train")
    checkpoints = {(name, s): ckpts[_run_key(name, s)] for name, s in runs}
    for run in runs:
        wall = load_checkpoint(checkpoints[run])["wall_s"]
        stages.item("train", wall, run in cached_runs)
    stages.finish("train", bar)
    trained = sum(steps - j.done for j in jobs)  # steps computed by this run
    if trained:  # the stage's aggregate throughput, everything included
        batch = PRESETS[preset]["batch_size"]
        stages.record["train"]["samples_per_s"] = trained * batch / stages.record["train"]["wall_s"]
    return checkpoints


def _whence(jobs: list[Job], ckpts: dict[str, Path]) -> str:
    """ "published", "in the cache" or "published or in the cache": where finished runs are."""
    kinds = {ckpts[j.key].parent.parent.name == "published" for j in jobs}
    return {frozenset({True}): "published", frozenset({False}): "in the cache"}.get(
        frozenset(kinds), "published or in the cache"
    )


def _evaluate_stage(
    plan: Experiment, dataset: Path, checkpoints: dict, stages: _Stages, progress: bool
) -> tuple[dict[str, list[dict]], dict[str, list[dict]], dict, Path, dict[str, dict]]:
    """Every checkpoint's evaluation and unseen-level study (together its directive response)
    and the showcase rollouts (each computed, cached or published), independent of each other,
    in one pool: (evaluations and unseen studies per configuration, one per training seed;
    showcase result; its folder; every evaluation and study by its cache file's name).

    One pool rather than one per stage, so that no core waits at a stage's end. The evaluations
    are queued first and the unseen studies, each of which reads its checkpoint's evaluation
    (the trained levels' line) from the cache, after them in the same order; the short showcase
    last.
    """
    settings, published = plan.settings, plan.published_evaluations
    order = sorted(plan.runs, key=lambda run: run[0] != "bimode")  # Bi-MoDe's first, stable
    grid = [
        Job(
            _run_key(name, s),
            _evaluate_job,
            (str(checkpoints[(name, s)]), str(dataset), settings, published),
        )
        for name, s in order
    ]
    unseen_jobs = [
        Job(
            f"unseen {_run_key(name, s)}",
            _unseen_job,
            (str(checkpoints[(name, s)]), str(dataset), settings, published),
        )
        for name, s in order
    ]
    bimode = str(checkpoints[("bimode", 0)])
    showcase = Job("showcase", _showcase_job, (bimode, str(dataset), settings))
    explorer = Job("explorer", _explorer_job, (bimode, str(dataset), settings, published))
    jobs = [*grid, *unseen_jobs, showcase, explorer]

    def stored(job: Job, kind: str) -> bool:
        """Whether the job's result is in the cache, or (``published``) published."""
        path = evaluation_path(job.args[0], dataset, settings, kind)
        return path.is_file() or (
            published and find_published_evaluation(path.name, plan.preset) is not None
        )

    cached = {j.key for j in grid if stored(j, "grid")}
    explorer_file = f"{explorer_key(bimode, dataset, settings)}-explorer.json"
    if cache.path("evaluations", explorer_file).is_file() or (
        published and find_published_evaluation(explorer_file, plan.preset) is not None
    ):
        cached.add("explorer")
    cached |= {j.key for j in unseen_jobs if stored(j, "unseen")}
    bar = stages.start("evaluate", len(grid), progress, total=len(jobs), desc="evaluate + unseen")
    measured: list[str] = []  # the jobs this run finished (each cached as it ends)

    def kept() -> str | None:
        n = len(measured)
        studies = "evaluations, unseen levels, showcase, explorer"
        what = f"{n} of the {len(jobs)} rollout studies ({studies})"
        return f"{what} in {cache_root()}" if n else None

    def ended(key: str, result) -> None:
        from_cache = key in cached or (key == "showcase" and result[2])
        if not from_cache:  # measured here, so cached as it ended
            measured.append(key)

    with keeping(covering(kept)):
        results = run_jobs(jobs, plan.workers, bar, on_result=ended)
    evaluations: dict[str, list[dict]] = {name: [] for name in DISPLAY_NAMES}
    unseen: dict[str, list[dict]] = {name: [] for name in DISPLAY_NAMES}
    for name, s in plan.runs:
        result = results[_run_key(name, s)]
        evaluations[name].append(result)
        unseen[name].append(results[f"unseen {_run_key(name, s)}"])
        stages.item("evaluate", result["wall_s"], _run_key(name, s) in cached)
    by_file = {}  # each evaluation and unseen study under its cache file's name, to publish
    for name, s in plan.runs:
        path = str(checkpoints[(name, s)])
        by_file[evaluation_path(path, dataset, settings, "grid").name] = results[_run_key(name, s)]
        by_file[evaluation_path(path, dataset, settings, "unseen").name] = results[
            f"unseen {_run_key(name, s)}"
        ]
    show, show_dir, show_cached = results["showcase"]
    by_file[explorer_file] = results["explorer"]  # published beside the evaluations
    stages.finish("evaluate", bar)
    stages.beside(
        "unseen",
        "evaluate",
        [u["wall_s"] for us in unseen.values() for u in us],
        sum(j.key in cached for j in unseen_jobs),
    )
    stages.beside("showcase", "evaluate", [show["wall_s"]], int(show_cached))
    stages.beside("explorer", "evaluate", [0.0], int("explorer" in cached))
    return evaluations, unseen, show, Path(show_dir), by_file


#: What ``metrics.json`` keeps of each evaluation.
METRICS_KEYS = (
    "tsr",
    "successes",
    "n",
    "three_strokes",
    "axes",
    "interference",
    "settings",
    "checkpoint_sha256",
    "config",
    "wall_s",
)


def _report(
    plan: Experiment,
    demos,
    evaluations: dict,
    unseen: dict,
    show: dict,
    show_dir: Path,
    explorer: dict,
    folder: Path,
) -> tuple[dict, dict]:
    """Table II's record, its markdown, the figures, the showcase's meshcat pages and
    ``metrics.json``, written into ``folder``: (record, the files written)."""
    import matplotlib.pyplot as plt

    from ..plots.results import (
        plot_adherence_grid,
        plot_interference,
        plot_profiles,
        plot_response,
        plot_seed_spread,
        plot_unseen,
    )

    demo_interference = interference(demonstration_rows(demos), dataset_reference(demos))
    responses = {
        name: [response_of(e, u) for e, u in zip(evs, unseen[name], strict=True)]
        for name, evs in evaluations.items()
    }
    record = table(evaluations, demonstrations=demo_interference, responses=responses)
    record.update(
        preset=plan.preset,
        seeds=list(range(plan.seeds)),
        settings=plan.settings.to_dict(),
        dataset_key=demos.manifest["dataset_key"],
        unseen=[{k: u[k] for k in ("levels", "axes", "trained")} for u in unseen["bimode"]],
    )
    reference = record["reference"]
    files = {}
    figures = {
        "adherence.png": plot_adherence_grid(evaluations, reference),
        "profiles.png": plot_profiles(demos.episodes, show["traces"]),
        "seeds.png": plot_seed_spread(record),
        "unseen.png": plot_unseen(unseen["bimode"], evaluations["bimode"], reference),
        "response.png": plot_response(responses, reference),
        "interference.png": plot_interference(record),
    }
    for fname, fig in figures.items():
        files[fname] = save_figure(fig, folder / fname)
        plt.close(fig)
    # The sliders of the static book: every grid point one rollout (ui.explorer).
    files["explorer.html"] = atomic_write(folder / "explorer.html", explorer_html(explorer))
    for html in sorted(show_dir.glob("rollout_force_*.html")):
        with open(html, "rb") as src:
            files[html.name] = atomic_write(folder / html.name, src.read())
    files["table.md"] = atomic_write(
        folder / "table.md",
        f"# Reproduced experiment: preset `{plan.preset}`\n\n"
        + (QUICK_NOTE if plan.preset == "quick" else "")
        + markdown(record)
        + "\n## Unseen directive levels (Bi-MoDe)\n\n"
        + unseen_markdown(unseen["bimode"]),
    )
    files["table.json"] = write_json(folder / "table.json", record, strict=True)
    metrics = {
        f"{name}-s{e['train_seed']}": {k: e[k] for k in METRICS_KEYS}
        for name, evs in evaluations.items()
        for e in evs
    }
    files["metrics.json"] = write_json(folder / "metrics.json", metrics, strict=True)
    return record, files


def _sha(path: Path) -> str:
    return sha256_file(path)


def load_results(folder: str | os.PathLike) -> dict:
    """A written reproduction (``table.json`` and ``provenance.json`` of ``folder``)."""
    folder = Path(folder)
    path = folder / "table.json"
    if not path.is_file():
        raise ValueError(f"{path}: no reproduced results there (run `bimode-edu reproduce`)")
    record = json.loads(path.read_text())
    prov = folder / "provenance.json"
    record["provenance"] = json.loads(prov.read_text()) if prov.is_file() else None
    return record
