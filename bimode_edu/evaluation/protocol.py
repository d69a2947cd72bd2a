"""The paper's evaluation of one trained policy (paper, "Evaluation Metrics").

Nine conditions x five rollouts; per rollout the stroke count, the temporal feature (s per
stroke) and the physical feature (median Joint2/3 torque per stroke, Nm). Trials are grouped by
the commanded level of the axis under evaluation (pooling the other), a line y = c x + d is fitted
to the group means, and compared with the demonstrations' reference line y = a x + b: MDE (with
the paper's common normaliser R, and the original per-coefficient one) and the slope ratio c / a.

Teacher-forced, the evaluation also records what the policy's chunks look like on the held-out
demonstrations (:mod:`bimode_edu.learning.fidelity`): whether they move like the recorded future,
and how
strongly the speed command decides their pace.

Two studies the paper leaves open are computed here too:

* **cross-axis interference** (:func:`interference`): how much the physical feature moves when
  only the speed directive changes, and the stroke duration when only the force directive
  changes, as a fraction of the demonstrated range of that feature;
* **unseen levels** (:func:`unseen_levels`): directives 0.25 and 0.75, never demonstrated,
  reached by interpolating the latent commands; their realised features against the reference
  line and against the policy's own line through the trained levels.

An evaluation refuses a checkpoint that was not trained on the dataset whose reference lines it
is measured against (:func:`check_checkpoint_matches`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..data.dataset import Demonstrations, Normalizer, at_policy_rate, load_dataset
from ..learning.fidelity import teacher_forced_report
from ..learning.policy import (
    TrainedPolicy,
    find_published_evaluation,
    load_checkpoint,
    policy_digest,
    weights_file,
)
from ..runtime import cache
from ..runtime.cache import EVALUATION_FORMAT, cache_dir
from ..runtime.files import sha256_file, write_json
from ..task.directives import AXES, LEVELS, speed_batches
from ..task.metrics import Line, compare_lines, fit_line, reference_lines, state_features
from .rollout import DEFAULT_EXECUTION, ENSEMBLE_M, run_rollouts

#: Directive levels never demonstrated, asked for by the unseen-levels study.
UNSEEN_LEVELS = (0.25, 0.75)
#: The directives of the response measure on each axis (the other axis at its trained levels).
RESPONSE_LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: Rollout start-pose draws on which execution options and training changes are chosen; the
#: evaluation reports on draws 0 .. seeds - 1 and never chooses on them.
SELECTION_SEEDS = tuple(range(100, 105))
#: A checkpoint's normalisation against the one refitted on this machine's demonstrations,
#: float32 round trips only: below this (relative), nothing differs but the storage.
NORMALIZER_RTOL = 1e-6
#: The farthest a checkpoint's normalisation may lie from the one refitted on the demonstrations
#: here, in standard deviations of each dimension (|mean - mean'| / std, |std - std'| / std), for
#: them to count as the same demonstrations rounded differently. Measured on the 45 (engineering
#: notes, "The demonstrations on every CPU"): other CPUs' BLAS kernels, before repeatable.py,
#: moved it by up to 5.6e-4 std, and a one-ulp change of one constant of the simulation (the gravity
#: model, the start pose, the controller's matrix) by up to 8.4e-4 std; another collection seed
#: moves it by 0.19 std. The bound lies 6x above the largest rounding seen, 38x below another seed.
ROUNDING_BOUND_STD = 5e-3
#: How closely reference.json must agree with the lines refitted from the episodes.
REFERENCE_ATOL = 1e-9


@dataclass(frozen=True)
class EvaluationSettings:
    """How the rollouts of an evaluation are run; part of the evaluation's cache key."""

    seeds: int = 5  # rollouts per condition (start-pose draws 0 .. seeds - 1)
    execution: str = DEFAULT_EXECUTION
    ensemble_m: float = ENSEMBLE_M
    time_limit: float | None = None  # s; None: 1.5 x the longest training demonstration
    #: "speed": one batch of rollouts per speed directive (rollouts in a batch last about as
    #: long); "all": one batch (fewer ticks of Python overhead when every rollout is short).
    batch: str = "speed"
    #: z_u at inference: "zero" (the paper's) or "prior" (drawn from N(0, I) at every query).
    zu: str = "zero"

    def __post_init__(self) -> None:
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ValueError(
                f"seeds = {self.seeds!r}: expected a positive integer (rollouts per condition)"
            )
        if self.time_limit is not None and not (
            np.isfinite(self.time_limit) and self.time_limit > 0
        ):
            raise ValueError(f"time_limit = {self.time_limit!r} s: expected a positive number")
        if self.batch not in ("speed", "all"):
            raise ValueError(f"batch = {self.batch!r}: expected 'speed' or 'all'")
        if self.zu not in ("zero", "prior"):
            raise ValueError(f"zu = {self.zu!r}: expected 'zero' or 'prior'")

    def rollout_options(self) -> dict:
        out = {"execution": self.execution, "ensemble_m": self.ensemble_m}
        if self.time_limit is not None:
            out["time_limit"] = self.time_limit
        if self.zu != "zero":
            out["zu"] = self.zu
        return out

    def to_dict(self) -> dict:
        """The settings as stored and hashed into evaluation keys: ``zu`` only when it is not
        the paper's (a field newer than the published evaluations, whose keys stay)."""
        d = asdict(self)
        if d["zu"] == "zero":
            del d["zu"]
        return d


