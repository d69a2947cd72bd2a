"""Figures of a trained policy: loss curves and the learned constrained latent z_c by label."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ..task.directives import FORCE_NAMES, LEVELS, SPEED_NAMES, level_index
from .style import level_colour


def plot_losses(log: list[dict]):
    """Training (and validation, where held out) losses against the optimisation step."""
    steps = [e["step"] for e in log]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.0))
    titles = {"loss": "total", "rec": "L1 reconstruction", "kl": "KL", "modi": "modifier BCE"}
    for ax, (key, title) in zip(axes, titles.items(), strict=True):
        ax.plot(steps, [e[f"train_{key}"] for e in log], label="train")
        val = [(e["step"], e[f"val_{key}"]) for e in log if f"val_{key}" in e]
        if val:
            ax.plot(*zip(*val, strict=True), "o-", label="validation (held-out episodes)")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("step")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


@torch.no_grad()
def plot_latents(model, data, commands: torch.Tensor, max_points: int = 3000):
    """Posterior-mean z_c of training samples against their labels, with the per-level medians
    (the latent commands used at inference)."""
    model.eval()
    idx = torch.linspace(0, len(data) - 1, min(max_points, len(data))).long()
    b = data.batch(idx)
    mu, _ = model.encode_posterior(b["state"], b["actions"], b["pad"])
    z, labels = mu[:, :2].numpy(), b["labels"].numpy()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for s, (ax, names, axis) in enumerate(
        zip(axes[:2], (SPEED_NAMES, FORCE_NAMES), ("temporal", "physical"), strict=True)
    ):
        for level in LEVELS:
            sel = np.isclose(labels[:, s], level)
            ax.hist(z[sel, s], bins=40, alpha=0.55, color=level_colour(level), label=names[level])
            ax.axvline(float(commands[s, level_index(level)]), color=level_colour(level), ls="--")
        ax.set_title(f"z_c,{s} by {axis} label (dashed: median = command)", fontsize=9)
        ax.set_xlabel(f"z_c,{s}")
        ax.legend(fontsize=7)
    colours = [level_colour(v) for v in labels[:, 1]]
    axes[2].scatter(z[:, 0], z[:, 1], s=3, c=colours, alpha=0.5)
    axes[2].set_xlabel("z_c,0 (temporal)")
    axes[2].set_ylabel("z_c,1 (physical)")
    axes[2].set_title("z_c coloured by force level", fontsize=9)
    fig.tight_layout()
    return fig


def plot_chunks(policy, demos, episodes, every_s: float = 0.4, window_s: float | None = 4.0):
    """Teacher-forced chunks beside the recorded future: per episode (one panel each), the
    recorded leader's Joint1 (grey) and, every ``every_s`` s, the chunk the policy predicts from
    the recorded follower state at that moment under its latent command (coloured). A flat chunk
    shows as a horizontal dash; a good one lies on the grey line. ``window_s``: the first that
    many seconds of the strokes (None: the whole episode)."""
    from ..data.dataset import POLICY_RATE_HZ, at_policy_rate

    fig, axes = plt.subplots(1, len(episodes), figsize=(4.3 * len(episodes), 3.2), squeeze=False)
    k = policy.chunk
    for ax, i in zip(axes[0], episodes, strict=True):
        ep = demos.episodes[i]
        t, follower, leader = at_policy_rate(ep)
        start = float(ep.stroke_times[0]) - 0.3
        stop = len(t) - k if window_s is None else min(len(t) - k, int((start + window_s) * 100))
        queries = np.arange(int(start * POLICY_RATE_HZ), stop, int(every_s * POLICY_RATE_HZ))
        z = np.repeat(policy.latent(ep.y_temp, ep.y_phys)[None], len(queries), axis=0)
        chunks = policy.predict(follower[queries], z)  # (Q, k, 15)
        sel = (t >= start) & (t <= t[min(stop + k, len(t) - 1)])
        ax.plot(t[sel], leader[sel, 0], color="0.6", lw=2.5, label="recorded leader")
        colour = level_colour(ep.y_temp)
        for n, q in enumerate(queries):
            label = "predicted chunks" if n == 0 else None
            ax.plot(t[q + 1 : q + 1 + k], chunks[n, :, 0], color=colour, lw=1.2, label=label)
            ax.plot(t[q], follower[q, 0], "o", ms=3, color="k")
        name = SPEED_NAMES.get(ep.y_temp, f"speed {ep.y_temp:g}")
        ax.set_title(f"{name}, force {ep.y_phys:g} (episode {i})", fontsize=9)
        ax.set_xlabel("time (s)")
    axes[0, 0].set_ylabel("Joint1 (rad)")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(
        f"Teacher-forced chunks ({k} steps = {k / POLICY_RATE_HZ:g} s) against the recorded "
        "future (dots: the state each chunk starts from)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def plot_directive_map(directive_map: dict):
    """A checkpoint's :func:`~bimode_edu.learning.fidelity.directive_map`, per axis: the policy's
    teacher-forced mid-stroke response along the linear latent path (the step an L1 decoder makes
    between two levels' medians), the line through its own level responses that a dial would
    follow, and where the map places each directive on the path."""
    grid = np.asarray(directive_map["grid"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    panels = (
        ("physical", "press at the chunk's end (Nm)", axes[0], lambda m: m),
        ("temporal", "stroke time ∝ 1 / displacement (1/rad)", axes[1], lambda m: 1 / m),
    )
    for axis, ylabel, ax, shown in panels:
        response = np.asarray(directive_map[f"{axis}_response"])
        at = [int(np.argmin(np.abs(grid - v))) for v in LEVELS]
        ax.plot(grid, shown(response), "o-", ms=3, label="along the linear latent path")
        ax.plot(grid[at], shown(response[at]), "k--", lw=1, label="line through its levels")
        ax.set_xlabel(f"directive ({'force' if axis == 'physical' else 'speed'})")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{axis}: teacher-forced mid-stroke response", fontsize=9)
        ax.legend(fontsize=7)
    for axis, colour in (("physical", "tab:red"), ("temporal", "tab:blue")):
        axes[2].plot(grid, directive_map[axis], "o-", ms=3, color=colour, label=axis)
    axes[2].plot([0, 1], [0, 1], "k:", lw=1, label="linear (no map)")
    axes[2].set_xlabel("directive")
    axes[2].set_ylabel("position on the latent path")
    axes[2].set_title("the map: directive -> latent path", fontsize=9)
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    return fig
