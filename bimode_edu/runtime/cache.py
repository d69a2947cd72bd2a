"""Where the artefacts are kept and which format each kind is written in.

The cache (``$BIMODE_EDU_CACHE`` or ``~/.cache/bimode-edu``) holds one folder per kind:
``datasets/KEY/`` (episode files, manifest, reference lines), ``policies/NAME-PRESET-KEY/``
(checkpoint and loss log), ``published/NAME-PRESET-KEY/`` (a published policy's checkpoint, as
loaded), ``evaluations/KEY-KIND.json`` (and showcase folders), ``results/`` (what
notebooks 07 and 08 write) and ``locks/``. Each key hashes everything its artefact depends on, the
format tag included: bumping a tag below makes the artefacts of the old format unreachable
instead of misread.
"""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "BIMODE_EDU_CACHE"

#: One HDF5 file per demonstration (:mod:`~bimode_edu.data.storage`).
EPISODE_FORMAT = "bimode-edu-episode/1"
#: A collected dataset's ``manifest.json`` (:mod:`~bimode_edu.data.collect`); 2: collected with
#: :mod:`~bimode_edu.runtime.repeatable`'s arithmetic, the same bytes on every x86-64 CPU.
DATASET_FORMAT = "bimode-edu-dataset/2"
#: A training checkpoint (:mod:`~bimode_edu.learning.train`); 4: the decoder stream starts from its
# queries.
CHECKPOINT_FORMAT = "bimode-edu-policy/4"
#: A published policy: ``model.safetensors`` (weights only) + ``config.json`` (everything else a
#: finished checkpoint holds but its training state), listed with their SHA-256 in ``index.json``.
PUBLISHED_FORMAT = "bimode-edu-published-policy/1"
#: One checkpoint's cached evaluation (:mod:`~bimode_edu.evaluation.protocol`).
EVALUATION_FORMAT = "bimode-edu-evaluation/2"
#: The recorded rollouts behind the results' meshcat pages
# (:mod:`~bimode_edu.experiment.reproduce`).
SHOWCASE_FORMAT = "bimode-edu-showcase/2"


def cache_root() -> Path:
    """The cache folder: ``$BIMODE_EDU_CACHE`` or ``~/.cache/bimode-edu``."""
    return Path(os.environ.get(CACHE_ENV, Path.home() / ".cache" / "bimode-edu"))


def cache_dir(kind: str) -> Path:
    """The cache's folder for one kind of artefact ("datasets", "policies", "evaluations",
    "results", "locks")."""
    return cache_root() / kind
