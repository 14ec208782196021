"""Dynamic seed-001 HPS unit (hydraulics/strut.py HPSUnit): oil column, cavitation, thermal gas.

A unit driven by a prescribed stroke s(t) (the :class:`DrivenUnit` model below: inputs s,
s' on the half-step grid, state HPSState) is checked against hand calculations, the
incompressible limit, its energy balance and scipy's DOP853; the in-plane vehicle with
the new default units against solve_ivp, its static equilibrium by hand, the RK4
stability limit and the saved paper-mode reference (tests/data/hps_paper_reference.npz,
computed by the code before the oil column was added, commit ab29b70: ``git archive
ab29b70 trackjax | tar -x -C /tmp/old``, then the run of :func:`_paper_reference_run`
with PYTHONPATH=/tmp/old and the default preset, which was the paper's unit there, saved
with ``np.savez_compressed``: outputs by name, states as ``y_<field>``).
"""

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree
from scipy.integrate import quad, solve_ivp

from trackjax import replace, stepsize
from trackjax.hydraulics.realgas import bwr_density, bwr_pressure
from trackjax.hydraulics.strut import PAPER_AS_WRITTEN, HPSState, HPSUnit
from trackjax.protocols import Model
from trackjax.road import RoadInput, profile_spectral
from trackjax.simulate import simulate
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles.inplane import InplaneModel, inplane_inputs, inplane_preset

DATA = Path(__file__).resolve().parent / "data"

PAPER_PATHS = {f"suspension.unit.{k}": v for k, v in PAPER_AS_WRITTEN.items()}


class Drive(NamedTuple):
    s: jax.Array  # stroke [m]
    v: jax.Array  # stroke rate [m/s]


class DrivenUnit(Model):
    """One HPSUnit on a prescribed stroke (a displacement-controlled rig), trackjax model."""

    def initial_state(self, unit, inputs):
        return unit.rest_state(inputs.s[0])

    def vector_field(self, t, h, args):
        unit, u = args
        return unit.evaluate(h, u.s, u.v)[1]

    def outputs(self, unit, h, u):
        force, _, sig = unit.evaluate(h, u.s, u.v)
        return {"force": force, **sig}


RIG = DrivenUnit()
DT, N = 1e-3, 1000
TS = DT * np.arange(N + 1)


def smooth_drive(s0=0.05, amp=0.04, freq=3.0):
    """s = s0 + amp (1 - cos wt)^2 / 4 (s', s'' and s''' vanish at t = 0), and s'."""
    w = 2 * np.pi * freq

    def fn(t):
        c, sn = np.cos(w * t), np.sin(w * t)
        return s0 + amp * (1 - c) ** 2 / 4, amp * (1 - c) * w * sn / 2

    return fn


def rebound_drive(s0=0.059, amp=0.05, freq=5.0):
    """A violent rebound: s falls by amp in a half period (peak rate -amp pi f = -0.79 m/s)."""
    w = 2 * np.pi * freq

    def fn(t):
        tt = np.clip(t, 0.0, 0.5 / freq)
        s = s0 - 0.5 * amp * (1 - np.cos(w * tt))
        v = np.where(t < 0.5 / freq, -0.5 * amp * w * np.sin(w * tt), 0.0)
        return s, v

    return fn


def grid(fn, dt=DT, n=N):
    t = 0.5 * dt * np.arange(2 * n + 1)
    s, v = fn(t)
    return Drive(jnp.asarray(s), jnp.asarray(v))


@jax.jit
def _rig_run(unit, d):
    return simulate(RIG, unit, d, DT, keep_states=True)


def _state_vector(h):
    return np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree_util.tree_leaves(h)])


def _ivp(unit, fn, t_end, rtol=1e-10, atol=1e-14, extra=None, n_eval=None):
    """DOP853 of the driven unit (optionally augmented by ``extra(h, s, v) -> rates``)."""
    h0 = unit.rest_state(float(fn(0.0)[0]))
    flat0, unravel = ravel_pytree(h0)

    @jax.jit
    def f(y, s, v):
        k = flat0.size
        h = unravel(y[:k])
        rates = ravel_pytree(unit.evaluate(h, s, v)[1])[0]
        if extra is None:
            return rates
        return jnp.concatenate([rates, extra(unit, h, s, v)])

    def rhs(t, y):
        s, v = fn(t)
        return np.asarray(f(jnp.asarray(y), s, v))

    y0 = np.asarray(flat0)
    if extra is not None:
        y0 = np.concatenate([y0, np.zeros(np.shape(extra(unit, h0, 0.05, 0.0))[0])])
    ts = np.linspace(0.0, t_end, n_eval or int(round(t_end / DT)) + 1)
    sol = solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=ts)
    assert sol.success, sol.message
    return sol, unravel, flat0.size


