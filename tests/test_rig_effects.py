"""Rig models and candidate effects (identify/rig.py, identify/effects.py): hand
calculations, neutral limits, the physics of each effect, gradients, bad inputs."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests._helpers import Recorder
from trackjax.hydraulics.gas import P_ATM
from trackjax.hydraulics.strut import HPSUnit
from trackjax.identify import effects as fx
from trackjax.identify.data import StrutRecord
from trackjax.identify.loop import close_the_loop
from trackjax.identify.rig import (
    GasDamperRig,
    HanUnitRig,
    QuarterCarRig,
    RigData,
    default_excitation,
    rig_data,
    savgol,
    savgol_cutoff,
    simulate_rig_record,
    temperature_ramp,
)
from trackjax.presets import load_preset
from trackjax.protocols import Rig

RIGS = {"HanUnitRig": HanUnitRig, "GasDamperRig": GasDamperRig, "QuarterCarRig": QuarterCarRig}
OFFSET = {"HanUnitRig": 0.08, "GasDamperRig": 0.0, "QuarterCarRig": 0.0}
AMPLITUDE = {"HanUnitRig": 0.03, "GasDamperRig": 0.02, "QuarterCarRig": 0.01}


def _jnp(theta):
    return {k: jnp.asarray(v) for k, v in theta.items()}


_JITS = {}  # one compiled predict per model instance (compiling dominates the run time)


def _predict(model, theta, data):
    if model not in _JITS:
        _JITS[model] = jax.jit(model.predict)
    return np.asarray(_JITS[model](_jnp(theta), data))


BASE = {name: cls() for name, cls in RIGS.items()}
HAN, GAS = BASE["HanUnitRig"], BASE["GasDamperRig"]


def _sine_data(freq, amp, duration, fs, offset=0.0, temperature_K=None, t_shift=0.0):
    """Exact sine stroke x = offset + amp sin(w (t - t_shift)) with v, a (no smoother)."""
    t = np.arange(int(round(duration * fs)) + 1) / fs
    w = 2 * np.pi * freq
    ph = w * (t - t_shift)
    return RigData.exact(t, offset + amp * np.sin(ph), amp * w * np.cos(ph),
                         -amp * w * w * np.sin(ph), temperature_K=temperature_K)


_CACHE = {}


def _data(rig_name, temperature=True):
    """Smoothed multisine record (2 s at 500 Hz) for a rig, with a temperature ramp."""
    key = (rig_name, temperature)
    if key not in _CACHE:
        t, x = default_excitation("multisine", seed=1, duration=2.0, fs=500.0,
                                  amplitude=AMPLITUDE[rig_name], offset=OFFSET[rig_name],
                                  ramp=0.3)
        temp = temperature_ramp(t) if temperature else None
        rec = StrutRecord(t, x, np.zeros_like(x), temperature_C=temp)
        _CACHE[key] = rig_data(rec)
    return _CACHE[key]


# ---------------------------------------------------------------- data and smoother
def test_savgol_exact_on_cubic_and_bandwidth():
    dt = 1e-3
    t = np.arange(200) * dt
    y = 1.0 + 2.0 * t - 3.0 * t**2 + 5.0 * t**3
    for deriv, ref in ((0, y), (1, 2 - 6 * t + 15 * t**2), (2, -6 + 30 * t)):
        np.testing.assert_allclose(savgol(y, 11, 3, deriv, dt), ref, rtol=1e-9, atol=1e-9)
    # Schafer's approximation of the -3 dB frequency holds to ~20 %
    for w in (23, 51):
        assert savgol_cutoff(w, 3, 1000.0) == pytest.approx(4 * 1000.0 / (3.2 * w - 4.6),
                                                            rel=0.25)
    t, x = default_excitation("sine", duration=2.0, fs=1000.0, freq=5.0, ramp=0.5)
    d = rig_data(StrutRecord(t, x, np.zeros_like(x)))
    assert d.smooth_window == 23 and not d.has_temperature
    v_ref = np.gradient(x, t)
    mid = slice(100, -100)
    assert np.max(np.abs(np.asarray(d.v)[mid] - v_ref[mid])) < 2e-3 * np.max(np.abs(v_ref))
    assert np.all(np.asarray(d.T) == 293.15)


# ---------------------------------------------------------------- base models, hand calc
def test_han_unit_base_hand_calculation():
    m = HanUnitRig(fit_offset=True)
    u = m.unit
    area_t = math.pi * u.tube_diameter**2 / 4
    re = np.array([0.0, 200.0, -200.0, 3.0e4])
    v = re * u.nu / u.tube_diameter * area_t / u.area  # stroke rate giving that Re
    x = np.array([0.0, 0.05, 0.1, 0.15])
    th = {**m.initial_theta(), "x_off": 0.01}
    f = _predict(m, th, RigData.exact([0, 1e-3, 2e-3, 3e-3], x, v, 0.0))
    vol = u.v0 - u.area * (x + 0.01)
    hand = (u.p0 * (u.v0 / vol) ** u.n - P_ATM) * u.area  # seed 001 eqs. 3, 17
    lam = np.array([0.0, 80 / 200, 80 / 200, 0.3164 / 3e4**0.25])  # eq. 14
    vf = v * u.area / area_t
    hand += u.area * lam * u.tube_length / u.tube_diameter * u.rho * vf**2 / 2 * np.sign(vf)
    np.testing.assert_allclose(f, hand, rtol=1e-6)
    # a stroke offset is exactly a re-charge (p0', V0'): why x_off replaces v0 in the fit
    v0p = u.v0 - u.area * 0.01
    th2 = {"p0": u.p0 * (u.v0 / v0p) ** u.n, "v0": v0p, "n": u.n, "tube_diameter": 6e-3}
    np.testing.assert_allclose(_predict(HAN, th2, RigData.exact([0, 1e-3, 2e-3, 3e-3], x, v,
                                                                 0.0)), f, rtol=1e-12)


def test_gas_damper_base_hand_calculation():
    m = GasDamperRig()
    th = {**m.initial_theta(), "x_off": -0.005, "c_comp": 1200.0, "c2_comp": 800.0,
          "c_reb": 3100.0, "c2_reb": 500.0}
    x, v = np.array([0.0, 0.01, -0.01]), np.array([0.0, 0.3, -0.3])
    f = _predict(m, th, RigData.exact([0.0, 0.01, 0.02], x, v, 0.0))
    vol = m.v0 - 1.27e-4 * (x - 0.005)
    hand = (th["p0"] * (m.v0 / vol) ** 1.3 - P_ATM) * 1.27e-4
    hand += np.array([0.0, 1200 * 0.3 + 800 * 0.09, -(3100 * 0.3 + 500 * 0.09)])
    np.testing.assert_allclose(f, hand, rtol=1e-10)


def test_quarter_car_base_matches_harmonic_response():
    m = QuarterCarRig()
    th = {"k_s": 20.5e3, "c_s": 1500.0, "k_t": 147.2e3}
    freq, amp = 2.0, 0.01
    d = _sine_data(freq, amp, 6.0, 1000.0)
    acc = _predict(m, th, d)
    w = 2 * np.pi * freq
    mass = np.diag([m.body_mass, m.axle_mass])
    k = np.array([[th["k_s"], -th["k_s"]], [-th["k_s"], th["k_s"] + th["k_t"]]])
    c = np.array([[th["c_s"], -th["c_s"]], [-th["c_s"], th["c_s"]]])
    z = np.linalg.solve(-w * w * mass + 1j * w * c + k, np.array([0.0, th["k_t"] * amp]))
    t = np.asarray(d.t)
    ref = np.imag(-w * w * z[0] * np.exp(1j * w * t))  # q = amp sin(w t) = Im(amp e^{iwt})
    late = t > 4.0
    assert np.max(np.abs(acc[late] - ref[late])) < 1e-4 * np.max(np.abs(ref))


def test_preset_matches_seed001_table3():
    unit = load_preset("han2017_unit")["unit"]
    u = HPSUnit(**unit)
    assert (u.area, u.tube_length, u.tube_diameter, u.p0, u.v0, u.n, u.rho, u.nu) == (
        4.4e-3, 1.2, 6.0e-3, 6.8e6, 0.85e-3, 1.3, 870.0, 1.0e-5)
    assert u.stroke_max == 0.17 < u.v0 / u.area < 0.20


# ---------------------------------------------------------------- neutral values
NEUTRAL = [(r, e) for r in RIGS for e, info in fx.EFFECTS.items()
           if r in info.rigs and info.neutral is not None]


@pytest.mark.parametrize("rig_name, effect", NEUTRAL)
def test_effect_at_neutral_value_reproduces_base(rig_name, effect):
    cls = RIGS[rig_name]
    data = _data(rig_name, temperature=rig_name != "QuarterCarRig")
    base, model = BASE[rig_name], cls(effects=(effect,))
    th = model.initial_theta()
    th.update({k: v for k, v in fx.EFFECTS[effect].neutral.items() if k in th})
    f0 = _predict(base, base.initial_theta(), data)
    f1 = _predict(model, th, data)
    assert np.max(np.abs(f1 - f0)) <= 1e-8 * np.max(np.abs(f0))
    th_on = model.initial_theta()  # and the effect's initial values do change the force
    if effect not in ("end_stop", "sensor_delay"):
        assert np.max(np.abs(_predict(model, th_on, data) - f0)) > 1e-4 * np.max(np.abs(f0))


# ---------------------------------------------------------------- physics of the effects
def _loop_energy(f, x):
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


def test_seal_friction_grows_loop_area_by_coulomb_work():
    d = _sine_data(2.0, 0.02, 2.0, 2000.0)  # 4 cycles of +-20 mm
    base, m = GAS, GasDamperRig(effects=("seal_friction",))
    th = {**m.initial_theta(), "f_coulomb": 30.0, "df_stribeck": 1e-9}
    e0 = _loop_energy(_predict(base, base.initial_theta(), d), np.asarray(d.x))
    e1 = _loop_energy(_predict(m, th, d), np.asarray(d.x))
    assert e1 > e0 > 0
    assert e1 - e0 == pytest.approx(4 * 30.0 * 0.02 * 4, rel=0.02)  # 4 F_c X per cycle


@pytest.mark.parametrize("rig_cls", [HanUnitRig, GasDamperRig])
def test_gas_heat_transfer_limits(rig_cls):
    d = _sine_data(1.0, 0.03, 2.0, 500.0)  # x(0) = 0: starts at the charge volume
    base, m = BASE[rig_cls.__name__], rig_cls(effects=("gas_heat_transfer",))
    th0 = base.initial_theta()
    th = {k: v for k, v in m.initial_theta().items()}
    if rig_cls is HanUnitRig:
        iso = _predict(base, {**th0, "n": 1.0}, d)
        adia = _predict(base, {**th0, "n": 1.4}, d)
    else:
        iso = _predict(GasDamperRig(n=1.0), th0, d)
        adia = _predict(GasDamperRig(n=1.4), th0, d)
    np.testing.assert_allclose(_predict(m, {**th, "tau_gas": 1e-7}, d), iso, rtol=1e-6)
    np.testing.assert_allclose(_predict(m, {**th, "tau_gas": 1e9}, d), adia, rtol=1e-6)


def test_gas_heat_transfer_matches_energy_equation_solve_ivp():
    m = HanUnitRig(effects=("gas_heat_transfer",))
    u, tau, freq, amp = m.unit, 0.3, 1.5, 0.04
    d = _sine_data(freq, amp, 2.0, 1000.0, offset=0.05, temperature_K=300.0)
    th = {**m.initial_theta(), "tau_gas": tau}
    f = _predict(m, th, d)
    w = 2 * np.pi * freq
    vol = lambda t: u.v0 - u.area * (0.05 + amp * np.sin(w * t))
    dvol = lambda t: -u.area * amp * w * np.cos(w * t)

    def rhs(t, y):  # Pourmovahed & Otis energy equation, wall at T0
        return [(300.0 - y[0]) / tau - 0.4 * y[0] * dvol(t) / vol(t)]

    t = np.asarray(d.t)
    sol = solve_ivp(rhs, (0, t[-1]), [300.0], method="DOP853", t_eval=t, rtol=1e-12,
                    atol=1e-12)
    p = u.p0 * (u.v0 / vol(t)) * sol.y[0] / 300.0
    gas_ref = (p - P_ATM) * u.area
    base = HAN  # the tube force is the same with either gas law
    base_damp = _predict(base, {**m.initial_theta(), "n": 1.3}, d) - (
        u.p0 * (u.v0 / vol(t)) ** 1.3 - P_ATM) * u.area
    np.testing.assert_allclose(f - base_damp, gas_ref, rtol=2e-7)


def test_fluid_inertia_force_is_mass_times_acceleration():
    d = _data("HanUnitRig")
    base, m = HAN, HanUnitRig(effects=("fluid_inertia",))
    th = m.initial_theta()
    u = m.unit
    mass = u.rho * th["l_inertia"] * u.area**2 / (math.pi * th["tube_diameter"] ** 2 / 4)
    extra = _predict(m, th, d) - _predict(base, base.initial_theta(), d)
    np.testing.assert_allclose(extra, mass * np.asarray(d.a), rtol=1e-8, atol=1e-6)
    g = GasDamperRig(effects=("fluid_inertia",))
    dg = _data("GasDamperRig")
    extra = _predict(g, g.initial_theta(), dg) - _predict(GAS, GAS.initial_theta(), dg)
    np.testing.assert_allclose(extra, 0.5 * np.asarray(dg.a), rtol=1e-8, atol=1e-9)


def test_oil_compressibility_is_a_maxwell_element_for_a_linear_valve():
    m = GasDamperRig(effects=("oil_compressibility",))
    c, tau_c, freq, amp = 2000.0, 4e-3, 10.0, 0.01
    stiff = c / tau_c  # K = beta A_p^2 / V_c
    th = {**m.initial_theta(), "c_comp": c, "c_reb": c, "c2_comp": 1e-12, "c2_reb": 1e-12,
          "beta_eff": stiff * m.oil_volume / m.a_piston**2}
    d = _sine_data(freq, amp, 0.5, 5000.0)
    f = _predict(m, th, d) - _predict(GAS, th, d) + c * np.asarray(d.v)
    w, t = 2 * np.pi * freq, np.asarray(d.t)
    wt = w * tau_c  # dF/dt = K (v - F/c): steady state of a Maxwell element
    ref = c * amp * w / (1 + wt**2) * (np.cos(w * t) + wt * np.sin(w * t))
    late = t > 20 * tau_c
    assert np.max(np.abs(f[late] - ref[late])) < 2e-4 * c * amp * w
    peak = c * amp * w / math.sqrt(1 + wt**2)  # the compliance lowers the peak
    assert np.max(np.abs(f[late])) == pytest.approx(peak, rel=1e-3) and peak < 0.975 * c * amp * w


def test_leakage_bypass_laminar_hand_calc_and_force_drop():
    m, base = HanUnitRig(effects=("leakage",)), HAN
    u = m.unit
    area_t = math.pi * u.tube_diameter**2 / 4
    r_lam = 40 * u.rho * u.nu * u.tube_length / (u.tube_diameter**2 * area_t)
    v = np.array([0.0, 1e-3, -2e-3])  # laminar: Re < 100
    d = RigData.exact([0.0, 1e-3, 2e-3], 0.05, v, 0.0)
    th = m.initial_theta()
    k = th["k_leak"]
    gas = _predict(base, base.initial_theta(), RigData.exact([0.0, 1e-3, 2e-3], 0.05, 0.0, 0.0))
    np.testing.assert_allclose(_predict(m, th, d) - gas, u.area**2 * r_lam * v / (1 + k * r_lam),
                               rtol=3e-8, atol=1e-9)  # Re < 190: Blasius weight < 2e-8
    dd = _data("HanUnitRig")
    f0, f1 = _predict(base, base.initial_theta(), dd), _predict(m, th, dd)
    gas = _predict(base, base.initial_theta(), dataclasses.replace(dd, v=0 * dd.v))
    assert np.all(np.abs(f1 - gas) <= np.abs(f0 - gas) + 1e-9)
    assert np.mean(np.abs(f1 - gas)) < 0.95 * np.mean(np.abs(f0 - gas))


def test_sensor_delay_equals_evaluating_at_shifted_time():
    base, m = HAN, HanUnitRig(effects=("sensor_delay",))
    d = _data("HanUnitRig")
    k, dt = 7, float(d.dt)
    f = _predict(m, {**m.initial_theta(), "delay": k * dt}, d)
    shifted = dataclasses.replace(d, x=d.x[:-k], v=d.v[:-k], a=d.a[:-k], t=d.t[k:], T=d.T[k:],
                                  F=d.F[k:])
    np.testing.assert_allclose(f[k:], _predict(base, base.initial_theta(), shifted), rtol=1e-12)
    delta = 0.0123  # not a multiple of the step: cubic Hermite interpolation
    ds = _sine_data(3.0, 0.03, 1.0, 1000.0, offset=0.08)
    f = _predict(m, {**m.initial_theta(), "delay": delta}, ds)
    ref = _predict(base, base.initial_theta(), _sine_data(3.0, 0.03, 1.0, 1000.0, 0.08,
                                                           t_shift=delta))
    ok = np.asarray(ds.t) > delta
    assert np.max(np.abs(f[ok] - ref[ok])) < 1e-7 * np.max(np.abs(ref))


def test_end_stop_is_a_penalty_spring_beyond_x_stop():
    base, m = HAN, HanUnitRig(effects=("end_stop",))
    x = np.array([0.10, 0.15, 0.18, 0.19])
    d = RigData.exact([0, 1e-3, 2e-3, 3e-3], x, 0.0, 0.0)
    th = {**m.initial_theta(), "x_stop": 0.16, "k_stop": 1e7}
    extra = _predict(m, th, d) - _predict(base, base.initial_theta(), d)
    np.testing.assert_allclose(extra[2:], 1e7 * (x[2:] - 0.16), rtol=1e-6)
    assert np.all(np.abs(extra[:2]) < 1e7 * 1e-3 * 1e-4)


def test_temperature_viscosity_and_gas_temperature():
    d = _sine_data(2.0, 2e-4, 2.0, 1000.0, offset=0.05,  # Re < 250: laminar
                   temperature_K=300.0 + 40.0 * np.linspace(0, 1, 2001))
    base = HAN
    gas = _predict(base, base.initial_theta(), dataclasses.replace(d, v=0 * d.v))
    damp0 = _predict(base, base.initial_theta(), d) - gas
    m = HanUnitRig(effects=("temperature_viscosity",))
    th = m.initial_theta()  # laminar tube: damping ~ nu
    ratio = np.exp(-th["b_visc"] * (np.asarray(d.T) - 300.0))
    np.testing.assert_allclose(_predict(m, th, d) - gas, damp0 * ratio, rtol=1e-6, atol=1e-6)
    g = HanUnitRig(effects=("gas_temperature",))
    f = _predict(g, {**g.initial_theta(), "tau_temp": 1e-6}, d) - damp0
    np.testing.assert_allclose(f + P_ATM * g.unit.area,
                               (gas + P_ATM * g.unit.area) * np.asarray(d.T) / 300.0, rtol=1e-7)
    f = _predict(g, {**g.initial_theta(), "tau_temp": 5.0}, d) - damp0
    lag = (f + P_ATM * g.unit.area) / (gas + P_ATM * g.unit.area)
    t = np.asarray(d.t)  # first-order lag of a ramp: T_g = T - 40/2 (tau - tau e^{-t/tau})
    np.testing.assert_allclose(lag, 1 + 20.0 * (t - 5.0 * (1 - np.exp(-t / 5.0))) / 300.0,
                               rtol=1e-7)


# ---------------------------------------------------------------- gradients and jit
GRAD_CASES = [(HanUnitRig, (), {"fit_offset": True}), (HanUnitRig, ("gas_heat_transfer",), {}),
              (GasDamperRig, ("oil_compressibility", "leakage"), {}),
              (HanUnitRig, ("gas_temperature", "seal_friction", "sensor_delay"), {}),
              (QuarterCarRig, ("seal_friction",), {})]


@pytest.mark.parametrize("cls, effects, kw", GRAD_CASES)
def test_gradient_matches_central_differences(cls, effects, kw):
    m = cls(effects=effects, **kw)
    rig = cls.__name__
    d = _data(rig, temperature=rig != "QuarterCarRig")
    d = dataclasses.replace(d, **{k: getattr(d, k)[:400] for k in ("t", "x", "v", "a", "T", "F")})
    th0 = m.initial_theta()
    if "delay" in th0:
        th0["delay"] = 0.0031
    truth = {k: v * 1.05 if m.param_spec()[k].transform == "log" else v + 1e-3
             for k, v in th0.items()}

    def loss(th, meas):
        pred = m.predict(th, d)
        return jnp.sum((pred - meas) ** 2), pred

    value_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))  # one compile for all
    (_, meas), _ = value_grad(_jnp(truth), jnp.zeros_like(d.F))
    _, grad = value_grad(_jnp(th0), meas)
    for k, v in th0.items():
        h = 1e-4 * (abs(v) if v != 0 else m.param_spec()[k].scale)  # roundoff vs O(h^4)
        f = [float(value_grad(_jnp({**th0, k: v + j * h}), meas)[0][0]) for j in (-2, -1, 1, 2)]
        cd = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)
        assert np.isfinite(float(grad[k]))
        assert float(grad[k]) == pytest.approx(cd, rel=1e-5, abs=1e-9 * abs(cd) + 1e-12), k


def test_jit_equals_eager_and_vmap():
    m = HanUnitRig(effects=("seal_friction", "fluid_inertia", "end_stop", "sensor_delay"))
    d = _data("HanUnitRig")
    th = _jnp({**m.initial_theta(), "delay": 0.004})
    np.testing.assert_allclose(np.asarray(m.predict(th, d)),
                               _predict(m, {**m.initial_theta(), "delay": 0.004}, d), rtol=1e-12)
    m = GasDamperRig(effects=("gas_heat_transfer", "leakage"))
    d, th = _data("GasDamperRig"), _jnp(m.initial_theta())
    taus = jnp.array([0.2, 0.5, 2.0])
    batch = jax.jit(jax.vmap(lambda tau: m.predict({**th, "tau_gas": tau}, d)))(taus)
    np.testing.assert_allclose(np.asarray(batch[2]),
                               _predict(m, {**m.initial_theta(), "tau_gas": 2.0}, d), rtol=1e-12)


# ---------------------------------------------------------------- specs, registry, bad inputs
def test_param_specs_and_registry():
    for cls in RIGS.values():
        allowed = fx.available_effects(cls)
        specs = cls(effects=allowed).param_spec()
        assert {s.effect for s in specs.values()} == {"base", *allowed}
        for s in specs.values():
            assert s.transform in ("log", "logit", "none") and s.unit
        assert specs["delay"].transform == "logit" and specs["delay"].lower == -0.05
    assert "n" not in HanUnitRig(effects=("gas_heat_transfer",)).param_spec()
    assert fx.available_effects(QuarterCarRig) == ["seal_friction", "end_stop", "sensor_delay"]
    no_t = _data("HanUnitRig", temperature=False)
    assert "gas_temperature" not in fx.available_effects(HanUnitRig, no_t)
    assert len(fx.available_effects(HanUnitRig(), _data("HanUnitRig"))) == 12
    m = HanUnitRig(fit_offset=True).with_effect("leakage").with_effect("seal_friction")
    assert m.effects == ("seal_friction", "leakage") and m.fit_offset


def test_every_rig_satisfies_the_rig_protocol():
    """Each rig class of trackjax.identify (rig.py, drop.py) is a trackjax.protocols.Rig
    (runtime_checkable: the methods exist); a class missing one is not."""
    from trackjax.identify import rig as rig_module
    from trackjax.identify.drop import HalfCarDropRig

    classes = [getattr(rig_module, n) for n in rig_module.__all__ if n.endswith("Rig")]
    assert set(classes) == set(RIGS.values())
    for cls in [*classes, HalfCarDropRig]:
        rig = cls()
        assert isinstance(rig, Rig), cls
        assert isinstance(rig.with_effect("seal_friction"), Rig)
        assert "seal_friction" in rig.with_effect("seal_friction").effects
    d = _data("HanUnitRig")
    assert HAN.param_spec(d) == HAN.param_spec() and HAN.initial_theta(d) == HAN.initial_theta()
    HAN.check_data(d)

    class NoCheckData:  # every Rig method but check_data
        effects = ()

        def param_spec(self, data=None):
            return {}

        def initial_theta(self, data=None):
            return {}

        def predict(self, theta, data):
            return jnp.zeros(1)

        def with_effect(self, name):
            return self

    assert not isinstance(NoCheckData(), Rig)
    NoCheckData.check_data = lambda self, data: None
    assert isinstance(NoCheckData(), Rig)


def test_bad_inputs_raise_value_errors_naming_the_field(tmp_path):
    with pytest.raises(ValueError, match="'warp_drive' is not known.*seal_friction"):
        HanUnitRig(effects=("warp_drive",))
    with pytest.raises(ValueError, match="'gas_heat_transfer' is not supported by QuarterCarRig"):
        QuarterCarRig(effects=("gas_heat_transfer",))
    m = HanUnitRig(effects=("gas_temperature",))
    with pytest.raises(ValueError, match="'gas_temperature' needs temperature"):
        m.predict(_jnp(m.initial_theta()), _data("HanUnitRig", temperature=False))
    with pytest.raises(ValueError, match="theta lacks"):
        m.predict({"p0": 1.0}, _data("HanUnitRig"))
    bad = load_preset("han2017_unit")
    bad["unit"]["area"] = -4.4e-3
    with pytest.raises(ValueError, match="unit.area"):
        HanUnitRig(preset=bad)
    path = tmp_path / "bad.toml"
    path.write_text("[unit]\nv0 = 0.0\n")
    with pytest.raises(ValueError, match="unit.v0"):
        HanUnitRig(preset=str(path))
    path.write_text("[unit]\nvolume = 1.0\n")
    with pytest.raises(ValueError, match="volume"):
        HanUnitRig(preset=str(path))
    with pytest.raises(ValueError, match="a_rod"):
        GasDamperRig(a_rod=0.0)
    with pytest.raises(ValueError, match="body_mass"):
        QuarterCarRig(body_mass=-1.0)
    with pytest.raises(ValueError, match="init names unknown"):
        GasDamperRig(init={"tau_gas": 1.0})
    t, x = default_excitation("sine", duration=1.0, fs=500.0, ramp=0.2)
    with pytest.raises(ValueError, match="smooth_window"):
        rig_data(StrutRecord(t, x, 0 * x), smooth_window=10)
    with pytest.raises(ValueError, match="key"):
        simulate_rig_record(GasDamperRig(), {}, t, x, noise_std=1.0)
    with pytest.raises(ValueError, match="kind"):
        default_excitation("chirp")


# ---------------------------------------------------------------- synthetic records
def test_simulate_rig_record_round_trip_and_noise():
    m = GasDamperRig(effects=("seal_friction",))
    t, x = default_excitation("sweep", seed=3, duration=2.0, fs=500.0, amplitude=0.02,
                              ramp=0.3)
    th = {"f_coulomb": 40.0, "c_reb": 2500.0}
    rec = simulate_rig_record(m, th, t, x)
    assert rec.meta["theta"]["f_coulomb"] == 40.0 and rec.meta["effects"] == ["seal_friction"]
    np.testing.assert_allclose(_predict(m, rec.meta["theta"], rig_data(rec)), rec.force_N,
                               rtol=1e-12)
    key = jax.random.PRNGKey(0)
    noisy = simulate_rig_record(m, th, t, x, noise_std=5.0, key=key)
    again = simulate_rig_record(m, th, t, x, noise_std=5.0, key=key)
    np.testing.assert_array_equal(noisy.force_N, again.force_N)
    assert np.std(noisy.force_N - rec.force_N) == pytest.approx(5.0, rel=0.1)


def test_default_excitations_start_at_rest_and_differ_by_seed():
    for kind in ("multisine", "sweep", "sine"):
        t, x = default_excitation(kind, seed=0, duration=10.0, fs=1000.0, offset=0.08)
        assert x[0] == pytest.approx(0.08, abs=1e-15) and x[-1] == pytest.approx(0.08, abs=1e-15)
        assert np.max(np.abs(x - 0.08)) == pytest.approx(0.03, rel=1e-12)
        _, x2 = default_excitation(kind, seed=1, duration=10.0, fs=1000.0, offset=0.08)
        assert np.max(np.abs(x - x2)) > 1e-3
    t, x = default_excitation("multisine", v_max=0.1)
    assert np.max(np.abs(np.gradient(x, t))) <= 0.1 + 1e-12
    spec = np.abs(np.fft.rfft(default_excitation("multisine", duration=20.0)[1]))
    f = np.fft.rfftfreq(20001, 1e-3)
    assert np.sum(spec[(f > 0.4) & (f < 16)] ** 2) > 0.99 * np.sum(spec**2)


# ---------------------------------------------------------------- the loop's progress
def test_close_the_loop_ticks_over_candidates():
    """close_the_loop: a stage line per fit through progress(message), and
    trackjax.progress.tick over each step's candidate fits (0..n of n). Synthetic gas
    damper with a 3 ms sensor delay."""
    rig = GasDamperRig(fit_offset=False)
    t, x = default_excitation("multisine", seed=2, duration=4.0, fs=250.0, amplitude=0.02,
                              ramp=0.3)
    rec = simulate_rig_record(rig.with_effect("sensor_delay"), {"delay": 3e-3}, t, x,
                              noise_std=2.0, key=jax.random.PRNGKey(1))
    cands = ("sensor_delay", "seal_friction")
    bar = Recorder()
    res = close_the_loop(rec, rig=rig, candidates=cands, n_starts=1, max_effects=1,
                         progress=bar)
    assert res.report["effects_added"] == ["sensor_delay"]
    assert bar.ticks == [(i, 2, "step 1: candidate fits") for i in range(3)]
    assert bar.messages[0].startswith("base fit: GasDamperRig")
    assert sum(m.startswith("  candidate ") for m in bar.messages) == 2
    assert any(m.startswith("added sensor_delay: validation NRMSE") for m in bar.messages)
