"""Figures of the wiping task (matplotlib): one trial, and the effect of each modifier as the paper
shows it (frames at equal elapsed time for the speeds; posture and Joint2/3 torque for the forces).
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import mujoco
import numpy as np

from ..control.robot import load_model
from ..task import record
from ..task.directives import FORCE_NAMES, SPEED_NAMES
from ..task.whiteboard import SCENE, TaskGeometry
from .style import FOLLOWER, LEADER, level_colour, smooth

_CHAIN = ("link2", "link3", "link4", "link5")


class _Kinematics:
    """Follower chain points and pad footprint from qpos snapshots (for drawing only)."""

    def __init__(self) -> None:
        self.model = load_model(SCENE)
        self.data = mujoco.MjData(self.model)
        self.geom = TaskGeometry.of(self.model)
        self.bodies = [self.model.body(f"follower/{b}").id for b in _CHAIN]

    def chain(self, qpos: np.ndarray) -> np.ndarray:
        """(6, 3) m: Joint1 base, Joint2, Joint3, Joint4, grip end, pad face centre."""
        d = self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        pts = [d.xpos[b] for b in self.bodies]
        pad = d.site_xpos[self.geom.pad_site]
        return np.array([pts[0] * [1, 1, 0], *pts, pad])

    def footprint(self) -> np.ndarray:
        """(5, 2) m: the pad's outline on the board (closed), after :meth:`chain`."""
        d, g = self.data, self.geom
        c, r = d.geom_xpos[g.pad_geom], d.geom_xmat[g.pad_geom].reshape(3, 3)
        corners = [
            c + sy * g.pad_half_width * r[:, 1] + sz * g.pad_half_length * r[:, 2]
            for sy, sz in ((1, 1), (1, -1), (-1, -1), (-1, 1), (1, 1))
        ]
        return np.array(corners)[:, :2]


def plot_episode(episode, title: str | None = None):
    """One trial: Joint1 with the detected strokes, Joint2/3 RFOB torque, normal force, ink."""
    ep = episode
    t = ep.time
    strokes = ep.strokes()
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    ax = axes[0]
    ax.plot(t, ep.angles(record.LEADER)[:, record.JOINT1], color=LEADER, label="leader")
    ax.plot(t, ep.joint1, color=FOLLOWER, ls="--", label="follower")
    for k, (a, b) in enumerate(zip(strokes.boundaries[:-1], strokes.boundaries[1:], strict=True)):
        ax.axvspan(a, b, color="0.5" if k % 2 else "0.8", alpha=0.25, lw=0)
    ax.set_ylabel("Joint1 (rad)")
    ax.legend(loc="upper right", fontsize=8)
    tau = smooth(ep.press_torques, ep.dt)
    axes[1].plot(t, tau[:, 0], color="tab:purple", label="Joint2")
    axes[1].plot(t, tau[:, 1], color="tab:brown", label="Joint3")
    axes[1].set_ylabel("follower RFOB\ntorque (Nm)")
    axes[1].legend(loc="upper right", fontsize=8)
    axes[2].plot(t, ep.contact_normal, color="black", lw=0.8)
    axes[2].set_ylabel("pad normal\nforce (N, truth)")
    axes[3].plot(t, 100 * ep.wiped, color="tab:blue")
    axes[3].set_ylabel("ink wiped (%)")
    axes[3].set_ylim(-5, 105)
    axes[3].set_xlabel("time (s)")
    y_t, y_p = ep.labels
    fig.suptitle(
        title
        or f"y_temp = {y_t:g}, y_phys = {y_p:g}, seed {ep.seed}: "
        f"{strokes.count} strokes detected (shaded)"
    )
    fig.tight_layout()
    return fig