# ------------------------------------------------------------------- hand calculations
def test_equivalent_mass_hand_calculation():
    for d, m_hand in ((6e-3, 870 * 1.2 * 4.4e-3**2 / (math.pi / 4 * 6e-3**2)),
                      (4e-3, 870 * 1.2 * 4.4e-3**2 / (math.pi / 4 * 4e-3**2))):
        u = HPSUnit(tube_diameter=d)
        assert float(u.equivalent_mass()) == pytest.approx(m_hand, rel=1e-12)
        assert float(u.inertance()) == pytest.approx(870 * 1.2 / (math.pi / 4 * d**2), rel=1e-12)
    assert float(HPSUnit().equivalent_mass()) == pytest.approx(714.8, abs=0.1)
    assert float(HPSUnit(tube_diameter=4e-3).equivalent_mass()) == pytest.approx(1608.4, abs=0.1)
    # through the lever at the static travel: i^2 m_eq ~ 200 kg > the 190 kg unsprung mass
    arm = kin.HAN2017_ARM
    i_st = float(kin.lever_ratio(arm, kin.wheel_travel(arm, arm.alpha_static)))
    assert 0.50 < i_st < 0.56
    assert 190.0 < i_st**2 * float(HPSUnit().equivalent_mass()) < 230.0


@pytest.mark.parametrize("d", [4e-3, 6e-3, 10e-3])
def test_oil_column_resonance_hand_calculation(d):
    """Piston held: I Q'' = -(beta/V_c + n p_g/V_g) int Q - R Q, R = 40 rho nu l/(d^2 A_t)."""
    u = HPSUnit(tube_diameter=d, gas_model="polytropic", cavitation=False)
    s = 0.05
    h0 = u.rest_state(s)

    def rates(y):
        r = u.evaluate(HPSState(y[0], y[1]), s, 0.0)[1]
        return jnp.stack([r.dvol, r.flow])

    lam = np.linalg.eigvals(np.asarray(jax.jacfwd(rates)(jnp.stack([h0.dvol, h0.flow]))))
    v_g = 0.85e-3 - 4.4e-3 * s + float(h0.dvol - u.dvol_ref())
    p_g = 6.8e6 * (0.85e-3 / v_g) ** 1.3
    a_t = math.pi / 4 * d**2
    inert = 870 * 1.2 / a_t
    k = 1e9 / 7.5e-4 + 1.3 * p_g / v_g
    r = 40 * 870 * 1e-5 * 1.2 / (d**2 * a_t)
    ref = np.roots([1.0, r / inert, k / inert])
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(ref), rtol=1e-7)
    f_hz = math.sqrt(k / inert) / (2 * math.pi)
    assert 20.0 < f_hz < 55.0  # 25 Hz (4 mm) .. 50 Hz (10 mm); 30 Hz at 6 mm
    if d == 6e-3:
        assert f_hz == pytest.approx(30.5, abs=0.1)


def test_everything_off_is_the_paper_law():
    """evaluate() with PAPER_AS_WRITTEN equals the stateless force(s, v) (eq. 9)."""
    u = dataclasses.replace(HPSUnit(), **PAPER_AS_WRITTEN)
    s = jnp.linspace(0.0, 0.16, 17)[:, None] + jnp.zeros((1, 9))
    v = jnp.linspace(-1.0, 1.0, 9)[None, :] + jnp.zeros((17, 1))
    f_new, rates, sig = u.evaluate(HPSState(), s, v)
    assert rates == HPSState()
    np.testing.assert_allclose(f_new, u.force(s, v), rtol=1e-12, atol=1e-9)
    # the paper's cylinder pressure is negative absolute beyond ~0.46 m/s of rebound
    p_c = np.asarray(sig["cylinder_pressure"])
    assert p_c[5, 0] < 0.0 < p_c[5, 4]
    floored = dataclasses.replace(u, cavitation=True)
    assert float(jnp.min(floored.evaluate(HPSState(), s, v)[2]["cylinder_pressure"])) >= 1e4
    np.testing.assert_allclose(floored.force(s, v), floored.evaluate(HPSState(), s, v)[0],
                               rtol=1e-12, atol=1e-9)


