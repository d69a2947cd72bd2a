"""What the ablation resolves: intervals over training seeds and rollouts, differences between
configurations, factors' main effects, and the paper's claims, each held, reversed or not
resolved.

The intervals are stratified percentile-bootstrap intervals over training seeds and rollouts, as
rliable computes them for reinforcement-learning results (Agarwal et al. 2021): a draw resamples
the training seeds with replacement and, within each seed, its rollouts with replacement within
each commanded condition (the strata), recomputes the metric of each drawn seed from its drawn
rollouts (MDE through the three group means; the TSR as a share), and averages over the drawn
seeds. :data:`DRAWS` draws from a fixed generator, so an interval is the same every time.
Differences resample each configuration independently (their trainings are); a difference is
*resolved* when its 95 % interval excludes zero.

With few training seeds the bootstrap's seed level is too narrow: it resamples n seeds from
themselves, so its spread over seeds is (n - 1) / n of the seeds' own (half of it at two). Every
difference and main effect therefore also gets a Welch t-interval over the training seeds alone
(each seed's metric from all its rollouts, Welch-Satterthwaite degrees of freedom), and is
*resolved over seeds* when that one excludes zero too; it needs two seeds per cell.
"""

from __future__ import annotations

import math
import warnings
import zlib
from collections.abc import Mapping, Sequence

import numpy as np

from ..task.directives import AXES, LEVELS
from ..task.metrics import Line

#: Bootstrap draws per interval, the interval's coverage, and the generator's seed.
DRAWS, COVERAGE, SEED = 2000, 0.95, 20261221
#: The metrics an interval is given for: (axis or None, metric).
METRICS = (("physical", "mde"), ("temporal", "mde"), ("physical", "slope_ratio"))
METRICS += (("temporal", "slope_ratio"), (None, "tsr"))


class _Seed:
    """One training seed's rollouts as arrays: per row its level index on each axis (0, 1, 2),
    both features, success, and the strata (rows of each condition)."""

    def __init__(self, rows: Sequence[dict]) -> None:
        levels = np.asarray(LEVELS)
        self.level = {
            own: np.array([int(np.argmin(np.abs(levels - r[own]))) for r in rows])
            for _, own, _, _ in AXES
        }
        self.feature = {f: np.array([r[f] for r in rows], dtype=float) for f, _, _, _ in AXES}
        self.success = np.array([bool(r["success"]) for r in rows], dtype=float)
        condition = self.level["y_temp"] * len(LEVELS) + self.level["y_phys"]
        self.strata = [np.flatnonzero(condition == c) for c in np.unique(condition)]
        self.all = np.arange(len(rows))


def _metric(seed: _Seed, idx: np.ndarray, reference: Mapping, axis: str | None, metric: str):
    """The metric of the rows ``idx`` of one seed: MDE or slope ratio of an axis (the line
    through the three group means against the reference), or the TSR (share of successes)."""
    if metric == "tsr":
        return float(seed.success[idx].mean())
    own = {f: o for f, o, _, _ in AXES}[axis]
    ref = reference[axis]
    ref = ref if isinstance(ref, Line) else Line.from_dict(ref)
    y, level = seed.feature[axis][idx], seed.level[own][idx]
    ok = np.isfinite(y)
    count = np.bincount(level[ok], minlength=len(LEVELS))
    if (count == 0).any():
        return float("nan")
    means = np.bincount(level[ok], weights=y[ok], minlength=len(LEVELS)) / count
    c, d = _line(LEVELS, means)
    if metric == "slope_ratio":
        return float(c / ref.slope)
    return float(np.hypot((ref.slope - c) / ref.spread, (ref.intercept - d) / ref.spread))


def _line(x, y) -> tuple[float, float]:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    mx, my = x.mean(), y.mean()
    slope = float(((x - mx) * (y - my)).sum() / ((x - mx) ** 2).sum())
    return slope, float(my - slope * mx)


def _metric_of(rows: Sequence[dict], reference: Mapping, axis: str | None, metric: str) -> float:
    """The metric of one training seed's rollout rows."""
    seed = _Seed(rows)
    return _metric(seed, seed.all, reference, axis, metric)


