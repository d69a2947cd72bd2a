"""The ``bimode-edu`` command: teleop, wipe, collect, train, rollout, evaluate, reproduce and
bench. Bad input ends in one line and exit code 2; Ctrl-C (or SIGTERM) in one line saying what
was kept and how to continue, and exit code 130."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

from . import __version__
from .runtime.presets import DEMOS_PER_CONDITION


def _teleop(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .control.robot import load_model
    from .control.teleop import check_push, free_motion, press, teleop_record
    from .plots.teleop import plot_force_balance, plot_tracking
    from .runtime.files import check_output_dir, provenance, save_figure, write_json
    from .runtime.settings import quick_mode
    from .ui.viz import recording_scene

    check_push(args.push)
    out = check_output_dir(args.out)
    quick = args.quick or quick_mode()
    start = time.perf_counter()
    free = free_motion(duration=2.0 if quick else 4.0, progress=not args.no_progress)
    contact = press(duration=2.5 if quick else 3.0, push=args.push, progress=not args.no_progress)
    for run in (free, contact):
        print(run.summary())
    figures = {
        "tracking.png": plot_tracking(free),
        "force_balance.png": plot_force_balance(contact),
    }
    for name, fig in figures.items():
        save_figure(fig, out / name)
        plt.close(fig)
    model = load_model()
    for name, run in (("teleop_free.html", free), ("teleop_press.html", contact)):
        scene = recording_scene(run.recording, model)
        try:
            scene.save_html(out / name)
        finally:
            scene.close()
    record = teleop_record(free, contact, args.push)
    write_json(
        out / "metrics.json",
        {**record, "quick": quick, "wall_s": time.perf_counter() - start, **provenance()},
    )
    print(
        f"wrote {', '.join([*figures, 'teleop_free.html', 'teleop_press.html', 'metrics.json'])} "
        f"to {out}/"
    )
    return 0


def _wipe(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from .plots.task import plot_episode
    from .runtime.files import check_output_dir, provenance, write_json
    from .task.episode import run_episode

    y_temp, y_phys = args.speed, args.force  # checked by the parser
    out = check_output_dir(args.out)
    start = time.perf_counter()
    ep = run_episode(y_temp, y_phys, args.seed, progress=not args.no_progress)
    wall = time.perf_counter() - start
    summary = {**ep.summary(), "wall_s": wall, **provenance()}
    _save_trial(out / "episode", plot_episode(ep), ep)
    write_json(out / "summary.json", summary)
    print(f"{ep.summary_line()}; wrote episode.png, episode.html, summary.json to {out}/")
    return 0


def _collect(args: argparse.Namespace) -> int:
    from .data.collect import collect
    from .runtime.settings import quick_mode

    n = args.demos_per_condition
    if n is None:
        n = 1 if args.quick or quick_mode() else 5
    start = time.perf_counter()
    manifest = collect(
        args.out,
        demos_per_condition=n,
        seed=args.seed,
        jobs=args.jobs,
        progress=not args.no_progress,
    )
    info = json.loads(manifest.read_text())
    lines = json.loads((manifest.parent / "reference.json").read_text())["lines"]
    t, p = lines["temporal"], lines["physical"]
    print(
        f"{len(info['episodes'])} demonstrations, {info['total_bytes'] / 1e6:.1f} MB in "
        f"{manifest.parent}/ ({time.perf_counter() - start:.1f} s)"
    )
    print(f"temporal reference: a = {t['a']:.3f} s, b = {t['b']:.3f} s, R = {t['R']:.3f} s")
    print(f"physical reference: a = {p['a']:.3f} Nm, b = {p['b']:.3f} Nm, R = {p['R']:.3f} Nm")
    return 0


def _export_lerobot(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from .data.collect import ensure_dataset
    from .data.dataset import export_lerobot, load_dataset
    from .data.lerobot import check_new_folder
    from .runtime.settings import bar_disable

    out = check_new_folder(args.out)  # before any work
    progress = not args.no_progress
    demos = load_dataset(
        args.dataset or ensure_dataset(DEMOS_PER_CONDITION["cpu"], progress=progress)
    )
    start = time.perf_counter()
    bar = tqdm(total=len(demos), desc="export", unit="episode", disable=bar_disable(progress))
    try:
        export_lerobot(out, demos, args.rate, progress=lambda i: bar.update(i - bar.n))
    finally:
        bar.close()
    info = json.loads((out / "meta" / "info.json").read_text())
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(
        f"{info['total_episodes']} episodes, {info['total_frames']} frames at {info['fps']} Hz, "
        f"{size / 1e6:.1f} MB: a LeRobotDataset v3.0 in {out}/ "
        f"({time.perf_counter() - start:.1f} s)"
    )
    return 0


def _train(args: argparse.Namespace) -> int:
    from .data.collect import ensure_dataset
    from .learning.model import PolicyConfig
    from .learning.policy import CHECKPOINT
    from .learning.train import check_training_output, resolve_device, train
    from .runtime.files import check_output_dir

    overrides = {} if args.steps is None else {"steps": args.steps}
    for name in TRAINING_INPUTS:
        if getattr(args, name) is not None:
            overrides[name] = getattr(args, name)
    config = PolicyConfig.named(args.config, args.preset, **overrides)
    device = resolve_device(args.device)
    out = check_output_dir(args.out or f"out/train/{args.config}-{args.preset}-s{args.seed}")
    resume = args.resume
    # before any work (the dataset may take a minute): a checkpoint there says how to go on,
    # and one to resume is read and compared
    check_training_output(out, resume, config, args.seed, device)
    if resume and not (out / CHECKPOINT).exists():
        print(
            f"bimode-edu train: --resume: {out} holds no {CHECKPOINT}, so nothing to resume; "
            "training from step 0",
            file=sys.stderr,
        )
        resume = False
    dataset = args.dataset or ensure_dataset(
        DEMOS_PER_CONDITION[args.preset], progress=not args.no_progress
    )
    start = time.perf_counter()
    path = train(
        config,
        dataset,
        out,
        seed=args.seed,
        resume=resume,
        progress=not args.no_progress,
        device=device,
    )
    summary = json.loads((out / "losses.json").read_text())
    last = summary["log"][-1]
    val = f", validation loss {last['val_loss']:.3f}" if "val_loss" in last else ""
    print(
        f"{config.name} ({config.preset}): {config.steps} steps in "
        f"{time.perf_counter() - start:.0f} s, training loss {last['train_loss']:.3f}{val}; "
        f"latent levels recovered (temporal, physical): per sample "
        f"{summary['latent_accuracy']['per_sample']}, per demonstration "
        f"{summary['latent_accuracy']['per_demonstration']}; wrote {path}"
    )
    from .evaluation import results

    print(results.teacher_forced_line(summary["teacher_forced"], config.preset))
    return 0


def _rollout(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from .data.collect import ensure_dataset
    from .data.dataset import load_dataset
    from .learning.model import PolicyConfig
    from .learning.policy import TrainedPolicy
    from .learning.train import ensure_policy
    from .runtime.files import check_output_dir, provenance, write_json

    out = check_output_dir(args.out)
    if args.checkpoint is not None:  # one that does not load is refused before any work
        path = _existing(args.checkpoint, "--checkpoint")
    else:
        path = ensure_policy(PolicyConfig.named("bimode", "cpu"), progress=not args.no_progress)
    policy = TrainedPolicy(path)
    options = {"execution": args.execution, "ensemble_m": args.ensemble_m}
    if args.time_limit is not None:
        options["time_limit"] = args.time_limit
    dataset = load_dataset(
        args.dataset or ensure_dataset(DEMOS_PER_CONDITION["cpu"], progress=not args.no_progress)
    )
    if args.grid and args.response:
        raise ValueError("--grid and --response: choose one")
    run = _rollout_grid if args.grid else _rollout_response if args.response else _rollout_one
    summary, written, wall = run(args, policy, dataset, options, out)
    write_json(
        out / "summary.json",
        {**summary, "checkpoint": str(path), **options, "wall_s": wall, **provenance()},
    )
    print(f"wrote {written} to {out}/")
    return 0


def _save_trial(stem: Path, fig, record) -> None:
    """A trial's figure as ``STEM.png`` and its 3-D animation as ``STEM.html`` (meshcat)."""
    import matplotlib.pyplot as plt

    from .runtime.files import save_figure
    from .ui.viz import episode_scene

    save_figure(fig, stem.with_suffix(".png"))
    plt.close(fig)
    scene = episode_scene(record)
    try:
        scene.save_html(stem.with_suffix(".html"))
    finally:
        scene.close()


