"""Stepping leader/follower pairs in MuJoCo under the bilateral controller, and recording them.

``BilateralSim`` holds ``n_envs`` independent copies of one scene (one ``MjData`` each) and one
batched controller: per 1 kHz tick it reads every encoder, makes one controller call for all
environments, applies the commands (and the operator's hand torque on the leader) and steps the
physics. What it records is what a real system records (encoder angle, observer velocity, RFOB
torque), plus ground truth kept apart for checking (true angle, contact torque, hand torque).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import mujoco
import numpy as np
from tqdm.auto import tqdm

from ..runtime.interrupts import check
from ..runtime.repeatable import matmul
from ..runtime.settings import bar_disable
from .bilateral import BilateralConfig, BilateralController
from .gravity import GravityModel
from .robot import ARMS, HOME, JOINT_NAMES, N_JOINTS, ArmIndex, load_model, set_arm_pose


class SimulationDiverged(RuntimeError):
    """The simulation left the physical range (NaN, or a joint faster than the motor can turn)."""


class ControllerSaturationWarning(UserWarning):
    """The torque command sat at the motors' limit on most ticks of a run: the controller's gains
    ask for more torque than the motors give, so the run shows the limit, not the control law."""


#: Share of ticks (0..1) with a saturated command above which a run is reported.
SATURATION_WARNING = 0.5


def saturation_fraction(tau_ref: np.ndarray, limit: float) -> np.ndarray:
    """Share of ticks on which any joint of either arm sat at the torque limit ``limit`` (Nm):
    ``tau_ref`` (T, ..., 2, 5) -> (...)."""
    at_limit = np.abs(tau_ref) >= limit - 1e-9
    return np.mean(np.any(at_limit, axis=(-2, -1)), axis=0)


def saturation_warnings(tau_ref: np.ndarray, config: BilateralConfig) -> list[str]:
    """One line per environment of ``tau_ref`` (T, n_envs, 2, 5) or (T, 2, 5) whose command sat
    at the limit on more than :data:`SATURATION_WARNING` of the ticks; empty if none did."""
    share = np.atleast_1d(saturation_fraction(tau_ref, config.torque_limit))
    return [
        f"the torque command sat at the {config.torque_limit:g} Nm limit on {100 * f:.1f} % of "
        f"the ticks{f' (environment {e})' if len(share) > 1 else ''}: the controller's gains "
        f"(kp {_gain(config.kp)}, kd {_gain(config.kd)}, kf {_gain(config.kf)}) ask for more "
        "than the motors give"
        for e, f in enumerate(share)
        if f > SATURATION_WARNING
    ]


def _gain(value) -> str:
    """A per-joint gain as text: one number, or one per joint."""
    values = np.ravel(value)
    return f"{values[0]:g}" if values.size == 1 else "(" + ", ".join(f"{v:g}" for v in values) + ")"


#: What moves the leaders each tick: (sim, tick) -> a hand's torque on the five leader joints
#: (n_envs, 5) Nm, or None from a source that sets the follower law's reference itself (a policy).
Drive = Callable[["BilateralSim", int], "np.ndarray | None"]


class _EnvIO(NamedTuple):
    """One environment's buffers on the 1 kHz path, views made once: MuJoCo's ``MjData``, its
    actuator controls, this environment's row of the torque command, the applied-force slots of
    the leader's joints and the hand torque written there, ``qpos`` and the true angles taken
    from it, ``qvel`` and the true velocities taken from it."""

    data: mujoco.MjData
    ctrl: np.ndarray  # (10,) view of data.ctrl
    command: np.ndarray  # (10,) view of the controller's tau_ref
    applied: np.ndarray  # (5,) view of data.qfrc_applied (leader dofs)
    hand: np.ndarray  # (5,) view of BilateralSim.hand_torque
    qpos: np.ndarray
    theta_true: np.ndarray  # (10,) view of BilateralSim.theta_true
    qvel: np.ndarray
    qvel_true: np.ndarray  # (10,) view of BilateralSim.qvel_true


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """A contiguous index array as a slice (cheaper to gather and scatter on the 1 kHz path)."""
    idx = np.asarray(idx).ravel()
    if np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def home_inertia(model: mujoco.MjModel, index: ArmIndex) -> np.ndarray:
    """Mass-matrix diagonal (kg m^2) of both arms at the home pose, (2, 5): the default Jn."""
    data = mujoco.MjData(model)
    set_arm_pose(model, data, index, np.stack([HOME, HOME]))
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full)[index.dof]


@dataclass
class Recording:
    """What one run recorded; arrays are (T, n_envs, 2, 5) unless noted (arm 0 leader, 1 follower).

    ``theta``, ``velocity``, ``tau`` are the real-system channels (encoder angle rad, observer
    velocity rad/s, RFOB reaction torque Nm); the rest is ground truth for checking and plotting.
    """

    time: np.ndarray  # (T,) s, time at which each sample was read
    theta: np.ndarray  # encoder angle (rad)
    velocity: np.ndarray  # pseudo-derivative velocity (rad/s)
    tau: np.ndarray  # RFOB reaction torque (Nm)
    tau_ref: np.ndarray  # saturated torque command (Nm)
    theta_true: np.ndarray  # simulator joint angle (rad)
    hand: np.ndarray  # (T, n_envs, 5) operator torque on the leader (Nm)
    contact: np.ndarray | None  # (T, n_envs, 5) follower contact reaction J^T F (Nm), if asked
    frames: np.ndarray  # (F, n_envs, nq) qpos snapshots for animation
    frame_time: np.ndarray  # (F,) s
    config: BilateralConfig = field(repr=False, default_factory=BilateralConfig)

    def window(self, start: float, stop: float = np.inf) -> np.ndarray:
        """Boolean mask (T,) of samples with start <= time < stop (s)."""
        return (self.time >= start) & (self.time < stop)

    def saturation_fraction(self) -> np.ndarray:
        """Share of ticks with any joint's command at the torque limit, (n_envs,)."""
        return saturation_fraction(self.tau_ref, self.config.torque_limit)

    @property
    def warnings(self) -> list[str]:
        """What in this run should not be trusted (a command saturated on most ticks)."""
        return saturation_warnings(self.tau_ref, self.config)