# --------------------------------------------------------------------------------------------
# The reference and the checks that tie a checkpoint to it
# --------------------------------------------------------------------------------------------
def demonstration_rows(demos: Demonstrations) -> list[dict]:
    """Per demonstration: directives, seed, stroke count and both features."""
    return [
        {
            "y_temp": float(e.y_temp),
            "y_phys": float(e.y_phys),
            "seed": int(e.seed),
            **state_features(e.time, e.follower),
        }
        for e in demos.episodes
    ]


def dataset_reference(demos: Demonstrations) -> dict[str, Line]:
    """The demonstrations' two reference lines, refitted from the episodes and checked against
    the dataset's ``reference.json`` (a stale or edited file is refused, naming the axis)."""
    lines = reference_lines(demonstration_rows(demos))
    path = Path(demos.root) / "reference.json"
    if not path.is_file():
        raise ValueError(f"{path}: missing; the dataset has no recorded reference lines")
    stored = json.loads(path.read_text())["lines"]
    for axis, line in lines.items():
        s = stored.get(axis, {})
        for key, value in (("a", line.slope), ("b", line.intercept), ("R", line.spread)):
            if key not in s or not np.isclose(s[key], value, rtol=0, atol=REFERENCE_ATOL):
                raise ValueError(
                    f"{path}: {axis} reference {key} = {s.get(key)!r} does not "
                    f"match {value:.6g} refitted from the episodes; the file is "
                    "stale or was edited"
                )
    return lines


def check_checkpoint_matches(
    state: dict, demos: Demonstrations, name: object = "checkpoint"
) -> str | None:
    """Refuse a checkpoint trained on another dataset: its dataset key, and its normalisation
    statistics refitted on its own training episodes of ``demos``, must both agree.

    Returns None when ``demos`` holds the very numbers the checkpoint was trained on; else (the
    same recipe, collected where it rounds differently: :data:`ROUNDING_BOUND_STD`) one line
    that says so, for the caller to print once."""
    apart = _rounding_apart(state, demos, name)
    return None if apart is None else rounding_note(demos.root, f"{name} was", *apart)


def check_policies_match(states: dict[str, dict], demos: Demonstrations) -> str | None:
    """:func:`check_checkpoint_matches` for several policies (name -> checkpoint state): raises
    for the first trained on another dataset; else one line for all those whose demonstrations
    here differ by rounding (the largest difference), or None."""
    apart = {name: _rounding_apart(state, demos, name) for name, state in states.items()}
    apart = {name: a for name, a in apart.items() if a is not None}
    if not apart:
        return None
    who = f"{next(iter(apart))} was" if len(apart) == 1 else f"the {len(apart)} policies were"
    return rounding_note(demos.root, who, *max(apart.values()))


