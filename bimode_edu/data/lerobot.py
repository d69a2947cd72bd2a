"""LeRobotDataset v3.0, the format robot-learning labs exchange demonstrations in: its layout and
schema as LeRobot 0.4.4 writes them (``tests/fixtures/lerobot-v3/`` is a folder it wrote), a
writer and a reader, both on pyarrow. LeRobot itself is not needed.

A v3.0 folder::

    meta/info.json                           codebase_version, fps, features (dtype, shape, names),
                                             counts, chunks_size, file-size limits, paths, splits
    meta/stats.json                          per feature: min, max, mean, std, count, q01 .. q99
    meta/tasks.parquet                       task_index, indexed by the task's text (pandas index)
    meta/episodes/chunk-000/file-000.parquet one row per episode: tasks, length, its data file and
                                             row range, per-episode stats/<feature>/<stat>
    data/chunk-000/file-000.parquet          one row per frame: the features as fixed-size
                                             lists, timestamp, frame_index, episode_index,
                                             index, task_index

Our features: ``observation.state`` (the follower's angle, velocity and reaction torque per
joint, 15), ``action`` (the leader's, 15), ``observation.directives`` ([y_temp, y_phys]; with
numpy 2.4 LeRobot 0.4.4 cannot store a float feature of shape (1,)), and the directives in the
task's text. ``action`` at frame t is the leader's state at t, as a teleoperation recording
stores it; the policy's target chunk for frame t is the leader at t+1 .. t+k
(:class:`~bimode_edu.data.dataset.ChunkDataset`), so a LeRobot policy gets the same targets with
``delta_timestamps={"action": [i / fps for i in range(1, k + 1)]}``.

Statistics are numpy's exact ones (quantiles by linear interpolation); LeRobot 0.4.4 estimates
quantiles from a histogram, and its dataset-wide quantiles are the frame-weighted mean of the
episodes' (so a constant directive's q01 reads 0.25 in the fixture). Both are valid v3.0 stats.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import string
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..control.robot import N_JOINTS
from ..runtime import cache
from ..runtime.files import (
    DiskFullError,
    OutputLocationError,
    check_output_dir,
    sha256_file,
    write_json,
)
from ..runtime.settings import announce
from ..task.metrics import detect_strokes
from .storage import EpisodeData, EpisodeFileError, check_episode

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "openmanipulator_x_bilateral"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILES_SIZE_IN_MB = 100  # a data file is closed once it holds about this much
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
#: The 15 channels of the follower's state and the leader's action, in our storage order.
JOINT_NAMES = [f"joint{j + 1}.{q}" for q in ("pos", "vel", "effort") for j in range(N_JOINTS)]
DIRECTIVE_NAMES = ["y_temp", "y_phys"]
#: The features a bimode-edu dataset needs: (dtype, shape, names).
FEATURES = {
    "observation.state": ("float32", [15], JOINT_NAMES),
    "action": ("float32", [15], JOINT_NAMES),
    "observation.directives": ("float32", [2], DIRECTIVE_NAMES),
}
#: LeRobot's default columns, every frame.
DEFAULT_FEATURES = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}
#: The statistics stored per feature (stats.json and the episodes' stats/ columns).
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
STATS = ("min", "max", "mean", "std", "count", *QUANTILES)
#: The fps a policy at 100 Hz can be trained from: one frame per step, or whole ticks per step.
RATES = (100, 1000)
#: Bytes a frame takes on disk at most (32 float32 features, a float32 timestamp and four int64
#: indices, uncompressed; Snappy and the metadata add less than Snappy saves): the free-space
#: check before an export.
BYTES_PER_FRAME = 4 * 32 + 4 + 8 * 4


def task_text(y_temp: float, y_phys: float) -> str:
    """The task's text of a demonstration, e.g. "wipe the whiteboard, speed 0.5, force 1.0"."""
    return f"wipe the whiteboard, speed {float(y_temp)}, force {float(y_phys)}"


@dataclass
class EpisodeFrames:
    """One episode to write: the follower's state and the leader's action per frame (T, 15),
    its directives (y_temp, y_phys) and its task's text."""

    state: np.ndarray  # (T, 15) rad, rad/s, Nm
    action: np.ndarray  # (T, 15)
    directives: tuple[float, float]
    task: str