def _rollout_grid(args, policy, dataset, options: dict, out: Path) -> tuple[dict, str, float]:
    """``rollout --grid``: 9 conditions x --seeds rollouts, the adherence figure, TSR and the
    axes' MDE and slope ratio printed: (summary, files written, the rollouts' wall time s)."""
    import matplotlib.pyplot as plt

    from .evaluation.protocol import axis_metrics, dataset_reference
    from .evaluation.rollout import rollout_grid, summarise_rollouts
    from .plots.rollout import plot_adherence
    from .runtime.files import save_figure

    start = time.perf_counter()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    rollouts = rollout_grid(policy, seeds=seeds, fps=0, progress=not args.no_progress, **options)
    wall = time.perf_counter() - start
    summary = summarise_rollouts(rollouts)
    fig = plot_adherence(rollouts, dataset.episodes)
    save_figure(fig, out / "adherence.png")
    plt.close(fig)
    for r, row in zip(rollouts, summary["rows"], strict=True):
        row.update(
            seed=r.seed,
            success=r.success,
            wiped=r.wiped_fraction,
            safety_stop=r.safety_stop,
            simulated_s=float(r.time[-1]),
        )
    levels = summary["levels"]
    print(
        f"TSR {summary['tsr']:.1%} over {summary['n']} rollouts in {wall:.0f} s; stroke "
        "duration by y_temp: "
        + ", ".join(f"{v:g}: {s['mean']:.2f} s" for v, s in levels["temporal"].items())
        + "; physical feature by y_phys: "
        + ", ".join(f"{v:g}: {s['mean']:.3f} Nm" for v, s in levels["physical"].items())
    )
    summary["axes"] = axis_metrics(summary["rows"], dataset_reference(dataset))
    print(
        "; ".join(
            f"{axis}: MDE {m['mde']:.3f}, slope ratio {m['slope_ratio']:.3f}"
            for axis, m in summary["axes"].items()
        )
    )
    return summary, "adherence.png, summary.json", wall


def _rollout_response(args, policy, dataset, options: dict, out: Path) -> tuple[dict, str, float]:
    """``rollout --response``: each axis's directive at 0 .. 1 x the other's levels x --seeds
    rollouts, the response figure and the worst point per axis printed."""
    import matplotlib.pyplot as plt

    from .evaluation.protocol import (
        EvaluationSettings,
        dataset_reference,
        directive_response,
        response_trials,
        rollout_rows,
    )
    from .plots.results import plot_response
    from .runtime.files import save_figure

    settings = EvaluationSettings(
        execution=options["execution"],
        ensemble_m=options["ensemble_m"],
        time_limit=options.get("time_limit"),
    )
    reference = dataset_reference(dataset)
    start = time.perf_counter()
    trials = response_trials(range(args.first_seed, args.first_seed + args.seeds))
    rows = rollout_rows(policy, trials, settings, progress=not args.no_progress)
    wall = time.perf_counter() - start
    response = directive_response(rows, reference)
    fig = plot_response(
        {policy.config.name: [response]}, {k: v.to_dict() for k, v in reference.items()}
    )
    save_figure(fig, out / "response.png")
    plt.close(fig)
    print(f"{len(rows)} rollouts in {wall:.0f} s, {sum(r['success'] for r in rows)} successes")
    from .evaluation import results

    print(results.response_line(response))
    return {"rows": rows, "response": response}, "response.png, summary.json", wall


