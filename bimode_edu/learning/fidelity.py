"""What a trained policy predicts, teacher-forced on demonstrations: does a chunk move like the
recorded future, and does the speed command (not the follower's own velocity) set how fast?

A loss can fall while every chunk stays flat: a chunk that is one point ("where to be, on
average, over the next 0.5 s") has a small L1 error and cannot execute a stroke at a commanded
pace. Both checks feed the policy recorded follower states, at the policy's 100 Hz
(:func:`~bimode_edu.data.dataset.at_policy_rate`), with the latent command of a directive (as a
rollout does, z_u = 0), and compare the predicted leader chunk with the recorded one.

* :func:`chunk_fidelity`: per speed level of held-out demonstrations, the within-chunk Joint1
  displacement (rad, from the chunk's first step to its step 0.1 s and 0.5 s after the state),
  predicted against recorded, as the least-squares ratio sum(p r) / sum(r^2) (1 is a chunk that
  moves as the demonstration did, 0 a flat chunk; a chunk moving the wrong way is negative), and
  the L1 error along the chunk in normalised units (the training loss's own measure).
* :func:`directive_leverage`: the same held-out states under each speed command. Where only the
  command can decide, the follower standing pressed at the start end before the first stroke
  (and at the momentary stops where a stroke turns), the predicted displacement over the next
  chunk under each command is compared with that command's demonstrations from the same phase; in
  cruise, how much switching from the slow to the fast command raises the predicted speed, beside
  the demonstrations' ratio (a policy that reads its pace from the follower's own velocity keeps
  whatever pace it has).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from ..control.robot import N_JOINTS
from ..data.dataset import POLICY_RATE_HZ, Demonstrations, at_policy_rate
from ..task.demonstrator import PRESS_RAMP, SETTLE
from ..task.directives import LEVELS, interpolate_command
from ..task.record import JOINT1
from .policy import TrainedPolicy

#: Horizons (s after the state) of the displacement ratios.
HORIZONS_S = (0.1, 0.5)
#: States per forward pass. In the cpu preset 256 keeps a pass's activations in a core's cache:
#: the teacher-forced report takes 7 s instead of 9 s at 1024, with the same chunks bit for bit
#: (at 128 the matrix kernels round differently).
BATCH = 256


def _predict(policy: TrainedPolicy, states: np.ndarray, z_c: np.ndarray) -> np.ndarray:
    """Chunks (N, k, 15) in physical units for states (N, 15) and commands (N, S), batched."""
    return np.concatenate(
        [
            policy.predict(states[i : i + BATCH], z_c[i : i + BATCH])
            for i in range(0, len(states), BATCH)
        ]
    )


def _steps(seconds: float) -> int:
    return int(round(seconds * POLICY_RATE_HZ))


def _ratio(pred: np.ndarray, rec: np.ndarray) -> float:
    """Least-squares ratio sum(p r) / sum(r^2) of predicted on recorded displacements."""
    den = float(np.sum(rec * rec))
    return float(np.sum(pred * rec) / den) if den > 0 else float("nan")


def chunk_fidelity(
    policy: TrainedPolicy, demos: Demonstrations, episodes: Sequence[int] | None = None
) -> dict:
    """Teacher-forced chunks of ``episodes`` (default: every episode of ``demos``; pass the
    checkpoint's held-out ones) against the recorded leader, per speed level and overall.

    Every step whose whole chunk lies inside its episode is a sample. Per group: ``ratio_0.1s``
    and ``ratio_0.5s`` (Joint1 displacement ratios, see the module docstring), ``abs_ratio_0.5s``
    (mean |predicted| over mean |recorded| displacement), ``l1`` (mean |error| over the chunk
    and the 15 dimensions, normalised units), ``l1_by_step`` at the horizons, the mean within-chunk
    spread (std) of Joint1 in rad, predicted and recorded, and ``n`` samples.
    """
    k = policy.chunk
    idx = list(range(len(demos))) if episodes is None else list(episodes)
    if not idx:
        raise ValueError("episodes is empty: expected at least one demonstration to check")
    hs = [min(_steps(h), k) - 1 for h in HORIZONS_S]  # chunk entry j is step t + 1 + j
    groups: dict[float, dict[str, list]] = {}
    std = policy.normalizer.action_std
    for i in idx:
        ep = demos.episodes[i]
        _, follower, leader = at_policy_rate(ep)
        n = len(follower) - k  # states whose chunk t+1..t+k is recorded in full
        if n < 1:
            continue
        z = np.repeat(policy.latent(ep.y_temp, ep.y_phys)[None], n, axis=0)
        pred = _predict(policy, follower[:n], z)  # (n, k, 15)
        windows = np.lib.stride_tricks.sliding_window_view(leader[1:], k, axis=0)
        rec = windows[:n].transpose(0, 2, 1)  # (n, k, 15): steps t+1..t+k
        g = groups.setdefault(float(ep.y_temp), {"pred": [], "rec": [], "l1": []})
        g["pred"].append(pred[:, :, 0])
        g["rec"].append(rec[:, :, 0])
        g["l1"].append((np.abs(pred - rec) / std).mean(axis=2))  # (n, k)
    if not groups:
        raise ValueError(f"no episode of {len(idx)} is longer than one chunk ({k} steps)")

    def summary(pred: np.ndarray, rec: np.ndarray, l1: np.ndarray) -> dict:
        out = {}
        for h, j in zip(HORIZONS_S, hs, strict=True):
            out[f"ratio_{h:g}s"] = _ratio(pred[:, j] - pred[:, 0], rec[:, j] - rec[:, 0])
        p, r = pred[:, hs[-1]] - pred[:, 0], rec[:, hs[-1]] - rec[:, 0]
        out[f"abs_ratio_{HORIZONS_S[-1]:g}s"] = float(np.abs(p).mean() / np.abs(r).mean())
        out["l1"] = float(l1.mean())
        out["l1_by_step"] = {
            f"{h:g}s": float(l1[:, j].mean()) for h, j in zip(HORIZONS_S, hs, strict=True)
        }
        out["joint1_spread_rad"] = {
            "predicted": float(pred.std(axis=1).mean()),
            "recorded": float(rec.std(axis=1).mean()),
        }
        out["n"] = len(pred)
        return out

    cat = {level: {key: np.concatenate(v) for key, v in g.items()} for level, g in groups.items()}
    by_level = {f"{level:g}": summary(**c) for level, c in sorted(cat.items())}
    everything = summary(
        *(np.concatenate([c[key] for c in cat.values()]) for key in ("pred", "rec", "l1"))
    )
    return {
        "by_speed": by_level,
        "all": everything,
        "worst_ratio_0.5s": _worst([v["ratio_0.5s"] for v in by_level.values()]),
        "episodes": idx,
        "horizons_s": list(HORIZONS_S),
    }


def _worst(ratios: Sequence[float]) -> float:
    """The ratio farthest from 1 (the one a target range must include)."""
    return float(max(ratios, key=lambda x: abs(x - 1.0)))


def stroke_phases(
    stroke_times: np.ndarray, settle: float = SETTLE, press_ramp: float = PRESS_RAMP
) -> dict[str, list[tuple[float, float]]]:
    """(time s, direction +-1 of the next Joint1 move) of the phases of a trial whose planned
    stroke boundaries are ``stroke_times`` (4,) s, for the speed axis:

    * ``departure``: every 100 Hz step of the last ``settle`` s before the first stroke, where the
      follower stands pressed at the start end. The state is the same throughout, so neither it
      nor the moment of departure says how fast to go: only the command can. (A state-only policy
      cannot tell these steps apart, so its L1-optimal chunk is the median of their futures; the
      demonstrated displacement is therefore averaged over the same steps.)
    * ``reversal``: the five turns at the ends, where Joint1 stops for an instant;
    * ``cruise``: the middle of each of the six half strokes;

    and for the force axis:

    * ``press``: the last 0.1 s before the pad lands (``settle + press_ramp`` before the first
      stroke), hovering: the chunk ahead holds the whole press ramp, and nothing in the state
      says how hard to press;
    * ``stroke``: the cruise times again, with the press established.
    """
    st = np.asarray(stroke_times, dtype=float)
    departure = [(st[0] - j / POLICY_RATE_HZ, 1.0) for j in range(_steps(settle), -1, -1)]
    landing = st[0] - settle - press_ramp
    press = [(landing - j / POLICY_RATE_HZ, 1.0) for j in range(_steps(0.1), -1, -1)]
    out: dict[str, list[tuple[float, float]]] = {
        "departure": departure,
        "reversal": [],
        "cruise": [],
        "press": press,
    }
    for i in range(len(st) - 1):
        d = st[i + 1] - st[i]
        out["reversal"].append((st[i] + d / 2, -1.0))
        if i + 2 < len(st):
            out["reversal"].append((st[i + 1], 1.0))
        out["cruise"] += [(st[i] + d / 4, 1.0), (st[i] + 3 * d / 4, -1.0)]
    out["stroke"] = list(out["cruise"])
    return out


#: The phases of each axis, and the one whose leverage (top level over bottom) is reported.
AXIS_PHASES = {"temporal": ("departure", "reversal", "cruise"), "physical": ("press", "stroke")}
LEVERAGE_PHASE = {"temporal": "cruise", "physical": "stroke"}


def _measure(axis: str, chunk: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """What a chunk (N, k, 15) says about an axis, per sample: on the speed axis the Joint1
    displacement from its first to its last step along the stroke (rad); on the force axis the
    press at its last step, minus the mean leader torque of Joint2 and Joint3 (Nm; positive
    presses, as the physical feature does)."""
    if axis == "temporal":
        return direction * (chunk[:, -1, JOINT1] - chunk[:, 0, JOINT1])  # angles come first
    return -chunk[:, -1, 2 * N_JOINTS + 1 : 2 * N_JOINTS + 3].mean(axis=1)


def _phase_samples(demos: Demonstrations, idx: Sequence[int], k: int):
    """Per phase kind: rows (y_temp, y_phys, state (15,), direction, recorded measure of the
    phase's axis over the leader's chunk)."""
    rows: dict[str, list] = {kind: [] for kinds in AXIS_PHASES.values() for kind in kinds}
    axis_of = {kind: axis for axis, kinds in AXIS_PHASES.items() for kind in kinds}
    for i in idx:
        ep = demos.episodes[i]
        if len(ep.stroke_times) < 2:  # no strokes found (an imported recording): no phases
            continue
        _, follower, leader = at_policy_rate(ep)
        for kind, phases in stroke_phases(ep.stroke_times).items():
            for t, direction in phases:
                n = _steps(t)
                if n < 0 or n + k >= len(leader):
                    continue
                chunk = leader[None, n + 1 : n + 1 + k]
                rec = float(_measure(axis_of[kind], chunk, np.array([direction]))[0])
                rows[kind].append((float(ep.y_temp), float(ep.y_phys), follower[n], direction, rec))
    return rows


def directive_leverage(
    policy: TrainedPolicy,
    demos: Demonstrations,
    episodes: Sequence[int] | None = None,
    levels: Sequence[float] = LEVELS,
) -> dict:
    """How strongly each command decides the predicted chunk, on the states of ``episodes``
    (default: all; pass the held-out ones) at the phases of :func:`stroke_phases`.

    Per axis, every state is predicted under every command of that axis in ``levels`` (its own
    command on the other axis kept). Per phase kind and command: ``predicted`` (the mean
    :func:`_measure` of the chunks), ``demonstrated`` (the mean over every demonstration of
    ``demos`` with that label, from the same phase kind) and their ``ratio``. In cruise (speed)
    and mid-stroke (force), also the top command against the bottom one (:func:`_leverage`):
    ``leverage`` (predicted top over bottom) beside ``demonstrated_leverage``, the
    ``difference`` beside ``demonstrated_difference``, and each as a fraction of the
    demonstrated one. The speed axis is judged by the ratio (a pace is a factor), the force
    axis by the difference (the weak press is near zero, so its ratio is ill-conditioned).
    """
    k = policy.chunk
    idx = list(range(len(demos))) if episodes is None else list(episodes)
    states = _phase_samples(demos, idx, k)
    reference = _phase_samples(demos, range(len(demos)), k)
    out: dict[str, dict] = {}
    for axis, kinds in AXIS_PHASES.items():
        own = 0 if axis == "temporal" else 1
        out[axis] = {}
        for kind in kinds:
            rows = states[kind]
            if not rows:
                continue
            x = np.stack([r[2] for r in rows])
            direction = np.array([r[3] for r in rows])
            per_command = {}
            for level in levels:
                labels = [(level, r[1]) if own == 0 else (r[0], level) for r in rows]
                z = np.stack([policy.latent(*lab) for lab in labels])
                pred = _measure(axis, _predict(policy, x, z), direction)
                demo = [r[4] for r in reference[kind] if abs(r[own] - level) < 1e-9]
                demonstrated = float(np.mean(demo)) if demo else float("nan")
                per_command[f"{level:g}"] = {
                    "predicted": float(pred.mean()),
                    "demonstrated": demonstrated,
                    "ratio": float(pred.mean() / demonstrated) if demo else float("nan"),
                    "n_states": len(rows),
                }
            entry: dict = {"by_command": per_command}
            if kind == LEVERAGE_PHASE[axis]:
                entry.update(
                    _leverage(per_command[f"{levels[0]:g}"], per_command[f"{levels[-1]:g}"])
                )
            out[axis][kind] = entry
    out["chunk_s"] = k / POLICY_RATE_HZ
    out["units"] = {"temporal": "rad (Joint1 displacement)", "physical": "Nm (Joint2/3 press)"}
    return out


#: Directives at which :func:`directive_map` samples the policy's response (every 1/16).
MAP_GRID = np.linspace(0.0, 1.0, 17)


def directive_map(policy: TrainedPolicy, demos: Demonstrations, episodes: Sequence[int]) -> dict:
    """Where each directive between the levels should sit on the latent path, so that the
    policy's response is a line between its own responses at the levels (a dial, not a switch).

    Between the per-level medians of z_c the decoder has seen only posterior samples of two
    levels at once, and an L1 loss makes its output the *median* of the two levels' futures
    there: a step, not a blend (measured teacher-forced on the cpu Bi-MoDe: halfway between the
    weak and moderate commands it predicted 0.12-0.17 Nm against the levels' 0.04 and 0.38).
    Interpolating the latent linearly (the paper gives only the levels' medians) therefore
    leaves a dead zone next to each level. This map instead reads, on the states of
    ``episodes`` (the training demonstrations, mid-stroke; teacher-forced, no rollout), the
    mid-stroke measure of each axis (:func:`_measure`: the press at the chunk's end; the
    displacement over the chunk) along the linear latent path, and returns per axis the path
    position ``y'`` (in [0, 1], on :data:`MAP_GRID`) whose measure lies where a line through the
    policy's own level responses puts directive ``y``: linear in the press, and in the stroke
    duration (1 / displacement) for the pace, as the operator's levels are. Each level maps to
    itself; between two levels the map is monotone. An axis whose level responses do not rise
    (an untrained policy) keeps the identity, with a ``note``.
    """
    grid = MAP_GRID
    out: dict = {"grid": grid.tolist(), "on_episodes": list(episodes), "note": {}}
    samples = _phase_samples(demos, episodes, policy.chunk)
    for axis, own in (("temporal", 0), ("physical", 1)):
        rows = samples[LEVERAGE_PHASE[axis]]
        x = np.stack([r[2] for r in rows])
        direction = np.array([r[3] for r in rows])
        response = np.empty(len(grid))
        for g, y in enumerate(grid):
            labels = [(y, r[1]) if own == 0 else (r[0], y) for r in rows]
            z = np.stack(
                [interpolate_command(policy.commands, lab, policy.levels) for lab in labels]
            )
            response[g] = _measure(axis, _predict(policy, x, z), direction).mean()
        out[f"{axis}_response"] = response.tolist()
        warp, note = map_from_response(axis, response, policy.levels, grid)
        out[axis] = warp.tolist()
        if note:
            out["note"][axis] = note
    return out


def map_from_response(
    axis: str, response: np.ndarray, levels, grid: np.ndarray = MAP_GRID
) -> tuple[np.ndarray, str | None]:
    """(the map of one axis on ``grid``, a note or None): the path position whose measured
    ``response`` lies on the line through the level responses (:func:`directive_map`).

    Always a valid map: each level maps to itself and the map never decreases. Where no line
    can be drawn it is the identity, with a note saying why: level responses that do not rise
    (an untrained or too small policy), or, for the pace, a level whose displacement is not
    forward (its stroke duration, 1 / displacement, would be negative or infinite)."""
    at = [int(np.argmin(np.abs(grid - v))) for v in levels]
    own = response[at]
    if not (np.diff(own) > 0).all():
        return grid.copy(), f"level responses {np.round(own, 4).tolist()} do not rise"
    if axis == "temporal" and not (own > 0).all():
        return grid.copy(), (
            f"level displacements {np.round(own, 4).tolist()} are not all forward: no stroke "
            "duration to put on a line"
        )
    if axis == "temporal":  # the pace: stroke durations (1 / displacement) on a line
        target = 1.0 / np.interp(grid, levels, 1.0 / own)
    else:
        target = np.interp(grid, levels, own)
    warp = np.empty(len(grid))
    for a, b in itertools.pairwise(at):  # each segment between two levels alone
        seg = slice(a, b + 1)
        rising = np.maximum.accumulate(response[seg])
        first = np.concatenate([[True], np.diff(rising) > 0])  # np.interp needs rising points
        warp[seg] = np.interp(target[seg], rising[first], grid[seg][first])
    warp[at] = grid[at]
    return warp, None


def _leverage(lo: dict, hi: dict) -> dict:
    """Top command against bottom one, predicted beside demonstrated: their ratio
    (``leverage``) and difference, and each as a fraction of the demonstrations' (1: the command
    moves the chunk as much as the demonstrations differ; 0: the state alone decides)."""
    out = {
        "leverage": hi["predicted"] / lo["predicted"],
        "demonstrated_leverage": hi["demonstrated"] / lo["demonstrated"],
        "difference": hi["predicted"] - lo["predicted"],
        "demonstrated_difference": hi["demonstrated"] - lo["demonstrated"],
    }
    out["leverage_fraction"] = out["leverage"] / out["demonstrated_leverage"]
    out["difference_fraction"] = out["difference"] / out["demonstrated_difference"]
    return out


def teacher_forced_report(
    policy: TrainedPolicy,
    demos: Demonstrations,
    held_out: Sequence[int],
    training: Sequence[int],
) -> dict:
    """Both checks on the held-out episodes (``on: "held-out"``), or on the training episodes
    when there are none (``on: "training"``, e.g. one demonstration per condition)."""
    on, idx = ("held-out", list(held_out)) if held_out else ("training", list(training))
    return {
        "on": on,
        "episodes": idx,
        "chunk_fidelity": chunk_fidelity(policy, demos, idx),
        "directive_leverage": directive_leverage(policy, demos, idx),
    }