def check_new_folder(out: str | os.PathLike) -> Path:
    """``out`` as a Path if a dataset can be written there: a folder that does not exist yet or
    is empty, and writable; else :class:`~bimode_edu.runtime.files.OutputLocationError` in one
    line."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise OutputLocationError(
            f"--out {out}: exists and is not an empty folder; a dataset is written into a new "
            "or empty folder (nothing was written)"
        )
    return check_output_dir(out)


def is_lerobot(root: str | os.PathLike) -> bool:
    """Whether ``root`` looks like a LeRobot dataset (it has ``meta/info.json``)."""
    return (Path(root) / "meta" / "info.json").is_file()


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------
def _vectors(x: np.ndarray) -> pa.FixedSizeListArray:
    """(T, n) float32 -> a fixed_size_list<float>[n] column, as LeRobot stores a vector."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(x.reshape(-1)), x.shape[1])


def _hf_features() -> dict:
    """The ``huggingface`` schema metadata LeRobot's data files carry (the `datasets` types)."""
    out = {
        k: {"feature": {"dtype": d, "_type": "Value"}, "length": s[0], "_type": "List"}
        for k, (d, s, _) in FEATURES.items()
    }
    out.update({k: {"dtype": d, "_type": "Value"} for k, d in DEFAULT_FEATURES.items()})
    return {"info": {"features": out}}


def feature_stats(x: np.ndarray) -> dict[str, list]:
    """min, max, mean, std (population), count and quantiles of ``x`` (T, n) per dimension, as
    LeRobot stores them: lists of n (count: [T]); an integer column keeps integer min and max."""
    x = np.asarray(x)
    x2 = x.reshape(len(x), -1)
    f = x2.astype(np.float64)
    out: dict[str, list] = {
        "min": x2.min(0).tolist(),
        "max": x2.max(0).tolist(),
        "mean": f.mean(0).tolist(),
        "std": f.std(0).tolist(),
        "count": [len(x2)],
    }
    for name, q in QUANTILES.items():
        out[name] = np.quantile(f, q, axis=0).tolist()
    return out


def _columns(
    recordings: Sequence[EpisodeFrames], first_index: int, first_episode: int, tasks: dict
):
    """The data columns of consecutive ``recordings``: name -> numpy array (T_total, ...)."""
    cols: dict[str, list] = {k: [] for k in (*FEATURES, *DEFAULT_FEATURES)}
    index = first_index
    for n, rec in enumerate(recordings):
        t = len(rec.state)
        cols["observation.state"].append(np.asarray(rec.state, np.float32))
        cols["action"].append(np.asarray(rec.action, np.float32))
        cols["observation.directives"].append(
            np.tile(np.asarray(rec.directives, np.float32), (t, 1))
        )
        cols["frame_index"].append(np.arange(t, dtype=np.int64))
        cols["episode_index"].append(np.full(t, first_episode + n, np.int64))
        cols["index"].append(np.arange(index, index + t, dtype=np.int64))
        cols["task_index"].append(np.full(t, tasks[rec.task], np.int64))
        index += t
    return {k: np.concatenate(v) for k, v in cols.items() if v}


def _data_table(cols: dict, fps: int) -> pa.Table:
    arrays = [_vectors(cols[k]) for k in FEATURES]
    arrays.append(pa.array((cols["frame_index"] / fps).astype(np.float32)))  # timestamp (s)
    arrays += [pa.array(cols[k]) for k in ("frame_index", "episode_index", "index", "task_index")]
    schema = pa.schema(
        [pa.field(k, a.type) for k, a in zip([*FEATURES, *DEFAULT_FEATURES], arrays, strict=True)],
        metadata={"huggingface": json.dumps(_hf_features())},
    )
    return pa.Table.from_arrays(arrays, schema=schema)


def _frame_columns(table: pa.Table) -> dict[str, np.ndarray]:
    """Every column of a data table as numpy: vectors (T, n), scalars (T, 1)."""
    out = {}
    for k in (*FEATURES, *DEFAULT_FEATURES):
        col = table.column(k).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            out[k] = col.flatten().to_numpy().reshape(len(col), col.type.list_size)
        else:
            out[k] = col.to_numpy().reshape(-1, 1)
    return out


def _stats_columns(per_episode: list[dict]) -> dict[str, pa.Array]:
    """The episodes table's stats/<feature>/<stat> columns, typed as LeRobot types them."""
    out = {}
    for k in (*FEATURES, *DEFAULT_FEATURES):
        integer = DEFAULT_FEATURES.get(k) == "int64"
        for s in STATS:
            kind = pa.int64() if s == "count" or (integer and s in ("min", "max")) else None
            values = [e[k][s] for e in per_episode]
            out[f"stats/{k}/{s}"] = pa.array(values, type=pa.list_(kind or pa.float64()))
    return out


def _tasks_table(tasks: dict[str, int]) -> pa.Table:
    """``meta/tasks.parquet``: task_index, with the task's text as the pandas index (as LeRobot
    writes it with pandas; pyarrow writes the same layout and metadata here)."""
    names = list(tasks)
    pandas = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    schema = pa.schema(
        [pa.field("task_index", pa.int64()), pa.field("__index_level_0__", pa.large_string())],
        metadata={"pandas": json.dumps(pandas)},
    )
    return pa.Table.from_arrays(
        [pa.array([tasks[n] for n in names], pa.int64()), pa.array(names, pa.large_string())],
        schema=schema,
    )


def _info(fps: int, episodes: int, frames: int, tasks: int, robot_type: str) -> dict:
    features = {k: {"dtype": d, "shape": s, "names": n} for k, (d, s, n) in FEATURES.items()}
    for k, d in DEFAULT_FEATURES.items():
        features[k] = {"dtype": d, "shape": [1], "names": None}
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": fps,
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
    }


def _check_recording(i: int, rec: EpisodeFrames) -> None:
    for name, x in (("state", rec.state), ("action", rec.action)):
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != 15 or len(x) < 1:
            raise ValueError(f"episode {i}: {name} has shape {x.shape}, expected (T, 15)")
        if not np.isfinite(x).all():
            raise ValueError(f"episode {i}: {name} holds NaN or inf")
    if len(rec.state) != len(rec.action):
        raise ValueError(f"episode {i}: {len(rec.state)} states but {len(rec.action)} actions")


def write_lerobot(
    out: str | os.PathLike,
    recordings: Iterable[EpisodeFrames],
    fps: int,
    robot_type: str = ROBOT_TYPE,
    progress=None,
) -> Path:
    """Write ``recordings`` as a LeRobotDataset v3.0 folder ``out`` (which must not exist or be
    empty). The free space is checked first; the folder is built beside ``out`` and renamed onto
    it at the end, so ``out`` holds the whole dataset or nothing, and a folder left half-built by
    an export that was killed is removed by the next (two exports to one ``out`` take turns).
    ``progress(n)`` is called after each episode."""
    if isinstance(fps, bool) or not isinstance(fps, int) or fps <= 0:
        raise ValueError(f"fps = {fps!r}: expected a positive whole number of frames per second")
    out = check_new_folder(out)
    recordings = list(recordings)
    frames = sum(len(r.state) for r in recordings)
    check_output_dir(out, need_bytes=int(frames * BYTES_PER_FRAME) + (1 << 20))
    out.parent.mkdir(parents=True, exist_ok=True)
    with cache.lock("export", out.resolve(), what=f"the LeRobot folder {out}"):
        for stale in out.parent.glob(f".{out.name}.*.tmp"):
            if stale.is_dir():  # no other export holds the lock: this one was killed
                shutil.rmtree(stale, ignore_errors=True)
                announce(f"removed {stale}, left unfinished by an export that was stopped")
        out = check_new_folder(out)  # another export may have finished it while we waited
        tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
        try:
            _write(tmp, recordings, fps, robot_type, progress)
            if out.exists():
                out.rmdir()  # empty, checked above
            os.replace(tmp, out)
        except OSError as err:
            shutil.rmtree(tmp, ignore_errors=True)
            if err.errno == errno.ENOSPC or "No space left" in str(err):
                raise DiskFullError(
                    errno.ENOSPC,
                    "the disk filled up while the LeRobot folder was written; nothing of it "
                    "was kept",
                    str(out),
                ) from err
            raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return out


def _write(
    root: Path, recordings: list[EpisodeFrames], fps: int, robot_type: str, progress
) -> None:
    if not recordings:
        raise ValueError("no episodes to write")
    for i, rec in enumerate(recordings):
        _check_recording(i, rec)
    tasks: dict[str, int] = {}
    for rec in recordings:
        tasks.setdefault(rec.task, len(tasks))
    bytes_per_frame = 4 * sum(s[0] for _, s, _ in FEATURES.values()) + 4 + 8 * 4
    limit = DATA_FILES_SIZE_IN_MB * 1024 * 1024
    files: list[list[int]] = [[]]  # episode indices per data file
    size = 0
    for i, rec in enumerate(recordings):
        frames = len(rec.state) * bytes_per_frame
        if files[-1] and size + frames > limit:
            files.append([])
            size = 0
        files[-1].append(i)
        size += frames
    rows, per_episode, index = [], [], 0
    for f, members in enumerate(files):
        chunk, file = divmod(f, CHUNKS_SIZE)
        cols = _columns([recordings[i] for i in members], index, members[0], tasks)
        path = root / DATA_PATH.format(chunk_index=chunk, file_index=file)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(_data_table(cols, fps), path, compression="snappy")
        frames = _frame_columns(pq.read_table(path))  # the stats of what was stored
        start = 0
        for i in members:
            t = len(recordings[i].state)
            per_episode.append({k: feature_stats(v[start : start + t]) for k, v in frames.items()})
            rows.append(
                {
                    "episode_index": i,
                    "tasks": [recordings[i].task],
                    "length": t,
                    "data/chunk_index": chunk,
                    "data/file_index": file,
                    "dataset_from_index": index,
                    "dataset_to_index": index + t,
                }
            )
            start += t
            index += t
            if progress is not None:
                progress(i + 1)
    episodes = pa.table(
        {
            "episode_index": pa.array([r["episode_index"] for r in rows], pa.int64()),
            "tasks": pa.array([r["tasks"] for r in rows], pa.list_(pa.string())),
            **{
                k: pa.array([r[k] for r in rows], pa.int64())
                for k in (
                    "length",
                    "data/chunk_index",
                    "data/file_index",
                    "dataset_from_index",
                    "dataset_to_index",
                )
            },
            **_stats_columns(per_episode),
            "meta/episodes/chunk_index": pa.array([0] * len(rows), pa.int64()),
            "meta/episodes/file_index": pa.array([0] * len(rows), pa.int64()),
        }
    )
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(episodes, path, compression="snappy")
    pq.write_table(_tasks_table(tasks), root / "meta" / "tasks.parquet", compression="snappy")
    everything = _frame_columns(
        pa.concat_tables(pq.read_table(p) for p in sorted((root / "data").glob("*/*.parquet")))
    )
    write_json(root / "meta" / "stats.json", {k: feature_stats(v) for k, v in everything.items()})
    write_json(root / "meta" / "info.json", _info(fps, len(rows), index, len(tasks), robot_type))


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------
class LeRobotFormatError(ValueError):
    """A folder that is not a LeRobotDataset v3.0, or not one with bimode-edu's features."""


#: The fields a v3.0 path template may hold.
PATH_FIELDS = ("chunk_index", "file_index")
#: How far a frame's ``timestamp`` may lie from ``frame_index / fps`` (s): LeRobot's own
#: tolerance when it checks that timestamps and fps agree (``tolerance_s``).
TIMESTAMP_TOLERANCE_S = 1e-4


def _count(info: dict, key: str, path: Path) -> int:
    value = info[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise LeRobotFormatError(f"{path}: {key} = {value!r}; expected a whole number >= 0")
    return value


def _template(info: dict, key: str, path: Path) -> str:
    """A path template of info.json, checked: a string whose only fields are chunk_index and
    file_index (so that formatting it cannot fail)."""
    template = info[key]
    if not isinstance(template, str):
        raise LeRobotFormatError(f"{path}: {key} = {template!r}; expected a path template")
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
    except ValueError as err:  # unbalanced braces
        raise LeRobotFormatError(
            f"{path}: {key} = {template!r} is not a path template ({err})"
        ) from err
    unknown = [f for f in fields if f.split(".")[0].split("[")[0].split("!")[0] not in PATH_FIELDS]
    if unknown:
        spec = next(
            (f"{{{f}:{s}}}" if s else f"{{{f}}}")
            for _, f, s, _ in string.Formatter().parse(template)
            if f == unknown[0]
        )
        raise LeRobotFormatError(
            f"{path}: {key} = {template!r} has the field {spec}; a v3.0 template has only "
            "{chunk_index} and {file_index}"
        )
    try:
        first = template.format(chunk_index=0, file_index=0)
    except (ValueError, KeyError, IndexError, AttributeError, TypeError) as err:
        raise LeRobotFormatError(
            f"{path}: {key} = {template!r} is not a path template "
            f"({type(err).__name__}: {err}); expected fields {{chunk_index}}, {{file_index}}"
        ) from err
    if _outside(template) or _outside(first):
        raise LeRobotFormatError(_outside_message(path, key, template))
    return template


def _outside(relative: str) -> bool:
    """Whether ``relative``, a path that a dataset's metadata names, leads outside the dataset
    folder: absolute (or on another drive), or climbing above the folder with ``..``.

    The check is on the path as written (normalised), not on where the folder's symlinks lead:
    a dataset in the Hugging Face Hub's cache is a folder of symlinks into the cache's blobs, and
    a symlink is the file system's (the user's), whereas the metadata is whoever made the
    dataset's."""
    norm = os.path.normpath(relative)
    return (
        os.path.isabs(norm)
        or bool(os.path.splitdrive(norm)[0])
        or norm == os.pardir
        or norm.startswith(os.pardir + os.sep)
        or (os.altsep is not None and norm.startswith(os.pardir + os.altsep))
    )


def _outside_message(path: Path, key: str, template: str, gives: str = "") -> str:
    """The line refusing a path template of info.json (``path``) that leads outside the
    folder; ``gives``: what it formats to, and for which files, where the text alone does not."""
    return (
        f"{path}: {key} = {template!r} {gives or 'leads'} outside the dataset folder; expected a "
        "relative path inside it (a dataset names no file outside itself)"
    )


def _video_template(info: dict, path: Path) -> None:
    """``video_path``, where info.json gives one (this reader reads no videos, but a folder
    naming a file outside itself is refused all the same): its text, and its path for each
    video feature, must stay inside the folder."""
    template = info.get("video_path")
    if not isinstance(template, str):
        return
    keys = [
        k for k, f in info["features"].items() if isinstance(f, dict) and f.get("dtype") == "video"
    ]
    named = [template]
    for k in keys:
        try:
            named.append(template.format(video_key=k, chunk_index=0, file_index=0))
        except (ValueError, KeyError, IndexError, AttributeError, TypeError):
            break  # not a template LeRobot wrote; only its text is checked
    if any(_outside(n) for n in named):
        raise LeRobotFormatError(_outside_message(path, "video_path", template))


def _read_info(root: Path) -> dict:
    path = root / "meta" / "info.json"
    if not path.is_file():
        raise LeRobotFormatError(f"{root}: not a LeRobotDataset (no meta/info.json)")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LeRobotFormatError(f"{path}: not valid JSON ({err})") from err
    if not isinstance(info, dict):
        raise LeRobotFormatError(f"{path}: holds a {type(info).__name__}; expected a JSON object")
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise LeRobotFormatError(
            f"{path}: codebase_version {info.get('codebase_version')!r}; expected "
            f"{CODEBASE_VERSION!r} (LeRobot's convert_dataset_v21_to_v30 converts older datasets)"
        )
    for key in ("fps", "features", "data_path", "total_episodes", "total_frames"):
        if key not in info:
            raise LeRobotFormatError(f"{path}: key {key!r} is missing")
    features = info["features"]
    if not isinstance(features, dict):
        raise LeRobotFormatError(
            f"{path}: features is a {type(features).__name__}; expected an object of "
            "feature name -> {dtype, shape, names}"
        )
    for name, (dtype, shape, names) in FEATURES.items():
        got = features.get(name)
        if got is None:
            raise LeRobotFormatError(
                f"{path}: feature {name!r} is missing; expected {dtype} of shape {shape} "
                f"({', '.join(names[:3])}, ...)"
            )
        if not isinstance(got, dict):
            raise LeRobotFormatError(
                f"{path}: feature {name!r} is {got!r}; expected an object with dtype and shape"
            )
        got_shape = got.get("shape")
        if got.get("dtype") != dtype or not isinstance(got_shape, list) or got_shape != shape:
            raise LeRobotFormatError(
                f"{path}: feature {name!r} is {got.get('dtype')} of shape {got_shape}; "
                f"expected {dtype} of shape {shape}"
            )
        if got.get("names") is not None and got["names"] != names:
            raise LeRobotFormatError(
                f"{path}: feature {name!r} names {got['names']}; expected {names}"
            )
    fps = info["fps"]
    if isinstance(fps, bool) or fps not in RATES:
        raise LeRobotFormatError(
            f"{path}: fps {fps!r}; the policy runs at 100 Hz and needs 100 or 1000 frames per "
            "second"
        )
    _template(info, "data_path", path)
    _video_template(info, path)
    _count(info, "total_episodes", path)
    _count(info, "total_frames", path)
    return info


def _episodes(root: Path) -> list[dict]:
    """meta/episodes' rows, checked: each episode listed once, with a length >= 1 and the
    indices of its data file (whole numbers >= 0)."""
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise LeRobotFormatError(f"{root}: meta/episodes/ holds no episodes file")
    need = ("episode_index", "length", "data/chunk_index", "data/file_index", "tasks")
    rows, where = [], {}
    for path in files:
        table = _parquet(path)
        missing = [c for c in need if c not in table.column_names]
        if missing:
            raise LeRobotFormatError(f"{path}: column {missing[0]!r} is missing")
        ranges = [c for c in ("dataset_from_index", "dataset_to_index") if c in table.column_names]
        for row in table.select([*need, *ranges]).to_pylist():
            e = row["episode_index"]
            for key in (*need[:4], *ranges):
                v = row[key]
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise LeRobotFormatError(
                        f"{path}: episode {e!r}'s {key} = {v!r}; expected a whole number >= 0"
                    )
            if e in where:
                raise LeRobotFormatError(
                    f"{path}: episode {e} is listed twice in meta/episodes (also in "
                    f"{where[e].relative_to(root)}); each episode has one row"
                )
            if row["length"] < 1:
                raise LeRobotFormatError(
                    f"{path}: episode {e} has length {row['length']}; an episode holds frames"
                )
            if (
                len(ranges) == 2
                and row["dataset_to_index"] - row["dataset_from_index"] != (row["length"])
            ):
                raise LeRobotFormatError(
                    f"{path}: episode {e} spans dataset_from_index {row['dataset_from_index']} "
                    f"to dataset_to_index {row['dataset_to_index']}, but its length is "
                    f"{row['length']}"
                )
            if not isinstance(row["tasks"], list) or not all(
                isinstance(t, str) for t in row["tasks"]
            ):
                raise LeRobotFormatError(
                    f"{path}: episode {e}'s tasks = {row['tasks']!r}; expected a list of texts"
                )
            where[e] = path
            rows.append(row)
    return sorted(rows, key=lambda r: r["episode_index"])


def _parquet(path: Path) -> pa.Table:
    """A Parquet file as a table; one that does not parse is refused naming it."""
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError) as err:
        raise LeRobotFormatError(
            f"{path}: cannot be read as Parquet ({type(err).__name__}: {err})"
        ) from err


