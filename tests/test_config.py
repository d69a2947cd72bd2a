"""BilateralConfig: every bad value is rejected with the field and the allowed range named."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bimode_edu.control.bilateral import BilateralConfig

NYQUIST = math.pi / 0.001


@pytest.mark.parametrize("name", ["kp", "kd", "dob_cutoff", "rfob_cutoff", "velocity_cutoff"])
def test_negative_gain_or_cutoff_is_rejected(name):
    with pytest.raises(ValueError, match=rf"BilateralConfig\.{name} = -1"):
        BilateralConfig(**{name: -1.0})


def test_negative_force_gain_is_rejected_but_zero_is_allowed():
    with pytest.raises(ValueError, match=r"kf = -0.5: expected >= 0"):
        BilateralConfig(kf=-0.5)
    assert BilateralConfig(kf=0.0).per_joint("kf").tolist() == [0.0] * 5


def test_cutoff_above_nyquist_is_rejected_with_the_limit():
    with pytest.raises(ValueError, match=r"dob_cutoff = 4000 rad/s.*Nyquist limit pi/dt = 3141\.6"):
        BilateralConfig(dob_cutoff=4000.0)


def test_nyquist_follows_the_period():
    BilateralConfig(dt=0.0005, rfob_cutoff=4000.0)  # 2 kHz loop: Nyquist 6283 rad/s
    with pytest.raises(ValueError, match="6283"):
        BilateralConfig(dt=0.0005, rfob_cutoff=7000.0)


def test_unknown_joint_name_is_rejected_with_the_allowed_names():
    with pytest.raises(ValueError, match=r"kp: unknown joint name\(s\) \['joint9'\].*joint1"):
        BilateralConfig(kp={"joint9": 100.0})


def test_per_joint_mapping_fills_defaults():
    cfg = BilateralConfig(kp={"joint2": 250.0})
    np.testing.assert_allclose(cfg.per_joint("kp"), [400, 250, 400, 400, 400])
    with pytest.raises(ValueError, match=r"kd\['joint3'\] = -2"):
        BilateralConfig(kd={"joint3": -2.0})


def test_non_numbers_and_nan_are_rejected():
    with pytest.raises(TypeError, match="kp = 'fast': expected a number"):
        BilateralConfig(kp="fast")
    with pytest.raises(ValueError, match="kd = nan"):
        BilateralConfig(kd=float("nan"))
    with pytest.raises(ValueError, match="torque_limit"):
        BilateralConfig(torque_limit=0.0)


def test_unknown_per_joint_field():
    with pytest.raises(KeyError, match="torque_limit"):
        BilateralConfig().per_joint("torque_limit")


@given(st.floats(min_value=1e-3, max_value=NYQUIST * 0.999))
def test_any_cutoff_below_nyquist_is_accepted(g):
    assert BilateralConfig(velocity_cutoff=g).per_joint("velocity_cutoff")[0] == g


@given(st.floats(min_value=NYQUIST, max_value=1e9))
def test_any_cutoff_at_or_above_nyquist_is_rejected(g):
    with pytest.raises(ValueError, match="Nyquist"):
        BilateralConfig(velocity_cutoff=g)
