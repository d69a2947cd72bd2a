"""Figures of the reproduced experiment: the paper's adherence and joint-profile figures, and the
seed-spread, unseen-level and interference figures of the studies beyond the paper."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from ..evaluation.results import DISPLAY_NAMES, PAPER_TABLE_II
from ..task.directives import AXES, FORCE_NAMES, LEVELS, SPEED_NAMES
from .style import level_colour, smooth

COLOURS = {
    "baseline": "tab:gray",
    "no-zu": "tab:orange",
    "decoder-conditioned": "tab:green",
    "bimode": "tab:blue",
}
TITLES = {"temporal": "stroke duration (s)", "physical": "physical feature (Nm)"}


def _nanmean(values) -> float:
    """Mean of the finite values; NaN (silently) when there is none."""
    v = np.asarray(values, dtype=float)
    return float(v[np.isfinite(v)].mean()) if np.isfinite(v).any() else float("nan")


def _nanextreme(values, how) -> float:
    """``how`` (np.min, np.max) of the finite values; NaN when there is none."""
    v = np.asarray(values, dtype=float)
    return float(how(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan")


def _rows(evs: Sequence[dict]) -> list[dict]:
    return [r for e in evs for r in e["rows"]]


def _group_means(rows: Sequence[dict], feature: str, label: str, levels=LEVELS):
    x = np.array([r[label] for r in rows], dtype=float)
    y = np.array([r[feature] for r in rows], dtype=float)
    y = np.where(np.isfinite(y), y, np.nan)
    return (
        np.array(
            [np.nanmean(y[x == v]) if np.isfinite(y[x == v]).any() else np.nan for v in levels]
        ),
        x,
        y,
    )


def plot_adherence_grid(evaluations: Mapping[str, Sequence[dict]], reference: dict):
    """The paper's adherence figure: per configuration (columns), stroke duration against the
    speed directive (top) and the physical feature against the force directive (bottom); trials
    (dots, every seed), group means, each seed's fitted line, and the reference line (dashed)."""
    names = [n for n in DISPLAY_NAMES if n in evaluations]
    fig, axes = plt.subplots(
        2, len(names), figsize=(3.2 * len(names), 6.2), sharey="row", squeeze=False
    )
    grid = np.linspace(0, 1, 11)
    for j, name in enumerate(names):
        evs, colour = evaluations[name], COLOURS[name]
        for i, (feature, label, _, _) in enumerate(AXES):
            ax = axes[i, j]
            ref = reference[feature]
            ax.plot(grid, ref["a"] * grid + ref["b"], "k--", lw=1.2, label="reference")
            means, x, y = _group_means(_rows(evs), feature, label)
            jitter = np.random.default_rng(0).uniform(-0.03, 0.03, x.size)
            ax.scatter(x + jitter, y, s=8, color=colour, alpha=0.35, lw=0)
            ax.plot(LEVELS, means, "o", color=colour, ms=6, label="group mean")
            for k, e in enumerate(evs):
                line = e["axes"][feature]["line"]
                if line is not None:
                    ax.plot(
                        grid,
                        line["a"] * grid + line["b"],
                        color=colour,
                        lw=1.2,
                        alpha=0.8,
                        label="fitted line" if k == 0 else None,
                    )
            m = [e["axes"][feature]["mde"] for e in evs]
            s = [e["axes"][feature]["slope_ratio"] for e in evs]
            head = f"{DISPLAY_NAMES[name]}\n" if i == 0 else ""
            ax.set_title(head + _metrics_title(m, s), fontsize=9)
            names_ = SPEED_NAMES if label == "y_temp" else FORCE_NAMES
            ax.set_xticks(list(LEVELS), [f"{v:g}\n{names_[v]}" for v in LEVELS], fontsize=8)
            ax.set_xlabel(f"commanded {label}", fontsize=8)
            if j == 0:
                ax.set_ylabel(TITLES[feature])
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_profiles(demos: Sequence, showcase: Mapping[str, dict]):
    """The paper's joint-profile figure: Joint2 and Joint3 angles at the three speed directives
    (moderate force) and their torques at the three force directives (moderate speed), the
    demonstrations (left) beside Bi-MoDe's rollouts (right). Joint1, which sweeps the cleaner
    in this task (Joint2 and Joint3 hold the pad's height), heads the angle rows."""
    fig, axes = plt.subplots(5, 2, figsize=(10, 10.5), sharex="col", sharey="row")
    colours = {0.0: "tab:blue", 0.5: "tab:green", 1.0: "tab:red"}
    for col, source in enumerate(("demonstrations", "Bi-MoDe")):
        for v in LEVELS:
            for kind, (yt, yp), rows, names in (
                ("angle", (v, 0.5), (0, 1, 2), SPEED_NAMES),
                ("torque", (0.5, v), (3, 4), FORCE_NAMES),
            ):
                if source == "demonstrations":
                    d = next((d for d in demos if tuple(d.labels) == (yt, yp)), None)
                    if d is None:
                        continue
                    t = d.time
                    q = d.angles()[:, 0:3] if kind == "angle" else smooth(d.press_torques, d.dt)
                else:
                    key = f"{yt:g},{yp:g}"
                    if key not in showcase:
                        continue
                    t = np.asarray(showcase[key]["time"])
                    q = np.asarray(showcase[key][kind])
                for k, row in enumerate(rows):
                    axes[row, col].plot(
                        t, q[:, k], color=colours[v], lw=1, label=f"{v:g} {names[v]}"
                    )
        axes[0, col].set_title(f"{source}: angles by speed directive (force 0.5)", fontsize=9)
        axes[3, col].set_title(f"{source}: torques by force directive (speed 0.5)", fontsize=9)
        axes[4, col].set_xlabel("time (s)")
    labels = (
        "Joint1 angle (rad)",
        "Joint2 angle (rad)",
        "Joint3 angle (rad)",
        "Joint2 torque (Nm)",
        "Joint3 torque (Nm)",
    )
    for r, label in enumerate(labels):
        axes[r, 0].set_ylabel(label, fontsize=8)
    axes[0, 0].legend(fontsize=7, title="y_temp", title_fontsize=7)
    axes[3, 0].legend(fontsize=7, title="y_phys", title_fontsize=7)
    fig.tight_layout()
    return fig


