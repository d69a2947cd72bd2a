"""The cache: where artefacts are kept, which format each kind is written in, their keys, and
the one way an artefact is made (:func:`ensure`).

The cache (``$BIMODE_EDU_CACHE`` or ``~/.cache/bimode-edu``) holds one folder per kind:
``datasets/KEY/`` (episode files, manifest, reference lines), ``policies/NAME-PRESET-KEY/``
(checkpoint and loss log), ``published/NAME-PRESET-KEY/`` (a published policy's checkpoint, as
loaded), ``evaluations/KEY-KIND.json`` (and showcase folders), ``results/`` (what
notebooks 07 and 08 write) and ``locks/``. Each key hashes everything its artefact depends on, the
format tag included: bumping a tag below makes the artefacts of the old format unreachable
instead of misread.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .files import file_lock, plain
from .settings import announce

CACHE_ENV = "BIMODE_EDU_CACHE"

#: One HDF5 file per demonstration (:mod:`~bimode_edu.data.storage`).
EPISODE_FORMAT = "bimode-edu-episode/1"
#: A collected dataset's ``manifest.json`` (:mod:`~bimode_edu.data.collect`), collected with
#: :mod:`~bimode_edu.runtime.repeatable`'s arithmetic.
DATASET_FORMAT = "bimode-edu-dataset/2"
#: A training checkpoint (:mod:`~bimode_edu.learning.train`).
CHECKPOINT_FORMAT = "bimode-edu-policy/4"
#: A published policy: ``model.safetensors`` (weights only) + ``config.json`` (everything else a
#: finished checkpoint holds but its training state), listed with their SHA-256 in ``index.json``.
PUBLISHED_FORMAT = "bimode-edu-published-policy/1"
#: One checkpoint's cached evaluation (:mod:`~bimode_edu.evaluation.protocol`).
EVALUATION_FORMAT = "bimode-edu-evaluation/2"
#: The recorded rollouts behind the results' pages (:mod:`~bimode_edu.experiment.reproduce`).
SHOWCASE_FORMAT = "bimode-edu-showcase/2"


def cache_root() -> Path:
    """The cache folder: ``$BIMODE_EDU_CACHE`` or ``~/.cache/bimode-edu``."""
    return Path(os.environ.get(CACHE_ENV, Path.home() / ".cache" / "bimode-edu"))


def cache_dir(kind: str) -> Path:
    """The cache's folder for one kind of artefact ("datasets", "policies", "evaluations",
    "results", "locks")."""
    return cache_root() / kind


def digest(description: Any) -> str:
    """The key of an artefact: the first 16 hex digits of the SHA-256 of its description's JSON
    (keys sorted, numpy and torch values as plain numbers), the same on every machine.

    Keys name a *recipe* (what an artefact is made from); the content digests beside them name
    what a recipe produced: a file's :func:`~bimode_edu.runtime.files.sha256_file`, a dataset's
    recorded numbers (``Demonstrations.digest``) and a policy's behaviour
    (:func:`~bimode_edu.learning.policy.policy_digest`)."""
    text = json.dumps(plain(description), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def path(kind: str, name: str) -> Path:
    """Where the cache keeps the artefact ``name`` of ``kind`` (a file or a folder)."""
    return cache_dir(kind) / name


@contextmanager
def lock(kind: str, name: str, what: str | None = None) -> Iterator[None]:
    """Hold the cache's lock of one artefact (or of any folder, ``name`` its path) for the block:
    two processes making it take turns, and the second finds the first's work. ``what`` is said
    once if it has to wait."""
    where = cache_dir("locks") / f"{kind}-{digest(str(name))}.lock"
    waiting = (lambda: announce(f"another process is making {what}; waiting")) if what else None
    with file_lock(where, waiting=waiting):
        yield


def ensure(
    kind: str, name: str, make: Callable[[Path], object], ready: Callable[[Path], bool]
) -> Path:
    """The artefact ``name`` of ``kind``, made if it is not ready yet: ``ready(path)`` says
    whether it is, ``make(path)`` makes it (writing atomically, or resumably in place). Under the
    artefact's lock, so that a second process waits for the first and then reuses its work."""
    target = path(kind, name)
    if ready(target):
        return target
    with lock(kind, name, what=str(target)):
        if not ready(target):
            make(target)
    return target
