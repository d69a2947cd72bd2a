"""Stroke detection and the two features on signals whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.task.metrics import (
    compare_lines,
    detect_strokes,
    fit_line,
    mde,
    mde_original,
    mde_terms_original,
    physical_feature,
    slope_ratio,
    stroke_completion_rate,
    summarise_levels,
    temporal_feature,
)


def _strokes(period: float, n: int = 3, rest: float = 1.0, dt: float = 0.001, amp: float = 0.4):
    """Rest at -amp, n cosine strokes of ``period`` s, rest again."""
    t = np.arange(0.0, 2 * rest + n * period, dt)
    phase = np.clip((t - rest) / period, 0.0, n)
    return t, -amp * np.cos(2 * np.pi * phase)


@pytest.mark.parametrize("period", [2.0, 3.7, 6.0])
def test_known_period_is_recovered(period):
    t, x = _strokes(period)
    s = detect_strokes(t, x)
    assert s.count == 3
    assert temporal_feature(s) == pytest.approx(period, rel=1e-3)
    assert s.boundaries == pytest.approx([1.0 + k * period for k in range(4)], abs=2e-3)


@pytest.mark.parametrize("period", [2.0, 4.0, 6.0])
def test_noise_and_quantisation_do_not_fake_strokes(period):
    t, x = _strokes(period)
    rng = np.random.default_rng(1)
    noisy = x + 0.01 * rng.standard_normal(len(t))  # rad, far above tremor
    res = 2 * np.pi / 4096
    noisy = np.round(noisy / res) * res
    s = detect_strokes(t, noisy)
    assert s.count == 3
    assert temporal_feature(s) == pytest.approx(period, rel=0.01)


def test_starting_at_the_upper_end_and_fewer_strokes():
    t, x = _strokes(3.0, n=2)
    s = detect_strokes(t, -x)  # mirrored: starts at +amp
    assert s.count == 2
    assert np.isnan(temporal_feature(s))  # fewer than three strokes: no feature
    assert temporal_feature(s, n=2) == pytest.approx(3.0, rel=1e-3)
    assert detect_strokes(t, x, n_max=1).count == 1


def test_a_trace_that_does_not_swing_has_no_strokes():
    t = np.arange(0.0, 10.0, 0.001)
    x = 0.01 * np.sin(2 * np.pi * t / 2.0)  # swings 0.01 rad: tremor, not wiping
    assert detect_strokes(t, x).count == 0


def test_bad_input_is_named():
    t = np.arange(10.0)
    with pytest.raises(ValueError, match=r"time \(10,\) and joint1 \(9,\)"):
        detect_strokes(t, np.zeros(9))
    with pytest.raises(ValueError, match="finite"):
        detect_strokes(t, np.full(10, np.nan))
    s = detect_strokes(*_strokes(2.0))
    with pytest.raises(ValueError, match=r"torque has shape \(4, 3\)"):
        physical_feature(np.arange(4.0), np.zeros((4, 3)), s)


def test_physical_feature_is_the_mean_of_per_stroke_medians():
    t, x = _strokes(2.0)
    s = detect_strokes(t, x)
    tau = np.zeros((len(t), 5))
    # Joint2 = 1 Nm in stroke 1, 2 Nm in stroke 2, 3 Nm in stroke 3; Joint3 = 0.5 Nm throughout,
    # with rare spikes that a median ignores.
    for k in range(3):
        m = (t >= s.boundaries[k]) & (t < s.boundaries[k + 1])
        tau[m, 1] = k + 1.0
    tau[:, 2] = 0.5
    tau[::97, 1:3] += 50.0
    expected = np.mean([1.0, 2.0, 3.0, 0.5, 0.5, 0.5])
    assert physical_feature(t, tau, s) == pytest.approx(expected)
    assert physical_feature(t, tau[:, 1:3], s) == pytest.approx(expected)


def test_summary_groups_each_feature_by_its_own_directive():
    rows = [
        {"y_temp": yt, "y_phys": yp, "temporal": 6 - 4 * yt, "physical": 0.7 * yp + 0.1 * yt}
        for yt in (0.0, 0.5, 1.0)
        for yp in (0.0, 0.5, 1.0)
    ]
    table = summarise_levels(rows)
    assert table["temporal"][0.5] == {"mean": 4.0, "std": 0.0, "n": 3}
    assert table["physical"][1.0]["mean"] == pytest.approx(0.7 + 0.05)
    assert table["physical"][1.0]["std"] == pytest.approx(np.std([0.7, 0.75, 0.8]))


# ---------------------------------------------------------------- lines, MDE and slope ratio


def test_mde_is_zero_for_identical_lines():
    assert mde(-4.0, 6.0, -4.0, 6.0, 4.6) == 0.0
    assert mde_original(0.68, 0.024, 0.68, 0.024) == 0.0


def test_mde_hand_computed():
    # Temporal-like: a = -4, b = 6 (s); evaluated c = -3, d = 6.5; R = 4 s.
    assert mde(-4.0, 6.0, -3.0, 6.5, 4.0) == pytest.approx(np.sqrt(0.25**2 + 0.125**2))
    assert mde_original(-4.0, 6.0, -3.0, 6.5) == pytest.approx(np.sqrt(0.25**2 + (0.5 / 6) ** 2))
    # Physical-like, intercept near zero: the original form is dominated by the intercept term.
    slope_term, intercept_term = mde_terms_original(0.679, 0.024, 0.657, 0.045)
    assert slope_term == pytest.approx(0.022 / 0.679)
    assert intercept_term == pytest.approx(0.021 / 0.024)
    assert intercept_term > 20 * slope_term
    assert mde(0.679, 0.024, 0.657, 0.045, 0.830) == pytest.approx(np.hypot(0.022, 0.021) / 0.83)


def test_mde_is_vectorised_and_rejects_a_bad_range():
    c = np.array([-4.0, -3.0, -2.0])
    out = mde(-4.0, 6.0, c, 6.0, 2.0)
    assert out == pytest.approx([0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="R = 0"):
        mde(1.0, 0.0, 1.0, 0.0, 0.0)


def test_slope_ratio():
    assert slope_ratio(0.68, 0.34) == pytest.approx(0.5)
    assert slope_ratio(-4.0, -4.4) == pytest.approx(1.1)
    with pytest.raises(ValueError, match="a = 0"):
        slope_ratio(0.0, 1.0)


def test_line_through_group_means_and_the_range_of_individual_trials():
    x = np.repeat([0.0, 0.5, 1.0], 3)
    y = np.array([5.8, 6.0, 6.2, 4.0, 4.1, 3.9, 1.7, 2.0, 2.3])  # means 6, 4, 2
    line = fit_line(x, y)
    assert (line.slope, line.intercept) == pytest.approx((-4.0, 6.0))
    assert line.spread == pytest.approx(6.2 - 1.7)
    assert line.n == (3, 3, 3) and line(0.25) == pytest.approx(5.0)
    # A trial without three strokes (NaN) counts in neither the mean nor R.
    y2 = y.copy()
    y2[0] = np.nan
    assert fit_line(x, y2).n == (2, 3, 3) and fit_line(x, y2).means[0] == pytest.approx(6.1)
    with pytest.raises(ValueError, match="at least two commanded levels"):
        fit_line(np.zeros(3), np.ones(3))
    evaluated = fit_line(x, 0.5 * (y - 6.0) + 6.0)  # half the demonstrated slope
    result = compare_lines(line, evaluated)
    assert result["slope_ratio"] == pytest.approx(0.5)
    assert result["mde"] == pytest.approx(2.0 / line.spread)


def test_stroke_completion_rate():
    assert stroke_completion_rate([3, 3, 4, 2]) == 0.75
    with pytest.raises(ValueError, match="no trials"):
        stroke_completion_rate([])
