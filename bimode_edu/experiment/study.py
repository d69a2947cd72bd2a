"""The ablation that teaches: the training inputs as a third factor, intervals over training
seeds, and a z_u that carries information (``bimode-edu reproduce --study``).

Two studies beside the 2 x 2 ablation of :mod:`~bimode_edu.experiment.reproduce`:

* ``inputs``: the four configurations trained with the paper's inputs (the follower's recorded
  state as it is) and with ours (noise on the torque inputs, a scale on the velocity inputs, a
  shift of the wiping radius: the departures against copycat inputs), on the same code, dataset
  and evaluation protocol, :data:`STUDY_SEEDS` training seeds each;
* ``zu``: the decoder-conditioned configuration (Bi-MoDe's decoder, with z_u) trained with z_u's
  KL weight :data:`ZU_KL_WEIGHTS` (the paper's 0.3, then decades below it, chosen before any
  measurement), its posterior measured, and its rollouts with z_u = 0 (the paper's inference) and
  with z_u drawn from the prior, the mismatch the paper's ablation assumes.

Every number comes from the cache (or the published study) and is reproducible with one command;
the intervals are in :mod:`~bimode_edu.evaluation.stats`.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..data.collect import ensure_dataset
from ..data.dataset import load_dataset
from ..evaluation import stats
from ..evaluation.protocol import (
    EvaluationSettings,
    cached_result,
    ensure_evaluation,
    ensure_unseen,
    evaluation_name_key,
    response_of,
)
from ..evaluation.results import DISPLAY_NAMES, PAPER_TABLE_II
from ..learning.mismatch import zu_mismatch
from ..learning.model import PolicyConfig
from ..learning.policy import (
    check_published,
    find_published,
    find_published_evaluation,
    finished,
    policy_digest,
    published_dirs,
    read_listed,
)
from ..learning.train import policy_dir
from ..runtime import cache, presets
from ..runtime.files import provenance, write_json
from ..runtime.pool import Job, default_workers, run_jobs
from ..runtime.records import RUNS_FORMAT, check_runs
from ..runtime.settings import about, announce, bar_disable

#: Training seeds per cell of the inputs study (the main ablation uses 0..2 of them).
STUDY_SEEDS = 5
#: The two settings of the training inputs: ours (PolicyConfig's defaults) and the paper's.
INPUTS = {
    "ours": {},
    "paper": {"torque_noise": 0.0, "velocity_scale_noise": 0.0, "radius_shift": 0.0},
}
#: z_u's KL weights of the zu study: the paper's (the same as z_c's), then decades below.
ZU_KL_WEIGHTS = (0.3, 0.03, 0.003)
ZU_CONFIGURATION = "decoder-conditioned"
ZU_SEEDS = 3
CONFIGURATIONS = ("baseline", "no-zu", "decoder-conditioned", "bimode")


def inputs_config(name: str, inputs: str, preset: str = "cpu") -> PolicyConfig:
    """One configuration trained with one setting of the training inputs."""
    return PolicyConfig.named(name, preset, **INPUTS[inputs])


def zu_config(w_kl_u: float, preset: str = "cpu") -> PolicyConfig:
    """The zu study's configuration at one z_u KL weight (the paper's 0.3: the default config)."""
    extra = {} if w_kl_u == PolicyConfig.w_kl else {"w_kl_u": w_kl_u}
    return PolicyConfig.named(ZU_CONFIGURATION, preset, **extra)


@dataclass(frozen=True)
class Run:
    """One training of the studies: its label, configuration and seed, and where it belongs."""

    label: str
    config: PolicyConfig
    seed: int
    inputs: str  # "ours" or "paper"
    w_kl_u: float  # z_u's KL weight (the paper's: w_kl)

    @property
    def in_inputs_study(self) -> bool:
        return self.label.split(" ")[1] in INPUTS

    @property
    def in_zu_study(self) -> bool:
        return (
            self.config.name == ZU_CONFIGURATION and self.inputs == "ours" and self.seed < ZU_SEEDS
        )


def study_runs(preset: str = "cpu", seeds: int = STUDY_SEEDS) -> list[Run]:
    """Every training of both studies, the inputs study first (seed-major), then the zu study's
    that the inputs study does not already hold (its w_kl_u = 0.3 runs are the inputs study's);
    ``seeds`` training seeds per cell (the zu study: at most :data:`ZU_SEEDS`)."""
    if not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds = {seeds!r}: expected a whole number of training seeds >= 1")
    runs = []
    for seed in range(seeds):
        for inputs in INPUTS:
            for name in CONFIGURATIONS:
                config = inputs_config(name, inputs, preset)
                label = f"{name} {inputs} inputs seed {seed}"
                runs.append(Run(label, config, seed, inputs, PolicyConfig.w_kl))
    for w in ZU_KL_WEIGHTS:
        for seed in range(min(ZU_SEEDS, seeds)):
            config = zu_config(w, preset)
            if any(r.config == config and r.seed == seed for r in runs):
                continue
            runs.append(
                Run(f"{ZU_CONFIGURATION} w_kl_u {w:g} seed {seed}", config, seed, "ours", w)
            )
    return runs


def train_job(config: dict, seed: int, report=None) -> str:
    """Worker: one study training (cached, or trained)."""
    from ..learning.train import ensure_policy

    config = PolicyConfig.from_dict(config)
    demos = presets.DEMOS_PER_CONDITION[config.preset]
    return str(ensure_policy(config, seed, demos, progress=False, report=report))


STUDY_FORMAT = RUNS_FORMAT  # (study.json and runs.json share it)
#: The factors of the 2 x 2 ablation, as the configurations that have them.
HAS = {
    "decoder conditioning": {"decoder-conditioned", "bimode"},
    "no z_u": {"no-zu", "bimode"},
}
#: The comparisons the paper makes: each configuration against Bi-MoDe.
AGAINST = "bimode"
AXES = ("physical", "temporal")


#: What is measured of each study run (job kind -> the evaluation's file kind; "prior": the
#: grid with z_u drawn from the prior; "posterior": z_u's posterior and its mismatch).
FILE_KIND = {"grid": "grid", "unseen": "unseen", "prior": "grid", "posterior": "posterior"}
RUNS_FILE = "runs.json"
VERDICTS = ("holds", "reversed", "not resolved")


def _measurements(run: Run) -> tuple[str, ...]:
    """The measurements the studies need of one run."""
    kinds = ("grid", "unseen") if run.in_inputs_study else ("grid",)
    return kinds + (("prior", "posterior") if run.in_zu_study else ())


def _evaluate_job(checkpoint: str, dataset: str, settings, report=None) -> dict:
    """Worker: one 45-rollout evaluation of a study policy, measured and cached."""
    return ensure_evaluation(checkpoint, dataset, settings, published=False)


def _unseen_job(checkpoint: str, dataset: str, settings, report=None) -> dict:
    """Worker: the unseen levels of a study policy, measured and cached."""
    return ensure_unseen(checkpoint, dataset, settings=settings, published=False)


def _posterior_job(checkpoint: str, dataset: str, path: str, preset: str, report=None) -> dict:
    """Worker: z_u's posterior and its train/inference mismatch of one policy, cached."""
    return cached_result(Path(path), lambda: zu_mismatch(checkpoint, dataset), preset, False)


def run_study(
    preset: str = "cpu",
    out: str | Path = "results",
    progress: bool = True,
    jobs: int | None = None,
    published_evaluations: bool = False,
    command: str | None = None,
    seeds: int = STUDY_SEEDS,
) -> dict:
    """Both studies: train what the cache lacks, evaluate every policy (45 rollouts, the unseen
    levels, the directive response; in the zu study also with z_u drawn from the prior), measure
    z_u's posterior, and write ``out/<preset>-study/``: ``study.md``, ``study.json`` (every
    interval and verdict), the figures, and the evaluations with their index (``policies/``).

    ``published_evaluations``: use the measurements published with the study (the committed
    run's, found by each policy's digest) wherever this machine has not measured them; a run
    whose checkpoint is not in the cache is then not trained either (the study's policies are
    not published: 34 of 1.6 MB each), so the tables are rebuilt in minutes.

    ``seeds``: training seeds per cell (default :data:`STUDY_SEEDS`); fewer is a first look whose
    intervals, at one seed, cover the rollouts only."""
    presets.check(preset)
    check_published(preset)  # a damaged published file is named before any work
    started = time.perf_counter()
    folder = Path(out) / f"{preset}-study"
    dataset = ensure_dataset(presets.DEMOS_PER_CONDITION[preset], progress=progress)
    demos = load_dataset(dataset)
    runs = study_runs(preset, seeds)
    settings = EvaluationSettings(**presets.EVALUATION[preset])
    by_kind = {"grid": settings, "unseen": settings, "prior": replace(settings, zu="prior")}
    published = published_runs(preset) if published_evaluations else {}
    checkpoints = {r.label: policy_dir(r.config, r.seed, dataset) / "checkpoint.pt" for r in runs}
    digests: dict[str, str] = {}
    for r in runs:
        if finished(checkpoints[r.label]):
            digests[r.label] = policy_digest(checkpoints[r.label])
        elif r.label in published:
            digests[r.label] = published[r.label]["digest"]
    # a published policy is installed where the cache keeps published ones: its path, not ours
    todo = [r for r in runs if r.label not in digests]
    line = cost_line(todo, checkpoints, preset, jobs)
    if line:
        announce(line)
    trained = _train(todo, {r.label: checkpoints[r.label] for r in todo}, preset, progress, jobs)
    checkpoints.update({label: Path(path) for label, path in trained.items()})
    for r in runs:
        if r.label not in digests:
            digests[r.label] = policy_digest(checkpoints[r.label])

    results, names, work = {}, {}, []
    for kind in FILE_KIND:  # every grid first: an unseen study reads its grid's rows
        for r in runs:
            if kind not in _measurements(r):
                continue
            key = f"{kind} {r.label}"
            file_kind = FILE_KIND[kind]
            key_digest = evaluation_name_key(
                digests[r.label], dataset.name, by_kind.get(kind), file_kind
            )
            names[key] = f"{key_digest}-{file_kind}.json"
            path = cache.path("evaluations", names[key])
            found = json.loads(path.read_text()) if path.is_file() else None
            if found is None and published_evaluations:
                found = find_published_evaluation(names[key], preset)
            if found is not None:
                results[key] = found
                continue
            ckpt = checkpoints[r.label]
            if not finished(ckpt):
                raise ValueError(
                    f"the published study has no {kind} measurement of {r.label} "
                    f"({names[key]}) and its policy is not in the cache: run "
                    "`bimode-edu reproduce --study` without --published-evaluations to train "
                    "and measure it"
                )
            args = (str(ckpt), str(dataset))
            if kind == "posterior":
                work.append(Job(key, _posterior_job, (*args, str(path), preset)))
            elif kind == "unseen":
                work.append(Job(key, _unseen_job, (*args, by_kind[kind])))
            else:
                work.append(Job(key, _evaluate_job, (*args, by_kind[kind])))
    if work:
        bar = tqdm(
            total=len(work), desc="study evaluate", unit="item", disable=bar_disable(progress)
        )
        try:
            results.update(run_jobs(work, jobs or default_workers(len(work)), bar, name="study"))
        finally:
            bar.close()
    record = analyse(runs, results, demos, seeds)
    measured_here = {j.key for j in work}
    record["provenance"] = {
        **provenance(),
        "command": command or " ".join(sys.argv),
        "preset": preset,
        "dataset_key": demos.manifest["dataset_key"],
        "evaluation": settings.to_dict(),
        "published_evaluations": published_evaluations,
        "measured_here": len(measured_here),
        "read": len(results) - len(measured_here),
        "policies": {
            r.label: {
                "cache": checkpoints[r.label].parent.name,
                "configuration": r.config.name,
                "inputs": r.inputs,
                "w_kl_u": r.w_kl_u,
                "seed": r.seed,
                "digest": digests[r.label],
            }
            for r in runs
        },
        "wall_s": time.perf_counter() - started,
    }
    _write(folder, record, results, names)
    return record


def published_runs(preset: str) -> dict[str, dict]:
    """The study runs whose measurements are published (label -> its provenance entry, with
    the policy's digest that the evaluations' names are keyed by); empty where none are."""
    for root in published_dirs(preset):
        path = root / RUNS_FILE
        if path.is_file():
            record = read_listed(root, RUNS_FILE, "files")
            if record is None:
                raise ValueError(
                    f"{path}: not listed in {root / 'index.json'} (its SHA-256 is checked there)"
                )
            return dict(check_runs(record, path, STUDY_FORMAT))
    return {}


def published_seeds(preset: str) -> int | None:
    """The training seeds per cell of the study published for ``preset`` (what
    ``run_study(preset, published_evaluations=True, seeds=...)`` rebuilds in minutes), or None
    where no study is published."""
    runs = published_runs(preset)
    seeds = [p["seed"] for p in runs.values() if p["inputs"] == "paper"]
    return max(seeds) + 1 if seeds else None


#: The most training seeds per cell a study takes: 12 would resolve most comparisons (the
#: engineering notes); a hundred is weeks of training on a laptop.
MAX_STUDY_SEEDS = 100


def check_study_seeds(seeds: int, preset: str) -> int:
    """``seeds`` per cell if a study can take them, else one line saying what it would cost."""
    if not 1 <= seeds <= MAX_STUDY_SEEDS:
        n = len(study_runs(preset, min(max(seeds, 1), 1000)))
        cost = ""
        step_s = presets.STEP_S.get(preset)
        if step_s is not None:
            steps = presets.MODEL[preset]["steps"]
            cost = f", {about(n * steps * step_s / (os.cpu_count() or 1))} of training here"
        raise ValueError(
            f"--study-seeds {seeds}: expected 1 to {MAX_STUDY_SEEDS} ({seeds} seeds per cell "
            f"would be {n} trainings{cost})"
        )
    return seeds


def cost_line(
    todo: list[Run], checkpoints: dict[str, Path], preset: str, jobs: int | None
) -> str | None:
    """What the study is about to train and measure, about how long it takes on this machine
    (the preset's measured step and measurement times, the workers its cores give), and how to
    stop and resume it; None where nothing is to be trained."""
    fresh = [r for r in todo if not find_published(checkpoints[r.label].parent.name, preset)]
    if not fresh:
        return None
    workers = jobs or default_workers(len(fresh))
    what = (
        f"the study trains {len(fresh)} polic{'y' if len(fresh) == 1 else 'ies'} "
        f"({fresh[0].config.steps} steps each) and measures them"
    )
    step_s, measure_s = presets.STEP_S.get(preset), presets.EVALUATE_S.get(preset)
    if step_s is None or measure_s is None:  # (no measured time: the paper's GPU preset)
        how_long = f" on {workers} worker{'s' if workers > 1 else ''}"
    else:
        seconds = sum(r.config.steps * step_s + len(_measurements(r)) * measure_s for r in fresh)
        how_long = (
            f": {about(seconds / workers)} on {workers} worker{'s' if workers > 1 else ''} "
            f"of this machine's {os.cpu_count()} cores"
        )
    return (
        f"{what}{how_long}. Ctrl-C stops it, keeping every finished training and measurement; "
        "the same command goes on from there"
    )


def _train(
    runs: list[Run], checkpoints: dict[str, Path], preset: str, progress: bool, jobs: int | None
) -> dict[str, str]:
    """Train ``runs`` in the pool (each resumes where the cache holds part of it, and a published
    policy of the same configuration, seed and dataset stands in, counted as no steps on the bar);
    label -> its checkpoint."""
    todo = [
        Job(
            r.label,
            train_job,
            (r.config.to_dict(), r.seed),
            size=0 if find_published(checkpoints[r.label].parent.name, preset) else r.config.steps,
        )
        for r in runs
    ]
    if todo:
        total = sum(j.size for j in todo)
        bar = tqdm(total=total, desc="study train", unit="step", disable=bar_disable(progress))
        try:
            return run_jobs(todo, jobs or default_workers(len(todo)), bar, name="study train")
        finally:
            bar.close()
    return {}


def _cells(runs: list[Run], results: dict, inputs: str) -> dict[str, list[list[dict]]]:
    """One input setting's cells: configuration -> each training seed's rollout rows."""
    cells: dict[str, list] = {name: [] for name in CONFIGURATIONS}
    for r in runs:
        if r.in_inputs_study and r.inputs == inputs:
            cells[r.config.name].append(results[f"grid {r.label}"]["rows"])
    return cells


def _paper_difference(has_a: set[str], has_b: set[str] | None, axis: str) -> float:
    """The paper's Table II difference: mean MDE of the configurations ``has_a`` minus that of
    ``has_b`` (default: all the others)."""
    b = has_b if has_b is not None else {n for n in CONFIGURATIONS if n not in has_a}
    table = PAPER_TABLE_II
    return float(
        np.mean([table[n][axis]["mde"] for n in has_a])
        - np.mean([table[n][axis]["mde"] for n in b])
    )


def analyse(runs: list[Run], results: dict, demos, seeds: int = STUDY_SEEDS) -> dict:
    """Every interval, difference, main effect and verdict of both studies."""
    from ..evaluation.protocol import dataset_reference

    reference = {k: v.to_dict() for k, v in dataset_reference(demos).items()}
    table, claims, effects = {}, [], {}
    for inputs in INPUTS:
        sampler = stats.Resampler(_cells(runs, results, inputs), reference)
        table[inputs] = {
            name: {
                f"{axis or 'task'} {metric}": sampler.summary(name, axis, metric)
                for axis, metric in stats.METRICS
            }
            for name in CONFIGURATIONS
        }
        effects[inputs] = {
            factor: {axis: sampler.main_effect(has, axis, "mde") for axis in AXES}
            for factor, has in HAS.items()
        }
        for axis in AXES:
            for name in CONFIGURATIONS:
                if name == AGAINST:
                    continue
                ours = sampler.difference(name, AGAINST, axis, "mde")
                paper = _paper_difference({name}, {AGAINST}, axis)
                claim = f"{DISPLAY_NAMES[name]} minus Bi-MoDe"
                claims.append(_claim(inputs, claim, axis, paper, ours))
            for factor, has in HAS.items():
                ours = effects[inputs][factor][axis]
                paper = _paper_difference(has, None, axis)
                claims.append(_claim(inputs, f"main effect of {factor}", axis, paper, ours))
    both = stats.Resampler(
        {f"{n} {i}": _cells(runs, results, i)[n] for i in INPUTS for n in CONFIGURATIONS},
        reference,
    )
    ours_cells = {f"{n} ours" for n in CONFIGURATIONS}
    inputs_effect = {axis: both.main_effect(ours_cells, axis, "mde") for axis in AXES}
    responses = {
        inputs: {
            name: [
                response_of(results[f"grid {r.label}"], results[f"unseen {r.label}"])
                for r in runs
                if r.in_inputs_study and r.inputs == inputs and r.config.name == name
            ]
            for name in CONFIGURATIONS
        }
        for inputs in INPUTS
    }
    return {
        "format": STUDY_FORMAT,
        "seeds": seeds,
        "draws": stats.DRAWS,
        "coverage": stats.COVERAGE,
        "reference": reference,
        "table": table,
        "main_effects": effects,
        "inputs_effect": inputs_effect,
        "claims": claims,
        "zu": _zu_analysis(runs, results, reference),
        "responses": responses,
    }


def _claim(inputs: str, claim: str, axis: str, paper: float, ours: dict) -> dict:
    return {
        "inputs": inputs,
        "claim": claim,
        "axis": axis,
        "paper": paper,
        **ours,
        "verdict": stats.verdict(paper, ours),
        "verdict_over_seeds": stats.verdict(paper, ours, "seed_resolved"),
    }


def _zu_analysis(runs: list[Run], results: dict, reference: dict) -> dict:
    """Per z_u KL weight: the posterior (z_u's KL to the prior, the spread of its mean, its
    sigma) and the MDE with z_u = 0 against z_u drawn from the prior, over ZU_SEEDS seeds."""
    out = {}
    by_weight = {
        f"{w:g}": [
            results[f"grid {r.label}"]["rows"] for r in runs if r.in_zu_study and r.w_kl_u == w
        ]
        for w in ZU_KL_WEIGHTS
    }
    weights = stats.Resampler(by_weight, reference)
    paper = f"{PolicyConfig.w_kl:g}"
    for w in ZU_KL_WEIGHTS:
        chosen = [r for r in runs if r.in_zu_study and r.w_kl_u == w]
        zero = [results[f"grid {r.label}"]["rows"] for r in chosen]
        prior = [results[f"prior {r.label}"]["rows"] for r in chosen]
        sampler = stats.Resampler({"zero": zero, "prior": prior}, reference)
        posterior = [results[f"posterior {r.label}"] for r in chosen]
        keys = ("kl_u", "kl_c", "zu_spread", "zu_sigma", "shift")
        out[f"{w:g}"] = {
            "w_kl_u": w,
            "seeds": len(chosen),
            "posterior": {k: [p[k] for p in posterior] for k in keys},
            "mde": {
                mode: {axis: sampler.summary(mode, axis, "mde") for axis in AXES}
                for mode in ("zero", "prior")
            },
            "prior_minus_zero": {
                axis: sampler.difference("prior", "zero", axis, "mde") for axis in AXES
            },
            "tsr": {mode: sampler.summary(mode, None, "tsr") for mode in ("zero", "prior")},
            # z_u = 0 at this weight minus at the paper's: what a z_u that carries costs
            "minus_paper_weight": {
                axis: weights.difference(f"{w:g}", paper, axis, "mde") for axis in AXES
            },
        }
    return out


def _write(folder: Path, record: dict, results: dict, names: dict[str, str]) -> None:
    """study.json, study.md, the figures, and the measurements published beside them
    (``policies/``: the evaluations, their index, and ``runs.json``, each run's digest)."""
    import matplotlib.pyplot as plt

    from ..learning.policy import publish
    from ..plots.study import plot_factor_effects, plot_main_effects, plot_zu
    from ..runtime.files import atomic_write, save_figure

    runs = {"format": STUDY_FORMAT, "policies": record["provenance"]["policies"]}
    check_runs(runs, folder / "policies" / RUNS_FILE, STUDY_FORMAT)  # what its reader checks
    evaluations = {names[key]: results[key] for key in names}
    publish({}, folder / "policies", evaluations, files={RUNS_FILE: runs})
    figures = {"effects.png": plot_main_effects, "factors.png": plot_factor_effects}
    figures["zu.png"] = plot_zu
    for name, draw in figures.items():
        fig = draw(record)
        save_figure(fig, folder / name)
        plt.close(fig)
    write_json(folder / "study.json", record, strict=True)
    atomic_write(folder / "study.md", study_markdown(record))


def _ci(s: dict, digits: int = 3, sign: str = "") -> str:
    """``mean [lo, hi]``, or a dash where no seed has a value (a policy without a line)."""
    lo, hi = s["ci"]
    value = s.get("mean", s.get("difference", s.get("effect")))
    if not np.isfinite(value):
        return "–"
    return f"{value:{sign}.{digits}f} [{lo:{sign}.{digits}f}, {hi:{sign}.{digits}f}]"


def _percent(s: dict) -> str:
    """A success rate as ``mean % [lo, hi]``."""
    lo, hi = s["ci"]
    return f"{100 * s['mean']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"


#: How the study's markdown names an input setting.
INPUTS_WORDS = {"ours": "our training inputs", "paper": "the paper's training inputs"}


def _seed_ci(s: dict, digits: int = 3) -> str:
    """The Welch t-interval over training seeds as ``[lo, hi]``, or a dash (one seed)."""
    lo, hi = s.get("seed_ci", [float("nan")] * 2)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "–"
    return f"[{lo:+.{digits}f}, {hi:+.{digits}f}]"


def claims_markdown(record: dict) -> str:
    """The paper's comparisons (each configuration against Bi-MoDe, each factor's main effect),
    per input setting: the paper's difference, ours with its bootstrap interval and verdict, and
    the Welch t-interval over training seeds with its verdict."""
    lines = [
        "| Inputs | Claim (MDE) | Axis | Paper | Here [95 % bootstrap] | Verdict | "
        "Over seeds [95 % Welch t] | Verdict over seeds |"
    ]
    lines.append("|---|---|---|:-:|:-:|---|:-:|---|")
    for c in record["claims"]:
        over_seeds = c.get("verdict_over_seeds", "–") if record["seeds"] > 1 else "–"
        lines.append(
            f"| {c['inputs']} | {c['claim']} | {c['axis']} | {c['paper']:+.3f} | "
            f"{_ci(c, sign='+')} | {c['verdict']} | {_seed_ci(c)} | {over_seeds} |"
        )
    return "\n".join(lines) + "\n"


def verdict_counts(record: dict, key: str = "verdict") -> dict[str, dict[str, int]]:
    """inputs -> verdict -> how many of the paper's claims got it (``key``: "verdict", the
    bootstrap's, or "verdict_over_seeds", the t-interval's)."""
    counts: dict[str, dict[str, int]] = {}
    for c in record["claims"]:
        row = counts.setdefault(c["inputs"], {v: 0 for v in VERDICTS})
        row[c.get(key, "not resolved")] += 1
    return counts


def study_markdown(record: dict) -> str:
    """The study's tables: Table II per input setting with intervals, the claims and their
    verdicts, the training inputs as a factor, and the zu study."""
    lines = [
        "# The ablation that teaches: training inputs, intervals, and z_u",
        "",
        f"{record['seeds']} training seed{'s' if record['seeds'] > 1 else ''} per cell; 95 % "
        "stratified bootstrap intervals over "
        f"training seeds and rollouts ({record['draws']} draws). A difference is resolved when "
        "its interval excludes 0.",
        "",
    ]
    if record["seeds"] < 2:
        lines += [
            "**One training seed: these intervals cover the rollouts only, not a second "
            "training; no verdict here is about training seeds.**",
            "",
        ]
    else:
        lines += [
            f"With {record['seeds']} seeds the bootstrap's seed level is narrow (it resamples "
            "the seeds from themselves), so each claim also gets a Welch t-interval over the "
            "training seeds alone; a claim is settled here only where both resolve it.",
            "",
        ]
    head = "| Configuration | TSR (% of rollouts) | Physical MDE ↓ | Temporal MDE ↓ | "
    head += "Physical slope | Temporal slope |"
    for inputs, rows in record["table"].items():
        lines += [f"## Table II with {INPUTS_WORDS[inputs]}", "", head]
        lines.append("|---|:-:|:-:|:-:|:-:|:-:|")
        for name, m in rows.items():
            lines.append(
                f"| {DISPLAY_NAMES[name]} | {_percent(m['task tsr'])} | {_ci(m['physical mde'])} | "
                f"{_ci(m['temporal mde'])} | {_ci(m['physical slope_ratio'])} | "
                f"{_ci(m['temporal slope_ratio'])} |"
            )
        lines.append("")
    lines += ["## The paper's claims, here", "", claims_markdown(record)]
    lines += ["## The training inputs as a factor (ours minus the paper's, mean MDE)", ""]
    lines += [
        "| Axis | MDE difference [95 % bootstrap] | Resolved | Over seeds [95 % Welch t] | "
        "Resolved over seeds |",
        "|---|:-:|:-:|:-:|:-:|",
    ]
    for axis, e in record["inputs_effect"].items():
        over = ("yes" if e.get("seed_resolved") else "no") if record["seeds"] > 1 else "–"
        lines.append(
            f"| {axis} | {_ci(e, sign='+')} | {'yes' if e['resolved'] else 'no'} | "
            f"{_seed_ci(e)} | {over} |"
        )
    lines += ["", "## z_u's KL weight (decoder conditioned, our inputs)", ""]
    lines.append(
        "| w_kl_u | KL of z_u | spread of z_u's mean | temporal MDE, z_u = 0 | temporal MDE, "
        "z_u ~ prior | prior − 0, temporal | physical MDE, z_u = 0 | physical MDE, z_u ~ prior | "
        "prior − 0, physical |"
    )
    lines.append("|---|:-:|:-:|:-:|:-:|:-:|:-:|:-:|:-:|")
    for w, z in record["zu"].items():
        post = z["posterior"]
        lines.append(
            f"| {w} | {np.mean(post['kl_u']):.3f} | {np.mean(post['zu_spread']):.3f} | "
            f"{_ci(z['mde']['zero']['temporal'])} | {_ci(z['mde']['prior']['temporal'])} | "
            f"{_ci(z['prior_minus_zero']['temporal'], sign='+')} | "
            f"{_ci(z['mde']['zero']['physical'])} | {_ci(z['mde']['prior']['physical'])} | "
            f"{_ci(z['prior_minus_zero']['physical'], sign='+')} |"
        )
    lines += [
        "",
        "What a z_u that carries costs: MDE with z_u = 0 at each weight minus at the paper's "
        f"({PolicyConfig.w_kl:g}).",
        "",
        "| w_kl_u | temporal [95 % bootstrap] | over seeds [Welch t] | physical [95 % bootstrap] "
        "| over seeds [Welch t] |",
        "|---|:-:|:-:|:-:|:-:|",
    ]
    for w, z in record["zu"].items():
        d = z.get("minus_paper_weight")
        if d is None or w == f"{PolicyConfig.w_kl:g}":
            continue
        lines.append(
            f"| {w} | {_ci(d['temporal'], sign='+')} | {_seed_ci(d['temporal'])} | "
            f"{_ci(d['physical'], sign='+')} | {_seed_ci(d['physical'])} |"
        )
    return "\n".join(lines) + "\n"