def bootstrap(
    seeds_rows: Sequence[Sequence[dict]],
    reference: Mapping,
    axis: str | None,
    metric: str,
    draws: int | None = None,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(draws,) bootstrap values of the seed-mean metric of one configuration: ``seeds_rows``
    holds each training seed's rollout rows (an evaluation's ``rows``); ``draws``: DRAWS."""
    draws = draws or DRAWS
    rng = rng or np.random.default_rng(SEED)
    seeds = [_Seed(rows) for rows in seeds_rows]
    out = np.empty(draws)
    n = len(seeds)
    for b in range(draws):
        values = []
        for s in rng.integers(0, n, size=n):
            seed = seeds[s]
            drawn = np.concatenate([rng.choice(idx, size=len(idx)) for idx in seed.strata])
            values.append(_metric(seed, drawn, reference, axis, metric))
        out[b] = np.nanmean(values) if np.isfinite(values).any() else np.nan
    return out


def interval(samples: np.ndarray, coverage: float = COVERAGE) -> tuple[float, float]:
    """The percentile interval of bootstrap samples (NaN draws dropped)."""
    finite = samples[np.isfinite(samples)]
    if not len(finite):
        return float("nan"), float("nan")
    tail = 50 * (1 - coverage)
    lo, hi = np.percentile(finite, [tail, 100 - tail])
    return float(lo), float(hi)


class Resampler:
    """The cells of an ablation (name -> each training seed's rollout rows) against one
    reference, their bootstrap draws made once per (cell, metric) from a generator seeded by
    both: every summary, difference and main effect below reuses them."""

    def __init__(self, cells: Mapping[str, Sequence[Sequence[dict]]], reference: Mapping):
        self.cells, self.reference = dict(cells), reference
        self._draws: dict[tuple, np.ndarray] = {}

    def draws(self, cell: str, axis: str | None, metric: str) -> np.ndarray:
        key = (cell, axis, metric)
        if key not in self._draws:
            rng = np.random.default_rng([SEED, zlib.crc32(repr(key).encode())])
            self._draws[key] = bootstrap(self.cells[cell], self.reference, axis, metric, rng=rng)
        return self._draws[key]

    def point(self, cell: str, axis: str | None, metric: str) -> float:
        values = [_metric_of(rows, self.reference, axis, metric) for rows in self.cells[cell]]
        return _nanmean(values)

    def summary(self, cell: str, axis: str | None, metric: str) -> dict:
        """The seed-mean metric, its per-seed values and its bootstrap interval."""
        per_seed = [_metric_of(rows, self.reference, axis, metric) for rows in self.cells[cell]]
        lo, hi = interval(self.draws(cell, axis, metric))
        return {"mean": _nanmean(per_seed), "per_seed": per_seed, "ci": [lo, hi]}

    def per_seed(self, cell: str, axis: str | None, metric: str) -> list[float]:
        """The metric of each training seed of a cell, from all its rollouts."""
        return [_metric_of(rows, self.reference, axis, metric) for rows in self.cells[cell]]

    def difference(self, a: str, b: str, axis: str | None, metric: str) -> dict:
        """metric(a) - metric(b), its interval, and whether it resolves (excludes 0); with its
        Welch t-interval over the training seeds (:func:`welch`)."""
        lo, hi = interval(self.draws(a, axis, metric) - self.draws(b, axis, metric))
        point = self.point(a, axis, metric) - self.point(b, axis, metric)
        seeds = welch({c: self.per_seed(c, axis, metric) for c in (a, b)}, {a: 1.0, b: -1.0})
        return {"difference": point, "ci": [lo, hi], "resolved": bool(lo > 0 or hi < 0), **seeds}

    def main_effect(self, with_factor: set[str], axis: str | None, metric: str) -> dict:
        """A factor's main effect: the mean metric of the cells that have it minus that of the
        others, its interval, and whether it resolves."""
        on = [c for c in self.cells if c in with_factor]
        off = [c for c in self.cells if c not in with_factor]

        def effect(value) -> np.ndarray:
            return np.mean([value(c) for c in on], axis=0) - np.mean(
                [value(c) for c in off], axis=0
            )

        lo, hi = interval(effect(lambda c: self.draws(c, axis, metric)))
        point = float(effect(lambda c: self.point(c, axis, metric)))
        weights = {c: 1 / len(on) for c in on} | {c: -1 / len(off) for c in off}
        seeds = welch({c: self.per_seed(c, axis, metric) for c in weights}, weights)
        return {"effect": point, "ci": [lo, hi], "resolved": bool(lo > 0 or hi < 0), **seeds}


def welch(
    per_seed: Mapping[str, Sequence[float]], weights: Mapping[str, float], coverage=COVERAGE
) -> dict:
    """The Welch t-interval of sum_c w_c * mean_c over independent cells, each mean over its
    training seeds' values: ``seed_ci`` (NaN where a cell has fewer than two finite values),
    ``seed_df`` (Welch-Satterthwaite) and ``seed_resolved`` (the interval excludes 0)."""
    point, var, denom = 0.0, 0.0, 0.0
    for cell, w in weights.items():
        x = np.asarray(per_seed[cell], dtype=float)
        x = x[np.isfinite(x)]
        if len(x) < 2:
            return {"seed_ci": [math.nan, math.nan], "seed_df": math.nan, "seed_resolved": False}
        term = w * w * float(np.var(x, ddof=1)) / len(x)
        point, var, denom = point + w * float(x.mean()), var + term, denom + term**2 / (len(x) - 1)
    df = var**2 / denom if denom > 0 else math.inf
    half = t_quantile(0.5 + coverage / 2, df) * math.sqrt(var)
    lo, hi = point - half, point + half
    return {"seed_ci": [lo, hi], "seed_df": df, "seed_resolved": bool(lo > 0 or hi < 0)}


def t_quantile(p: float, df: float) -> float:
    """The p-quantile of Student's t with ``df`` (> 0, not necessarily whole) degrees of
    freedom, by bisection on its CDF (numpy has none, and scipy is not a dependency)."""
    if not 0 < p < 1 or not df > 0:
        raise ValueError(f"t_quantile(p={p!r}, df={df!r}): expected 0 < p < 1 and df > 0")
    if math.isinf(df):
        df = 1e12
    lo, hi = -1.0, 1.0
    while _t_cdf(lo, df) > p:
        lo *= 2
    while _t_cdf(hi, df) < p:
        hi *= 2
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _t_cdf(mid, df) < p else (lo, mid)
        if hi - lo < 1e-12 * max(1.0, abs(mid)):
            break
    return (lo + hi) / 2


def _t_cdf(t: float, df: float) -> float:
    """Student's t CDF: 1 - I_x(df/2, 1/2) / 2 at x = df / (df + t^2), for t >= 0."""
    tail = 0.5 * _betainc(df / 2, 0.5, df / (df + t * t), t * t / (df + t * t))
    return 1 - tail if t >= 0 else tail


def _betainc(a: float, b: float, x: float, y: float | None = None) -> float:
    """The regularised incomplete beta function I_x(a, b), by its continued fraction (Lentz);
    ``y``: 1 - x where the caller knows it more precisely than 1 - x rounds."""
    y = 1 - x if y is None else y
    if x <= 0:
        return 0.0
    if y <= 0:
        return 1.0
    if x > (a + 1) / (a + b + 2):  # the fraction converges fast on this side only
        return 1 - _betainc(b, a, y, x)
    log_front = a * math.log(x) + b * math.log(y) - math.log(a)
    log_front -= math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    tiny, f, c, d = 1e-300, 1.0, 1.0, 0.0
    for i in range(400):
        m = i // 2
        if i == 0:
            num = 1.0
        elif i % 2 == 0:
            num = m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m))
        else:
            num = -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))
        d = 1 + num * d
        d = 1 / (d if abs(d) > tiny else tiny)
        c = 1 + num / c
        c = c if abs(c) > tiny else tiny
        f *= c * d
        if abs(1 - c * d) < 1e-15:
            break
    return math.exp(log_front) * (f - 1)


def verdict(paper_difference: float, ours: dict, resolved: str = "resolved") -> str:
    """Whether the paper's ordering (the sign of its difference) holds here: "holds" (the same
    sign, resolved), "reversed" (the other sign, resolved), or "not resolved"; ``resolved``
    names the flag read ("seed_resolved": the t-interval over training seeds)."""
    key = "difference" if "difference" in ours else "effect"
    if not ours[resolved]:
        return "not resolved"
    return "holds" if np.sign(ours[key]) == np.sign(paper_difference) else "reversed"


def _nanmean(values) -> float:
    """The mean over the finite values; NaN, without a warning, where there is none (a seed
    whose policy has no line on an axis)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmean(values))
