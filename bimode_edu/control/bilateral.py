"""Four-channel bilateral control of a leader/follower pair at 1 kHz (acceleration-based form).

Control goals (the paper's Eq. 1-2): theta_l - theta_f = 0 (position) and tau_l + tau_f = 0
(force), with tau the reaction torque each arm exerts on its surroundings (see ``observers``).
Per joint, with nominal inertia Jn:

    tau_ref_l = Jn/2 [Kp (th_f - th_l) + Kd (dth_f - dth_l)] - Kf/2 (tau_l + tau_f) + tau_dis_l
    tau_ref_f = Jn/2 [Kp (th_l - th_f) + Kd (dth_l - dth_f)] - Kf/2 (tau_l + tau_f) + tau_dis_f

The DOB term makes each joint behave like the inertia Jn; the first bracket then closes the
differential (position) mode and the Kf term the common (force) mode. The controller sees only
what a real system has: encoder angles and its own torque commands. Every array is shaped
(n_envs, 2, 5): environment, arm (0 leader, 1 follower), joint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from .gravity import GravityModel
from .observers import PseudoDerivative, TorqueObserver
from .robot import ENCODER_RESOLUTION, JOINT_NAMES, N_JOINTS, SPEED_LIMIT, TORQUE_LIMIT


def four_channel_law(kp, kd, kf, theta, velocity, theta_other, velocity_other, tau_l, tau_f, dob):
    """The four-channel law of one arm, or of both at once (arrays broadcast):

        tau_ref = Jn/2 [Kp (th_other - th) + Kd (dth_other - dth)]   position: toward the other
                  - Kf/2 (tau_l + tau_f)                            force: action = reaction
                  + tau_dis                                          the DOB's cancellation

    ``kp``, ``kd``, ``kf`` are Jn Kp / 2 (Nm/rad), Jn Kd / 2 (Nm s/rad) and Kf / 2; angles in
    rad, velocities in rad/s, torques in Nm. The leader's "other" is the follower; the
    follower's is the leader, or the policy's reference when a policy leads. Returns the torque
    command (Nm), before saturation."""
    position = kp * (theta_other - theta) + kd * (velocity_other - velocity)
    return position - kf * (tau_l + tau_f) + dob


PerJoint = float | Mapping[str, float]
"""A gain given once for all joints, or per joint by name ({"joint1": ..., "joint5": ...})."""


def _per_joint_fields() -> tuple[str, ...]:
    return ("kp", "kd", "kf", "dob_cutoff", "rfob_cutoff", "velocity_cutoff", "nominal_inertia")


@dataclass(frozen=True)
class BilateralConfig:
    """Gains, cutoffs and limits of the four-channel controller; validated on construction.

    Per-joint fields accept one number for all five joints or a mapping from joint name to value;
    joints missing from a mapping keep the field's default.
    """

    kp: PerJoint = 400.0
    """Position gain Kp (1/s^2) of the differential mode; sqrt(Kp) is its bandwidth (rad/s)."""
    kd: PerJoint = 40.0
    """Velocity gain Kd (1/s) of the differential mode; Kd = 2 sqrt(Kp) is critical damping."""
    kf: PerJoint = 1.0
    """Force gain Kf (dimensionless) of the common mode: tau_l + tau_f is driven to zero."""
    dob_cutoff: PerJoint = 60.0
    """Disturbance observer cutoff g_dis (rad/s)."""
    rfob_cutoff: PerJoint = 60.0
    """Reaction force observer cutoff g_reac (rad/s)."""
    velocity_cutoff: PerJoint = 60.0
    """Pseudo-derivative cutoff g_v (rad/s) of the velocity estimate."""
    nominal_inertia: PerJoint | None = None
    """Nominal inertia Jn (kg m^2); None: the mass-matrix diagonal of each arm at the home pose."""
    torque_limit: float = TORQUE_LIMIT
    """Saturation of every command (Nm): the XM430-W350 stall torque."""
    dt: float = 0.001
    """Control period T (s); the loop runs at 1/T Hz."""
    encoder_resolution: float = ENCODER_RESOLUTION
    """Angle quantum of the encoders (rad per count); 0 for ideal encoders."""
    max_joint_speed: float = SPEED_LIMIT
    """Any joint faster than this (rad/s) means the simulation left the physical range."""
    _nyquist: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        for name, lo, hi, allow_zero in (
            ("dt", 1e-5, 0.01, False),
            ("torque_limit", 0.0, math.inf, False),
            ("encoder_resolution", 0.0, 0.1, True),
            ("max_joint_speed", 0.0, math.inf, False),
        ):
            _check_range(name, getattr(self, name), lo, hi, allow_zero)
        object.__setattr__(self, "_nyquist", math.pi / self.dt)
        for name in _per_joint_fields():
            value = getattr(self, name)
            if value is None and name == "nominal_inertia":
                continue
            if isinstance(value, Mapping):
                unknown = sorted(set(value) - set(JOINT_NAMES))
                if unknown:
                    raise ValueError(
                        f"BilateralConfig.{name}: unknown joint name(s) {unknown}; "
                        f"expected names from {list(JOINT_NAMES)}"
                    )
                items = value.items()
            else:
                items = [("all joints", value)]
            for joint, v in items:
                label = f"{name}[{joint!r}]" if joint != "all joints" else name
                if name.endswith("cutoff"):
                    _check_range(label, v, 0.0, self._nyquist, False, nyquist=True, dt=self.dt)
                elif name == "nominal_inertia":
                    _check_range(label, v, 0.0, 10.0, False)
                else:
                    _check_range(label, v, 0.0, math.inf, True)

    def per_joint(self, name: str) -> np.ndarray:
        """A per-joint field as an array (5,); joints a mapping leaves out get the default."""
        if name not in _per_joint_fields():
            raise KeyError(f"{name!r} is not a per-joint field; choose from {_per_joint_fields()}")
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"BilateralConfig.{name} is None: it is derived from the model")
        if isinstance(value, Mapping):
            default = {f.name: f.default for f in fields(self)}[name]
            base = np.full(N_JOINTS, np.nan if default is None else float(default))
            for joint, v in value.items():
                base[JOINT_NAMES.index(joint)] = float(v)
            if np.isnan(base).any():
                missing = [j for j, b in zip(JOINT_NAMES, base, strict=True) if np.isnan(b)]
                raise ValueError(f"BilateralConfig.{name}: no value for joints {missing}")
            return base
        return np.full(N_JOINTS, float(value))


def _check_range(
    name: str,
    value: object,
    lo: float,
    hi: float,
    allow_zero: bool,
    nyquist: bool = False,
    dt: float = 0.0,
) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"BilateralConfig.{name} = {value!r}: expected a number")
    v = float(value)
    ok = math.isfinite(v) and (v >= lo if allow_zero else v > lo) and v < hi
    if not ok:
        lower = f"{'>=' if allow_zero else '>'} {lo:g}"
        if nyquist:
            raise ValueError(
                f"BilateralConfig.{name} = {v:g} rad/s: expected {lower} and below the Nyquist "
                f"limit pi/dt = {hi:.1f} rad/s of the {1 / dt:g} Hz loop"
            )
        raise ValueError(f"BilateralConfig.{name} = {v:g}: expected {lower} and < {hi:g}")


def _layout(*segments: tuple[str, int]) -> dict[str, tuple[int, int]]:
    """Consecutive (start, stop) columns of named segments of the given widths."""
    out, start = {}, 0
    for name, width in segments:
        out[name] = (start, start + width)
        start += width
    return out


#: One value per joint of both arms: the width of every segment below, or a multiple of it.
_BOTH_ARMS = 2 * N_JOINTS
#: Layout of the controller's state vector x (per environment) and output vector y, in columns:
#: x = [lp(theta) | observer lp (DOB, RFOB) | tau_ref | theta | G(theta)]
#: y = [next: lp(theta)' | observer lp' | tau_raw][velocity | [DOB, RFOB]]
#: "next" is the part of y that becomes the first columns of x on the next tick.
_X_SEGMENTS = _layout(
    ("lp_v", _BOTH_ARMS),
    ("lp_obs", 2 * _BOTH_ARMS),
    ("tau", _BOTH_ARMS),
    ("theta", _BOTH_ARMS),
    ("g", _BOTH_ARMS),
)
_Y_SEGMENTS = _layout(
    ("next", 4 * _BOTH_ARMS), ("velocity", _BOTH_ARMS), ("estimate", 2 * _BOTH_ARMS)
)
_NX, _NY = _X_SEGMENTS["g"][1], _Y_SEGMENTS["estimate"][1]  # 60, 70 for five joints
_N_NEXT = _Y_SEGMENTS["next"][1]  # 40


class _ObserverOutputs:
    """What a controller's observers give, each (n_envs, 2, 5) with rows [leader, follower]:
    ``velocity`` (pseudo-derivative, rad/s), ``tau_dis`` (DOB, Nm) and ``tau_reac`` (RFOB, Nm:
    what each arm exerts on its surroundings). A :class:`FollowerController`'s leader row holds
    the reference (and zero DOB)."""

    _velocity: np.ndarray
    _dis: np.ndarray
    _reac: np.ndarray

    @property
    def velocity(self) -> np.ndarray:
        return self._velocity

    @property
    def tau_dis(self) -> np.ndarray:
        return self._dis

    @property
    def tau_reac(self) -> np.ndarray:
        return self._reac


class BilateralController(_ObserverOutputs):
    """The 1 kHz four-channel law with its observers, for ``n_envs`` leader/follower pairs at once.

    ``nominal_inertia`` and ``damping`` are (2, 5) arrays (kg m^2, Nm s/rad): the robot model
    the observers use. ``gravity`` is the identified gravity model of both arms.

    The DOB and the RFOB are the same filter on two inputs, so they run as one
    :class:`TorqueObserver` over an array (n_envs, 2, 2, 5) whose axis 1 is [DOB, RFOB].

    Everything but gravity and saturation is linear, so a tick is also one matrix product
    ``y = x @ M`` on a state vector ``x`` (see ``_X_SEGMENTS``). ``M`` is not written by hand:
    :meth:`_compile` obtains it by running the readable :meth:`_linear_tick` on the unit vectors.
    ``compiled=False`` runs :meth:`_linear_tick` itself every tick (the reference; same numbers).

    Two optional hooks put someone else's step in the loop (the closed-loop exercises: a
    student's observer or law drives the pair); given either, the tick runs uncompiled, and the
    default (neither) is untouched:

    * ``observer_step(lp, u, velocity, jn, g, dt) -> (lp, estimate)`` replaces the DOB/RFOB
      filter of both arms (exercise 1.2's function): every array (n_envs, 2, 2, 5), axis 1
      [DOB, RFOB], axis 2 [leader, follower]; ``jn`` (2, 5) kg m^2, ``g`` rad/s (a float when
      every cutoff is the same), ``dt`` s;
    * ``follower_law(kp, kd, kf, th_l, th_f, v_l, v_f, tau_l, tau_f, dis_f) -> tau_ref_f``
      replaces the follower's half of :func:`four_channel_law` (exercise 1.3's function): gains
      (5,), the rest (n_envs, 5); its command is saturated as the library's is.
    """

    def __init__(
        self,
        config: BilateralConfig,
        gravity: GravityModel,
        nominal_inertia: np.ndarray,
        damping: np.ndarray,
        n_envs: int = 1,
        compiled: bool = True,
        observer_step: Callable | None = None,
        follower_law: Callable | None = None,
    ) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs = {n_envs}: expected at least 1")
        self._observer_step, self._follower_law = observer_step, follower_law
        if observer_step is not None or follower_law is not None:
            compiled = False  # a hook runs the readable tick itself
        self.config = config
        self.gravity = gravity
        shape = (n_envs, 2, N_JOINTS)
        self.shape = shape
        jn = np.broadcast_to(np.asarray(nominal_inertia, dtype=float), (2, N_JOINTS)).copy()
        self.nominal_inertia = jn
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (2, N_JOINTS)).copy()
        # State and outputs live in two flat buffers; every named array below is a view of them.
        self._x = np.zeros((n_envs, _NX))
        self._y = np.zeros((n_envs, _NY))
        x, y = self._segments(self._x, _X_SEGMENTS), self._segments(self._y, _Y_SEGMENTS)
        obs_shape = (n_envs, 2, 2, N_JOINTS)
        self.velocity_filter = PseudoDerivative(
            config.per_joint("velocity_cutoff"),
            config.dt,
            shape,
            state=x["lp_v"].reshape(shape),
            out=y["velocity"].reshape(shape),
        )
        cutoffs = np.stack([config.per_joint("dob_cutoff"), config.per_joint("rfob_cutoff")])
        self.observer = TorqueObserver(
            cutoffs[:, None, :],
            jn[None],
            config.dt,
            obs_shape,
            state=x["lp_obs"].reshape(obs_shape),
            out=y["estimate"].reshape(obs_shape),
        )
        self.theta = x["theta"].reshape(shape)  # the encoder angles of this tick (rad)
        self.tau_ref = x["tau"].reshape(shape)  # last command, saturated (Nm): what motors apply
        self._g_in = x["g"].reshape(shape)  # G(theta) (Nm)
        self._gravity = gravity.evaluator(n_envs)
        self._kp = jn * config.per_joint("kp") / 2  # Jn Kp / 2 (Nm/rad)
        self._kd = jn * config.per_joint("kd") / 2  # Jn Kd / 2 (Nm s/rad)
        self._kf = config.per_joint("kf") / 2
        self._limit = config.torque_limit
        # Scratch of the reference tick: observer input [DOB: tau_ref, RFOB: tau_ref - G - D v].
        self._obs_in = np.zeros(obs_shape)
        self._momentum = np.zeros(obs_shape)  # Jn g v (Nm)
        self._friction = np.zeros(shape)
        # Views fixed once: "the other arm" is the arm axis reversed.
        v = self.velocity_filter.velocity
        self._views = (self.theta[:, ::-1], v[:, ::-1], v[:, None])
        est = self.observer.estimate
        self._dob, self._reac = est[:, 0], est[:, 1]
        self._velocity, self._dis = self.velocity_filter.velocity, self._dob
        self._reac_l, self._reac_f = est[:, 1, 0:1], est[:, 1, 1:2]
        self._next_in, self._next_out = x["next"], y["next"]
        self._matrix = self._compile() if compiled else None

    @staticmethod
    def _segments(buffer: np.ndarray, layout: dict[str, tuple[int, int]]) -> dict[str, np.ndarray]:
        views = {name: buffer[:, a:b] for name, (a, b) in layout.items()}
        views["next"] = buffer[:, :_N_NEXT]
        return views

    def _compile(self) -> np.ndarray:
        """The tick matrix M (_NX, _NY), (60, 70): run the reference tick once per unit state
        vector."""
        probe = BilateralController(
            self.config,
            self.gravity,
            self.nominal_inertia,
            self.damping,
            n_envs=_NX,
            compiled=False,
        )
        probe._x[...] = np.eye(_NX)
        probe._linear_tick(probe._g_in)
        matrix = np.empty((_NX, _NY))
        matrix[:, :_N_NEXT] = probe._x[:, :_N_NEXT]  # the reference updates its state in place
        matrix[:, _N_NEXT:] = probe._y[:, _N_NEXT:]
        return matrix

    def reset(self, theta: np.ndarray, warm: bool = True) -> None:
        """Start at rest at encoder angles ``theta`` (n_envs, 2, 5).

        ``warm``: the observers start in steady state, holding gravity (no transient). Cold
        (``False``): they start at zero, as at power-on, and the arms sag until the DOB catches up.
        """
        self._x[...] = 0.0
        self._y[...] = 0.0
        self.theta[...] = theta
        self.velocity_filter.reset(self.theta)
        steady = np.zeros_like(self._obs_in)
        if warm:
            g = self._gravity(self.theta)
            steady[:, 0] = g  # at rest the disturbance is gravity, which the command holds
            self.tau_ref[...] = g
        self.observer.reset(steady)

    def step(self, theta: np.ndarray) -> np.ndarray:
        """One 1 kHz tick: encoder angles (n_envs, 2, 5) in, saturated torque command out (Nm).

        The observers first absorb the command applied during the last period, then the law
        computes the next one. The returned array is reused on the next tick.
        """
        np.copyto(self.theta, theta)
        np.copyto(self._g_in, self._gravity(self.theta))
        if self._matrix is None:
            self._linear_tick(self._g_in)
        else:
            # einsum, not BLAS: each environment's row is summed in the same order whatever the
            # batch size, so a trial is bit-identical alone or batched (BLAS gemv and gemm differ
            # in the last bits). About 6 us per tick for 45 environments; the physics is ~400 us.
            np.einsum("ik,kj->ij", self._x, self._matrix, out=self._y)
            np.copyto(self._next_in, self._next_out)
        tau = self.tau_ref
        np.minimum(tau, self._limit, out=tau)
        np.maximum(tau, -self._limit, out=tau)
        return tau

    def _linear_tick(self, gravity_torque: np.ndarray) -> None:
        """The reference tick, without saturation: observers, then the four-channel law.

        Reads ``theta``, the filter states and ``tau_ref`` (the last command) and overwrites
        them; ``gravity_torque`` is G(theta) (Nm). Linear in all of these, which is what lets
        :meth:`_compile` turn it into one matrix.
        """
        theta_other, v_other, v_obs = self._views
        v = self.velocity_filter.update(self.theta)
        tau = self.tau_ref
        # Observer inputs: the DOB sees the command; the RFOB the command minus the robot model.
        u_dob, u_rfob = self._obs_in[:, 0], self._obs_in[:, 1]
        np.copyto(u_dob, tau)
        np.subtract(tau, gravity_torque, out=u_rfob)
        np.multiply(v, self.damping, out=self._friction)
        u_rfob -= self._friction
        np.multiply(v_obs, self.observer.jn_g, out=self._momentum)
        if self._observer_step is None:
            self.observer.update(self._obs_in, self._momentum)
        else:
            self._hooked_observer(v_obs)
        # The law, for both arms at once: each arm's "other" is the other arm.
        gains = self._kp, self._kd, self._kf
        arms = self.theta, v, theta_other, v_other  # each arm, and the other arm
        np.copyto(tau, four_channel_law(*gains, *arms, self._reac_l, self._reac_f, self._dob))
        if self._follower_law is not None:
            reac, th = self._reac, self.theta
            tau[:, 1] = self._follower_law(
                self._kp[1],
                self._kd[1],
                self._kf,
                th[:, 0],
                th[:, 1],
                v[:, 0],
                v[:, 1],
                reac[:, 0],
                reac[:, 1],
                self._dob[:, 1],
            )

    def _hooked_observer(self, v_obs: np.ndarray) -> None:
        """The DOB/RFOB tick through the ``observer_step`` hook (see the class docstring)."""
        obs, shape = self.observer, self._obs_in.shape
        cutoff = obs.cutoff
        g = float(cutoff.flat[0]) if np.all(cutoff == cutoff.flat[0]) else cutoff.copy()
        velocity = np.broadcast_to(v_obs, shape).copy()
        lp, estimate = self._observer_step(
            obs._lp.copy(),
            self._obs_in.copy(),
            velocity,
            self.nominal_inertia.copy(),
            g,
            self.config.dt,
        )
        obs._lp[...] = lp
        obs.estimate[...] = estimate


class FollowerController(_ObserverOutputs):
    """The follower's half of the four-channel law, with the leader replaced by a reference.

    When a policy takes the leader's place (paper, "Inference"), the predicted leader
    angle, velocity and reaction torque (th*, dth*, tau*) stand in for the leader's encoder,
    pseudo-derivative and RFOB in the follower's law:

        tau_ref_f = Jn/2 [Kp (th* - th_f) + Kd (dth* - dth_f)] - Kf/2 (tau* + tau_f) + tau_dis_f

    The follower keeps its own observers, exactly as in :class:`BilateralController` (same
    order within a tick, same filters), so replaying a demonstration's recorded leader channels
    reproduces that demonstration's follower. Arrays keep the (n_envs, 2, 5) layout of
    :class:`BilateralController`; the leader row holds the reference (set it through
    :attr:`leader_theta`, :attr:`leader_velocity`, :attr:`leader_torque` before each
    :meth:`step`) and its command is zero: there is no leader motor.
    """

    def __init__(
        self,
        config: BilateralConfig,
        gravity: GravityModel,
        nominal_inertia: np.ndarray,
        damping: np.ndarray,
        n_envs: int = 1,
    ) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs = {n_envs}: expected at least 1")
        self.config = config
        self.shape = shape = (n_envs, 2, N_JOINTS)
        jn = np.broadcast_to(np.asarray(nominal_inertia, dtype=float), (2, N_JOINTS))[1].copy()
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (2, N_JOINTS))[1].copy()
        self._gravity = gravity.evaluator(n_envs)
        self.theta = np.zeros(shape)  # [reference, follower encoder] (rad)
        self._velocity = np.zeros(shape)  # [reference, follower observer] (rad/s)
        self._reac = np.zeros(shape)  # [reference, follower RFOB] (Nm)
        self._dis = np.zeros(shape)  # [0, follower DOB] (Nm)
        self.tau_ref = np.zeros(shape)  # [0, follower command] (Nm)
        self.leader_theta = self.theta[:, 0]  # (n_envs, 5) views: write the reference here
        self.leader_velocity = self._velocity[:, 0]
        self.leader_torque = self._reac[:, 0]
        fshape = (n_envs, N_JOINTS)
        self.velocity_filter = PseudoDerivative(
            config.per_joint("velocity_cutoff"), config.dt, fshape, out=self._velocity[:, 1]
        )
        cutoffs = np.stack([config.per_joint("dob_cutoff"), config.per_joint("rfob_cutoff")])
        obs_shape = (n_envs, 2, N_JOINTS)  # axis 1: [DOB, RFOB]
        self.observer = TorqueObserver(cutoffs[None], jn, config.dt, obs_shape)
        self._kp = jn * config.per_joint("kp") / 2
        self._kd = jn * config.per_joint("kd") / 2
        self._kf = config.per_joint("kf") / 2
        self._limit = config.torque_limit
        self._obs_in = np.zeros(obs_shape)
        self._momentum = np.zeros(obs_shape)

    def reset(self, theta: np.ndarray, warm: bool = True) -> None:
        """Follower at rest at ``theta[:, 1]`` (rad); the reference starts there, at rest, with
        zero torque. ``warm``: the DOB starts holding gravity (see BilateralController.reset)."""
        for a in (self.theta, self._velocity, self._reac, self._dis, self.tau_ref):
            a[...] = 0.0
        self.theta[...] = theta
        self.theta[:, 0] = theta[:, 1]
        self.velocity_filter.reset(self.theta[:, 1])
        steady = np.zeros_like(self._obs_in)
        if warm:
            g = self._gravity(self.theta)[:, 1]
            steady[:, 0] = g
            self.tau_ref[:, 1] = g
        self.observer.reset(steady)
        self._dis[:, 1] = self.observer.estimate[:, 0]

    def step(self, theta: np.ndarray) -> np.ndarray:
        """One tick: encoder angles (n_envs, 2, 5) in (the leader row is ignored), commands out
        (n_envs, 2, 5) Nm, leader row zero. Same order as BilateralController: the observers
        absorb the last command, then the law computes the next one."""
        self.theta[:, 1] = theta[:, 1]
        th_f = self.theta[:, 1]
        v = self.velocity_filter.update(th_f)
        g = self._gravity(self.theta)[:, 1]
        tau = self.tau_ref[:, 1]
        self._obs_in[:, 0] = tau
        np.subtract(tau, g, out=self._obs_in[:, 1])
        self._obs_in[:, 1] -= v * self.damping
        np.multiply(v[:, None], self.observer.jn_g, out=self._momentum)
        est = self.observer.update(self._obs_in, self._momentum)
        self._dis[:, 1], self._reac[:, 1] = est[:, 0], est[:, 1]
        # The follower's law, with the reference in the leader's place.
        gains = self._kp, self._kd, self._kf
        arms = th_f, v, self.leader_theta, self.leader_velocity  # the follower, the reference
        command = four_channel_law(*gains, *arms, self.leader_torque, est[:, 1], est[:, 0])
        np.clip(command, -self._limit, self._limit, out=tau)
        return self.tau_ref