class BilateralSim:
    """``n_envs`` leader/follower pairs of one scene under one batched four-channel controller."""

    def __init__(
        self,
        n_envs: int = 1,
        config: BilateralConfig | None = None,
        scene: str = "bilateral_scene.xml",
        q0: np.ndarray | None = None,
        controller: type = BilateralController,
        safety_stop: bool = False,
    ) -> None:
        """``controller``: the class of the 1 kHz law, built with (config, gravity, Jn, damping,
        n_envs); :class:`~bimode_edu.control.bilateral.FollowerController` when a policy is the
        leader. ``safety_stop``: an environment whose joints leave the physical range is stopped
        (its physics frozen, the tick kept in :attr:`stopped_at`) instead of raising
        :class:`SimulationDiverged`, as a robot's safety stop would; the others go on."""
        if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs = {n_envs!r}: expected a positive integer")
        self.config = config or BilateralConfig()
        self.model = load_model(scene)
        self.model.opt.timestep = self.config.dt  # physics and control share the 1 kHz clock
        self.index = ArmIndex.of(self.model)
        self.n_envs = int(n_envs)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.n_envs)]
        self.gravity = GravityModel.identify(self.model, self.index)
        if self.config.nominal_inertia is None:
            jn = home_inertia(self.model, self.index)
        else:
            jn = np.broadcast_to(self.config.per_joint("nominal_inertia"), (2, N_JOINTS))
        damping = self.model.dof_damping[self.index.dof]
        self.controller = controller(self.config, self.gravity, jn, damping, self.n_envs)
        self.active = np.ones(self.n_envs, dtype=bool)  # environments whose physics is stepped
        self.safety_stop = safety_stop
        self.stopped_at = np.full(self.n_envs, -1)  # tick of each environment's safety stop
        self.geom_owner = geom_arm(self.model)
        shape = (self.n_envs, 2, N_JOINTS)
        self.theta_true = np.zeros(shape)  # simulator angles (rad), refreshed every tick
        self.qvel_true = np.zeros(shape)  # simulator velocities (rad/s), refreshed every tick
        self.theta = np.zeros(shape)  # encoder reading (rad)
        self.hand_torque = np.zeros((self.n_envs, N_JOINTS))
        self._speed = np.zeros(shape)
        self._io = self._env_views()
        self._qpos_idx, self._dof_idx = self.index.qpos.ravel(), self.index.dof.ravel()
        self._speed_sq_limit = self.config.max_joint_speed**2
        velocity = self.controller.velocity
        # A flat *view* of the observer velocity exists only when it is contiguous (one env).
        self._velocity_flat = velocity.reshape(-1) if velocity.flags.c_contiguous else None
        self.tick = 0
        self.reset(q0)

    def _env_views(self) -> list[_EnvIO]:
        """Per-environment views into MuJoCo's buffers and this object's arrays, made once (they
        stay valid for the MjData)."""
        act = _as_slice(self.index.actuator)
        leader = _as_slice(self.index.dof[0])
        flat_true = self.theta_true.reshape(self.n_envs, -1)
        flat_vel = self.qvel_true.reshape(self.n_envs, -1)
        tau_flat = self.controller.tau_ref.reshape(self.n_envs, -1)
        return [
            _EnvIO(
                data=d,
                ctrl=d.ctrl[act],
                command=tau_flat[e],
                applied=d.qfrc_applied[leader],
                hand=self.hand_torque[e],
                qpos=d.qpos,
                theta_true=flat_true[e],
                qvel=d.qvel,
                qvel_true=flat_vel[e],
            )
            for e, d in enumerate(self.datas)
        ]

    # ----------------------------------------------------------------------------------- state
    @property
    def time(self) -> float:
        """Simulated time (s) of the current tick."""
        return self.tick * self.config.dt

    def reset(self, q0: np.ndarray | None = None, warm: bool = True) -> None:
        """Both arms of every environment at rest at ``q0``: (5,), (2, 5) or (n_envs, 2, 5) rad.

        ``warm=False`` starts the observers cold (see ``BilateralController.reset``).
        """
        q = np.zeros((self.n_envs, 2, N_JOINTS)) if q0 is None else np.asarray(q0, dtype=float)
        try:
            q = np.broadcast_to(q, (self.n_envs, 2, N_JOINTS))
        except ValueError:
            raise ValueError(
                f"q0 has shape {np.shape(q0)}: expected (5,), (2, 5) or ({self.n_envs}, 2, 5)"
            ) from None
        if not np.isfinite(q).all():
            raise ValueError("q0 contains NaN or inf")
        for data, qe in zip(self.datas, q, strict=True):
            set_arm_pose(self.model, data, self.index, qe)
        self.tick = 0
        self.active[:] = True
        self.stopped_at[:] = -1
        self._read_sensors()
        self.controller.reset(self.theta, warm=warm)
        self.hand_torque[...] = 0.0
        self._hand_applied = False

    def _read_sensors(self) -> None:
        """Refresh true state and the encoder reading (quantised to the encoder resolution)."""
        qi, di = self._qpos_idx, self._dof_idx
        for io in self._io:
            np.take(io.qpos, qi, out=io.theta_true)
            np.take(io.qvel, di, out=io.qvel_true)
        self._quantise()

    def _quantise(self) -> None:
        res = self.config.encoder_resolution
        if res > 0:
            np.divide(self.theta_true, res, out=self.theta)
            np.rint(self.theta, out=self.theta)
            self.theta *= res
        else:
            np.copyto(self.theta, self.theta_true)

    # ------------------------------------------------------------------------------------ step
    def step(self, hand_torque: np.ndarray | None = None) -> np.ndarray:
        """Advance one tick (1 ms): control, apply ``hand_torque`` (n_envs, 5) Nm to the leaders.

        Returns the torque command applied (n_envs, 2, 5). Raises :class:`SimulationDiverged`
        naming the tick and the joint when a speed leaves the physical range or turns NaN.
        """
        tau = self.controller.step(self.theta)
        if self.safety_stop:
            self._stop_diverged()
        else:
            self._check(self.controller.velocity)
        if hand_torque is not None:
            np.copyto(self.hand_torque, hand_torque)
        elif self._hand_applied:
            self.hand_torque[...] = 0.0  # no hand this tick: release the leader once
        apply_hand = hand_torque is not None or self._hand_applied
        self._hand_applied = hand_torque is not None
        model, qi, di, take, copyto = self.model, self._qpos_idx, self._dof_idx, np.take, np.copyto
        everyone = self.active.all()
        # Each _EnvIO unpacked as a plain tuple: the cheapest access on the 1 kHz path.
        for e, (data, ctrl, command, applied, hand, qpos, q_true, qvel, v_true) in enumerate(
            self._io
        ):
            if not everyone and not self.active[e]:
                continue  # a finished trial: its physics stands still while the others go on
            copyto(ctrl, command)
            if apply_hand:
                copyto(applied, hand)
            mujoco.mj_step(model, data)
            take(qpos, qi, out=q_true)
            take(qvel, di, out=v_true)
        self.tick += 1
        self._quantise()
        return tau

    def _stop_diverged(self) -> None:
        """Safety stop: freeze every active environment whose true joint speed exceeds the
        limit or whose state is not finite."""
        speed = np.abs(self.qvel_true).max(axis=(1, 2))
        bad = self.active & ~(speed <= self.config.max_joint_speed)  # NaN counts as bad
        if bad.any():
            self.active[bad] = False
            self.stopped_at[bad] = self.tick

    def _check(self, velocity: np.ndarray) -> None:
        flat = self._velocity_flat
        if flat is not None and np.dot(flat, flat) <= self._speed_sq_limit:
            return  # fast path: the sum of squares bounds every joint's speed (False for NaN)
        np.abs(velocity, out=self._speed)
        top = self._speed.max()
        if top <= self.config.max_joint_speed:  # False for NaN too
            return
        limit = self.config.max_joint_speed
        nonfinite = ~np.isfinite(self.theta_true)
        if nonfinite.any():  # name the joint where it started, not every joint it spread to
            e, a, j = (int(i[0]) for i in np.nonzero(nonfinite))
            what = "angle is not finite"
        else:
            e, a, j = (int(i[0]) for i in np.nonzero(~(self._speed <= limit)))
            value = self._speed[e, a, j]
            what = (
                "speed is not finite"
                if not np.isfinite(value)
                else f"speed reached {value:.2f} rad/s"
            )
        raise SimulationDiverged(
            f"simulation diverged at tick {self.tick} (t = {self.time:.3f} s), env {e}, "
            f"{ARMS[a]}/{JOINT_NAMES[j]}: {what}, beyond the physical range "
            f"(speed limit {limit:.2f} rad/s)"
        )

    # ------------------------------------------------------------------------------------- run
    def run(
        self,
        duration: float,
        drive: Drive | None = None,
        contact_truth: bool = False,
        fps: float = 30.0,
        progress: bool = False,
        on_tick: Callable[[BilateralSim, int], bool | None] | None = None,
        on_frame: Callable[[BilateralSim, int], None] | None = None,
        desc: str = "simulating",
        warn: bool = True,
    ) -> Recording:
        """Run ``duration`` s from the current state and record every tick (see :class:`Recording`).

        ``drive(sim, tick)`` moves the leaders at the start of each tick: it returns the
        operator's torque on them, or None when it sets the follower law's reference itself (a
        policy). ``contact_truth`` also records the follower's contact torque from
        ``mj_contactForce`` (slower). ``on_tick(sim, tick)`` runs after each step (task probes,
        the policy's observation); a true return ends the run there, and the recording holds the
        ticks so far. ``on_frame(sim, frame)`` runs whenever an animation frame is taken.
        ``warn``: a :class:`ControllerSaturationWarning` for a run whose command sat at the limit.
        """
        # One function on purpose: the tick loop is the hot path of every demonstration and
        # rollout, and it reads best whole (what is recorded before and after the step).
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration = {duration!r} s: expected a positive number of seconds")
        n_ticks = int(round(duration / self.config.dt))
        shape = (n_ticks, self.n_envs, 2, N_JOINTS)
        rec = {k: np.empty(shape) for k in ("theta", "velocity", "tau", "tau_ref", "theta_true")}
        hand_log = np.zeros((n_ticks, self.n_envs, N_JOINTS))
        contact = np.zeros((n_ticks, self.n_envs, N_JOINTS)) if contact_truth else None
        # fps <= 0: only the first frame (when only the data is kept, e.g. for a dataset).
        frame_every = max(1, int(round(1.0 / (fps * self.config.dt)))) if fps > 0 else n_ticks + 1
        frames, frame_time = [], []
        ctrl = self.controller
        time = (self.tick + np.arange(n_ticks)) * self.config.dt
        bar = tqdm(  # quiet in a log or a pipe, as every long command's bar (settings.bar_disable)
            total=n_ticks, disable=bar_disable(progress), desc=desc, unit="tick", mininterval=0.5
        )
        recorded = n_ticks
        for k in range(n_ticks):
            if k % 256 == 0:
                check()  # a Ctrl-C swallowed in a callback still stops the run
            torque = drive(self, k) if drive is not None else None
            if k % frame_every == 0:
                if on_frame is not None:
                    on_frame(self, len(frames))
                frames.append(np.stack([d.qpos.copy() for d in self.datas]))
                frame_time.append(self.time)
            if contact is not None:
                for e, data in enumerate(self.datas):
                    contact[k, e] = contact_torque(self.model, data, self.index, 1, self.geom_owner)
            rec["theta_true"][k] = self.theta_true
            self.step(torque)
            # What the law used at tick k: the encoder reading (a follower law holds its reference
            # in the leader row), the observer outputs computed from it, and the command applied.
            rec["theta"][k] = ctrl.theta
            rec["velocity"][k] = ctrl.velocity
            rec["tau"][k] = ctrl.tau_reac
            rec["tau_ref"][k] = ctrl.tau_ref
            hand_log[k] = self.hand_torque
            bar.update(1)
            if on_tick is not None and on_tick(self, k):
                recorded = k + 1
                break
        bar.close()
        recording = Recording(
            time=time[:recorded],
            hand=hand_log[:recorded],
            contact=None if contact is None else contact[:recorded],
            frames=np.asarray(frames).reshape(len(frames), self.n_envs, self.model.nq),
            frame_time=np.asarray(frame_time, dtype=float),
            config=self.config,
            **{k: v[:recorded] for k, v in rec.items()},
        )
        if warn:
            for line in recording.warnings:
                warnings.warn(line, ControllerSaturationWarning, stacklevel=2)
        return recording


