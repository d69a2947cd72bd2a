"""The study's statistics on known inputs: a policy on the reference line has MDE 0, two
configurations far apart are resolved and two alike are not, a main effect is the difference of
the two factor levels' means, the intervals are the same every time, and the verdicts read the
paper's sign."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.evaluation import stats
from bimode_edu.task.directives import LEVELS


@pytest.fixture(autouse=True)
def _fewer_draws(monkeypatch):
    monkeypatch.setattr(stats, "DRAWS", 400)  # the properties hold at any count; 2000 is slow


REFERENCE = {
    "temporal": {"a": -4.0, "b": 6.0, "R": 4.6},
    "physical": {"a": 0.7, "b": 0.03, "R": 0.8},
}


def _rows(slope_t=-4.0, offset_t=0.0, noise=0.0, seed=0, success=1.0):
    """45 rollouts (9 conditions x 5) whose stroke duration follows a line, press the reference."""
    rng = np.random.default_rng(seed)
    rows = []
    for yt in LEVELS:
        for yp in LEVELS:
            for _ in range(5):
                rows.append({
                    "y_temp": yt, "y_phys": yp, "strokes": 3,
                    "temporal": slope_t * yt + 6.0 + offset_t + noise * rng.standard_normal(),
                    "physical": 0.7 * yp + 0.03 + noise * 0.1 * rng.standard_normal(),
                    "success": rng.random() < success,
                })  # fmt: skip
    return rows


def test_a_policy_on_the_reference_line_has_mde_zero_with_a_zero_interval():
    cells = {"on": [_rows(seed=s) for s in range(3)]}
    s = stats.Resampler(cells, REFERENCE).summary("on", "temporal", "mde")
    assert s["mean"] == pytest.approx(0.0, abs=1e-12)
    assert s["ci"][0] == pytest.approx(0.0, abs=1e-12) and s["ci"][1] == pytest.approx(
        0.0, abs=1e-12
    )
    slope = stats.Resampler(cells, REFERENCE).summary("on", "temporal", "slope_ratio")
    assert slope["mean"] == pytest.approx(1.0)


def test_far_apart_is_resolved_alike_is_not_and_the_intervals_repeat():
    cells = {
        "off": [_rows(offset_t=0.9, noise=0.3, seed=s) for s in range(4)],
        "on": [_rows(noise=0.3, seed=10 + s) for s in range(4)],
        "also on": [_rows(noise=0.3, seed=20 + s) for s in range(4)],
    }
    r = stats.Resampler(cells, REFERENCE)
    far = r.difference("off", "on", "temporal", "mde")
    assert far["difference"] > 0.15 and far["resolved"] and far["ci"][0] > 0
    alike = r.difference("on", "also on", "temporal", "mde")
    assert not alike["resolved"] and alike["ci"][0] < 0 < alike["ci"][1]
    again = stats.Resampler(cells, REFERENCE).difference("off", "on", "temporal", "mde")
    assert again == far  # a fixed generator: the same interval every time


def test_a_main_effect_is_the_mean_with_the_factor_minus_the_mean_without():
    cells = {
        name: [_rows(offset_t=off, seed=k) for k in range(2)]
        for name, off in (
            ("baseline", 0.8),
            ("no-zu", 0.6),
            ("decoder-conditioned", 0.2),
            ("bimode", 0.0),
        )
    }
    r = stats.Resampler(cells, REFERENCE)
    effect = r.main_effect({"decoder-conditioned", "bimode"}, "temporal", "mde")
    points = {n: r.point(n, "temporal", "mde") for n in cells}
    expected = (points["decoder-conditioned"] + points["bimode"]) / 2 - (
        points["baseline"] + points["no-zu"]
    ) / 2
    assert (
        effect["effect"] == pytest.approx(expected) and effect["effect"] < 0 and effect["resolved"]
    )


def test_the_tsr_interval_covers_the_share_of_successes():
    cells = {"half": [_rows(success=0.5, seed=s) for s in range(5)]}
    s = stats.Resampler(cells, REFERENCE).summary("half", None, "tsr")
    assert s["ci"][0] <= s["mean"] <= s["ci"][1] and 0.3 < s["mean"] < 0.7


def test_the_verdicts_read_the_papers_sign():
    assert stats.verdict(-0.1, {"difference": -0.05, "resolved": True}) == "holds"
    assert stats.verdict(-0.1, {"difference": 0.05, "resolved": True}) == "reversed"
    assert stats.verdict(-0.1, {"effect": -0.05, "resolved": False}) == "not resolved"


def test_t_quantiles_match_the_tables_and_bad_input_is_refused():
    for df, q in ((1, 12.706), (2, 4.303), (4, 2.776), (10, 2.228), (float("inf"), 1.960)):
        assert stats.t_quantile(0.975, df) == pytest.approx(q, abs=1e-3)
    assert stats.t_quantile(0.025, 3) == pytest.approx(-3.182, abs=1e-3)
    assert stats.t_quantile(0.5, 2.5) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="df=0"):
        stats.t_quantile(0.975, 0)
    with pytest.raises(ValueError, match=r"p=1\.5"):
        stats.t_quantile(1.5, 3)


def test_welch_on_known_values_and_one_seed_gives_no_interval():
    w = stats.welch({"a": [1.0, 2.0, 3.0], "b": [4.0, 5.0, 6.0]}, {"a": 1.0, "b": -1.0})
    assert w["seed_df"] == pytest.approx(4.0)
    half = 2.776445 * np.sqrt(2 / 3)
    assert w["seed_ci"] == pytest.approx([-3 - half, -3 + half], abs=1e-5) and w["seed_resolved"]
    one = stats.welch({"a": [1.0], "b": [4.0, 5.0]}, {"a": 1.0, "b": -1.0})
    assert np.isnan(one["seed_ci"]).all() and not one["seed_resolved"]


def test_two_seeds_far_apart_resolve_in_the_bootstrap_but_not_over_seeds():
    """The bootstrap resamples two seeds from themselves, too narrow at that count; the Welch
    t-interval over the seeds (1 degree of freedom) keeps the verdict open."""
    cells = {
        "off": [_rows(offset_t=1.0, noise=0.05, seed=1), _rows(offset_t=0.2, noise=0.05, seed=2)],
        "on": [_rows(noise=0.05, seed=3), _rows(noise=0.05, seed=4)],
    }
    d = stats.Resampler(cells, REFERENCE).difference("off", "on", "temporal", "mde")
    assert d["resolved"] and d["ci"][0] > 0
    assert not d["seed_resolved"] and d["seed_ci"][0] < 0 < d["seed_ci"][1]
    assert stats.verdict(0.1, d) == "holds" and stats.verdict(0.1, d, "seed_resolved") == (
        "not resolved"
    )