# ------------------------------------------------------------------- limits and balances
def test_incompressible_limit_approaches_mass_coupled_model():
    """beta -> inf: F -> force(s, s') + m_eq s'' (the slug rigidly coupled).

    The error falls with beta but not exactly as 1/beta: besides the quasi-static compliance
    term (dV - dV_ref ~ dp V_c/beta shifts the gas volume, ~3e-4 of the force range at
    1e11 Pa) the lightly damped slug mode (zeta ~ 0.02 and falling with beta) rings at
    omega_oil ~ sqrt(beta); measured 4.6e-3, 1.9e-3, 2.6e-4 at beta = 1e10, 1e11, 1e12."""
    fn = smooth_drive(amp=0.03, freq=2.0)
    t = np.linspace(0.0, 0.5, 501)
    w = 2 * np.pi * 2.0
    acc = 0.03 * w**2 * (np.sin(w * t) ** 2 + (1 - np.cos(w * t)) * np.cos(w * t)) / 2
    errs = []
    for beta in (1e10, 1e11, 1e12):
        u = HPSUnit(oil_bulk_modulus=beta, gas_model="polytropic", cavitation=False)
        sol, unravel, _ = _ivp(u, fn, 0.5, rtol=1e-11, atol=1e-16, n_eval=501)
        s, v = fn(t)
        force = np.array([float(u.evaluate(unravel(y), s[k], v[k])[0])
                          for k, y in enumerate(sol.y.T)])
        ref = np.asarray(u.force(s, v)) + float(u.equivalent_mass()) * acc
        errs.append(np.max(np.abs(force - ref)) / np.ptp(ref))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 5e-4, errs
    assert errs[0] / errs[2] > 10, errs
    # and the slug mass is not negligible: without it the error is ~ m_eq s'' / F range
    u = HPSUnit(gas_model="polytropic", cavitation=False)
    s, v = fn(t)
    miss = float(u.equivalent_mass()) * np.max(np.abs(acc)) / np.ptp(np.asarray(u.force(s, v)))
    assert miss > 20 * errs[-1]


def _energy_terms(unit, h, s, v):
    """(E_gas, E_oil (linear part), kinetic) of one unit state; class doc "Energy"."""
    a = unit.area
    x = a * s - (h.dvol - unit.dvol_ref())
    v_g = unit.v0 - x
    p_g = unit.gas_state_pressure(v_g, h.temp)
    expo = unit.n if unit.gas_model == "polytropic" else unit.gas_gamma
    e_gas = p_g * v_g / (expo - 1.0) + unit.p_atm * v_g
    kin_e = 0.5 * unit.inertance() * h.flow**2
    return e_gas, kin_e


def _power_terms(unit, h, s, v):
    """Rates integrated along: input power (F - F_f - F_stop) s', tube loss, heat out."""
    force, _, sig = unit.evaluate(h, s, v)
    other = unit.friction_force(v) + unit.stop_force(s, v)
    work = (force - other) * v
    loss = unit.tube_dp(h.flow) * h.flow
    if unit.gas_model == "thermal":  # m c_v = p0 V0 / (T0 (gamma - 1)), ideal gas
        mcv = unit.p0 * unit.v0 / (unit.charge_temperature * (unit.gas_gamma - 1.0))
        heat = mcv * (h.temp - unit.wall_temperature) / unit.gas_time_constant
    else:
        heat = jnp.zeros_like(work)
    return jnp.stack([work, loss, heat])


