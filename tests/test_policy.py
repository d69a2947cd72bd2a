"""Published policies: written, checked against their index, refused when altered or when they
do not match what is asked for, used by ensure_policy in place of a training, and the committed
run's policies load and reproduce their own teacher-forced checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from bimode_edu.learning import policy as policy_module
from bimode_edu.learning.policy import (
    CONFIG_FILE,
    INDEX_FILE,
    WEIGHTS_FILE,
    TrainedPolicy,
    install_published,
    load_checkpoint,
    publish,
    read_published,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def published(quick_run, tmp_path):
    """The quick run published into tmp_path/policies/NAME: (folder, checkpoint path)."""
    _, path = quick_run
    publish({"bimode-quick-test": path}, tmp_path / "policies")
    return tmp_path / "policies" / "bimode-quick-test", path


def test_a_published_policy_is_the_checkpoint_without_its_training_state(published):
    folder, path = published
    original, state = load_checkpoint(path), read_published(folder)
    assert sorted(p.name for p in folder.iterdir()) == [CONFIG_FILE, WEIGHTS_FILE]
    assert state["model"].keys() == original["model"].keys()
    assert all(torch.equal(state["model"][k], v) for k, v in original["model"].items())
    assert torch.equal(state["latent_commands"], original["latent_commands"])
    assert "optimizer" not in state and state["teacher_forced"] == original["teacher_forced"]
    index = json.loads((folder.parent / INDEX_FILE).read_text())
    assert index["policies"]["bimode-quick-test"]["seed"] == original["seed"]
    # A size budget: weights only, no optimiser state (the checkpoint holds both).
    assert (folder / WEIGHTS_FILE).stat().st_size < 0.5 * path.stat().st_size


def test_an_installed_published_policy_predicts_what_the_trained_one_does(published, monkeypatch):
    folder, path = published
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(folder.parent.parent / "cache"))
    monkeypatch.setattr(policy_module, "published_dirs", lambda preset: [folder.parent])
    installed = install_published(folder.name, "quick")
    assert installed is not None and installed.parent.parent.name == "published"
    assert install_published("bimode-quick-unknown", "quick") is None
    a, b = TrainedPolicy(path), TrainedPolicy(installed)
    state = np.array(a.normalizer.state_mean)[None]  # (1, 15)
    z = a.latent(0.25, 0.75)[None]  # (1, S)
    np.testing.assert_array_equal(a.predict(state, z), b.predict(state, z))
    np.testing.assert_array_equal(a.latent(0.3, 0.6), b.latent(0.3, 0.6))  # the directive map


@pytest.mark.parametrize("file", [WEIGHTS_FILE, CONFIG_FILE])
def test_an_altered_file_is_refused_naming_it(published, file):
    folder, _ = published
    path = folder / file
    data = bytearray(path.read_bytes())
    data[-2] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=f"{path}: its SHA-256 does not match") as err:
        read_published(folder)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("key", ["dataset_key", "seed", "config"])
def test_a_policy_that_does_not_match_what_is_asked_for_is_refused(published, key):
    folder, path = published
    original = load_checkpoint(path)
    expect = {k: original[k] for k in ("config", "seed", "dataset_key")}
    read_published(folder, expect)  # the matching one loads
    other = {"dataset_key": "0" * 16, "seed": 7, "config": {**expect["config"], "chunk": 3}}
    expect[key] = other[key]
    with pytest.raises(ValueError, match=f"{folder / CONFIG_FILE}: its {key} ") as err:
        read_published(folder, expect)
    assert "\n" not in str(err.value) and "retrain" in str(err.value)


def test_ensure_policy_uses_a_published_policy_and_retrain_gets_the_same_weights(
    tmp_path, monkeypatch
):
    """A 20-step quick training, published under its cache name, stands in for the training once
    the cache has lost it; ``retrain=True`` trains again, to the very same weights."""
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.train import ensure_policy

    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    root = tmp_path / "shipped"
    monkeypatch.setattr(policy_module, "published_dirs", lambda preset: [root])
    config = PolicyConfig.named("bimode", "quick", steps=20)
    trained = ensure_policy(config, demos_per_condition=1, progress=False)
    publish({trained.parent.name: trained}, root)
    weights = load_checkpoint(trained)["model"]
    trained.unlink()
    used = ensure_policy(config, demos_per_condition=1, progress=False)
    assert used.parent.parent.name == "published" and not trained.exists()
    assert all(torch.equal(load_checkpoint(used)["model"][k], v) for k, v in weights.items())
    again = ensure_policy(config, demos_per_condition=1, progress=False, retrain=True)
    assert again == trained
    assert all(torch.equal(load_checkpoint(again)["model"][k], v) for k, v in weights.items())


def _committed() -> Path:
    return ROOT / "book" / "results" / "cpu" / "policies"


@pytest.mark.skipif(not (_committed() / INDEX_FILE).is_file(), reason="no committed policies")
def test_every_committed_policy_loads_matches_its_hash_and_its_teacher_forced_chunks():
    """The committed run's published policies: each file's SHA-256 is the one provenance.json
    records, and each reproduces its own teacher-forced chunk ratio on its held-out
    demonstrations (the cpu dataset, collected here if not cached: about a minute). Per policy
    the fast level's: its held-out episodes are a group of their own in the stored report, and
    the shortest (a fifth of the samples of all three levels)."""
    from bimode_edu.data.collect import ensure_dataset
    from bimode_edu.data.dataset import load_dataset
    from bimode_edu.learning.fidelity import chunk_fidelity

    index = json.loads((_committed() / INDEX_FILE).read_text())["policies"]
    provenance = json.loads((_committed().parent / "provenance.json").read_text())
    assert provenance["published_policies"] == index and len(index) == 12
    demos = load_dataset(ensure_dataset(5, progress=False))
    for name, entry in index.items():
        assert entry["dataset_key"] == demos.manifest["dataset_key"], name
        p = TrainedPolicy(_committed() / name)  # checked against the index
        state = p.checkpoint
        stored = state["teacher_forced"]["chunk_fidelity"]["by_speed"]
        fast = [i for i in state["teacher_forced"]["episodes"] if demos.episodes[i].y_temp == 1.0]
        assert fast, name
        again = chunk_fidelity(p, demos, fast)["by_speed"]
        level = next(k for k in stored if float(k) == 1.0)
        for key in ("ratio_0.1s", "ratio_0.5s"):
            assert again[level][key] == pytest.approx(stored[level][key], abs=1e-3), (name, key)


def _grid_record() -> dict:
    """A published evaluation as the committed run holds it (the writer checks its shape)."""
    root = Path(__file__).resolve().parents[1] / "book" / "results" / "cpu" / "policies"
    return json.loads(sorted((root / "evaluations").glob("*-grid.json"))[0].read_text())


def test_a_published_evaluation_stands_in_for_its_policy_only(published, tmp_path, monkeypatch):
    """An evaluation published beside a policy is found for that policy (trained or installed:
    the key is the policy's digest), these settings and this dataset only; it is read without a
    rollout and not copied into the cache (which keeps what this machine measured), is not read
    when ``published=False``, and is refused naming the file once altered."""
    from bimode_edu.evaluation import protocol as evaluation
    from bimode_edu.learning.policy import EVALUATIONS_DIR, policy_digest

    folder, path = published
    monkeypatch.setenv("BIMODE_EDU_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(policy_module, "published_dirs", lambda preset: [folder.parent])
    installed = install_published(folder.name, "quick")
    assert policy_digest(installed) == policy_digest(path) == policy_digest(folder)
    dataset, settings = tmp_path / "datasets" / "0123456789abcdef", evaluation.EvaluationSettings()
    name = evaluation.evaluation_path(path, dataset, settings, "grid").name
    record = {**_grid_record(), "measured": "here"}
    publish({folder.name: path}, folder.parent, {name: record})

    def no_rollouts(*args, **kwargs):
        raise AssertionError("rolled out although a published evaluation matches")

    monkeypatch.setattr(evaluation, "evaluate_policy", no_rollouts)
    assert evaluation.ensure_evaluation(installed, dataset, settings) == record
    assert not evaluation.evaluation_path(installed, dataset, settings, "grid").exists()
    with pytest.raises(AssertionError, match="rolled out"):  # measure it, as reproduce does
        evaluation.ensure_evaluation(installed, dataset, settings, published=False)
    other = evaluation.EvaluationSettings(seeds=2)  # other settings: nothing published for them
    with pytest.raises(AssertionError, match="rolled out"):
        evaluation.ensure_evaluation(installed, dataset, other)
    shipped = folder.parent / EVALUATIONS_DIR / name
    shipped.write_text(shipped.read_text().replace("here", "elsewhere"))
    with pytest.raises(ValueError, match=f"{shipped}: its SHA-256 does not match") as err:
        evaluation.ensure_evaluation(installed, dataset, settings)
    assert "\n" not in str(err.value)
    publish({folder.name: path}, folder.parent)  # a republish without it removes it
    assert not shipped.exists()


def test_the_books_explorer_is_the_published_bimode_policys_grid():
    """results/cpu/explorer.html carries the published explorer record, whose key names the
    published Bi-MoDe seed 0 and the dataset, and whose rollouts at the trained levels agree with
    that policy's published evaluation (start pose 0; a rollout's batch moves its last bits)."""
    import re

    from bimode_edu.evaluation.protocol import EvaluationSettings, evaluation_path
    from bimode_edu.ui.explorer import GRID, explorer_key

    root = ROOT / "book" / "results" / "cpu"
    index = json.loads((root / "policies" / INDEX_FILE).read_text())
    name = next(n for n in index["evaluations"] if n.endswith("-explorer.json"))
    record = json.loads((root / "policies" / "evaluations" / name).read_text())
    page = (root / "explorer.html").read_text()
    embedded = json.loads(re.search(r"const D = (\{.*?\});\n", page, re.S).group(1))
    assert embedded == record
    assert sorted(record["points"]) == sorted(f"{a:g},{b:g}" for a in GRID for b in GRID)
    bimode = next(
        n for n, p in index["policies"].items() if p["configuration"] == "bimode" and p["seed"] == 0
    )
    folder = root / "policies" / bimode
    dataset = Path(index["policies"][bimode]["dataset_key"])
    settings = EvaluationSettings()
    assert name == f"{explorer_key(folder, dataset, settings)}-explorer.json"
    grid = evaluation_path(folder, dataset, settings, "grid").name
    rows = json.loads((root / "policies" / "evaluations" / grid).read_text())["rows"]
    for row in rows:
        if row["seed"] != 0:
            continue
        stored = record["points"][f"{row['y_temp']:g},{row['y_phys']:g}"]["features"]
        assert stored["strokes"] == row["strokes"]
        assert stored["temporal"] == pytest.approx(row["temporal"], abs=0.4)
        assert stored["physical"] == pytest.approx(row["physical"], abs=0.015)


def test_publishing_names_an_evaluations_checkpoint_by_its_cache_folder_and_keeps_a_name(tmp_path):
    """A measured evaluation records this machine's checkpoint path; published, it holds the
    cache folder's name only, and published again (the study republishes what it read) the
    name stays (it once became empty: ``Path(name).parent.name``)."""
    out = tmp_path / "policies"
    path = str(tmp_path / "cache" / "policies" / "bimode-cpu-0123456789abcdef" / "checkpoint.pt")
    publish({}, out, {"0123456789abcdef-grid.json": {**_grid_record(), "checkpoint": path}})
    written = out / "evaluations" / "0123456789abcdef-grid.json"
    assert json.loads(written.read_text())["checkpoint"] == "bimode-cpu-0123456789abcdef"
    publish({}, out, {"0123456789abcdef-grid.json": json.loads(written.read_text())})
    assert json.loads(written.read_text())["checkpoint"] == "bimode-cpu-0123456789abcdef"