def _rollout_one(args, policy, dataset, options: dict, out: Path) -> tuple[dict, str, float]:
    """``rollout``: one rollout at --speed, --force, --seed; its figure beside the nearest
    condition's demonstrations and its meshcat page: (summary, files written, wall time s)."""

    from .evaluation.rollout import run_rollout
    from .plots.rollout import nearest_demonstrations, plot_rollout

    y_temp, y_phys = args.speed, args.force  # checked by the parser
    start = time.perf_counter()
    r = run_rollout(
        policy, y_temp, y_phys, args.seed, fps=30, progress=not args.no_progress, **options
    )
    wall = time.perf_counter() - start
    summary = {
        "y_temp": y_temp,
        "y_phys": y_phys,
        "seed": args.seed,
        **r.features,
        "success": r.success,
        "z_c": r.z_c.tolist(),
        "wiped_fraction": r.wiped_fraction,
        "sweep_contact": r.sweep_contact,
        "stroke_swings": r.stroke_swings.tolist(),
        "safety_stop_s": r.safety_stop,
        "simulated_s": float(r.time[-1]),
    }
    _save_trial(
        out / "rollout",
        plot_rollout(r, nearest_demonstrations(dataset.episodes, y_temp, y_phys)),
        r,
    )
    print(
        f"{r.features['strokes']} strokes of {r.features['temporal']:.2f} s, physical "
        f"feature {r.features['physical']:.3f} Nm, success {r.success}, {wall:.1f} s wall"
    )
    return summary, "rollout.png, rollout.html, summary.json", wall


def _evaluate(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .data.dataset import load_dataset
    from .evaluation.protocol import (
        EvaluationSettings,
        check_checkpoint_matches,
        evaluate_policy,
        find_dataset,
        response_of,
        unseen_levels,
    )
    from .learning.policy import load_checkpoint
    from .plots.results import plot_adherence_grid, plot_response
    from .runtime.files import check_output_dir, provenance, save_figure, write_json

    settings = EvaluationSettings(
        seeds=args.seeds,
        execution=args.execution,
        ensemble_m=args.ensemble_m,
        time_limit=args.time_limit,
    )
    out = check_output_dir(args.out)
    state = load_checkpoint(_existing(args.checkpoint, "--checkpoint"))
    dataset = args.dataset or find_dataset(state, args.checkpoint)
    note = check_checkpoint_matches(state, load_dataset(dataset), args.checkpoint)
    if note is not None:  # the same recipe, rounded differently on another platform
        print(note, file=sys.stderr)
    progress = not args.no_progress
    result = evaluate_policy(args.checkpoint, dataset, settings, progress=progress)
    unseen = unseen_levels(args.checkpoint, dataset, result["rows"], settings, progress=progress)
    result["unseen"] = {k: unseen[k] for k in ("levels", "rows", "axes", "wall_s")}
    result["response"] = response_of(result, unseen)
    name = state["config"]["name"]
    for fname, fig in (
        ("adherence.png", plot_adherence_grid({name: [result]}, result["reference"])),
        ("response.png", plot_response({name: [result["response"]]}, result["reference"])),
    ):
        save_figure(fig, out / fname)
        plt.close(fig)
    write_json(out / "metrics.json", {**result, **provenance()}, strict=True)
    lines = [
        f"TSR {result['successes']}/{result['n']} ({result['three_strokes']} with three "
        f"strokes) in {result['wall_s']:.0f} s"
    ]
    for axis, m in result["axes"].items():
        lines.append(
            f"{axis}: MDE {m['mde']:.3f}, slope ratio {m['slope_ratio']:.3f}, original "
            f"MDE {m['mde_original']:.3f}"
        )
    print("; ".join(lines))
    from .evaluation import results

    print(results.response_line(result["response"]))
    from .evaluation import results

    print(results.teacher_forced_line(result["teacher_forced"], state["config"]["preset"]))
    print(f"wrote metrics.json, adherence.png, response.png to {out}/")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from .experiment.reproduce import reproduce
    from .learning.train import resolve_device
    from .runtime.files import check_output_dir

    if args.study_seeds is not None and not args.study:
        raise ValueError(
            f"--study-seeds {args.study_seeds}: it sets the study's seeds; add --study "
            "(the 2 x 2 ablation's seeds are --seeds)"
        )
    if args.study_seeds is not None:
        from .experiment.study import check_study_seeds

        check_study_seeds(args.study_seeds, args.preset)
    resolve_device(args.device)
    check_output_dir(args.out)
    if args.study:
        return _study(args)
    record = reproduce(
        args.preset,
        args.seeds,
        args.out,
        progress=not args.no_progress,
        command=_command_line(),
        device=args.device,
        jobs=args.jobs,
        retrain=args.retrain,
        published_evaluations=args.published_evaluations,
    )
    stages = record["provenance"]["stages"]
    print(
        "wall time by stage: "
        + ", ".join(
            f"{k} {v['wall_s']:.0f} s ({v['from_cache']}/{v['items']} reused)"
            if "ran_beside" not in v
            else f"{k} beside {v['ran_beside']} ({v['from_cache']}/{v['items']} reused)"
            for k, v in stages.items()
        )
    )
    print(
        f"wrote {len(record['files'])} files to {Path(args.out) / args.preset}/ "
        f"(table.md, table.json, figures, HTML, provenance.json, policies/)"
    )
    published = sum(c["published"] for c in record["provenance"]["checkpoints"].values())
    if published:
        print(
            f"{published} of {len(record['provenance']['checkpoints'])} policies were the "
            "published ones (not trained here); --retrain trains them"
        )
    if args.published_evaluations:
        print(
            "the evaluations of published policies are the published ones (read, not rolled out "
            "here); without --published-evaluations they are measured"
        )
    return 0


def _command_line() -> str:
    """The command as typed, for provenance: a path under the current folder written relative to
    it, so that committed results name no machine's folders."""
    here = Path.cwd()
    words = []
    for word in sys.argv[1:]:
        path = Path(word)
        if path.is_absolute() and path.is_relative_to(here):
            word = str(path.relative_to(here)) or "."
        words.append(word)
    return "bimode-edu " + " ".join(words)


def _study(args: argparse.Namespace) -> int:
    """``reproduce --study``: the training inputs as a factor, intervals, and z_u's KL weight."""
    from .experiment.study import STUDY_SEEDS, run_study

    record = run_study(
        args.preset,
        args.out,
        progress=not args.no_progress,
        jobs=args.jobs,
        published_evaluations=args.published_evaluations,
        command=_command_line(),
        seeds=STUDY_SEEDS if args.study_seeds is None else args.study_seeds,
    )
    claims = record["claims"]
    held = [c for c in claims if c["verdict"] == "holds"]
    reversed_ = [c for c in claims if c["verdict"] == "reversed"]
    settled = [c for c in claims if c.get("verdict_over_seeds", "not resolved") != "not resolved"]
    seeds = record["seeds"]
    print(
        f"{len(claims)} of the paper's comparisons, measured: {len(held)} hold, "
        f"{len(reversed_)} reversed, the rest not resolved at {seeds} training "
        f"seed{'s' if seeds > 1 else ''} per cell"
        + (f" ({len(settled)} also resolved by the t-interval over seeds)" if seeds > 1 else "")
        + f"; wrote {args.out}/{args.preset}-study/ (study.md, study.json, effects.png, "
        "factors.png, zu.png, evaluations)"
    )
    return 0


def _our_notebooks() -> Path:
    """The package's notebooks: a source checkout's ``notebooks/``, else ``./notebooks`` (the
    wheel does not ship them); refused, saying to pass --from, where neither is."""
    from .runtime.files import PACKAGE

    for folder in (PACKAGE.parent / "notebooks", Path("notebooks")):
        if any(folder.glob("[0-9]*.ipynb")):
            return folder
    raise ValueError(
        f"no notebooks in {PACKAGE.parent / 'notebooks'} nor ./notebooks (an installed package "
        "does not hold them): pass --from DIR, the notebooks/ folder of a checkout"
    )


def _bench(args: argparse.Namespace) -> int:
    if args.stops:
        return _bench_stops(args)
    if args.notebooks is not None:
        return _bench_notebooks(args)
    from .experiment.bench import run_benchmarks

    result = run_benchmarks(
        steps=args.steps,
        repeats=args.repeats,
        with_rollouts=not args.no_rollouts,
        with_export=not args.no_export,
        with_collect=not args.no_collect,
    )
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:32s} {value:,.2f}" if isinstance(value, float) else f"{key:32s} {value}")
    return 0