@pytest.mark.parametrize("case", ["polytropic", "thermal", "cavitating"])
def test_energy_balance_on_a_forced_stroke(case):
    """int F s' dt = d(E_gas + E_oil + I Q^2/2) + int dp Q dt + int heat dt (+ friction)."""
    if case == "cavitating":
        unit, fn, t_end = HPSUnit(gas_model="polytropic"), rebound_drive(), 0.3
    else:
        unit, fn, t_end = HPSUnit(gas_model=case, cavitation=False), smooth_drive(), 0.6
    sol, unravel, k = _ivp(unit, fn, t_end, rtol=1e-12, atol=1e-18, extra=_power_terms,
                           n_eval=7)
    y0, y1 = sol.y[:, 0], sol.y[:, -1]
    h0, h1 = unravel(y0[:k]), unravel(y1[:k])
    (s0, v0), (s1, v1) = fn(0.0), fn(t_end)
    g0, k0 = _energy_terms(unit, h0, s0, v0)
    g1, k1 = _energy_terms(unit, h1, s1, v1)

    def oil_power(dv):  # p_c - p_atm as a function of dV alone (floored when cavitation)
        p_lin = unit.p_atm + unit.oil_bulk_modulus * dv / unit.cylinder_oil_volume
        p_c = unit.cavitation_floor(p_lin) if unit.cavitation else p_lin
        return float(p_c - unit.p_atm)

    e_oil = quad(oil_power, float(h0.dvol), float(h1.dvol), epsabs=0, epsrel=1e-12,
                 limit=200)[0]
    work, loss, heat = y1[k:]
    stored = float(g1 - g0) + e_oil + float(k1 - k0)
    scale = np.max(np.abs(sol.y[k, :])) + abs(loss) + abs(heat)
    assert loss > 0.0 and scale > 100.0  # the tube dissipates, and there is work to balance
    assert abs(work - stored - loss - heat) < 1e-8 * scale, (work, stored, loss, heat)
    if case == "cavitating":  # the cavity really opened
        sig = unit.evaluate(unravel(sol.y[:k, 2]), *fn(sol.t[2]))[2]
        assert float(sig["cavity_volume"]) > 1e-6


def test_violent_rebound_floors_the_cylinder_pressure():
    """Rebound at up to 1.6 m/s: p_c stays at p_cav (within the width), F ~ (p_cav - p_atm)
    A_s + friction (-0.40 kN - 0.28 kN); the paper's law goes to -70 MPa absolute."""
    fn = rebound_drive(amp=0.1, freq=5.0, s0=0.12)
    unit = HPSUnit()
    o = _rig_run(unit, grid(fn)).out
    p_c = np.asarray(o["cylinder_pressure"])
    cav = np.asarray(o["cavity_volume"]) > 1e-7
    assert cav.sum() > 20
    w, p_cav = float(unit.cavitation_width), float(unit.cavitation_pressure)
    assert np.all(p_c >= p_cav) and np.all(p_c[cav] < p_cav + 3 * w)
    s, v = fn(TS)
    f_limit = (p_cav - float(unit.p_atm)) * 4.4e-3 + np.asarray(unit.friction_force(v))
    np.testing.assert_allclose(np.asarray(o["force"])[cav], f_limit[cav], atol=3 * w * 4.4e-3)
    assert np.all(np.asarray(o["force"]) >= f_limit - 1e-3)  # (1e-5 N: the rebound stop)
    paper = dataclasses.replace(unit, **PAPER_AS_WRITTEN)
    assert float(jnp.min(paper.evaluate(HPSState(), s, v)[2]["cylinder_pressure"])) < -5e6
    # the cavity is the oil missing behind the piston: it closes again after the stroke
    assert float(o["cavity_volume"][-1]) < 1e-9 < float(np.max(o["cavity_volume"]))


# ------------------------------------------------------------------- integrator agreement
@pytest.mark.parametrize("gas_model, oil_column", [("polytropic", True), ("thermal", True),
                                                   ("thermal_real", True), ("thermal", False)])
def test_driven_unit_agrees_with_solve_ivp(gas_model, oil_column):
    unit = HPSUnit(gas_model=gas_model, oil_column=oil_column)
    fn = smooth_drive(amp=0.04, freq=3.0)
    ours = _rig_run(unit, grid(fn))
    sol, _, _ = _ivp(unit, fn, N * DT)
    y = np.stack([_state_vector(jax.tree_util.tree_map(lambda a, k=k: a[k], ours.ys))
                  for k in range(N + 1)])
    err = np.max(np.abs(y - sol.y.T), axis=0) / np.ptp(sol.y, axis=1)
    assert np.max(err) < 3e-5, err  # RK4 at 1 ms: measured ~1e-5 of each state's range


