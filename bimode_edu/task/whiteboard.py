"""The whiteboard task: the board, the wiping poses, the ink, and the pad's contact and friction.

The board lies flat in front of the follower (``assets/wiping_scene.xml`` says why there). A stroke
sweeps Joint1 at a constant radius with the gripper pointing straight down, so Joint2-4 hold one
posture along the whole path and the press loads Joint2/Joint3. Ink is a fixed set of marker dots
in the swept band; a dot is wiped when the felt pad covers it while the pad touches the board.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from ..control.kinematics import solve_ik
from ..control.robot import ArmIndex, load_model

SCENE = "wiping_scene.xml"
#: The tool points straight down: pitch q2 + q3 + q4 (rad) of the gripper axis below horizontal.
TOOL_PITCH = np.pi / 2
#: Radius (m) of the stroke's arc about Joint1's axis, and its nominal half-sweep of Joint1 (rad).
STROKE_RADIUS = 0.19
STROKE_AMPLITUDE = 0.45
#: Height (m) of the pad above the board at rest before the operator lowers it.
HOVER_HEIGHT = 0.015
#: A pad counts as touching the board when the normal force exceeds this (N).
CONTACT_THRESHOLD = 0.02
#: Slip speed (m/s) below which the pad's Coulomb friction is regularised into a steep drag.
FRICTION_VEPS = 0.005
#: Ticks between ink checks.
INK_EVERY = 4
#: The ink: dots on the board in the band the pad sweeps (radius +-, angle +-), fixed layout.
INK_BAND = 0.022  # m, half-width of the inked band about the stroke's radius
INK_HALF_ANGLE = 0.40  # rad
INK_DOT_RADIUS = 0.003  # m
INK_SPACING = 0.005  # m between dots along a scribble
INK_SCRIBBLES = 9
INK_LAYOUT_SEED = 20260312  # the board's content, the same in every trial


@dataclass(frozen=True)
class TaskGeometry:
    """Indices and dimensions of one compiled wiping scene, looked up by name."""

    surface_z: float  # m, height of the board's top face
    board_geom: int
    pad_geom: int  # the pad's box (its footprint wipes the ink)
    cleaner_geoms: tuple[int, ...]  # every colliding geom of the cleaner
    pad_site: int
    pad_half_width: float  # m, across the sweep (pad's local y)
    pad_half_length: float  # m, along the radius (pad's local z)
    board_center: np.ndarray  # (3,) m
    board_half: np.ndarray  # (2,) m, half extents in x and y
    axis: np.ndarray  # (2,) m, where the follower's Joint1 axis meets the table (x, y)

    def roles(self, ngeom: int) -> np.ndarray:
        """(ngeom,) int: 1 for the cleaner's colliding geoms, 2 for the board, 0 otherwise."""
        role = np.zeros(ngeom, dtype=np.int64)
        role[list(self.cleaner_geoms)] = 1
        role[self.board_geom] = 2
        return role

    @classmethod
    def of(cls, model: mujoco.MjModel) -> TaskGeometry:
        def lookup(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise ValueError(f"scene has no {kind.name[6:].lower()} named {name!r}")
            return i

        board = lookup(mujoco.mjtObj.mjOBJ_GEOM, "board")
        pad = lookup(mujoco.mjtObj.mjOBJ_GEOM, "follower/pad")
        cleaner = lookup(mujoco.mjtObj.mjOBJ_BODY, "follower/cleaner")
        colliding = tuple(
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == cleaner and model.geom_contype[g] != 0
        )
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        center = data.geom_xpos[board].copy()
        return cls(
            surface_z=float(center[2] + model.geom_size[board, 2]),
            board_geom=board,
            pad_geom=pad,
            cleaner_geoms=colliding,
            pad_site=lookup(mujoco.mjtObj.mjOBJ_SITE, "follower/pad"),
            pad_half_width=float(model.geom_size[pad, 1]),
            pad_half_length=float(model.geom_size[pad, 2]),
            board_center=center,
            board_half=model.geom_size[board, :2].copy(),
            axis=data.xpos[lookup(mujoco.mjtObj.mjOBJ_BODY, "follower/link2")][:2].copy(),
        )


@lru_cache(maxsize=16)
def _posture(radius: float, height: float) -> tuple[float, ...]:
    model = load_model(SCENE)
    index, geom = ArmIndex.of(model), TaskGeometry.of(model)
    target = np.array([geom.axis[0] + radius, geom.axis[1], geom.surface_z + height])
    q = solve_ik(
        model,
        index,
        target,
        np.array([0.0, 0.3, 0.0, 1.2, 0.0]),
        pitch=TOOL_PITCH,
        site=geom.pad_site,
    )
    return tuple(q)


def wiping_pose(joint1: float, radius: float = STROKE_RADIUS, height: float = 0.0) -> np.ndarray:
    """Joint angles (5,) rad with the pad's face centre ``height`` m above the board, ``radius`` m
    from Joint1's axis.

    The tool is vertical, so the pose is Joint1 = ``joint1`` on top of one posture of Joint2-4 (the
    arm is symmetric about Joint1's axis); Joint5 (the gripper) stays at 0.
    """
    q = np.array(_posture(round(float(radius), 6), round(float(height), 6)))
    q[0] = joint1
    return q


def ink_layout(geom: TaskGeometry | None = None) -> np.ndarray:
    """World positions (N, 3) m of the ink dots: marker scribbles across the swept band."""
    geom = geom or TaskGeometry.of(load_model(SCENE))
    rng = np.random.default_rng(INK_LAYOUT_SEED)
    (r0, r1), half = (STROKE_RADIUS - INK_BAND, STROKE_RADIUS + INK_BAND), INK_HALF_ANGLE
    dots = []
    for k in range(INK_SCRIBBLES):
        # Each scribble runs across the band's angle range at a wavering radius (a marker line).
        lo = -half + (2 * half) * k / INK_SCRIBBLES
        span = 2 * half / INK_SCRIBBLES * rng.uniform(1.5, 2.5)
        angles = np.linspace(lo, min(lo + span, half), 64)
        u = np.linspace(0.0, 1.0, len(angles))
        wave = sum(
            rng.uniform(0.15, 0.35)
            * np.sin(2 * np.pi * rng.uniform(1.0, 3.0) * u + rng.uniform(0, 6.3))
            for _ in range(2)
        )
        radii = 0.5 * (r0 + r1) + 0.5 * (r1 - r0) * np.clip(wave / 0.7, -1.0, 1.0)
        pts = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)
        # Resample at a constant spacing along the curve.
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        s = np.arange(0.0, arc[-1], INK_SPACING)
        dots.append(np.stack([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])], 1))
    xy = np.concatenate(dots) + geom.axis  # angles and radii are about Joint1's axis
    return np.column_stack([xy, np.full(len(xy), geom.surface_z)])