def plot_speed_levels(episodes: Sequence, span: float = 6.0):
    """Follower Joint1 against time since the first stroke began, one line per speed level."""
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for ep in sorted(episodes, key=lambda e: -e.plan.y_temp):
        t0 = ep.stroke_times[0]
        y = ep.plan.y_temp
        ax.plot(
            ep.time - t0,
            ep.joint1,
            color=level_colour(y),
            label=f"{SPEED_NAMES.get(y, f'{y:g}')} (y_temp = {y:g})",
        )
    ax.axvspan(0, span, color="0.9", lw=0, zorder=0)
    ax.set_xlim(-1, None)
    ax.set_xlabel("time since the first stroke began (s)")
    ax.set_ylabel("follower Joint1 (rad)")
    ax.set_title(f"Temporal modifier: strokes completed in the first {span:g} s (grey)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


def plot_equal_time_frames(episodes: Sequence, times: Sequence[float] = tuple(range(7))):
    """Top views of the board at equal elapsed time since the first stroke (rows: speed levels).

    Drawn from the recorded frames: the follower's arm, the pad, and the ink still on the board.
    """
    kin = _Kinematics()
    eps = sorted(episodes, key=lambda e: -e.plan.y_temp)
    fig, axes = plt.subplots(
        len(eps), len(times), figsize=(1.5 * len(times), 1.6 * len(eps)), squeeze=False
    )
    c, h = kin.geom.board_center, kin.geom.board_half
    # Drawn as seen from above and behind the robot: world -y to the right, +x (away) upwards.
    for row, ep in enumerate(eps):
        for col, dt in enumerate(times):
            ax = axes[row, col]
            i = int(np.argmin(np.abs(ep.frame_time - (ep.stroke_times[0] + dt))))
            pts = kin.chain(ep.frames[i])
            board = plt.Rectangle(
                (-c[1] - h[1], c[0] - h[0]), 2 * h[1], 2 * h[0], fc="white", ec="0.6"
            )
            ax.add_patch(board)
            ink = ep.ink_dots[ep.ink_frames[i]]
            ax.scatter(-ink[:, 1], ink[:, 0], s=1.5, color="navy", lw=0)
            ax.plot(-pts[:5, 1], pts[:5, 0], color="0.3", lw=2.5, solid_capstyle="round")
            pad = kin.footprint()
            ax.fill(-pad[:, 1], pad[:, 0], color="tab:blue", alpha=0.8)
            ax.set_xlim(-c[1] - h[1] - 0.01, -c[1] + h[1] + 0.01)
            ax.set_ylim(-0.03, c[0] + h[0] + 0.01)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"{dt:g} s", fontsize=9)
            if col == 0:
                y = ep.plan.y_temp
                ax.set_ylabel(SPEED_NAMES.get(y, f"y_temp {y:g}"), fontsize=9)
    fig.suptitle("Temporal modifier: frames at equal elapsed time (top view; blue: pad, dots: ink)")
    fig.tight_layout()
    return fig


