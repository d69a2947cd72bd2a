"""Figures of the teleoperation experiments (matplotlib; the notebooks and the CLI share them)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..control.robot import JOINT_NAMES
from ..control.teleop import TeleopRun
from .style import FOLLOWER, LEADER, TRUTH


def plot_tracking(run: TeleopRun, joints: tuple[int, ...] = (0, 1, 2, 3), env: int = 0):
    """Leader and follower angle per joint (top) and their difference in mrad (bottom)."""
    rec = run.recording
    fig, axes = plt.subplots(
        2, len(joints), figsize=(3.2 * len(joints), 4.8), sharex=True, squeeze=False
    )
    for col, j in enumerate(joints):
        top, bottom = axes[0, col], axes[1, col]
        top.plot(rec.time, rec.theta[:, env, 0, j], color=LEADER, label=r"$\theta_l$")
        top.plot(rec.time, rec.theta[:, env, 1, j], color=FOLLOWER, ls="--", label=r"$\theta_f$")
        top.set_title(JOINT_NAMES[j].capitalize())
        err = 1e3 * (rec.theta_true[:, env, 0, j] - rec.theta_true[:, env, 1, j])
        bottom.plot(rec.time, err, color="tab:red", lw=0.8)
        bottom.axvspan(rec.time[0], run.window[0], color="0.9", lw=0)
        bottom.set_xlabel("time (s)")
    axes[0, 0].set_ylabel("angle (rad)")
    axes[1, 0].set_ylabel(r"$\theta_l-\theta_f$ (mrad)")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{run.name}: position tracking (grey: before the metric window)")
    fig.tight_layout()
    return fig


def plot_force_balance(run: TeleopRun, joints: tuple[int, ...] = (1, 2), env: int = 0):
    """tau_l, -tau_f and the true contact torque J^T F for the load-bearing joints."""
    rec = run.recording
    if rec.contact is None:
        raise ValueError(f"run {run.name!r} has no contact ground truth")
    fig, axes = plt.subplots(1, len(joints), figsize=(5.2 * len(joints), 3.6), squeeze=False)
    for col, j in enumerate(joints):
        ax = axes[0, col]
        ax.plot(rec.time, -rec.tau[:, env, 0, j], color=LEADER, label=r"$-\hat\tau_l$ (operator)")
        ax.plot(
            rec.time, rec.tau[:, env, 1, j], color=FOLLOWER, lw=1.2, label=r"$\hat\tau_f$ (RFOB)"
        )
        ax.plot(
            rec.time,
            rec.contact[:, env, j],
            color=TRUTH,
            ls=":",
            lw=1.6,
            label=r"$J^\top F$ (truth)",
        )
        ax.axvspan(*run.window, color="tab:green", alpha=0.08, lw=0, label="steady window")
        lo, hi = np.percentile(rec.contact[:, env, j], [0, 100])
        pad = 0.25 * max(hi - lo, 0.1)
        ax.set_ylim(min(lo, 0) - pad, hi + pad)
        ax.set_title(f"{JOINT_NAMES[j].capitalize()}: action = reaction")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("torque (Nm)")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig
