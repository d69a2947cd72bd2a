"""Discrete observers of the bilateral controller: pseudo-derivative, DOB and RFOB.

All three are first-order low-pass filters ``g/(s+g)`` discretised with backward Euler at the
control period T,

    lp_k = a lp_{k-1} + (1 - a) u_k,    a = 1 / (1 + g T),

and all of them work in place on arrays of any shape (here (n_envs, 2 arms, 5 joints)), so one
call updates every joint of every arm of every environment.

Disturbance observer (DOB), per joint with nominal inertia Jn (kg m^2) and cutoff g (rad/s):

    tau_dis_hat = g/(s+g) [tau_ref + Jn g dtheta] - Jn g dtheta

It estimates everything that keeps the joint from behaving like the pure inertia Jn: gravity,
friction, coupling, inertia mismatch and external torque. Adding it to the command cancels them.

Reaction force observer (RFOB): the same filter on the command minus the *modelled* gravity and
viscous friction, which leaves the torque the arm exerts on its surroundings (the operator's hand
for the leader, the environment for the follower):

    tau_reac_hat = g/(s+g) [tau_ref - G(theta) - D dtheta + Jn g dtheta] - Jn g dtheta

Sign convention: ``tau_reac_hat = -tau_ext``, minus the external torque acting on the arm. With it
the force goal of four-channel bilateral control reads tau_l + tau_f = 0.
"""

from __future__ import annotations

import numpy as np


def _smoothing(cutoff: np.ndarray, dt: float) -> np.ndarray:
    """Backward-Euler pole ``a = 1/(1 + g T)`` of a first-order low-pass with cutoff g (rad/s)."""
    return 1.0 / (1.0 + np.asarray(cutoff, dtype=float) * dt)


def _buffer(given: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """A zeroed array of ``shape``, or the caller's (a view into a larger state vector)."""
    if given is None:
        return np.zeros(shape)
    if given.shape != shape:
        raise ValueError(f"buffer has shape {given.shape}: expected {shape}")
    given[...] = 0.0
    return given


class PseudoDerivative:
    """Velocity (rad/s) from encoder angles through ``g s/(s+g)``: ``v = g (theta - lp(theta))``."""

    def __init__(
        self,
        cutoff: np.ndarray,
        dt: float,
        shape: tuple[int, ...],
        state: np.ndarray | None = None,
        out: np.ndarray | None = None,
    ) -> None:
        self.gain = np.broadcast_to(np.asarray(cutoff, dtype=float), shape).copy()
        self._a = _smoothing(self.gain, dt)
        self._b = 1.0 - self._a
        self._lp = _buffer(state, shape)  # the filter's state lp(theta) (rad)
        self.velocity = _buffer(out, shape)
        self._tmp = np.zeros(shape)

    def reset(self, theta: np.ndarray) -> None:
        """Start at rest at angle ``theta`` (no velocity transient)."""
        self._lp[...] = theta
        self.velocity[...] = 0.0

    def update(self, theta: np.ndarray) -> np.ndarray:
        """One tick: new angle in, velocity estimate out (a view that the next tick overwrites)."""
        np.multiply(self._lp, self._a, out=self._lp)
        np.multiply(theta, self._b, out=self._tmp)
        self._lp += self._tmp
        np.subtract(theta, self._lp, out=self.velocity)
        self.velocity *= self.gain
        return self.velocity


class TorqueObserver:
    """The DOB/RFOB filter: ``hat = g/(s+g)[u + Jn g v] - Jn g v`` for a torque input ``u`` (Nm).

    Passing ``u = tau_ref`` gives the disturbance observer; ``u = tau_ref - G - D v`` gives the
    reaction force observer. The caller passes ``jn_g_v`` (= Jn g v, Nm, see :meth:`momentum`)
    so one velocity serves several observers stacked in one array.
    """

    def __init__(
        self,
        cutoff: np.ndarray,
        nominal_inertia: np.ndarray,
        dt: float,
        shape: tuple[int, ...],
        state: np.ndarray | None = None,
        out: np.ndarray | None = None,
    ) -> None:
        self.cutoff = np.broadcast_to(np.asarray(cutoff, dtype=float), shape).copy()
        self.jn_g = self.cutoff * np.broadcast_to(nominal_inertia, shape)  # Jn g (Nm s/rad)
        self._a = _smoothing(self.cutoff, dt)
        self._b = 1.0 - self._a
        self._lp = _buffer(state, shape)  # the filter's state (Nm)
        self.estimate = _buffer(out, shape)
        self._u = np.zeros(shape)

    def momentum(self, velocity: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``Jn g v`` (Nm) for this observer's cutoff, written into ``out``."""
        return np.multiply(velocity, self.jn_g, out=out)

    def reset(self, steady_input: np.ndarray) -> None:
        """Start in steady state at rest: the estimate equals the current input torque."""
        self._lp[...] = steady_input
        self.estimate[...] = steady_input

    def update(self, u: np.ndarray, jn_g_v: np.ndarray) -> np.ndarray:
        """One tick; returns the estimate (Nm), a view that the next tick overwrites."""
        np.add(u, jn_g_v, out=self._u)
        self._u *= self._b
        self._lp *= self._a
        self._lp += self._u
        np.subtract(self._lp, jn_g_v, out=self.estimate)
        return self.estimate
