"""The evaluation: metrics on known inputs, interference, the checks tying a checkpoint to its
dataset, and a short evaluation of a quick-preset checkpoint."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from bimode_edu.cli import main
from bimode_edu.data.dataset import load_dataset
from bimode_edu.evaluation import protocol as ev
from bimode_edu.learning.policy import load_checkpoint
from bimode_edu.task.directives import LEVELS
from bimode_edu.task.metrics import reference_lines

A_T, B_T, A_P, B_P = -4.0, 6.0, 0.7, 0.03


def grid_rows(
    temporal=lambda yt, yp: A_T * yt + B_T, physical=lambda yt, yp: A_P * yp + B_P, seeds=3
):
    """Rows of a 3 x 3 grid whose features follow the given functions of the two directives."""
    return [
        {
            "y_temp": yt,
            "y_phys": yp,
            "seed": s,
            "strokes": 3,
            "temporal": temporal(yt, yp),
            "physical": physical(yt, yp),
            "success": True,
        }
        for yt in LEVELS
        for yp in LEVELS
        for s in range(seeds)
    ]


def test_rows_on_the_reference_line_have_zero_error_and_unit_slope():
    rows = grid_rows()
    out = ev.axis_metrics(rows, reference_lines(rows))
    for axis in ("temporal", "physical"):
        assert out[axis]["mde"] == pytest.approx(0.0, abs=1e-12)
        assert out[axis]["slope_ratio"] == pytest.approx(1.0)


def test_a_policy_at_half_the_reference_has_the_predicted_mde():
    reference = reference_lines(grid_rows())
    half = grid_rows(physical=lambda yt, yp: 0.5 * (A_P * yp + B_P))
    out = ev.axis_metrics(half, reference)["physical"]
    r = reference["physical"].spread  # = A_P: the features span exactly the line's rise
    assert r == pytest.approx(A_P)
    assert out["mde"] == pytest.approx(np.hypot(A_P / 2, B_P / 2) / r)
    assert out["slope_ratio"] == pytest.approx(0.5)
    assert out["mde_original"] == pytest.approx(np.hypot(0.5, 0.5))


def test_an_axis_without_trials_at_a_level_has_no_line():
    rows = grid_rows()
    for r in rows:
        if r["y_temp"] == 0.0:
            r["temporal"] = float("nan")  # no slow rollout completed three strokes
    out = ev.axis_metrics(rows, reference_lines(grid_rows()))
    assert out["temporal"]["line"] is None and np.isnan(out["temporal"]["mde"])
    assert "level" in out["temporal"]["note"]
    assert np.isfinite(out["physical"]["mde"])


def test_interference_is_the_cross_effect_over_the_demonstrated_range():
    rows = grid_rows(
        temporal=lambda yt, yp: A_T * yt + B_T - 0.4 * yp,
        physical=lambda yt, yp: A_P * yp + B_P + 0.07 * yt,
    )
    out = ev.interference(rows, reference_lines(grid_rows()))
    assert out["physical_by_speed"]["fraction"] == pytest.approx(0.07 / A_P)
    assert out["temporal_by_force"]["fraction"] == pytest.approx(-0.4 / abs(A_T))
    clean = ev.interference(grid_rows(), reference_lines(grid_rows()))
    assert clean["physical_by_speed"]["fraction"] == pytest.approx(0.0, abs=1e-12)


def response_rows(temporal, physical, seeds=2):
    """Rows of the response grid (:func:`evaluation.response_trials`) whose features follow the
    given functions of the two directives."""
    return [
        {
            "y_temp": yt,
            "y_phys": yp,
            "seed": s,
            "temporal": temporal(yt, yp),
            "physical": physical(yt, yp),
        }
        for yt, yp, s in ev.response_trials(range(seeds))
    ]


def test_the_response_grid_covers_both_axes_once():
    trials = ev.response_trials([7])
    points = {(yt, yp) for yt, yp, _ in trials}
    assert len(trials) == len(points) == 5 * 3 + 5 * 3 - 9  # the 3 x 3 trained cells once
    assert {(0.25, 1.0), (1.0, 0.75), (0.5, 0.5)} <= points and (0.25, 0.75) not in points
    assert {s for *_, s in trials} == {7}


def test_a_dial_on_the_reference_line_has_no_response_error():
    reference = reference_lines(grid_rows())
    rows = response_rows(lambda yt, yp: A_T * yt + B_T, lambda yt, yp: A_P * yp + B_P)
    out = ev.directive_response(rows, reference)
    for axis in ("temporal", "physical"):
        assert out[axis]["worst_error_R"] == pytest.approx(0.0, abs=1e-12)
        assert out[axis]["worst_other_axis_R"] == pytest.approx(0.0, abs=1e-12)
        assert out[axis]["curves"]["0.5"]["directive"] == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_a_switch_between_the_levels_and_a_collapse_at_one_cell_are_caught():
    """A press that is weak below 0.5 and on the line from there agrees with the line at the
    trained levels 0 and 0.5 within a tenth of R, yet misses it at 0.25; and a moderate press
    that vanishes at the slow pace shows as the other axis's influence."""
    reference = reference_lines(grid_rows())
    r = reference["physical"].spread

    def press(yt, yp):
        if yp < 0.5 or (yt == 0.0 and yp == 0.5):
            return B_P
        return A_P * yp + B_P

    out = ev.directive_response(response_rows(lambda yt, yp: A_T * yt + B_T, press), reference)
    phys = out["physical"]
    assert phys["curves"]["1"]["error_R"][1] == pytest.approx(-0.25 * A_P / r)
    assert phys["worst_error_R"] == pytest.approx(0.5 * A_P / r)
    assert phys["worst_at"] == [0.5, 0.0]  # directive 0.5 at the slow pace
    assert phys["other_axis_R"][2] == pytest.approx(0.5 * A_P / r)
    assert phys["other_axis_R"][0] == pytest.approx(0.0, abs=1e-12)


