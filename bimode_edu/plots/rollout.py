"""Figures of closed-loop rollouts: one rollout against the demonstrations of its nearest level,
and the realised features against the commanded directive."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from ..task.directives import FORCE_NAMES, LEVELS, SPEED_NAMES, nearest_level
from ..task.record import JOINT1
from ..task.record import LEADER as LEADER_ARM
from .style import smooth


def nearest_demonstrations(demos: Sequence, y_temp: float, y_phys: float) -> list:
    """Demonstrations (``EpisodeData``) of the condition nearest (y_temp, y_phys)."""
    target = (nearest_level(y_temp), nearest_level(y_phys))
    return [d for d in demos if tuple(d.labels) == target]


def plot_rollout(rollout, demos: Sequence = (), title: str | None = None):
    """Follower Joint1 angle and Joint2/Joint3 RFOB torque against time: the rollout (colour)
    over the demonstrations of the nearest level (grey), and the policy's leader reference."""
    r = rollout
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.2), sharex=True)
    for i, d in enumerate(demos):
        kw = dict(color="0.6", lw=0.8, alpha=0.8, label="demonstrations" if i == 0 else None)
        axes[0].plot(d.time, d.joint1, **kw)
        tau = smooth(d.press_torques, d.dt)
        axes[1].plot(d.time, tau[:, 0], **kw)
        axes[1].plot(d.time, tau[:, 1], ls="--", **{**kw, "label": None})
    axes[0].plot(
        r.time,
        r.angles(LEADER_ARM)[:, JOINT1],
        color="tab:orange",
        lw=0.8,
        ls=":",
        label="policy's leader reference",
    )
    axes[0].plot(r.time, r.joint1, color="tab:blue", lw=1.4, label="rollout follower")
    strokes = r.strokes(n_max=3)
    for k, (a, b) in enumerate(zip(strokes.boundaries[:-1], strokes.boundaries[1:], strict=True)):
        axes[0].axvspan(a, b, color="0.5" if k % 2 else "0.8", alpha=0.2, lw=0)
    tau = smooth(r.press_torques, r.dt)
    axes[1].plot(r.time, tau[:, 0], color="tab:purple", lw=1.2, label="rollout Joint2")
    axes[1].plot(r.time, tau[:, 1], color="tab:brown", lw=1.2, ls="--", label="rollout Joint3")
    axes[0].set_ylabel("Joint1 (rad)")
    axes[1].set_ylabel("follower RFOB torque (Nm)\nJoint2 solid, Joint3 dashed")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.legend(fontsize=7, loc="upper right")
    y_t, y_p = r.labels
    f = r.features
    fig.suptitle(
        title
        or (
            f"rollout at y_temp = {y_t:.2f}, y_phys = {y_p:.2f}: {f['strokes']} strokes, "
            f"{f['temporal']:.2f} s each, physical feature {f['physical']:.3f} Nm; "
            f"{'success' if r.success else 'no success'}"
        ),
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def plot_adherence(rollouts: Sequence, demos: Sequence = ()):
    """Stroke duration against y_temp and physical feature against y_phys: rollouts (colour) and
    demonstrations (grey), mean and std per commanded level; rollouts that did not complete
    three strokes have no feature and are counted in the title. ``rollouts``: Rollouts, or an
    evaluation's rows (y_temp, y_phys, temporal, physical per rollout)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    demo_rows = [{"y_temp": d.y_temp, "y_phys": d.y_phys, **d.features} for d in demos]
    roll_rows = [
        r if isinstance(r, Mapping) else {"y_temp": r.y_temp, "y_phys": r.y_phys, **r.features}
        for r in rollouts
    ]
    for ax, key, label, unit in (
        (axes[0], "temporal", "y_temp", "s"),
        (axes[1], "physical", "y_phys", "Nm"),
    ):
        for rows, colour, name, dx in (
            (demo_rows, "0.45", "demonstrations", -0.015),
            (roll_rows, "tab:blue", "rollouts", 0.015),
        ):
            if not rows:
                continue
            x = np.array([r[label] for r in rows], dtype=float)
            y = np.array([r[key] for r in rows], dtype=float)
            ax.scatter(x + dx, y, s=10, color=colour, alpha=0.5)
            levels = np.unique(x)
            mean = [
                np.nanmean(y[x == v]) if np.isfinite(y[x == v]).any() else np.nan for v in levels
            ]
            std = [np.nanstd(y[x == v]) if np.isfinite(y[x == v]).any() else np.nan for v in levels]
            ax.errorbar(
                levels + dx,
                mean,
                yerr=std,
                fmt="o-",
                color=colour,
                capsize=4,
                label=f"{name} (mean ± std)",
            )
        names = SPEED_NAMES if label == "y_temp" else FORCE_NAMES
        ax.set_xticks(list(LEVELS), [f"{v:g}\n{names[v]}" for v in LEVELS])
        ax.set_xlabel(f"commanded {label}")
        ax.set_ylabel(f"{key} feature ({unit})")
        ax.legend(fontsize=8)
    missing = sum(1 for r in roll_rows if r["strokes"] < 3)
    axes[0].set_title("stroke duration")
    axes[1].set_title("median Joint2/3 torque per stroke")
    fig.suptitle(f"{len(rollouts)} rollouts ({missing} without three strokes)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_stored_point(point: dict, demo: dict | None = None):
    """One of the static explorer's stored rollouts (ui.explorer): Joint1 and the press over
    time, beside the nearest condition's demonstration (grey)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 4.2), sharex=True)
    for ax, field, label in ((axes[0], "joint1", "Joint1 (rad)"), (axes[1], "press", "press (Nm)")):
        if demo is not None:
            ax.plot(demo["t"], demo[field], color="0.6", lw=1.0, label="demonstration")
        ax.plot(point["t"], point[field], color="tab:blue", lw=1.3, label="stored rollout")
        ax.set_ylabel(label)
    axes[1].set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=8)
    yt, yp = point["directive"]
    axes[0].set_title(
        f"published rollout at directives ({yt:g}, {yp:g}), start pose {point['seed']}"
    )
    fig.tight_layout()
    return fig