def rounding_note(root: object, who: str, worst: float, libraries: str = "") -> str:
    """The line that says the demonstrations in ``root`` are not the numbers ``who`` ("NAME
    was", "the 12 policies were") trained on, but the same recipe rounded differently."""
    return (
        f"note: the demonstrations in {root} differ from those {who} trained on in the last "
        f"digits (normalisation {worst:.1g} std apart, within the rounding bound "
        f"{ROUNDING_BOUND_STD:g}{libraries}): results here may differ from the published ones "
        "by rounding"
    )


def _rounding_apart(state: dict, demos: Demonstrations, name: object) -> tuple[float, str] | None:
    """None when ``demos`` holds the numbers ``state`` was trained on; (std apart, what differs
    in the libraries) when the same recipe rounded differently; raises for another dataset."""
    key = demos.manifest.get("dataset_key")
    if state.get("dataset_key") != key:
        raise ValueError(
            f"{name}: trained on dataset {state.get('dataset_key')!r}, but the "
            f"reference lines come from dataset {key!r} ({demos.root}); evaluate "
            "against the dataset it was trained on"
        )
    train_idx = state.get("train_episodes") or []
    if not train_idx or max(train_idx) >= len(demos):
        raise ValueError(
            f"{name}: its training episodes {train_idx[:3]}... are not episodes of "
            f"{demos.root} ({len(demos)} episodes)"
        )
    same_numbers = state.get("dataset_digest") == demos.digest
    eps = [at_policy_rate(demos.episodes[i]) for i in train_idx]
    refit = Normalizer.fit([e[1] for e in eps], [e[2] for e in eps]).to_dict()
    saved = state["normalizer"]
    worst, where, exact = 0.0, None, True
    for field, values in refit.items():
        got, want = np.asarray(saved[field], dtype=float), np.asarray(values, dtype=float)
        std = np.asarray(saved[field.replace("_mean", "_std")], dtype=float)
        exact &= bool(np.isclose(got, want, rtol=NORMALIZER_RTOL, atol=0).all())
        apart = np.abs(got - want) / std
        d = int(np.argmax(apart))
        if apart[d] > worst:
            worst, where = float(apart[d]), (field, d, got[d], want[d])
    if exact and (same_numbers or state.get("dataset_digest") is None):
        return None  # its own numbers (or a checkpoint from before the digest, on them)
    libraries = _libraries_apart(state.get("dataset_libraries"), demos.manifest.get("libraries"))
    if same_numbers or worst > ROUNDING_BOUND_STD:
        field, d, got, want = where
        why = (
            "the very demonstrations it records: the checkpoint was altered"
            if same_numbers
            else f"{worst:.2g} std apart, more than rounding on another machine moves it: "
            f"{ROUNDING_BOUND_STD:g}{libraries}"
        )
        raise ValueError(
            f"{name}: normalisation {field}[{d}] = {got:.6g}, but the dataset's training "
            f"episodes give {want:.6g} ({why}); the checkpoint's statistics do not match this "
            "dataset. Evaluate it against the demonstrations it was trained on, or train a "
            "policy on these (bimode-edu train; reproduce --retrain)"
        )
    return worst, libraries


def _libraries_apart(theirs: dict | None, ours: dict | None) -> str:
    """``"; collected with mujoco 4.2.0, here 4.3.0"`` for what differs between the libraries
    two datasets were collected with (empty when the same, or unknown)."""
    if not theirs or not ours:
        return ""
    apart = [f"{k} {theirs[k]}, here {ours.get(k)}" for k in theirs if theirs[k] != ours.get(k)]
    return f"; collected with {', '.join(apart)}" if apart else ""


def find_dataset(state: dict, name: object = "checkpoint") -> Path:
    """The cached dataset a checkpoint was trained on (found by its dataset key)."""
    key = state.get("dataset_key")
    for manifest in sorted(cache_dir("datasets").glob("*/manifest.json")):
        try:
            if json.loads(manifest.read_text()).get("dataset_key") == key:
                return manifest.parent
        except json.JSONDecodeError:
            continue
    raise ValueError(
        f"{name}: its dataset {key!r} is not in the cache "
        f"({cache_dir('datasets')}); pass the dataset folder (--dataset)"
    )