def test_a_point_no_rollout_reached_is_the_worst():
    reference = reference_lines(grid_rows())
    rows = response_rows(lambda yt, yp: A_T * yt + B_T, lambda yt, yp: A_P * yp + B_P)
    for row in rows:
        if (row["y_temp"], row["y_phys"]) == (0.25, 1.0):
            row["temporal"] = float("nan")  # no rollout there completed three strokes
    out = ev.directive_response(rows, reference)["temporal"]
    assert out["worst_error_R"] == float("inf") and out["worst_at"] == [0.25, 1.0]
    assert out["curves"]["1"]["n"][1] == 0


def test_settings_and_unseen_levels_reject_bad_values(quick_run, small):
    with pytest.raises(ValueError, match="seeds = 0"):
        ev.EvaluationSettings(seeds=0)
    with pytest.raises(ValueError, match="time_limit = -1"):
        ev.EvaluationSettings(time_limit=-1)
    with pytest.raises(ValueError, match=r"unseen level 0\.5"):
        ev.unseen_levels(quick_run[1], small, [], levels=(0.5,))


def test_the_reference_file_must_match_the_episodes(small, tmp_path):
    copy = tmp_path / "demos"
    shutil.copytree(small, copy)
    path = copy / "reference.json"
    data = json.loads(path.read_text())
    assert ev.dataset_reference(load_dataset(copy))["physical"].slope == pytest.approx(
        data["lines"]["physical"]["a"]
    )
    data["lines"]["temporal"]["a"] += 0.1
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="temporal reference a"):
        ev.dataset_reference(load_dataset(copy))


def test_a_checkpoint_of_another_dataset_is_refused(quick_run, small):
    demos = load_dataset(small)
    state = load_checkpoint(quick_run[1])
    ev.check_checkpoint_matches(state, demos)  # its own dataset: accepted
    with pytest.raises(ValueError, match="trained on dataset 'elsewhere'"):
        ev.check_checkpoint_matches({**state, "dataset_key": "elsewhere"}, demos)
    normalizer = {k: list(v) for k, v in state["normalizer"].items()}
    normalizer["state_mean"][3] += 0.05
    with pytest.raises(ValueError, match=r"normalisation state_mean\[3\]"):
        ev.check_checkpoint_matches({**state, "normalizer": normalizer}, demos)


def _collect_rounded_differently(root, seed: int = 0, nudge: bool = True):
    """The ``small`` recipe collected again with the gravity model's weights one ulp up (as a
    platform that rounds one step differently would), or with another seed (``nudge=False``)."""
    from bimode_edu.control import gravity
    from bimode_edu.data.collect import collect

    identify = gravity.GravityModel.identify.__func__

    def nudged(cls, *args, **kw):
        model = identify(cls, *args, **kw)
        model.weights = np.nextafter(model.weights, np.inf)
        return model

    if nudge:
        gravity.GravityModel.identify = classmethod(nudged)
    try:
        collect(root, demos_per_condition=1, seed=seed, jobs=1, progress=False)
    finally:
        gravity.GravityModel.identify = classmethod(identify)
    return load_dataset(root)


