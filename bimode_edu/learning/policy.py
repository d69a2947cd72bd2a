"""A trained policy: the checkpoint format's safe loading and checks, published policies, and
:class:`TrainedPolicy`, the finished run that rollouts, the teacher-forced checks and the
evaluation drive.

Below ``train``, ``rollout``, ``fidelity`` and ``evaluation``: each imports from here, and this
module imports none of them. A checkpoint is read with ``torch.load(weights_only=True)``.

A **published** policy is a finished run in the field's format for shared weights, as LeRobot and
the Hugging Face Hub lay out pretrained policies: ``NAME/model.safetensors`` (the weights only)
and ``NAME/config.json`` (the configuration, seed, dataset key, normaliser, latent commands,
directive map and the training's own checks; no optimiser or random state), listed with their
SHA-256 in the folder's ``index.json``. ``reproduce`` writes them beside its results
(``results/<preset>/policies/``); the committed run's are in ``book/results/cpu/policies/`` and
ship in the wheel. :func:`install_published` checks one against its index and turns it into the
cache's checkpoint that everything else loads, so that a notebook needs no hour of training.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import shutil
import warnings
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save

from ..control.robot import N_JOINTS, ArmIndex, joint_limits
from ..data.dataset import Normalizer
from ..runtime import cache
from ..runtime.cache import CHECKPOINT_FORMAT, PUBLISHED_FORMAT
from ..runtime.files import PACKAGE, atomic_write, sha256_file, write_json
from ..runtime.records import FILES, check_record, read_json
from ..task.directives import LEVELS, check_directive, interpolate_command
from .model import BiModePolicy, PolicyConfig


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint safely (``weights_only=True``), or a published policy's folder
    (:func:`read_published`), and check what it holds (:func:`check_contents`); errors name the
    file."""
    path = Path(path)
    if path.is_dir() and (path / WEIGHTS_FILE).is_file():
        return read_published(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint")
    try:
        with warnings.catch_warnings():  # torch's notes on pickle protocols: not the user's
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:  # code or objects beyond tensors and plain data
        raise ValueError(
            f"{path}: holds Python objects beyond tensors and plain data ({_refused(err)}); a "
            "checkpoint is only ever read with torch.load(weights_only=True), which does not "
            "run what a file carries, so this one is not loaded"
        ) from err
    except Exception as err:  # truncated, corrupt, or not a checkpoint at all
        raise ValueError(
            f"{path}: cannot be read as a checkpoint ({type(err).__name__}: {err})"
        ) from err
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
    return check_contents(state, path)


def _refused(err: BaseException) -> str:
    """The line of torch's weights-only refusal that says what was refused (its advice to retry
    with ``weights_only=False`` left out: that would run whatever the file carries)."""
    lines = [x.strip() for x in str(err).splitlines() if x.strip()]
    said = [x for x in lines if "GLOBAL" in x or "Unsupported" in x or "WeightsUnpickler" in x]
    return (said[-1] if said else "not a plain checkpoint").rstrip(".")


def check_contents(state: dict, path: object) -> dict:
    """Refuse, naming ``path``, a checkpoint whose numbers no training writes: a normalisation
    statistic that is not 15 finite values (standard deviations > 0), levels that do not
    increase within [0, 1], a latent command that is not finite where training demonstrations
    had its level (``command_counts``; without them, any), a directive map that is not finite or
    decreases. Returns ``state``."""
    norm = state.get("normalizer")
    if not isinstance(norm, Mapping):
        raise ValueError(f"{path}: no normalisation statistics (normalizer)")
    for field in ("state_mean", "state_std", "action_mean", "action_std"):
        v = _floats(norm.get(field), path, f"normalizer.{field}")
        if v.shape != (15,) or not np.isfinite(v).all():
            raise ValueError(
                f"{path}: normalizer.{field} is {_describe(v)}; expected 15 finite values"
            )
        if field.endswith("_std") and (v <= 0).any():
            d = int(np.argmax(v <= 0))
            raise ValueError(f"{path}: normalizer.{field}[{d}] = {v[d]:g}; expected > 0")
    if "latent_commands" not in state:
        return state  # a training still under way: nothing more to check
    levels = _floats(state.get("levels", list(LEVELS)), path, "levels")
    if (
        levels.ndim != 1
        or len(levels) < 2
        or not (np.isfinite(levels).all() and (np.diff(levels) > 0).all())
    ):
        raise ValueError(f"{path}: levels {levels.tolist()}; expected increasing values")
    if levels[0] < 0 or levels[-1] > 1:
        raise ValueError(f"{path}: levels {levels.tolist()}; expected values within [0, 1]")
    commands = _floats(state["latent_commands"], path, "latent_commands")
    latent_c = (state.get("config") or {}).get("latent_c", commands.shape[0])
    if commands.shape != (latent_c, len(levels)):
        raise ValueError(
            f"{path}: latent_commands {commands.shape}; expected one per axis ({latent_c}) "
            f"and level ({len(levels)})"
        )
    counts = state.get("command_counts")
    if counts is not None:
        counts = _floats(counts, path, "command_counts")
        if counts.shape != commands.shape or not (counts >= 0).all():
            raise ValueError(f"{path}: command_counts {_describe(counts)} do not fit the commands")
        trained = counts > 0
    else:  # hand-made, or from before the counts: nothing says a level went without demos
        bad = np.argwhere(~np.isfinite(commands))
        if len(bad):
            s, j = bad[0]
            raise ValueError(
                f"{path}: latent_commands[{s}][{j}] = {commands[s, j]}, the command of level "
                f"{levels[j]:g}, is not a number, and no command_counts say that no training "
                "demonstration had that level; expected a finite command per axis and level"
            )
        trained = np.ones(commands.shape, dtype=bool)
    bad = np.argwhere(trained & ~np.isfinite(commands))
    if len(bad):
        s, j = bad[0]
        raise ValueError(
            f"{path}: latent_commands[{s}][{j}] = {commands[s, j]}, the command of level "
            f"{levels[j]:g}, is not a number although training demonstrations had that level"
        )
    if not np.isfinite(commands).any(axis=1).all():
        s = int(np.argmin(np.isfinite(commands).any(axis=1)))
        raise ValueError(f"{path}: latent_commands[{s}] has no finite command at any level")
    dmap = state.get("directive_map")
    if isinstance(dmap, Mapping) and "grid" in dmap:
        grid = _floats(dmap["grid"], path, "directive_map.grid")
        for key in ("temporal", "physical"):
            if key not in dmap:
                continue
            v = _floats(dmap[key], path, f"directive_map.{key}")
            if v.shape != grid.shape or not np.isfinite(v).all():
                raise ValueError(
                    f"{path}: directive_map.{key} is {_describe(v)}; expected one finite "
                    f"value per grid point ({len(grid)})"
                )
            if (np.diff(v) < 0).any():
                i = int(np.argmax(np.diff(v) < 0)) + 1
                raise ValueError(
                    f"{path}: directive_map.{key} goes down, from {v[i - 1]:.4g} to {v[i]:.4g} "
                    f"at directive {grid[i]:.4g}; expected a map that never decreases"
                )
    return state


def _floats(value, path: object, name: str) -> np.ndarray:
    """``value`` (nested lists or a tensor) as a float array, or a ValueError naming it."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().double().numpy()
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {name} is {value!r:.80}; expected numbers") from err


def _describe(v: np.ndarray) -> str:
    bad = (~np.isfinite(v)).sum() if v.size else 0
    return f"shape {v.shape}" + (f" with {bad} value(s) not finite" if bad else "")


def load_policy(path: str | os.PathLike, expect: str | None = None):
    """(model in eval mode, normaliser, checkpoint dict) of a finished training run.

    ``expect`` names the configuration the caller wants (e.g. "bimode"); another one is refused,
    as is a checkpoint for a robot with other state or action sizes.
    """
    state = load_checkpoint(path)
    config = PolicyConfig.from_dict(state["config"])
    if expect is not None and config.name != expect:
        raise ValueError(f"{path}: holds configuration {config.name!r}, expected {expect!r}")
    if (config.state_dim, config.action_dim) != (15, 15):
        raise ValueError(
            f"{path}: state/action sizes {config.state_dim}/{config.action_dim}; "
            "this robot records 15 (5 joints x angle, velocity, torque)"
        )
    if "latent_commands" not in state:
        raise ValueError(f"{path}: training did not finish (no latent commands); resume it")
    model = BiModePolicy(config)
    _load_weights(model, state["model"], path)
    model.eval()
    return model, Normalizer.from_dict(state["normalizer"]), state


def _load_weights(model: torch.nn.Module, weights: dict, path: str | os.PathLike) -> None:
    """``model.load_state_dict(weights)``; weights that do not fit the checkpoint's own stored
    configuration (a damaged or hand-edited file) are refused naming the file."""
    try:
        model.load_state_dict(weights)
    except RuntimeError as err:
        lines = [line.strip() for line in str(err).splitlines()[1:] if line.strip()]
        detail = lines[0] if lines else str(err)
        raise ValueError(
            f"{path}: its weights do not fit its stored configuration ({detail})"
        ) from err


def finished(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds a readable checkpoint of a training run that finished."""
    try:
        return Path(path).is_file() and "latent_commands" in load_checkpoint(path)
    except ValueError:
        return False


#: A published policy's files, and the index beside them.
WEIGHTS_FILE, CONFIG_FILE, INDEX_FILE = "model.safetensors", "config.json", "index.json"
#: A training run's checkpoint (or a published policy's, as the cache keeps it), in its folder.
CHECKPOINT = "checkpoint.pt"
#: The folder, beside the published policies, of their evaluations (``KEY-KIND.json``).
EVALUATIONS_DIR = "evaluations"
#: What decides what a policy does, beside its weights: the checkpoint fields
#: :func:`policy_digest` covers (not the training's log, timing, device or own checks).
BEHAVIOUR_FIELDS = (
    "config",
    "normalizer",
    "latent_commands",
    "directive_map",
    "levels",
    "longest_demonstration_s",
    "seed",
    "dataset_key",
)


def _plain(obj):
    """``obj`` with tensors and arrays as nested lists (for a canonical JSON text)."""
    if isinstance(obj, torch.Tensor):
        return obj.tolist()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


#: policy_digest's of checkpoint files already read: (path, size, mtime) -> digest.
_DIGESTS: dict[tuple[str, int, int], str] = {}


def weights_file(checkpoint: str | os.PathLike) -> Path:
    """The file that holds a policy's weights: a checkpoint itself, or a published policy's
    ``model.safetensors`` (what an evaluation records the SHA-256 of)."""
    path = Path(checkpoint)
    return path / WEIGHTS_FILE if path.is_dir() else path


def policy_digest(checkpoint: str | os.PathLike | Mapping) -> str:
    """SHA-256 of what a policy does: its weights (name, dtype, shape, bytes) and the
    :data:`BEHAVIOUR_FIELDS`. A trained checkpoint and its published copy have the same digest,
    so that an evaluation of one is an evaluation of the other (the evaluation cache's key)."""
    if not isinstance(checkpoint, Mapping):
        path = Path(checkpoint)
        stat = path.stat() if path.is_file() else None
        memo = (str(path.resolve()), stat.st_size, stat.st_mtime_ns) if stat else None
        if memo in _DIGESTS:
            return _DIGESTS[memo]
        digest = policy_digest(load_checkpoint(path))
        if memo:
            _DIGESTS[memo] = digest
        return digest
    state = checkpoint
    h = hashlib.sha256()
    for name in sorted(state["model"]):
        t = state["model"][name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    fields = {k: _plain(state.get(k)) for k in BEHAVIOUR_FIELDS}
    h.update(json.dumps(fields, sort_keys=True).encode())
    return h.hexdigest()


#: What a published policy leaves out of its checkpoint: the weights (in WEIGHTS_FILE) and the
#: training state, which only a resumed training needs.
_NOT_PUBLISHED = ("model", "optimizer", "generator", "torch_rng", "published")


def _save(path: Path, state: dict) -> None:
    """``torch.save(state)`` to ``path`` atomically, once it passes the checks every reader
    applies (:func:`check_contents`): nothing is written that its own reader would refuse, and
    a state that fails says why and leaves the file as it was."""
    try:
        check_contents(state, path)
    except ValueError as err:
        raise ValueError(
            f"{err} (so it was not written, and the file there is as it was: this is no usable "
            "policy)"
        ) from err
    buffer = io.BytesIO()
    torch.save(state, buffer)
    atomic_write(path, buffer.getvalue())


def publish(
    checkpoints: Mapping[str, str | os.PathLike],
    out: str | os.PathLike,
    evaluations: Mapping[str, Mapping] | None = None,
    files: Mapping[str, Mapping] | None = None,
) -> dict:
    """Write each finished checkpoint (its cache folder's name -> path) as a published policy in
    ``out/NAME/``, each of ``evaluations`` (the evaluation cache's file name ``KEY-KIND.json`` ->
    its record) as ``out/evaluations/KEY-KIND.json``, each of ``files`` (a name -> its record,
    already checked by its writer: a study's ``runs.json``) as standard JSON beside them, then
    ``out/index.json`` with every file's SHA-256; published policies and evaluations in ``out``
    that are not among them are removed. Returns the index."""
    out = Path(out)
    policies = {}
    for name, path in checkpoints.items():
        state = load_checkpoint(path)
        if "latent_commands" not in state:
            raise ValueError(f"{path}: training did not finish; only finished runs are published")
        folder = out / name
        weights = {k: v.detach().cpu().contiguous() for k, v in state["model"].items()}
        metadata = {"format": PUBLISHED_FORMAT, "name": name}
        if not _holds(folder / WEIGHTS_FILE, weights, metadata):
            atomic_write(folder / WEIGHTS_FILE, safetensors_bytes(weights, metadata))
        kept = {k: v for k, v in state.items() if k not in _NOT_PUBLISHED}
        kept["latent_commands"] = torch.as_tensor(kept["latent_commands"]).tolist()
        config = {
            "format": PUBLISHED_FORMAT,
            "name": name,
            "configuration": PolicyConfig.from_dict(state["config"]).name,
            "seed": state["seed"],
            "dataset_key": state["dataset_key"],
            "checkpoint": kept,
        }
        write_json(folder / CONFIG_FILE, config)
        policies[name] = {
            "configuration": config["configuration"],
            "seed": config["seed"],
            "dataset_key": config["dataset_key"],
            "sha256": {f: sha256_file(folder / f) for f in (WEIGHTS_FILE, CONFIG_FILE)},
        }
    published_evaluations = {}
    for file, record in (evaluations or {}).items():
        kept = record.get("checkpoint")
        # this machine's cache path (.../<cache folder>/checkpoint.pt): the folder's name only; a
        # published evaluation published again already holds that name, kept as it is
        if isinstance(kept, str) and ("/" in kept or os.sep in kept):
            record = {**record, "checkpoint": Path(kept).parent.name}
        check_record(file, record, out / EVALUATIONS_DIR / file)  # what its reader will check
        target = write_json(out / EVALUATIONS_DIR / file, record)  # as the cache writes it
        published_evaluations[file] = sha256_file(target)
    index = {
        "format": PUBLISHED_FORMAT,
        "policies": dict(sorted(policies.items())),
        "evaluations": dict(sorted(published_evaluations.items())),
    }
    if files:
        index["files"] = {
            name: sha256_file(write_json(out / name, record, strict=True))
            for name, record in sorted(files.items())
        }
    write_json(out / INDEX_FILE, index)
    for stale in out.iterdir():
        if stale.is_dir() and stale.name not in policies and (stale / CONFIG_FILE).is_file():
            shutil.rmtree(stale)
    for stale in (out / EVALUATIONS_DIR).glob("*.json"):
        if stale.name not in published_evaluations:
            stale.unlink()
    return index


def safetensors_bytes(weights: Mapping[str, torch.Tensor], metadata: Mapping[str, str]) -> bytes:
    """A safetensors file of ``weights`` whose bytes depend on its contents only.

    safetensors writes its JSON header from a hash map, so the same tensors and metadata come out
    in another key order from one process to the next (and with another SHA-256). The header is
    rewritten here with sorted keys; the tensors' offsets are relative to the end of the header,
    so they stay valid, and the header is padded with spaces to 8 bytes as safetensors pads it."""
    raw = save(dict(weights), metadata=dict(metadata))
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8 : 8 + n])
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return len(text).to_bytes(8, "little") + text + raw[8 + n :]