class Ink:
    """Which ink dots remain on each environment's board, shaped (n_envs, N) bool.

    :meth:`wipe` removes the dots under the pad's footprint in the environments whose pad touches
    the board; ``fraction_wiped`` is the measurable outcome of a trial.
    """

    def __init__(self, geom: TaskGeometry, n_envs: int = 1, dots: np.ndarray | None = None):
        self.geom = geom
        self.dots = ink_layout(geom) if dots is None else np.asarray(dots, dtype=float)
        self._dots_t = np.ascontiguousarray(self.dots.T)  # (3, N): one row per coordinate
        self.remaining = np.ones((n_envs, len(self.dots)), dtype=bool)

    def reset(self) -> None:
        self.remaining[...] = True

    def wipe(self, envs: list[int], datas: list[mujoco.MjData]) -> None:
        """Erase the dots under the pads of environments ``envs`` (call only for those whose pad
        touches the board); ``datas``: every environment's data."""
        g, envs = self.geom, list(envs)
        pos = np.array([datas[e].geom_xpos[g.pad_geom] for e in envs])  # (E, 3) m
        rot = np.array([datas[e].geom_xmat[g.pad_geom] for e in envs])  # (E, 9): R row by row
        # The dots' y and z in the pad's frame, (dot - pad) @ R[:, 1:3], summed over x, y, z in
        # that order in elementwise operations: not BLAS, whose kernels round per CPU, and the
        # same bits for an environment in any batch.
        o = [self._dots_t[i][None, :] - pos[:, i : i + 1] for i in range(3)]  # 3 x (E, N)
        local_y = o[0] * rot[:, 1:2] + o[1] * rot[:, 4:5] + o[2] * rot[:, 7:8]
        local_z = o[0] * rot[:, 2:3] + o[1] * rot[:, 5:6] + o[2] * rot[:, 8:9]
        under = (np.abs(local_y) <= g.pad_half_width) & (np.abs(local_z) <= g.pad_half_length)
        self.remaining[envs] &= ~under

    @property
    def fraction_wiped(self) -> np.ndarray:
        """(n_envs,) share of the dots wiped so far."""
        return 1.0 - self.remaining.mean(axis=1)


def pad_normal_force(
    data: mujoco.MjData, geom: TaskGeometry, role: np.ndarray | None = None
) -> float:
    """Normal force (N) between the cleaner and the board, from the constraint solver.

    ``role`` (ngeom,) marks cleaner geoms 1 and the board 2 (see :meth:`TaskGeometry.roles`).
    """
    if data.ncon == 0:
        return 0.0
    role = geom.roles(len(data.geom_xpos)) if role is None else role
    codes = role[data.contact.geom]  # (ncon, 2)
    rows = codes[:, 0] * codes[:, 1] == 2  # one cleaner geom and the board
    if not rows.any():
        return 0.0
    # condim 1: each contact has one constraint row, its normal force (>= 0).
    return float(data.efc_force[data.contact.efc_address[rows]].sum())


