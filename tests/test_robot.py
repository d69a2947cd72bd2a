"""The MJCF: published kinematics and inertia, limits, simulator settings, and asset shipping."""

from __future__ import annotations

import zipfile

import mujoco
import numpy as np
import pytest

from bimode_edu.control.robot import (
    ARMS,
    JOINT_NAMES,
    TORQUE_LIMIT,
    ArmIndex,
    asset_dir,
    asset_path,
    load_model,
    set_arm_pose,
)

G = 9.81
# Published masses (kg) and centre-of-mass x offsets (m) from each pitch joint at the home pose.
LINK3 = (0.1385, 0.0103)  # about Joint2
LINK4 = (0.1327, 0.024 + 0.0909)
LINK5 = (0.1433, 0.024 + 0.124 + 0.0442)
FINGERS = (2 * 0.032, 0.024 + 0.124 + 0.0817 + 0.02)
PINION = (0.001, 0.024 + 0.124 + 0.07)  # the gripper servo's shaft body


def test_scene_settings():
    m = load_model()
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    idx = ArmIndex.of(m)
    assert idx.qpos.shape == (2, 5)
    np.testing.assert_allclose(m.actuator_ctrlrange[idx.actuator.ravel()], [[-4.1, 4.1]] * 10)
    # The controller's saturation is the actuators' range: a command beyond it would be clipped
    # by MuJoCo where the recorded tau_ref says otherwise.
    np.testing.assert_allclose(
        m.actuator_ctrlrange[idx.actuator.ravel()], TORQUE_LIMIT * np.array([[-1, 1]] * 10)
    )
    arm = m.dof_armature[idx.dof]
    assert ((arm >= 1e-3) & (arm <= 1e-2)).all(), "armature should be a geared motor's"


def test_joint_limits_are_published():
    m = load_model()
    expected = {
        "joint1": (-3.14159, 3.14159),
        "joint2": (-1.5, 1.5),
        "joint3": (-1.5, 1.4),
        "joint4": (-1.7, 1.97),
    }
    for arm in ARMS:
        for joint, rng in expected.items():
            np.testing.assert_allclose(m.joint(f"{arm}/{joint}").range, rng, atol=1e-5)


def test_kinematics_shoulder_height_and_reach():
    m = load_model()
    d = mujoco.MjData(m)
    idx = ArmIndex.of(m)
    set_arm_pose(m, d, idx, np.zeros((2, 5)))
    follower_link3 = d.body("follower/link3").xpos
    np.testing.assert_allclose(follower_link3, [0.012, 0, 0.0765], atol=1e-9)
    tip = d.site_xpos[idx.ee_site[1]]
    np.testing.assert_allclose(tip, [0.012 + 0.024 + 0.124 + 0.126, 0, 0.0765 + 0.128], atol=1e-9)


def _home_gravity(model):
    d = mujoco.MjData(model)
    idx = ArmIndex.of(model)
    set_arm_pose(model, d, idx, np.zeros((2, 5)))
    return d.qfrc_bias[idx.dof[1]]


def test_home_gravity_matches_the_published_masses():
    """qfrc_bias at the home pose equals sum m g x over the links beyond each joint."""
    tau = _home_gravity(load_model())
    j2 = -G * sum(m * x for m, x in (LINK3, LINK4, LINK5, FINGERS, PINION))
    j3 = -G * sum(m * (x - 0.024) for m, x in (LINK4, LINK5, FINGERS, PINION))
    assert tau[1] == pytest.approx(j2, abs=1e-6)
    assert tau[2] == pytest.approx(j3, abs=1e-6)
    assert abs(tau[0]) < 1e-9 and abs(tau[4]) < 1e-9  # yaw and gripper carry no gravity


def test_home_gravity_without_fingers_is_the_design_sanity_value():
    """The design brief's sanity values at home, -0.44 / -0.36 Nm on Joint2 / Joint3, count links
    2-5 only (the fingers add about 0.15 Nm)."""
    m = load_model()
    for arm in ARMS:
        for finger in ("finger_l", "finger_r"):
            body = m.body(f"{arm}/{finger}").id
            m.body_mass[body] = 0.0
            m.body_inertia[body] = 0.0
            # A massless finger's slide joint would make the mass matrix singular (MuJoCo warns,
            # into MUJOCO_LOG.TXT); armature keeps it regular and exerts no gravity torque.
            m.dof_armature[m.body_dofadr[body]] = 1e-6
    tau = _home_gravity(m)
    assert tau[1] == pytest.approx(-0.44, abs=0.01)
    assert tau[2] == pytest.approx(-0.36, abs=0.01)


def test_fingers_follow_joint5():
    m = load_model()
    d = mujoco.MjData(m)
    idx = ArmIndex.of(m)
    q = np.zeros((2, 5))
    q[:, 4] = 0.8
    set_arm_pose(m, d, idx, q)
    assert d.joint("follower/finger_l").qpos[0] == pytest.approx(0.015 * 0.8)
    assert d.joint("leader/finger_r").qpos[0] == pytest.approx(0.015 * 0.8)


def test_asset_lookup_errors_name_the_file():
    assert (asset_dir() / "omx_arm.xml").is_file()
    with pytest.raises(FileNotFoundError, match=r"no_such_scene\.xml"):
        asset_path("no_such_scene.xml")


def test_joint_names_are_the_papers():
    assert JOINT_NAMES == ("joint1", "joint2", "joint3", "joint4", "joint5")


@pytest.mark.slow
def test_wheel_ships_the_assets(tmp_path):
    """A non-editable install must find the MJCF: the wheel carries it as bimode_edu/assets."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    if not (root / "pyproject.toml").is_file():
        pytest.skip("not running from a source checkout")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(root),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
        ],
        check=True,
    )
    (wheel,) = tmp_path.glob("bimode_edu-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "bimode_edu/assets/omx_arm.xml" in names
    assert "bimode_edu/assets/bilateral_scene.xml" in names
