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
   End stops (not in seed 003): with ``end_stops = True`` (the default) the smooth
   penalty stops of stops.py act at s = +stop_bump (compression from static) and
   s = -stop_rebound, F_h += F_stop(s, s'); the preset puts the bump stop at 75 % of
   V0/A3, where V_a would vanish (Table 1's V0/A3 = 0.1 m is passed on class E
   without stops). ``end_stops = False`` is eqs. 12 and 14 as written.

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
     (+ dp_valve(Q) with the optional series valve ``HPSUnit.valve``, class doc)
     F_f = seal friction (eqs. 10-12, smooth form)
     plus end stops at s = 0 and s = stroke_max (the relief valves stay closed, as in
     the paper's studies).

   That is the stateless ``HPSUnit.force``. The dynamic unit (oil-column inertia with
   compressible cylinder oil, cavitation floor, thermal / real gas; states ``HPSState``),
   the vehicles' default, is written out in the class docstring; ``PAPER_AS_WRITTEN``
   switches it back to the law above.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_choice, check_nonnegative, check_positive, check_range
from trackjax.hydraulics.friction import seal_friction_han, stribeck_friction
from trackjax.hydraulics.gas import (
    P_ATM,
    check_gas_spring,
    gas_pressure,
    thermal_gas_pressure,
    thermal_gas_rhs,
)
from trackjax.hydraulics.realgas import bwr_density, bwr_pressure, real_gas_temperature_rhs
from trackjax.hydraulics.restriction import inertance, orifice_dp, tube_area, tube_dp
from trackjax.hydraulics.smooth import safe_pow, softplus
from trackjax.hydraulics.stops import end_stop_force
from trackjax.hydraulics.valve import KnotLaw, geometric_knots
from trackjax.solvers import newton_implicit_elementwise

__all__ = ["Seed003Strut", "ConsistentStrut", "HPSUnit", "HPSState", "GAS_MODELS",
           "PAPER_AS_WRITTEN", "check_polytropic_exponent", "with_valve", "unit_stations"]


def check_polytropic_exponent(n):
    """ValueError unless 1 <= n <= 1.67 (isothermal to adiabatic monatomic gas)."""
    check_range("polytropic exponent n", n, 1.0, 1.67)


@params_dataclass
class Seed003Strut:
    """Seed 003 strut Model 1 or Model 2 as written (deviation model about static).

    Fields (SI, scalars):
      p0: gas pressure at the static position [Pa] (Table 1: 1.5e6)
      v0: gas volume at the static position [m^3] (Table 1: 1.3e-4)
      n: polytropic exponent [-] (1 < n < 1.4 in the paper; we allow [1, 1.67])
      a1: cylinder area [m^2]; a2: rod area [m^2]; a3: floating-piston area [m^2]
      a12: orifice area chamber 1-2 [m^2] (Model 2 only); a13: orifice area 1-3 [m^2]
      cd: discharge coefficient [-]; rho: oil density [kg/m^3]
      stop_bump, stop_rebound: stroke from static at which the bump / rebound stop
        engages [m] (> 0; stop_bump < V0/A3); stop_stiffness [N/m], stop_damping
        [N s/m], stop_width [m]: the penalty stop of stops.py
      model: 1 or 2 (static metadata)
      end_stops: static flag, False = seed 003 as written (no stops)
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
    stop_bump: float = 0.075
    stop_rebound: float = 0.075
    stop_stiffness: float = 2.0e7
    stop_damping: float = 2.0e4
    stop_width: float = 5.0e-4
    model: int = static_field(default=1)
    end_stops: bool = static_field(default=True)

    uses_gravity = False  # eqs. 15-16 are written about the static equilibrium

    def validate(self):
        for name in ("p0", "v0", "a1", "a2", "a3", "a12", "a13", "rho"):
            check_positive(f"strut.{name}", getattr(self, name))
        check_range("strut.cd", self.cd, 0.0, 1.0, lo_open=True)
        check_polytropic_exponent(self.n)
        if self.model not in (1, 2):
            raise ValueError(f"strut.model = {self.model!r}; allowed: 1 or 2")
        if not isinstance(self.end_stops, bool):
            raise ValueError(f"strut.end_stops = {self.end_stops!r}; allowed: True or False")
        for name in ("stop_rebound", "stop_width"):
            check_positive(f"strut.{name}", getattr(self, name), "m")
        for name in ("stop_stiffness", "stop_damping"):
            check_nonnegative(f"strut.{name}", getattr(self, name))
        check_positive("strut.stop_bump", self.stop_bump, "m")
        s_max = np.asarray(self.v0) / np.asarray(self.a3)
        if np.any(np.asarray(self.stop_bump) >= s_max):
            raise ValueError(f"strut.stop_bump = {self.stop_bump!r} m is out of range; allowed "
                             f"range: (0, v0/a3 = {s_max!r}) m (the gas volume must stay > 0)")
        if np.any(np.asarray(self.a1) <= np.asarray(self.a2)):
            raise ValueError(
                f"strut.a1 = {self.a1} must exceed the rod area strut.a2 = {self.a2} "
                "(annulus area a1 - a2 > 0)"
            )
        return self

    def linearisation_strokes(self) -> dict:
        """Strokes 2 smoothing widths past each end stop [m] (where trackjax.stepsize
        linearises besides the static equilibrium); {} without stops."""
        if not self.end_stops:
            return {}
        return {"bump stop": self.stop_bump + 2 * self.stop_width,
                "rebound stop": -self.stop_rebound - 2 * self.stop_width}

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
        force = f_k + f_gas_c + f_damp
        if self.end_stops:
            force = force - end_stop_force(stroke, velocity, -self.stop_rebound, self.stop_bump,
                                           self.stop_stiffness, self.stop_damping,
                                           self.stop_width)
        return force


@params_dataclass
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
    rod_orifice: bool = static_field(default=False)

    uses_gravity = True

    def validate(self):
        for name in ("p0", "v0", "a1", "a2", "a12", "a13", "rho", "stroke_max",
                     "stop_width", "v_stribeck", "friction_width", "p_atm"):
            check_positive(f"strut.{name}", getattr(self, name))
        for name in ("stop_stiffness", "stop_damping", "f_coulomb", "f_static", "c_viscous"):
            check_nonnegative(f"strut.{name}", getattr(self, name))
        check_range("strut.cd", self.cd, 0.0, 1.0, lo_open=True)
        check_polytropic_exponent(self.n)
        if np.any(np.asarray(self.a1) <= np.asarray(self.a2)):
            raise ValueError(f"strut.a1 = {self.a1} must exceed strut.a2 = {self.a2}")
        check_gas_spring(self.p0, self.v0, self.a2, self.stroke_max, self.p_atm)
        return self

    def linearisation_strokes(self) -> dict:
        """Strokes 2 smoothing widths past the bump stop (stroke_max) and the rebound
        stop (0) [m], where trackjax.stepsize linearises besides the static equilibrium."""
        return {"bump stop": self.stroke_max + 2 * self.stop_width,
                "rebound stop": -2 * self.stop_width}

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


GAS_MODELS = ("polytropic", "thermal", "thermal_real")
REST_NEWTON_STEPS = 8
"""Newton steps of :meth:`HPSUnit.rest_state` before its differentiable step: 4 converge
to ~1e-16 at the static strokes, but past the bump stop (s = 0.19 m, p_g ~ 86 MPa) 4 leave
0.4 % and 8 converge (the lever-ratio checks up to f = 0.37 m, tests/test_kinematics.py)."""
PAPER_AS_WRITTEN = {"oil_column": False, "cavitation": False, "gas_model": "polytropic"}


class HPSState(NamedTuple):
    """Hydraulic state of an HPS unit (scalars, or (N,) for N units); None where off.

    dvol: dV, oil volume compressed into the cylinder compliance [m^3] (``oil_column``);
    flow: Q, damping-tube flow toward the accumulator [m^3/s] (``oil_column``);
    temp: T, accumulator gas temperature [K] (``gas_model`` "thermal", "thermal_real").
    """

    dvol: jax.Array | None = None
    flow: jax.Array | None = None
    temp: jax.Array | None = None


@params_dataclass
class HPSUnit:
    """Seed-001 hydropneumatic unit: cylinder + damping tube + accumulator (section 2.3).

    Two forms share the fields.

    (a) ``force(s, v)``, stateless: the paper's eq. 9 with eqs. 3, 7, 13-17 (module doc,
    item 3): incompressible oil, no oil-column inertia, polytropic gas from the charge
    (p0, V0). identify/ and kinematics.py use it; ``oil_column`` and ``gas_model`` do not
    act on it. With ``cavitation`` on, its cylinder pressure is floored (below):
    p_c = p_cav + softplus(p_g + dp_tube(A_s s') - p_cav, w_cav).

    (b) the dynamic unit (``evaluate``, ``rest_state``; the vehicles use it when
    ``has_state``), state ``HPSState``::

      oil column (oil_column = True):
        dV' = A_s s' - Q                                      (oil volume, cylinder side)
        Q'  = (p_c - p_g - dp_tube(Q)) / I,  I = rho l / A_t  (slug momentum: fluid
              inertance, Merritt, Hydraulic Control Systems, Wiley 1967; restriction.py)
        p_lin = p_atm + beta dV / V_c                        (linear oil, effective
              bulk modulus beta over a FIXED cylinder + hose oil volume V_c)
        X = A_s s - (dV - dV_ref),  V_g = V0 - X,  dV_ref = (p0 - p_atm) V_c / beta
              (oil conservation: the gas follows int Q, not the stroke; dV_ref is dV
              at the charge state, so beta -> inf gives X = A_s s)
      without it: Q = A_s s', X = A_s s, p_lin = p_g + dp_tube(A_s s')   (the paper)
      cavitation (cavitation = True): p_c = p_cav + softplus(p_lin - p_cav, w_cav),
        else p_c = p_lin; cavity volume V_cav = (p_c - p_lin) V_c / beta >= 0 (the oil
        "missing" below the floor, an output; = V_c/beta w_cav softplus((p_cav - p_lin)/w))
      gas, V_g' = -Q:
        "polytropic":   p_g = p0 (V0/V_g)^n                            (eq. 17)
        "thermal":      ideal gas, m R = p0 V0 / T0, p_g = p0 (V0/V_g)(T/T0),
                        T' = (T_w - T)/tau - (gamma - 1) T V_g'/V_g    (gas.thermal_gas_rhs;
                        Pourmovahed & Otis, J. Dyn. Sys. Meas. Control 112 (1990) 116)
        "thermal_real": N2 by Benedict-Webb-Rubin, m = V0 rho_BWR(p0, T0),
                        p_g = p_BWR(m/V_g, T), T' = realgas.real_gas_temperature_rhs
                        (real-gas energy equation, Otis & Pourmovahed 1985)
      F = (p_c - p_atm) A_s + F_f(s') + F_stop(s, s')

    Limits: beta -> inf gives dV -> dV_ref, Q -> A_s s' and F -> force(s, s') + m_eq s''
    with the equivalent mass of the slug at the piston m_eq = I A_s^2 = rho l A_s^2 / A_t
    (715 kg at d = 6 mm, 1608 kg at 4 mm); PAPER_AS_WRITTEN (oil_column and cavitation off,
    polytropic gas) is (a) exactly. With the piston held, the slug oscillates between the
    two compliances V_c/beta and V_g/(n p_g): omega^2 = (beta/V_c + n p_g/V_g)/I (30 Hz at
    d = 6 mm and s = 0.05 m; the oil term is 98 % of it).

    Approximations: V_c does not vary with the stroke (the cylinder oil A_s (S - s) changes
    by about +-25 % over the strokes used, the oil-column frequency by about +-12 %); the
    tube oil is one rigid slug (the line's first acoustic mode, c/(2 l) ~ 550 Hz, is far
    above the vehicle's band), its compliance lumped into V_c; dp_tube is the steady loss
    of eqs. 13-16 at the instantaneous Q (quasi-steady friction); the accumulator's
    separator (piston/bladder) mass, the hose inertia and the oil's own heating are not
    modelled; below p_cav the released gas is an ideal cavity at p_cav (it re-dissolves
    at once when the pressure recovers: no release/absorption lag).

    Rest (``rest_state``): Q = 0, T = T_w, and dV solves p_c(dV) = p_g(V_g(s, dV), T_w),
    monotone in dV (slope beta/V_c + n p_g/V_g > 0): Newton from the incompressible
    guess, ``REST_NEWTON_STEPS`` steps under stop_gradient, then one live step, which
    carries the implicit derivative (trackjax.solvers.newton_implicit_elementwise). With
    the thermal gas the unit at rest is isothermal at T_w (p_g = p0 V0 T_w/(V_g T0)), not
    polytropic from the charge.

    Series valve (``valve``, optional; None: no valve, the unit exactly as above). A
    nonparametric pressure-flow law in series with the damping tube, between the cylinder
    and the accumulator: a trackjax.hydraulics.valve.KnotLaw in the tube flow Q [m^3/s]
    (positive toward the accumulator, i.e. in compression), slopes in Pa s/m^3 (k segments
    per direction, static knots in m^3/s; monotone, dp_valve(0) = 0). Its drop adds to the
    tube loss wherever the loss enters (``tube_dp``: form (a), Q = A_s s', and the oil
    column of (b))::

      dp_tube(Q)  ->  dp_tube(Q) + dp_valve(Q),
      dp_valve(Q) = sum_j c_j [h_j(Q) - h_j(0)] - sum_j r_j [h_j(-Q) - h_j(0)]  (valve.py)

    e.g. form (a): F_c = (dp_tube(A_s s') + dp_valve(A_s s')) A_s. The law is passive
    (dp_valve Q >= 0), so the energy balance below holds with dp_tube + dp_valve as the
    loss. Per-station units ((N,) fields) carry slopes (N, k) (one law per station);
    ``with_valve`` builds one with geometric knots on a flow range.

    Energy (tests/test_hps_dynamics.py): F s' = d/dt[E_gas + E_oil + I Q^2/2] + dp_tube Q
    + heat to the wall - (F_f + F_stop) s', E_oil = int (p_c - p_atm) d(dV), E_gas = U +
    p_atm V_g (polytropic: U = p V/(n - 1); ideal thermal: m c_v T, heat m c_v (T - T_w)/tau).

    Fields (SI, scalars or (N,); defaults are seed 001 Table 3 / our documented choices):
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
      oil_bulk_modulus: effective bulk modulus beta of the cylinder oil [Pa] (1.0e9):
        mineral oil alone ~1.4-1.8 GPa; the steel cylinder, the hose and entrained air
        lower the effective value, and 1 GPa is the usual design value (Merritt 1967,
        ch. 2, effective bulk modulus; Manring, Hydraulic Control Systems, Wiley 2005,
        ch. 2); identify's oil_compressibility effect starts from the same value
      cylinder_oil_volume: V_c, oil volume in the cylinder compliance [m^3] (7.5e-4):
        our estimate, A_s (S - s_st) = 4.4e-3 (0.20 - 0.045) = 6.8e-4 (the cylinder oil at
        the static stroke, S = Table 2's design stroke), + half the tube oil (1.7e-5 at
        d = 6 mm, lumped), + ~5e-5 ports and hose; fixed (does not follow s or d)
      cavitation_pressure: p_cav, absolute gas-release pressure of the oil [Pa] (1.0e4):
        air dissolved in mineral oil comes out below its saturation pressure (~p_atm)
        and massively near vacuum, vapour at ~1e2 Pa; 0.1 bar absolute is our estimate of
        the effective floor. The rebound force limit it sets, (p_cav - p_atm) A_s =
        -0.40 kN, moves by 0.04 kN over p_cav in [0, 2e4] Pa: the choice hardly matters
      cavitation_width: w_cav, smoothing width of the floor [Pa] (1.0e4); at p_lin = p_cav
        the floor adds w_cav ln 2, at p_lin = p_atm 1 Pa; w_cav -> 0 is max(p_lin, p_cav)
      gas_time_constant: tau = m c_v/(h A_w), thermal time constant of the gas [s] (10):
        our estimate for the 0.85 L accumulator: m c_v = 0.066 kg x 745 J/(kg K) = 49 J/K,
        wall A_w ~ 0.05 m^2 (L/D = 1), free convection of N2 at ~10 MPa h ~ 50-100
        W/(m^2 K) -> tau ~ 5-20 s (the order of the time constants Pourmovahed & Otis 1990
        correlate for piston accumulators of similar size). Any tau >> 1/(2 pi 1 Hz) makes
        the gas nearly adiabatic in the road band and isothermal at rest
      gas_gamma: gamma = c_p/c_v of the ideal gas [-] (1.4, N2), "thermal" only
      wall_temperature: T_w [K] (293.15); charge_temperature: T0 of the charge (p0, V0)
        [K] (293.15, = T_w: charged and at rest at the same temperature)
      valve: optional series valve, a KnotLaw in Q with slopes [Pa s/m^3], (k,) or
        (N, k) for per-station units (None: no valve)
      oil_column, cavitation: static flags (True, True); gas_model: static, one of
        GAS_MODELS ("thermal"). PAPER_AS_WRITTEN = {oil_column: False, cavitation: False,
        gas_model: "polytropic"}: seed 001 as printed.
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
    oil_bulk_modulus: float = 1.0e9
    cylinder_oil_volume: float = 7.5e-4
    cavitation_pressure: float = 1.0e4
    cavitation_width: float = 1.0e4
    gas_time_constant: float = 10.0
    gas_gamma: float = 1.4
    wall_temperature: float = 293.15
    charge_temperature: float = 293.15
    valve: KnotLaw | None = None
    oil_column: bool = static_field(default=True)
    cavitation: bool = static_field(default=True)
    gas_model: str = static_field(default="thermal")

    uses_gravity = True

    def validate(self):
        for name in ("area", "tube_length", "tube_diameter", "p0", "v0", "rho", "nu",
                     "stroke_max", "stop_width", "v_tr1", "v_tr2", "friction_width",
                     "re_crit", "re_width", "p_atm", "oil_bulk_modulus", "cylinder_oil_volume",
                     "cavitation_width", "gas_time_constant"):
            check_positive(f"unit.{name}", getattr(self, name))
        for name in ("stop_stiffness", "stop_damping", "f_piston", "f_rod"):
            check_nonnegative(f"unit.{name}", getattr(self, name))
        check_range("unit.mu_d1", self.mu_d1, 0.0, 1.0)
        check_range("unit.mu_d2", self.mu_d2, 0.0, 1.0)
        check_polytropic_exponent(self.n)
        check_range("unit.gas_gamma", self.gas_gamma, 1.0, 1.67, lo_open=True)
        check_range("unit.oil_bulk_modulus", self.oil_bulk_modulus, 1e7, 1e13, "Pa")
        check_range("unit.cylinder_oil_volume", self.cylinder_oil_volume, 0.0, 1.0, "m^3",
                    lo_open=True)
        check_positive("unit.cavitation_pressure", self.cavitation_pressure, "Pa")
        if np.any(np.asarray(self.cavitation_pressure) >= np.asarray(self.p_atm)):
            raise ValueError(f"unit.cavitation_pressure = {self.cavitation_pressure!r} Pa is out "
                             f"of range; allowed range: (0, p_atm = {self.p_atm!r}) Pa")
        for name in ("wall_temperature", "charge_temperature"):
            check_range(f"unit.{name}", getattr(self, name), 200.0, 500.0, "K")
        for name in ("oil_column", "cavitation"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"unit.{name} = {getattr(self, name)!r}; allowed: True or False")
        check_choice("unit.gas_model", self.gas_model, GAS_MODELS)
        if np.any(np.asarray(self.p0) <= np.asarray(self.p_atm)):
            raise ValueError(f"unit.p0 = {self.p0} Pa (absolute) must exceed p_atm = {self.p_atm}")
        vmax = np.asarray(self.v0) / np.asarray(self.area)
        if np.any(np.asarray(self.stroke_max) >= vmax):
            raise ValueError(
                f"unit.stroke_max = {self.stroke_max} m leaves no gas volume: allowed range "
                f"(0, {np.array2string(vmax, precision=4)}) m (v0/area); the bump stop must "
                "engage before V reaches 0"
            )
        if self.valve is not None:
            self._validate_valve()
        return self

    def _validate_valve(self):
        if not isinstance(self.valve, KnotLaw):
            raise ValueError(f"unit.valve = {type(self.valve).__name__}; allowed: None or a "
                             "trackjax.hydraulics.valve.KnotLaw (pressure-flow law)")
        n = unit_stations(self)  # 0: scalar fields, any number of per-station laws
        k = self.valve.segments
        for name in ("c_comp", "c_reb"):
            lead = np.shape(getattr(self.valve, name))[:-1]
            if len(lead) > 1 or (n and lead not in ((), (n,))):
                raise ValueError(
                    f"unit.valve.{name}: shape {np.shape(getattr(self.valve, name))}; allowed: "
                    f"({k},) or ({n if n else 'N'}, {k}) (one law per station"
                    + (f", the unit's {n} stations)" if n else ")"))

    def linearisation_strokes(self) -> dict:
        """Strokes 2 smoothing widths past the bump stop (stroke_max) and the rebound
        stop (0) [m], where trackjax.stepsize linearises besides the static equilibrium."""
        return {"bump stop": self.stroke_max + 2 * self.stop_width,
                "rebound stop": -2 * self.stop_width}

    # ------------------------------------------------------------- stateless (paper)
    def gas_pressure(self, stroke):
        return gas_pressure(self.v0 - self.area * stroke, self.p0, self.v0, self.n)

    def gas_force(self, stroke):
        return (self.gas_pressure(stroke) - self.p_atm) * self.area

    def tube_dp(self, flow):
        """Loss between cylinder and accumulator [Pa] for the tube flow [m^3/s]: the
        damping tube (eqs. 13-16) plus the series valve's drop when ``valve`` is set
        (class doc, "Series valve")."""
        dp = tube_dp(flow, self.tube_diameter, self.tube_length, self.rho, self.nu,
                     self.re_crit, self.re_width)
        if self.valve is None:
            return dp
        return dp + self.valve(flow)

    def damping_force(self, velocity):
        return self.tube_dp(self.area * velocity) * self.area

    def friction_force(self, velocity):
        """Friction resisting the relative motion, push-apart positive [N]."""
        return -seal_friction_han(velocity, self.f_piston, self.f_rod, self.mu_d1, self.mu_d2,
                                  self.v_tr1, self.v_tr2, self.friction_width)

    def stop_force(self, stroke, velocity):
        return -end_stop_force(stroke, velocity, 0.0, self.stroke_max, self.stop_stiffness,
                               self.stop_damping, self.stop_width)

    def force(self, stroke, velocity):
        """Stateless force [N] (form (a) of the class doc)."""
        if self.cavitation:
            p_c = self.cavitation_floor(self.gas_pressure(stroke)
                                        + self.tube_dp(self.area * velocity))
            return ((p_c - self.p_atm) * self.area + self.friction_force(velocity)
                    + self.stop_force(stroke, velocity))
        return (self.gas_force(stroke) + self.damping_force(velocity)
                + self.friction_force(velocity) + self.stop_force(stroke, velocity))

    # ------------------------------------------------------------- dynamic unit
    @property
    def thermal(self) -> bool:
        return self.gas_model != "polytropic"

    @property
    def has_state(self) -> bool:
        """True when the unit carries an HPSState (oil column or thermal gas)."""
        return self.oil_column or self.thermal

    def inertance(self):
        """Fluid inertance of the tube's oil slug I = rho l / A_t [kg/m^4]."""
        return inertance(self.rho, self.tube_length, tube_area(self.tube_diameter))

    def equivalent_mass(self):
        """Slug mass seen at the piston m_eq = I A_s^2 = rho l A_s^2 / A_t [kg]."""
        return self.inertance() * self.area**2

    def dvol_ref(self):
        """dV at the charge state (p_c = p0, X = 0) [m^3]."""
        return (self.p0 - self.p_atm) * self.cylinder_oil_volume / self.oil_bulk_modulus

    def cavitation_floor(self, p):
        """Smooth max(p, p_cav) of width w_cav [Pa]."""
        return self.cavitation_pressure + softplus(p - self.cavitation_pressure,
                                                   self.cavitation_width)

    def gas_mass(self):
        """Charge mass of the gas [kg] (ideal: p0 V0/(R T0) is implicit in the laws)."""
        return self.v0 * bwr_density(self.p0, self.charge_temperature)

    def gas_state_pressure(self, volume, temperature=None):
        """Gas pressure [Pa] at gas volume [m^3] and temperature [K] (gas_model)."""
        if self.gas_model == "polytropic":
            return gas_pressure(volume, self.p0, self.v0, self.n)
        if self.gas_model == "thermal":
            return thermal_gas_pressure(volume, temperature, self.p0, self.v0,
                                        self.charge_temperature)
        return bwr_pressure(self.gas_mass() / volume, temperature)

    def _gas_temperature_rate(self, temperature, volume, volume_rate):
        if self.gas_model == "thermal":
            return thermal_gas_rhs(temperature, volume, volume_rate, self.wall_temperature,
                                   self.gas_time_constant, self.gas_gamma)
        rho = self.gas_mass() / volume
        return real_gas_temperature_rhs(temperature, rho, -rho * volume_rate / volume,
                                        self.wall_temperature, self.gas_time_constant)

    def _linear_pressure(self, dvol):
        return self.p_atm + self.oil_bulk_modulus * dvol / self.cylinder_oil_volume

    def evaluate(self, state, stroke, velocity):
        """(force [N], d(state)/dt as HPSState, signals dict) of the dynamic unit.

        state: HPSState (fields None where off); stroke s [m], velocity s' [m/s].
        signals: cylinder_pressure p_c, gas_pressure p_g [Pa], tube_flow Q [m^3/s],
        cavity_volume [m^3] (oil column only), gas_temperature [K] (thermal only).
        """
        a = self.area
        if self.oil_column:
            x = a * stroke - (state.dvol - self.dvol_ref())
            q = state.flow
        else:
            x = a * stroke
            q = a * velocity
        v_gas = self.v0 - x
        p_g = self.gas_state_pressure(v_gas, state.temp)
        dp = self.tube_dp(q)
        p_lin = self._linear_pressure(state.dvol) if self.oil_column else p_g + dp
        p_c = self.cavitation_floor(p_lin) if self.cavitation else p_lin
        force = (p_c - self.p_atm) * a + self.friction_force(velocity) + self.stop_force(
            stroke, velocity)
        rates = HPSState(
            dvol=a * velocity - q if self.oil_column else None,
            flow=(p_c - p_g - dp) / self.inertance() if self.oil_column else None,
            temp=self._gas_temperature_rate(state.temp, v_gas, -q) if self.thermal else None)
        sig = {"cylinder_pressure": p_c, "gas_pressure": p_g, "tube_flow": q}
        if self.oil_column:  # p_c - p_lin = softplus(p_cav - p_lin, w): >= 0 exactly
            gap = (softplus(self.cavitation_pressure - p_lin, self.cavitation_width)
                   if self.cavitation else jnp.zeros_like(p_lin))
            sig["cavity_volume"] = gap * self.cylinder_oil_volume / self.oil_bulk_modulus
        if self.thermal:
            sig["gas_temperature"] = state.temp
        return force, rates, sig

    def rest_state(self, stroke):
        """HPSState at rest at stroke s [m] (class doc, "Rest"); fields None where off."""
        stroke = jnp.asarray(stroke)
        temp = self.wall_temperature + jnp.zeros_like(stroke) if self.thermal else None
        if not self.oil_column:
            return HPSState(temp=temp)

        def resid(us, dv):
            u, s = us
            p_lin = u._linear_pressure(dv)
            p_c = u.cavitation_floor(p_lin) if u.cavitation else p_lin
            x = u.area * s - (dv - u.dvol_ref())
            return p_c - u.gas_state_pressure(u.v0 - x, temp)

        # start: the incompressible-oil value (gas at the stroke's volume, dV from it)
        p_inc = self.gas_state_pressure(self.v0 - self.area * stroke, temp)
        dv0 = (p_inc - self.p_atm) * self.cylinder_oil_volume / self.oil_bulk_modulus
        dv = newton_implicit_elementwise(resid, (self, stroke), dv0, REST_NEWTON_STEPS)
        return HPSState(dvol=dv, flow=jnp.zeros_like(dv), temp=temp)

    def rest_force(self, stroke):
        """Unit force at rest at stroke s [N] (hydraulic states at rest_state(s))."""
        stroke = jnp.asarray(stroke)
        return self.evaluate(self.rest_state(stroke), stroke, jnp.zeros_like(stroke))[0]

    def rest_signals(self, stroke):
        """evaluate()'s signals at rest at stroke s (e.g. the static gas pressure [Pa])."""
        stroke = jnp.asarray(stroke)
        return self.evaluate(self.rest_state(stroke), stroke, jnp.zeros_like(stroke))[2]


def unit_stations(unit) -> int:
    """Number of stations N of a per-station unit (its (N,) array fields), 0 when every
    field is a scalar; ValueError when the fields disagree."""
    sizes = set()
    for name in type(unit).__pytree_data_fields__:  # the array fields (params_dataclass)
        if name == "valve":
            continue
        shape = np.shape(getattr(unit, name))
        if len(shape) > 1:
            raise ValueError(f"unit.{name}: shape {shape}; allowed: a scalar or (N,)")
        if shape:
            sizes.add(shape[0])
    if len(sizes) > 1:
        raise ValueError(f"unit: per-station fields of different lengths {sorted(sizes)}; "
                         "allowed: one length N (the road-wheel stations)")
    return sizes.pop() if sizes else 0


def with_valve(unit, segments: int, q_min: float, q_max: float, c_init, stations=None,
               width: float = 0.1, c_reb=None):
    """A copy of the HPS unit ``unit`` with a series valve (class doc, "Series valve").

    segments: k segments per direction; q_min, q_max [m^3/s]: the k - 1 knots are
    geometric on [q_min, q_max] (valve.geometric_knots: one knot q_min for k = 2);
    c_init: the slopes [Pa s/m^3], a scalar or (k,) (the same for every station), or
    (N, k); c_reb: the rebound slopes (default c_init); stations: N, the number of
    per-station laws (default: the unit's own, ``unit_stations``; 0 or None with scalar
    fields: one law, slopes (k,)); width: the KnotLaw smoothing width (fraction of a
    segment). The slopes are broadcast to (N, k) when N > 0, so that every station's
    law is its own design variable ("suspension.unit.valve.c_comp[i][j]").
    """
    if not isinstance(unit, HPSUnit):
        raise ValueError(f"with_valve: unit is a {type(unit).__name__}; allowed: HPSUnit")
    knots = geometric_knots(segments, q_min, q_max)
    n = unit_stations(unit) if stations is None else int(stations)
    if n < 0:
        raise ValueError(f"with_valve: stations = {stations!r}; allowed: integer >= 0")
    k = int(segments)
    shape = (n, k) if n else (k,)

    def slopes(name, c):
        c = np.asarray(c, dtype=float)
        try:
            c = np.broadcast_to(c, shape)
        except ValueError:
            raise ValueError(f"with_valve: {name} shape {c.shape}; allowed: a scalar, ({k},)"
                             + (f" or ({n}, {k})" if n else "")) from None
        return jnp.asarray(c, dtype=jnp.result_type(float))

    law = KnotLaw(c_comp=slopes("c_init", c_init),
                  c_reb=slopes("c_reb", c_init if c_reb is None else c_reb),
                  knots=knots, width=width, v_ref=float(q_max))
    return dataclasses.replace(unit, valve=law)