class BoardContact:
    """The pad on the board in every environment of a sim: normal force, friction, and the ink.

    Call :meth:`update` after every physics step. It reads the normal force N from the solver,
    applies Coulomb friction on the pad for the next step, and wipes the ink under a touching pad.

    Why the friction is ours: MuJoCo's convex soft contact lets a *sliding* contact separate
    (the solver trades normal against tangential residual, roughly v_n ~ mu |v_t|), which makes
    the pad hop on the board at about 250 Hz and lose contact on half the ticks
    (``tests/test_whiteboard.py`` keeps the evidence). So the MuJoCo contact is frictionless
    (condim 1) and the friction is regularised Coulomb at the pad's face centre:

        F_t = -mu N v_t / sqrt(|v_t|^2 + v_eps^2)

    with mu from the pad/board geoms (the larger of the two, as MuJoCo combines them) and
    v_eps = ``FRICTION_VEPS``: below that slip speed friction acts as a steep viscous drag.
    """

    def __init__(self, sim, ink: bool = True) -> None:
        model = sim.model
        self.geom = TaskGeometry.of(model)
        g = self.geom
        self.mu = float(
            max(model.geom_friction[g.pad_geom, 0], model.geom_friction[g.board_geom, 0])
        )
        self.body = int(model.geom_bodyid[g.pad_geom])
        self.n_envs = sim.n_envs
        self.ink = Ink(g, sim.n_envs) if ink else None
        self.normal = np.zeros(sim.n_envs)  # N, latest normal force per environment
        self.friction = np.zeros((sim.n_envs, 3))  # N, world frame, friction on the pad
        self._vel = np.zeros(6)
        self._role = g.roles(model.ngeom)
        self.reset(sim)

    def reset(self, sim) -> None:
        """Clear the applied friction, the force readings and the ink of every environment."""
        for data in sim.datas:
            data.xfrc_applied[self.body] = 0.0
        self.normal[:] = 0.0
        self.friction[:] = 0.0
        if self.ink is not None:
            self.ink.reset()

    @property
    def force_on_board(self) -> np.ndarray:
        """(n_envs, 3) N, world frame: what the pad exerts on the board (normal and friction)."""
        out = -self.friction.copy()
        out[:, 2] -= self.normal
        return out

    def update(self, sim, tick: int = 0) -> None:
        """After a step: read N, set friction for the next step, wipe the ink under a touching pad.

        The ink is checked every ``INK_EVERY`` ticks (the pad moves under 2 mm in that time).
        """
        g, model, vel, body = self.geom, sim.model, self._vel, self.body
        wipe = self.ink is not None and tick % INK_EVERY == 0
        wiping = []
        for e, data in enumerate(sim.datas):
            n = pad_normal_force(data, g, self._role)
            self.normal[e] = n
            if n <= 0.0:
                if self.friction[e].any():
                    self.friction[e] = 0.0
                    data.xfrc_applied[body] = 0.0
                continue
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, g.pad_site, vel, 0)
            vx, vy = float(vel[3]), float(vel[4])  # the board is horizontal: slip in its plane
            scale = -self.mu * n / np.sqrt(vx * vx + vy * vy + FRICTION_VEPS**2)
            fx, fy = scale * vx, scale * vy
            px, py, pz = data.site_xpos[g.pad_site] - data.xipos[body]
            self.friction[e, 0], self.friction[e, 1] = fx, fy
            # Force at the pad's face centre = force at the body's centre of mass + moment.
            data.xfrc_applied[body] = (fx, fy, 0.0, -pz * fy, pz * fx, px * fy - py * fx)
            if wipe and n > CONTACT_THRESHOLD:
                wiping.append(e)
        if wiping:
            self.ink.wipe(wiping, sim.datas)


def initial_pose(joint1: float = -STROKE_AMPLITUDE) -> np.ndarray:
    """Both arms (2, 5) rad at rest with the pad ``HOVER_HEIGHT`` above the board (never inside)."""
    q = wiping_pose(joint1, height=HOVER_HEIGHT)
    return np.stack([q, q])


def describe_pose(radius: float = STROKE_RADIUS) -> dict[str, object]:
    """The numbers behind the board's placement, at the middle of the stroke.

    Posture (rad), distance of each joint to its nearest limit (rad), the reaction torque per
    newton pressed down (Nm/N: the lever arms), and the gravity torque (Nm) of the follower.
    """
    from ..control.robot import joint_limits, set_arm_pose

    model = load_model(SCENE)
    index, geom = ArmIndex.of(model), TaskGeometry.of(model)
    data = mujoco.MjData(model)
    q = wiping_pose(0.0, radius)
    set_arm_pose(model, data, index, np.stack([q, q]))
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jac, None, geom.pad_site)
    lim = joint_limits(model, index)[1]
    return {
        "posture_rad": q[:4],
        "limit_margin_rad": np.minimum(q - lim[:, 0], lim[:, 1] - q)[:4],
        "torque_per_newton_nm": -jac[2, index.dof[1]][:4],
        "gravity_torque_nm": -data.qfrc_bias[index.dof[1]][:4],
        "pad_position_m": data.site_xpos[geom.pad_site].copy(),
    }
