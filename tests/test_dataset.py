"""The demonstration dataset: collection (deterministic, resumable), checked loading, 100 Hz
resampling, normalisation and ACT samples."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from bimode_edu.data.collect import CollectPlan, collect
from bimode_edu.data.dataset import (
    ChunkDataset,
    DatasetError,
    Normalizer,
    at_policy_rate,
    downsample,
    load_dataset,
    period_mean,
)
from bimode_edu.data.storage import EpisodeFileError, read_episode


def _shas(root):
    return [e["sha256"] for e in json.loads((root / "manifest.json").read_text())["episodes"]]


def _copy(small, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(small, dst)
    return dst


def test_manifest_and_reference_describe_the_files(small):
    manifest = json.loads((small / "manifest.json").read_text())
    assert len(manifest["episodes"]) == 9
    assert {(e["y_temp"], e["y_phys"]) for e in manifest["episodes"]} == {
        (a, b) for a in (0.0, 0.5, 1.0) for b in (0.0, 0.5, 1.0)
    }
    assert manifest["bimode_edu"] and "git_commit" in manifest and manifest["config_hash"]
    assert len({e["seed"] for e in manifest["episodes"]}) == 9, "each trial has its own seed"
    reference = json.loads((small / "reference.json").read_text())
    assert len(reference["trials"]) == 9 and all(t["strokes"] == 3 for t in reference["trials"])
    temporal, physical = reference["lines"]["temporal"], reference["lines"]["physical"]
    assert temporal["a"] < 0 < physical["a"] and temporal["R"] > 0 and physical["R"] > 0


def test_same_seed_same_bytes_in_one_process_or_two(small, tmp_path):
    again = tmp_path / "again"
    collect(again, demos_per_condition=1, seed=0, jobs=1, progress=False)
    assert _shas(again) == _shas(small)
    a, b = read_episode(small / "episode_004.hdf5"), read_episode(again / "episode_004.hdf5")
    assert np.array_equal(a.follower, b.follower) and np.array_equal(a.leader, b.leader)


def test_different_collection_seeds_give_different_trials():
    seeds0 = [t["seed"] for t in CollectPlan(1, 0).trials()]
    seeds1 = [t["seed"] for t in CollectPlan(1, 1).trials()]
    assert not set(seeds0) & set(seeds1)
    assert CollectPlan(1, 0).key() != CollectPlan(1, 1).key() != CollectPlan(2, 0).key()


def test_a_killed_collection_resumes_without_redoing_finished_episodes(small, tmp_path):
    root = _copy(small, tmp_path)
    (root / "manifest.json").unlink()  # killed before the end
    (root / "episode_003.hdf5").unlink()  # a batch that never finished
    data = (root / "episode_007.hdf5").read_bytes()
    (root / "episode_007.hdf5").write_bytes(data[: len(data) // 2])  # a damaged file
    with pytest.raises(DatasetError, match="unfinished collection"):
        load_dataset(root)
    untouched = (root / "episode_000.hdf5").stat().st_mtime_ns
    collect(root, demos_per_condition=1, seed=0, jobs=1, progress=False)
    assert _shas(root) == _shas(small)
    assert (root / "episode_000.hdf5").stat().st_mtime_ns == untouched, "finished: not redone"
    with pytest.raises(ValueError, match="holds another dataset"):
        collect(root, demos_per_condition=2, seed=0, progress=False)


def test_loader_names_a_truncated_file(small, tmp_path):
    root = _copy(small, tmp_path)
    path = root / "episode_002.hdf5"
    path.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(DatasetError, match=r"episode_002\.hdf5"):
        load_dataset(root)
    with pytest.raises(EpisodeFileError, match=r"episode_002\.hdf5: cannot be read"):
        read_episode(path)


def test_loader_names_a_corrupt_file(small, tmp_path):
    root = _copy(small, tmp_path)
    path = root / "episode_005.hdf5"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=r"episode_005.hdf5: size or SHA-256 differs"):
        load_dataset(root)


def test_loader_refuses_a_manifest_that_does_not_match(small, tmp_path):
    root = _copy(small, tmp_path)
    shutil.copy(root / "episode_000.hdf5", root / "episode_099.hdf5")
    with pytest.raises(DatasetError, match=r"episode_099\.hdf5: episode file not in the manifest"):
        load_dataset(root)
    (root / "episode_099.hdf5").unlink()
    (root / "episode_008.hdf5").unlink()
    with pytest.raises(
        DatasetError, match=r"episode_008\.hdf5: listed in the manifest but missing"
    ):
        load_dataset(root)
    shutil.copy(small / "episode_008.hdf5", root / "episode_008.hdf5")
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["episodes"][1]["y_phys"] = 0.0  # a label that does not match the file
    (root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match=r"episode_001\.hdf5: labels or seed differ"):
        load_dataset(root)


def test_collect_rejects_bad_plans():
    with pytest.raises(ValueError, match="demos_per_condition = 0"):
        CollectPlan(0, 0)
    with pytest.raises(ValueError, match="seed = -2"):
        CollectPlan(5, -2)


def test_downsampling_keeps_the_motion_and_rejects_what_would_alias():
    t = np.arange(0.0, 4.0, 0.001)
    slow = np.sin(2 * np.pi * 2.0 * t)  # 2 Hz: wiping motion
    fast = np.sin(2 * np.pi * 300.0 * t + 0.3)  # 300 Hz: aliases onto DC at 100 Hz
    x = np.stack([slow, fast], axis=1)
    y = downsample(x, 10)
    assert y.shape == (400, 2)
    inner = slice(20, -20)  # away from the ends
    assert np.allclose(y[inner, 0], slow[::10][inner], atol=1e-3)
    assert np.abs(y[inner, 1]).max() < 0.005  # < -46 dB
    assert np.abs(fast[::10]).max() > 0.2, "naive decimation would keep it (as an alias)"


def test_the_policy_input_is_the_mean_of_the_last_control_period():
    x = np.arange(25, dtype=float)[:, None] * np.array([1.0, -2.0])  # (25, 2)
    y = period_mean(x, 10)
    assert y.shape == (3, 2)
    assert np.allclose(y[:, 0], [0.0, np.mean(np.arange(1, 11)), np.mean(np.arange(11, 21))])
    assert np.allclose(y[:, 1], -2 * y[:, 0])
    # Causal: changing the future leaves every earlier sample as it was.
    z = x.copy()
    z[21:] += 100.0
    assert np.array_equal(period_mean(z, 10)[:3], y)


def test_normaliser_floors_std_and_validates():
    states = [np.ones((10, 15)), np.ones((5, 15))]
    norm = Normalizer.fit(states, states)
    assert np.all(norm.state_std == 1e-2)
    back = Normalizer.from_dict(norm.to_dict())
    assert np.array_equal(back.action_mean, norm.action_mean)
    bad = norm.to_dict()
    bad["state_std"] = [1.0] * 14
    with pytest.raises(ValueError, match="state_std has shape"):
        Normalizer.from_dict(bad)


def test_chunk_dataset_yields_act_samples(small):
    demos = load_dataset(small)
    eps = [at_policy_rate(ep) for ep in demos.episodes]
    norm = Normalizer.fit([e[1] for e in eps], [e[2] for e in eps])
    k = 20
    ds = ChunkDataset(demos, [0, 4], chunk=k, normalizer=norm)
    _, follower, leader = eps[0]
    assert len(ds) == len(follower) + len(eps[4][1])
    item = ds[3]
    assert item["state"].shape == (15,) and item["actions"].shape == (k, 15)
    assert torch.allclose(item["state"], torch.tensor(norm.state(follower[3]), dtype=torch.float32))
    expected = torch.tensor(norm.action(leader[4 : 4 + k]), dtype=torch.float32)
    assert torch.allclose(item["actions"], expected) and not item["pad"].any()
    last = ds[len(follower) - 1]  # the episode's last step: everything ahead is padding
    assert last["pad"].all() and int(last["episode"]) == 0
    assert torch.allclose(
        last["labels"], torch.tensor(demos.episodes[0].labels, dtype=torch.float32)
    )
    batch = ds.batch(torch.tensor([3, len(follower) - 1, len(follower)]))
    assert batch["actions"].shape == (3, k, 15) and batch["episode"].tolist() == [0, 0, 1]


def test_split_is_by_episode_and_covers_every_condition(small):
    from bimode_edu.data.dataset import Demonstrations

    one = load_dataset(small)
    with pytest.raises(ValueError, match="only 1 episodes"):
        one.split(val_per_condition=1)
    three = Demonstrations(one.root, one.manifest, one.episodes * 3)  # 3 per condition
    train, val = three.split(val_per_condition=1, seed=0)
    assert len(val) == 9 and len(train) == 18 and not set(train) & set(val)
    assert {tuple(three.labels[i]) for i in val} == {tuple(x) for x in one.labels}
    assert three.split(1, seed=0) == (train, val) and three.split(1, seed=1) != (train, val)
