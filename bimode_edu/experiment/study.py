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
    ensure_evaluation,
    ensure_unseen,
    evaluation_path,
    response_of,
)
from ..evaluation.results import DISPLAY_NAMES, PAPER_TABLE_II
from ..learning.mismatch import zu_mismatch
from ..learning.model import PolicyConfig
from ..learning.policy import finished, policy_digest
from ..learning.train import policy_dir
from ..runtime import presets
from ..runtime.files import provenance, write_json
from ..runtime.pool import Job, default_workers, run_jobs
from ..runtime.settings import bar_disable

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


def study_runs(preset: str = "cpu") -> list[Run]:
    """Every training of both studies, the inputs study first (seed-major), then the zu study's
    that the inputs study does not already hold (its w_kl_u = 0.3 runs are the inputs study's)."""
    runs = []
    for seed in range(STUDY_SEEDS):
        for inputs in INPUTS:
            for name in CONFIGURATIONS:
                config = inputs_config(name, inputs, preset)
                label = f"{name} {inputs} inputs seed {seed}"
                runs.append(Run(label, config, seed, inputs, PolicyConfig.w_kl))
    for w in ZU_KL_WEIGHTS:
        for seed in range(ZU_SEEDS):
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

    return str(ensure_policy(PolicyConfig.from_dict(config), seed, progress=False, report=report))


STUDY_FORMAT = "bimode-edu-study/1"
#: The factors of the 2 x 2 ablation, as the configurations that have them.
HAS = {
    "decoder conditioning": {"decoder-conditioned", "bimode"},
    "no z_u": {"no-zu", "bimode"},
}
#: The comparisons the paper makes: each configuration against Bi-MoDe.
AGAINST = "bimode"
AXES = ("physical", "temporal")


def _evaluate_job(checkpoint: str, dataset: str, settings, published: bool, report=None):
    """Worker: one evaluation of the study (cached, or published)."""
    return ensure_evaluation(checkpoint, dataset, settings, published=published)


def _unseen_job(checkpoint: str, dataset: str, settings, published: bool, report=None):
    """Worker: one unseen-level study of the study's policies (cached, or published)."""
    return ensure_unseen(checkpoint, dataset, settings=settings, published=published)


def _mismatch_job(checkpoint: str, dataset: str, report=None) -> dict:
    """Worker: z_u's posterior and its train/inference mismatch of one policy."""
    return zu_mismatch(checkpoint, dataset)


def run_study(
    preset: str = "cpu",
    out: str | Path = "results",
    progress: bool = True,
    jobs: int | None = None,
    published_evaluations: bool = False,
    command: str | None = None,
) -> dict:
    """Both studies: train what the cache lacks, evaluate every policy (45 rollouts, the unseen
    levels, the directive response; in the zu study also with z_u drawn from the prior), measure
    z_u's posterior, and write ``out/<preset>-study/``: ``study.md``, ``study.json`` (every
    interval and verdict), the figures, and the evaluations with their index (``policies/``).
    ``published_evaluations``: read the evaluations published with the study where they fit
    these very policies, instead of rolling them out."""
    presets.check(preset)
    started = time.perf_counter()
    folder = Path(out) / f"{preset}-study"
    dataset = ensure_dataset(presets.DEMOS_PER_CONDITION[preset], progress=progress)
    demos = load_dataset(dataset)
    runs = study_runs(preset)
    checkpoints = _train(runs, dataset, progress, jobs)
    settings = EvaluationSettings(**presets.EVALUATION[preset])
    prior = replace(settings, zu="prior")
    work = []
    for run in runs:
        args = (str(checkpoints[run.label]), str(dataset))
        work.append(
            Job(f"grid {run.label}", _evaluate_job, (*args, settings, published_evaluations))
        )
        if run.in_inputs_study:
            work.append(
                Job(f"unseen {run.label}", _unseen_job, (*args, settings, published_evaluations))
            )
        if run.in_zu_study:
            work.append(
                Job(f"prior {run.label}", _evaluate_job, (*args, prior, published_evaluations))
            )
            work.append(Job(f"posterior {run.label}", _mismatch_job, args))
    bar = tqdm(total=len(work), desc="study evaluate", unit="item", disable=bar_disable(progress))
    try:
        results = run_jobs(work, jobs or default_workers(len(work)), bar, name="study")
    finally:
        bar.close()
    record = analyse(runs, results, demos)
    record["provenance"] = {
        **provenance(),
        "command": command or " ".join(sys.argv),
        "preset": preset,
        "dataset_key": demos.manifest["dataset_key"],
        "evaluation": settings.to_dict(),
        "published_evaluations": published_evaluations,
        "policies": {r.label: _policy_entry(r, checkpoints[r.label]) for r in runs},
        "wall_s": time.perf_counter() - started,
    }
    _write(folder, record, results, runs, checkpoints, dataset, settings, prior)
    return record


def _policy_entry(run: Run, checkpoint: Path) -> dict:
    """What the study's provenance keeps of one policy (they are not published: 2 MB each)."""
    return {"cache": checkpoint.parent.name, "seed": run.seed, "digest": policy_digest(checkpoint)}