def _holds(path: Path, weights: Mapping[str, torch.Tensor], metadata: Mapping[str, str]) -> bool:
    """Whether the safetensors file ``path`` already holds exactly these weights and metadata.
    (safetensors writes its metadata in no fixed order, so a rewrite of the same weights could
    change the file's bytes and its published SHA-256.)"""
    if not path.is_file():
        return False
    try:
        with safe_open(str(path), framework="pt") as f:
            if f.metadata() != dict(metadata) or set(f.keys()) != set(weights):
                return False
            return all(torch.equal(f.get_tensor(k), v) for k, v in weights.items())
    except Exception:  # unreadable: rewrite it
        return False


def published_dirs(preset: str) -> list[Path]:
    """Where published policies and evaluations of ``preset`` are looked for, in order: the
    installed package's ``published/<preset>/`` (the wheel ships ``book/results/cpu/policies``
    there) and, in a source checkout, ``book/results/<preset>/policies/``; then the same of the
    preset's studies (``<preset>-study``: evaluations only)."""
    here, out = PACKAGE, []
    for name in (preset, f"{preset}-study"):
        out += [here / "published" / name, here.parent / "book" / "results" / name / "policies"]
    return out


def find_published(name: str, preset: str) -> Path | None:
    """The folder of the published policy ``name`` (a cache folder's name), or None."""
    for root in published_dirs(preset):
        index = root / INDEX_FILE
        if index.is_file() and name in _read_index(index)["policies"]:
            return root / name
    return None


def find_published_evaluation(name: str, preset: str) -> dict | None:
    """The published evaluation ``name`` (an evaluation cache file's name, ``KEY-KIND.json``) of
    ``preset``'s published policies, checked against its index's SHA-256 and for its shape and
    numbers (:mod:`~bimode_edu.runtime.records`); None where none is published. Its key covers
    the policy's digest, the dataset and the settings, so a published evaluation is only found
    for the policy, data and settings it measured."""
    for root in published_dirs(preset):
        if (root / INDEX_FILE).is_file():
            record = read_listed(root, name)
            if record is not None:
                return record
    return None


def _read_index(path: Path) -> dict:
    """An ``index.json`` of published files, its shape checked: a SHA-256 per file of each
    policy, per evaluation and per other file (``files``: a study's ``runs.json``)."""
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(
            f"{path}: cannot be read as an index of published policies ({err})"
        ) from err
    if not isinstance(index, dict) or index.get("format") != PUBLISHED_FORMAT:
        raise ValueError(f"{path}: not a {PUBLISHED_FORMAT} index")
    policies = index.get("policies")
    if not isinstance(policies, dict):
        raise ValueError(f"{path}: policies = {policies!r:.60}; expected an object of policies")
    for name, entry in policies.items():
        digests = entry.get("sha256") if isinstance(entry, dict) else None
        if not isinstance(digests, dict) or not all(_is_sha(d) for d in digests.values()):
            raise ValueError(
                f"{path}: policies[{name!r}].sha256 = {digests!r:.60}; expected a SHA-256 per file"
            )
    for key in ("evaluations", "files"):
        listed = index.setdefault(key, {})
        if not isinstance(listed, dict) or not all(_is_sha(d) for d in listed.values()):
            raise ValueError(
                f"{path}: {key} = {listed!r:.60}; expected a SHA-256 (64 hex digits) per file"
            )
    return index


def _is_sha(digest: object) -> bool:
    return isinstance(digest, str) and len(digest) == 64 and set(digest) <= set("0123456789abcdef")


def read_listed(root: Path, file: str, kind: str = "evaluations") -> object | None:
    """The JSON of a file the ``index.json`` in ``root`` lists (``kind``: "evaluations", under
    ``evaluations/``, or "files", beside the index), checked against its SHA-256 there; None
    where the index does not list it. Hashes catch a damaged file, not a deliberate one: a file
    changed and re-hashed in the index passes, and only the repository's history tells it."""
    index_path = root / INDEX_FILE
    digest = _read_index(index_path)[kind].get(file)
    if digest is None:
        return None
    path = root / EVALUATIONS_DIR / file if kind == "evaluations" else root / file
    if not path.is_file():
        raise ValueError(f"{path}: missing (listed in {index_path})")
    if sha256_file(path) != digest:
        raise ValueError(f"{path}: its SHA-256 does not match {index_path}'s: altered or damaged")
    record = read_json(path)
    if kind == "evaluations":
        return check_record(file, record, path)
    if file not in FILES:
        raise ValueError(f"{index_path}: lists {file!r}, which no reader knows: {sorted(FILES)}")
    FILES[file](record, path)
    return record


def check_published(preset: str) -> int:
    """Every file published for ``preset`` (its policies, their evaluations and the explorer's
    grid, a study's measurements and ``runs.json``), read and checked as its readers check it,
    before any work: the first damaged one is refused in one line naming the file, the key and
    the value. Returns how many files were checked."""
    n = 0
    for root in published_dirs(preset):
        index_path = root / INDEX_FILE
        if not index_path.is_file():
            continue
        index = _read_index(index_path)
        for name in index["policies"]:
            read_published(root / name)
            n += 2
        for file in index["evaluations"]:
            read_listed(root, file)
            n += 1
        for file in index["files"]:
            read_listed(root, file, "files")
            n += 1
        n += 1
    return n


def read_published(folder: str | os.PathLike, expect: Mapping | None = None) -> dict:
    """The checkpoint dict of the published policy in ``folder`` (weights from its
    ``model.safetensors``, everything else from its ``config.json``), after checking both files
    against the SHA-256 of the ``index.json`` beside them. ``expect``: the "config", "seed" and
    "dataset_key" the caller needs; a policy with others is refused naming the file."""
    folder = Path(folder)
    index_path = folder.parent / INDEX_FILE
    entry = _read_index(index_path)["policies"].get(folder.name)
    if entry is None:
        raise ValueError(f"{folder}: not listed in {index_path}")
    for file, digest in entry["sha256"].items():
        path = folder / file
        if not path.is_file():
            raise ValueError(f"{path}: missing (listed in {index_path})")
        if sha256_file(path) != digest:
            raise ValueError(
                f"{path}: its SHA-256 does not match {index_path}'s: altered or damaged"
            )
    config_path = folder / CONFIG_FILE
    try:
        config = json.loads(config_path.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise ValueError(f"{config_path}: not valid JSON ({err})") from err
    if not isinstance(config, dict) or config.get("format") != PUBLISHED_FORMAT:
        raise ValueError(f"{config_path}: not a {PUBLISHED_FORMAT} policy")
    if not isinstance(config.get("checkpoint"), dict):
        raise ValueError(f"{config_path}: holds no checkpoint object")
    state = dict(config["checkpoint"])
    for key, wanted in (expect or {}).items():
        if state.get(key) != wanted:
            raise ValueError(
                f"{config_path}: its {key} {state.get(key)!r} is not the one asked for "
                f"({wanted!r}); retrain, or publish the run that matches"
            )
    weights_path = folder / WEIGHTS_FILE
    try:
        state["model"] = load_file(str(weights_path))
    except Exception as err:  # safetensors' own errors (a header that does not parse, ...)
        raise ValueError(
            f"{weights_path}: cannot be read as safetensors ({type(err).__name__}: {err})"
        ) from err
    check_contents(state, config_path)
    state["latent_commands"] = torch.tensor(state["latent_commands"], dtype=torch.float32)
    state["published"] = {"folder": str(folder), "sha256": entry["sha256"]}
    return state


def install_published(name: str, preset: str, expect: Mapping | None = None) -> Path | None:
    """The checkpoint of the published policy ``name`` (a
    :func:`~bimode_edu.learning.train.policy_dir` name) as the cache keeps it
    (``published/NAME/checkpoint.pt``, written from the checked files on first use), or None
    where no such policy is published."""
    folder = find_published(name, preset)
    if folder is None:
        return None
    state = read_published(folder, expect)
    path = cache.path("published", name) / CHECKPOINT
    if (
        finished(path)
        and load_checkpoint(path).get("published", {}).get("sha256")
        == (state["published"]["sha256"])
    ):
        return path
    _save(path, state)
    return path


#: How far (in normalised units, std) the scene's start state may lie from the training data.
MAX_START_Z = 8.0


class TrainedPolicy:
    """A finished checkpoint ready to drive the follower: model, normaliser, latent commands.

    ``predict(state, z_c)``: follower states (B, 15) and latent commands (B, S), in physical
    units, to leader chunks (B, k, 15) in physical units.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self._setup(path, *load_policy(path))

    @classmethod
    def from_parts(
        cls, model, normalizer: Normalizer, checkpoint: dict, name: object = "(in memory)"
    ) -> TrainedPolicy:
        """A policy from a model in memory (put in eval mode) and its checkpoint dict, which must
        hold the latent commands: e.g. at the end of a training run, before anything is written."""
        self = cls.__new__(cls)
        self._setup(name, model, normalizer, checkpoint)
        return self

    def _setup(self, path, model, normalizer: Normalizer, checkpoint: dict) -> None:
        self.path = path
        self.model, self.normalizer, self.checkpoint = model.eval(), normalizer, checkpoint
        self.config = self.model.config
        self.commands = np.asarray(self.checkpoint["latent_commands"], dtype=float)  # (S, 3)
        self.levels = tuple(self.checkpoint.get("levels", LEVELS))
        # A level that no training demonstration had (a run on a few chosen episodes) has no
        # command (NaN); every axis needs at least one.
        if (
            self.commands.shape != (self.config.latent_c, len(self.levels))
            or not np.isfinite(self.commands).any(axis=1).all()
        ):
            raise ValueError(
                f"{path}: latent commands {self.commands.shape} are not one value "
                f"per axis and level {self.levels}"
            )
        self.longest_demonstration_s = self.checkpoint.get("longest_demonstration_s")
        # Where a directive between the levels sits on the latent path (fidelity.directive_map);
        # a checkpoint written before the map existed interpolates the latent linearly.
        self.directive_map = self.checkpoint.get("directive_map")

    @property
    def chunk(self) -> int:
        return self.config.chunk

    def latent(self, y_temp: float, y_phys: float) -> np.ndarray:
        """z_c (S,) for a directive in [0, 1]^2 (checked): :meth:`command`."""
        return self.command(check_directive("y_temp", y_temp), check_directive("y_phys", y_phys))

    def command(self, y_temp: float, y_phys: float) -> np.ndarray:
        """z_c (S,) for a directive already checked: each directive first placed on its axis's
        latent path by the checkpoint's :func:`~bimode_edu.learning.fidelity.directive_map` (a level
        stays where it is), then piecewise-linear between the level medians (held at the
        nearest level with a command beyond the ones trained on)."""
        if self.directive_map is not None:
            grid = self.directive_map["grid"]
            y_temp = float(np.interp(y_temp, grid, self.directive_map["temporal"]))
            y_phys = float(np.interp(y_phys, grid, self.directive_map["physical"]))
        return interpolate_command(self.commands, (y_temp, y_phys), self.levels)

    @torch.no_grad()
    def predict(
        self, state: np.ndarray, z_c: np.ndarray, z_u: np.ndarray | None = None
    ) -> np.ndarray:
        """Leader chunks (B, k, 15) for follower states (B, 15) and commands z_c (B, S); z_u 0
        (the paper's inference) unless given (B, latent_u)."""
        n = self.normalizer
        s = torch.as_tensor(n.state(np.asarray(state)), dtype=torch.float32)
        z = torch.as_tensor(np.asarray(z_c), dtype=torch.float32)
        u = None if z_u is None else torch.as_tensor(np.asarray(z_u), dtype=torch.float32)
        return n.unaction(self.model.act(s, z, u).double().numpy())

    def check_scene(self, model: mujoco.MjModel, start: np.ndarray) -> None:
        """Refuse a checkpoint that does not fit the scene: joint count, and normalisation
        statistics whose angles lie outside the follower's joint range or far from the start
        state ``start`` (n, 15)."""
        index = ArmIndex.of(model)
        n_joints = index.qpos.shape[1]
        if self.config.state_dim != 3 * n_joints or self.config.action_dim != 3 * n_joints:
            raise ValueError(
                f"{self.path}: the policy's state/action sizes "
                f"{self.config.state_dim}/{self.config.action_dim} do not fit the "
                f"scene's {n_joints} joints (expected {3 * n_joints})"
            )
        check_normalizer_fits(self.normalizer, joint_limits(model, index)[1], start, self.path)


def check_normalizer_fits(
    normalizer: Normalizer, limits: np.ndarray, start: np.ndarray, name: object = "checkpoint"
) -> None:
    """Raise if the mean angle of any joint lies outside ``limits`` (5, 2) rad, or the start
    state (n, 15) is more than :data:`MAX_START_Z` standard deviations from the training mean."""
    mean = normalizer.state_mean[:N_JOINTS]
    for j, (m, (lo, hi)) in enumerate(zip(mean, limits, strict=True)):
        if not lo <= m <= hi:
            raise ValueError(
                f"{name}: normalisation mean of Joint{j + 1} is {m:.3f} rad, outside "
                f"the scene's range [{lo:.3f}, {hi:.3f}] rad: trained on another "
                "robot or task"
            )
    z = np.abs(normalizer.state(np.asarray(start)))
    if (z > MAX_START_Z).any():
        e, d = np.unravel_index(int(np.argmax(z)), z.shape)
        raise ValueError(
            f"{name}: the scene's start state lies {z[e, d]:.1f} std from the "
            f"training data in state dimension {d} (more than {MAX_START_Z:g}): the "
            "normalisation does not fit this scene"
        )
