"""Quarter car (seed 003 eqs. 15-16) and the integrator: physics checks (DESIGN.md item 9)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests._helpers import SineRoad, sine_road, sine_road_fn
from trackjax.hydraulics import gas
from trackjax.metrics import dlc
from trackjax.simulate import simulate
from trackjax.vehicles.quarter_car import QuarterCar, QuarterCarState, quarter_car_preset

MODEL = QuarterCar()


def flat(n_steps):
    z = jnp.zeros(2 * n_steps + 1)
    return SineRoad(z, z)


def test_static_equilibrium_hand_calculation():
    p = quarter_car_preset(strut="consistent")
    s = p.strut
    # hand: (p - p_atm) A2 = m_b g  ->  V = V0 (p0/p)^(1/n),  s = (V0 - V)/A2
    p_static = gas.P_ATM + p.body_mass * p.gravity / s.a2
    v_static = s.v0 * (s.p0 / p_static) ** (1 / s.n)
    s_hand = (s.v0 - v_static) / s.a2
    _, s_st, _ = MODEL.prepare(p)
    assert float(s_st) == pytest.approx(s_hand, rel=1e-10)
    # the body starts at rest and stays there on a level road
    sol = simulate(MODEL, p, flat(2000), 1e-3)
    assert float(jnp.max(jnp.abs(sol.out["z_b"]))) < 1e-9
    assert float(jnp.max(jnp.abs(sol.out["tire_force_dyn"]))) < 1e-5
    assert float(sol.out["tire_force"][0]) == pytest.approx(1145.0 * 9.81, rel=1e-12)


def _lossless(strut_kind="consistent"):
    p = quarter_car_preset(strut=strut_kind)
    st = dataclasses.replace(p.strut, a13=1e3, a12=1e3, stop_damping=0.0)
    return dataclasses.replace(p, strut=st, tire_damping=0.0)


def _energy(p, s_st, y):
    s = p.strut
    stroke = s_st + y.z_a - y.z_b
    u_gas = gas.gas_energy(stroke, s.p0, s.v0, s.n, s.a2, s.p_atm)
    f_st = (p.body_mass + p.axle_mass) * p.gravity
    ke = 0.5 * p.body_mass * y.v_b**2 + 0.5 * p.axle_mass * y.v_a**2
    u_tire = -f_st * y.z_a + 0.5 * p.tire_stiffness * y.z_a**2
    u_grav = p.gravity * (p.body_mass * y.z_b + p.axle_mass * y.z_a)
    return ke + u_gas + u_tire + u_grav


def test_lossless_model_conserves_energy():
    p = _lossless()
    _, s_st, _ = MODEL.prepare(p)
    y0 = QuarterCarState(jnp.asarray(0.01), jnp.asarray(0.3), jnp.asarray(-0.005), jnp.asarray(0.0))
    swings = []
    for dt, n in ((1e-3, 3000), (5e-4, 6000)):
        sol = simulate(MODEL, p, flat(n), dt, y0=y0, keep_states=True)
        e = _energy(p, s_st, sol.ys)
        swings.append(float(jnp.max(e) - jnp.min(e)))
    ke0 = 0.5 * p.body_mass * 0.3**2
    # RK4 truncation only: small, and shrinking like dt^4 (axle mode: omega*dt = 0.07)
    assert swings[0] < 1e-4 * ke0
    assert 10.0 < swings[0] / swings[1] < 40.0  # >= 2^3.3: high order, not a modelling leak
    assert float(jnp.std(sol.out["z_b"])) > 1e-3  # it really oscillated


@pytest.mark.filterwarnings("ignore::trackjax.stepsize.StepSizeWarning")
def test_rk4_order_of_convergence():
    p = quarter_car_preset(strut="consistent3")
    T = 1.0

    def final(dt):
        n = int(round(T / dt))
        return float(simulate(MODEL, p, sine_road(dt, n), dt).out["z_b"][-1])

    ref = final(1e-4)
    errs = [abs(final(dt) - ref) for dt in (4e-3, 2e-3, 1e-3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), orders
    # and Heun is second order on the same problem
    def final_h(dt):
        n = int(round(T / dt))
        return float(simulate(MODEL, p, sine_road(dt, n), dt, method="heun").out["z_b"][-1])
    e2 = [abs(final_h(dt) - ref) for dt in (2e-3, 1e-3)]
    assert 1.7 < np.log2(e2[0] / e2[1]) < 2.3


@pytest.mark.parametrize("kind,lift_off,tol", [("consistent3", False, 1e-6),
                                               ("model2", False, 1e-6),
                                               ("consistent3", True, 5e-6),
                                               ("model2", True, 5e-6)])
def test_agrees_with_solve_ivp_dop853(kind, lift_off, tol):
    # the 6.3 Hz input excites wheel hop: with the unilateral tyre the wheel leaves the
    # road, and the 100 N smoothing of the lift-off corner costs RK4 a few 1e-6 there
    p = quarter_car_preset(strut=kind, tire_lift_off=lift_off)
    prep = MODEL.prepare(p)
    road = sine_road_fn(amps=(0.03, 0.01), freqs=(1.7, 6.3))
    T, dt = 2.0, 5e-4
    n = int(round(T / dt))

    @jax.jit
    def f(y, q, qd):
        d = MODEL.vector_field(0.0, QuarterCarState(*y), (prep, SineRoad(q, qd)))
        return jnp.stack(d)

    def rhs(t, y):
        q, qd = road(t)
        return np.asarray(f(jnp.asarray(y), q, qd))

    q0, _ = road(0.0)
    ref = solve_ivp(rhs, (0, T), [q0, 0.0, q0, 0.0], method="DOP853", rtol=1e-11, atol=1e-13,
                    t_eval=np.linspace(0, T, 41))
    sol = simulate(MODEL, p, sine_road(dt, n, amps=(0.03, 0.01), freqs=(1.7, 6.3)), dt,
                   keep_states=True)
    zb = np.asarray(sol.ys.z_b)[:: n // 40]
    za = np.asarray(sol.ys.z_a)[:: n // 40]
    # RK4 at dt = 0.5 ms against DOP853 at rtol 1e-11: agreement to tol of the amplitude
    assert np.max(np.abs(zb - ref.y[0])) < tol * np.max(np.abs(ref.y[0]))
    assert np.max(np.abs(za - ref.y[2])) < tol * np.max(np.abs(ref.y[2]))
    if lift_off and kind == "consistent3":  # this case really leaves the road
        assert float(jnp.min(sol.out["tire_force"])) < 0.01 * float(p.static_load())


def _dlc_fn(kind, field, n_steps=3000, dt=1e-3):
    road = sine_road(dt, n_steps, amps=(0.02, 0.006), freqs=(1.1, 9.0))
    base = quarter_car_preset(strut=kind)

    def f(value):
        st = dataclasses.replace(base.strut, **{field: value})
        out = simulate(MODEL, dataclasses.replace(base, strut=st), road, dt,
                       outputs=("tire_force",)).out
        return dlc(out["tire_force"], base.static_load())

    return jax.jit(f), float(getattr(base.strut, field))


@pytest.mark.parametrize("kind,field", [("model1", "p0"), ("model1", "a13"),
                                        ("consistent3", "p0"), ("consistent3", "a13"),
                                        ("model2", "a12")])
def test_grad_dlc_matches_central_differences(kind, field):
    f, x0 = _dlc_fn(kind, field)
    g = float(jax.grad(f)(x0))
    # h = 1e-5 x0: on this road model1 strikes its rebound stop (0.5 mm corner), where a
    # 1e-4 step's truncation error is 2e-5 (it falls as h^2: 2e-6 at 3e-5, 2e-7 at 1e-5)
    h = 1e-5 * x0
    fd = (float(f(x0 + h)) - float(f(x0 - h))) / (2 * h)
    assert np.isfinite(g) and g != 0.0
    assert g == pytest.approx(fd, rel=1e-5, abs=1e-12 * abs(fd) + 1e-30)


def test_grad_through_checkpointed_scan_equals_plain():
    dt, n = 1e-3, 2500
    road = sine_road(dt, n)
    base = quarter_car_preset(strut="consistent3")

    def f(p0, chunk):
        st = dataclasses.replace(base.strut, p0=p0)
        out = simulate(MODEL, dataclasses.replace(base, strut=st), road, dt,
                       outputs=("tire_force_dyn",), checkpoint_chunk=chunk).out
        return jnp.mean(out["tire_force_dyn"] ** 2)

    g_plain = jax.grad(f)(1.5e6, None)
    g_ckpt = jax.grad(f)(1.5e6, 50)
    assert float(g_ckpt) == pytest.approx(float(g_plain), rel=1e-12)


@pytest.mark.parametrize("save_every,chunk", [(1, None), (5, None), (1, 50), (5, 50)])
def test_running_statistics_equal_stored_signal(save_every, chunk):
    """simulate(running=...) accumulates at every step, whatever save_every/checkpointing."""
    dt, n, k0 = 1e-3, 1000, 200
    p = quarter_car_preset(strut="model1")
    road = sine_road(dt, n)
    full = simulate(MODEL, p, road, dt, outputs=("tire_force", "body_acc")).out
    sol = simulate(MODEL, p, road, dt, outputs=("body_acc",), save_every=save_every,
                   checkpoint_chunk=chunk, running=("tire_force", "body_acc"), running_from=k0)
    np.testing.assert_allclose(sol.out["body_acc"], full["body_acc"][::save_every], rtol=1e-12,
                               atol=1e-9)
    for name in ("tire_force", "body_acc"):
        x = np.asarray(full[name][k0:])
        st = sol.stats[name]
        assert float(st["count"]) == n + 1 - k0
        assert float(st["mean"]) == pytest.approx(x.mean(), rel=1e-11, abs=1e-9)
        assert float(st["var"]) == pytest.approx(x.var(), rel=1e-9)
        assert float(st["mean_square"]) == pytest.approx(np.mean(x * x), rel=1e-11)
        assert float(st["min"]) == x.min() and float(st["max"]) == x.max()
    # DLC (seed 003 eq. 18: RMS of F - F_static over F_static) from the statistics
    fs, st = float(p.static_load()), sol.stats["tire_force"]
    dlc_running = np.sqrt(float(st["var"]) + (float(st["mean"]) - fs) ** 2) / fs
    assert dlc_running == pytest.approx(float(dlc(full["tire_force"][k0:], fs)), rel=1e-9)


def test_running_statistics_gradient_and_float32():
    """Gradient through the Welford carry equals that of the stored signal; float32 keeps
    the variance of a force with a large mean (the reason for Welford's update)."""
    dt, n, k0 = 1e-3, 800, 100
    base = quarter_car_preset(strut="model1")
    road = sine_road(dt, n)

    def var_run(p0, **kw):
        p = dataclasses.replace(base, strut=dataclasses.replace(base.strut, p0=p0))
        return simulate(MODEL, p, road, dt, outputs=(), running=("tire_force",),
                        running_from=k0, **kw).stats["tire_force"]["var"]

    def var_stored(p0):
        p = dataclasses.replace(base, strut=dataclasses.replace(base.strut, p0=p0))
        return jnp.var(simulate(MODEL, p, road, dt, outputs=("tire_force",)).out["tire_force"][k0:])

    p0 = base.strut.p0
    g_run = float(jax.grad(var_run)(p0, checkpoint_chunk=40))
    g_ref = float(jax.grad(var_stored)(p0))
    assert np.isfinite(g_run) and g_run != 0.0
    assert g_run == pytest.approx(g_ref, rel=1e-8)
    v64 = float(var_run(p0))
    v32 = float(var_run(jnp.float32(p0), dtype=jnp.float32))
    assert v32 == pytest.approx(v64, rel=1e-3)


def test_jit_vmap_invariance_and_no_retrace():
    dt, n = 1e-3, 1000
    base = quarter_car_preset(strut="consistent3")
    traces = []

    def run(p0, amp):
        traces.append(1)
        st = dataclasses.replace(base.strut, p0=p0)
        road = SineRoad(amp * sine_road(dt, n).q, amp * sine_road(dt, n).qdot)
        return simulate(MODEL, dataclasses.replace(base, strut=st), road, dt).out["body_acc"]

    p0s = jnp.array([1.3e6, 1.5e6, 1.9e6])
    amps = jnp.array([0.5, 1.0, 2.0])
    eager = [run(a, b) for a, b in zip(p0s, amps, strict=True)]
    jitted = jax.jit(run)
    for i in range(3):
        np.testing.assert_allclose(jitted(p0s[i], amps[i]), eager[i], rtol=1e-12, atol=1e-12)
    batched = jax.jit(jax.vmap(run))(p0s, amps)
    for i in range(3):
        np.testing.assert_allclose(batched[i], eager[i], rtol=1e-11, atol=1e-11)
    # no recompilation on a second call with new values of the same shapes
    traces.clear()
    jitted(p0s[0] * 1.1, amps[0] * 0.7)
    jitted(p0s[1] * 0.9, amps[1] * 1.3)
    assert len(traces) == 0


@pytest.mark.parametrize("amps", [(0.01, 0.004), (0.05, 0.02)])
def test_float32_run_close_to_float64(amps):
    # the second road drives model1 onto both stops (+-79 mm > 75 mm) and the wheel off
    # the road (minimum tyre force ~1e-67 N): the smoothed corners in float32
    dt, n = 1e-3, 2000
    p = quarter_car_preset(strut="model1")
    road = sine_road(dt, n, amps=amps, freqs=(1.7, 6.3) if amps[0] > 0.02 else (1.3, 7.1))
    o64 = simulate(MODEL, p, road, dt, outputs=("tire_force_dyn",), dtype=jnp.float64).out
    o32 = simulate(MODEL, p, road, dt, outputs=("tire_force_dyn",), dtype=jnp.float32).out
    assert o32["tire_force_dyn"].dtype == jnp.float32
    np.testing.assert_allclose(o32["tire_force_dyn"], o64["tire_force_dyn"], atol=1e-2 * float(
        jnp.max(jnp.abs(o64["tire_force_dyn"]))))


def test_simulate_rejects_bad_arguments():
    p = quarter_car_preset()
    with pytest.raises(ValueError, match="dt"):
        simulate(MODEL, p, flat(10), 0.0)
    with pytest.raises(ValueError, match="dt"):
        simulate(MODEL, p, flat(10), -1e-3)
    with pytest.raises(ValueError, match="checkpoint_chunk"):
        simulate(MODEL, p, flat(10), 1e-3, checkpoint_chunk=3)
    with pytest.raises(ValueError, match="half-step grid"):
        simulate(MODEL, p, SineRoad(jnp.zeros(10), jnp.zeros(10)), 1e-3)
    with pytest.raises(ValueError, match="method"):
        simulate(MODEL, p, flat(10), 1e-3, method="rk45")
    with pytest.raises(ValueError, match="unknown outputs"):
        simulate(MODEL, p, flat(10), 1e-3, outputs=("nope",))
    with pytest.raises(ValueError, match="unknown running outputs"):
        simulate(MODEL, p, flat(10), 1e-3, running=("nope",))
    with pytest.raises(ValueError, match="running_from"):
        simulate(MODEL, p, flat(10), 1e-3, running=("tire_force",), running_from=11)


@pytest.mark.parametrize("field,value", [("body_mass", 0.0), ("axle_mass", -1.0),
                                         ("tire_stiffness", 0.0), ("p0", -1e5),
                                         ("v0", 0.0), ("a12", -1e-4), ("n", 1.7)])
def test_quarter_car_rejects_bad_parameters(field, value):
    with pytest.raises(ValueError, match=field):
        quarter_car_preset(strut="model2", **{field: value})


@pytest.mark.parametrize("kind", ["model1", "consistent"])
def test_linearisation_states_press_the_strut_onto_its_stops(kind):
    """The states trackjax.stepsize linearises at: the strut's linearisation_strokes(),
    body at rest, axle moved; none for a strut without stops."""
    p = quarter_car_preset(strut=kind)
    prep = MODEL.prepare(p)
    y0 = QuarterCarState(*(jnp.zeros(()) for _ in range(4)))
    states = MODEL.linearisation_states(prep, y0)
    ends = p.strut.linearisation_strokes()
    assert set(states) == {"bump stop", "rebound stop"} == set(ends)
    for label, y in states.items():
        assert float(prep[1] + y.z_a - y.z_b) == pytest.approx(float(ends[label]), abs=1e-15)
    free = quarter_car_preset(strut="model1", end_stops=False)
    assert MODEL.linearisation_states(MODEL.prepare(free), y0) == {}


def test_unknown_preset_and_strut():
    with pytest.raises(ValueError, match="preset"):
        quarter_car_preset(name="no_such_truck")
    with pytest.raises(ValueError, match="strut"):
        quarter_car_preset(strut="model3")


def test_unilateral_tyre_leaves_the_road_and_is_differentiable():
    """The 6.3 Hz input drives wheel hop: the unilateral tyre force stays >= 0 and reaches
    ~0 (the wheel is off the road), where seed 003's linear tyre pulls; the DLC gradient
    through the lift-off corners agrees with central differences."""
    dt, n = 5e-4, 4000
    road = sine_road(dt, n, amps=(0.03, 0.01), freqs=(1.7, 6.3))
    uni = quarter_car_preset(strut="consistent3")
    lin = quarter_car_preset(strut="consistent3", tire_lift_off=False)
    f_uni = simulate(MODEL, uni, road, dt, outputs=("tire_force",)).out["tire_force"]
    f_lin = simulate(MODEL, lin, road, dt, outputs=("tire_force",)).out["tire_force"]
    load = float(uni.static_load())
    assert float(jnp.min(f_lin)) < -0.05 * load  # the linear tyre pulls the wheel down
    assert 0.0 <= float(jnp.min(f_uni)) < 0.01 * load  # the unilateral one only lets go
    off = float(jnp.mean(f_uni < 0.01 * load))
    assert 0.001 < off < 0.5

    def j(p0):
        p = dataclasses.replace(uni, strut=dataclasses.replace(uni.strut, p0=p0))
        return dlc(simulate(MODEL, p, road, dt, outputs=("tire_force",)).out["tire_force"],
                   uni.static_load())

    j = jax.jit(j)
    x0 = float(uni.strut.p0)
    g = float(jax.grad(j)(x0))
    h = 1e-5 * x0
    fd = (float(j(x0 + h)) - float(j(x0 - h))) / (2 * h)
    assert np.isfinite(g) and g == pytest.approx(fd, rel=1e-4)