def test_thermal_real_close_to_ideal_at_these_pressures():
    """BWR N2 at 6-25 MPa, 260-380 K: Z = 0.99-1.07, so the forces differ by < 8 % of
    their range (measured 5.7 %, at the peak compression)."""
    fn = smooth_drive(amp=0.04, freq=3.0)
    f_id = np.asarray(_rig_run(HPSUnit(gas_model="thermal"), grid(fn)).out["force"])
    f_re = np.asarray(_rig_run(HPSUnit(gas_model="thermal_real"), grid(fn)).out["force"])
    assert np.max(np.abs(f_re - f_id)) < 0.08 * np.ptp(f_id)
    u = HPSUnit(gas_model="thermal_real")
    assert float(u.gas_mass()) == pytest.approx(0.85e-3 * float(bwr_density(6.8e6, 293.15)))
    h = u.rest_state(0.05)
    v_g = 0.85e-3 - 4.4e-3 * 0.05 + float(h.dvol - u.dvol_ref())
    assert float(u.evaluate(h, 0.05, 0.0)[2]["gas_pressure"]) == pytest.approx(
        float(bwr_pressure(u.gas_mass() / v_g, 293.15)), rel=1e-12)


# ------------------------------------------------------------------- gradients, vmap, f32
def _functional(unit, d):
    o = simulate(RIG, unit, d, DT, outputs=("force", "cylinder_pressure")).out
    return jnp.sqrt(jnp.mean(o["force"] ** 2)) + 1e-3 * jnp.mean(o["cylinder_pressure"])


@pytest.mark.parametrize("field, x0", [("tube_diameter", 6e-3), ("p0", 6.8e6),
                                       ("oil_bulk_modulus", 1e9)])
def test_grad_matches_central_differences(field, x0):
    d = grid(rebound_drive(amp=0.06, freq=4.0, s0=0.08))
    base = HPSUnit()

    def f(x):
        return _functional(dataclasses.replace(base, **{field: x}), d)

    g = float(jax.jit(jax.grad(f))(jnp.asarray(x0)))
    fj = jax.jit(f)
    h = 1e-6 * x0  # truncation ~ h^2: 2.6e-5 at 1e-5 x0 for d, 2.6e-7 at 1e-6 x0
    fd = (float(fj(jnp.asarray(x0 + h))) - float(fj(jnp.asarray(x0 - h)))) / (2 * h)
    assert np.isfinite(g) and abs(g) > 0
    assert g == pytest.approx(fd, rel=1e-5)


def test_vmap_and_jit_consistency():
    d = grid(smooth_drive())
    diam = jnp.asarray([4e-3, 6e-3, 9e-3])
    f = lambda x: _functional(HPSUnit(tube_diameter=x), d)
    batched = np.asarray(jax.jit(jax.vmap(f))(diam))
    looped = np.asarray([float(jax.jit(f)(x)) for x in diam])
    np.testing.assert_allclose(batched, looped, rtol=1e-12)
    assert len(set(np.round(batched, 6))) == 3
    rest = lambda p0: HPSUnit(p0=p0).rest_state(jnp.asarray([0.03, 0.06]))
    np.testing.assert_allclose(jax.jit(rest)(7e6).dvol, rest(7e6).dvol, rtol=1e-14)


def test_float32_stays_finite_and_close():
    fn = rebound_drive(amp=0.08, freq=5.0, s0=0.1)  # through the cavitation floor
    d = grid(fn)
    unit = HPSUnit()
    f64 = simulate(RIG, unit, d, DT, outputs=("force", "cylinder_pressure"), check_dt=False).out
    f32 = simulate(RIG, unit, d, DT, outputs=("force", "cylinder_pressure"), dtype=jnp.float32,
                   check_dt=False).out
    assert f32["force"].dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(f32["force"])))
    scale = float(np.ptp(np.asarray(f64["force"])))
    assert np.max(np.abs(np.asarray(f32["force"], float) - np.asarray(f64["force"]))) < 1e-3 * scale