# --------------------------------------------------------------------------------------------
# Metrics from per-trial rows
# --------------------------------------------------------------------------------------------
def _nan_axis(reason: str) -> dict:
    keys = (
        "mde",
        "mde_original",
        "mde_original_slope_term",
        "mde_original_intercept_term",
        "slope_ratio",
    )
    return {**{k: float("nan") for k in keys}, "line": None, "note": reason}


def axis_metrics(rows: Sequence[dict], reference: dict[str, Line]) -> dict[str, dict]:
    """Per axis: the fitted line of the trials and MDE / slope ratio against the reference.
    An axis with a level at which no trial completed three strokes has no line (NaN metrics)."""
    out = {}
    for feature, label, _, _ in AXES:
        try:
            line = fit_line([r[label] for r in rows], [r[feature] for r in rows])
        except ValueError as err:
            out[feature] = _nan_axis(str(err))
            continue
        out[feature] = {**compare_lines(reference[feature], line), "line": line.to_dict()}
    return out


def _cell_means(rows: Sequence[dict], feature: str, own: str, other: str) -> dict:
    """Mean feature per (own level, other level) cell, NaN where no trial has one."""
    cells: dict[tuple[float, float], list[float]] = {}
    for r in rows:
        cells.setdefault((r[own], r[other]), []).append(r[feature])
    return {
        k: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan") for k, v in cells.items()
    }


def interference(rows: Sequence[dict], reference: dict[str, Line]) -> dict[str, dict]:
    """Cross-axis interference on the grid of trials.

    ``physical_by_speed``: at each force level, the physical feature at the fastest directive
    minus at the slowest, averaged over force levels and divided by the demonstrated physical
    range |a_phys| (the reference line's rise from level 0 to 1); ``temporal_by_force`` likewise
    for the stroke duration as the force directive goes from weakest to strongest. ``fraction``
    is signed (positive: the feature rises with the other directive); ``range_fraction`` is the
    mean of max - min over the other directive's levels, which also catches a non-monotonic
    effect. 0 means none; 1 means as large as the directive's own effect.
    """
    out = {}
    for feature, own, other, unit in AXES:
        cells = _cell_means(rows, feature, own, other)
        own_levels = sorted({k[0] for k in cells})
        other_levels = sorted({k[1] for k in cells})
        span = abs(reference[feature].slope)
        deltas, ranges = [], []
        for v in own_levels:
            m = np.array([cells.get((v, u), np.nan) for u in other_levels])
            deltas.append(m[-1] - m[0])
            ranges.append(np.nanmax(m) - np.nanmin(m) if np.isfinite(m).any() else np.nan)
        delta, rng = float(np.mean(deltas)), float(np.mean(ranges))  # NaN if any cell is
        name = f"{feature}_by_{'speed' if other == 'y_temp' else 'force'}"
        out[name] = {
            "change": delta,
            "unit": unit,
            "fraction": delta / span,
            "range_fraction": rng / span,
            "demonstrated_range": span,
            "per_level": dict(zip(map(str, own_levels), map(float, deltas), strict=True)),
        }
    return out


def response_trials(
    seeds: Sequence[int], levels: Sequence[float] = RESPONSE_LEVELS
) -> list[tuple[float, float, int]]:
    """(y_temp, y_phys, seed) of the response measure: each axis's directive at ``levels`` x the
    other axis at the trained :data:`LEVELS`, x ``seeds``; both axes' points once, speed-major."""
    points = {(u, o) for u in levels for o in LEVELS} | {(o, u) for u in levels for o in LEVELS}
    return [(yt, yp, int(s)) for yt, yp in sorted(points) for s in seeds]


