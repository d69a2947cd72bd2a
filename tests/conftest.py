"""Shared fixtures: the teleoperation experiments are run once per test session."""

from __future__ import annotations

import os

import pytest

from bimode_edu.control import teleop


@pytest.fixture(scope="session", autouse=True)
def _run_outside_the_repository(tmp_path_factory):
    """Every test runs in a temporary folder, so that whatever it writes by a relative path (a
    command's default ``out/``, MuJoCo's ``MUJOCO_LOG.TXT``) never lands in the repository."""
    before = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    os.chdir(before)


@pytest.fixture(scope="session")
def free_run() -> teleop.TeleopRun:
    return teleop.free_motion(duration=3.0)


@pytest.fixture(scope="session")
def press_run() -> teleop.TeleopRun:
    return teleop.press(duration=3.0, push=2.0)


@pytest.fixture(scope="session")
def demo_grid():
    """9 conditions x 3 seeds of wiping demonstrations, with their features (about 20 s)."""
    from bimode_edu.task.episode import run_grid
    from bimode_edu.task.metrics import detect_strokes, physical_feature, temporal_feature

    episodes = run_grid(seeds=(0, 1, 2), fps=5.0)
    rows = []
    for ep in episodes:
        strokes = detect_strokes(ep.time, ep.theta[:, 1, 0])
        rows.append(
            {
                "y_temp": ep.plan.y_temp,
                "y_phys": ep.plan.y_phys,
                "seed": ep.seed,
                "strokes": strokes,
                "temporal": temporal_feature(strokes),
                "physical": physical_feature(ep.time, ep.tau[:, 1], strokes),
                "episode": ep,
            }
        )
    return rows


@pytest.fixture(scope="session")
def small(tmp_path_factory):
    """A dataset of one demonstration per condition (9), collected by two worker processes."""
    from bimode_edu.data.collect import collect

    root = tmp_path_factory.mktemp("demos")
    collect(root, demos_per_condition=1, seed=0, jobs=2, progress=False)
    return root


@pytest.fixture(scope="session")
def quick_run(small, tmp_path_factory):
    """(config, checkpoint path) of a 40-step quick-preset Bi-MoDe run on ``small``."""
    from bimode_edu.learning.model import PolicyConfig
    from bimode_edu.learning.train import train

    out = tmp_path_factory.mktemp("run")
    config = PolicyConfig.named("bimode", "quick", steps=40)
    return config, train(config, small, out, seed=0, progress=False, checkpoint_every=10)
