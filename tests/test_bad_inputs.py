"""Every bad dataset or policy is refused before any work, in one line naming the file, the key or
episode, the value and what was expected: the LeRobot reader (the cases found by trying it as a
new user would, and property-based ones), a policy's contents on every load path, a training that
fails on its data, and the export's disk space, leftovers and bytes."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from bimode_edu.cli import main
from bimode_edu.data.dataset import load_dataset
from bimode_edu.learning.policy import (
    CONFIG_FILE,
    INDEX_FILE,
    WEIGHTS_FILE,
    TrainedPolicy,
    load_checkpoint,
    load_policy,
    publish,
    read_published,
)

FIXTURE = Path(__file__).parent / "fixtures" / "lerobot-v3"
DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"


def _copy(tmp_path: Path, name: str = "copy") -> Path:
    root = tmp_path / name
    shutil.copytree(FIXTURE, root)
    return root


def _info(root: Path, edit) -> Path:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    edit(info)
    path.write_text(json.dumps(info))
    return path


def _table(path: Path, edit) -> None:
    pq.write_table(edit(pq.read_table(path)), path)


def _column(table: pa.Table, name: str, values) -> pa.Table:
    i = table.column_names.index(name)
    return table.set_column(i, table.schema.field(i), pa.array(values, table.schema.field(i).type))


def _refused(root: Path, tmp_path: Path, capsys, *message: str) -> str:
    """``bimode-edu train --preset quick`` on ``root``: exit 2, one line naming what, no output."""
    out = tmp_path / "out"
    code = main(
        ["train", "--preset", "quick", "--dataset", str(root), "--out", str(out), "--no-progress"]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and "Traceback" not in err[0], err
    for part in message:
        assert part in err[0], err[0]
    assert not (out / "checkpoint.pt").exists()  # refused before a single step
    return err[0]


# --------------------------------------------------------------------------------------------
# The cases found by trying it as a new user would
# --------------------------------------------------------------------------------------------
def test_features_as_a_list_is_refused_naming_the_key(tmp_path, capsys):
    root = _copy(tmp_path)
    _info(root, lambda i: i.update(features=list(i["features"])))
    _refused(root, tmp_path, capsys, "info.json: features is a list; expected an object")


def test_a_path_template_with_an_unknown_field_is_refused(tmp_path, capsys):
    root = _copy(tmp_path)
    _info(
        root, lambda i: i.update(data_path="data/chunk-{chunk:03d}/file-{file_index:03d}.parquet")
    )
    _refused(root, tmp_path, capsys, "info.json: data_path", "has the field {chunk:03d}")


def test_an_empty_episode_is_refused(tmp_path, capsys):
    root = _copy(tmp_path)
    _table(root / DATA, lambda t: t.filter(pc.equal(t.column("episode_index"), 0)))
    _table(root / EPISODES, lambda t: _column(t, "length", [20, 0]))
    _refused(root, tmp_path, capsys, f"{root / EPISODES}: episode 1 has length 0")


def test_directives_outside_0_1_are_refused_before_training(tmp_path, capsys):
    root = _copy(tmp_path)
    _table(
        root / DATA,
        lambda t: _column(t, "observation.directives", [[5.0, -1.0]] * t.num_rows),
    )
    _refused(root, tmp_path, capsys, f"{root / DATA}: episode 0: y_temp = 5.0", "in [0, 1]")


def test_an_episode_listed_twice_is_refused(tmp_path, capsys):
    root = _copy(tmp_path)
    _table(root / EPISODES, lambda t: _column(t, "episode_index", [0, 0]))
    _refused(root, tmp_path, capsys, "episode 0 is listed twice in meta/episodes")


def test_fps_that_the_timestamps_contradict_is_refused(tmp_path, capsys):
    root = _copy(tmp_path)
    _info(root, lambda i: i.update(fps=1000))
    line = _refused(root, tmp_path, capsys, f"{root / DATA}: episode 0's timestamp at frame")
    assert "fps 1000 in meta/info.json" in line and "0.01 s per frame" in line


def test_a_count_that_is_not_a_number_is_refused_naming_the_key(tmp_path, capsys):
    root = _copy(tmp_path)
    _info(root, lambda i: i.update(total_episodes="two"))
    _refused(root, tmp_path, capsys, "info.json: total_episodes = 'two'; expected a whole number")


def test_a_duplicated_frame_index_is_refused_saying_so(tmp_path, capsys):
    root = _copy(tmp_path)
    frames = list(range(20)) * 2
    frames[5] = 4  # episode 0 has frame 4 twice, and no frame 5
    _table(root / DATA, lambda t: _column(t, "frame_index", frames))
    _refused(root, tmp_path, capsys, "episode 0's frame_index 4 appears 2 times")


# --------------------------------------------------------------------------------------------
# Property-based: whatever is wrong, a dataset that trains or one ValueError naming the file
# --------------------------------------------------------------------------------------------
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 3000)
    | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)
#: The keys a v3.0 reader needs, and some it does not (a change there must still read and train).
INFO_KEYS = ["fps", "features", "data_path", "total_episodes", "total_frames", "codebase_version"]
INFO_KEYS += ["robot_type", "splits", "chunks_size", "video_path", "notes"]


def _train_briefly(root: Path, tmp: Path) -> None:
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.train import train

    config = PolicyConfig.named("bimode", "quick", steps=2)
    train(config, root, tmp / "run", seed=0, progress=False)


def _reads_or_refuses(root: Path, tmp: Path) -> None:
    """The contract: load_dataset returns a dataset that then trains, or raises one ValueError
    naming a file of ``root`` (or ``root``) in one line, and never another exception."""
    try:
        demos = load_dataset(root)
    except ValueError as err:
        text = str(err)
        assert "\n" not in text, text
        assert str(root) in text, text
        event("refused")
        return
    assert len(demos) >= 1
    _train_briefly(root, tmp)
    event("read, then trained")


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(key=st.sampled_from(INFO_KEYS), value=JSON, drop=st.booleans())
def test_any_info_json_is_read_or_refused_in_one_line(tmp_path_factory, key, value, drop):
    tmp = tmp_path_factory.mktemp("info")
    root = _copy(tmp)
    _info(root, lambda i: i.pop(key, None) if drop else i.update({key: value}))
    _reads_or_refuses(root, tmp)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    column=st.sampled_from(["episode_index", "frame_index", "timestamp", "observation.directives"]),
    rows=st.lists(st.integers(0, 39), min_size=0, max_size=6) | st.just([]),
    value=st.one_of(st.integers(-2, 45), st.floats(-1.0, 3.0), st.just(float("nan"))),
    keep=st.integers(0, 40) | st.just(40),
    lengths=st.tuples(st.integers(-1, 25), st.integers(-1, 25)) | st.none(),
)
def test_any_episode_table_is_read_or_refused_in_one_line(
    tmp_path_factory, column, rows, value, keep, lengths
):
    tmp = tmp_path_factory.mktemp("table")
    root = _copy(tmp)

    def edit(t: pa.Table) -> pa.Table:
        values = t.column(column).to_pylist()
        for r in rows:
            if column == "observation.directives":
                values[r] = [value, values[r][1]]
            elif column == "timestamp":
                values[r] = float(value)
            else:
                values[r] = int(value) if not isinstance(value, float) or np.isfinite(value) else 0
        return _column(t, column, values).slice(0, keep)

    _table(root / DATA, edit)
    if lengths is not None:
        _table(root / EPISODES, lambda t: _column(t, "length", list(lengths)))
    _reads_or_refuses(root, tmp)


# --------------------------------------------------------------------------------------------
# A policy's contents, on every load path
# --------------------------------------------------------------------------------------------
@pytest.fixture()
def published(quick_run, tmp_path):
    _, path = quick_run
    publish({"bimode-quick-test": path}, tmp_path / "policies")
    return tmp_path / "policies" / "bimode-quick-test", path


def _rehash(folder: Path) -> None:
    """Make the index agree with the files again (as an attacker or a careless edit would)."""
    index_path = folder.parent / INDEX_FILE
    index = json.loads(index_path.read_text())
    for f in (WEIGHTS_FILE, CONFIG_FILE):
        index["policies"][folder.name]["sha256"][f] = hashlib.sha256(
            (folder / f).read_bytes()
        ).hexdigest()
    index_path.write_text(json.dumps(index))


def test_one_nan_in_a_published_command_is_refused_on_every_path(published):
    folder, _ = published
    path = folder / CONFIG_FILE
    config = json.loads(path.read_text())
    assert config["checkpoint"]["command_counts"][0][0] > 0  # level 0 had demonstrations
    config["checkpoint"]["latent_commands"][0][0] = float("nan")
    path.write_text(json.dumps(config))
    _rehash(folder)
    for load in (read_published, load_checkpoint, load_policy, TrainedPolicy):
        with pytest.raises(ValueError, match=rf"{path}: latent_commands\[0\]\[0\] = nan") as err:
            load(folder)
        assert "\n" not in str(err.value)


def test_one_nan_in_a_checkpoint_command_is_refused(quick_run, tmp_path):
    _, path = quick_run
    state = torch.load(path, weights_only=True)
    state["latent_commands"][1, 2] = float("nan")
    bad = tmp_path / "checkpoint.pt"
    torch.save(state, bad)
    with pytest.raises(ValueError, match=rf"{bad}: latent_commands\[1\]\[2\] = nan"):
        TrainedPolicy(bad)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("normalizer", {"state_std": [0.0] * 15}, r"normalizer\.state_std\[0\] = 0; expected > 0"),
        ("normalizer", {"action_mean": [1.0] * 14}, "normalizer.action_mean is shape"),
        ("levels", [0.0, 1.0, 0.5], "levels .* expected increasing"),
    ],
)
def test_impossible_statistics_are_refused_naming_the_field(
    quick_run, tmp_path, field, value, message
):
    _, path = quick_run
    state = torch.load(path, weights_only=True)
    state[field] = {**state[field], **value} if isinstance(value, dict) else value
    bad = tmp_path / "checkpoint.pt"
    torch.save(state, bad)
    with pytest.raises(ValueError, match=f"{bad}: {message}"):
        load_checkpoint(bad)


def test_safetensors_that_do_not_parse_or_lack_a_tensor_are_refused_naming_the_file(published):
    folder, _ = published
    weights = folder / WEIGHTS_FILE
    original = weights.read_bytes()
    weights.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not a header}" + original[40:])
    _rehash(folder)
    with pytest.raises(ValueError, match=f"{weights}: cannot be read as safetensors"):
        read_published(folder)
    from safetensors.torch import load

    from bimode_edu.learning.policy import safetensors_bytes

    tensors = load(original)
    tensors.pop(next(iter(tensors)))
    weights.write_bytes(safetensors_bytes(tensors, {"format": "x", "name": folder.name}))
    _rehash(folder)
    with pytest.raises(ValueError, match=f"{folder}.*do not fit its stored configuration"):
        TrainedPolicy(folder)


def test_an_unsafe_checkpoint_is_refused_without_advice_to_load_it_anyway(tmp_path, capfd):
    payload = tmp_path / "checkpoint.pt"
    code = (
        "import os, torch\n"
        "class P:\n    def __reduce__(self): return (os.system, ('echo PWNED',))\n"
        f"torch.save({{'format': 'bimode-edu-policy/4', 'x': P()}}, {str(payload)!r})\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    with pytest.raises(ValueError) as err:
        load_checkpoint(payload)
    text = str(err.value)
    assert text.startswith(f"{payload}: holds Python objects beyond tensors") and "\n" not in text
    assert "weights_only=False" not in text and "weights_only` set to `False" not in text
    assert "system" in text  # what it tried to run is named
    captured = capfd.readouterr()
    assert "PWNED" not in captured.out and "Warning" not in captured.err


# --------------------------------------------------------------------------------------------
# A failed training leaves no trap
# --------------------------------------------------------------------------------------------
def test_a_refused_dataset_leaves_the_output_free_and_a_stopped_run_says_how_to_go_on(
    quick_run, small, tmp_path, capsys
):
    root = _copy(tmp_path)
    _table(root / DATA, lambda t: _column(t, "observation.directives", [[5.0, -1.0]] * t.num_rows))
    _refused(root, tmp_path, capsys, "y_temp = 5.0")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    # The same --out trains at once on a good dataset: nothing was left in the way.
    argv = ["train", "--preset", "quick", "--steps", "4", "--dataset", str(FIXTURE)]
    assert main([*argv, "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    # A run stopped half-way: the next plain run says exactly how to go on.
    from bimode_edu.learning.train import train

    config, _ = quick_run
    stopped = tmp_path / "stopped"
    train(config, small, stopped, seed=0, progress=False, checkpoint_every=10, stop_after=10)
    with pytest.raises(ValueError, match=r"a run stopped at step 10 of 40.*--resume.*delete it"):
        train(config, small, stopped, seed=0, progress=False)


# --------------------------------------------------------------------------------------------
# Export like collect: free space first, no leftovers, the same bytes for the same tensors
# --------------------------------------------------------------------------------------------
def test_the_export_checks_free_space_first_and_names_the_folder(small, tmp_path, monkeypatch):
    from bimode_edu.runtime import files

    monkeypatch.setattr(files, "_free_bytes", lambda path: 1000)
    out = tmp_path / "wipe"
    code = main(["export-lerobot", "--dataset", str(small), "--out", str(out), "--no-progress"])
    assert code == 2 and not out.exists()
    assert not list(tmp_path.glob(".wipe.*"))


def test_the_export_names_the_folder_when_the_disk_fills(small, tmp_path, monkeypatch, capsys):
    import errno

    from bimode_edu.data import lerobot

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(lerobot.pq, "write_table", full)
    out = tmp_path / "wipe"
    code = main(["export-lerobot", "--dataset", str(small), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and str(out) in err and "disk filled up" in err, err
    assert not out.exists() and not list(tmp_path.glob(".wipe.*"))


def test_a_killed_exports_leftover_is_removed_by_the_next(small, tmp_path, capsys):
    stale = tmp_path / ".wipe.abc123.tmp"
    (stale / "data").mkdir(parents=True)
    (stale / "data" / "part.parquet").write_bytes(b"half")
    out = tmp_path / "wipe"
    assert (
        main(["export-lerobot", "--dataset", str(small), "--out", str(out), "--no-progress"]) == 0
    )
    assert not stale.exists() and (out / "meta" / "info.json").is_file()
    assert f"removed {stale}" in capsys.readouterr().err


def test_publishing_writes_the_same_bytes_for_the_same_tensors(quick_run, tmp_path):
    _, path = quick_run
    digests = set()
    for run in range(2):  # two processes: safetensors' header order differs between them
        out = tmp_path / f"p{run}"
        code = (
            "from bimode_edu.learning.policy import publish\n"
            f"publish({{'bimode-quick-test': {str(path)!r}}}, {str(out)!r})\n"
        )
        subprocess.run([sys.executable, "-c", code], check=True, env={**os.environ})
        digests.add(
            hashlib.sha256((out / "bimode-quick-test" / WEIGHTS_FILE).read_bytes()).hexdigest()
        )
    assert len(digests) == 1
    np.testing.assert_array_equal(
        read_published(tmp_path / "p0" / "bimode-quick-test")["latent_commands"],
        load_checkpoint(path)["latent_commands"],
    )


def test_a_nan_command_in_a_checkpoint_without_command_counts_is_refused(quick_run, tmp_path):
    """Without ``command_counts`` nothing says a level had no training demonstrations, so every
    command must be a number (a hand-made checkpoint once passed with one NaN)."""
    _, path = quick_run
    state = torch.load(path, weights_only=True)
    del state["command_counts"]
    state["latent_commands"][0, 2] = float("nan")
    bad = tmp_path / "checkpoint.pt"
    torch.save(state, bad)
    with pytest.raises(ValueError) as err:
        TrainedPolicy(bad)
    assert str(err.value) == (
        f"{bad}: latent_commands[0][2] = nan, the command of level 1, is not a number, and no "
        "command_counts say that no training demonstration had that level; expected a finite "
        "command per axis and level"
    )
