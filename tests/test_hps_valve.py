"""The seed-001 unit's optional series valve (HPSUnit.valve, trackjax/hydraulics/strut.py):
None changes nothing, a vanishing valve is the plain unit, a valve dissipates, per-station
laws and their parameter paths, and the gradient w.r.t. one station's slope on a short
tracked run against central differences.

One tracked structure (per-station unit with a 2-segment valve, one 0.5 s class-E road)
is compiled once for the forward runs and once for the gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from optimize.design import Design, Variable
from trackjax import get_path, leaf_paths, replace
from trackjax.hydraulics import restriction
from trackjax.hydraulics.strut import PAPER_AS_WRITTEN, HPSUnit, unit_stations, with_valve
from trackjax.hydraulics.valve import KnotLaw
from trackjax.metrics import rms
from trackjax.road import profile_spectral
from trackjax.simulate import simulate
from trackjax.vehicles.inplane import InplaneModel, inplane_inputs, inplane_preset

MODEL = InplaneModel()
DT, N_STEPS = 1e-3, 500
# flows of the seed-001 vehicle on class E at 35-47 km/h: RMS ~1.3e-3, peak ~4.6e-3 m^3/s;
# the tube's secant dp/Q at the RMS flow ~3.5e9 Pa s/m^3 (report H3)
Q_KNOT, Q_TOP, C_VALVE = 1.2e-3, 4.6e-3, 2.0e9
PER_STATION = {"suspension.unit.tube_diameter": jnp.full(6, 6.0e-3),
               "suspension.unit.p0": jnp.linspace(6.6e6, 7.0e6, 6)}


def _f64(p):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.float64), p)


def _vehicle(valve=True, c=C_VALVE, segments=2):
    p = inplane_preset("han2017_vehicle", overrides=PER_STATION)
    if valve:
        p = replace(p, {"suspension.unit": with_valve(p.suspension.unit, segments, Q_KNOT,
                                                      Q_TOP, c)})
    return _f64(p)


@pytest.fixture(scope="module")
def road():
    p = _vehicle(valve=False)
    dx, v = 0.03, 35.0 / 3.6
    z = profile_spectral(jax.random.PRNGKey(11), "E", 40.0, dx, n_min=0.05)
    return inplane_inputs(p, z, dx, v, DT, N_STEPS)


OUTS = ("wheel_force_dyn", "stroke_dyn", "gap", "tube_flow", "hull_acc")


def _metric(out):
    """A smooth scalar of a run: mean over wheels of the RMS dynamic wheel force [N]."""
    return jnp.mean(jax.vmap(rms, in_axes=1)(out["wheel_force_dyn"]))


@pytest.fixture(scope="module")
def run(road):
    return jax.jit(lambda p: simulate(MODEL, p, road, DT, outputs=OUTS).out)


# ------------------------------------------------------------------ valve None
def test_no_valve_is_the_plain_unit():
    """valve = None: no leaf, no op: tube_dp is restriction.tube_dp, same program."""
    p = inplane_preset("han2017_vehicle")
    u = p.suspension.unit
    assert u.valve is None
    assert not [k for k in leaf_paths(p) if "valve" in k]
    q = jnp.linspace(-5e-3, 5e-3, 101)

    def plain(q):
        return restriction.tube_dp(q, u.tube_diameter, u.tube_length, u.rho, u.nu, u.re_crit,
                                   u.re_width)

    assert np.array_equal(np.asarray(u.tube_dp(q)), np.asarray(plain(q)))
    assert str(jax.make_jaxpr(u.tube_dp)(q)) == str(jax.make_jaxpr(plain)(q))
    # the stateless force is eq. 9 exactly (paper form: gas + tube + friction + stops)
    up = HPSUnit(**PAPER_AS_WRITTEN)
    s, v = jnp.asarray(0.05), jnp.linspace(-0.8, 0.8, 17)
    ref = (up.gas_force(s) + plain(up.area * v) * up.area + up.friction_force(v)
           + up.stop_force(s, v))
    assert np.array_equal(np.asarray(up.force(s, v)), np.asarray(ref))


def test_tiny_valve_is_no_valve(run):
    plain = run(_vehicle(valve=False))
    # 1e-9 of the tube's own resistance: the runs agree to ~1e-9 (and they do differ)
    tiny = run(_vehicle(c=3.5))
    for k in OUTS:
        a, b = np.asarray(plain[k]), np.asarray(tiny[k])
        assert np.all(np.isfinite(b))
        assert np.max(np.abs(a - b)) <= 1e-7 * np.max(np.abs(a)) + 1e-15, k
    full = run(_vehicle())
    assert np.max(np.abs(np.asarray(full["stroke_dyn"]) - np.asarray(plain["stroke_dyn"]))) > \
        1e-3 * np.max(np.abs(np.asarray(plain["stroke_dyn"])))


# ------------------------------------------------------------------ physics
@pytest.mark.parametrize("paper", [False, True])
def test_valve_adds_dissipation(paper):
    u0 = HPSUnit(**(PAPER_AS_WRITTEN if paper else {}))
    u1 = with_valve(u0, 3, 5e-4, 3e-3, C_VALVE)
    assert u1.valve.c_comp.shape == (3,)
    v = jnp.array([-0.9, -0.3, -0.05, -0.01, 0.01, 0.05, 0.3, 0.9])  # stroke rate [m/s]
    f0, f1 = np.asarray(u0.damping_force(v)), np.asarray(u1.damping_force(v))
    assert np.all(np.sign(f1) == np.sign(f0)) and np.all(np.abs(f1) > np.abs(f0))
    # the valve's own share is the KnotLaw at Q = A_s s'
    np.testing.assert_allclose(f1 - f0, np.asarray(u1.valve(u1.area * v)) * u1.area, rtol=1e-10)
    # dissipated power dp Q grows; at rest nothing changes
    q = u0.area * v
    assert np.all(np.asarray(u1.tube_dp(q) * q) > np.asarray(u0.tube_dp(q) * q))
    assert abs(float(u1.tube_dp(0.0))) < 1e-6
    s = jnp.full(v.shape, 0.05)
    if paper:  # stateless force: larger in compression, smaller in rebound
        d = np.asarray(u1.force(s, v) - u0.force(s, v))
        assert np.all(d[v > 0] > 0) and np.all(d[v < 0] < 0)
    else:  # oil column: at the same flow the valve decelerates the slug (Q' smaller)
        h = u0.rest_state(s)
        h = h._replace(flow=q)
        r0, r1 = u0.evaluate(h, s, v)[1].flow, u1.evaluate(h, s, v)[1].flow
        d = np.asarray(r1 - r0)
        assert np.all(d[v > 0] < 0) and np.all(d[v < 0] > 0)
        np.testing.assert_allclose(d, -np.asarray(u1.valve(q)) / float(u1.inertance()),
                                   rtol=1e-8)


# ------------------------------------------------------------------ per station, paths
def test_per_station_valve_and_paths():
    p = _vehicle()
    u = p.suspension.unit
    assert unit_stations(u) == 6 and u.valve.c_comp.shape == (6, 2)
    assert u.valve.knots == (Q_KNOT,)
    paths = leaf_paths(p)
    assert "suspension.unit.valve.c_comp" in paths and "suspension.unit.valve.c_reb" in paths
    d = Design([Variable("c", "suspension.unit.valve.c_comp[2][1]", 1e8, 1e10, C_VALVE, "log"),
                Variable("r", "suspension.unit.valve.c_reb[5][0]", 1e8, 1e10, C_VALVE, "log"),
                Variable("d2", "suspension.unit.tube_diameter[2]", 3e-3, 16e-3, 6e-3)])
    d.validate().check(p)
    q = d.apply(p, jnp.array([3e9, 4e9, 5e-3])).suspension.unit
    c = np.full((6, 2), C_VALVE)
    c[2, 1] = 3e9
    np.testing.assert_array_equal(np.asarray(q.valve.c_comp), c)
    assert float(q.valve.c_reb[5, 0]) == 4e9 and float(q.tube_diameter[2]) == 5e-3
    # per-station law = the loop over stations
    flow = jnp.linspace(-3e-3, 3e-3, 6)
    dp = np.asarray(q.tube_dp(flow))
    for i in range(6):
        ui = HPSUnit(tube_diameter=float(q.tube_diameter[i]),
                     valve=KnotLaw(c_comp=q.valve.c_comp[i], c_reb=q.valve.c_reb[i],
                                   knots=q.valve.knots, width=q.valve.width,
                                   v_ref=q.valve.v_ref))
        assert dp[i] == pytest.approx(float(ui.tube_dp(flow[i])), rel=1e-13)
    # a path into a unit without a valve names the leaves
    with pytest.raises(ValueError, match="not an array leaf"):
        d.check(_vehicle(valve=False))
    # scalar units: one law, (k,); stations forces (N, k)
    assert with_valve(HPSUnit(), 4, 1e-4, 4e-3, 1e9).valve.c_comp.shape == (4,)
    assert with_valve(HPSUnit(), 4, 1e-4, 4e-3, 1e9, stations=6).valve.c_reb.shape == (6, 4)
    w = with_valve(HPSUnit(), 3, 1e-4, 4e-3, [1e9, 2e9, 3e9], c_reb=5e9)
    np.testing.assert_array_equal(np.asarray(w.valve.c_comp), [1e9, 2e9, 3e9])
    np.testing.assert_array_equal(np.asarray(w.valve.c_reb), [5e9] * 3)


@pytest.mark.parametrize("make,match", [
    (lambda: with_valve(HPSUnit(), 3, 1e-4, 4e-3, [1e9, 2e9]), "c_init"),
    (lambda: with_valve(HPSUnit(), 3, 4e-3, 1e-4, 1e9), "knot range"),
    (lambda: with_valve(HPSUnit(), 0, 1e-4, 4e-3, 1e9), "segments"),
    (lambda: with_valve(HPSUnit(), 2, 1e-4, 4e-3, -1e9), "valve.c_comp"),
    (lambda: with_valve(HPSUnit(p0=jnp.full(6, 6.8e6)), 2, 1e-4, 4e-3, 1e9, stations=4),
     "unit.valve.c_comp"),
    (lambda: HPSUnit(valve=1.0e9), "unit.valve"),
    (lambda: with_valve(HPSUnit(p0=jnp.full(6, 6.8e6), v0=jnp.full(5, 0.85e-3)), 2, 1e-4, 4e-3,
                        1e9), "different lengths"),
])
def test_bad_valves_are_rejected(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# ------------------------------------------------------------------ gradient
def test_grad_wrt_one_station_slope_matches_central_differences(road, run):
    """d(mean RMS wheel force)/d(c_comp of station 2, segment 0) by reverse mode (the
    gradient w.r.t. every station's slopes, one program) against central differences."""
    base = _vehicle()
    c0 = base.suspension.unit.valve.c_comp

    def f(c):
        return _metric(simulate(MODEL, replace(base, {"suspension.unit.valve.c_comp": c}),
                                road, DT, outputs=("wheel_force_dyn",)).out)

    g_all = np.asarray(jax.jit(jax.grad(f))(c0))
    assert g_all.shape == (6, 2) and np.all(np.isfinite(g_all))
    g = float(g_all[2, 0])
    path = "suspension.unit.valve.c_comp[2][0]"
    h = 1e-4 * C_VALVE
    up = float(_metric(run(replace(base, {path: jnp.asarray(C_VALVE + h)}))))
    dn = float(_metric(run(replace(base, {path: jnp.asarray(C_VALVE - h)}))))
    fd = (up - dn) / (2 * h)
    assert g != 0.0
    assert g == pytest.approx(fd, rel=1e-5)
    assert len({float(v) for v in g_all.ravel()}) == 12  # every station's law its own


# ------------------------------------------------------------------ the study file
def test_seed001_stations_study_base_and_design():
    """optimize/studies/seed001_stations.toml: 43 variables on a per-station base with a
    2-segment valve per station ([base] valve); every path is a leaf (no simulation)."""
    from optimize.design import variables_from_table
    from optimize.study import base_params, load_study

    st = load_study("seed001_stations")
    base = base_params(st)
    u = base.suspension.unit
    assert u.valve.c_comp.shape == (6, 2) and u.valve.c_reb.shape == (6, 2)
    assert u.tube_diameter.shape == (6,) and u.p0.shape == (6,) and u.v0.shape == (6,)
    d = Design(variables_from_table(st["variables"])).validate().check(base)
    assert len(d.variables) == 43 and len(set(d.names)) == 43
    assert len({v.path for v in d.variables}) == 43
    x = d.apply(base, d.x0())  # the baseline design is the base
    for path in ("suspension.unit.valve.c_comp", "suspension.unit.valve.c_reb",
                 "suspension.unit.tube_diameter", "suspension.unit.p0", "suspension.unit.v0"):
        np.testing.assert_allclose(np.asarray(get_path(x, path)), np.asarray(get_path(base, path)),
                                   rtol=1e-12)
    bad = {**st, "base": {**st["base"], "valve": {"segments": 2, "q_min": 1e-3}}}
    with pytest.raises(ValueError, match="valve"):
        base_params(bad)
