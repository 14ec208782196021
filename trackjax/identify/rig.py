"""Rig models for identification: measured stroke (or road) -> predicted force (or body acc).

Interface (trackjax.protocols.Rig, used by identify/fit.py and loop.py):
``rig.param_spec(data=None) -> {name: ParamSpec}``, ``rig.initial_theta(data=None)``,
``rig.predict(theta, data) -> (n,)``, pure jnp (jit/grad/vmap-safe), ``theta`` the
physical values, and ``rig.check_data(data)``. ``data`` is a :class:`RigData` built by
:func:`rig_data` from a StrutRecord (these rigs' specs do not depend on it). Effects
(identify/effects.py, which states their equations) are static configuration:
``rig.with_effect(name)`` returns the rig with one more effect.
Configuration: ``rig.to_config()`` -> a JSON/TOML-ready dict {"class": ..., "effects": [...],
the constructor arguments, "init": {...}, "discovered": term.to_dict() if any};
``rig_from_config(d)`` is its inverse (ValueError naming a bad key). HanUnitRig's preset is
stored as given (a name, a path, or the dict).

Data (``rig_data``): v, a are Savitzky-Golay derivatives of x (Savitzky & Golay, Anal.
Chem. 36 (1964) 1627): least-squares polynomials of order p = 3 over an odd window of W
samples, zero phase; at the ends the first/last window's polynomial (``savgol``:
``scipy.signal.savgol_filter``, mode "interp"; numpy, as the smoothing is data preparation
and never differentiated).
Bandwidth: -3 dB of the smoothing filter roughly f_c = (p + 1) fs/(3.2 W - 4.6) (Schafer,
IEEE Signal Proc. Mag. 28(4) (2011) 111; within ~20 %), computed by ``savgol_cutoff``;
default W: the smallest with f_c <= f_cut = 50 Hz (300 Hz: W = 7, 48 Hz; 1 kHz: W = 23,
46.5 Hz): the 0.5-15 Hz dyno band passes, for the derivative filters too.
Sampling taken as uniform (median step; loaders warn on gaps); x is used as measured;
T is smoothed by the same filter, in K (absent: 293.15 K, ``has_temperature = False``).

HanUnitRig (seed 001 sec. 2.3, the unit of trackjax.hydraulics.strut.HPSUnit; constants
from presets/han2017_unit.toml)::
    F = (p - p_atm) A_s + A_s dp_tube(Q),  Q = A_s v                        (eqs. 3, 7, 9)
    p = p0 (V0/V)^n,  V = V0 - A_s (x + x_off)                              (eq. 17)
    dp_tube: eqs. 13-16, smooth laminar (80/Re) / Blasius blend (restriction.py)
  Fitted: p0 (absolute), v0, n (fit_n; only n/V0 is well conditioned when the stroke is
  << V0/A_s = 0.19 m; dropped with gas_heat_transfer), tube_diameter.
  fit_offset (unknown stroke zero): x_off replaces v0, which is then held at the preset's
  volume. A shift of x is exactly a re-charge of the gas, p0' = p0 (V0/(V0 - A x_off))^n,
  V0' = V0 - A x_off (also for the thermal law), so (p0, v0, x_off) together are singular;
  a known volume locates the zero. x_off acts on the gas only: x_stop (end_stop) is in the
  record's coordinates. No force offset: a load-cell zero is a change of p0 A_s.
GasDamperRig (gas-charged damper, e.g. the damper_dyno data of ../shared/data)::
    F = (p - p_atm) A_rod + F_valve(v),  p = p0 (V0/V)^n,  V = V0 - A_rod (x + x_off)
    F_valve = s(v) (c_comp v + c2_comp v|v|) + (1 - s(v)) (c_reb v + c2_reb v|v|)
    s(v) = sigmoid(v, w_v) = 1/(1 + exp(-v/w_v)),  w_v = valve_width (5e-3 m/s)
  valve="digressive" (blow-off valves, e.g. Dixon, The Shock Absorber Handbook, 2007,
  ch. 5: a preloaded shim stack opens at a knee velocity v_b) replaces each side by
    F_side(v) = c_side v / sqrt(1 + (s_side v)^2) + chi_side v,   s_side = 1/v_b [s/m]
  (low-speed slope c + chi, force c/|s| + chi v beyond the knee; c, chi > 0: dissipative).
  s_comp, s_reb are fitted untransformed (start 1/0.05 m/s = 20 s/m, scale 20): only s^2
  enters, s = 0 is the linear valve, reachable and smooth, so a valve without a knee is
  an interior point (the former knee velocity vb -> inf ran away in the fit).
  n fixed; A_rod fixed unless fit_area (then "a_rod" [m^2], logit in [2e-5, 1e-3], start
  the configured a_rod): one record identifies only p0 A_rod and n p0 A_rod^2/V0 at dyno
  strokes, so a fitted area needs a campaign with declared charges (priors on p0 per
  record). Fitted p0, v0, c_comp, c2_comp, c_reb, c2_reb (log); fit_offset (default on:
  the dyno zero is unknown): x_off in place of v0, as for HanUnitRig. A digressive
  (blow-off) valve is not representable with c2 >= 0: it remains in the residual.
Strut rigs (HanUnitRig, GasDamperRig) also offer:
  ``quasi_static_force(theta, x, v)`` [N], pure jnp, elementwise: the force a simulator's
  strut force(s, v) can carry: gas law (polytropic; with gas_heat_transfer the rig's fixed
  n, with gas_temperature T_g = T0), valve/tube law (with leakage: the flow split, with
  temperature_viscosity: at T0), seal_friction (steady Stribeck curve), end_stop, the
  steady curves g(v) tanh(v/friction_width) of dahl_friction / breakaway_friction, and a
  discovered term. Dropped: sensor_delay, the dynamics of oil_compressibility and
  series_compliance (their quasi-static limit is the base law), gas_heat_transfer,
  gas_temperature, fluid_inertia (needs the acceleration), and the presliding states of
  the Dahl / LuGre laws (DYNAMIC_EFFECTS). With none of the dynamic effects on it equals
  predict() on exact (RigData.exact) data.
  ``with_discovered(term)``: the rig with a discovered term (identify/discover.py
  DiscoveredTerm: ``evaluate(coefs, x, v)`` [N], ``param_names()``, ``scales()``,
  ``to_dict()``); its coefficients are parameters (transform "none", start 0, scale
  term.scales(), effect "discovered"; unit "-": DiscoveredTerm's coefficients multiply its
  force scale [N]) and predict adds term.evaluate(coefs, x, v) on the
  (delayed, with sensor_delay) x, v. with_effect keeps the term.
QuarterCarRig (2-DOF quarter car of vehicles/quarter_car.py, seed 003 eqs. 15-16, about
  the static equilibrium, no gravity, integrated with trackjax.simulate, RK4)::
    F_strut = k_s s + c_s s' [+ seal_friction(s') + end_stop(s)],  s = z_a - z_b
    F_tyre = k_t (q - z_a) + c_t (q' - z_a')
  driven by the measured road q = x (q' = v from the smoother, Hermite interpolation on
  the half-step grid); predicts ``output`` = body_acc [m/s^2] (default) or z_b [m] at the
  samples, compared with the record's force_N column (documented in meta["output"]).
  Fitted k_s, c_s, k_t; masses and c_t fixed (weighed). Needs uniform sampling.
Synthetic data: ``simulate_rig_record``; excitations: effects.py (re-exported here).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from scipy.signal import freqz, savgol_coeffs, savgol_filter

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_choice, check_nonnegative, check_positive
from trackjax.hydraulics.gas import P_ATM
from trackjax.hydraulics.restriction import tube_area, tube_dp
from trackjax.hydraulics.smooth import safe_pow, sigmoid
from trackjax.hydraulics.strut import HPSUnit, check_polytropic_exponent
from trackjax.identify import effects as fx
from trackjax.identify.data import StrutRecord
from trackjax.identify.effects import default_excitation, temperature_ramp
from trackjax.identify.params import ParamSpec
from trackjax.presets import load_preset
from trackjax.road import RoadInput
from trackjax.simulate import simulate
from trackjax.vehicles.quarter_car import QuarterCar, QuarterCarParams

__all__ = ["RigData", "rig_data", "savgol", "savgol_cutoff", "default_window", "HanUnitRig",
           "GasDamperRig", "QuarterCarRig", "simulate_rig_record", "default_excitation",
           "temperature_ramp", "rig_from_config", "DYNAMIC_EFFECTS", "A_ROD_BOUNDS"]

T_DEFAULT = 293.15  # placeholder temperature without a temperature channel [K]
A_ROD_BOUNDS = (2e-5, 1e-3)  # range of the fitted rod area of GasDamperRig(fit_area=True) [m^2]
# effects whose dynamic part quasi_static_force drops (module doc)
DYNAMIC_EFFECTS = ("sensor_delay", "oil_compressibility", "series_compliance",
                   "gas_heat_transfer", "gas_temperature", "fluid_inertia", "dahl_friction",
                   "breakaway_friction")


@params_dataclass
class RigData:
    """Rig record as a pytree (arrays are leaves; the flags are static).

    t [s], x stroke (compression +) [m], v [m/s], a [m/s^2], T [K], F measured force [N]
    (QuarterCarRig: body acc.), all (n,); dt: median step [s], 0-d; has_temperature;
    smooth_window: Savitzky-Golay window [samples] (0: exact derivatives given)."""

    t: jax.Array
    x: jax.Array
    v: jax.Array
    a: jax.Array
    T: jax.Array
    F: jax.Array
    dt: jax.Array
    has_temperature: bool = static_field(default=False)
    smooth_window: int = static_field(default=0)

    n = property(lambda self: int(self.t.shape[0]))

    @classmethod
    def exact(cls, t, x, v, a, F=None, temperature_K=None) -> RigData:
        """From analytic signals (no smoothing), e.g. for hand calculations."""
        t = jnp.asarray(t, float)
        arr = lambda s: jnp.zeros_like(t) + jnp.asarray(s, float)
        T = arr(T_DEFAULT if temperature_K is None else temperature_K)
        return cls(t, arr(x), arr(v), arr(a), T, arr(0.0 if F is None else F),
                   jnp.asarray(float(np.median(np.diff(np.asarray(t))))),
                   temperature_K is not None, 0)


def savgol(y, window: int, polyorder: int, deriv: int, dt: float) -> np.ndarray:
    """Savitzky-Golay derivative of order ``deriv`` of uniformly sampled y (numpy):
    ``scipy.signal.savgol_filter(y, window, polyorder, deriv, delta=dt, mode="interp")``
    (zero phase; the ends from the first/last window's polynomial). Not differentiable
    (numpy in, numpy out): it prepares data, it is never inside a fitted model."""
    return savgol_filter(np.asarray(y, float), int(window), int(polyorder), deriv=int(deriv),
                         delta=float(dt), mode="interp")


def savgol_cutoff(window: int, polyorder: int, fs: float) -> float:
    """-3 dB frequency [Hz] of the Savitzky-Golay smoothing filter: first frequency of a
    4001-point grid on [0, fs/2] where |H(f)| of ``scipy.signal.savgol_coeffs`` (deriv 0)
    falls below 1/sqrt(2) (computed; fs/2 if it never does)."""
    c = savgol_coeffs(int(window), int(polyorder))
    f = np.linspace(0.0, 0.5, 4001)  # [cycles/sample]
    h = freqz(c, worN=2.0 * np.pi * f)[1]
    below = np.flatnonzero(np.abs(h) < 1.0 / np.sqrt(2.0))
    return float(f[below[0]] * fs) if below.size else 0.5 * fs


def default_window(fs: float, polyorder: int = 3, f_cut: float = 50.0) -> int:
    """Smallest odd window whose smoothing cutoff is <= f_cut [Hz]."""
    w = polyorder + 2 + (polyorder + 1) % 2
    while savgol_cutoff(w, polyorder, fs) > f_cut and w < 10001:
        w += 2
    return w


def rig_data(record: StrutRecord, smooth_window: int | None = None, polyorder: int = 3,
             f_cut: float = 50.0) -> RigData:
    """RigData from a StrutRecord (see the module doc). smooth_window: odd number of
    samples; None: ``record.meta["smooth_window"]`` if present, else ``default_window``."""
    dt, w = record.dt, smooth_window
    if w is None:
        w = record.meta.get("smooth_window") or default_window(1 / dt, polyorder, f_cut)
    if not (isinstance(w, (int, np.integer)) and w % 2 == 1 and polyorder + 2 <= w <= record.n):
        raise ValueError(f"smooth_window = {w!r}; allowed: an odd integer in "
                         f"[{polyorder + 2}, n = {record.n}] samples")
    w = int(w)
    x, temp, j = record.displacement_m, record.temperature_C, lambda a: jnp.asarray(a, float)
    temp = np.full(record.n, T_DEFAULT) if temp is None else savgol(temp, w, polyorder, 0,
                                                                    dt) + 273.15
    return RigData(j(record.time_s), j(x), j(savgol(x, w, polyorder, 1, dt)),
                   j(savgol(x, w, polyorder, 2, dt)), j(temp), j(record.force_N),
                   jnp.asarray(dt), record.temperature_C is not None, w)


def _spec(value, transform="log", unit="", doc="", **kw):
    return ParamSpec(float(value), transform, unit=unit, doc=doc, effect="base", **kw)


class _Rig:
    """Shared part of the rigs (each satisfies trackjax.protocols.Rig): effect
    configuration, parameter specs, data checks. Hooks of a subclass: ``_base_specs()``,
    ``_effect_init()`` (initial values of the effect parameters), ``predict``."""

    def __init__(self, effects, init, **config):
        self._config = config  # constructor arguments, for with_effect
        self.effects = fx.check_effects(effects, type(self).__name__)
        self._init = {}
        allowed = sorted(self.param_spec())
        if set(init or {}) - set(allowed):
            raise ValueError(f"init names unknown parameters {sorted(set(init) - set(allowed))}"
                             f"; allowed: {allowed}")
        self._init = dict(init or {})

    def has(self, name: str) -> bool:
        return name in self.effects

    def with_effect(self, name: str) -> _Rig:
        """The same rig with one more effect (same configuration, init and discovered term)."""
        return type(self)(effects=self.effects + (name,), init=self._init, **self._config)

    def to_config(self) -> dict:
        """JSON/TOML-ready configuration {"class", "effects", constructor arguments, "init",
        "discovered" (term.to_dict(), only when there is a term)}; ``rig_from_config``
        inverts it."""
        cfg = {"class": type(self).__name__, "effects": list(self.effects)}
        for key, val in self._config.items():
            if key == "discovered":
                if val is not None:
                    cfg[key] = _plain(val.to_dict())
            else:
                cfg[key] = _plain(val)
        cfg["init"] = {k: float(v) for k, v in self._init.items()}  # type: ignore[assignment]
        return cfg

    def _extra_specs(self) -> dict[str, ParamSpec]:
        return {}

    _override: dict = {}
    _delay = {"delay": 0.0}
    _friction = {"f_coulomb": 20.0, "df_stribeck": 10.0, "v_stribeck": 0.01}

    def param_spec(self, data: RigData | None = None) -> dict[str, ParamSpec]:
        """Base parameters, then those of each effect (initial values in SI). ``data`` is
        accepted for the Rig contract; these rigs' specs do not depend on the record."""
        specs = {**self._base_specs(),
                 **fx.effect_specs(self.effects, self._effect_init(), self._override)}
        extra = self._extra_specs()
        if set(extra) & set(specs):
            raise ValueError(f"discovered term parameters {sorted(set(extra) & set(specs))} "
                             "clash with the rig's parameters; allowed: other names")
        specs.update(extra)
        for name, value in self._init.items():
            if name in specs:
                specs[name] = dataclasses.replace(specs[name], value=float(value))
        return specs

    def initial_theta(self, data: RigData | None = None) -> dict[str, float]:
        """{name: initial value} of ``param_spec`` [SI]."""
        return {k: s.value for k, s in self.param_spec(data).items()}

    def predict(self, theta: dict, data: RigData) -> jax.Array:
        """The predicted measured channel at the samples of ``data`` (subclasses)."""
        raise NotImplementedError(f"{type(self).__name__}.predict")

    def _base_specs(self) -> dict[str, ParamSpec]:
        raise NotImplementedError(f"{type(self).__name__}._base_specs")

    def _effect_init(self) -> dict[str, float]:
        raise NotImplementedError(f"{type(self).__name__}._effect_init")

    def check_data(self, data: RigData, theta=None) -> None:
        """ValueError for a temperature effect without temperature, or a short record."""
        for eff in self.effects:
            if fx.EFFECTS[eff].needs_temperature and not data.has_temperature:
                raise ValueError(f"effect {eff!r} needs temperature data; the record has no "
                                 "temperature_C (allowed effects: "
                                 f"{', '.join(fx.available_effects(type(self), data))})")
        if data.t.shape[0] < 3:
            raise ValueError(f"data has {data.t.shape[0]} samples; allowed: >= 3")
        if theta is not None and set(self.param_spec()) - set(theta):
            raise ValueError(f"theta lacks {sorted(set(self.param_spec()) - set(theta))}")


class _StrutRig(_Rig):
    """Gas spring + restriction branch + additive effects, driven by x(t) (module doc).
    Hooks: _area, _gas_params(theta) -> (p0, v0, n), _D(u, c, q) branch law (tube dp [Pa]
    of flow u, or valve force [N] of velocity u), _q(theta), _w_scale (u per stroke rate),
    _branch_scale (force per branch unit), _branch_gas (y includes p), _stiffness(theta)
    (oil_compressibility), _inertia_mass(theta) (fluid_inertia) [kg], _rod_area(theta)."""

    discovered = None  # a DiscoveredTerm (identify/discover.py) or None

    def with_discovered(self, term) -> _StrutRig:
        """The same rig with the discovered term ``term`` (replacing any former one; module
        doc): coefficients term.param_names(), transform "none", start 0, scale
        term.scales(), effect "discovered"."""
        old = set(self._extra_specs())
        init = {k: v for k, v in self._init.items() if k not in old}
        return type(self)(effects=self.effects, init=init,
                          **{**self._config, "discovered": term})

    def _extra_specs(self):
        term = self.discovered
        if term is None:
            return {}
        names, scales = tuple(term.param_names()), tuple(float(x) for x in term.scales())
        if len(names) != len(scales) or len(set(names)) != len(names):
            raise ValueError(f"discovered term: param_names() {names} and scales() {scales}; "
                             "allowed: distinct names, one scale [N] per name")
        for name, sc in zip(names, scales, strict=True):
            check_positive(f"discovered term scale of {name}", sc)
        # DiscoveredTerm's coefficients are dimensionless multipliers of its force scale
        unit = "-" if hasattr(term, "scale") else "N"
        return {n: ParamSpec(0.0, "none", scale=sc, unit=unit, effect="discovered",
                             doc=f"coefficient of the discovered term {n}")
                for n, sc in zip(names, scales, strict=True)}

    def _discovered_force(self, th, x, v):
        coefs = [th[n] for n in self.discovered.param_names()]
        return self.discovered.evaluate(coefs, x, v)

    def _rod_area(self, th):
        return self._area

    def _branch_stiffness(self, th):
        """Stiffness K of the compliance [branch unit per integral of w] and the gas force's
        share f of y (GasDamper; effects.py, series_compliance): springs in series."""
        k_oil = self._stiffness(th) if self.has("oil_compressibility") else None
        if not self.has("series_compliance"):
            return k_oil, 0.0
        k_m = th["k_mount"] / (self._w_scale * self._branch_scale)
        if k_oil is None:
            return k_m, 1.0
        return k_oil * k_m / (k_oil + k_m), k_oil / (k_oil + k_m)

    fit_offset: bool
    p_atm: float
    friction_width: float
    stop_width: float
    _area: float
    _w_scale: float
    _branch_scale: float
    _branch_gas: bool

    def _gas_params(self, th) -> tuple:
        raise NotImplementedError(f"{type(self).__name__}._gas_params")

    def _q(self, th):
        raise NotImplementedError(f"{type(self).__name__}._q")

    def _D(self, u, c, q):
        raise NotImplementedError(f"{type(self).__name__}._D")

    def _stiffness(self, th):
        raise NotImplementedError(f"{type(self).__name__}._stiffness")

    def _inertia_mass(self, th):
        raise NotImplementedError(f"{type(self).__name__}._inertia_mass")

    def predict(self, theta: dict, data: RigData) -> jax.Array:
        """Force [N] at the samples of ``data``."""
        self.check_data(data, theta)
        th, t0, half = theta, data.T[0], None
        comp = self.has("oil_compressibility") or self.has("series_compliance")
        bristle = self.has("dahl_friction") or self.has("breakaway_friction")
        x, v, a = fx.delayed(data, th["delay"]) if self.has("sensor_delay") else (
            data.x, data.v, data.a)
        if comp or bristle or self.has("gas_heat_transfer") or self.has("gas_temperature"):
            xh, vh, h = fx.half_grid(data.t, x, v)
            half = (xh, vh, h, fx.interleave(data.T, 0.5 * (data.T[:-1] + data.T[1:])))
        p_s, p_h = self._gas(th, x, half, t0, comp, th["x_off"] if self.fit_offset else 0.0)
        area = self._rod_area(th)
        force = (p_s - self.p_atm) * area
        c_s = c_h = 1.0
        if self.has("temperature_viscosity"):
            c_s = fx.viscosity_factor(data.T, t0, th["b_visc"])
            c_h = c_s if half is None else fx.viscosity_factor(half[3], t0, th["b_visc"])
        q, k_leak = self._q(th), th["k_leak"] if self.has("leakage") else 0.0
        if comp:
            assert half is not None  # set above whenever a compliance is on
            stiff, share = self._branch_stiffness(th)
            if self._branch_gas:  # y = chamber pressure, gas behind the tube
                yg_h, yg_s = p_h, p_s
            else:  # y = valve force + the gas force's share of the mount deflection
                yg_h, yg_s = share * (p_h - self.p_atm) * area, share * (p_s - self.p_atm) * area
            y = fx.compliance(self._D, q, c_h, yg_h, self._w_scale * half[1], half[2],
                              stiff, k_leak)
            force = force + self._branch_scale * (y - yg_s)
        else:
            w = self._w_scale * v
            u = fx.split_flow(self._D, q, c_s, w, k_leak) if self.has("leakage") else w
            force = force + self._branch_scale * self._D(u, c_s, q)
        if self.has("dahl_friction"):
            assert half is not None  # set above whenever a bristle state is on
            force = force + fx.bristle_friction(v, half[1][1::2], half[2], th["sigma_dahl"],
                                                th["f_dahl"], th["f_dahl"], 1.0,
                                                self.friction_width)
        if self.has("breakaway_friction"):
            assert half is not None  # set above whenever a bristle state is on
            force = force + fx.bristle_friction(v, half[1][1::2], half[2], th["sigma0_lugre"],
                                                th["f_c_lugre"], th["f_s_lugre"],
                                                th["v_s_lugre"], self.friction_width)
        if self.has("fluid_inertia"):
            force = force + self._inertia_mass(th) * a
        return force + self._static_terms(th, x, v)

    def _static_terms(self, th, x, v):
        """seal_friction, end_stop and the discovered term at (x, v) [N]."""
        force = 0.0
        if self.has("seal_friction"):
            force = force + fx.friction_force(v, th["f_coulomb"], th["df_stribeck"],
                                              th["v_stribeck"], self.friction_width)
        if self.has("end_stop"):
            force = force + fx.stop_force(x, th["x_stop"], th["k_stop"], self.stop_width)
        if self.discovered is not None:
            force = force + self._discovered_force(th, x, v)
        return force

    def quasi_static_force(self, theta: dict, x, v) -> jax.Array:
        """Strut force [N] at stroke x [m] and stroke rate v [m/s] (elementwise, arrays or
        scalars, pure jnp) without the dynamic effects (module doc, DYNAMIC_EFFECTS): gas
        law + valve/tube law (+ leakage split, viscosity at T0) + seal_friction + end_stop
        + steady Dahl / LuGre curves + the discovered term."""
        missing = set(self.param_spec()) - set(theta)
        if missing:
            raise ValueError(f"theta lacks {sorted(missing)}")
        th = theta
        x, v = jnp.broadcast_arrays(jnp.asarray(x, float), jnp.asarray(v, float))
        p0, v0, n = self._gas_params(th)
        area, off = self._rod_area(th), th["x_off"] if self.fit_offset else 0.0
        p = p0 * safe_pow(v0 / (v0 - area * (x + off)), n)
        force = (p - self.p_atm) * area
        q, w = self._q(th), self._w_scale * v
        u = fx.split_flow(self._D, q, 1.0, w, th["k_leak"]) if self.has("leakage") else w
        force = force + self._branch_scale * self._D(u, 1.0, q)
        if self.has("dahl_friction"):
            force = force + fx.bristle_steady_force(v, th["f_dahl"], th["f_dahl"], 1.0,
                                                    self.friction_width)
        if self.has("breakaway_friction"):
            force = force + fx.bristle_steady_force(v, th["f_c_lugre"], th["f_s_lugre"],
                                                    th["v_s_lugre"], self.friction_width)
        return force + self._static_terms(th, x, v)

    def _gas(self, th, x, half, t0, need_half, off):
        """Absolute gas pressure at the samples (and on the half grid when needed)."""
        p0, v0, n = self._gas_params(th)
        area, g = self._rod_area(th), fx.GAMMA_GAS
        r_s = r_h = 1.0
        if self.has("gas_temperature"):
            r_s, r_h = fx.relax_half(half[3] / t0, 1.0, half[2], th["tau_temp"])
        vol = v0 - area * (x + off)
        vol_h = None if half is None else v0 - area * (half[0] + off)
        if self.has("gas_heat_transfer"):
            forcing = r_h * safe_pow(vol_h / v0, g - 1.0)
            th_s, th_h = fx.relax_half(forcing, forcing[0], half[2], th["tau_gas"])
            p_s = p0 * th_s * safe_pow(v0 / vol, g)
            p_h = p0 * th_h * safe_pow(v0 / vol_h, g) if need_half else None
        else:
            p_s = p0 * safe_pow(v0 / vol, n) * r_s
            p_h = p0 * safe_pow(v0 / vol_h, n) * r_h if need_half else None
        return p_s, p_h


class HanUnitRig(_StrutRig):
    """Seed-001 unit on a rig (module doc). preset: name, path or dict with a [unit]
    section of HPSUnit fields and an optional [rig] section (oil_volume [m^3])."""

    _branch_gas = True

    def __init__(self, effects=(), preset="han2017_unit", fit_offset=False, fit_n=True,
                 friction_width=2e-3, init=None, discovered=None):
        data = preset if isinstance(preset, dict) else load_preset(preset)
        unit, fields = dict(data.get("unit", {})), {f.name for f in dataclasses.fields(HPSUnit)}
        if "unit" not in data or set(unit) - fields:
            raise ValueError(f"preset [unit] fields {sorted(set(unit) - fields) or 'missing'}; "
                             f"allowed: {sorted(fields)}")
        self.unit = HPSUnit(**unit)  # validated on construction
        self.oil_volume = float(data.get("rig", {}).get("oil_volume", 8.0e-4))
        check_positive("rig.oil_volume", self.oil_volume, "m^3")
        check_positive("friction_width", friction_width, "m/s")
        self.fit_offset, self.fit_n = bool(fit_offset), bool(fit_n)
        self.friction_width, self.stop_width = friction_width, float(self.unit.stop_width)
        self.p_atm, self._area = float(self.unit.p_atm), float(self.unit.area)
        self._w_scale = self._branch_scale = self._area
        self.discovered = _check_term(discovered)
        super().__init__(effects, init, preset=preset, fit_offset=fit_offset, fit_n=fit_n,
                         friction_width=friction_width, discovered=discovered)

    def _base_specs(self):
        u = self.unit
        s = {"p0": _spec(u.p0, "log", "Pa", "absolute charge pressure at v0")}
        if not self.fit_offset:
            s["v0"] = _spec(u.v0, "log", "m^3", "gas volume at full extension")
        if self.fit_n and not self.has("gas_heat_transfer"):
            s["n"] = _spec(u.n, "logit", "-", "polytropic exponent", lower=1.0, upper=1.67)
        s["tube_diameter"] = _spec(u.tube_diameter, "log", "m", "damping-tube diameter")
        if self.fit_offset:
            s["x_off"] = _spec(0.0, "none", "m", "offset added to x in the gas law", scale=0.01)
        return s

    def _effect_init(self):
        u = self.unit
        fc = (1 - u.mu_d1) * u.f_piston + (1 - u.mu_d2) * u.f_rod
        fs = u.f_piston + u.f_rod
        # bristle stiffness: breakaway force over a presliding stroke of 20 um
        return {"f_coulomb": fc, "df_stribeck": fs - fc,
                "v_stribeck": u.v_tr1, "f_dahl": fc, "sigma_dahl": fs / 2e-5, "f_c_lugre": fc,
                "f_s_lugre": fs, "v_s_lugre": u.v_tr1, "sigma0_lugre": fs / 2e-5,
                "tau_gas": 2.0, "l_inertia": u.tube_length, "beta_eff": 1.0e9,
                "k_mount": 1.0e8, "x_stop": u.stroke_max, "k_stop": max(u.stop_stiffness, 1.0),
                "k_leak": 2.0e-10, "b_visc": 0.02, "tau_temp": 10.0, **self._delay}

    def _gas_params(self, th):
        n = th["n"] if self.fit_n and not self.has("gas_heat_transfer") else self.unit.n
        return th["p0"], self.unit.v0 if self.fit_offset else th["v0"], n

    def _q(self, th):
        return th["tube_diameter"]

    def _D(self, u, c, d):
        un = self.unit
        return tube_dp(u, d, un.tube_length, un.rho, un.nu * c, un.re_crit, un.re_width)

    def _stiffness(self, th):
        return th["beta_eff"] / self.oil_volume

    def _inertia_mass(self, th):
        return self.unit.rho * th["l_inertia"] * self._area**2 / tube_area(th["tube_diameter"])


class GasDamperRig(_StrutRig):
    """Generic gas-charged damper on a dyno (module doc). Fixed data: a_rod [m^2] (the
    start value with fit_area), n [-], a_piston [m^2] and oil_volume [m^3]
    (oil_compressibility), widths [m/s, m]; p0 [Pa abs] and v0 [m^3] are initial values
    (e.g. p0 = record.meta["gas_charge_abs_Pa"])."""

    _override = {"k_leak": {"unit": "m/(N s)", "doc": "leak velocity per damper force"},
                 "x_stop": {"transform": "none", "scale": 0.01}}
    _branch_gas = False
    _w_scale = _branch_scale = 1.0

    def __init__(self, effects=(), fit_offset=True, a_rod=1.27e-4, p0=8.0e5, v0=3.0e-5,
                 n=1.3, a_piston=4.9e-4, oil_volume=3.0e-5, valve_width=5e-3,
                 friction_width=2e-3, stop_width=1e-3, init=None, valve="quadratic",
                 fit_area=False, discovered=None):
        cfg = dict(a_rod=a_rod, p0=p0, v0=v0, a_piston=a_piston, oil_volume=oil_volume,
                   valve_width=valve_width, friction_width=friction_width, stop_width=stop_width)
        for name, val in cfg.items():
            check_positive(name, val)
        check_choice("valve", valve, ("quadratic", "digressive"))
        lo, hi = A_ROD_BOUNDS
        if fit_area and not lo < a_rod < hi:
            raise ValueError(f"a_rod = {a_rod!r} m^2 with fit_area; allowed: {lo} < a_rod < "
                             f"{hi} m^2")
        self.valve, self.fit_area = valve, bool(fit_area)
        cfg.update(valve=valve, fit_area=bool(fit_area))
        check_polytropic_exponent(n)
        self.fit_offset, self.p_atm, self._area = bool(fit_offset), P_ATM, float(a_rod)
        self.p0, self.v0, self.n, self.a_piston = float(p0), float(v0), float(n), a_piston
        self.oil_volume, self.valve_width = float(oil_volume), float(valve_width)
        self.friction_width, self.stop_width = float(friction_width), float(stop_width)
        self.discovered = _check_term(discovered)
        super().__init__(effects, init, fit_offset=fit_offset, n=n, discovered=discovered,
                         **cfg)

    def _base_specs(self):
        # bounded to a physical range (logit): with the displacement zero unknown the
        # polytropic law has a singular limit v0 -> 0, p0 v0^n fixed (p ~ x^-n) that the
        # fit otherwise runs into on real dyno data (p0 ~ 1e17 Pa)
        s = {"p0": _spec(self.p0, "logit", "Pa", "absolute gas charge pressure at v0",
                         lower=1.5e5, upper=max(1e7, 2 * self.p0))}
        if not self.fit_offset:
            s["v0"] = _spec(self.v0, "logit", "m^3", "gas volume at x = 0",
                            lower=self.v0 / 10, upper=self.v0 * 10)
        if self.fit_area:
            s["a_rod"] = _spec(self._area, "logit", "m^2", "rod area (gas force and volume)",
                               lower=A_ROD_BOUNDS[0], upper=A_ROD_BOUNDS[1])
        for side, c1, c2 in (("comp", 1500.0, 1000.0), ("reb", 3000.0, 1000.0)):
            s[f"c_{side}"] = _spec(c1, "log", "N s/m", f"linear valve coefficient, {side}")
            if self.valve == "quadratic":
                s[f"c2_{side}"] = _spec(c2, "log", "N s^2/m^2", f"quadratic valve coeff., {side}")
            else:
                s[f"s_{side}"] = _spec(1.0 / 0.05, "none", "s/m",
                                       f"inverse blow-off knee velocity 1/v_b, {side}",
                                       scale=20.0)
                s[f"chi_{side}"] = _spec(0.2 * c1, "log", "N s/m", f"high-speed slope, {side}")
        if self.fit_offset:
            s["x_off"] = _spec(0.0, "none", "m", "offset added to x in the gas law", scale=0.01)
        return s

    def _effect_init(self):
        # bristle stiffness: 30 N over a presliding stroke of 20 um
        return {**self._friction, "f_dahl": 20.0, "sigma_dahl": 1.5e6, "f_c_lugre": 20.0,
                "f_s_lugre": 30.0, "v_s_lugre": 0.01, "sigma0_lugre": 1.5e6, "tau_gas": 0.5,
                "m_inertia": 0.5, "beta_eff": 1.0e9, "k_mount": 5.0e6, "x_stop": 0.02,
                "k_stop": 1.0e6, "k_leak": 1.0e-4, "b_visc": 0.02, "tau_temp": 10.0,
                **self._delay}

    def _rod_area(self, th):
        return th["a_rod"] if self.fit_area else self._area

    def _gas_params(self, th):
        return th["p0"], self.v0 if self.fit_offset else th["v0"], self.n

    def _q(self, th):
        if self.valve == "digressive":
            return (th["c_comp"], th["s_comp"], th["chi_comp"],
                    th["c_reb"], th["s_reb"], th["chi_reb"])
        return (th["c_comp"], th["c2_comp"], th["c_reb"], th["c2_reb"])

    def _D(self, u, c, q):
        s = sigmoid(u, self.valve_width)
        if self.valve == "digressive":
            # blow-off: slope c_lo + c_hi at low speed, c_hi beyond the knee 1/|s|
            (cc, sc, hc, cr, sr, hr) = q
            dig = lambda c_lo, sk, c_hi: c * (c_lo * u / jnp.sqrt(1.0 + (sk * u) ** 2)
                                              + c_hi * u)
            return s * dig(cc, sc, hc) + (1 - s) * dig(cr, sr, hr)
        (cc, c2c, cr, c2r), uu = q, u * jnp.abs(u)
        return s * (c * cc * u + c2c * uu) + (1 - s) * (c * cr * u + c2r * uu)

    def _stiffness(self, th):
        return th["beta_eff"] * self.a_piston**2 / self.oil_volume

    def _inertia_mass(self, th):
        return th["m_inertia"]


@params_dataclass
class _RigStrut:
    """Linear strut about static equilibrium (+ optional friction and bump stop), a
    trackjax.protocols.Strut: force(s, v) [N], uses_gravity, stroke_max (the static-stroke
    bracket of quarter_car.static_stroke, unused by a deviation model) [m]."""

    k: float
    c: float
    f_c: float = 0.0
    df_s: float = 0.0
    v_s: float = 0.01
    x_stop: float = 1.0
    k_stop: float = 0.0
    friction_width: float = 2e-3
    stop_width: float = 2e-3

    uses_gravity, stroke_max = False, 1.0  # deviation model (quarter_car.static_stroke)

    def linearisation_strokes(self) -> dict:
        """Strokes where trackjax.stepsize linearises besides the static equilibrium [m]:
        2 smoothing widths past stroke_max and past 0 (as for the hydraulic struts)."""
        return {"bump stop": self.stroke_max + 2 * self.stop_width,
                "rebound stop": -2 * self.stop_width}

    def force(self, s, v):
        return (self.k * s + self.c * v
                + fx.friction_force(v, self.f_c, self.df_s, self.v_s, self.friction_width)
                + fx.stop_force(s, self.x_stop, self.k_stop, self.stop_width))


class QuarterCarRig(_Rig):
    """Quarter car on a road rig (module doc); RK4 runs at the data step, so the friction
    sign is smoothed over friction_width = 1e-2 m/s (stable for 40 N on 56 kg at 5 ms).
    Defaults: one side of the half-car rig of
    ../shared/data (433/2 kg body, 56.1 kg axle, 20.5 kN/m spring, 147.2 kN/m tyre)."""

    def __init__(self, effects=(), body_mass=216.5, axle_mass=56.1, tire_damping=0.0,
                 output="body_acc", friction_width=1e-2, stop_width=2e-3, init=None):
        cfg = dict(body_mass=body_mass, axle_mass=axle_mass, friction_width=friction_width,
                   stop_width=stop_width)
        for name, val in cfg.items():
            check_positive(name, val)
        check_nonnegative("tire_damping", tire_damping, "N s/m")
        check_choice("output", output, ("body_acc", "z_b"))
        self.body_mass, self.axle_mass, self.tire_damping = body_mass, axle_mass, tire_damping
        self.output, self.friction_width, self.stop_width = output, friction_width, stop_width
        super().__init__(effects, init, tire_damping=tire_damping, output=output, **cfg)

    def _base_specs(self):
        return {"k_s": _spec(20.5e3, "log", "N/m", "strut stiffness"),
                "c_s": _spec(100.0, "log", "N s/m", "strut damping"),
                "k_t": _spec(147.2e3, "log", "N/m", "tyre stiffness")}

    def _effect_init(self):
        return {**self._friction, "x_stop": 0.03, "k_stop": 1.0e5, **self._delay}

    def predict(self, theta: dict, data: RigData) -> jax.Array:
        """Body acceleration [m/s^2] (or z_b [m]) at the samples of ``data``."""
        self.check_data(data, theta)
        th, n = theta, data.t.shape[0]
        delta = th["delay"] if self.has("sensor_delay") else 0.0
        tq = data.t[0] + 0.5 * data.dt * jnp.arange(2 * n - 1, dtype=data.t.dtype) - delta
        road = RoadInput(fx.hermite_at(data.t, data.x, data.v, tq),
                         fx.hermite_at(data.t, data.v, data.a, tq))
        kw = dict(f_c=th["f_coulomb"], df_s=th["df_stribeck"], v_s=th["v_stribeck"]) if self.has(
            "seal_friction") else {}
        kw.update(dict(x_stop=th["x_stop"], k_stop=th["k_stop"]) if self.has("end_stop") else {})
        strut = _RigStrut(th["k_s"], th["c_s"], friction_width=self.friction_width,
                          stop_width=self.stop_width, **kw)
        params = QuarterCarParams(body_mass=self.body_mass, axle_mass=self.axle_mass,
                                  tire_stiffness=th["k_t"], tire_damping=self.tire_damping,
                                  strut=strut)
        return simulate(QuarterCar(), params, road, data.dt, outputs=(self.output,)).out[
            self.output]


def simulate_rig_record(model, theta, time, x, temperature=None, noise_std=0.0, key=None,
                        smooth_window=None) -> StrutRecord:
    """Synthetic record: ``model`` driven by x(t) (stroke [m]; QuarterCarRig: road [m]),
    ``temperature`` [degC] or None; theta: physical values overriding the initial ones;
    Gaussian noise of std ``noise_std`` (needs a jax.random key) on the force channel.
    meta holds model, effects, theta, noise_std, smooth_window (reused by rig_data)."""
    spec = model.param_spec()
    unknown = set(theta) - set(spec)
    if unknown:
        raise ValueError(f"theta names unknown parameters {sorted(unknown)}; allowed: "
                         f"{sorted(spec)}")
    check_nonnegative("noise_std", noise_std)
    if noise_std > 0 and key is None:
        raise ValueError("key = None; noise_std > 0 needs a jax.random key")
    full = {**model.initial_theta(), **{k: float(v) for k, v in theta.items()}}
    rec = StrutRecord(time, x, np.zeros(np.shape(x)), temperature_C=temperature)
    data = rig_data(rec, smooth_window)
    f = np.asarray(jax.jit(model.predict)(full, data), dtype=float)
    if noise_std > 0:
        f = f + noise_std * np.asarray(jax.random.normal(key, f.shape, dtype=jnp.float64))
    meta = {"synthetic": True, "model": type(model).__name__, "effects": list(model.effects),
            "theta": full, "noise_std": float(noise_std), "smooth_window": data.smooth_window,
            "output": getattr(model, "output", "force_N")}
    return StrutRecord(time, x, f, temperature_C=temperature, source="simulate_rig_record",
                       meta=meta)


def _plain(val):
    """Python scalars / lists / dicts (JSON and TOML ready) from numpy values, tuples."""
    if isinstance(val, Mapping):
        return {str(k): _plain(v) for k, v in val.items()}
    if isinstance(val, (list, tuple)):
        return [_plain(v) for v in val]
    if isinstance(val, np.generic):
        return val.item()
    if isinstance(val, np.ndarray):
        return val.tolist()
    return val


def _check_term(term):
    """None or an object with the DiscoveredTerm interface (identify/discover.py)."""
    need = ("evaluate", "param_names", "scales", "to_dict")
    if term is not None and not all(callable(getattr(term, m, None)) for m in need):
        raise ValueError(f"discovered = {term!r}; allowed: None or a DiscoveredTerm (methods "
                         f"{', '.join(need)})")
    return term


RIG_CLASSES = {"HanUnitRig": HanUnitRig, "GasDamperRig": GasDamperRig,
               "QuarterCarRig": QuarterCarRig}


def rig_from_config(d, term_cls=None):
    """The rig of ``rig.to_config()`` (inverse). ``d["discovered"]`` (a dict) is rebuilt by
    ``term_cls.from_dict`` (default: identify.discover.DiscoveredTerm). ValueError names
    a bad key or class."""
    if not isinstance(d, Mapping) or "class" not in d:
        raise ValueError(f"rig config {d!r}; allowed: a mapping with a 'class' key")
    name = d["class"]
    if name not in RIG_CLASSES:
        raise ValueError(f"rig config class = {name!r}; allowed: {', '.join(RIG_CLASSES)}")
    cls = RIG_CLASSES[name]
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    args = {k: v for k, v in d.items() if k != "class"}
    bad = sorted(set(args) - set(allowed))
    if bad:
        raise ValueError(f"rig config key {bad[0]!r} is not known for {name}; allowed: class, "
                         f"{', '.join(allowed)}")
    if "effects" in args:
        args["effects"] = tuple(args["effects"])
    if isinstance(args.get("discovered"), Mapping):
        if term_cls is None:
            from trackjax.identify.discover import DiscoveredTerm as term_cls
        args["discovered"] = term_cls.from_dict(dict(args["discovered"]))
    return cls(**args)
