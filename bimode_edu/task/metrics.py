"""Stroke detection and the paper's two per-trial features (section "Evaluation Metrics").

One implementation for demonstrations and rollouts alike, working on what a real system records
(the follower's encoder angle of Joint1 and its RFOB torques), at any sample rate.

* Stroke (cycle) detection: a stroke sweeps Joint1 from one end to the other and back. The
  detector finds where Joint1 crosses the midline of its swing, with hysteresis so that tremor
  and encoder steps cannot fake a crossing, and puts the stroke boundaries half-way between a
  return crossing and the next outgoing one (for a symmetric sweep that is the turning point).
* Temporal feature: "the average time required to complete the three wiping cycles": the mean
  stroke duration (s).
* Physical feature: "the median of the estimated torque within each cycle for Joint2 and
  Joint3, averaged into a single value per trial" (Nm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..runtime.repeatable import line_fit
from .columns import ANGLE, JOINT1, PRESS, TORQUE
from .directives import AXES, N_STROKES

#: Hysteresis of the crossing detector, as a fraction of the swing's half-range.
HYSTERESIS = 0.25
#: A swing smaller than this (rad, half-range) is not a stroke at all.
MIN_SWING = 0.05


@dataclass(frozen=True)
class Strokes:
    """Detected strokes of one trial: boundaries (n + 1,) s; ``n`` complete strokes."""

    boundaries: np.ndarray  # (n + 1,) s: start of the first stroke, end of each
    up: np.ndarray  # (k,) s, outgoing midline crossings
    down: np.ndarray  # (k,) s, returning midline crossings

    @property
    def count(self) -> int:
        return max(len(self.boundaries) - 1, 0)

    @property
    def durations(self) -> np.ndarray:
        """(n,) s, one per complete stroke."""
        return np.diff(self.boundaries)


def _crossings(t: np.ndarray, x: np.ndarray, mid: float, h: float) -> tuple[np.ndarray, ...]:
    """Midline crossings with hysteresis: times (interpolated) of upward and downward passes.

    A pass counts once the signal has gone from below ``mid - h`` to above ``mid + h`` (or back);
    its time is where it last crossed ``mid`` on the way. The trace is taken to start below.
    """
    above = x >= mid
    cross = np.nonzero(above[1:] != above[:-1])[0] + 1  # x crossed mid between j - 1 and j
    outside = np.nonzero((x < mid - h) | (x > mid + h))[0]
    side = np.where(x[outside] > mid, 1, -1)
    previous = np.concatenate([[-1], side[:-1]])
    ups, downs = [], []
    for c in np.nonzero(side != previous)[0]:
        i = outside[c]
        k = np.searchsorted(cross, i, side="right") - 1
        if k < 0:  # already past the midline at the first sample
            tc = t[0]
        else:
            j = cross[k]
            x0, x1 = x[j - 1], x[j]
            tc = t[j - 1] + (mid - x0) / (x1 - x0) * (t[j] - t[j - 1])
        (ups if side[c] > 0 else downs).append(float(tc))
    return np.array(ups), np.array(downs)


def detect_strokes(
    time: np.ndarray, joint1: np.ndarray, n_max: int | None = None, min_swing: float = MIN_SWING
) -> Strokes:
    """Strokes in a Joint1 angle trace ``joint1`` (T,) rad sampled at ``time`` (T,) s.

    The first stroke starts at whichever end the trace starts nearer to. ``n_max`` keeps at most
    that many strokes. A trace that never swings by ``min_swing`` (rad) has no strokes.
    """
    t = np.asarray(time, dtype=float)
    x = np.asarray(joint1, dtype=float)
    if t.ndim != 1 or x.shape != t.shape:
        raise ValueError(f"time {t.shape} and joint1 {x.shape}: expected two (T,) arrays")
    if len(t) < 3 or not np.isfinite(x).all():
        raise ValueError("joint1 must hold at least 3 finite samples")
    lo, hi = np.percentile(x, [1, 99])
    half = 0.5 * (hi - lo)
    empty = Strokes(np.zeros(0), np.zeros(0), np.zeros(0))
    if half < min_swing:
        return empty
    mid = 0.5 * (hi + lo)
    if x[0] > mid:  # starting at the upper end: mirror, so "out" is always upward
        x = 2 * mid - x
    up, down = _crossings(t, x, mid, HYSTERESIS * half)
    # Passes alternate, outgoing first: stroke k is (up[k], down[k]) once it has come back.
    n = len(down) if n_max is None else min(len(down), n_max)
    if n == 0:
        return Strokes(np.zeros(0), up, down)
    u, d = up[:n], down[:n]
    # Inner boundaries half-way between a return and the next departure; the outer ones a quarter
    # of the neighbouring stroke beyond the first departure and the last return.
    inner = 0.5 * (d[:-1] + u[1:])
    first = u[0] - 0.5 * (d[0] - u[0])
    last = d[-1] + 0.5 * (d[-1] - u[-1])
    return Strokes(np.concatenate([[first], inner, [last]]), up, down)


def temporal_feature(strokes: Strokes, n: int = N_STROKES) -> float:
    """Mean stroke duration (s) over the first ``n`` strokes; NaN if fewer were completed."""
    if strokes.count < n:
        return float("nan")
    return float(np.mean(strokes.durations[:n]))


def physical_feature(
    time: np.ndarray, torque: np.ndarray, strokes: Strokes, n: int = N_STROKES
) -> float:
    """Median follower torque per stroke for Joint2 and Joint3, averaged (Nm); NaN if < n strokes.

    ``torque`` is (T, 2) (Joint2, Joint3) or (T, 5) (all joints; Joint2 and Joint3 are taken).
    """
    tau = np.asarray(torque, dtype=float)
    if tau.ndim != 2 or tau.shape[1] not in (2, 5) or len(tau) != len(time):
        raise ValueError(
            f"torque has shape {tau.shape}: expected (T, 2) or (T, 5), T = {len(time)}"
        )
    if tau.shape[1] == 5:
        tau = tau[:, PRESS]
    if strokes.count < n:
        return float("nan")
    t = np.asarray(time)
    b = strokes.boundaries
    medians = [np.median(tau[(t >= b[k]) & (t < b[k + 1])], axis=0) for k in range(n)]
    return float(np.mean(medians))


def summarise_levels(rows: list[dict]) -> dict[str, dict[float, dict[str, float]]]:
    """Per-level mean, std and count of each feature, grouped by its own directive.

    ``rows`` hold ``y_temp``, ``y_phys``, ``temporal`` and ``physical`` per trial. The temporal
    feature is grouped by y_temp (pooling y_phys) and the physical one by y_phys, as the paper
    groups trials for its reference lines.
    """
    out: dict[str, dict[float, dict[str, float]]] = {}
    for feature, label in (("temporal", "y_temp"), ("physical", "y_phys")):
        x = np.array([r[label] for r in rows], dtype=float)
        y = np.array([r[feature] for r in rows], dtype=float)
        out[feature] = {float(v): _level_stats(y[x == v]) for v in np.unique(x)}
    return out


def _level_stats(y: np.ndarray) -> dict[str, float]:
    """Mean and std over the finite values of ``y`` (NaN where none is: no trial of the level
    completed three strokes), and how many trials the level has."""
    finite = y[np.isfinite(y)]
    return {
        "mean": float(finite.mean()) if len(finite) else float("nan"),
        "std": float(finite.std()) if len(finite) else float("nan"),
        "n": len(y),
    }


# --------------------------------------------------------------------------------------------
# Reference lines and directive-following errors (paper, "Evaluation Metrics", Eq. (MDE))
# --------------------------------------------------------------------------------------------
def state_features(time: np.ndarray, follower: np.ndarray, n: int = N_STROKES) -> dict[str, float]:
    """Stroke count and both features of one trial from the follower's recorded state (T, 15)."""
    follower = np.asarray(follower)
    if follower.ndim != 2 or follower.shape[1] != 15:
        raise ValueError(f"follower state has shape {follower.shape}: expected (T, 15)")
    strokes = detect_strokes(time, follower[:, ANGLE][:, JOINT1])
    return {
        "strokes": strokes.count,
        "temporal": temporal_feature(strokes, n),
        "physical": physical_feature(time, follower[:, TORQUE][:, PRESS], strokes, n),
    }