def _train(runs: list[Run], dataset: Path, progress: bool, jobs: int | None) -> dict[str, Path]:
    """Every study training's checkpoint, trained in the pool where the cache lacks it."""
    paths = {r.label: policy_dir(r.config, r.seed, dataset) / "checkpoint.pt" for r in runs}
    todo = [
        Job(r.label, train_job, (r.config.to_dict(), r.seed), size=r.config.steps)
        for r in runs
        if not finished(paths[r.label])
    ]
    if todo:
        total = sum(j.size for j in todo)
        bar = tqdm(total=total, desc="study train", unit="step", disable=bar_disable(progress))
        try:
            run_jobs(todo, jobs or default_workers(len(todo)), bar, name="study train")
        finally:
            bar.close()
    return paths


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


def analyse(runs: list[Run], results: dict, demos) -> dict:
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
        "seeds": STUDY_SEEDS,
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
    }


def _zu_analysis(runs: list[Run], results: dict, reference: dict) -> dict:
    """Per z_u KL weight: the posterior (z_u's KL to the prior, the spread of its mean, its
    sigma) and the MDE with z_u = 0 against z_u drawn from the prior, over ZU_SEEDS seeds."""
    out = {}
    for w in ZU_KL_WEIGHTS:
        chosen = [r for r in runs if r.config == zu_config(w) and r.in_zu_study]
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
        }
    return out


def _write(folder: Path, record, results, runs, checkpoints, dataset, settings, prior) -> None:
    """study.json, study.md, the figures, and the evaluations published beside them."""
    import matplotlib.pyplot as plt

    from ..learning.policy import publish
    from ..plots.study import plot_main_effects, plot_zu
    from ..runtime.files import atomic_write, save_figure

    evaluations = {}
    for r in runs:
        ckpt = checkpoints[r.label]
        kinds = (
            ("grid", "grid", settings),
            ("unseen", "unseen", settings),
            ("prior", "grid", prior),
        )
        for job, kind, s in kinds:
            result = results.get(f"{job} {r.label}")
            if result is not None:
                evaluations[evaluation_path(ckpt, dataset, s, kind).name] = result
    publish({}, folder / "policies", evaluations)
    for name, fig in (("effects.png", plot_main_effects(record)), ("zu.png", plot_zu(record))):
        save_figure(fig, folder / name)
        plt.close(fig)
    write_json(folder / "study.json", record, strict=True)
    atomic_write(folder / "study.md", study_markdown(record))


def _ci(s: dict, digits: int = 3) -> str:
    lo, hi = s["ci"]
    return f"{s['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def study_markdown(record: dict) -> str:
    """The study's tables: Table II per input setting with intervals, the claims and their
    verdicts, the training inputs as a factor, and the zu study."""
    lines = [
        "# The ablation that teaches: training inputs, intervals, and z_u",
        "",
        f"{record['seeds']} training seeds per cell; 95 % stratified bootstrap intervals over "
        f"training seeds and rollouts ({record['draws']} draws). A difference is resolved when "
        "its interval excludes 0.",
        "",
    ]
    head = "| Configuration | TSR | Physical MDE ↓ | Temporal MDE ↓ | Physical slope | "
    head += "Temporal slope |"
    for inputs, rows in record["table"].items():
        lines += [f"## Table II with the {inputs} training inputs", "", head]
        lines.append("|---|:-:|:-:|:-:|:-:|:-:|")
        for name, m in rows.items():
            lines.append(
                f"| {DISPLAY_NAMES[name]} | {_ci(m['task tsr'], 2)} | {_ci(m['physical mde'])} | "
                f"{_ci(m['temporal mde'])} | {_ci(m['physical slope_ratio'])} | "
                f"{_ci(m['temporal slope_ratio'])} |"
            )
        lines.append("")
    lines += ["## The paper's claims, here", ""]
    lines.append("| Inputs | Claim (MDE) | Axis | Paper | Here [95 % interval] | Verdict |")
    lines.append("|---|---|---|:-:|:-:|---|")
    for c in record["claims"]:
        here = c.get("difference", c.get("effect"))
        lo, hi = c["ci"]
        lines.append(
            f"| {c['inputs']} | {c['claim']} | {c['axis']} | {c['paper']:+.3f} | "
            f"{here:+.3f} [{lo:+.3f}, {hi:+.3f}] | {c['verdict']} |"
        )
    lines += ["", "## The training inputs as a factor (ours minus the paper's, mean MDE)", ""]
    lines += ["| Axis | MDE difference [95 % interval] | Resolved |", "|---|:-:|:-:|"]
    for axis, e in record["inputs_effect"].items():
        lo, hi = e["ci"]
        lines.append(f"| {axis} | {e['effect']:+.3f} [{lo:+.3f}, {hi:+.3f}] | {e['resolved']} |")
    lines += ["", "## z_u's KL weight (decoder conditioned, our inputs)", ""]
    lines.append(
        "| w_kl_u | KL of z_u | spread of z_u's mean | temporal MDE, z_u = 0 | temporal MDE, "
        "z_u ~ prior | physical MDE, z_u = 0 | physical MDE, z_u ~ prior |"
    )
    lines.append("|---|:-:|:-:|:-:|:-:|:-:|:-:|")
    for w, z in record["zu"].items():
        post = z["posterior"]
        lines.append(
            f"| {w} | {np.mean(post['kl_u']):.3f} | {np.mean(post['zu_spread']):.3f} | "
            f"{_ci(z['mde']['zero']['temporal'])} | {_ci(z['mde']['prior']['temporal'])} | "
            f"{_ci(z['mde']['zero']['physical'])} | {_ci(z['mde']['prior']['physical'])} |"
        )
    return "\n".join(lines) + "\n"
