"""Rotary suspension elements of seed 002 (2S1 platform): torsion bar, logarithmic
spiral-spring pack with frictional hysteresis, and a lever damper at the wheel.

The torsion bar and the spring pack satisfy the Suspension protocol (trackjax.protocols:
``stroke(f)``, ``wheel_force(f, fdot)``, ``stroke_rate(f, fdot)``, ``travel_guess(load)``
and, from :class:`StatelessSuspension`, ``has_state = False``, ``rest_state``,
``signals``, ``linearisation_travels``), so the in-plane model takes them as its ``suspension`` too;
the damper adds to an axle's spring on the platform. The platform extends the protocol
by an optional internal (hysteresis) state ``h`` per element: ``wheel_force(f, fdot,
h=0)`` and ``hysteresis_rate(f, fdot, h)`` (zero for stateless elements). The 3-D
platform (:mod:`trackjax.vehicles.platform`) integrates ``h``; the in-plane model has no
internal states, so in it a :class:`SpringPack` acts through its backbone only (h = 0,
friction off) - use the platform for the hysteresis.

Kinematics (shared with the tracked-vehicle code, :mod:`trackjax.vehicles.kinematics`):
a trailing arm of length R turns about its pivot on the hull; the wheel travel (up,
relative to the hull) from full rebound is f = R (sin alpha - sin alpha0)
(``kin.wheel_travel``), inverted by ``kin.angle_from_travel``. The spring acts on the arm
angle alpha; by virtual work (F df = M dalpha) the wheel force of a torque M is::

    F = i M,   i = dalpha/df = 1/(R cos alpha)         [1/m], by forward-mode autodiff

(a) Linear torsion bar (seed 002 section 4.1, "linear, 1.11E+02 Nm/deg")::

    M = K (alpha - alpha_free)                          K [N m/rad]

(b) Logarithmic spiral-spring pack (seed 002 sections 2-4.2): n = 15 springs in parallel
    in a drum; each spring linear in the twist (the paper's simplification "linear
    characteristics in whole range") with Coulomb-like frictional hysteresis that the paper
    finds nearly independent of the drum oil pressure (so, as in the paper, no pressure
    input). Backbone M_k = n k_1 (alpha - alpha_free); friction torque M_h as a smooth Dahl
    element (Dahl 1968; the rate-independent Masing-type loop of a dry-friction pack)::

        dM_h/dt = (M_c/alpha_c) (alpha' - |alpha'|_eps M_h/M_c),   M_c = n m_c1
        M = M_k + M_h

    |x|_eps = x tanh(x/omega_eps): zero at x = 0 (exact stick at rest, no creep) and
    |x| up to an exponentially small error for |x| >> omega_eps (smooth_abs would bias it
    by -omega_eps everywhere, so the friction torque would overshoot M_c by a factor
    |x|/(|x| - omega_eps) while slipping). Widths: alpha_c (``transition_angle``) is the
    pre-sliding angle over which the friction builds up (63 % after alpha_c); omega_eps
    (``rate_width``) smooths |alpha'| at reversal. While slipping at |x| the friction
    tends to M_c / tanh(|x|/omega_eps) (0.5 % above M_c at |x| = 3 omega_eps). As
    alpha_c, omega_eps -> 0 this is M_h = M_c sign(alpha'), a rectangular friction loop of
    height 2 M_c. Energy dissipated per cycle for a sinusoidal twist of amplitude A (far
    from the rate width, closed form of the Dahl loop, tests/test_platform.py)::

        E = 4 [A M_c - (M_c + M_0) (alpha_c/2) (1 - exp(-2A/alpha_c))],
        M_0 = M_c tanh(A/alpha_c)                       (-> 4 M_c A as alpha_c -> 0)

(c) Lever damper at the wheel (seed 002 section 4: dampers on the first and last axles,
    "average damping characteristic" of Nabaglo et al. 2011, Fig. 5 - its numbers are not
    in the text; ours is a documented estimate). Smooth two-slope law of the wheel
    travel rate v = f' (positive in bump)::

        F_d = c_hi v + (c_lo - c_hi) v_k tanh(v/v_k),   times r_reb for v < 0 (smooth)

    slope c_lo below the knee v_k (valve closed), c_hi above (blow-off); the rebound
    factor is blended with sigmoid(v, v_k/10). v_k is the documented width.

Static angle: all springs are free at ``free_angle`` (default: the arm at full rebound).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_nonnegative, check_positive, check_range
from trackjax.hydraulics.smooth import sigmoid
from trackjax.hydraulics.strut import HPSState
from trackjax.vehicles import kinematics as kin

__all__ = [
    "StatelessSuspension",
    "RotaryArm",
    "TorsionBar",
    "SpringPack",
    "WheelDamper",
    "dahl_loop_energy",
    "pack_stiffness_for_frequency",
    "DEG",
]

DEG = math.pi / 180.0


class StatelessSuspension:
    """The Suspension protocol's members for a suspension without hydraulic states
    (trackjax.vehicles.inplane asks every suspension for them)."""

    has_state = False

    def rest_state(self, f) -> HPSState:
        """Hydraulic states at rest: none (every field None)."""
        return HPSState()

    def signals(self, f, fdot) -> dict:
        """Extra output signals at travel f, rate fdot: none."""
        return {}

    def linearisation_travels(self) -> dict:
        """Wheel travels at which trackjax.stepsize linearises besides the static
        equilibrium: none (no end stops modelled)."""
        return {}


@params_dataclass
class RotaryArm:
    """Trailing road-wheel arm of a rotary spring (SI scalars).

    arm_length: R, pivot to wheel centre [m];
    alpha_rebound: arm angle at full rebound, from the hull x axis (rearward), up positive
      [rad] (negative: wheel below the pivot);
    alpha_bump: arm angle at full bump [rad], > alpha_rebound.
    The functions of kinematics.py use only arm_length and alpha_rebound of an arm.
    """

    arm_length: float
    alpha_rebound: float
    alpha_bump: float

    def validate(self):
        check_positive("arm.arm_length", self.arm_length, "m")
        check_range("arm.alpha_rebound", self.alpha_rebound, -0.5 * math.pi, 0.5 * math.pi,
                    "rad", lo_open=True, hi_open=True)
        check_range("arm.alpha_bump", self.alpha_bump, -0.5 * math.pi, 0.5 * math.pi,
                    "rad", lo_open=True, hi_open=True)
        if np.any(np.asarray(self.alpha_bump) <= np.asarray(self.alpha_rebound)):
            raise ValueError(f"arm.alpha_bump = {self.alpha_bump!r} rad is out of range; "
                             f"allowed: > arm.alpha_rebound = {self.alpha_rebound!r} rad")
        return self

    def angle(self, f):
        return kin.angle_from_travel(self, f)

    def angle_and_ratio(self, f):
        """(alpha, i = dalpha/df) [rad, 1/m] by forward-mode autodiff."""
        f = jnp.asarray(f, dtype=jnp.result_type(f, float))
        return jax.jvp(lambda x: kin.angle_from_travel(self, x), (f,), (jnp.ones_like(f),))

    def travel(self, alpha):
        return kin.wheel_travel(self, alpha)


class _Rotary(StatelessSuspension):
    """Shared protocol methods of the rotary springs (arm, free_angle, stiffness)."""

    @property
    def unloaded_angle(self):
        """Arm angle at which the spring is free [rad]: free_angle, or alpha_rebound."""
        return self.arm.alpha_rebound if self.free_angle is None else self.free_angle

    def stroke(self, f):
        """Arm rotation from full rebound [rad] (the element's 'stroke')."""
        return self.arm.angle(f) - self.arm.alpha_rebound

    def stroke_rate(self, f, fdot):
        return self.arm.angle_and_ratio(f)[1] * fdot

    def torque(self, f):
        """Backbone torque M_k = K (alpha - alpha_free) [N m]."""
        return self.total_stiffness * (self.arm.angle(f) - self.unloaded_angle)

    def travel_guess(self, load):
        """Travel [m] for wheel load ``load`` [N] with the arm horizontal (a start value)."""
        r = self.arm.arm_length
        da = load * r / self.total_stiffness + self.unloaded_angle - self.arm.alpha_rebound
        return r * da


@params_dataclass
class TorsionBar(_Rotary):
    """Linear torsion bar on a trailing arm: M = K (alpha - alpha_free).

    stiffness: K [N m/rad] (seed 002: 1.11e2 N m/deg = 6360 N m/rad);
    arm: RotaryArm; free_angle: unloaded arm angle [rad] (None: alpha_rebound).
    """

    stiffness: float
    arm: RotaryArm
    free_angle: float | None = None

    @property
    def total_stiffness(self):
        return self.stiffness

    def validate(self):
        check_positive("stiffness", self.stiffness, "N m/rad")
        if self.free_angle is not None:
            check_range("free_angle", self.free_angle, -0.5 * math.pi, 0.5 * math.pi, "rad")
        return self

    def wheel_force(self, f, fdot, h=0.0):
        alpha, i = self.arm.angle_and_ratio(f)
        return i * self.stiffness * (alpha - self.unloaded_angle)

    def hysteresis_rate(self, f, fdot, h):
        return jnp.zeros_like(h)


@params_dataclass
class SpringPack(_Rotary):
    """Logarithmic spiral-spring pack: n springs in parallel, Dahl friction (module doc (b)).

    spring_stiffness: k_1 of one spring [N m/rad]; spring_friction: m_c1, friction torque
    of one spring [N m]; transition_angle: alpha_c, Dahl pre-sliding angle [rad];
    rate_width: omega_eps, smoothing of |alpha'| [rad/s]; arm: RotaryArm;
    free_angle: unloaded arm angle [rad] (None: alpha_rebound);
    n_springs: static, springs in the drum (seed 002: 15).
    """

    spring_stiffness: float
    spring_friction: float
    transition_angle: float
    arm: RotaryArm
    rate_width: float = 0.01
    free_angle: float | None = None
    n_springs: int = static_field(default=15)

    @property
    def total_stiffness(self):
        return self.n_springs * self.spring_stiffness

    @property
    def friction_torque(self):
        return self.n_springs * self.spring_friction

    def validate(self):
        if int(self.n_springs) != self.n_springs or self.n_springs < 1:
            raise ValueError(f"n_springs = {self.n_springs!r}; allowed: integer >= 1")
        check_positive("spring_stiffness", self.spring_stiffness, "N m/rad")
        check_nonnegative("spring_friction", self.spring_friction, "N m")
        check_positive("transition_angle", self.transition_angle, "rad")
        check_positive("rate_width", self.rate_width, "rad/s")
        if self.free_angle is not None:
            check_range("free_angle", self.free_angle, -0.5 * math.pi, 0.5 * math.pi, "rad")
        return self

    def wheel_force(self, f, fdot, h=0.0):
        """F = i (M_k + M_h) [N]; h: friction torque state M_h [N m] (0: backbone only)."""
        alpha, i = self.arm.angle_and_ratio(f)
        return i * (self.total_stiffness * (alpha - self.unloaded_angle) + h)

    def hysteresis_rate(self, f, fdot, h):
        """dM_h/dt [N m/s] of the smooth Dahl element."""
        omega = self.stroke_rate(f, fdot)
        a_c = self.transition_angle
        abs_omega = omega * jnp.tanh(omega / self.rate_width)
        return (self.friction_torque * omega - abs_omega * h) / a_c


@params_dataclass
class WheelDamper:
    """Two-slope lever damper at the wheel (module doc (c)); added to an axle's spring.

    low_speed_damping: c_lo [N s/m]; high_speed_damping: c_hi [N s/m];
    knee_velocity: v_k [m/s] (also the smoothing width); rebound_factor: r_reb [-].
    """

    low_speed_damping: float
    high_speed_damping: float
    knee_velocity: float
    rebound_factor: float = 1.0

    def validate(self):
        check_positive("low_speed_damping", self.low_speed_damping, "N s/m")
        check_nonnegative("high_speed_damping", self.high_speed_damping, "N s/m")
        check_positive("knee_velocity", self.knee_velocity, "m/s")
        check_positive("rebound_factor", self.rebound_factor)
        return self

    def force(self, v):
        vk = self.knee_velocity
        base = self.high_speed_damping * v + (
            self.low_speed_damping - self.high_speed_damping) * vk * jnp.tanh(v / vk)
        scale = 1.0 + (self.rebound_factor - 1.0) * sigmoid(-v, 0.1 * vk)
        return scale * base

    def wheel_force(self, f, fdot, h=0.0):
        return self.force(fdot)

    def hysteresis_rate(self, f, fdot, h):
        return jnp.zeros_like(h)


def dahl_loop_energy(amplitude, friction_torque, transition_angle):
    """Closed-form energy per cycle [J] of the Dahl loop at twist amplitude A [rad]."""
    a, mc, ac = amplitude, friction_torque, transition_angle
    m0 = mc * math.tanh(a / ac)
    return 4.0 * (a * mc - (mc + m0) * 0.5 * ac * (1.0 - math.exp(-2.0 * a / ac)))


def pack_stiffness_for_frequency(freq, mass, arm, gravity=9.81, free_angle=None):
    """Pack torsional stiffness K [N m/rad] whose arm carries ``mass`` [kg] at rest with a
    linearised wheel rate k_w = mass (2 pi freq)^2 (the test-stand natural frequency).

    Solved with scipy (a preset constant, not differentiable). k_w = dF/df at the static
    angle, F = K (alpha - alpha_free)/(R cos alpha); friction is left out (backbone).
    arm: a RotaryArm with scalar fields.
    """
    from scipy.optimize import brentq

    check_positive("freq", freq, "Hz")
    check_positive("mass", mass, "kg")
    r, a0 = float(arm.arm_length), float(arm.alpha_rebound)
    af = a0 if free_angle is None else float(free_angle)
    load = mass * gravity
    target = mass * (2.0 * math.pi * freq) ** 2

    def rate(k):
        a = brentq(lambda x: k * (x - af) / (r * math.cos(x)) - load, af, 0.5 * math.pi - 1e-6)
        dfda = r * math.cos(a)
        dforce_da = k / (r * math.cos(a)) + k * (a - af) * math.sin(a) / (r * math.cos(a) ** 2)
        return dforce_da / dfda

    k_lo = load * r / max(-af, 1e-3)  # static arm horizontal (rate rises with K beyond)
    return brentq(lambda k: rate(k) - target, k_lo, 1e3 * k_lo)
