"""The discrete observers on signals with known answers, and the compiled controller tick."""

from __future__ import annotations

import numpy as np
import pytest

from bimode_edu.control.bilateral import BilateralConfig, BilateralController
from bimode_edu.control.observers import PseudoDerivative, TorqueObserver
from bimode_edu.control.sim import BilateralSim

DT = 0.001


def test_pseudo_derivative_recovers_a_ramps_slope():
    f = PseudoDerivative(cutoff=60.0, dt=DT, shape=(1,))
    f.reset(np.zeros(1))
    for k in range(1, 2001):
        v = f.update(np.array([0.7 * k * DT]))
    assert v[0] == pytest.approx(0.7, rel=1e-9)


def test_pseudo_derivative_rejects_noise_above_its_cutoff():
    """A 400 Hz wobble is attenuated by about g / (2 pi 400) relative to a true derivative."""
    f = PseudoDerivative(cutoff=60.0, dt=DT, shape=(1,))
    f.reset(np.zeros(1))
    w = 2 * np.pi * 400
    out = [f.update(np.array([1e-3 * np.sin(w * k * DT)]))[0] for k in range(2000)]
    assert np.max(np.abs(out[1000:])) < 0.2 * 1e-3 * w


def test_dob_estimates_a_constant_disturbance_on_an_inertia():
    """J ddq = tau_ref - d: the DOB converges to d (here also the RFOB with no model)."""
    jn, d = 0.02, 0.37
    vel = PseudoDerivative(cutoff=80.0, dt=DT, shape=(1,))
    dob = TorqueObserver(cutoff=80.0, nominal_inertia=jn, dt=DT, shape=(1,))
    q = v = 0.0
    vel.reset(np.zeros(1))
    dob.reset(np.zeros(1))
    tau = np.array([0.1])
    for _ in range(3000):
        v += DT * (tau[0] - d) / jn
        q += DT * v
        vhat = vel.update(np.array([q]))
        est = dob.update(tau, dob.momentum(vhat, np.zeros(1)))
    assert est[0] == pytest.approx(d, rel=0.01)


def test_buffers_must_fit():
    with pytest.raises(ValueError, match=r"buffer has shape \(3,\): expected \(2,\)"):
        PseudoDerivative(cutoff=10.0, dt=DT, shape=(2,), state=np.zeros(3))


def test_compiled_tick_equals_the_reference_tick():
    """The one-matrix tick must compute exactly what the readable reference computes."""
    sim = BilateralSim(n_envs=3)
    rng = np.random.default_rng(4)
    args = (sim.config, sim.gravity, sim.controller.nominal_inertia, sim.controller.damping, 3)
    fast = BilateralController(*args, compiled=True)
    ref = BilateralController(*args, compiled=False)
    theta = rng.uniform(-1, 1, size=(3, 2, 5))
    fast.reset(theta)
    ref.reset(theta)
    for k in range(300):
        theta = theta + rng.normal(0, 2e-3, size=theta.shape)
        if k == 150:
            theta[0, 1, 1] += 0.5  # a jump that saturates the command
        a, b = fast.step(theta), ref.step(theta)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.tau_reac, ref.tau_reac, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.velocity, ref.velocity, rtol=0, atol=1e-9)
    assert np.abs(ref.tau_ref).max() == pytest.approx(4.1), "the test should exercise saturation"


def test_controller_rejects_no_environments():
    sim = BilateralSim()
    with pytest.raises(ValueError, match="n_envs = 0"):
        BilateralController(BilateralConfig(), sim.gravity, 0.01, 0.0, n_envs=0)
