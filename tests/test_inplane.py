"""The in-plane vehicle (trackjax/vehicles/inplane.py): physics checks. (The trailing arm
and the track model have their own files, tests/test_kinematics.py and test_track.py.)

Compile time dominates this file, so every simulation of one vehicle structure goes
through one jitted function with one input length (N_STEPS): flat-road, symmetric,
solve_ivp and finite-difference runs share a compilation.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import spence

from trackjax import replace
from trackjax.hydraulics.strut import PAPER_AS_WRITTEN
from trackjax.metrics import rms
from trackjax.road import RoadInput, profile_spectral
from trackjax.simulate import simulate
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles import track as trk
from trackjax.vehicles.inplane import (
    INPLANE_PRESETS,
    InplaneModel,
    InplaneState,
    LinearSpringDamper,
    inplane_inputs,
    inplane_preset,
)

MODEL = InplaneModel()
DT = 1e-3
N_STEPS = 800
T_GRID = 0.5 * DT * np.arange(2 * N_STEPS + 1)
_run_and_prepare = jax.jit(lambda p, u: (simulate(MODEL, p, u, DT, keep_states=True),
                                          MODEL.prepare(p)))

PAPER_PATHS = {f"suspension.unit.{k}": v for k, v in PAPER_AS_WRITTEN.items()}


def _run(p, u):
    return _run_and_prepare(p, u)[0]


def f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


def strong(p):
    """Float leaves as strongly typed float64 arrays, so that replaced values (numpy
    scalars, tracers) hit the same jit cache entry."""
    return jax.tree_util.tree_map(f64, p)


def _inputs(q, qd):
    return RoadInput(jnp.asarray(q), jnp.asarray(qd))


def flat(p):
    z = np.zeros((2 * N_STEPS + 1, p.n_wheels))
    return _inputs(z, z)


AMPS, FREQS = (0.02, 0.006), (1.1, 4.3)


def smooth_q(t, tau):
    """Sum of sines delayed by tau per wheel, and its exact rate."""
    s = np.asarray(t)[..., None] - tau
    w = [(a, 2 * np.pi * f) for a, f in zip(AMPS, FREQS, strict=True)]
    q = sum(a * np.sin(om * s + 0.4) for a, om in w)
    qd = sum(a * om * np.cos(om * s + 0.4) for a, om in w)
    return q, qd


def delays(p, speed=5.0):
    x = np.asarray(p.stations)
    return (x[0] - x) / speed


def bump(p, height=0.05, length=1.0, speed=8.0, x0=0.3):
    """Raised-cosine bump on each wheel's delayed path (C1)."""
    s = speed * T_GRID[:, None] - (np.asarray(p.stations)[0] - np.asarray(p.stations))[None] - x0
    on = (s > 0) & (s < length)
    q = np.where(on, 0.5 * height * (1 - np.cos(2 * np.pi * s / length)), 0.0)
    qd = np.where(on, 0.5 * height * np.sin(2 * np.pi * s / length) * 2 * np.pi * speed / length, 0)
    return _inputs(q, qd)


@pytest.fixture(scope="module")
def hps():
    """The seed-001 vehicle with the paper's stateless unit (these checks are written for
    it: polytropic hand calculation, 18-value state); tests/test_hps_dynamics.py checks the
    default units (oil column, cavitation floor, thermal gas)."""
    return strong(inplane_preset("han2017_vehicle", overrides=PAPER_PATHS))


@pytest.fixture(scope="module")
def halfcar():
    return strong(inplane_preset("halfcar_rig"))


# ------------------------------------------------------------------- static equilibrium
def test_halfcar_static_hand_calculation(halfcar):
    p = halfcar
    sol = _run(p, flat(p))
    w_body = float(p.sprung_mass * p.gravity / 2)  # CG centred: each spring carries half
    f_spring = w_body / float(p.suspension.stiffness)
    f_tyre = (w_body + float(p.unsprung_mass * p.gravity)) / float(p.contact.pad_stiffness)
    np.testing.assert_allclose(sol.out["travel"][0], f_spring, rtol=1e-10)
    np.testing.assert_allclose(sol.out["wheel_force"][0], w_body + 56.1 * 9.81, rtol=1e-12)
    np.testing.assert_allclose(sol.ys.w[0], -f_tyre, rtol=1e-8)  # softplus: e^-36 off
    assert float(sol.ys.z[0]) == pytest.approx(-(f_tyre + f_spring), rel=1e-8)
    assert abs(float(sol.ys.theta[0])) < 1e-14
    assert float(jnp.max(jnp.abs(sol.ys.z - sol.ys.z[0]))) < 1e-12  # starts at rest