def plot_force_levels(episodes: Sequence, phases: Sequence[float] = (0.0, 0.25, 0.75)):
    """Posture at the start, forward and backward phases of the first stroke (side view, radial
    distance against height) for each force level, and the follower's Joint2/Joint3 torque."""
    kin = _Kinematics()
    eps = sorted(episodes, key=lambda e: e.plan.y_phys)
    fig = plt.figure(figsize=(10, 6.4))
    n = len(phases)
    grid = fig.add_gridspec(2, 2 * n, height_ratios=(1.0, 1.1))  # top: n panels, bottom: 2
    names = {0.0: "start", 0.25: "forward", 0.75: "backward"}
    for col, phase in enumerate(phases):
        ax = fig.add_subplot(grid[0, 2 * col : 2 * col + 2])
        for ep in eps:
            b = ep.stroke_times
            i = int(np.argmin(np.abs(ep.frame_time - (b[0] + phase * (b[1] - b[0])))))
            pts = kin.chain(ep.frames[i])
            y = ep.plan.y_phys
            r = np.hypot(pts[:, 0] - kin.geom.axis[0], pts[:, 1] - kin.geom.axis[1])
            ax.plot(
                r,
                pts[:, 2],
                "-o",
                ms=3,
                lw=2,
                alpha=0.75,
                color=level_colour(y),
                label=FORCE_NAMES.get(y, f"{y:g}"),
            )
        joint1 = ep.frames[i][kin.model.joint("follower/joint1").qposadr[0]]
        ax.axhline(kin.geom.surface_z, color="0.5", lw=3)
        ax.set_aspect("equal")
        ax.set_title(
            f"{names.get(phase, f'phase {phase:g}')} (Joint1 {joint1:+.2f} rad)", fontsize=9
        )
        ax.set_xlabel("distance from Joint1's axis (m)")
        if col == 0:
            ax.set_ylabel("height (m)")
            ax.legend(fontsize=7, loc="upper left")
    for k, (j, name) in enumerate(((1, "Joint2"), (2, "Joint3"))):
        ax = fig.add_subplot(grid[1, k * n : (k + 1) * n])
        for ep in eps:
            y = ep.plan.y_phys
            ax.plot(
                ep.time - ep.stroke_times[0],
                smooth(ep.tau[:, 1, j], ep.dt),
                lw=1,
                color=level_colour(y),
                label=FORCE_NAMES.get(y, f"{y:g}"),
            )
        ax.set_title(f"{name}: follower RFOB torque (20 ms mean)", fontsize=9)
        ax.set_xlabel("time since the first stroke began (s)")
        if k == 0:
            ax.set_ylabel("torque (Nm)")
            ax.legend(fontsize=7)
    fig.suptitle("Physical modifier: the same path, Joint2/Joint3 torques separate by level")
    fig.tight_layout()
    return fig


def plot_level_summary(features: Sequence[dict]):
    """Temporal feature against y_temp and physical feature against y_phys (dots: trials)."""
    rows = list(features)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, key, label, unit in (
        (axes[0], "temporal", "y_temp", "s"),
        (axes[1], "physical", "y_phys", "Nm"),
    ):
        x = np.array([r[label] for r in rows])
        y = np.array([r[key] for r in rows])
        jitter = 0.02 * (np.random.default_rng(0).random(len(x)) - 0.5)
        ax.scatter(x + jitter, y, s=12, color="0.4", alpha=0.6, label="trials")
        levels = np.unique(x)
        means = [np.nanmean(y[x == v]) for v in levels]
        stds = [np.nanstd(y[x == v]) for v in levels]
        ax.errorbar(
            levels, means, yerr=stds, fmt="o-", color="tab:red", capsize=4, label="mean ± std"
        )
        ax.set_xlabel(f"commanded level {label}")
        ax.set_ylabel(f"{key} feature ({unit})")
        ax.set_xticks(levels)
        ax.legend(fontsize=8)
    axes[0].set_title("stroke duration (pooled over force)")
    axes[1].set_title("median Joint2/3 torque (pooled over speed)")
    fig.tight_layout()
    return fig


def plot_demonstration_profiles(demos, span: float = 8.0):
    """All demonstrations (100 Hz): Joint1 angle by speed level, Joint2/3 torque by force level.

    ``demos`` is a :class:`~bimode_edu.data.dataset.Demonstrations`. In this task Joint2-4 hold one
    posture along the arc, so the angle that tells the speeds apart is Joint1's.
    """
    from ..data.dataset import at_policy_rate

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    seen: set = set()
    for ep in demos.episodes:
        t, follower, _ = at_policy_rate(ep)
        t = t - ep.stroke_times[0]
        m = t <= span
        y_t, y_p = ep.labels
        axes[0].plot(
            t[m],
            follower[m, 0],
            color=level_colour(y_t),
            lw=0.8,
            alpha=0.7,
            label=None if ("t", y_t) in seen else SPEED_NAMES.get(y_t),
        )
        for ax, col in ((axes[1], 11), (axes[2], 12)):
            ax.plot(
                t[m],
                follower[m, col],
                color=level_colour(y_p),
                lw=0.8,
                alpha=0.7,
                label=None if ("p", y_p) in seen else FORCE_NAMES.get(y_p),
            )
        seen |= {("t", y_t), ("p", y_p)}
    axes[0].set_title("Joint1 angle by commanded speed")
    axes[0].set_ylabel("follower angle (rad)")
    axes[1].set_title("Joint2 torque by commanded force")
    axes[2].set_title("Joint3 torque by commanded force")
    axes[1].set_ylabel("follower RFOB torque (Nm)")
    for ax in axes:
        ax.set_xlabel("time since the first stroke began (s)")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"The {len(demos)} demonstrations at 100 Hz (the policy's view)")
    fig.tight_layout()
    return fig


