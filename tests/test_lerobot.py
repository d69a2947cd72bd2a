"""LeRobotDataset v3.0: the export has LeRobot's layout, schema and metadata (checked against a
folder LeRobot 0.4.4 wrote, tests/fixtures/lerobot-v3), its statistics are numpy's, the
importer reads LeRobot's own folder, export then import gives the same training samples, and bad
folders are refused in one line naming what is wrong."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from bimode_edu.cli import main
from bimode_edu.data import lerobot
from bimode_edu.data.dataset import (
    ChunkDataset,
    DatasetError,
    Normalizer,
    at_policy_rate,
    export_lerobot,
    load_dataset,
)

FIXTURE = Path(__file__).parent / "fixtures" / "lerobot-v3"
DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def exported(small, tmp_path_factory):
    """The 9-demonstration dataset exported at 100 Hz: its folder."""
    out = tmp_path_factory.mktemp("lerobot") / "wipe"
    export_lerobot(out, small)
    return out


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_the_export_has_the_layout_and_schema_lerobot_writes(exported):
    assert _files(exported) == [f for f in _files(FIXTURE) if f != "README.md"]
    theirs = json.loads((FIXTURE / "meta" / "info.json").read_text())
    ours = json.loads((exported / "meta" / "info.json").read_text())
    assert list(ours) == list(theirs)  # every key, in LeRobot's order
    assert ours["features"] == theirs["features"]  # dtype, shape and names of every feature
    for key in ("codebase_version", "chunks_size", "data_path", "video_path", "fps"):
        assert ours[key] == theirs[key], key
    for name in (DATA, EPISODES, "meta/tasks.parquet"):
        a, b = pq.read_schema(exported / name), pq.read_schema(FIXTURE / name)
        assert a.names == b.names, name
        assert [f.type for f in a] == [f.type for f in b], name
    # The data file carries the `datasets` feature types LeRobot's files carry.
    hf = json.loads(pq.read_schema(exported / DATA).metadata[b"huggingface"])
    fixture_hf = json.loads(pq.read_schema(FIXTURE / DATA).metadata[b"huggingface"])
    assert hf["info"]["features"] == fixture_hf["info"]["features"]
    theirs_stats = json.loads((FIXTURE / "meta" / "stats.json").read_text())
    ours_stats = json.loads((exported / "meta" / "stats.json").read_text())
    assert sorted(ours_stats) == sorted(theirs_stats)
    assert all(list(ours_stats[k]) == list(theirs_stats[k]) for k in ours_stats)


def test_info_matches_the_rows_and_the_episodes_cover_them_once(exported, small):
    info = json.loads((exported / "meta" / "info.json").read_text())
    data = pq.read_table(exported / DATA)
    episodes = pq.read_table(exported / EPISODES).to_pylist()
    assert info["total_frames"] == data.num_rows
    assert info["total_episodes"] == len(episodes) == len(load_dataset(small))
    assert info["splits"] == {"train": f"0:{len(episodes)}"}
    for name, feature in info["features"].items():  # shapes and dtypes match the columns
        column = data.schema.field(name).type
        width = getattr(column, "list_size", 1)
        assert [width] == feature["shape"], name
        value = column.value_type if width > 1 or hasattr(column, "list_size") else column
        assert {"float": "float32", "int64": "int64"}[str(value)] == feature["dtype"], name
    covered = np.zeros(data.num_rows, int)
    index = data.column("index").to_numpy()
    assert np.array_equal(index, np.arange(data.num_rows))
    for e in episodes:
        covered[e["dataset_from_index"] : e["dataset_to_index"]] += 1
        rows = data.slice(e["dataset_from_index"], e["length"])
        assert (rows.column("episode_index").to_numpy() == e["episode_index"]).all()
        assert np.array_equal(rows.column("frame_index").to_numpy(), np.arange(e["length"]))
        assert e["dataset_to_index"] - e["dataset_from_index"] == e["length"]
    assert (covered == 1).all()
    tasks = pq.read_table(exported / "meta" / "tasks.parquet").to_pylist()
    assert info["total_tasks"] == len(tasks) == 9
    texts = {t["__index_level_0__"]: t["task_index"] for t in tasks}
    for e in episodes:  # the task's text names the episode's directives
        (text,) = e["tasks"]
        rows = data.slice(e["dataset_from_index"], 1)
        y = rows.column("observation.directives").to_pylist()[0]
        assert text == lerobot.task_text(*y)
        assert rows.column("task_index").to_pylist()[0] == texts[text]


def test_the_statistics_are_numpys_on_the_stored_data(exported):
    data = pq.read_table(exported / DATA)
    stats = json.loads((exported / "meta" / "stats.json").read_text())
    state = np.asarray(data.column("observation.state").to_pylist(), dtype=np.float64)
    s = stats["observation.state"]
    np.testing.assert_allclose(s["mean"], state.mean(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s["std"], state.std(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(s["min"], state.min(0))
    np.testing.assert_array_equal(s["max"], state.max(0))
    np.testing.assert_allclose(s["q10"], np.quantile(state, 0.1, axis=0), rtol=1e-12)
    assert s["count"] == [len(state)]
    frames = data.column("frame_index").to_numpy()
    assert stats["frame_index"]["max"] == [int(frames.max())]
    # Per episode: the episodes file's stats/ columns over that episode's rows.
    first = pq.read_table(exported / EPISODES).to_pylist()[0]
    rows = np.asarray(data.slice(0, first["length"]).column("action").to_pylist(), dtype=np.float64)
    np.testing.assert_allclose(first["stats/action/mean"], rows.mean(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(first["stats/action/q99"], np.quantile(rows, 0.99, axis=0))
    assert first["stats/action/count"] == [first["length"]]


@pytest.mark.parametrize("rate", [100, 1000])
def test_export_then_import_gives_the_same_training_samples(small, tmp_path, rate):
    """Every ACT sample (state, action chunk, padding, labels) of the imported folder equals the
    original's to float32 storage precision, at the policy's rate or from the 1 kHz recording."""
    export_lerobot(tmp_path / "wipe", small, rate)
    original, imported = load_dataset(small), load_dataset(tmp_path / "wipe")
    assert imported.labels.tolist() == original.labels.tolist()
    assert imported.manifest["format"] == "lerobot-v3.0" and imported.manifest["fps"] == rate
    idx = list(range(len(original)))
    pairs = [at_policy_rate(e)[1:] for e in original.episodes]
    normalizer = Normalizer.fit([p[0] for p in pairs], [p[1] for p in pairs])
    a = ChunkDataset(original, idx, 20, normalizer)
    b = ChunkDataset(imported, idx, 20, normalizer)
    assert len(a) == len(b)
    x, y = a.batch(torch.arange(len(a))), b.batch(torch.arange(len(b)))
    # float32 storage: a relative 6e-8 of values of a few units, divided by stds >= 1e-2
    for key in ("state", "actions"):
        assert (x[key] - y[key]).abs().max() < 1e-4, key
    assert torch.equal(x["pad"], y["pad"]) and torch.equal(x["labels"], y["labels"])
    # The planned stroke boundaries are not in the format: detected from Joint1 instead.
    for e, f in zip(original.episodes, imported.episodes, strict=True):
        assert np.abs(e.stroke_times - f.stroke_times).max() < 0.5


def test_the_importer_reads_the_folder_lerobot_wrote():
    demos = load_dataset(FIXTURE)
    assert len(demos) == 2 and demos.labels.tolist() == [[0.0, 1.0], [0.5, 0.5]]
    assert demos.manifest["fps"] == 100 and demos.manifest["robot_type"] == lerobot.ROBOT_TYPE
    data = pq.read_table(FIXTURE / DATA)
    state = np.asarray(data.column("observation.state").to_pylist())
    np.testing.assert_array_equal(demos.episodes[0].follower, state[:20])
    assert demos.episodes[1].leader.shape == (20, 15)
    assert demos.episodes[0].rate_hz == 100.0 and demos.episodes[0].time[1] == 0.01


def test_train_runs_on_an_exported_folder(exported, tmp_path):
    out = tmp_path / "run"
    argv = ["train", "--dataset", str(exported), "--preset", "quick", "--steps", "10"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    assert state["dataset_key"] == load_dataset(exported).manifest["dataset_key"]


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "copy"
    shutil.copytree(FIXTURE, root)
    return root


def _edit_info(root: Path, edit) -> Path:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    edit(info)
    path.write_text(json.dumps(info))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda i: i.update(codebase_version="v2.1"), "codebase_version 'v2.1'; expected 'v3.0'"),
        (lambda i: i["features"].pop("observation.directives"), "'observation.directives' is"),
        (
            lambda i: i["features"]["action"].update(shape=[14]),
            "'action' is float32 of shape [14]; expected float32 of shape [15]",
        ),
        (lambda i: i.update(fps=30), "fps 30"),
        (lambda i: i.pop("data_path"), "key 'data_path' is missing"),
    ],
)
def test_a_folder_that_does_not_match_is_refused_naming_what(tmp_path, edit, message):
    path = _edit_info(_copy(tmp_path), edit)
    with pytest.raises(DatasetError, match=f"{path}: .*{message}".replace("[", r"\[")) as err:
        load_dataset(path.parent.parent)
    assert "\n" not in str(err.value)


def test_a_folder_without_info_or_with_a_short_episode_is_refused(tmp_path):
    empty = tmp_path / "empty"
    (empty / "meta").mkdir(parents=True)
    (empty / "meta" / "info.json").write_text("{not json")
    with pytest.raises(DatasetError, match=r"info\.json: not valid JSON"):
        load_dataset(empty)
    root = _copy(tmp_path)
    table = pq.read_table(root / DATA)
    pq.write_table(table.slice(0, 35), root / DATA)  # episode 1 loses 5 frames
    with pytest.raises(DatasetError, match=r"episode 1 has 15 frames there .*episodes says 20"):
        load_dataset(root)


def test_the_export_refuses_a_non_empty_folder_and_leaves_nothing_when_it_fails(small, tmp_path):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "keep.txt").write_text("mine")
    assert main(["export-lerobot", "--out", str(busy), "--dataset", str(small)]) == 2
    assert _files(busy) == ["keep.txt"]
    bad = lerobot.EpisodeFrames(np.full((5, 15), np.nan), np.zeros((5, 15)), (0.0, 0.0), "x")
    with pytest.raises(ValueError, match="episode 0: state holds NaN"):
        lerobot.write_lerobot(tmp_path / "new", [bad], 100)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["busy"]  # no half-written folder
    with pytest.raises(ValueError, match="rate = 30"):
        export_lerobot(tmp_path / "new", small, 30)


def test_the_command_exports_and_says_what_it_wrote(small, tmp_path, capsys):
    out = tmp_path / "wipe"
    assert (
        main(["export-lerobot", "--out", str(out), "--dataset", str(small), "--rate", "1000"]) == 0
    )
    line = capsys.readouterr().out
    assert "9 episodes" in line and "at 1000 Hz" in line and str(out) in line
    assert json.loads((out / "meta" / "info.json").read_text())["fps"] == 1000


# ------------------------------------------------- a folder naming files outside itself (#43)
OUTSIDE = (
    "leads outside the dataset folder; expected a relative path inside it (a dataset names no "
    "file outside itself)"
)
TEMPLATE = "chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"


def _outside_copy(tmp_path: Path) -> tuple[Path, Path]:
    """The fixture copied to tmp_path/copy, its data file moved to tmp_path/outside/ (where a
    data_path leading out of the folder finds it); (root, outside)."""
    root = _copy(tmp_path)
    outside = tmp_path / "outside" / DATA.removeprefix("data/")
    outside.parent.mkdir(parents=True)
    shutil.move(root / DATA, outside)
    return root, tmp_path / "outside"


def test_train_refuses_a_data_path_leading_out_of_the_folder_before_any_work(tmp_path, capsys):
    root, _ = _outside_copy(tmp_path)
    template = f"../outside/{TEMPLATE}"
    path = _edit_info(root, lambda i: i.update(data_path=template))
    out = tmp_path / "run"
    argv = ["train", "--dataset", str(root), "--preset", "quick", "--steps", "1"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bimode-edu train: error: {path}: data_path = {template!r} {OUTSIDE}"
    )
    assert not (out / "checkpoint.pt").exists()


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("data_path", "{outside}/" + TEMPLATE),  # absolute
        ("data_path", "data/../../outside/" + TEMPLATE),  # climbs out after going in
        ("video_path", "../videos/{{video_key}}/chunk-{{chunk_index:03d}}/file-000.mp4"),
    ],
)
def test_a_path_template_leading_out_of_the_folder_is_refused_naming_it(tmp_path, key, value):
    root, outside = _outside_copy(tmp_path)
    if key == "video_path":  # the data file where it belongs: only the video path leads out
        shutil.move(outside / DATA.removeprefix("data/"), root / DATA)
        value = value.format()
    else:
        value = value.replace("{outside}", str(outside))
    path = _edit_info(root, lambda i: i.update({key: value}))
    with pytest.raises(DatasetError) as err:
        load_dataset(root)
    assert str(err.value) == f"{path}: {key} = {value!r} {OUTSIDE}"


def test_a_data_path_that_leads_out_only_for_the_listed_chunk_is_refused(tmp_path):
    """``{chunk_index:c}`` is chr(chunk_index): "\\x00..." for chunk 0 (inside), "/..." for the
    chunk 47 meta/episodes lists (absolute): every path built from the metadata is checked."""
    root, outside = _outside_copy(tmp_path)
    template = "{chunk_index:c}" + str(outside / TEMPLATE)[1:].replace(
        "chunk-{chunk_index:03d}", "chunk-000"
    )
    path = _edit_info(root, lambda i: i.update(data_path=template))
    episodes = pq.read_table(root / EPISODES)
    chunks = episodes.column("data/chunk_index")
    at = episodes.column_names.index("data/chunk_index")
    episodes = episodes.set_column(at, "data/chunk_index", pa.array([47] * len(chunks), pa.int64()))
    pq.write_table(episodes, root / EPISODES)
    name = template.format(chunk_index=47, file_index=0)
    assert name == str(outside / DATA.removeprefix("data/"))  # where the old reader read it
    with pytest.raises(DatasetError) as err:
        load_dataset(root)
    assert str(err.value) == (
        f"{path}: data_path = {template!r} gives {name!r} for chunk 47, file 0 of meta/episodes, "
        + OUTSIDE.removeprefix("leads ")
    )


def test_a_data_file_that_is_a_symlink_out_of_the_folder_is_read(tmp_path):
    """The Hugging Face Hub's cache holds a dataset as symlinks into its blobs: the metadata's
    paths are checked as written, a symlink of the file system is followed."""
    root, outside = _outside_copy(tmp_path)
    (root / DATA).symlink_to(outside / DATA.removeprefix("data/"))
    assert load_dataset(root).labels.tolist() == load_dataset(FIXTURE).labels.tolist()