def test_hps_vehicle_static_equilibrium(hps):
    p = hps
    sol = _run(p, flat(p))
    out = sol.out
    weight = float((p.sprung_mass + p.sides * p.n_wheels * p.unsprung_mass) * p.gravity)
    loads = np.asarray(out["wheel_force"][0])
    assert p.sides * loads.sum() == pytest.approx(weight, rel=1e-12)
    x = np.asarray(p.stations)
    moment = np.sum(x * p.sides * (loads - float(p.unsprung_mass * p.gravity)))  # about CG
    assert abs(moment) < 1e-9 * weight
    assert float(out["tension"][0]) == pytest.approx(12.4e3, rel=1e-12)
    s_st = np.asarray(out["stroke"][0])
    assert np.all((s_st > 0.04) & (s_st < 0.055))  # near s(alpha_j) = 0.0498 of Table 2
    # hand check of one unit: i(f) (p(s) - p_atm) A_s = suspension force
    unit, arm = p.suspension.unit, p.suspension.arm
    f0 = np.asarray(out["travel"][0])
    p_gas = float(unit.p0) * (float(unit.v0) / (float(unit.v0) - float(unit.area) * s_st)) ** 1.3
    np.testing.assert_allclose(np.asarray(kin.lever_ratio(arm, f0)) * (p_gas - float(unit.p_atm))
                               * float(unit.area), out["suspension_force"][0], rtol=1e-6)
    for key in ("z", "pitch", "span_jump", "tension_dyn"):
        assert float(jnp.max(jnp.abs(out[key] - out[key][0]))) < 1e-9, key
    assert float(jnp.max(jnp.abs(out["wheel_force_dyn"]))) < 1e-5


# ------------------------------------------------------------------- energy
def _lossless(hps):
    p = dataclasses.replace(hps, suspension=LinearSpringDamper(f64(9.0e4), f64(0.0)))
    return replace(p, {
        "contact.pad_damping": f64(0.0),
        "track.tensioner_damping": f64(0.0),
    })


def _energy(p, y, l_st):
    n = p.sides
    f = y.w - y.z[:, None] - np.asarray(p.stations)[None] * y.theta[:, None]
    ke = 0.5 * (p.sprung_mass * y.vz**2 + p.pitch_inertia * y.vtheta**2
                + n * p.unsprung_mass * jnp.sum(y.vw**2, axis=1))
    grav = p.gravity * (p.sprung_mass * y.z + n * p.unsprung_mass * jnp.sum(y.w, axis=1))
    spring = 0.5 * n * p.suspension.stiffness * jnp.sum(f**2, axis=1)
    eps, k = p.contact.contact_width, p.contact.pad_stiffness
    delta = np.asarray(-y.w) / eps  # flat road
    pad = n * k * eps**2 * np.sum(-spence(1.0 + np.exp(delta)), axis=1)  # -Li2(-e^x)
    d_l = jax.vmap(lambda ff: trk.loop_length(p.track, p.stations, ff))(f) - l_st
    track = n * (trk.static_tension(p.track) * d_l + 0.5 * p.track.tensioner_stiffness * d_l**2)
    return np.asarray(ke + grav + spring + track) + pad, float(ke[0])


