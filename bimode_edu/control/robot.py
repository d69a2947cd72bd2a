"""The simulated OpenManipulator-X pair: asset lookup, published constants, and index maps.

Everything that names a joint, a dof or an actuator of the MuJoCo scene lives here, so the
controller and the simulator work on plain index arrays shaped ``(2, 5)`` (arm, joint).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from ..runtime.files import PACKAGE

#: The five measured and driven joints of one arm, in order (Joint5 is the gripper servo).
JOINT_NAMES: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5")
#: The two arms, in the order used on every ``(..., 2, 5)`` array: index 0 leader, 1 follower.
ARMS: tuple[str, ...] = ("leader", "follower")
N_JOINTS = len(JOINT_NAMES)

#: Dynamixel XM430-W350 stall torque at 12 V (Nm); the actuators' ctrlrange in the MJCF.
TORQUE_LIMIT = 4.1
#: XM430-W350 no-load speed, 46 rpm (rad/s): faster than this the simulation is not physical.
SPEED_LIMIT = 46 * 2 * np.pi / 60
#: XM430 encoder: 4096 counts per revolution (rad per count).
ENCODER_RESOLUTION = 2 * np.pi / 4096
#: The home pose (rad): every joint at zero, arm stretched forward and up (ROBOTIS convention).
HOME = np.zeros(N_JOINTS)


def asset_dir() -> Path:
    """The MJCF folder: inside the installed package, or ``assets/`` of a source checkout."""
    here = PACKAGE
    for candidate in (here / "assets", here.parent / "assets"):
        if (candidate / "omx_arm.xml").is_file():
            return candidate
    raise FileNotFoundError(
        f"bimode_edu assets not found in {here / 'assets'} or {here.parent / 'assets'}; "
        "reinstall the package (the wheel ships them as bimode_edu/assets)"
    )


def asset_path(name: str) -> Path:
    """Path of one asset file by name, e.g. ``asset_path("bilateral_scene.xml")``."""
    path = asset_dir() / name
    if not path.is_file():
        available = sorted(p.name for p in asset_dir().glob("*.xml"))
        raise FileNotFoundError(f"no asset named {name!r}; available: {available}")
    return path


#: A scene mounts a tool at a site with ``<text name="mount:TOOL.xml" data="SITE"/>``.
MOUNT_PREFIX = "mount:"


def _mount_tools(spec: mujoco.MjSpec) -> None:
    """Attach the tool files a scene's ``<custom>`` section names, each at its site.

    MJCF's ``<attach>`` cannot reach inside an arm that is itself attached (e.g. to put the cleaner
    in the follower's gripper), so the scene declares the mount and MjSpec performs it.
    """
    for text in list(spec.texts):
        if not text.name.startswith(MOUNT_PREFIX):
            continue
        tool, site_name = text.name[len(MOUNT_PREFIX) :], text.data.strip()
        site = spec.site(site_name)
        if site is None:
            raise ValueError(f"scene mounts {tool!r} at site {site_name!r}, which it does not have")
        prefix = site_name.rsplit("/", 1)[0] + "/" if "/" in site_name else ""
        spec.attach(mujoco.MjSpec.from_file(str(asset_path(tool))), prefix=prefix, site=site)
        spec.delete(text)


@lru_cache(maxsize=8)
def _compiled(name: str) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(asset_path(name)))
    _mount_tools(spec)
    return spec.compile()


def load_model(name: str = "bilateral_scene.xml") -> mujoco.MjModel:
    """Compile a scene once; hand out copies (an ``MjModel`` is mutable: each caller owns one)."""
    return _compiled(name).__copy__()


@dataclass(frozen=True)
class ArmIndex:
    """Where both arms' five joints live in a scene's arrays, each index array shaped (2, 5)."""

    qpos: np.ndarray  # (2, 5) indices into data.qpos
    dof: np.ndarray  # (2, 5) indices into data.qvel / qfrc_*
    actuator: np.ndarray  # (2, 5) indices into data.ctrl
    body: np.ndarray  # (2, 5) the body each joint moves
    ee_site: tuple[int, int]  # end-effector site of each arm

    @classmethod
    def of(cls, model: mujoco.MjModel) -> ArmIndex:
        """Look the indices up by name ("leader/joint1", ...); fails loudly on a different scene."""
        qpos, dof, act, body = (np.zeros((2, N_JOINTS), dtype=np.intp) for _ in range(4))
        for a, arm in enumerate(ARMS):
            for j, joint in enumerate(JOINT_NAMES):
                name = f"{arm}/{joint}"
                jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
                aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
                if jid < 0 or aid < 0:
                    raise ValueError(f"scene has no joint/actuator named {name!r}")
                qpos[a, j] = model.jnt_qposadr[jid]
                dof[a, j] = model.jnt_dofadr[jid]
                act[a, j] = aid
                body[a, j] = model.jnt_bodyid[jid]
        sites = tuple(
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{arm}/ee") for arm in ARMS
        )
        return cls(qpos, dof, act, body, sites)  # type: ignore[arg-type]


def joint_limits(model: mujoco.MjModel, index: ArmIndex) -> np.ndarray:
    """Joint ranges (rad) of both arms, shaped (2, 5, 2): [..., 0] lower, [..., 1] upper."""
    jids = np.array([[model.dof_jntid[d] for d in arm] for arm in index.dof])
    return model.jnt_range[jids]


def set_arm_pose(
    model: mujoco.MjModel, data: mujoco.MjData, index: ArmIndex, q: np.ndarray
) -> None:
    """Place both arms at joint angles ``q`` (2, 5) rad, at rest, fingers consistent with Joint5."""
    q = np.asarray(q, dtype=float).reshape(2, N_JOINTS)
    mujoco.mj_resetData(model, data)
    data.qpos[index.qpos] = q
    # The finger slides follow Joint5 through the rack-and-pinion equality (finger = c1 * q5).
    for e in range(model.neq):
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT:
            j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
            c = model.eq_data[e]
            data.qpos[model.jnt_qposadr[j1]] = c[0] + c[1] * data.qpos[model.jnt_qposadr[j2]]
    mujoco.mj_forward(model, data)
