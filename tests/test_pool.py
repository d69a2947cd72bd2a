"""Independent jobs in worker processes (bimode_edu.runtime.pool): results equal a run alone,
progress reaches the parent's bar, errors surface in the parent."""

from __future__ import annotations

import pytest
import torch

from bimode_edu.learning.model import PolicyConfig
from bimode_edu.learning.policy import load_checkpoint
from bimode_edu.learning.train import train
from bimode_edu.runtime.pool import THREADS, Job, run_jobs, torch_threads


class Bar:
    """Stands in for a tqdm bar: remembers every count and postfix it was shown."""

    desc = "stage"

    def __init__(self) -> None:
        self.n, self.counts, self.postfixes, self.lines = 0, [], [], []

    def write(self, line: str) -> None:
        self.lines.append(line)

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self.postfixes.append(text)

    def refresh(self) -> None:
        self.counts.append(self.n)


def test_a_training_in_the_pool_equals_the_same_training_alone(small, tmp_path):
    config = PolicyConfig.named("bimode", "quick", steps=30)
    jobs = [
        Job(
            f"seed {s}",
            train,
            (config, str(small), str(tmp_path / f"pool-{s}"), s),
            size=config.steps,
        )
        for s in (0, 1)
    ]
    bar = Bar()
    pooled = run_jobs(jobs, workers=2, bar=bar)
    with torch_threads(2):  # the caller's thread count does not leak into a run
        alone = train(config, small, tmp_path / "alone-0", seed=0, progress=False)
    a, b = load_checkpoint(pooled["seed 0"])["model"], load_checkpoint(alone)["model"]
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    other = load_checkpoint(pooled["seed 1"])["model"]
    assert not all(torch.equal(a[k], other[k]) for k in a)  # the seed does matter
    assert bar.counts[-1] == 2 * config.steps  # progress came back from the workers
    assert any("seed 0" in p for p in bar.postfixes)


def test_in_process_jobs_run_with_the_canonical_thread_count():
    results = run_jobs([Job("threads", _threads)], workers=1)
    assert results == {"threads": THREADS}


def _threads(report=None) -> int:
    return torch.get_num_threads()


def test_a_failing_job_raises_in_the_parent(tmp_path):
    config = PolicyConfig.named("bimode", "quick", steps=5)
    missing = tmp_path / "no-dataset"
    jobs = [
        Job(f"seed {s}", train, (config, str(missing), str(tmp_path / f"o{s}"), s)) for s in (0, 1)
    ]
    with pytest.raises(ValueError, match="no manifest"):
        run_jobs(jobs, workers=2)
    with pytest.raises(ValueError, match="workers = 0"):
        run_jobs(jobs, workers=0)
    with pytest.raises(ValueError, match="unique"):
        run_jobs([jobs[0], jobs[0]], workers=1)