def test_lossless_configuration_conserves_energy(hps):
    """Linear springs, no dampers, no track damping: kinetic + potential is constant.

    Only the hull is kicked: RK4 damps the 20 Hz wheel/pad mode by (omega dt)^6/72 of
    its energy per step (2e-8 at 1 ms), which would dominate a kick of the wheels.
    """
    p = _lossless(hps)

    @jax.jit
    def run(p, u):
        y0 = MODEL.initial_state(p, u)._replace(vz=f64(0.08), vtheta=f64(0.05))
        return simulate(MODEL, p, u, DT, y0=y0, keep_states=True), MODEL.prepare(p)

    sol, prep = run(p, flat(p))
    e, ke0 = _energy(p, sol.ys, float(prep.static.loop_length))
    assert float(np.max(np.abs(sol.out["tension_dyn"]))) > 50.0  # the track really works
    assert float(np.min(sol.out["wheel_force"])) > 1e3  # never near lift-off (smoothing)
    assert np.max(np.abs(e - e[0])) < 1e-7 * ke0


# ------------------------------------------------------------------- symmetry
def test_symmetric_vehicle_uniform_input_has_no_pitch(hps, halfcar):
    q, qd = smooth_q(T_GRID, np.zeros(2))
    sol = _run(halfcar, _inputs(q, qd))
    assert float(jnp.max(jnp.abs(sol.out["pitch"]))) < 1e-13
    assert float(jnp.std(sol.out["z"])) > 1e-3
    sym = replace(hps, {
        "track.rear_span_dx": f64(0.75),
        "track.rear_span_dy": f64(0.35),
    })
    q, qd = smooth_q(T_GRID, np.zeros(6))
    sol = _run(sym, _inputs(q, qd))
    assert float(jnp.max(jnp.abs(sol.out["pitch"]))) < 1e-11
    assert float(jnp.std(sol.out["z"])) > 1e-3


# ------------------------------------------------------------------- solve_ivp
def _flatten(y):
    return np.concatenate([np.ravel(a) for a in jax.tree_util.tree_leaves(y)])


def _check_against_solve_ivp(p, t_end, rtol):
    tau = delays(p)
    q, qd = smooth_q(T_GRID, tau)
    sol, prep = _run_and_prepare(p, _inputs(q, qd))
    y0 = jax.tree_util.tree_map(lambda a: a[0], sol.ys)
    n_w = p.n_wheels
    sizes = [1, 1, 1, 1, n_w, n_w, 1, 1]

    idx = np.cumsum([0] + sizes)

    def unflat(v):
        return InplaneState(*[v[a] if s == 1 else v[a:b] for a, b, s in
                              zip(idx[:-1], idx[1:], sizes, strict=True)])

    vf = jax.jit(lambda t, v, qq, qqd: jnp.concatenate([jnp.ravel(a) for a in jax.tree_util.
                 tree_leaves(MODEL.vector_field(t, unflat(v), (prep, RoadInput(qq, qqd))))]))

    def rhs(t, v):
        qq, qqd = smooth_q(t, tau)
        return np.asarray(vf(t, jnp.asarray(v), jnp.asarray(qq), jnp.asarray(qqd)))

    n_cmp = int(round(t_end / DT))
    ts = DT * np.arange(n_cmp + 1)
    ref = solve_ivp(rhs, (0.0, t_end), _flatten(y0), method="DOP853", rtol=1e-9,
                    atol=1e-11, t_eval=ts)
    assert ref.success
    ours = np.stack([_flatten(jax.tree_util.tree_map(lambda a, k=k: a[k], sol.ys))
                     for k in range(n_cmp + 1)])
    span = np.max(np.abs(ref.y.T - ref.y[:, :1].T), axis=0)
    keep = span > 1e-9  # the jumping span is absent in the half car
    err = np.max(np.abs(ours - ref.y.T), axis=0)[keep] / span[keep]
    assert np.max(err) < rtol, err
    assert float(np.max(np.abs(sol.out["wheel_force_dyn"]))) > 10.0


def test_halfcar_agrees_with_solve_ivp(halfcar):
    _check_against_solve_ivp(halfcar, 0.8, 2e-5)


def test_hps_vehicle_agrees_with_solve_ivp(hps):
    # RK4 at 1 ms: the wheel/pad mode (~20 Hz) and the smooth friction stick (c/m ~600
    # 1/s) limit it to ~2e-4 of each state's range (measured); DOP853 at rtol 1e-9.
    _check_against_solve_ivp(hps, 0.4, 1e-3)