def _vector_column(table: pa.Table, name: str, width: int, path: Path) -> np.ndarray:
    if name not in table.column_names:
        raise LeRobotFormatError(f"{path}: column {name!r} is missing")
    col = table.column(name).combine_chunks()
    if (
        pa.types.is_fixed_size_list(col.type)
        and col.type.list_size == width
        and (pa.types.is_floating(col.type.value_type) or pa.types.is_integer(col.type.value_type))
        and col.null_count == 0
        and col.flatten().null_count == 0
    ):
        return col.flatten().to_numpy().reshape(len(col), width).astype(np.float64)
    values = col.to_pylist()
    if not all(
        isinstance(v, list)
        and len(v) == width
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        for v in values
    ):
        raise LeRobotFormatError(f"{path}: column {name!r} does not hold {width} numbers per frame")
    return np.asarray(values, dtype=np.float64)


def _index_column(table: pa.Table, name: str, path: Path) -> np.ndarray:
    if name not in table.column_names:
        raise LeRobotFormatError(f"{path}: column {name!r} is missing")
    col = table.column(name).combine_chunks()
    if not pa.types.is_integer(col.type) or col.null_count:
        raise LeRobotFormatError(f"{path}: column {name!r} is {col.type}; expected int64 indices")
    return col.to_numpy()


