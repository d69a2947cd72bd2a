"""Figures of a trained policy: loss curves and the learned constrained latent z_c by label."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from .task_plots import FORCE_NAMES, SPEED_NAMES, level_colour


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
    for s, (ax, names, axis) in enumerate(zip(axes[:2], (SPEED_NAMES, FORCE_NAMES),
                                              ("temporal", "physical"), strict=True)):  # fmt: skip
        for level in (0.0, 0.5, 1.0):
            sel = np.isclose(labels[:, s], level)
            ax.hist(z[sel, s], bins=40, alpha=0.55, color=level_colour(level), label=names[level])
            ax.axvline(float(commands[s, int(level * 2)]), color=level_colour(level), ls="--")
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