def _bench_notebooks(args: argparse.Namespace) -> int:
    """``bench --notebooks``: each notebook's wall time, from an empty cache and warm."""
    from .experiment.notebook_times import machine, markdown_table, notebook_times

    where = machine()
    print(
        f"running every notebook in {args.notebooks}/ in full mode on {where} ...", file=sys.stderr
    )
    times = notebook_times(
        Path(args.notebooks), say=lambda line: print(line, file=sys.stderr, flush=True)
    )
    if args.json:
        print(json.dumps({"machine": where, "notebooks": times}))
    else:
        print(markdown_table(times, where), end="")
    return 0


def _bench_stops(args: argparse.Namespace) -> int:
    """``bench --stops``: each long command stopped midway; how long its exit took."""
    from .experiment.stop_latency import stop_latencies

    stops = stop_latencies(progress=lambda line: print(line, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps([{**asdict(s), "last_line": s.last_line} for s in stops]))
        return 0
    for s in stops:
        left = f", {len(s.leftover_pids)} processes left" if s.leftover_pids else ""
        noise = ", noisy" if s.noisy else ""
        print(f"{s.name:30s} {s.signal:7s} {s.latency_s:6.2f} s  exit {s.returncode}{left}{noise}")
        print(f"    {s.last_line}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (the message and where to read more), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: The PolicyConfig fields ``train`` takes as options (their help is the fields' own); 0 for
#: the three training inputs trains on the recorded inputs alone, as the paper does.
TRAINING_INPUTS = ("torque_noise", "velocity_scale_noise", "radius_shift", "w_kl_u")


def _count(minimum: int):
    """An argparse type: an integer >= ``minimum`` (0 or -3 is refused, never read as "default")."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not an integer; expected an integer >= {minimum}"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value}: expected an integer >= {minimum}")
        return value

    return parse


def _number(expected: str, positive: bool):
    """An argparse type: a finite number, > 0 (``positive``) or >= 0; ``expected`` says which in
    the refusal."""
    import math

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number; expected {expected}"
            ) from None
        if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
            raise argparse.ArgumentTypeError(f"{text}: expected {expected}")
        return value

    return parse


_seconds = _number("a positive number of seconds", positive=True)
_non_negative = _number("a finite number >= 0", positive=False)


def _existing(path: str, what: str) -> Path:
    """``path`` if it is a checkpoint file or a published policy's folder (``model.safetensors``
    and ``config.json``); otherwise a one-line refusal naming the option."""
    from .learning.policy import WEIGHTS_FILE

    where = Path(path)
    if where.is_file() or (where.is_dir() and (where / WEIGHTS_FILE).is_file()):
        return where
    state = "is a folder without a policy" if where.is_dir() else "does not exist"
    raise ValueError(
        f"{what} {path}: {state}; expected a checkpoint file (checkpoint.pt) or a published "
        f"policy's folder (with {WEIGHTS_FILE})"
    )


def _directive(name: str):
    """An argparse type: a directive (``name`` = y_temp or y_phys) in [0, 1]."""
    from .task.directives import check_directive

    def parse(text: str) -> float:
        try:
            return check_directive(name, float(text))
        except ValueError:
            message = f"{name} = {text}: expected a number in [0, 1]"
            raise argparse.ArgumentTypeError(message) from None

    return parse


def _shared_options() -> dict[str, argparse.ArgumentParser]:
    """Parent parsers of the options several commands share (argparse ``parents=``)."""
    from .evaluation.rollout import DEFAULT_EXECUTION, ENSEMBLE_M, EXECUTIONS
    from .learning.model import CONFIGURATIONS, PRESETS

    progress = argparse.ArgumentParser(add_help=False)
    progress.add_argument("--no-progress", action="store_true", help="hide progress bars")
    directive = argparse.ArgumentParser(add_help=False)
    directive.add_argument(
        "--speed",
        type=_directive("y_temp"),
        default=0.5,
        help="y_temp in [0, 1] (1 = fast; default 0.5)",
    )
    directive.add_argument(
        "--force",
        type=_directive("y_phys"),
        default=0.5,
        help="y_phys in [0, 1] (1 = strong; default 0.5)",
    )
    policy = argparse.ArgumentParser(add_help=False)
    policy.add_argument(
        "--config",
        default="bimode",
        choices=sorted(CONFIGURATIONS),
        help="the ablation's configuration (default bimode)",
    )
    policy.add_argument(
        "--preset",
        default="cpu",
        choices=list(PRESETS),
        help="model size: quick (CI), cpu (default, minutes per run) or paper (GPU)",
    )
    policy.add_argument(
        "--device",
        default="cpu",
        help="torch device of the training: cpu (default), cuda, cuda:1, mps",
    )
    closed_loop = argparse.ArgumentParser(add_help=False)
    closed_loop.add_argument(
        "--execution",
        default=DEFAULT_EXECUTION,
        choices=EXECUTIONS,
        help=f"how chunks are played (default {DEFAULT_EXECUTION})",
    )
    closed_loop.add_argument(
        "--ensemble-m",
        type=float,
        default=ENSEMBLE_M,
        help="temporal-ensembling rate m with --execution ensemble "
        f"(default {ENSEMBLE_M:g}, ACT's)",
    )
    closed_loop.add_argument(
        "--time-limit",
        type=_seconds,
        default=None,
        help="s (default 1.5 x the longest demonstration)",
    )
    return {
        "progress": progress,
        "directive": directive,
        "policy": policy,
        "closed_loop": closed_loop,
    }


def build_parser() -> argparse.ArgumentParser:
    """The ``bimode-edu`` parser: one sub-command per stage of the experiment."""
    parser = _Parser(
        prog="bimode-edu", description="Bi-MoDe rebuilt in simulation (teaching package)."
    )
    parser.add_argument("--version", action="version", version=f"bimode-edu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    shared = _shared_options()
    for name, func, options, parents in _commands():
        text = " ".join((options.__doc__ or "").split())
        command = sub.add_parser(name, help=text, parents=[shared[p] for p in parents])
        command.set_defaults(func=func)
        options(command)
    return parser


def _commands() -> list[tuple]:
    """Each sub-command: (name, what it runs, its own options, the shared options it takes); the
    options function's docstring is the command's help."""
    return [
        ("teleop", _teleop, _teleop_options, ("progress",)),
        ("wipe", _wipe, _wipe_options, ("directive", "progress")),
        ("collect", _collect, _collect_options, ("progress",)),
        ("export-lerobot", _export_lerobot, _export_lerobot_options, ("progress",)),
        ("train", _train, _train_options, ("policy", "progress")),
        ("rollout", _rollout, _rollout_options, ("directive", "closed_loop", "progress")),
        ("evaluate", _evaluate, _evaluate_options, ("closed_loop", "progress")),
        ("reproduce", _reproduce, _reproduce_options, ("progress",)),
        ("bench", _bench, _bench_options, ()),
        ("exercises", _exercises, _exercises_options, ()),
    ]


def _teleop_options(c: argparse.ArgumentParser) -> None:
    """bilateral teleoperation demo: plots, meshcat HTML and metrics"""
    c.add_argument("--out", default="out/teleop", help="output folder (default out/teleop)")
    c.add_argument("--push", type=float, default=2.0, help="operator's push on the block (N)")
    c.add_argument("--quick", action="store_true", help="shorter runs (as BIMODE_EDU_QUICK=1)")


def _wipe_options(c: argparse.ArgumentParser) -> None:
    """one wiping demonstration: plot, meshcat HTML and features"""
    c.add_argument(
        "--seed", type=_count(0), default=0, help="the operator's variability (default 0)"
    )
    c.add_argument("--out", default="out/wipe", help="output folder (default out/wipe)")


def _collect_options(c: argparse.ArgumentParser) -> None:
    """the 45 demonstrations (HDF5 per episode), manifest and reference lines"""
    c.add_argument("--out", default="out/demos", help="dataset folder (default out/demos)")
    c.add_argument(
        "--demos-per-condition",
        type=_count(1),
        default=None,
        help="trials per condition (default 5; 1 with --quick)",
    )
    c.add_argument("--seed", type=_count(0), default=0, help="collection seed (default 0)")
    c.add_argument("--jobs", type=_count(1), default=None, help="worker processes (default: cores)")
    c.add_argument("--quick", action="store_true", help="one trial per condition")


def _export_lerobot_options(c: argparse.ArgumentParser) -> None:
    """the demonstrations as a LeRobotDataset v3.0 folder (Parquet; LeRobot's tools read it)"""
    c.add_argument("--out", required=True, help="a new or empty folder for the dataset")
    c.add_argument(
        "--dataset",
        default=None,
        help="dataset folder (default: the cached 45 demonstrations, collected if missing)",
    )
    c.add_argument(
        "--rate",
        type=int,
        choices=(100, 1000),
        default=100,
        help="frames per second: 100 (default), each frame as the policy sees it (the training "
        "filters), or 1000, the recording as stored",
    )


def _train_options(c: argparse.ArgumentParser) -> None:
    """train one policy configuration on the demonstrations"""
    c.add_argument("--seed", type=_count(0), default=0, help="training seed (default 0)")
    c.add_argument("--steps", type=_count(1), default=None, help="override the preset's steps")
    from .learning.model import PolicyConfig

    for name in TRAINING_INPUTS:
        help_text = PolicyConfig.describe(name).replace("%", "%%")
        c.add_argument(
            f"--{name.replace('_', '-')}", type=_non_negative, default=None, help=help_text
        )
    c.add_argument("--dataset", default=None, help="dataset folder (default: the cached one)")
    c.add_argument("--out", default=None, help="run folder (default out/train/CONFIG-PRESET-sSEED)")
    c.add_argument(
        "--resume",
        action="store_true",
        help="continue a stopped run in --out (with "
        "no checkpoint there: a notice, and training starts from step 0)",
    )


def _rollout_options(c: argparse.ArgumentParser) -> None:
    """closed loop: the trained policy drives the follower"""
    c.add_argument(
        "--checkpoint", default=None, help="a finished run (default: the cached cpu-preset Bi-MoDe)"
    )
    c.add_argument("--seed", type=_count(0), default=0, help="start-pose draw (default 0)")
    c.add_argument(
        "--grid",
        action="store_true",
        help="9 conditions x --seeds rollouts: TSR, features per level",
    )
    c.add_argument(
        "--response",
        action="store_true",
        help="each directive at 0, 0.25, .., 1 x the other's levels x --seeds rollouts: "
        "the realised features against the reference line (a dial or a switch?)",
    )
    c.add_argument(
        "--seeds", type=_count(1), default=5, help="rollouts per point with --grid or --response"
    )
    c.add_argument(
        "--first-seed",
        type=_count(0),
        default=0,
        help="with --grid or --response: start-pose draws "
        "FIRST .. FIRST + SEEDS - 1 (default 0, the evaluation's; choose execution "
        "options on others, e.g. 100)",
    )
    c.add_argument(
        "--dataset", default=None, help="demonstrations to compare with (default: cached)"
    )
    c.add_argument("--out", default="out/rollout", help="output folder (default out/rollout)")


def _evaluate_options(c: argparse.ArgumentParser) -> None:
    """the paper's evaluation of one checkpoint: TSR, MDE and slope ratio per
    axis against the demonstrations' reference lines, and the directive response (every
    directive 0 .. 1 x the other's levels; with the unseen levels' rollouts)"""
    c.add_argument("--checkpoint", required=True, help="a finished training run (checkpoint.pt)")
    c.add_argument(
        "--dataset",
        default=None,
        help="its demonstrations (default: found in the cache by its dataset key)",
    )
    c.add_argument("--seeds", type=_count(1), default=5, help="rollouts per condition (default 5)")
    c.add_argument("--out", default="out/evaluate", help="output folder (default out/evaluate)")


def _reproduce_options(c: argparse.ArgumentParser) -> None:
    """the whole experiment: collect, train the 2 x 2 ablation, evaluate, write
    results/PRESET/ (resumable)"""
    from .learning.model import PRESETS

    c.add_argument(
        "--preset",
        default="cpu",
        choices=list(PRESETS),
        help="model size: quick (CI), cpu (default, minutes per run) or paper (GPU)",
    )
    c.add_argument("--seeds", type=_count(1), default=1, help="training seeds per configuration")
    c.add_argument("--out", default="results", help="results root (default results/)")
    c.add_argument(
        "--device",
        default="cpu",
        help="torch device of the trainings: cpu "
        "(default) or cuda; rollouts and evaluation run on the CPU",
    )
    c.add_argument(
        "--jobs",
        type=_count(1),
        default=None,
        help="worker processes for the "
        "independent trainings and evaluations (default: one per core)",
    )
    c.add_argument(
        "--retrain",
        action="store_true",
        help="train every run (reusing only this machine's own cached trainings) instead of "
        "loading the published policies of the same configuration, seed and dataset",
    )
    c.add_argument(
        "--published-evaluations",
        action="store_true",
        help="read the evaluations published with the published policies instead of rolling "
        "them out again (the committed run's table in seconds; by default they are measured)",
    )
    c.add_argument(
        "--study",
        action="store_true",
        help="run the studies instead of the 2 x 2 ablation: the four configurations with our "
        "training inputs and the paper's, 5 seeds each, with intervals; and z_u's KL weight "
        "(46 trainings, of which 12 are the ablation's, published: about 4 h on two cores)",
    )
    c.add_argument(
        "--study-seeds",
        type=_count(1),
        default=None,
        metavar="N",
        help="with --study: training seeds per cell (default 5; the published study has 3). "
        "With --published-evaluations only the seeds beyond the published are trained: each "
        "of seeds 1-2 is 6 trainings, about 40 min on two cores",
    )


def _exercises_options(c: argparse.ArgumentParser) -> None:
    """the notebooks' exercises: list them, write the solved or the student notebooks, or grade
    submitted notebooks"""
    from .exercises.grader import CELL_TIMEOUT_S, POINTS, TIMEOUT_S

    c.formatter_class = argparse.RawDescriptionHelpFormatter
    c.description = (
        "The notebooks' exercises: list them, write the solved or the student notebooks, or grade "
        "submitted notebooks."
    )
    c.epilog = (
        "grade RUNS THE STUDENTS' CODE, as you, with your files and network: every cell of every\n"
        "notebook given. Run it where that does no harm, e.g. in a container that sees only the\n"
        "submissions, read-only, and no network:\n\n"
        '  docker run --rm -v "$PWD/submissions:/work:ro" -w /work --network none IMAGE \\\n'
        "      sh -c 'bimode-edu exercises grade --json *.ipynb' > grades.json\n\n"
        "(IMAGE: one with bimode-edu installed), or as a throwaway user account or VM.\n\n"
        "Each notebook runs from a copy in a temporary folder, in a fresh kernel; then the\n"
        "package's checks run again on the answers it defined, by name: what it printed counts\n"
        "for nothing. Points per exercise passed: "
        + ", ".join(f"{kind} {points}" for kind, points in POINTS.items())
        + ".\n"
        "Exit code: 0 every exercise passed, 1 some did not, 2 some notebook could not be\n"
        "graded (missing, unreadable, its kernel died or did not stop) or the command was\n"
        "refused. BIMODE_EDU_QUICK=1 runs the notebooks in quick mode."
    )
    c.usage = "%(prog)s {list,solve,student,grade} [NOTEBOOK ...] [options]"
    c.add_argument(
        "action",
        choices=["list", "solve", "student", "grade"],
        help="list: every exercise and what it teaches; solve / student: write the notebooks "
        "with every exercise solved / blank into --out; grade: run the NOTEBOOKs given and "
        "check each exercise's answer (it runs their code: see below)",
    )
    notebooks = c.add_argument(
        "notebooks",
        nargs="+",
        default=[],
        metavar="NOTEBOOK",
        help="with grade: the submitted notebooks (options may come before or after them)",
    )
    # nargs="+", not "*": argparse would match an empty "*" at once after the action, and refuse
    # the notebooks of `grade --json NB ...`; "+" waits for them. None is an error of its own.
    notebooks.required = False
    c.add_argument("--from", dest="source", default=None, help="notebook folder (default: ours)")
    c.add_argument(
        "--out",
        default=None,
        help="with solve / student: the folder to write into. A notebook already there is "
        "refused (a student's answers would be lost) unless --force; the notebooks are moved "
        "into place only once all are written, so a failure (a full disk) leaves none of them",
    )
    c.add_argument(
        "--force",
        action="store_true",
        help="with solve / student: overwrite the notebooks of the same names in --out",
    )
    c.add_argument(
        "--json",
        action="store_true",
        help="with grade: print one JSON object (every notebook's report and the totals) instead "
        "of the lines",
    )
    c.add_argument(
        "--json-out",
        default=None,
        metavar="FILE",
        help="with grade: also write that JSON object to FILE",
    )
    c.add_argument(
        "--cell-timeout",
        type=float,
        default=CELL_TIMEOUT_S,
        metavar="S",
        help="with grade: the most one cell, or one exercise's check, may run; a cell past it is "
        f"interrupted and named, and the notebook goes on (default {CELL_TIMEOUT_S:g})",
    )
    c.add_argument(
        "--timeout",
        type=float,
        default=TIMEOUT_S,
        metavar="S",
        help="with grade: the most one notebook's cells may run in all; the cells after it are "
        f"skipped (default {TIMEOUT_S:g})",
    )
    c.add_argument(
        "--notebook",
        type=_count(1),
        default=None,
        metavar="N",
        help="with grade: which of our notebooks the submissions are (default: from each file's "
        "name, 01_... or alice_01_..., else from its exercise cells)",
    )


#: What each exercises action does with every exercise (it takes no ids).
_EXERCISES_WHAT = {
    "list": "lists every exercise",
    "solve": "writes every notebook of --from, each exercise solved, into --out",
    "student": "writes every notebook of --from, each exercise blank, into --out",
}


def _exercises(args: argparse.Namespace) -> int:
    from .exercises import EXERCISES
    from .exercises.notebooks import write_versions
    from .runtime.files import check_output_dir, write_json

    if args.action != "grade" and args.notebooks:
        raise ValueError(
            f"exercises {args.action}: takes no exercise ids or notebooks (got "
            f"{' '.join(args.notebooks)}); it {_EXERCISES_WHAT[args.action]}"
        )
    if args.action == "list":
        for eid, ex in EXERCISES.items():
            print(f"{eid:4s} {ex.kind:11s} {ex.title:45s} {ex.teaches}")
        return 0
    if args.action in ("solve", "student"):
        if args.out is None:
            raise ValueError(f"exercises {args.action}: --out FOLDER is needed")
        source = Path(args.source) if args.source else _our_notebooks()
        out = check_output_dir(args.out)
        written = write_versions(source, out, solved=args.action == "solve", force=args.force)
        what = "solved" if args.action == "solve" else "blank, as students get them"
        print(f"wrote {len(written)} notebooks, every exercise {what}, to {out}/")
        return 0
    if not args.notebooks:
        raise ValueError("exercises grade: give the submitted notebooks (NOTEBOOK ...)")
    from .exercises.grader import grade_batch, keep_output_private, report_lines, total_lines
    from .runtime.interrupts import keeping

    if args.json_out:
        check_output_dir(Path(args.json_out).parent, "--json-out")
    keep_output_private()
    done: list[dict] = []

    def printed(report: dict) -> None:
        done.append(report)
        if not args.json:
            print("\n".join(report_lines(report)), flush=True)

    def described() -> str | None:
        if not done or args.json:
            return None
        return f"the reports of {len(done)} of {len(args.notebooks)} notebooks, printed above"

    with keeping(described):
        batch = grade_batch(
            args.notebooks,
            cell_timeout=args.cell_timeout,
            timeout=args.timeout,
            number=args.notebook,
            on_report=printed,
        )
    if args.json_out:
        write_json(args.json_out, batch, strict=True)
    if args.json:
        print(json.dumps(batch, indent=2), flush=True)
    else:
        print("\n".join(total_lines(batch)), flush=True)
    return batch["exit_code"]


def _bench_options(c: argparse.ArgumentParser) -> None:
    """throughput of the simulator, controller, training and rollouts"""
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.add_argument(
        "--steps", type=_count(1), default=4000, help="ticks per timed run (default 4000)"
    )
    c.add_argument(
        "--repeats", type=_count(1), default=5, help="timed runs per measurement (median)"
    )
    c.add_argument(
        "--no-rollouts",
        action="store_true",
        help="skip the closed-loop measurements (they need the cpu-preset policy, "
        "trained first if it is not cached)",
    )
    c.add_argument(
        "--no-collect",
        action="store_true",
        help="skip timing one whole collection of the 45 demonstrations (a minute or two)",
    )
    c.add_argument(
        "--stops",
        action="store_true",
        help="instead: how long each long command takes to stop after Ctrl-C or SIGTERM, "
        "stopped midway in a temporary folder (about 5 min)",
    )
    c.add_argument(
        "--notebooks",
        nargs="?",
        const="notebooks",
        default=None,
        metavar="DIR",
        help="instead: each notebook's wall time in full mode, from an empty cache and warm "
        "(DIR default notebooks/; about 15 min)",
    )
    c.add_argument(
        "--no-export",
        action="store_true",
        help="skip the LeRobot export timings (they need the 45 demonstrations, collected first "
        "if they are not cached)",
    )


def _interrupted(args: argparse.Namespace, argv: list[str]) -> str:
    """The one line an interrupted command prints: exactly what of its work was kept, and where
    (:func:`~bimode_edu.runtime.interrupts.kept`), and the command that goes on from there."""
    from .runtime.interrupts import kept

    what = kept()
    if not what:
        return f"bimode-edu {args.command}: interrupted; nothing of it was kept"
    again = ["bimode-edu", *argv]
    if args.command == "train" and "--resume" not in argv:
        again.append("--resume")
    return (
        f"bimode-edu {args.command}: interrupted; kept {'; '.join(what)}; "
        f"continue with: {' '.join(again)}"
    )


def _message(err: Exception) -> str:
    """One line for an expected failure: a file system error names its path and reason."""
    if isinstance(err, OSError) and err.filename is not None:
        where = f"{err.filename}" + (f" -> {err.filename2}" if err.filename2 else "")
        return f"{where}: {err.strerror or err}"
    return str(err).splitlines()[0] if str(err) else type(err).__name__


def _bars_without_semaphores() -> None:
    """tqdm guards its bars with a multiprocessing lock: a named semaphore in /dev/shm that a
    command killed with -9 would leave behind. A command's bars live in one process, so a thread
    lock guards them as well."""
    import threading

    from tqdm.std import tqdm

    tqdm.set_lock(threading.RLock())


def _end_bars() -> bool:
    """Close every progress bar still on the screen, so that what follows starts a line; True if
    one was drawn (its line is then ended)."""
    from tqdm import tqdm

    bars = list(getattr(tqdm, "_instances", ()))
    for bar in bars:
        bar.close()
    return any(not bar.disable for bar in bars)


def run() -> int:
    """The ``bimode-edu`` command as a process: :func:`main` on the command line; a stop that
    comes once its work has ended gets one line and the command's own exit code, not a silent
    -15 (:mod:`~bimode_edu.runtime.interrupts`)."""
    from .runtime.interrupts import exit_after_cleanup

    code = [1]  # should main end in a traceback: Python's own code
    exit_after_cleanup(lambda: code[0])
    code[0] = main(process=True)
    return code[0]


def main(argv: list[str] | None = None, process: bool = False) -> int:
    """Run one ``bimode-edu`` command (``argv``, default the command line) and return its exit
    code: 0 done, 2 refused or failed in one line, 130 stopped. ``process``: see :func:`run`."""
    from .runtime.interrupts import handle_signals, work_done

    argv = list(sys.argv[1:] if argv is None else argv)
    with handle_signals(process):  # SIGTERM ends a command as Ctrl-C does
        name, code = _command(argv)
        work_done(name, code)  # a stop from here on interrupts nothing, and says so
        return code


def _command(argv: list[str]) -> tuple[str, int]:
    """(what to call the command in a last line, its exit code); under :func:`handle_signals`."""
    from .runtime.interrupts import stop_requested

    try:
        args = build_parser().parse_args(argv)  # (imports torch and MuJoCo: seconds)
    except SystemExit as done:  # --help, --version, or a bad argument (said in one line)
        return "bimode-edu", int(done.code or 0)
    except BaseException as err:  # Ctrl-C while importing, or an error of its own
        # (a C extension's import turns a KeyboardInterrupt into an ImportError)
        if not isinstance(err, KeyboardInterrupt) and not stop_requested():
            raise
        print("\nbimode-edu: interrupted while starting; nothing was done", file=sys.stderr)
        return "bimode-edu", 130
    name = f"bimode-edu {args.command}"
    _bars_without_semaphores()
    try:
        return name, args.func(args)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: one line, no traceback
        # (a bar closed later would draw itself again below the line; a closed one ends its line)
        lead = "" if _end_bars() else "\n"
        print(f"{lead}{_interrupted(args, argv)}", file=sys.stderr)
        return name, 130
    except Exception as err:
        if stop_requested():  # what the stop broke on its way (an import, a write)
            lead = "" if _end_bars() else "\n"
            print(f"{lead}{_interrupted(args, argv)}", file=sys.stderr)
            return name, 130
        if not isinstance(err, (ValueError, OSError)):
            raise  # a bug: its traceback
        # bad input, a refused file or folder, a full disk: one line, of its own
        _end_bars()
        print(f"{name}: error: {_message(err)}", file=sys.stderr)
        return name, 2


if __name__ == "__main__":
    raise SystemExit(run())