def directive_response(
    rows: Sequence[dict], reference: dict[str, Line], levels: Sequence[float] = RESPONSE_LEVELS
) -> dict[str, dict]:
    """Does each directive act as a dial? Per axis, the realised feature at every directive of
    ``levels``, one curve per trained level of the other axis, against the reference line.

    Per axis: ``curves[other level]`` holds per directive the ``mean``, ``std`` and ``n`` of the
    feature over the rollouts that have one (three strokes), the ``reference`` line's value and
    ``error_R`` = (mean - reference) / R; a point no rollout reached has NaN (and counts as the
    worst). ``worst_error_R`` is the largest |error| of the axis and ``worst_at`` its
    (directive, other level); ``other_axis_R`` is, per directive, the range of the feature over
    the other axis's levels in units of R (0: the other directive does not move it), and
    ``worst_other_axis_R`` its largest value. ``rows``: per-rollout rows (y_temp, y_phys and
    both features), e.g. an evaluation's and an unseen-level study's together (see
    :func:`response_of`); ``reference``: per axis a :class:`Line` or its dict.
    """
    out = {}
    for feature, own, other, unit in AXES:
        ref = reference[feature]
        ref = ref if isinstance(ref, Line) else Line.from_dict(ref)
        curves, worst, worst_at = {}, 0.0, None
        for o in LEVELS:
            curve = {k: [] for k in ("directive", "mean", "std", "n", "reference", "error_R")}
            for v in levels:
                y = np.array(
                    [r[feature] for r in rows if r[own] == v and r[other] == o], dtype=float
                )
                y = y[np.isfinite(y)]
                mean = float(y.mean()) if len(y) else float("nan")
                error = (mean - float(ref(v))) / ref.spread
                curve["directive"].append(float(v))
                curve["mean"].append(mean)
                curve["std"].append(float(y.std()) if len(y) else float("nan"))
                curve["n"].append(len(y))
                curve["reference"].append(float(ref(v)))
                curve["error_R"].append(error)
                if not np.isfinite(error) or abs(error) > worst:
                    worst = float("inf") if not np.isfinite(error) else abs(error)
                    worst_at = [float(v), float(o)]
            curves[f"{o:g}"] = curve
        means = np.array([curves[f"{o:g}"]["mean"] for o in LEVELS])  # (other, directive)
        across = np.ptp(means, axis=0) / ref.spread  # NaN where a point is missing
        out[feature] = {
            "unit": unit,
            "directive": own,
            "other": other,
            "levels": [float(v) for v in levels],
            "curves": curves,
            "worst_error_R": worst,
            "worst_at": worst_at,
            "other_axis_R": [float(x) for x in across],
            "worst_other_axis_R": float(np.max(across))
            if np.isfinite(across).all()
            else float("inf"),
            "R": ref.spread,
        }
    return out


def response_of(evaluation: dict, unseen: dict) -> dict[str, dict]:
    """:func:`directive_response` of one checkpoint from its evaluation (the trained levels) and
    its unseen-level study (0.25 and 0.75 on each axis, the other at its trained levels): together
    they are the response grid, on the evaluation's rollout seeds."""
    return directive_response([*evaluation["rows"], *unseen["rows"]], evaluation["reference"])


def success_rate(rows: Sequence[dict]) -> dict:
    """TSR (our measurable success criterion) and the paper's bare 'three strokes' count."""
    n = len(rows)
    return {
        "tsr": float(np.mean([r["success"] for r in rows])),
        "n": n,
        "successes": int(sum(r["success"] for r in rows)),
        "three_strokes": int(sum(r["strokes"] >= 3 for r in rows)),
    }


# --------------------------------------------------------------------------------------------
# Rollouts
# --------------------------------------------------------------------------------------------
def rollout_rows(
    policy: TrainedPolicy,
    trials: Sequence[tuple[float, float, int]],
    settings: EvaluationSettings,
    progress: bool = False,
) -> list[dict]:
    """Rollouts of ``trials`` (y_temp, y_phys, seed), batched as ``settings.batch`` says; per
    trial its directives, seed, features and outcome, batch by batch in the order of ``trials``."""
    rows = []
    groups = [list(trials)] if settings.batch == "all" else speed_batches(trials)
    for batch in groups:
        for r in run_rollouts(
            policy, batch, fps=0, progress=progress, **settings.rollout_options()
        ):
            rows.append(
                {
                    "y_temp": r.y_temp,
                    "y_phys": r.y_phys,
                    "seed": r.seed,
                    **r.features,
                    "success": r.success,
                    "sweep_contact": r.sweep_contact,
                    "wiped": r.wiped_fraction,
                    "safety_stop": r.safety_stop,
                    "simulated_s": float(r.time[-1]),
                }
            )
    return rows


