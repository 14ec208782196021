"""Assembled strut models: seed-003 Models 1 and 2, a consistent strut, the seed-001 unit.

Sign convention for every strut here: ``stroke`` s is the compression of the strut
[m] (s grows when the wheel moves up relative to the body), ``velocity`` is ds/dt, and
``force(s, v)`` is the force the strut exerts pushing its two ends apart [N] (positive
in compression). A vehicle applies +F to the body and -F to the axle / arm.

1. ``Seed003Strut`` — Models 1 and 2 of seed 003 **as written**, about the static
   equilibrium. With z = z_b - z_a = -s (extension positive, the paper's variable) and
   V_a = V0 + A3 z (eq. 4)::

     F_k  = p0 A3 ((V0/V_a)^n - 1)                                        (eqs. 2, 4)
     Model 1 (eq. 12):
       F_c  = -rho (A1-A2)^3 |z'| z' / (2 Cd^2 A13^2) + p0 (A2-A3)((V0/V_a)^n - 1)
     Model 2 (eq. 14):
       F_cn = -rho |z'| z' / (2 Cd^2) [A1 (A1-A2)^2/A13^2 + A2 (A3^2/A12^2 - (A1-A2)^2/A13^2)]
              + p0 (A2-A3)((V0/V_a)^n - 1)
     F_h = F_k + F_c                                                        (eqs. 1, 13)

   Readings of the printed equations (each one documented in docs/seed003.md too):
   (a) eq. 5 prints F_k without the exponent n although it is "the combination of eqs. 4
   and 2"; we keep n. (b) eq. 14 prints the gas term as p0 (A3 - A2)(V0/V_a - 1)^n: the
   base is negative in extension (NaN for non-integer n) and the factor (A3 - A2) < 0
   would make the gas soften the strut; we use Model 1's term p0 (A2 - A3)((V0/V_a)^n - 1),
   so that Models 1 and 2 differ only in their damping, as the paper's Fig. 3 suggests.
   (c) The floating-piston term -(m_d/A3)(z_d'' A3 - g A2) of eqs. 12 and 14 is dropped:
   Table 1 gives neither m_d nor the kinematics of z_d (m_d = 0 makes it vanish exactly).
   (d) Table 1 prints A3 = 1.3x10^3 m^2; read as 1.3x10^-3 m^2. (e) rho is not given in
   Table 1; we use 870 kg/m^3 (seed 001 Table 3). (f) |z'| is exact here (z'|z'| is C1).
   (g) p0 is "the initial absolute pressure" but F_k = 0 at z = 0, so the model is a
   deviation model about the static position; the vehicle runs it without gravity, as
   eqs. 15-16 are written.

2. ``ConsistentStrut`` — a physically consistent strut from the components, with the
   seed-003 geometry. Absolute gas pressure, gas volume at full extension V0 at charge
   pressure p0; the rod (area A2) displaces oil into the gas chamber (through the
   orifice A12 when ``rod_orifice`` is on — Model 2's third chamber) and the annulus
   (A1 - A2) pumps oil through the orifice A13::

     V   = V0 - A2 s,   p = p0 (V0/V)^n                              (seed 001 eq. 17)
     F   = (p - p_atm) A2 + (A1 - A2) dp13 + A2 dp12 + F_friction + F_stop
     dp13 = rho ((A1-A2) s')^2 sign(s') / (2 Cd^2 A13^2)               (seed 003 eq. 9)
     dp12 = rho (A2 s')^2 sign(s') / (2 Cd^2 A12^2)

   The power balance F s' = d(gas energy)/dt + dissipation holds term by term. Seal
   friction is the Stribeck law of friction.py; end stops at s = 0 and s = ``stroke_max``
   (which must leave a positive gas volume: V0 - A2 stroke_max > 0, checked).

3. ``HPSUnit`` — the seed-001 cylinder + damping tube + accumulator (section 2.3)::

     F = F_s + F_c + F_f                                                   (eq. 9)
     F_s = (p - p_atm) A_s,  p = p0 (V0/V)^n,  V = V0 - A_s s             (eqs. 3, 17)
     F_c = dp_tube(Q) A_s,   Q = A_s s'                               (eqs. 7, 13-16)
     F_f = seal friction (eqs. 10-12, smooth form)
     plus end stops at s = 0 and s = stroke_max (the relief valves stay closed, as in
     the paper's studies).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from trackjax._tree import register_params
from trackjax._validate import check_nonnegative, check_positive, check_range
from trackjax.hydraulics.friction import seal_friction_han, stribeck_friction
from trackjax.hydraulics.gas import P_ATM, gas_pressure
from trackjax.hydraulics.restriction import orifice_dp, tube_dp
from trackjax.hydraulics.smooth import safe_pow
from trackjax.hydraulics.stops import end_stop_force

__all__ = ["Seed003Strut", "ConsistentStrut", "HPSUnit", "check_polytropic_exponent"]


def check_polytropic_exponent(n):
    check_range("polytropic exponent n", n, 1.0, 1.67)




@dataclasses.dataclass(frozen=True)
class Seed003Strut:
    """Seed 003 strut Model 1 or Model 2 as written (deviation model about static).

    Fields (SI, scalars):
      p0: gas pressure at the static position [Pa] (Table 1: 1.5e6)
      v0: gas volume at the static position [m^3] (Table 1: 1.3e-4)
      n: polytropic exponent [-] (1 < n < 1.4 in the paper; we allow [1, 1.67])
      a1: cylinder area [m^2]; a2: rod area [m^2]; a3: floating-piston area [m^2]
      a12: orifice area chamber 1-2 [m^2] (Model 2 only); a13: orifice area 1-3 [m^2]
      cd: discharge coefficient [-]; rho: oil density [kg/m^3]
      model: 1 or 2 (static metadata)
    """

    p0: float
    v0: float
    n: float
    a1: float
    a2: float
    a3: float
    a12: float
    a13: float
    cd: float
    rho: float
    model: int = 1

    uses_gravity = False  # eqs. 15-16 are written about the static equilibrium

    def validate(self):
        for name in ("p0", "v0", "a1", "a2", "a3", "a12", "a13", "rho"):
            check_positive(f"strut.{name}", getattr(self, name))
        check_range("strut.cd", self.cd, 0.0, 1.0, lo_open=True)
        check_polytropic_exponent(self.n)
        if self.model not in (1, 2):
            raise ValueError(f"strut.model = {self.model!r}; allowed: 1 or 2")
        if float(self.a1) <= float(self.a2):
            raise ValueError(
                f"strut.a1 = {self.a1} must exceed the rod area strut.a2 = {self.a2} "
                "(annulus area a1 - a2 > 0)"
            )
        return self

    def damping_coefficient(self):
        """Quadratic damping coefficient c2 with F_damp = -c2 |z'| z' [N s^2/m^2]."""
        ann = self.a1 - self.a2
        if self.model == 1:
            geom = ann**3 / self.a13**2
        else:
            geom = self.a1 * ann**2 / self.a13**2 + self.a2 * (
                self.a3**2 / self.a12**2 - ann**2 / self.a13**2
            )
        return self.rho * geom / (2.0 * self.cd**2)

    def max_compression(self):
        """Stroke at which V_a reaches zero: V0/A3 [m]."""
        return self.v0 / self.a3

    def force(self, stroke, velocity):
        z = -stroke
        zdot = -velocity
        va = self.v0 + self.a3 * z
        ratio_n = safe_pow(self.v0 / va, self.n)
        f_k = self.p0 * self.a3 * (ratio_n - 1.0)
        f_gas_c = self.p0 * (self.a2 - self.a3) * (ratio_n - 1.0)
        f_damp = -self.damping_coefficient() * jnp.abs(zdot) * zdot
        return f_k + f_gas_c + f_damp


register_params(Seed003Strut, meta=("model",))


@dataclasses.dataclass(frozen=True)
class ConsistentStrut:
    """Physically consistent gas-oil strut with seed-003 geometry (see module doc).

    Fields (SI, scalars):
      p0: absolute gas charge pressure at full extension [Pa]
      v0: gas volume at full extension [m^3]
      n: polytropic exponent [-], [1, 1.67]
      a1, a2: cylinder and rod areas [m^2] (a1 > a2)
      a12: rod-chamber orifice area [m^2] (used when rod_orifice)
      a13: annulus orifice area [m^2]
      cd: discharge coefficient [-]; rho: oil density [kg/m^3]
      stroke_max: bump-stop position, compression from full extension [m]
      stop_stiffness [N/m], stop_damping [N s/m], stop_width [m]
      f_coulomb, f_static [N], v_stribeck [m/s], c_viscous [N s/m]: seal friction
      friction_width: smoothing velocity of the friction sign [m/s]
      p_atm: ambient pressure [Pa]
      rod_orifice: static flag, True for the three-chamber (Model 2) topology
    """

    p0: float
    v0: float
    n: float
    a1: float
    a2: float
    a12: float
    a13: float
    cd: float
    rho: float
    stroke_max: float
    stop_stiffness: float = 2.0e7
    stop_damping: float = 2.0e4
    stop_width: float = 5.0e-4
    f_coulomb: float = 0.0
    f_static: float = 0.0
    v_stribeck: float = 0.01
    c_viscous: float = 0.0
    friction_width: float = 1.0e-3
    p_atm: float = P_ATM
    rod_orifice: bool = False

    uses_gravity = True

    def validate(self):
        for name in ("p0", "v0", "a1", "a2", "a12", "a13", "rho", "stroke_max",
                     "stop_width", "v_stribeck", "friction_width", "p_atm"):
            check_positive(f"strut.{name}", getattr(self, name))
        for name in ("stop_stiffness", "stop_damping", "f_coulomb", "f_static", "c_viscous"):
            check_nonnegative(f"strut.{name}", getattr(self, name))
        check_range("strut.cd", self.cd, 0.0, 1.0, lo_open=True)
        check_polytropic_exponent(self.n)
        if float(self.a1) <= float(self.a2):
            raise ValueError(f"strut.a1 = {self.a1} must exceed strut.a2 = {self.a2}")
        if float(self.p0) <= float(self.p_atm):
            raise ValueError(
                f"strut.p0 = {self.p0} Pa is an absolute charge pressure and must exceed "
                f"p_atm = {self.p_atm} Pa"
            )
        vmax = float(self.v0) / float(self.a2)
        if float(self.stroke_max) >= vmax:
            raise ValueError(
                f"strut.stroke_max = {self.stroke_max} m leaves no gas volume: allowed range "
                f"(0, {vmax:.4g}) m (v0/a2); the bump stop must engage before V reaches 0"
            )
        return self

    def gas_volume(self, stroke):
        return self.v0 - self.a2 * stroke

    def gas_pressure(self, stroke):
        return gas_pressure(self.gas_volume(stroke), self.p0, self.v0, self.n)

    def force(self, stroke, velocity):
        f_gas = (self.gas_pressure(stroke) - self.p_atm) * self.a2
        ann = self.a1 - self.a2
        q13 = ann * velocity
        f_damp = ann * orifice_dp(q13, self.a13, self.cd, self.rho)
        if self.rod_orifice:
            f_damp = f_damp + self.a2 * orifice_dp(self.a2 * velocity, self.a12, self.cd, self.rho)
        f_fric = -stribeck_friction(velocity, self.f_coulomb, self.f_static, self.v_stribeck,
                                    self.c_viscous, self.friction_width)
        f_stop = -end_stop_force(stroke, velocity, 0.0, self.stroke_max, self.stop_stiffness,
                                 self.stop_damping, self.stop_width)
        return f_gas + f_damp + f_fric + f_stop


register_params(ConsistentStrut, meta=("rod_orifice",))


@dataclasses.dataclass(frozen=True)
class HPSUnit:
    """Seed-001 hydropneumatic unit: cylinder + damping tube + accumulator (section 2.3).

    Fields (SI, scalars; defaults are seed 001 Table 3 / our documented choices):
      area: actuation-cylinder section area A_s [m^2] (4.4e-3)
      tube_length [m] (1.2), tube_diameter [m] (6e-3)
      p0: absolute accumulator charge pressure at V0 [Pa] (6.8e6, read as absolute)
      v0: accumulator gas volume at full extension [m^3] (0.85e-3)
      n: polytropic exponent [-] (1.3)
      rho: oil density [kg/m^3] (870); nu: kinematic viscosity [m^2/s] (10 cSt = 1e-5)
      stroke_max: bump-stop position [m]; must satisfy v0 - area*stroke_max > 0
      stop_stiffness [N/m], stop_damping [N s/m], stop_width [m]
      f_piston, f_rod: static seal friction forces [N]; mu_d1, mu_d2 [-];
      v_tr1, v_tr2: transition velocities [m/s]; friction_width [m/s]
      re_crit [-] (2000) and re_width [-] (100): laminar/turbulent blend
      p_atm: ambient pressure [Pa]
    """

    area: float = 4.4e-3
    tube_length: float = 1.2
    tube_diameter: float = 6.0e-3
    p0: float = 6.8e6
    v0: float = 0.85e-3
    n: float = 1.3
    rho: float = 870.0
    nu: float = 1.0e-5
    stroke_max: float = 0.17
    stop_stiffness: float = 5.0e7
    stop_damping: float = 5.0e4
    stop_width: float = 1.0e-3
    f_piston: float = 200.0
    f_rod: float = 200.0
    mu_d1: float = 0.3
    mu_d2: float = 0.3
    v_tr1: float = 0.01
    v_tr2: float = 0.01
    friction_width: float = 1.0e-3
    re_crit: float = 2000.0
    re_width: float = 100.0
    p_atm: float = P_ATM

    uses_gravity = True

    def validate(self):
        for name in ("area", "tube_length", "tube_diameter", "p0", "v0", "rho", "nu",
                     "stroke_max", "stop_width", "v_tr1", "v_tr2", "friction_width",
                     "re_crit", "re_width", "p_atm"):
            check_positive(f"unit.{name}", getattr(self, name))
        for name in ("stop_stiffness", "stop_damping", "f_piston", "f_rod"):
            check_nonnegative(f"unit.{name}", getattr(self, name))
        check_range("unit.mu_d1", self.mu_d1, 0.0, 1.0)
        check_range("unit.mu_d2", self.mu_d2, 0.0, 1.0)
        check_polytropic_exponent(self.n)
        if float(self.p0) <= float(self.p_atm):
            raise ValueError(f"unit.p0 = {self.p0} Pa (absolute) must exceed p_atm = {self.p_atm}")
        vmax = float(self.v0) / float(self.area)
        if float(self.stroke_max) >= vmax:
            raise ValueError(
                f"unit.stroke_max = {self.stroke_max} m leaves no gas volume: allowed range "
                f"(0, {vmax:.4g}) m (v0/area); the bump stop must engage before V reaches 0"
            )
        return self

    def gas_pressure(self, stroke):
        return gas_pressure(self.v0 - self.area * stroke, self.p0, self.v0, self.n)

    def gas_force(self, stroke):
        return (self.gas_pressure(stroke) - self.p_atm) * self.area

    def damping_force(self, velocity):
        q = self.area * velocity
        dp = tube_dp(q, self.tube_diameter, self.tube_length, self.rho, self.nu,
                     self.re_crit, self.re_width)
        return dp * self.area

    def friction_force(self, velocity):
        """Friction resisting the relative motion, push-apart positive [N]."""
        return -seal_friction_han(velocity, self.f_piston, self.f_rod, self.mu_d1, self.mu_d2,
                                  self.v_tr1, self.v_tr2, self.friction_width)

    def stop_force(self, stroke, velocity):
        return -end_stop_force(stroke, velocity, 0.0, self.stroke_max, self.stop_stiffness,
                               self.stop_damping, self.stop_width)

    def force(self, stroke, velocity):
        return (self.gas_force(stroke) + self.damping_force(velocity)
                + self.friction_force(velocity) + self.stop_force(stroke, velocity))


register_params(HPSUnit)