@dataclass(frozen=True)
class Line:
    """y = slope x + intercept through the group means of one feature; ``spread`` is R."""

    slope: float
    intercept: float
    levels: tuple[float, ...]  # commanded levels x
    means: tuple[float, ...]  # group mean of the feature at each level
    spread: float  # R: range (max - min) of the individual trials' features, all levels pooled
    n: tuple[int, ...]  # trials per level

    def __call__(self, x):
        return self.slope * np.asarray(x) + self.intercept

    def to_dict(self) -> dict:
        return {
            "a": self.slope,
            "b": self.intercept,
            "R": self.spread,
            "levels": list(self.levels),
            "means": list(self.means),
            "n": list(self.n),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Line:
        """The line :meth:`to_dict` wrote (e.g. an evaluation's stored reference); only a, b and
        R are required."""
        return cls(
            slope=float(d["a"]),
            intercept=float(d["b"]),
            levels=tuple(d.get("levels", ())),
            means=tuple(d.get("means", ())),
            spread=float(d["R"]),
            n=tuple(d.get("n", ())),
        )


def fit_line(levels: np.ndarray, features: np.ndarray) -> Line:
    """Group trials by commanded level, fit a line to the group means by unweighted least squares.

    ``levels`` and ``features`` are (N,) per trial. Trials whose feature is NaN (fewer than three
    strokes) are left out of the means and of R, and counted in ``n`` only if they have one.
    """
    x = np.asarray(levels, dtype=float)
    y = np.asarray(features, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"levels {x.shape} and features {y.shape}: expected two (N,) arrays")
    ok = np.isfinite(y)
    groups = np.unique(x)
    if len(groups) < 2:
        raise ValueError(f"levels {groups.tolist()}: a line needs at least two commanded levels")
    means = np.array([y[ok & (x == v)].mean() if np.any(ok & (x == v)) else np.nan for v in groups])
    if not np.isfinite(means).all():
        raise ValueError(f"no valid trial at level(s) {groups[~np.isfinite(means)].tolist()}")
    slope, intercept = line_fit(groups, means)  # not np.polyfit: LAPACK rounds per CPU
    return Line(
        slope=float(slope),
        intercept=float(intercept),
        levels=tuple(float(v) for v in groups),
        means=tuple(float(m) for m in means),
        spread=float(np.ptp(y[ok])),
        n=tuple(int(np.sum(ok & (x == v))) for v in groups),
    )


def mde(a, b, c, d, spread):
    """The paper's MDE: sqrt(((a - c) / R)^2 + ((b - d) / R)^2), elementwise over arrays.

    (a, b): reference slope and intercept from the demonstrations; (c, d): the evaluated line;
    ``spread`` R: range of the individual reference features (same unit as b and d).
    """
    a, b, c, d, r = (np.asarray(v, dtype=float) for v in (a, b, c, d, spread))
    if np.any(r <= 0):
        raise ValueError(f"R = {spread!r}: expected a positive range")
    return np.sqrt(((a - c) / r) ** 2 + ((b - d) / r) ** 2)


def mde_terms_original(a, b, c, d) -> tuple[np.ndarray, np.ndarray]:
    """The two terms of the original MDE (Oishi et al.): |a - c| / |a| and |b - d| / |b|.

    Ill-conditioned when the reference intercept b is near zero (the weakest force level is
    contact barely maintained), where the second term dominates whatever the slope does.
    """
    a, b, c, d = (np.asarray(v, dtype=float) for v in (a, b, c, d))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(a - c) / np.abs(a), np.abs(b - d) / np.abs(b)


def mde_original(a, b, c, d):
    """The original MDE: sqrt(((a - c) / a)^2 + ((b - d) / b)^2), elementwise over arrays."""
    slope_term, intercept_term = mde_terms_original(a, b, c, d)
    return np.sqrt(slope_term**2 + intercept_term**2)


def slope_ratio(a, c):
    """c / a: 1 when the evaluated motion spans the demonstrated range, 0 when ignored."""
    a, c = np.asarray(a, dtype=float), np.asarray(c, dtype=float)
    if np.any(a == 0):
        raise ValueError("reference slope a = 0: the slope ratio is undefined")
    return c / a


def compare_lines(reference: Line, evaluated: Line) -> dict[str, float]:
    """MDE (R-normalised and original, with its two terms) and slope ratio of one axis."""
    a, b, c, d = reference.slope, reference.intercept, evaluated.slope, evaluated.intercept
    slope_term, intercept_term = mde_terms_original(a, b, c, d)
    return {
        "mde": float(mde(a, b, c, d, reference.spread)),
        "mde_original": float(mde_original(a, b, c, d)),
        "mde_original_slope_term": float(slope_term),
        "mde_original_intercept_term": float(intercept_term),
        "slope_ratio": float(slope_ratio(a, c)),
    }


def strokes_completed(stroke_counts, n: int = N_STROKES) -> np.ndarray:
    """Per trial: did the detector find all ``n`` strokes? Necessary for a success, not enough:
    the TSR also asks for full swings and the pad kept on the board
    (:attr:`~bimode_edu.evaluation.rollout.Rollout.success`)."""
    return np.asarray(stroke_counts) >= n


def stroke_completion_rate(stroke_counts, n: int = N_STROKES) -> float:
    """The share of trials in which all ``n`` strokes were found (an upper bound of the TSR)."""
    counts = np.asarray(stroke_counts)
    if counts.size == 0:
        raise ValueError("no trials: the completion rate is undefined")
    return float(np.mean(strokes_completed(counts, n)))


def reference_lines(rows: list[dict]) -> dict[str, Line]:
    """The two lines of a set of trials: temporal by y_temp, physical by y_phys (other pooled)."""
    lines = {}
    for feature, label, _, _ in AXES:
        lines[feature] = fit_line([r[label] for r in rows], [r[feature] for r in rows])
    return lines