def plot_downsampling(ep, length: float = 0.3, velocity_joint: int = 0, torque_joint: int = 1):
    """A stretch of one demonstration mid-stroke: the 1 kHz observer velocity and RFOB torque, what
    plain decimation (every 10th sample) would keep, the policy's input (mean of the last 10 ms,
    causal) and the targets' zero-phase low-pass."""
    from ..data.dataset import downsample, period_mean

    b = ep.stroke_times
    start = b[0] + 0.2 * (b[1] - b[0])
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.2))
    m = (ep.time >= start) & (ep.time < start + length)
    t100 = ep.time[::10]
    m100 = (t100 >= start) & (t100 < start + length)
    panels = (
        (axes[0], 5 + velocity_joint, f"Joint{velocity_joint + 1} velocity (rad/s)"),
        (axes[1], 10 + torque_joint, f"Joint{torque_joint + 1} RFOB torque (Nm)"),
    )
    for ax, col, name in panels:
        x = ep.follower[:, col]
        ax.plot(ep.time[m], x[m], color="0.7", lw=0.8, label="1 kHz as recorded")
        ax.plot(t100[m100], x[::10][m100], "x", color="tab:red", label="every 10th sample")
        for resample, style, colour, label in (
            (period_mean, "s-", "tab:green", "input: mean of the last 10 ms"),
            (downsample, "o-", "tab:blue", "target: zero-phase low-pass, every 10th"),
        ):
            ax.plot(t100[m100], resample(x, 10)[m100], style, color=colour, ms=3, label=label)
        ax.set_title(name)
        ax.set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_reference_lines(reference: dict, paper: dict | None = None):
    """Both features against their commanded level: trials, group means, the fitted reference line
    y = a x + b with its R, and the paper's physical line (dashed) where given.

    ``reference`` is the content of ``reference.json``.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    trials = reference["trials"]
    for ax, key, label, unit in (
        (axes[0], "temporal", "y_temp", "s"),
        (axes[1], "physical", "y_phys", "Nm"),
    ):
        line = reference["lines"][key]
        x = np.array([t[label] for t in trials])
        y = np.array([t[key] for t in trials])
        jitter = 0.03 * (np.random.default_rng(0).random(len(x)) - 0.5)
        ax.scatter(x + jitter, y, s=14, color="0.5", alpha=0.7, label="demonstrations")
        ax.plot(line["levels"], line["means"], "o", color="tab:red", ms=7, label="group means")
        xs = np.linspace(0, 1, 11)
        ax.plot(
            xs,
            line["a"] * xs + line["b"],
            color="tab:red",
            label=f"y = {line['a']:.3f} x + {line['b']:.3f} {unit}",
        )
        p = (paper or {}).get(key, {})
        if "a" in p:
            ax.plot(
                xs,
                p["a"] * xs + p["b"],
                "--",
                color="k",
                lw=1,
                label=f"paper: y = {p['a']:.3f} x + {p['b']:.3f}",
            )
        ax.set_title(
            f"{key} feature: R = {line['R']:.3f} {unit}"
            + (f" (paper {p['R']:.3f})" if "R" in p else "")
        )
        ax.set_xlabel(f"commanded level {label}")
        ax.set_ylabel(f"{key} feature ({unit})")
        ax.set_xticks(line["levels"])
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