def _metrics_title(mde: Sequence[float], slope: Sequence[float]) -> str:
    """ "MDE x, slope y" over seeds; where no seed has a fitted line, says why nothing is drawn."""
    if not np.isfinite(np.asarray(mde, dtype=float)).any():
        return "MDE —, slope —: no fitted line\n(no level had a rollout with three strokes)"
    return f"MDE {_nanmean(mde):.3f}, slope {_nanmean(slope):.3f}"


def plot_seed_spread(record: dict):
    """MDE and slope ratio on both axes per configuration: each training seed (dots), their
    mean (bar), and the paper's value (black x) for orientation."""
    rows = record["rows"]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4))
    panels = [(a, m) for a in ("physical", "temporal") for m in ("mde", "slope_ratio")]
    for ax, (axis, metric) in zip(axes, panels, strict=True):
        for i, r in enumerate(rows):
            s = r[axis][metric]
            vals = np.asarray(s["per_seed"], dtype=float)
            ax.bar(
                i,
                s["mean"] if s["mean"] is not None and np.isfinite(s["mean"]) else 0,
                color=COLOURS[r["configuration"]],
                alpha=0.45,
            )
            ax.scatter(
                np.full(vals.size, i) + np.linspace(-0.15, 0.15, vals.size),
                vals,
                s=14,
                color=COLOURS[r["configuration"]],
                zorder=3,
            )
            ax.scatter(
                i,
                PAPER_TABLE_II[r["configuration"]][axis][metric],
                marker="x",
                color="k",
                zorder=4,
                label="paper" if i == 0 else None,
            )
        if metric == "slope_ratio":
            ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.set_xticks(
            range(len(rows)),
            [DISPLAY_NAMES[r["configuration"]].split(" (")[0] for r in rows],
            rotation=30,
            fontsize=7,
        )
        measured = [np.isfinite(np.asarray(r[axis][metric]["per_seed"], float)).any() for r in rows]
        note = "" if any(measured) else "\nnothing measured (no fitted line): only the paper's x"
        ax.set_title(f"{axis} {metric.replace('_', ' ')}{note}", fontsize=9)
    axes[0].legend(fontsize=7)
    n = max(len(r["train_seeds"]) for r in rows)
    fig.suptitle(f"spread over {n} training seed{'s' * (n > 1)} (dots), mean (bars)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_unseen(unseen: Sequence[dict], trained: Sequence[dict], reference: dict):
    """Unseen directives 0.25 and 0.75 (open markers) beside the trained levels (filled), per
    axis, with the reference line (dashed) and each seed's own line through the trained levels."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    grid = np.linspace(0, 1, 11)
    for ax, (feature, label, _, _) in zip(axes, AXES, strict=True):
        ref = reference[feature]
        ax.plot(grid, ref["a"] * grid + ref["b"], "k--", lw=1.2, label="reference line")
        for k, (u, e) in enumerate(zip(unseen, trained, strict=True)):
            means, _, _ = _group_means(e["rows"], feature, label)
            ax.plot(
                LEVELS, means, "o", color="tab:blue", label="trained levels" if k == 0 else None
            )
            line = e["axes"][feature]["line"]
            if line is not None:
                ax.plot(
                    grid,
                    line["a"] * grid + line["b"],
                    color="tab:blue",
                    lw=0.8,
                    alpha=0.6,
                    label="line through trained levels" if k == 0 else None,
                )
            lv = [float(v) for v in u["axes"][feature]["per_level"]]
            m = [u["axes"][feature]["per_level"][str(v)]["mean"] for v in lv]
            sd = [u["axes"][feature]["per_level"][str(v)]["std"] for v in lv]
            ax.errorbar(
                lv,
                m,
                yerr=sd,
                fmt="o",
                mfc="white",
                color="tab:red",
                capsize=3,
                label="unseen levels (mean ± std)" if k == 0 else None,
            )
        ax.set_xticks([0, 0.25, 0.5, 0.75, 1])
        ax.set_xlabel(f"commanded {label}")
        ax.set_ylabel(TITLES[feature])
        ax.legend(fontsize=7)
    fig.suptitle(
        f"Bi-MoDe at directive levels never demonstrated ({len(unseen)} training "
        f"seed{'s' * (len(unseen) > 1)})",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def plot_interference(record: dict):
    """Cross-axis interference per configuration and in the demonstrations: the change of each
    feature when only the other directive changes, as a fraction of its demonstrated range."""
    rows = record["rows"]
    fig, ax = plt.subplots(figsize=(7.5, 3.4))
    keys = (
        ("physical_by_speed", "physical feature, speed directive 0 → 1"),
        ("temporal_by_force", "stroke duration, force directive 0 → 1"),
    )
    width = 0.38
    names = [DISPLAY_NAMES[r["configuration"]].split(" (")[0] for r in rows]
    demo = record.get("demonstrations")
    if demo:
        names.append("Demonstrations")
    for k, (key, label) in enumerate(keys):
        means = [r["interference"][key]["mean"] for r in rows]
        stds = [r["interference"][key]["std"] for r in rows]
        if demo:
            means.append(demo[key]["fraction"])
            stds.append(0.0)
        ax.bar(
            np.arange(len(names)) + (k - 0.5) * width,
            means,
            width,
            yerr=stds,
            capsize=3,
            label=label,
        )
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(range(len(names)), names, fontsize=8)
    ax.set_ylabel("fraction of the demonstrated range")
    ax.legend(fontsize=7)
    ax.set_title("cross-axis interference (0 = the other directive has no effect)", fontsize=9)
    fig.tight_layout()
    return fig


def plot_response(responses: Mapping[str, Sequence[dict]], reference: dict):
    """The picture that shows a switch: per configuration (columns), the realised feature
    against its directive from 0 to 1 (rows: speed, force), one curve per trained level of the
    other directive (mean over training seeds, bars the seeds' range), beside the
    demonstrations' reference line (dashed) and its ± 0.1 R band.
    ``responses``: :func:`~bimode_edu.evaluation.protocol.directive_response` per seed per
    configuration."""
    names = [n for n in DISPLAY_NAMES if n in responses]
    fig, axes = plt.subplots(
        2, len(names), figsize=(3.2 * len(names), 6.2), sharey="row", squeeze=False
    )
    for j, name in enumerate(names):
        for i, (feature, own, other, _) in enumerate(AXES):
            ax, seeds = axes[i, j], [r[feature] for r in responses[name]]
            ref = reference[feature]
            x = np.array(seeds[0]["levels"])
            line = ref["a"] * x + ref["b"]
            ax.plot(x, line, "k--", lw=1, label="reference line")
            ax.fill_between(x, line - 0.1 * ref["R"], line + 0.1 * ref["R"], color="0.85", lw=0)
            for o in LEVELS:
                means = np.array([s["curves"][f"{o:g}"]["mean"] for s in seeds], dtype=float)
                mid = np.array([_nanmean(col) for col in means.T])
                lo = np.array([_nanextreme(col, np.min) for col in means.T])
                hi = np.array([_nanextreme(col, np.max) for col in means.T])
                names_other = SPEED_NAMES if other == "y_temp" else FORCE_NAMES
                ax.errorbar(
                    x + 0.012 * (o - 0.5),
                    mid,
                    yerr=[mid - lo, hi - mid],
                    fmt="o-",
                    ms=4,
                    capsize=3,
                    color=level_colour(o),
                    label=f"{other} {o:g} ({names_other[o]})",
                )
            worst = max(s["worst_error_R"] for s in seeds)
            ax.set_title(
                f"{DISPLAY_NAMES[name]}\nworst point {worst:.2f} R"
                if i == 0
                else f"worst point {worst:.2f} R",
                fontsize=9,
            )
            ax.set_xlabel(f"commanded {own}")
            if j == 0:
                ax.set_ylabel(f"{TITLES[feature]}")
            ax.set_xticks(x)
            ax.legend(fontsize=6, loc="best")
    fig.suptitle(
        "Directive response: the realised feature at every directive, one curve per level "
        "of the other\ndirective (mean over training seeds, bars their range; grey: the "
        "reference line ± 0.1 R)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
