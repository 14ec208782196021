"""Rotary suspension elements of seed 002 (trackjax/vehicles/suspension.py): the Dahl
loop of the spring pack against its closed form (solve_ivp and reverse mode through an
RK loop), the torsion bar's wheel force by hand, the Suspension protocol, validation."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trackjax.protocols import Suspension
from trackjax.vehicles.suspension import (
    DEG,
    RotaryArm,
    SpringPack,
    TorsionBar,
    WheelDamper,
    dahl_loop_energy,
)

_ARM = RotaryArm(0.30, -40.0 * DEG, 20.0 * DEG)


def _pack(**kw):
    arm = RotaryArm(0.3, -40 * DEG, 20 * DEG)
    base = dict(spring_stiffness=1000.0, spring_friction=20.0, transition_angle=0.5 * DEG,
                arm=arm, rate_width=1e-3)
    return SpringPack(**(base | kw))


def _loop_energy(pack, amp, w, a_m=-25 * DEG):
    """Work of the pack torque over the 4th cycle of alpha = a_m + A sin(w t), integrated
    by solve_ivp (DOP853), independent of our RK4; the backbone's work per cycle is 0."""
    arm = pack.arm
    rate = jax.jit(lambda f, fd, h: pack.hysteresis_rate(f, fd, h))

    def rhs(t, y):
        a, ad = a_m + amp * np.sin(w * t), amp * w * np.cos(w * t)
        f = arm.arm_length * (np.sin(a) - np.sin(arm.alpha_rebound))
        fd = arm.arm_length * np.cos(a) * ad
        return [float(rate(f, fd, y[0])), y[0] * ad]  # h and the work integral of h dalpha

    period = 2 * math.pi / w
    sol = solve_ivp(rhs, (0, 4 * period), [0.0, 0.0], method="DOP853", rtol=1e-10,
                    atol=1e-10, dense_output=True)
    return sol.sol(4 * period)[1] - sol.sol(3 * period)[1]


@pytest.mark.parametrize("amp_deg", [1.0, 4.0])
def test_pack_hysteresis_energy_per_cycle(amp_deg):
    """The loop energy converges to the closed-form Dahl value as the rate width -> 0 (the
    tanh form of |alpha'| acts only near the reversals: error ~ omega_eps^2), and the closed
    form lies below the Coulomb value 4 M_c A by at most alpha_c/A."""
    amp, w = amp_deg * DEG, 2 * math.pi * 1.5
    pack = _pack(rate_width=1e-3)
    e_ref = dahl_loop_energy(amp, pack.friction_torque, pack.transition_angle)
    err = abs(_loop_energy(pack, amp, w) / e_ref - 1.0)
    err_coarse = abs(_loop_energy(_pack(rate_width=1e-2), amp, w) / e_ref - 1.0)
    assert err < 1e-4
    assert err < 0.05 * err_coarse  # converging (quadratically: ~0.01)
    coulomb = 4 * pack.friction_torque * amp
    assert e_ref < coulomb and (coulomb - e_ref) / coulomb < pack.transition_angle / amp


def test_reverse_mode_through_the_pack_loop():
    """Element level, reverse mode: jax.grad of the RK4 loop energy with respect to the
    friction torque and pre-sliding angle equals the closed form's derivative."""
    amp, w, n = 2.0 * DEG, 2 * math.pi * 1.5, 4000
    dt = 4 * (2 * math.pi / w) / n
    t = dt * np.arange(n + 1)

    def energy(theta):
        pack = dataclasses.replace(_pack(rate_width=1e-6), spring_friction=theta[0],
                                   transition_angle=theta[1])
        arm = pack.arm
        a = -25 * DEG + amp * jnp.sin(w * t)
        ad = amp * w * jnp.cos(w * t)
        f = arm.arm_length * (jnp.sin(a) - jnp.sin(arm.alpha_rebound))
        fd = arm.arm_length * jnp.cos(a) * ad

        def step(carry, k):  # Heun on h, trapezoid on the work (last cycle only)
            h, e = carry
            k1 = pack.hysteresis_rate(f[k], fd[k], h)
            k2 = pack.hysteresis_rate(f[k + 1], fd[k + 1], h + dt * k1)
            h1 = h + 0.5 * dt * (k1 + k2)
            last = (k >= 3 * n // 4).astype(h.dtype)
            return (h1, e + last * 0.5 * (h * ad[k] + h1 * ad[k + 1]) * dt), None

        (_, e), _ = jax.lax.scan(step, (jnp.zeros(()), jnp.zeros(())), jnp.arange(n))
        return e

    th = jnp.array([20.0, 0.5 * DEG])
    g = np.asarray(jax.jit(jax.grad(energy))(th))
    ref = lambda x: dahl_loop_energy(amp, 15 * x[0], x[1])
    for k in range(2):
        h = np.zeros(2)
        h[k] = 1e-5 * float(th[k])
        fd = (ref(np.asarray(th) + h) - ref(np.asarray(th) - h)) / (2 * h[k])
        np.testing.assert_allclose(g[k], fd, rtol=2e-3)


def test_torsion_bar_wheel_force_by_hand():
    """F = K (alpha - alpha_free) / (R cos alpha), alpha = arcsin(sin alpha0 + f/R)."""
    bar = TorsionBar(6360.0, _ARM, free_angle=-0.75)
    f = jnp.asarray([0.0, 0.05, 0.12])
    alpha = np.arcsin(np.sin(-40.0 * DEG) + np.asarray(f) / 0.3)
    hand = 6360.0 * (alpha + 0.75) / (0.3 * np.cos(alpha))
    np.testing.assert_allclose(bar.wheel_force(f, 0.0), hand, rtol=1e-13)
    assert bar.unloaded_angle == -0.75
    assert TorsionBar(6360.0, _ARM).unloaded_angle == _ARM.alpha_rebound
    np.testing.assert_allclose(bar.stroke(f), alpha - _ARM.alpha_rebound, rtol=1e-13)


def test_elements_satisfy_the_suspension_protocol():
    for el in (TorsionBar(6360.0, _ARM), _pack()):
        assert isinstance(el, Suspension)
        assert not el.has_state and el.linearisation_travels() == {}
        assert el.signals(0.05, 0.0) == {}


def test_validation_on_construction_names_the_field():
    with pytest.raises(ValueError, match="spring_friction = -1.0 N m.*>= 0"):
        _pack(spring_friction=-1.0)
    with pytest.raises(ValueError, match="n_springs = 0"):
        _pack(n_springs=0)
    with pytest.raises(ValueError, match="stiffness = 0.0 N m/rad"):
        TorsionBar(0.0, _ARM)
    with pytest.raises(ValueError, match="arm.alpha_bump.*out of range"):
        RotaryArm(0.3, 0.2, 0.1)
    with pytest.raises(ValueError, match="knee_velocity = 0.0 m/s"):
        WheelDamper(1e4, 1e3, 0.0)
    with pytest.raises(ValueError, match="arm.alpha_bump"):
        dataclasses.replace(_pack(), arm=dataclasses.replace(_ARM, alpha_bump=-0.9))
    # per-axle arrays (the platform's AxleSet) validate elementwise
    RotaryArm(jnp.full(3, 0.3), jnp.full(3, -0.7), jnp.full(3, 0.35))
    with pytest.raises(ValueError, match="arm.alpha_bump"):
        RotaryArm(jnp.full(3, 0.3), jnp.full(3, -0.7), jnp.asarray([0.35, -0.8, 0.35]))
