"""Shared fixtures: the teleoperation experiments are run once per test session."""

from __future__ import annotations

import pytest

from bimode_edu import teleop


@pytest.fixture(scope="session")
def free_run() -> teleop.TeleopRun:
    return teleop.free_motion(duration=3.0)


@pytest.fixture(scope="session")
def press_run() -> teleop.TeleopRun:
    return teleop.press(duration=3.0, push=2.0)