def test_validation_names_field_and_range():
    for kw, match in (({"oil_bulk_modulus": 0.0}, "unit.oil_bulk_modulus"),
                      ({"cylinder_oil_volume": -1e-4}, "unit.cylinder_oil_volume"),
                      ({"cavitation_pressure": 2e5}, "unit.cavitation_pressure.*allowed range"),
                      ({"cavitation_width": 0.0}, "unit.cavitation_width"),
                      ({"gas_time_constant": 0.0}, "unit.gas_time_constant"),
                      ({"wall_temperature": 100.0}, "unit.wall_temperature.*200, 500"),
                      ({"gas_gamma": 2.0}, "unit.gas_gamma"),
                      ({"gas_model": "van_der_waals"}, "unit.gas_model.*polytropic, thermal"),
                      ({"oil_column": 1}, "unit.oil_column")):
        with pytest.raises(ValueError, match=match):
            HPSUnit(**kw)  # validated on construction
    with pytest.raises(ValueError, match="unit.oil_bulk_modulus"):
        inplane_preset("han2017_vehicle", overrides={"suspension.unit.oil_bulk_modulus": -1.0})


# ------------------------------------------------------------------- the in-plane vehicle
MODEL = InplaneModel()
VEH_DT, VEH_N = 1e-3, 300


def reference_road(stations, speed=47 / 3.6, dt=1e-3, n=600):
    """Three sines on each wheel's delayed path (0.6 s at 47 km/h) and their rates: the
    road of the saved paper-mode reference (numpy only, so road.py does not enter)."""
    t = 0.5 * dt * np.arange(2 * n + 1)[:, None] - (stations[0] - stations)[None] / speed
    q = qd = 0.0
    for a, f, ph in ((0.03, 1.1, 0.4), (0.012, 6.3, 1.3), (0.005, 13.0, 2.1)):
        q = q + a * np.sin(2 * np.pi * f * t + ph)
        qd = qd + a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + ph)
    return RoadInput(jnp.asarray(q), jnp.asarray(qd))


def _paper_reference_run(params):
    """The saved reference's run: RK4 at 1 ms on reference_road, every 20th step kept."""
    u = reference_road(np.asarray(params.stations))
    return jax.jit(lambda p, u: simulate(MODEL, p, u, 1e-3, save_every=20, keep_states=True,
                   outputs=("stroke", "wheel_force_dyn", "gap", "span_jump", "hull_acc",
                            "tension")))(params, u)


def test_paper_switch_reproduces_the_saved_pre_change_run():
    ref = np.load(DATA / "hps_paper_reference.npz")
    sol = _paper_reference_run(inplane_preset("han2017_vehicle", overrides=PAPER_PATHS))
    assert sol.ys.oil_dvol is None and sol.ys.gas_temp is None  # nothing computed for them
    assert np.ptp(ref["wheel_force_dyn"]) > 4e4 and np.max(ref["gap"]) > 1e-4  # not trivial
    for key in ref.files:
        got = np.asarray(getattr(sol.ys, key[2:]) if key.startswith("y_") else sol.out[key])
        np.testing.assert_allclose(got, ref[key], rtol=1e-12, atol=1e-12 * np.max(
            np.abs(ref[key])), err_msg=key)


@pytest.fixture(scope="module")
def vehicle():
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64),
                                  inplane_preset("han2017_vehicle"))


def _veh_inputs(p, speed=8.0):
    """Two smooth sines on each wheel's delayed path (as tests/test_inplane.py) and rates."""
    x = np.asarray(p.stations)
    tau = (x[0] - x) / speed

    def q_of(t):
        s = np.asarray(t)[..., None] - tau
        w1, w2 = 2 * np.pi * 1.1, 2 * np.pi * 6.3
        q = 0.03 * np.sin(w1 * s + 0.4) + 0.012 * np.sin(w2 * s + 0.4)
        qd = 0.03 * w1 * np.cos(w1 * s + 0.4) + 0.012 * w2 * np.cos(w2 * s + 0.4)
        return q, qd

    return q_of


@jax.jit
def _veh_run(p, u):
    return simulate(MODEL, p, u, VEH_DT, keep_states=True), MODEL.prepare(p)


