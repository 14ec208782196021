"""Candidate effects of the rig models (identify/rig.py): registry, laws and integrators.

Conventions of identify/data.py: stroke x compression positive [m], v = dx/dt, a = dv/dt
(by the Savitzky-Golay smoother of rig.py), force push-apart positive [N], temperatures
in K, T0 = the record's first (smoothed) temperature. Each effect is an optional term
with its own parameters (``ParamSpec.effect`` = its name); the rig classes hold the
initial values. ``EffectInfo.neutral`` gives values at which an effect reproduces the
base model (tests use them; ``gas_heat_transfer`` replaces the gas law and has none).

seal_friction: Coulomb + Stribeck (Armstrong-Helouvry, Dupont & Canudas de Wit,
  Automatica 30 (1994) 1083), smooth sign of width v_eps [m/s] (rig config, 2e-3)::
      F_f = [F_c + dF_s exp(-(v/v_s)^2)] tanh(v/v_eps)        (breakaway F_s = F_c + dF_s)
  The viscous term c_v v of that law is the base model's linear damping (laminar tube,
  c_comp/c_reb, c_s); a second copy would make the fit singular, so it is left out.
  Evaluated by hydraulics.friction.stribeck_friction (c_v = 0), sign reversed: that law
  gives the force on the rod, negative for v > 0; here F_f > 0 for v > 0.
dahl_friction: Dahl's presliding friction (hydraulics.friction.dahl_friction: LuGre with
  g = f_dahl, sigma1 = 0), a bristle state z over the record::
      dz/dt = v - sigma_dahl |v|_eps z / f_dahl,   F += sigma_dahl z
  (rate-independent hysteresis: stiffness sigma_dahl at each reversal, saturating at
  f_dahl). |v|_eps = v coth(v/v_eps), v_eps = the rig's friction_width (seal_friction's
  width), so the steady force is f_dahl tanh(v/v_eps), seal_friction's Coulomb part:
  seal_friction (df = 0) is the sigma_dahl -> inf limit (nested). sigma_dahl is bounded
  (logit, 1e3 .. 1e10 N/m: presliding strokes f/sigma from ~1e-8 m up): data without
  presliding drive it to the upper bound, where the effect is the simpler seal friction
  (a fit would otherwise run to sigma ~ 1e127). z(0) = the steady state
  at the first sample's velocity; exponential step with the mid-step velocity of the
  half-step grid (friction.py). Neutral: f_dahl -> 0.
breakaway_friction: stick-slip friction, LuGre (Canudas de Wit et al., IEEE TAC 40 (1995)
  419; hydraulics.friction.lugre_friction)::
      dz/dt = v - sigma0 |v|_eps z / g(v),  g = f_c + (f_s - f_c) exp(-(v/v_s)^2),
      F += sigma0 z                       (f_c_lugre, f_s_lugre, v_s_lugre, sigma0_lugre)
  sigma1 (micro-damping of the bristles) is fixed at 0: on these rigs sigma1 dz/dt is
  sigma1 v during presliding and ~0 in sliding, i.e. an extra linear damping confined to
  the reversals, collinear with the valve/tube's own linear damping (c_comp, c_reb, the
  laminar tube) on a dyno record; and sigma1 > 0 with a velocity-dependent g can make the
  model non-passive (Olsson, Astrom, Canudas de Wit, Gafvert & Lischinsky, Eur. J.
  Control 4 (1998) 176, sec. 4). |v|_eps as for dahl_friction: the steady state is g(v)
  tanh(v/v_eps), exactly seal_friction's law (f_c = F_c, f_s = F_c + dF_s), which is the
  sigma0 -> inf limit; the two differ only by the presliding hysteresis of width ~
  g/sigma0 (CONFOUNDED, nested). sigma0_lugre bounded as sigma_dahl (logit, 1e3 .. 1e10
  N/m). Neutral: f_c, f_s -> 0.
gas_heat_transfer: energy equation of the fixed gas mass with a thermal time constant
  tau (Pourmovahed & Otis, J. Dyn. Sys. Meas. Control 112 (1990) 116; gas.py)::
      dT/dt = (T_w - T)/tau - (gamma - 1) T V'/V,    p = p0 (V0/V)(T/T0),  gamma = 1.4 (N2)
  replaces the polytropic law (and drops n from the fit). With theta = (T/T0)(V/V0)^(g-1)
  it is linear:  dtheta/dt = (r_w (V/V0)^(gamma-1) - theta)/tau,  p = p0 theta (V0/V)^gamma,
  r_w = T_w/T0; theta(0) = r_w(0) (V(0)/V0)^(gamma-1) (gas at wall temperature at t = 0).
  tau -> 0: p = p0 r_w V0/V (isothermal, n = 1); tau -> inf: p = p(0) (V(0)/V)^1.4.
fluid_inertia: oil slug of a tube (Merritt, Hydraulic Control Systems, Wiley 1967):
  dp = (rho l/A_t) dQ/dt, Q = A_s v, so F += m a with m = rho l A_s^2/A_t (HanUnit, l =
  ``l_inertia`` fitted, A_t from the fitted tube diameter) or m = ``m_inertia`` (GasDamper).
  Quasi-static: it uses the measured acceleration, also when oil_compressibility is on.
oil_compressibility: compliance of the cylinder oil (Merritt 1967: effective bulk modulus,
  entrained air lowers it) in series with the restriction::
      (V_c/beta) dp_c/dt = A_s v - Q - Q_leak,   p_c - p_gas = dp_tube(Q)      (HanUnit)
      dF_d/dt = beta A_p^2/V_c (v - u - u_leak),  F_d = F_valve(u)             (GasDamper)
  V_c (and A_p) are fixed rig data: only V_c/beta is identifiable. The gas volume stays
  V0 - A x (the oil changes it by V_c dp/beta, < 1 %, a static effect absorbed by V0).
series_compliance: a mount / hose stiffness k_mount [N/m] in series with the whole damper
  (rubber bushes, clevises, the dyno's load train): the measured stroke includes the
  mount deflection, x_damper = x - F/k_mount, so the damper sees v_d = v - F'/k_mount.
  With the branch law of oil_compressibility (valve force of GasDamper, tube pressure of
  HanUnit) and the gas force evaluated at the measured x (quasi-static: the relative
  error of the force rate is ~ k_gas/k_mount, k_gas = n p A^2/V the gas stiffness, e.g.
  ~1e3 N/m on the damper defaults against k_mount ~ 1e6 N/m)::
      HanUnit:   p_c' = K (A_s v - Q - Q_leak),  K = [V_c/beta + A_s^2/k_mount]^-1
      GasDamper: y' = K (v - u - u_leak),  y = f F_gas(x) + F_valve(u),
                 K = [1/K_oil + 1/k_mount]^-1, f = K/k_mount, K_oil = beta A_p^2/V_c
  (springs in series; without oil_compressibility K_oil -> inf: K = k_mount, f = 1, y =
  the whole force; without series_compliance f = 0), solved by the same SDIRK2
  (``compliance``). Seal friction, end stop, inertia and the friction states stay at the
  measured x, v (their share of the mount deflection is neglected). Nearly confounded with
  oil_compressibility: on HanUnit only V_c/beta + A_s^2/k_mount is identifiable (the two
  are one spring in series with the tube); on GasDamper they differ only by the gas
  force's share f, an effect of relative size k_gas/k_mount (CONFOUNDED). Neutral:
  k_mount -> inf.
end_stop: smooth penalty (stops.py) at the fitted stroke limit x_stop, F += k softplus(x -
  x_stop, w) (compression bump stop; w rig config).
leakage: laminar bypass in parallel with the restriction (Merritt 1967: Q_leak = k_leak dp,
  e.g. a passage of diameter d, length l: k_leak = pi d^4/(128 mu l), Hagen-Poiseuille);
  HanUnit: the closed relief valves of seed 001 sec. 2.3; GasDamper: across the piston,
  in velocity units u_leak = k_leak F_d. Flow split, solved per sample by Newton::
      u + k_leak D(u) = w,   F_branch = D(u)     (w = A_s v or v; D = tube dp or valve force)
  u + k D(u) is strictly increasing, so the split is unique and smooth in k.
temperature_viscosity: nu(T) = nu_ref exp(-b (T - T0)) (exponential viscosity-temperature
  law, Reynolds, Phil. Trans. R. Soc. 177 (1886) 157; Walther/ASTM D341 for wide ranges),
  nu_ref = the preset's nu at T0, on the viscous part of the damping: the tube's nu
  (laminar and Blasius terms, seed 001 eqs. 13-15) or the valves' c_comp, c_reb.
gas_temperature: ideal-gas (isochoric) scaling p = p_gas(x) T_g/T0, the gas temperature T_g
  lagging the measured body temperature: dT_g/dt = (T - T_g)/tau_T, T_g(0) = T0.
  With gas_heat_transfer on, T_g is its wall temperature T_w.
sensor_delay: the force channel lags displacement by delta: the model is evaluated on
  x(t - delta), v(t - delta), a(t - delta), cubic Hermite interpolation (slopes v, a and
  central differences of a), times clamped to the record; QuarterCar: q(t - delta).

CONFOUNDED names pairs of effects that one record cannot tell apart (or hardly): adding
one after the other brings little, and a fit with both is nearly singular.

Integrators (the states run over the whole record, steps h_k = t_{k+1} - t_k; inputs at
mid-steps from the cubic Hermite of x with slopes v: x_m = (x0+x1)/2 + h(v0-v1)/8,
v_m = 1.5 (x1-x0)/h - (v0+v1)/4; T_m = (T0+T1)/2):
* relax (gas_heat_transfer, gas_temperature), y' = (g(t) - y)/tau: exponential integrator,
  exact for g quadratic through the step's (0, h/2, h) values (Hochbruck & Ostermann, Acta
  Numerica 19 (2010) 209): y1 = e^-z y0 + c0 g0 + ch gm + c1 g1, z = h/tau, weights from
  M_k = int_0^1 u^k z e^{-z(1-u)} du (series for z < 0.5). For z -> 0 it is Simpson's rule
  (RK4's weights); unlike RK4 it stays stable and exact as tau -> 0 (the isothermal limit).
* compliance (oil_compressibility, series_compliance): L-stable 2-stage SDIRK of order 2
  (Alexander, SIAM J. Numer. Anal. 14 (1977) 1006, gamma = 1 - 1/sqrt 2), stable as
  beta -> inf (or k_mount -> inf) where it gives the quasi-static model exactly; stage
  inputs by quadratic interpolation of the half-step values. Explicit RK4 needs h < 2.8
  V_c/(beta dQ/dp) (1e-3 s for the seed-001 unit at beta = 1 GPa, 5e-4 s for the damper
  defaults) and fails as beta -> inf.
Excitations (``default_excitation``, ``temperature_ramp``) are chosen so that each effect
shows: multisine / log sweep 0.5-15 Hz at +-30 mm (dyno-like, equal velocity per line),
a temperature ramp 27 -> 70 degC for the temperature effects, f_lo <= 1/(2 pi tau) for
gas_heat_transfer; fitting and testing excitations differ by seed or kind.
Newton solves: 4 iterations without gradient from the previous solution, then one step
u - f(u, p)/f_u(u) whose gradient is the implicit-function derivative -f_p/f_u (f_u held
constant: exact at the root, as in quarter_car.static_stroke).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from trackjax._validate import check_choice, check_positive
from trackjax.hydraulics.friction import (
    etd_weights,
    lugre_friction,
    lugre_steady_force,
    stribeck_friction,
)
from trackjax.hydraulics.stops import end_stop_force
from trackjax.identify.params import ParamSpec

__all__ = ["EffectInfo", "EFFECTS", "EFFECT_NAMES", "PARAMS", "CONFOUNDED",
           "available_effects", "check_effects", "effect_specs", "confounded_with",
           "friction_force", "stop_force", "bristle_friction", "bristle_steady_force",
           "viscosity_factor", "hermite_at", "delayed",
           "half_grid", "interleave", "relax", "split_flow", "compliance", "GAMMA_GAS",
           "default_excitation", "temperature_ramp"]

GAMMA_GAS = 1.4  # ratio of specific heats of nitrogen [-]
NEWTON_ITERS = 4
_SDIRK = 1.0 - 1.0 / math.sqrt(2.0)
STRUT_RIGS = ("HanUnitRig", "GasDamperRig")
ALL_RIGS = STRUT_RIGS + ("QuarterCarRig",)


@dataclasses.dataclass(frozen=True)
class EffectInfo:
    """name; doc (one line); needs_temperature; rigs: rig class names supporting it;
    stateful: integrates a state over the record; neutral: parameter values at which the
    effect reproduces the base model (None where it replaces a base law)."""

    name: str
    doc: str
    needs_temperature: bool
    rigs: tuple[str, ...]
    stateful: bool = False
    neutral: dict | None = None


EFFECTS: dict[str, EffectInfo] = {e.name: e for e in (
    EffectInfo("seal_friction", "Coulomb + Stribeck seal friction, smooth tanh sign", False,
               ALL_RIGS, neutral={"f_coulomb": 1e-12, "df_stribeck": 1e-12}),
    EffectInfo("dahl_friction", "Dahl presliding friction (hysteresis, bristle stiffness)",
               False, STRUT_RIGS, stateful=True, neutral={"f_dahl": 1e-12}),
    EffectInfo("breakaway_friction", "LuGre stick-slip friction: Stribeck curve + presliding",
               False, STRUT_RIGS, stateful=True,
               neutral={"f_c_lugre": 1e-12, "f_s_lugre": 1e-12}),
    EffectInfo("gas_heat_transfer", "gas energy equation with thermal time constant tau",
               False, STRUT_RIGS, stateful=True),
    EffectInfo("fluid_inertia", "inertia of the oil slug, F += m a", False, STRUT_RIGS,
               neutral={"l_inertia": 1e-12, "m_inertia": 1e-12}),
    EffectInfo("oil_compressibility", "oil compliance V_c/beta in series with the restriction",
               False, STRUT_RIGS, stateful=True, neutral={"beta_eff": 1e20}),
    EffectInfo("series_compliance", "mount/hose stiffness k_mount in series with the damper",
               False, STRUT_RIGS, stateful=True, neutral={"k_mount": 1e20}),
    EffectInfo("end_stop", "smooth bump stop at a fitted stroke limit", False, ALL_RIGS,
               neutral={"x_stop": 10.0}),
    EffectInfo("leakage", "laminar bypass Q = k_leak dp parallel to the restriction", False,
               STRUT_RIGS, neutral={"k_leak": 1e-30}),
    EffectInfo("temperature_viscosity", "oil viscosity exp(-b (T - T0)) on the viscous damping",
               True, STRUT_RIGS, neutral={"b_visc": 1e-12}),
    EffectInfo("gas_temperature", "gas pressure x T_g/T0, T_g lagging the measured T", True,
               STRUT_RIGS, stateful=True, neutral={"tau_temp": 1e15}),
    EffectInfo("sensor_delay", "delay between the force and displacement channels", False,
               ALL_RIGS, neutral={"delay": 0.0}),
)}
EFFECT_NAMES = tuple(EFFECTS)

# pairs of effects one record can hardly tell apart (module doc), with the reason
CONFOUNDED: dict[frozenset, str] = {
    frozenset({"series_compliance", "oil_compressibility"}):
        "both are a spring in series with the restriction: on HanUnitRig only V_c/beta + "
        "A_s^2/k_mount is identifiable; on GasDamperRig they differ only by the gas force's "
        "share of the mount deflection, of relative size k_gas/k_mount",
    frozenset({"sensor_delay", "oil_compressibility"}):
        "on one sinusoid both shift the damping force's phase: a delay d gives c v(t - d) = "
        "c v + c d w^2 x, a series compliance c v/(1 + i w tau) = c v + c tau w^2 x to first "
        "order (a spring on one frequency); only several frequencies (d is frequency-"
        "independent, tau's phase is atan(w tau)) or the delayed gas force separate them",
    frozenset({"sensor_delay", "series_compliance"}):
        "as sensor_delay / oil_compressibility: a lag and a series spring both add c tau w^2 "
        "x on one sinusoid",
    frozenset({"seal_friction", "breakaway_friction"}):
        "the same steady Stribeck curve g(v) tanh(v/v_eps) (seal_friction is LuGre's "
        "sigma0 -> inf limit); they differ only by the presliding hysteresis of width "
        "g/sigma0 (~10-100 um), invisible unless the stroke reversals resolve it",
    frozenset({"seal_friction", "dahl_friction"}):
        "a Coulomb force f tanh(v/v_eps) either way (seal_friction with df = 0 is Dahl's "
        "sigma -> inf limit); they differ only within a presliding stroke f_dahl/sigma_dahl "
        "after each reversal",
    frozenset({"dahl_friction", "breakaway_friction"}):
        "Dahl is LuGre with f_s = f_c (no Stribeck peak): nested, the same model when the "
        "record shows no breakaway peak",
}


def confounded_with(name: str) -> dict[str, str]:
    """{other effect: reason} for the CONFOUNDED pairs that contain ``name``."""
    return {next(iter(pair - {name})): why for pair, why in CONFOUNDED.items() if name in pair}


def check_effects(effects, rig: str) -> tuple[str, ...]:
    """Validated effect names in canonical (EFFECTS) order; ValueError names a bad one."""
    if isinstance(effects, str):
        effects = (effects,)
    allowed = [n for n, e in EFFECTS.items() if rig in e.rigs]
    for name in effects:
        if name not in allowed:
            why = "is not known" if name not in EFFECTS else f"is not supported by {rig}"
            raise ValueError(f"effect {name!r} {why}; allowed for {rig}: {', '.join(allowed)}")
    if len(set(effects)) != len(tuple(effects)):
        raise ValueError(f"effects {tuple(effects)} name an effect twice")
    return tuple(n for n in EFFECT_NAMES if n in effects)


def available_effects(model_cls, data=None) -> list[str]:
    """Effects applicable to a rig class (or instance) and data (RigData or StrutRecord, or
    None): temperature effects only when the data carry temperature. Names already on in
    an instance are included; subtract ``model.effects`` for the candidates left."""
    rig = model_cls.__name__ if isinstance(model_cls, type) else type(model_cls).__name__
    if rig not in ALL_RIGS:
        raise ValueError(f"model_cls = {rig!r}; allowed: {', '.join(ALL_RIGS)}")
    if data is None:
        has_t = True
    else:
        has_t = getattr(data, "has_temperature", getattr(data, "temperature_C", None) is not None)
    return [n for n, e in EFFECTS.items() if rig in e.rigs and (has_t or not e.needs_temperature)]


# name: (effect, unit, doc, transform, further ParamSpec fields); rigs give the values
PARAMS = {
    "f_coulomb": ("seal_friction", "N", "Coulomb (sliding) seal friction", "log", {}),
    "df_stribeck": ("seal_friction", "N", "breakaway minus Coulomb friction", "log", {}),
    "v_stribeck": ("seal_friction", "m/s", "Stribeck velocity", "log", {}),
    "f_dahl": ("dahl_friction", "N", "Dahl (saturation) friction force", "log",
               {"lower": 0.1, "upper": 1e4}),
    "sigma_dahl": ("dahl_friction", "N/m", "Dahl presliding stiffness", "logit",
                   {"lower": 1e3, "upper": 1e10}),
    "f_c_lugre": ("breakaway_friction", "N", "LuGre Coulomb friction force", "log",
                  {"lower": 0.1, "upper": 1e4}),
    "f_s_lugre": ("breakaway_friction", "N", "LuGre breakaway (static) friction force", "log",
                  {"lower": 0.1, "upper": 1e4}),
    "v_s_lugre": ("breakaway_friction", "m/s", "LuGre Stribeck velocity", "log",
                  {"lower": 1e-4, "upper": 0.5}),
    "sigma0_lugre": ("breakaway_friction", "N/m", "LuGre bristle (presliding) stiffness",
                     "logit", {"lower": 1e3, "upper": 1e10}),
    "tau_gas": ("gas_heat_transfer", "s", "thermal time constant of the gas", "log", {}),
    "l_inertia": ("fluid_inertia", "m", "effective length of the tube's oil slug", "log", {}),
    "m_inertia": ("fluid_inertia", "kg", "effective fluid mass I A_p^2", "log", {}),
    "beta_eff": ("oil_compressibility", "Pa", "effective bulk modulus of the oil", "log", {}),
    "k_mount": ("series_compliance", "N/m", "mount/hose stiffness in series with the damper",
                "log", {"lower": 1e4, "upper": 1e10}),
    "x_stop": ("end_stop", "m", "stroke at which the bump stop engages", "log", {}),
    "k_stop": ("end_stop", "N/m", "bump-stop stiffness", "log", {}),
    "k_leak": ("leakage", "m^3/(s Pa)", "bypass conductance parallel to the restriction",
               "log", {}),
    "b_visc": ("temperature_viscosity", "1/K", "viscosity-temperature coefficient", "log", {}),
    "tau_temp": ("gas_temperature", "s", "lag of the gas behind the measured temperature",
                 "log", {}),
    "delay": ("sensor_delay", "s", "delay of the force channel behind the displacement",
              "logit", {"lower": -0.05, "upper": 0.05}),
}


def effect_specs(effects, init: dict, override: dict | None = None) -> dict[str, ParamSpec]:
    """ParamSpecs of the parameters (keys of ``init``, initial values) that belong to
    ``effects``; ``override[name]``: ParamSpec fields that differ on a rig."""
    out = {}
    for name, value in init.items():
        eff, unit, doc, transform, kw = PARAMS[name]
        if eff in effects:
            fields = {"transform": transform, "unit": unit, "doc": doc, **kw,
                      **(override or {}).get(name, {})}
            out[name] = ParamSpec(float(value), effect=eff, **fields)
    return out


# ---------------------------------------------------------------- pointwise laws
def friction_force(v, f_coulomb, df_stribeck, v_stribeck, width):
    """Seal friction, push-apart positive (opposes the stroke rate v) [N]:
    -stribeck_friction(v, F_c, F_c + dF_s, v_s, 0, width) (that law is the force on the
    rod, negative for v > 0)."""
    return -stribeck_friction(v, f_coulomb, f_coulomb + df_stribeck, v_stribeck, 0.0, width)


def stop_force(x, x_stop, k_stop, width):
    """Compression bump stop k softplus(x - x_stop, w), push-apart positive [N]: the upper
    stop of stops.end_stop_force (x_max = x_stop, no lower stop, no contact damping), whose
    force along +x is the negative of this one."""
    return -end_stop_force(x, 0.0, -jnp.inf, x_stop, k_stop, 0.0, width)


def bristle_friction(v, v_mid, h, sigma0, f_c, f_s, v_s, width):
    """Dahl / LuGre friction of the rigs (sigma1 = 0, eps = width [m/s], z(0) at the steady
    state of v[0]; friction.lugre_friction): v (n,) at the samples, v_mid, h (n-1,) [N]."""
    z0 = lugre_steady_force(v[0], f_c, f_s, v_s, width) / sigma0
    return lugre_friction(v, h, sigma0, 0.0, f_c, f_s, v_s, width, z0=z0, v_mid=v_mid)


def bristle_steady_force(v, f_c, f_s, v_s, width):
    """Steady force of ``bristle_friction`` at constant v: g(v) tanh(v/width) [N]."""
    return lugre_steady_force(v, f_c, f_s, v_s, width)


def viscosity_factor(temperature, t0, b):
    """nu(T)/nu(T0) = exp(-b (T - T0)) [-]."""
    return jnp.exp(-b * (temperature - t0))


# ---------------------------------------------------------------- interpolation
def hermite_at(t, y, dy, tq):
    """Cubic Hermite interpolant of samples (t, y, dy/dt) at times tq (clamped to t)."""
    tq = jnp.clip(tq, t[0], t[-1])
    i = jnp.clip(jnp.searchsorted(t, tq, side="right") - 1, 0, t.shape[0] - 2)
    h = t[i + 1] - t[i]
    s = (tq - t[i]) / h
    h00, h10 = (1 + 2 * s) * (1 - s) ** 2, s * (1 - s) ** 2
    h01, h11 = s * s * (3 - 2 * s), s * s * (s - 1)
    return h00 * y[i] + h10 * h * dy[i] + h01 * y[i + 1] + h11 * h * dy[i + 1]


def delayed(data, delta):
    """(x, v, a) of ``data`` evaluated at t - delta (sensor_delay)."""
    tq = data.t - delta
    jerk = jnp.gradient(data.a, data.t)
    return (hermite_at(data.t, data.x, data.v, tq), hermite_at(data.t, data.v, data.a, tq),
            hermite_at(data.t, data.a, jerk, tq))


def interleave(a, mid):
    """Samples a (n,) and mid-step values (n-1,) -> half-step grid (2n-1,)."""
    return jnp.concatenate([jnp.stack([a[:-1], mid], axis=1).reshape(-1), a[-1:]])


def half_grid(t, x, v):
    """x, v on the half-step grid (cubic Hermite mid-points) and the steps h (n-1,)."""
    h = jnp.diff(t)
    xm = 0.5 * (x[:-1] + x[1:]) + h * (v[:-1] - v[1:]) / 8.0
    vm = 1.5 * (x[1:] - x[:-1]) / h - 0.25 * (v[:-1] + v[1:])
    return interleave(x, xm), interleave(v, vm), h


def _mid(a):
    return interleave(a, 0.5 * (a[:-1] + a[1:]))


# ---------------------------------------------------------------- relaxation (exponential)
def relax(g_half, y0, h, tau):
    """Solve y' = (g(t) - y)/tau; g on the half-step grid (2n-1,), h (n-1,); y (n,)
    (weights: hydraulics.friction.etd_weights, shared with the LuGre integrator)."""
    e, c0, ch, c1 = etd_weights(h / tau)
    b = c0 * g_half[0:-1:2] + ch * g_half[1::2] + c1 * g_half[2::2]
    step = lambda y, eb: (eb[0] * y + eb[1],) * 2
    y0 = jnp.asarray(y0, b.dtype)
    return jnp.concatenate([jnp.reshape(y0, (1,)), lax.scan(step, y0, (e, b))[1]])


def relax_half(g_half, y0, h, tau):
    """relax() at the samples and on the half-step grid (mid-steps: mean of neighbours)."""
    y = relax(g_half, y0, h, tau)
    return y, _mid(y)


# ---------------------------------------------------------------- flow split, compliance
def _newton(fun, u0, p, iters=NEWTON_ITERS):
    """Root of the elementwise fun(u, p) = 0 from u0 (see module doc for the gradient)."""
    p_ng = lax.stop_gradient(p)

    def step(u, pp):
        g, dg = jax.jvp(lambda uu: fun(uu, pp), (u,), (jnp.ones_like(u),))
        return u - g / dg, dg

    u = lax.fori_loop(0, iters, lambda _, u: step(u, p_ng)[0], lax.stop_gradient(u0))
    _, dg = step(u, p_ng)
    return u - fun(u, p) / dg  # d/dp: -(dfun/dp)/(dfun/du) at the root (implicit function)


def split_flow(D, q, c, w, k_leak):
    """u with u + k_leak D(u, c, q) = w (elementwise); D(u, c, q) the branch law."""
    fun = lambda u, p: u + p[3] * D(u, p[1], p[0]) - p[2]
    return _newton(fun, w, (q, c, w, k_leak))


def compliance(D, q, c_h, yg_h, w_h, h, stiff, k_leak):
    """SDIRK2 for y' = K (w - u - k_leak D(u)), y = yg + D(u, c, q), over the record.

    c_h, yg_h, w_h: viscosity factor, gas part of y, displaced flow on the half-step grid
    (2n-1,); h (n-1,); stiff = K. Starts quasi-static. Returns y at the samples (n,)."""
    n_half = w_h.shape[0]
    c_h, yg_h = (jnp.broadcast_to(jnp.asarray(a, w_h.dtype), (n_half,)) for a in (c_h, yg_h))
    g = _SDIRK
    l0, lm, l1 = 2 * (g - 0.5) * (g - 1), -4 * g * (g - 1), 2 * g * (g - 0.5)
    at_g = lambda a: l0 * a[0:-1:2] + lm * a[1::2] + l1 * a[2::2]
    xs = (h, at_g(c_h), at_g(yg_h), at_g(w_h), c_h[2::2], yg_h[2::2], w_h[2::2])
    fun = lambda u, p: (D(u, p[1], p[0]) + p[2] - p[3]
                        - p[4] * (p[5] - u - p[6] * D(u, p[1], p[0])))
    u0 = split_flow(D, q, c_h[0], w_h[0], k_leak)
    y0 = yg_h[0] + D(u0, c_h[0], q)

    def body(carry, s):
        y, u = carry
        hk, c1, yg1, w1, c2, yg2, w2 = s
        a = g * hk * stiff
        u1 = _newton(fun, u, (q, c1, yg1, y, a, w1, k_leak))
        y1 = yg1 + D(u1, c1, q)
        u2 = _newton(fun, u1, (q, c2, yg2, y + (1 - g) / g * (y1 - y), a, w2, k_leak))
        y2 = yg2 + D(u2, c2, q)
        return (y2, u2), y2

    _, ys = lax.scan(jax.checkpoint(body), (y0, u0), xs)
    return jnp.concatenate([jnp.reshape(y0, (1,)), ys])


# ---------------------------------------------------------------- excitations
def default_excitation(kind="multisine", seed=0, duration=20.0, fs=1000.0, amplitude=0.03,
                       f_lo=0.5, f_hi=15.0, n_freq=15, offset=0.0, ramp=1.0, v_max=None,
                       freq=2.0, f_corner=2.0):
    """Displacement x(t) [m] of a damper-dyno test: returns (t [s], x [m]) numpy arrays.

    multisine: n_freq log-spaced lines in [f_lo, f_hi] Hz, equal velocity per line
    (amplitude ~ 1/f), phases from numpy's default_rng(seed); sweep: logarithmic sweep
    f_lo -> f_hi, amplitude ``amplitude`` up to f_corner and constant velocity above,
    initial phase from the seed; sine: one line at ``freq``. Raised-cosine fade in/out
    over ``ramp`` s (starts and ends at rest at ``offset``); scaled to peak ``amplitude``
    about ``offset``, and further so that |v| <= v_max [m/s] if given. Fitting and testing
    excitations differ by seed or kind. For gas_heat_transfer include f_lo <= 1/(2 pi tau).
    """
    check_choice("kind", kind, ("multisine", "sweep", "sine"))
    for name, val in (("duration", duration), ("fs", fs), ("amplitude", amplitude),
                      ("f_lo", f_lo), ("f_hi", f_hi), ("freq", freq)):
        check_positive(name, val)
    if f_hi <= f_lo or 2 * ramp >= duration or f_hi >= fs / 4:
        raise ValueError(f"f_lo = {f_lo}, f_hi = {f_hi}, ramp = {ramp}, duration = {duration}; "
                         "allowed: f_lo < f_hi < fs/4 and 2 ramp < duration")
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * fs)) + 1) / fs
    if kind == "multisine":
        f = np.geomspace(f_lo, f_hi, n_freq)
        x = np.sum(np.sin(2 * np.pi * np.outer(t, f) + rng.uniform(0, 2 * np.pi, n_freq)) / f, 1)
    elif kind == "sweep":
        k = math.log(f_hi / f_lo)
        phase = 2 * np.pi * f_lo * duration / k * np.expm1(k * t / duration)
        x = np.minimum(1.0, f_corner / (f_lo * np.exp(k * t / duration))) * np.sin(
            phase + rng.uniform(0, 2 * np.pi))
    else:
        x = np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi))
    s = np.clip(np.minimum(t, t[-1] - t) / ramp, 0.0, 1.0) if ramp > 0 else np.ones_like(t)
    x = x * 0.5 * (1 - np.cos(np.pi * s))
    x = x * amplitude / np.max(np.abs(x))
    if v_max is not None:
        x = x * min(1.0, v_max / np.max(np.abs(np.gradient(x, t))))
    return t, x + offset


def temperature_ramp(t, start_C=27.0, end_C=70.0):
    """Linear temperature ramp over the record [degC] (like the heat-gun dyno runs)."""
    t = np.asarray(t, float)
    return start_C + (end_C - start_C) * (t - t[0]) / (t[-1] - t[0])