def _prepare(checkpoint, dataset) -> tuple[Demonstrations, TrainedPolicy, dict[str, Line]]:
    """The dataset, the policy (checked against it), and the reference lines."""
    demos = load_dataset(dataset)
    policy = TrainedPolicy(checkpoint)
    check_checkpoint_matches(policy.checkpoint, demos, checkpoint)
    return demos, policy, dataset_reference(demos)


def evaluate_policy(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    settings: EvaluationSettings | None = None,
    progress: bool = False,
) -> dict:
    """The paper's evaluation of one checkpoint against the dataset it was trained on.

    Returns the metrics record written as ``metrics.json``: per-trial rows, TSR, per-axis line,
    MDE and slope ratio, interference, the reference lines, settings and provenance.
    """
    settings = settings or EvaluationSettings()
    demos, policy, reference = _prepare(checkpoint, dataset)
    trials = [(yt, yp, s) for yt in LEVELS for yp in LEVELS for s in range(settings.seeds)]
    start = time.perf_counter()
    rows = rollout_rows(policy, trials, settings, progress)
    state = policy.checkpoint
    # train() already ran the teacher-forced checks on these weights and episodes of this (checked)
    # dataset; recompute only for a checkpoint written before it did.
    teacher_forced = state.get("teacher_forced") or teacher_forced_report(
        policy, demos, state["val_episodes"], state["train_episodes"]
    )
    return {
        "format": EVALUATION_FORMAT,
        "checkpoint": str(checkpoint),
        "checkpoint_sha256": sha256_file(weights_file(checkpoint)),
        "config": policy.config.to_dict(),
        "train_seed": int(policy.checkpoint["seed"]),
        "dataset_key": demos.manifest["dataset_key"],
        "settings": settings.to_dict(),
        "reference": {k: v.to_dict() for k, v in reference.items()},
        **success_rate(rows),
        "axes": axis_metrics(rows, reference),
        "interference": interference(rows, reference),
        "teacher_forced": teacher_forced,
        "rows": rows,
        "wall_s": time.perf_counter() - start,
    }


def unseen_levels(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    trained_rows: Sequence[dict],
    settings: EvaluationSettings | None = None,
    levels: Sequence[float] = UNSEEN_LEVELS,
    progress: bool = False,
) -> dict:
    """Directives never demonstrated, on each axis in turn with the other at its trained levels.

    Per axis and unseen level: the realised group mean against the reference line's value and
    against the policy's own line through the trained levels (errors in units of the
    reference's R), and the MDE of the line refitted through all five levels.
    """
    settings = settings or EvaluationSettings()
    for v in levels:
        if not 0.0 < v < 1.0 or v in LEVELS:
            raise ValueError(f"unseen level {v!r}: expected a level in (0, 1) not among {LEVELS}")
    _, policy, reference = _prepare(checkpoint, dataset)
    trials = sorted(
        {(u, o, s) for u in levels for o in LEVELS for s in range(settings.seeds)}
        | {(o, u, s) for u in levels for o in LEVELS for s in range(settings.seeds)}
    )
    start = time.perf_counter()
    rows = rollout_rows(policy, trials, settings, progress)
    trained = axis_metrics(trained_rows, reference)
    out = {
        "levels": list(levels),
        "rows": rows,
        "axes": {},
        "trained": {
            k: {"mde": v["mde"], "slope_ratio": v["slope_ratio"]} for k, v in trained.items()
        },
    }
    for feature, own, other, unit in AXES:
        axis_rows = [r for r in rows if r[own] in levels and r[other] in LEVELS]
        ref = reference[feature]
        own_line = trained[feature]["line"]
        per_level = {}
        for v in levels:
            y = np.array([r[feature] for r in axis_rows if r[own] == v], dtype=float)
            mean = float(np.nanmean(y)) if np.isfinite(y).any() else float("nan")
            entry = {
                "mean": mean,
                "std": float(np.nanstd(y)) if np.isfinite(y).any() else float("nan"),
                "n": int(np.isfinite(y).sum()),
                "reference": float(ref(v)),
                "error_vs_reference_R": (mean - float(ref(v))) / ref.spread,
            }
            if own_line is not None:
                pred = own_line["a"] * v + own_line["b"]
                entry.update(trained_line=pred, error_vs_trained_line_R=(mean - pred) / ref.spread)
            per_level[str(v)] = entry
        pooled = list(trained_rows) + axis_rows
        out["axes"][feature] = {
            "unit": unit,
            "per_level": per_level,
            "with_unseen": axis_metrics(pooled, reference)[feature],
        }
    out["wall_s"] = time.perf_counter() - start
    return out