def test_vehicle_static_equilibrium_by_hand(vehicle):
    p = vehicle
    prep = jax.jit(MODEL.prepare)(p)
    st = prep.static
    unit, arm = p.suspension.unit, p.suspension.arm
    weight = float((p.sprung_mass + p.sides * p.n_wheels * p.unsprung_mass) * p.gravity)
    assert p.sides * float(jnp.sum(st.wheel_load)) == pytest.approx(weight, rel=1e-12)
    s = np.asarray(st.stroke)
    dv = np.asarray(st.unit_state.dvol)
    # rest: Q = 0, T = T_w, isothermal gas from the charge; dV = (p - p_atm) V_c / beta
    v_g = 0.85e-3 - 4.4e-3 * s + dv - (6.8e6 - 101325.0) * 7.5e-4 / 1e9
    p_g = 6.8e6 * 0.85e-3 / v_g
    np.testing.assert_allclose(101325.0 + 1e9 * dv / 7.5e-4, p_g, rtol=1e-12)
    i = np.asarray(kin.lever_ratio(arm, st.travel))
    f_fric = np.asarray(unit.friction_force(0.0))
    np.testing.assert_allclose(i * ((p_g - 101325.0) * 4.4e-3 + f_fric), st.suspension_force,
                               rtol=1e-9)
    assert np.all(np.asarray(st.unit_state.flow) == 0.0)
    assert np.all(np.asarray(st.unit_state.temp) == 293.15)
    assert np.all((s > 0.05) & (s < 0.065))  # isothermal rest: ~12 mm below the paper's 0.047


def test_vehicle_agrees_with_solve_ivp(vehicle):
    """RK4 at 1 ms against DOP853 (rtol 1e-9) on 0.3 s of a smooth road, default units."""
    p = vehicle
    q_of = _veh_inputs(p)
    q, qd = q_of(0.5 * VEH_DT * np.arange(2 * VEH_N + 1))
    sol, prep = _veh_run(p, RoadInput(jnp.asarray(q), jnp.asarray(qd)))
    assert sol.ys.oil_dvol.shape == (VEH_N + 1, 6) and sol.ys.gas_temp.shape == (VEH_N + 1, 6)
    y0 = jax.tree_util.tree_map(lambda a: a[0], sol.ys)
    flat0, unravel = ravel_pytree(y0)
    vf = jax.jit(lambda v, qq, qqd: ravel_pytree(MODEL.vector_field(
        0.0, unravel(v), (prep, RoadInput(qq, qqd))))[0])

    def rhs(t, v):
        qq, qqd = q_of(t)
        return np.asarray(vf(jnp.asarray(v), jnp.asarray(qq), jnp.asarray(qqd)))

    ts = VEH_DT * np.arange(VEH_N + 1)
    ref = solve_ivp(rhs, (0.0, ts[-1]), np.asarray(flat0), method="DOP853", rtol=1e-9,
                    atol=1e-14, t_eval=ts)
    assert ref.success
    ours = np.stack([np.asarray(ravel_pytree(jax.tree_util.tree_map(lambda a, k=k: a[k],
                                                                    sol.ys))[0])
                     for k in range(VEH_N + 1)])
    span = np.ptp(ref.y, axis=1)
    keep = span > 1e-12
    err = np.max(np.abs(ours - ref.y.T), axis=0)[keep] / span[keep]
    assert np.max(err) < 1e-3, err  # as the paper-mode vehicle (tests/test_inplane.py)
    assert float(np.max(np.abs(sol.ys.tube_flow))) > 1e-4  # the oil really moves