def _span(frames: np.ndarray) -> str:
    return f"{int(frames[0])} .. {int(frames[-1])}" if len(frames) else "none"


def _vector_or_scalar(table: pa.Table, name: str, path: Path) -> np.ndarray:
    """A per-frame scalar column (LeRobot stores timestamp as float32) as float64 (T,)."""
    col = table.column(name).combine_chunks()
    if pa.types.is_floating(col.type) or pa.types.is_integer(col.type):
        if col.null_count:
            raise LeRobotFormatError(f"{path}: column {name!r} has empty values")
        return col.to_numpy().astype(np.float64)
    return _vector_column(table, name, 1, path)[:, 0]


def dataset_key(root: str | os.PathLike) -> str:
    """The key of a LeRobot folder: the digest of its info.json's and every Parquet file's SHA-256
    (a folder's key names its bytes: it has no recipe of ours)."""
    root = Path(root)
    files = [root / "meta" / "info.json", *sorted(root.glob("**/*.parquet"))]
    return cache.digest({str(p.relative_to(root)): sha256_file(p) for p in files})


def read_lerobot(root: str | os.PathLike) -> tuple[dict, list[EpisodeData]]:
    """(manifest, episodes) of the LeRobotDataset v3.0 folder ``root``, as
    :func:`~bimode_edu.data.dataset.load_dataset` returns them for its own datasets: per episode the
    follower (observation.state) and leader (action) at the folder's fps, its directives, and
    its stroke times detected from Joint1 (the operator's plan is not part of the format).

    Everything is checked before anything is returned: info.json's keys and types, the path
    templates (every file they name lies inside ``root``), each episode listed once and
    non-empty, its frames complete and in order, the ``timestamp`` column against ``fps``, the
    directives in [0, 1], every number finite. A folder
    that fails any check is refused with one :class:`LeRobotFormatError` (a ``ValueError``)
    naming the file, the key or episode, the value and what was expected."""
    root = Path(root)
    try:
        return _read_lerobot(root)
    except LeRobotFormatError:
        raise
    except EpisodeFileError as err:
        raise LeRobotFormatError(str(err)) from err
    except (KeyError, TypeError, AttributeError, IndexError, ValueError, pa.ArrowException) as err:
        # A malformation no check above foresaw: still one line naming the folder.
        raise LeRobotFormatError(
            f"{root}: cannot be read as a LeRobotDataset v3.0 ({type(err).__name__}: {err})"
        ) from err