def geom_arm(model: mujoco.MjModel) -> np.ndarray:
    """Which arm each geom belongs to: 0 leader, 1 follower, -1 the environment; shape (ngeom,)."""
    out = np.full(model.ngeom, -1)
    for g in range(model.ngeom):
        name = model.body(model.geom_bodyid[g]).name
        for a, arm in enumerate(ARMS):
            if name.startswith(f"{arm}/"):
                out[g] = a
    return out


def contact_torque(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    index: ArmIndex,
    arm: int = 1,
    owner: np.ndarray | None = None,
) -> np.ndarray:
    """Ground-truth reaction torque (Nm, (5,)) of one arm's contacts with the environment: J^T F.

    F is the force the arm exerts on the environment at each contact point (from
    ``mj_contactForce``), J the translational Jacobian of the arm's touching body there: the
    quantity the RFOB estimates. Never used by the controller.
    """
    owner = geom_arm(model) if owner is None else owner  # pass it in on hot paths
    total = np.zeros(model.nv)
    f6 = np.zeros(6)
    jacp = np.zeros((3, model.nv))
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = c.geom
        if (owner[g1] == arm) == (owner[g2] == arm):
            continue  # not between this arm and something else
        mujoco.mj_contactForce(model, data, i, f6)
        force_on_g2 = matmul(c.frame.reshape(3, 3).T, f6[:3])  # world frame, geom1 pushes geom2
        arm_geom, force_by_arm = (g1, force_on_g2) if owner[g1] == arm else (g2, -force_on_g2)
        mujoco.mj_jac(model, data, jacp, None, c.pos, model.geom_bodyid[arm_geom])
        total += matmul(jacp.T, force_by_arm)
    return total[index.dof[arm]]