def test_per_station_units(vehicle):
    """HPSUnit fields as (6,) arrays, one unit per station (what design studies put in
    p0 and d): elementwise validation naming the bad value, the scalar unit's vehicle when
    all entries are equal (broadcasting, 1e-12), and per-station sensitivities of the
    static pitch whose sum is the uniform one (central differences)."""
    six = lambda v: jnp.full(6, v, dtype=jnp.float64)
    paths = {"suspension.unit.p0": six(6.8e6), "suspension.unit.tube_diameter": six(6e-3)}
    pv = replace(vehicle, paths)
    assert pv.suspension.unit.p0.shape == (6,)
    with pytest.raises(ValueError, match=r"unit.p0 = .*50000.* must exceed p_atm"):
        replace(pv, {"suspension.unit.p0[3]": 5e4})
    with pytest.raises(ValueError, match=r"unit.tube_diameter = .*0\. .*allowed range: > 0"):
        replace(pv, {"suspension.unit.tube_diameter[2]": 0.0})
    with pytest.raises(ValueError, match=r"unit.stroke_max = .*0\.3.*gas volume"):
        replace(pv, {"suspension.unit.stroke_max": six(0.17).at[5].set(0.3)})
    q_of = _veh_inputs(vehicle)
    q, qd = q_of(0.5 * VEH_DT * np.arange(2 * VEH_N + 1))
    u = RoadInput(jnp.asarray(q), jnp.asarray(qd))
    (sol, prep), (sol_v, prep_v) = _veh_run(vehicle, u), _veh_run(pv, u)
    for a, b in zip(jax.tree_util.tree_leaves(prep.static),
                    jax.tree_util.tree_leaves(prep_v.static), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)
    for key in ("stroke", "wheel_force_dyn", "gas_pressure", "hull_acc"):
        a, b = np.asarray(sol.out[key]), np.asarray(sol_v.out[key])
        assert np.max(np.abs(a - b)) <= 1e-10 * np.ptp(a), key

    def pitch(p0):
        st = MODEL.prepare(replace(pv, {"suspension.unit.p0": p0})).static
        return st.theta, st.theta

    jac_pitch = jax.jit(jax.jacfwd(pitch, has_aux=True))
    jac, theta = jac_pitch(six(6.8e6))
    assert float(theta) == pytest.approx(float(prep.static.theta), rel=1e-12)
    assert jac[0] > 0 > jac[-1]  # a stiffer front unit lifts the nose, a stiffer rear drops it
    h = 1e-6
    fd = (float(jac_pitch(six(6.8e6 * (1 + h)))[1])
          - float(jac_pitch(six(6.8e6 * (1 - h)))[1])) / (2 * h * 6.8e6)
    assert float(jnp.sum(jac)) == pytest.approx(fd, rel=1e-6)


def test_vehicle_float32_finite_and_close(vehicle):
    p = vehicle
    z = profile_spectral(jax.random.PRNGKey(2), "E", 30.0, 0.03)
    u = inplane_inputs(p, z, 0.03, 40 / 3.6, VEH_DT, VEH_N)
    run = jax.jit(lambda p, u, dt: simulate(MODEL, p, u, VEH_DT, dtype=dt,
                                            outputs=("wheel_force_dyn", "cylinder_pressure")),
                  static_argnums=2)
    o64, o32 = run(p, u, jnp.float64).out, run(p, u, jnp.float32).out
    for k in o64:
        a, b = np.asarray(o64[k]), np.asarray(o32[k], float)
        assert np.all(np.isfinite(b)), k
        assert np.max(np.abs(a - b)) < 2e-3 * np.ptp(a), k


def test_vehicle_rk4_limit_well_above_the_default_step():
    """Linearised modes at rest (d = 4 mm, the fastest tube flow) and of a unit in turbulent
    flow at dp = 50 MPa: the 1 ms step (seed001 Config.dt, optimize/studies) is far inside."""
    p = inplane_preset("han2017_vehicle", overrides={"suspension.unit.tube_diameter": 4e-3})
    z = jnp.zeros((3, 6))
    rep = stepsize.step_report(MODEL, p, RoadInput(z, z))
    assert rep["dt_stable"] > 4e-3
    for d in (4e-3, 6e-3, 10e-3):
        u = HPSUnit(tube_diameter=d)
        h = u.rest_state(0.06)
        q = 1e-3  # find Q with dp_tube(Q) = 50 MPa
        for _ in range(60):
            q *= (5e7 / float(u.tube_dp(q))) ** 0.5
        y = jnp.stack([h.dvol, jnp.asarray(q), h.temp])

        def rates(y, u=u):
            r = u.evaluate(HPSState(y[0], y[1], y[2]), 0.06, 0.0)[1]
            return jnp.stack([r.dvol, r.flow, r.temp])

        lam = np.linalg.eigvals(np.asarray(jax.jacfwd(rates)(y)))
        assert stepsize.max_stable_dt(lam) > 3e-3, (d, lam)