def _read_lerobot(root: Path) -> tuple[dict, list[EpisodeData]]:
    info = _read_info(root)
    fps = int(info["fps"])
    episodes = _episodes(root)
    tables: dict[tuple[int, int], tuple[pa.Table, Path]] = {}
    out: list[EpisodeData] = []
    for e in episodes:
        where = (int(e["data/chunk_index"]), int(e["data/file_index"]))
        if where not in tables:
            name = info["data_path"].format(chunk_index=where[0], file_index=where[1])
            if _outside(name):  # a format spec can make a path of an index ({chunk_index:c})
                raise LeRobotFormatError(
                    _outside_message(
                        root / "meta" / "info.json",
                        "data_path",
                        info["data_path"],
                        f"gives {name!r} for chunk {where[0]}, file {where[1]} of meta/episodes,",
                    )
                )
            path = root / name
            if not path.is_file():
                raise LeRobotFormatError(f"{path}: data file listed in meta/episodes is missing")
            tables[where] = (_parquet(path), path)
        table, path = tables[where]
        index = e["episode_index"]
        mine = np.flatnonzero(_index_column(table, "episode_index", path) == index)
        frames = _index_column(table, "frame_index", path)[mine]
        n = int(e["length"])
        seen, counts = np.unique(frames, return_counts=True)
        if (counts > 1).any():
            raise LeRobotFormatError(
                f"{path}: episode {index}'s frame_index {int(seen[counts > 1][0])} appears "
                f"{int(counts[counts > 1][0])} times; each frame has one row"
            )
        if len(mine) != n or not np.array_equal(seen, np.arange(n)):
            raise LeRobotFormatError(
                f"{path}: episode {index} has {len(mine)} frames there (frame_index "
                f"{_span(seen)}), meta/episodes says {n} (frame_index 0 .. {n - 1})"
            )
        rows = table.take(pa.array(mine[np.argsort(frames)]))
        if "timestamp" in rows.column_names:
            stamps = _vector_or_scalar(rows, "timestamp", path)
            late = np.abs(stamps - np.arange(n) / fps)
            if (late > TIMESTAMP_TOLERANCE_S).any() or not np.isfinite(stamps).all():
                i = int(np.argmax(np.where(np.isfinite(late), late, np.inf)))
                per_frame = np.median(np.diff(stamps)) if n > 1 else float("nan")
                raise LeRobotFormatError(
                    f"{path}: episode {index}'s timestamp at frame {i} is {stamps[i]:.6g} s, "
                    f"but fps {fps} in meta/info.json puts it at {i / fps:.6g} s (the column "
                    f"says {per_frame:.4g} s per frame, fps {1 / fps:g})"
                )
        state = _vector_column(rows, "observation.state", 15, path)
        action = _vector_column(rows, "action", 15, path)
        directives = _vector_column(rows, "observation.directives", 2, path)
        if not (directives == directives[0]).all():
            raise LeRobotFormatError(
                f"{path}: episode {index}'s observation.directives change within "
                "it; a demonstration has one pair (y_temp, y_phys)"
            )
        time = np.arange(n) / fps
        strokes = detect_strokes(time, state[:, 0], n_max=3) if n >= 3 else None
        found = strokes is not None and len(strokes.boundaries) == 4
        ep = EpisodeData(
            time=time,
            follower=state,
            leader=action,
            contact_force=np.full((n, 3), np.nan),  # not recorded
            wiped=np.full(n, np.nan),
            y_temp=float(directives[0, 0]),
            y_phys=float(directives[0, 1]),
            seed=int(index),
            stroke_times=strokes.boundaries if found else np.zeros(0),
            rate_hz=float(fps),
            plan={"source": "lerobot", "tasks": list(e["tasks"])},
            config_hash="",
            path=path,
        )
        out.append(check_episode(ep, f"{path}: episode {index}"))
    if len(out) != int(info["total_episodes"]):
        raise LeRobotFormatError(
            f"{root / 'meta' / 'info.json'}: total_episodes {info['total_episodes']}, "
            f"meta/episodes lists {len(out)}"
        )
    total = sum(len(x.time) for x in out)
    if total != int(info["total_frames"]):
        raise LeRobotFormatError(
            f"{root / 'meta' / 'info.json'}: total_frames {info['total_frames']}, the episodes "
            f"hold {total}"
        )
    manifest = {
        "format": f"lerobot-{CODEBASE_VERSION}",
        "dataset_key": dataset_key(root),
        "fps": fps,
        "robot_type": info.get("robot_type"),
        "episodes": [
            {"episode_index": e.seed, "y_temp": e.y_temp, "y_phys": e.y_phys, "frames": len(e.time)}
            for e in out
        ],
    }
    return manifest, out