# --------------------------------------------------------------------------------------------
# Cache: finished evaluations are reused (reproduce is stage by stage resumable)
# --------------------------------------------------------------------------------------------
def evaluation_key(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    settings: EvaluationSettings,
    kind: str,
) -> str:
    """Key of an evaluation: what the policy does
    (:func:`~bimode_edu.learning.policy.policy_digest`, the same for a trained checkpoint and its
    published copy), the dataset, the settings and the kind."""
    return evaluation_name_key(policy_digest(checkpoint), Path(dataset).name, settings, kind)


def evaluation_name_key(
    digest: str, dataset_key: str, settings: EvaluationSettings | None, kind: str
) -> str:
    """:func:`evaluation_key` from a policy's digest and a dataset's key: how an evaluation
    published with a study is found where its (unpublished) policy is not at hand."""
    return cache.digest(
        {
            "policy": digest,
            "dataset": dataset_key,
            "settings": settings.to_dict() if settings is not None else None,
            "kind": kind,
            "format": EVALUATION_FORMAT,
        }
    )


def evaluation_path(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    settings: EvaluationSettings,
    kind: str,
) -> Path:
    """Where the cache keeps an evaluation of ``kind`` ("grid", "unseen")."""
    key = evaluation_key(checkpoint, dataset, settings, kind)
    return cache.path("evaluations", f"{key}-{kind}.json")


def cached_result(path: Path, compute, preset: str, published: bool) -> dict:
    """The JSON at ``path`` (this machine's measurement) if it is there; else, when
    ``published``, the published evaluation of that name (the committed run's measurement of a
    published policy), read as it is and not copied into the cache; otherwise ``compute()``,
    written to ``path`` atomically."""
    if not path.is_file() and published:
        result = find_published_evaluation(path.name, preset)
        if result is not None:
            return result
    cache.ensure(
        "evaluations", path.name, lambda p: write_json(p, compute()), ready=lambda p: p.is_file()
    )
    return json.loads(path.read_text())


def _preset(checkpoint: str | os.PathLike) -> str:
    return str(load_checkpoint(checkpoint)["config"]["preset"])


def ensure_evaluation(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    settings: EvaluationSettings | None = None,
    progress: bool = False,
    published: bool = True,
) -> dict:
    """:func:`evaluate_policy`, loaded from the cache when this checkpoint was evaluated with
    these settings before, or (``published``) the evaluation published with this very policy
    (:func:`~bimode_edu.learning.policy.find_published_evaluation`); measured and cached
    otherwise."""
    settings = settings or EvaluationSettings()
    return cached_result(
        evaluation_path(checkpoint, dataset, settings, "grid"),
        lambda: evaluate_policy(checkpoint, dataset, settings, progress),
        _preset(checkpoint),
        published,
    )


def ensure_unseen(
    checkpoint: str | os.PathLike,
    dataset: str | os.PathLike,
    trained_rows: Sequence[dict] | None = None,
    settings: EvaluationSettings | None = None,
    progress: bool = False,
    published: bool = True,
) -> dict:
    """:func:`unseen_levels`, cached (or published) as :func:`ensure_evaluation` is.
    ``trained_rows``: the rows of this checkpoint's evaluation with these settings; default:
    :func:`ensure_evaluation`'s (read only when the study is computed)."""
    settings = settings or EvaluationSettings()

    def compute() -> dict:
        rows = trained_rows
        if rows is None:
            rows = ensure_evaluation(checkpoint, dataset, settings, published=published)["rows"]
        return unseen_levels(checkpoint, dataset, rows, settings, progress=progress)

    return cached_result(
        evaluation_path(checkpoint, dataset, settings, "unseen"),
        compute,
        _preset(checkpoint),
        published,
    )
