"""Figures of the studies (:mod:`~bimode_edu.experiment.study`): MDE with intervals by
configuration and training inputs, and what z_u's KL weight does."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..evaluation.results import DISPLAY_NAMES

INPUT_COLOURS = {"ours": "tab:blue", "paper": "tab:orange"}


def plot_main_effects(record: dict):
    """MDE of every configuration with its 95 % interval, with our training inputs and with the
    paper's, one panel per axis: where the bars of two cells overlap, the study cannot tell
    them apart."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    names = list(DISPLAY_NAMES)
    for ax, axis in zip(axes, ("physical", "temporal"), strict=True):
        for k, (inputs, rows) in enumerate(record["table"].items()):
            x = np.arange(len(names)) + (k - 0.5) * 0.3
            m = [rows[n][f"{axis} mde"] for n in names]
            mean = np.array([v["mean"] for v in m])
            lo = mean - np.array([v["ci"][0] for v in m])
            hi = np.array([v["ci"][1] for v in m]) - mean
            colour = INPUT_COLOURS[inputs]
            label = {"ours": "our training inputs", "paper": "the paper's training inputs"}[inputs]
            ax.errorbar(x, mean, yerr=[lo, hi], fmt="o", capsize=3, color=colour, label=label)
            for xi, v in zip(x, m, strict=True):
                ax.plot([xi] * len(v["per_seed"]), v["per_seed"], ".", color="0.6", ms=3)
        ax.set_xticks(range(len(names)), [DISPLAY_NAMES[n] for n in names], rotation=15)
        ax.set_ylabel(f"{axis} MDE (lower is better)")
        ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    n = record["seeds"]
    over = f"{n} training seeds and rollouts" if n > 1 else "the rollouts of one training seed"
    fig.suptitle(f"MDE with 95 % intervals over {over}")
    fig.tight_layout()
    return fig


def plot_zu(record: dict):
    """Against z_u's KL weight: how much z_u carries (its KL to the prior, and how far its
    posterior mean moves from sample to sample), and the temporal and physical MDE with z_u = 0
    (the paper's inference) and with z_u drawn from the prior, each training seed marked."""
    zu = record["zu"]
    w = np.array([z["w_kl_u"] for z in zu.values()])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for key, label, marker in (
        ("kl_u", "KL of z_u (nats)", "o"),
        ("zu_spread", "spread of its mean", "s"),
    ):
        for wi, z in zip(w, zu.values(), strict=True):
            axes[0].plot(
                [wi] * len(z["posterior"][key]), z["posterior"][key], marker, color="0.5", ms=4
            )
        axes[0].plot(
            w, [np.mean(z["posterior"][key]) for z in zu.values()], marker + "-", label=label
        )
    axes[0].set(xscale="log", xlabel="w_kl_u", title="what z_u carries")
    axes[0].legend(fontsize=8)
    for ax, axis in zip(axes[1:], ("temporal", "physical"), strict=True):
        for mode, colour in (("zero", "tab:blue"), ("prior", "tab:red")):
            s = [z["mde"][mode][axis] for z in zu.values()]
            mean = np.array([v["mean"] for v in s])
            err = [mean - [v["ci"][0] for v in s], [v["ci"][1] for v in s] - mean]
            label = "z_u = 0" if mode == "zero" else "z_u ~ prior"
            x = w * (1.08 if mode == "prior" else 1.0)
            ax.errorbar(x, mean, yerr=err, fmt="o-", capsize=3, color=colour, label=label)
            for xi, v in zip(x, s, strict=True):  # each training seed: a failing one shows
                ax.plot([xi] * len(v["per_seed"]), v["per_seed"], "x", color=colour, ms=5)
        ax.set(xscale="log", xlabel="w_kl_u", ylabel=f"{axis} MDE", title=f"{axis} adherence")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_factor_effects(record: dict):
    """Each factor's main effect on MDE (the mean MDE of the cells with it minus those without;
    below 0: the factor helps), per axis, with our training inputs and with the paper's, beside
    the paper's own effect and the training inputs' effect: the bootstrap interval as a thick
    bar, the Welch t-interval over training seeds as a thin one (two or more seeds)."""
    rows = [("decoder conditioning", "decoder\nconditioning"), ("no z_u", "no z_u")]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=False)
    paper = {(c["claim"], c["axis"]): c["paper"] for c in record["claims"]}
    for ax, axis in zip(axes, ("physical", "temporal"), strict=True):
        ticks = []
        for k, (factor, label) in enumerate(rows):
            for j, inputs in enumerate(record["main_effects"]):
                e = record["main_effects"][inputs][factor][axis]
                _effect_bar(ax, k + (j - 0.5) * 0.3, e, INPUT_COLOURS[inputs])
            ax.plot(k + 0.3, paper[(f"main effect of {factor}", axis)], "k*", ms=9)
            ticks.append(label)
        _effect_bar(ax, len(rows), record["inputs_effect"][axis], "tab:green")
        ticks.append("our inputs\n(vs the paper's)")
        ax.axhline(0, color="0.3", lw=0.8)
        ax.set_xticks(range(len(ticks)), ticks)
        ax.set_ylabel(f"effect on {axis} MDE (< 0 helps)")
        ax.grid(axis="y", alpha=0.3)
    handles = [
        plt.Line2D([], [], color=INPUT_COLOURS["ours"], marker="o", label="our training inputs"),
        plt.Line2D([], [], color=INPUT_COLOURS["paper"], marker="o", label="the paper's inputs"),
        plt.Line2D([], [], color="k", marker="*", ls="", label="the paper's Table II"),
    ]
    axes[0].legend(handles=handles, fontsize=8)
    n = record["seeds"]
    thin = "; thin: Welch t over the seeds" if n > 1 else ""
    seeds = f"{n} training seed{'s' if n > 1 else ''}"
    fig.suptitle(f"Main effects, {seeds} per cell (thick: 95 % bootstrap{thin})")
    fig.tight_layout()
    return fig


def _effect_bar(ax, x: float, e: dict, colour: str) -> None:
    """One effect: its point, its bootstrap interval (thick) and Welch t-interval (thin)."""
    lo, hi = e.get("seed_ci", [np.nan, np.nan])
    if np.isfinite(lo) and np.isfinite(hi):
        ax.plot([x, x], [lo, hi], color=colour, lw=1, alpha=0.7)
    ax.plot([x, x], e["ci"], color=colour, lw=5, alpha=0.5, solid_capstyle="butt")
    ax.plot(x, e["effect"], "o", color=colour)