# ------------------------------------------------------------------- gradients
SAFETY_OUTPUTS = ("gap", "wheel_force_dyn", "stroke_dyn")


def _safety(out):
    per_wheel = jax.vmap(rms, in_axes=1)
    return jnp.stack([jnp.mean(per_wheel(out["gap"])),
                      jnp.mean(per_wheel(out["wheel_force_dyn"])),
                      jnp.mean(per_wheel(out["stroke_dyn"]))])


def test_grad_of_safety_metrics_matches_finite_differences(hps):
    """D_rms, F_rms, S_rms (means over wheels) w.r.t. p0, tube diameter, p_T."""
    u = bump(hps, height=0.05)
    theta0 = np.array([6.8e6, 6.0e-3, 6.2e6])

    def with_theta(th):
        return replace(hps, {
            "suspension.unit.p0": f64(th[0]),
            "suspension.unit.tube_diameter": f64(th[1]),
            "track.tension_pressure": f64(th[2]),
        })

    def metrics(th):
        return _safety(simulate(MODEL, with_theta(th), u, DT, outputs=SAFETY_OUTPUTS).out)

    jac = np.asarray(jax.jit(jax.jacrev(metrics))(jnp.asarray(theta0)))  # reverse, as grad
    fd = np.zeros((3, 3))
    for k in range(3):
        h = 1e-6 * theta0[k]
        e = np.zeros(3)
        e[k] = h
        up = _safety(_run(with_theta(theta0 + e), u).out)
        dn = _safety(_run(with_theta(theta0 - e), u).out)
        fd[:, k] = (np.asarray(up) - np.asarray(dn)) / (2 * h)
    assert float(jnp.max(_run(hps, u).out["gap"])) > 1e-3  # the bump lifts wheels off
    np.testing.assert_allclose(jac, fd, rtol=1e-5)


# ------------------------------------------------------------------- vmap
def test_vmap_over_road_seeds_equals_loop(halfcar):
    p = halfcar
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    dx = 0.05

    def inputs(key):
        return inplane_inputs(p, profile_spectral(key, "D", 60.0, dx, n_min=0.05), dx, 10.0, DT,
                              N_STEPS)

    batched = np.asarray(jax.jit(jax.vmap(lambda k: _safety(simulate(MODEL, p, inputs(k),
                                                                      DT).out)))(keys))
    looped = np.stack([np.asarray(_safety(_run(p, inputs(k)).out)) for k in keys])
    np.testing.assert_allclose(batched, looped, rtol=1e-10)
    assert np.all(batched[:, 2] > 1e-4)
    assert len({round(float(v), 12) for v in batched[:, 2]}) == 3  # the seeds differ


# ------------------------------------------------------------------- contracts
def test_suspensions_satisfy_the_protocol(hps, halfcar):
    """Every suspension the model takes is a trackjax.protocols.Suspension; the members
    the model asks for (has_state, signals, linearisation_travels) need no type probing."""
    from trackjax.protocols import Suspension
    from trackjax.vehicles.inplane import InplanePrepared
    from trackjax.vehicles.suspension import RotaryArm, TorsionBar

    bar = TorsionBar(6360.0, RotaryArm(0.3, -0.7, 0.35))
    for sus in (hps.suspension, halfcar.suspension, bar):
        assert isinstance(sus, Suspension)
    for sus in (halfcar.suspension, bar):
        assert not sus.has_state and sus.linearisation_travels() == {}
        assert sus.signals(f64(0.01), f64(0.0)) == {}
    assert MODEL.linearisation_states(InplanePrepared(halfcar, None), None) == {}
    # HPS: the travels put the (stateless) unit 2 stop widths past each stop
    sus = hps.suspension
    assert not sus.has_state and set(sus.signals(f64(0.1), f64(0.0))) == {
        "cylinder_pressure", "gas_pressure", "tube_flow"}
    travels = sus.linearisation_travels()
    w = float(sus.unit.stop_width)
    assert float(sus.stroke(travels["bump stop"])) == pytest.approx(
        float(sus.unit.stroke_max) + 2 * w, abs=1e-8)
    assert float(sus.stroke(travels["rebound stop"])) == pytest.approx(-2 * w, abs=1e-8)


