"""Training: a run finishes with latent commands, resuming equals not stopping, checkpoints load
safely and refuse what does not fit."""

from __future__ import annotations

import pytest
import torch

from bimode_edu.learning.policy import load_checkpoint, load_policy
from bimode_edu.learning.train import train


def test_a_run_ends_with_latent_commands_and_a_loss_log(quick_run):
    config, path = quick_run
    model, normalizer, state = load_policy(path, expect="bimode")
    assert (
        state["latent_commands"].shape == (2, 3) and torch.isfinite(state["latent_commands"]).all()
    )
    acc = state["latent_accuracy"]
    assert len(acc["per_sample"]) == len(acc["per_demonstration"]) == 2
    assert all(0.0 <= a <= 1.0 for a in acc["per_sample"] + acc["per_demonstration"])
    assert state["step"] == config.steps and state["log"][-1]["step"] == config.steps
    assert {"train_loss", "train_rec", "train_kl", "train_modi"} <= set(state["log"][-1])
    assert state["dataset_key"] and state["seed"] == 0
    assert normalizer.state_std.shape == (15,)
    assert not model.training
    assert (path.parent / "losses.json").is_file()


def test_resuming_a_stopped_run_gives_the_same_weights(quick_run, small, tmp_path):
    config, path = quick_run
    out = tmp_path / "stopped"
    train(config, small, out, seed=0, progress=False, checkpoint_every=10, stop_after=20)
    assert load_checkpoint(out / "checkpoint.pt")["step"] == 20
    with pytest.raises(ValueError, match=r"exists \(a run stopped at step .* --resume"):
        train(config, small, out, seed=0, progress=False)
    train(config, small, out, seed=0, progress=False, checkpoint_every=10, resume=True)
    a = load_checkpoint(path)["model"]
    b = load_checkpoint(out / "checkpoint.pt")["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="cannot resume, it was trained with seed 0, not 1"):
        train(config, small, out, seed=1, progress=False, resume=True)


def test_checkpoints_refuse_what_does_not_fit(quick_run, tmp_path):
    _, path = quick_run
    with pytest.raises(ValueError, match="holds configuration 'bimode', expected 'baseline'"):
        load_policy(path, expect="baseline")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match=r"truncated\.pt: cannot be read as a checkpoint"):
        load_policy(truncated)
    state = load_checkpoint(path)
    state["config"]["state_dim"] = 21  # another robot
    other = tmp_path / "other_robot.pt"
    torch.save(state, other)
    with pytest.raises(ValueError, match="state/action sizes 21/15"):
        load_policy(other)
    with pytest.raises(ValueError, match="no such checkpoint"):
        load_policy(tmp_path / "missing.pt")


def test_devices_are_checked_and_recorded(quick_run, small, tmp_path):
    from bimode_edu.learning.train import policy_dir, resolve_device

    config, path = quick_run
    assert load_checkpoint(path)["device"] == "cpu"
    with pytest.raises(ValueError, match=r"device = 'tpu': expected a torch device"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"device = 'cuda': this machine has cpu"):
            train(config, small, tmp_path / "gpu", device="cuda", progress=False)
        assert not (tmp_path / "gpu").exists()
    # A CPU run keeps its cache key; an accelerator's run gets its own folder.
    assert policy_dir(config, 0, small) == policy_dir(config, 0, small, "cpu")
    assert policy_dir(config, 0, small, "cuda") != policy_dir(config, 0, small)
    # A run stopped on one device is not resumed on another.
    out = tmp_path / "stopped"
    train(config, small, out, seed=0, progress=False, checkpoint_every=10, stop_after=10)
    state = load_checkpoint(out / "checkpoint.pt")
    state["device"] = "cuda"
    torch.save(state, out / "checkpoint.pt")
    with pytest.raises(ValueError, match="was trained on cuda, not cpu"):
        train(config, small, out, seed=0, progress=False, resume=True)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_a_gpu_run_loads_on_the_cpu(quick_run, small, tmp_path):
    config, _ = quick_run
    path = train(config, small, tmp_path / "gpu", seed=0, progress=False, device="cuda")
    model, _, state = load_policy(path)
    assert state["device"] == "cuda" and next(model.parameters()).device.type == "cpu"
    assert torch.isfinite(state["latent_commands"]).all()


def test_every_quick_training_writes_a_checkpoint_its_reader_accepts(small, tmp_path):
    """The quick preset's seed-2 Baseline (the run ``reproduce --preset quick --seeds 3`` died on):
    too small to order its pace, it keeps the linear latent for that axis and says so; what it
    writes loads."""
    import numpy as np

    from bimode_edu.learning.model import PolicyConfig

    config = PolicyConfig.named("baseline", "quick")
    path = train(config, small, tmp_path / "run", seed=2, progress=False)
    _, _, state = load_policy(path)
    for axis in ("temporal", "physical"):
        assert (np.diff(state["directive_map"][axis]) >= 0).all(), axis
    assert "not all forward" in state["directive_map"]["note"]["temporal"]


def test_a_checkpoint_its_reader_would_refuse_is_not_written(quick_run, tmp_path):
    """One check for the writer and every reader: a finished state whose directive map goes down
    is refused before it reaches the disk, and the file there stays as it was."""
    from bimode_edu.learning.policy import _save

    _, path = quick_run
    state = load_checkpoint(path)
    state["directive_map"] = {**state["directive_map"], "temporal": [0.0] * 16 + [-1.0]}
    target = tmp_path / "checkpoint.pt"
    target.write_bytes(b"the earlier checkpoint")
    with pytest.raises(ValueError) as caught:
        _save(target, state)
    assert str(caught.value) == (
        f"{target}: directive_map.temporal goes down, from 0 to -1 at directive 1; expected a "
        "map that never decreases (so it was not written, and the file there is as it was: "
        "this is no usable policy)"
    )
    assert target.read_bytes() == b"the earlier checkpoint"