def test_rounding_is_told_from_another_dataset(quick_run, small, tmp_path):
    state = load_checkpoint(quick_run[1])
    assert ev.check_checkpoint_matches(state, load_dataset(small)) is None  # the same numbers
    # The same recipe, rounded one step differently: accepted, with one line that says so.
    rounded = _collect_rounded_differently(tmp_path / "rounded")
    assert rounded.digest != load_dataset(small).digest
    note = ev.check_checkpoint_matches(state, rounded, "the quick run")
    assert note is not None and note.startswith("note: ") and "\n" not in note
    assert "the quick run" in note and "last digits" in note and "std apart" in note
    # Another seed under the same dataset key (another operator, say): refused, naming the value.
    other = _collect_rounded_differently(tmp_path / "other", seed=1, nudge=False)
    other.manifest["dataset_key"] = state["dataset_key"]
    with pytest.raises(ValueError, match=r"std apart, more than rounding .* reproduce --retrain"):
        ev.check_checkpoint_matches(state, other)
    # A checkpoint whose statistics were edited, on the very numbers it records: refused.
    normalizer = {k: list(v) for k, v in state["normalizer"].items()}
    normalizer["action_std"][0] *= 1.0 + 1e-4
    with pytest.raises(ValueError, match="the checkpoint was altered"):
        ev.check_checkpoint_matches({**state, "normalizer": normalizer}, load_dataset(small))


def test_a_short_evaluation_of_a_quick_checkpoint(quick_run, small):
    settings = ev.EvaluationSettings(seeds=1, time_limit=1.0)
    out = ev.evaluate_policy(quick_run[1], small, settings)
    assert out["n"] == 9 and len(out["rows"]) == 9
    assert {(r["y_temp"], r["y_phys"]) for r in out["rows"]} == {
        (a, b) for a in LEVELS for b in LEVELS
    }
    assert 0.0 <= out["tsr"] <= 1.0 and out["successes"] <= out["three_strokes"] <= 9
    assert max(r["simulated_s"] for r in out["rows"]) <= 1.0 + 1e-9
    assert set(out["axes"]) == {"temporal", "physical"}
    assert out["dataset_key"] == load_dataset(small).manifest["dataset_key"]
    assert out["reference"]["physical"]["a"] == pytest.approx(
        ev.dataset_reference(load_dataset(small))["physical"].slope
    )


def test_evaluate_cli_writes_metrics_and_refuses_a_stale_reference(
    quick_run, small, tmp_path, capsys
):
    out = tmp_path / "eval"
    rc = main(
        [
            "evaluate",
            "--checkpoint",
            str(quick_run[1]),
            "--dataset",
            str(small),
            "--seeds",
            "1",
            "--time-limit",
            "0.5",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text(), parse_constant=pytest.fail)
    assert metrics["n"] == 9 and (out / "adherence.png").stat().st_size > 10_000
    assert len(metrics["unseen"]["rows"]) == 12  # 0.25 and 0.75 on each axis x the other's levels
    assert set(metrics["response"]) == {"temporal", "physical"}
    assert (out / "response.png").stat().st_size > 10_000
    copy = tmp_path / "demos"
    shutil.copytree(small, copy)
    data = json.loads((copy / "reference.json").read_text())
    data["lines"]["physical"]["b"] = 0.5
    (copy / "reference.json").write_text(json.dumps(data))
    rc = main(
        [
            "evaluate",
            "--checkpoint",
            str(quick_run[1]),
            "--dataset",
            str(copy),
            "--seeds",
            "1",
            "--out",
            str(tmp_path / "bad"),
            "--no-progress",
        ]
    )
    assert rc == 2
    assert "physical reference b" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_zu_mismatch_is_zero_without_zu_and_measured_with_it(quick_run, small, tmp_path):
    from bimode_edu.learning.mismatch import zu_mismatch
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.train import train

    without = zu_mismatch(quick_run[1], small, samples=256)
    assert not without["uses_zu"] and without["shift"] == 0.0
    config = PolicyConfig.named("baseline", "quick", steps=20)
    with_zu = zu_mismatch(train(config, small, tmp_path / "b", progress=False), small, samples=256)
    assert with_zu["uses_zu"] and with_zu["shift"] > 0.0
    for key in ("l1_training", "l1_zu_zero", "l1_inference", "zu_sigma"):
        assert np.isfinite(with_zu[key]) and with_zu[key] > 0, key


def test_the_unseen_study_reads_its_trained_rows_from_the_cached_evaluation(
    quick_run, small, tmp_path, monkeypatch
):
    """Without ``trained_rows``, ensure_unseen takes the rows of the checkpoint's own (cached)
    evaluation, so that reproduce can queue it in the same pool: the same study either way."""
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    settings = ev.EvaluationSettings(seeds=1, time_limit=1.0, batch="all")
    grid = ev.ensure_evaluation(quick_run[1], small, settings)
    assert ev.evaluation_path(quick_run[1], small, settings, "grid").is_file()
    alone = ev.unseen_levels(quick_run[1], small, grid["rows"], settings)
    cached = ev.ensure_unseen(quick_run[1], small, settings=settings)
    for part in ("trained", "rows", "axes"):  # NaN where nothing was measured: compare as text
        assert json.dumps(cached[part], sort_keys=True) == json.dumps(alone[part], sort_keys=True)