# ------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"stations": jnp.asarray([1.0, 1.5, -1.0, -1.5, -2.0, -2.5])}, "stations out of order"),
        ({"suspension.arm.alpha_rebound": 0.6, "suspension.arm.alpha_bump": -0.5},
         "arm angles inverted"),
        ({"suspension.unit.stroke_max": -0.01}, "unit.stroke_max"),
        ({"suspension.unit.stroke_max": 0.25}, "unit.stroke_max"),
        ({"suspension.unit.p0": 0.0}, "unit.p0"),
        ({"track.tension_pressure": -1.0}, "track.tension_pressure"),
        ({"track.tensioner_area": 0.0}, "track.tensioner_area"),
        ({"contact.pad_stiffness": 0.0}, "contact.pad_stiffness"),
        ({"no_such_field": 1.0}, "InplaneParams has no field 'no_such_field'; allowed: sprung"),
        ({"suspension.unit.p0[0]": 1.0}, "the field is a scalar"),
    ],
)
def test_bad_inputs_are_rejected(overrides, match):
    with pytest.raises(ValueError, match=match):
        inplane_preset("han2017_vehicle", overrides=overrides)


def test_unknown_preset_and_track_switch():
    with pytest.raises(ValueError, match="allowed: " + ", ".join(INPLANE_PRESETS)):
        inplane_preset("tiger_tank")
    with pytest.raises(ValueError, match="no \\[track\\] table"):
        inplane_preset("halfcar_rig", track=True)
    assert inplane_preset("han2017_vehicle", track=False).track is None
    assert inplane_preset("solomon2011_vehicle").n_wheels == 7


# ------------------------------------------------------------------- compile-time structure
def _max_rel(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    pairs = zip(la, lb, strict=True)
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))
                     / (np.max(np.abs(np.asarray(y))) + 1e-300)) for x, y in pairs)


@pytest.mark.parametrize("unit", ["paper", "default"])
def test_prepare_and_start_equals_prepare_then_initial_state(hps, unit):
    """The one-scan static solves (level, then the road at t = 0) give prepare's and
    initial_state's results, for the paper unit and the default unit with hydraulic states."""
    p = hps if unit == "paper" else strong(inplane_preset("han2017_vehicle"))
    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, p.n_wheels)) * 0.02
    u = _inputs(q, np.zeros_like(q))
    prep, y0 = jax.jit(MODEL.prepare_and_start)(p, u)
    assert _max_rel(prep.static, jax.jit(MODEL.prepare)(p).static) < 1e-12
    y_ref = jax.jit(MODEL.initial_state)(p, u)
    assert _max_rel(y0, y_ref) < 1e-12
    level_w = jax.jit(MODEL.prepare)(p).static.w
    assert float(jnp.max(jnp.abs(y0.w - level_w))) > 1e-3  # the road moved the wheels


def test_stage_loop_equals_unrolled_rk4_values_and_gradient(hps):
    """simulate's RK4 with the stages in a scan (the tracked vehicle's default) equals the
    written-out stages: outputs, final state and a gradient."""
    q, qd = smooth_q(T_GRID[:401], delays(hps))
    u = _inputs(q, qd)

    def run(p, loop):
        return simulate(MODEL, p, u, DT, outputs=SAFETY_OUTPUTS, stage_loop=loop)

    a, b = jax.jit(lambda p: run(p, True))(hps), jax.jit(lambda p: run(p, False))(hps)
    assert _max_rel(a.out, b.out) < 1e-10 and _max_rel(a.y_final, b.y_final) < 1e-10

    def j(p0, loop):
        p = replace(hps, {"suspension.unit.p0": p0})
        return jnp.mean(run(p, loop).out["gap"] ** 2)

    g = [float(jax.jit(jax.grad(lambda x, lp=lp: j(x, lp)))(f64(6.8e6))) for lp in (True, False)]
    assert g[0] != 0.0 and abs(g[0] - g[1]) <= 1e-9 * abs(g[1])
