"""The nonparametric valve (trackjax/hydraulics/valve.py): KnotLaw properties (monotone,
F(0) = 0, smoothing error bound of the module doc, gradients, per-station broadcasting,
validation) and the quarter car with a ValveStrut (static stroke, a class-D run, the
one-segment limit, and an independent solve_ivp check of a bump run)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests._helpers import SineRoad
from trackjax.hydraulics.gas import P_ATM
from trackjax.hydraulics.valve import KnotLaw, ValveStrut, geometric_knots
from trackjax.road import quarter_car_road
from trackjax.simulate import simulate
from trackjax.vehicles.quarter_car import (
    QuarterCar,
    QuarterCarState,
    quarter_car_preset,
    static_stroke,
)

MODEL = QuarterCar()
V_MIN, V_MAX = 0.05, 1.5
KS = (1, 2, 8, 23)


def _law(k, seed, spread=1.5, width=0.1, symmetric=False, stations=None):
    """A k-segment law with random positive slopes ~1e3 N s/m (log-normal)."""
    rng = np.random.default_rng(seed)
    shape = (k,) if stations is None else (stations, k)
    c = 1e3 * np.exp(spread * rng.normal(size=shape))
    r = c if symmetric else 1e3 * np.exp(spread * rng.normal(size=shape))
    return KnotLaw(c_comp=jnp.asarray(c), c_reb=jnp.asarray(r),
                   knots=geometric_knots(k, V_MIN, V_MAX), width=width, v_ref=V_MAX)


def _widths(law):
    """Per-segment smoothing widths w_j (module doc)."""
    edges = (0.0, *law.knots)
    w = [law.width * (b - a) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    w.append(law.width * (law.knots[-1] if law.knots else law.v_ref))
    return np.array(w)


def _grid():
    lin = np.linspace(-3 * V_MAX, 3 * V_MAX, 6001)
    tail = np.geomspace(1e-9, 1e4, 400)
    return np.concatenate([lin, tail, -tail, [0.0]])


@pytest.mark.parametrize("k", KS)
def test_monotone_for_random_positive_slopes(k):
    v = jnp.asarray(_grid())
    for seed in range(4):
        law = _law(k, seed, spread=2.0)  # slopes over ~4 decades
        slope = np.asarray(jax.vmap(jax.grad(law))(v))
        assert np.all(np.isfinite(slope))
        assert np.all(slope > 0), (k, seed, float(slope.min()))
        # far tails: the last segments' slopes
        assert slope[np.argmax(v)] == pytest.approx(float(law.c_comp[-1]), rel=1e-9)
        assert slope[np.argmin(v)] == pytest.approx(float(law.c_reb[-1]), rel=1e-9)
        f = np.asarray(law(v))
        order = np.argsort(np.asarray(v))
        vs, fs = np.asarray(v)[order], f[order]
        step = np.diff(vs) > 1e-6  # resolvable steps: F strictly increases
        assert np.all(np.diff(fs)[step] > 0)


@pytest.mark.parametrize("k", KS)
def test_zero_at_zero(k):
    law = _law(k, 7)
    scale = float(jnp.sum(law.c_comp + law.c_reb)) * float(np.max(_widths(law)))
    assert abs(float(law(0.0))) <= 1e-14 * scale
    assert float(law.exact(0.0)) == 0.0


@pytest.mark.parametrize("k", KS)
@pytest.mark.parametrize("symmetric", [False, True])
def test_matches_piecewise_linear_law_away_from_knots(k, symmetric):
    m = 10.0
    for seed in range(3):
        law = _law(k, 10 + seed, symmetric=symmetric)
        w = _widths(law)
        c, r = np.asarray(law.c_comp), np.asarray(law.c_reb)
        v = _grid()
        edges = np.array([0.0, *law.knots])
        away = np.all(np.abs(np.abs(v)[:, None] - edges[None, :]) > m * w.max(), axis=1)
        assert away.sum() > 1000
        err = (np.asarray(law(jnp.asarray(v))) - law.exact(v))[away]
        # away from the knots: exactly the constant offset (r_0 - c_0) w_0 / 4 (module doc)
        offset = (r[0] - c[0]) * w[0] / 4
        np.testing.assert_allclose(err, offset, rtol=0,
                                   atol=1e-9 * np.abs(law.exact(v)).max() + 1e-12)
        # everywhere (near the knots too)
        err_all = np.abs(np.asarray(law(jnp.asarray(v))) - law.exact(v))
        bound = abs(r[0] - c[0]) * w[0] / 4 + np.sum(w * (c + r)) / 2
        assert err_all.max() <= bound * (1 + 1e-9)
        # the slope away from the knots is the segment's own
        v_in = np.array([0.5 * (a + b) for a, b in zip(edges, [*edges[1:], 2 * V_MAX],
                                                         strict=True)])
        far = np.all(np.abs(v_in[:, None] - edges[None, :]) > m * w.max(), axis=1)
        g = np.asarray(jax.vmap(jax.grad(law))(jnp.asarray(v_in)))
        np.testing.assert_allclose(g[far], c[far], rtol=1e-3)
        g = np.asarray(jax.vmap(jax.grad(law))(-jnp.asarray(v_in)))
        np.testing.assert_allclose(g[far], r[far], rtol=1e-3)


def test_offset_bound_is_attained_for_one_segment():
    """k = 1: F - F_exact = (r - c) w / 4 beyond the rounding of the kink at v = 0 (module
    doc): the offset is exact and does not hide a larger error."""
    law = KnotLaw(c_comp=jnp.array([2.0e3]), c_reb=jnp.array([5.0e3]), width=0.1, v_ref=1.0)
    v = np.array([-3.0, -2.0, 2.0, 3.0])
    err = np.asarray(law(jnp.asarray(v))) - law.exact(v)
    np.testing.assert_allclose(err, (5.0e3 - 2.0e3) * 0.1 / 4, rtol=1e-9)


@pytest.mark.parametrize("k", (2, 8))
def test_grad_matches_central_differences(k):
    law = _law(k, 3)
    v_pts = np.array([-1.7, -0.3, -0.06, -1e-3, 0.0, 2e-3, 0.052, 0.2, 0.9, 2.5])

    def f(c, r, v):
        return dataclasses.replace(law, c_comp=c, c_reb=r)(v)

    c0, r0 = law.c_comp, law.c_reb
    for v in v_pts:
        gc, gr, gv = jax.grad(f, argnums=(0, 1, 2))(c0, r0, jnp.asarray(v))
        assert np.all(np.isfinite(gc)) and np.all(np.isfinite(gr)) and np.isfinite(float(gv))
        for j in range(k):
            e = np.zeros(k)
            e[j] = 1e-3 * float(c0[j])
            fd = (float(f(c0 + e, r0, v)) - float(f(c0 - e, r0, v))) / (2 * e[j])
            assert float(gc[j]) == pytest.approx(fd, rel=1e-7, abs=1e-8)  # F ~ 1e4: eps F/h
            e[j] = 1e-3 * float(r0[j])
            fd = (float(f(c0, r0 + e, v)) - float(f(c0, r0 - e, v))) / (2 * e[j])
            assert float(gr[j]) == pytest.approx(fd, rel=1e-7, abs=1e-8)
        h = 1e-7
        fd = (float(f(c0, r0, v + h)) - float(f(c0, r0, v - h))) / (2 * h)
        assert float(gv) == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("k", (1, 8))
def test_per_station_broadcast_equals_loop(k):
    law = _law(k, 5, stations=6)
    v = jnp.asarray([-0.8, -0.04, 0.0, 0.01, 0.3, 2.0])
    f = np.asarray(law(v))
    assert f.shape == (6,)
    for i in range(6):
        one = KnotLaw(c_comp=law.c_comp[i], c_reb=law.c_reb[i], knots=law.knots,
                      width=law.width, v_ref=law.v_ref)
        assert float(f[i]) == pytest.approx(float(one(v[i])), rel=1e-14, abs=1e-12)
    # the gradient w.r.t. one station's slope acts on that station only
    g = jax.jacrev(lambda c: dataclasses.replace(law, c_comp=c)(v))(law.c_comp)  # (6, 6, k)
    off = np.asarray(g).copy()
    for i in range(6):
        off[i, i] = 0.0
    assert np.all(off == 0.0)


@pytest.mark.parametrize("kw,match", [
    ({"c_comp": jnp.ones(4)}, "valve.c_comp"),  # 2 knots: 3 slopes per direction
    ({"c_reb": jnp.ones((6, 2))}, "valve.c_reb"),
    ({"c_comp": jnp.array([1.0, 0.0, 2.0])}, "valve.c_comp"),
    ({"c_reb": jnp.array([1.0, -3.0, 2.0])}, "valve.c_reb"),
    ({"knots": (0.2, 0.1)}, "valve.knots"),
    ({"knots": (0.0, 0.1)}, "valve.knots"),
    ({"width": 0.0}, "valve.width"),
    ({"width": 0.6}, "valve.width"),
])
def test_validation_names_the_field(kw, match):
    good = dict(c_comp=jnp.ones(3), c_reb=jnp.ones(3), knots=(0.1, 0.2), width=0.1)
    assert KnotLaw(**good).segments == 3  # the reference itself is valid
    with pytest.raises(ValueError, match=match):
        KnotLaw(**(good | kw))


def test_geometric_knots_validation():
    assert geometric_knots(1, 0.1, 1.0) == ()
    assert geometric_knots(2, 0.1, 1.0) == (0.1,)
    kn = geometric_knots(5, 0.1, 1.0)
    assert len(kn) == 4 and kn[0] == pytest.approx(0.1) and kn[-1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="segments"):
        geometric_knots(0, 0.1, 1.0)
    with pytest.raises(ValueError, match="knot range"):
        geometric_knots(3, 1.0, 0.1)


# ------------------------------------------------------------------ the valve strut
@pytest.fixture(scope="module")
def valve_car():
    return quarter_car_preset(strut="valve", valve_segments=8)


def _damped(p, c, r, knots=(0.02, 0.06, 0.15, 0.4), width=0.1):
    """The valve quarter car with a realistic asymmetric valve (slopes c, r in N s/m)."""
    law = KnotLaw(c_comp=jnp.asarray(c, dtype=float), c_reb=jnp.asarray(r, dtype=float),
                  knots=knots, width=width, v_ref=1.0)
    return dataclasses.replace(p, strut=dataclasses.replace(p.strut, valve=law))


def test_valve_strut_static_stroke(valve_car):
    st = valve_car.strut
    assert isinstance(st, ValveStrut) and st.valve.segments == 8
    load = valve_car.body_mass * valve_car.gravity
    s = float(static_stroke(st, load))
    assert 0.0 < s < float(st.stroke_max)
    assert float(st.force(s, 0.0)) == pytest.approx(load, rel=1e-9)
    # the gas law by hand: (p - p_atm) a2 = load
    v = st.v0 * (st.p0 / (P_ATM + load / st.a2)) ** (1 / st.n)
    assert s == pytest.approx((st.v0 - v) / st.a2, rel=1e-9)


def test_valve_quarter_car_class_d_finite(valve_car):
    """The preset (secants of the seed-003 orifice, nearly undamped) and the same knots
    with realistic asymmetric slopes (one compiled run: same structure)."""
    dt, duration, v = 1e-3, 2.0, 10.0
    u = quarter_car_road(jax.random.PRNGKey(0), "D", v, duration, dt,
                         contact_length=float(valve_car.tire_contact_length))
    law = valve_car.strut.valve
    c = jnp.geomspace(2e3, 8e3, law.segments)
    damped = dataclasses.replace(valve_car, strut=dataclasses.replace(
        valve_car.strut, valve=dataclasses.replace(law, c_comp=c, c_reb=2.5 * c)))
    run = jax.jit(lambda p: simulate(MODEL, p, u, dt).out)
    stds = []
    for p in (valve_car, damped):
        out = run(p)
        for name, x in out.items():
            assert np.all(np.isfinite(np.asarray(x))), name
        assert float(jnp.max(jnp.abs(out["stroke_rate"]))) > V_MIN  # past the first knot
        stds.append(float(jnp.std(out["stroke_dyn"])))
    assert stds[0] > 1e-4 and stds[1] > 1e-4  # they moved
    assert stds[1] != stds[0]  # the slopes act


@pytest.mark.parametrize("c,r", [(4.0e3, 4.0e3), (3.0e3, 7.0e3)])
def test_one_segment_valve_is_a_linear_damper(valve_car, c, r):
    p = _damped(valve_car, [c], [r], knots=())
    st = p.strut
    s = 0.5 * float(st.stroke_max)
    w = st.valve.width * st.valve.v_ref  # the one width
    gas = (float(st.gas_pressure(s)) - st.p_atm) * st.a2
    for v in (-1.3, -0.4, -0.05, 0.0, 0.02, 0.3, 1.1):
        f = float(st.force(s, v))
        lin = gas + (c if v > 0 else r) * v
        if c == r:  # symmetric: c (w q(v/w) - w q(-v/w)) = c v exactly
            assert f == pytest.approx(gas + c * v, rel=1e-12, abs=1e-9)
        else:  # within the rounding: |F - F_exact| <= (r - c) w / 4 (module doc)
            assert abs(f - lin) <= (r - c) * w / 4 * (1 + 1e-9) + 1e-9
            if abs(v) >= w:  # the offset is exact beyond the rounding of the kink
                assert f - lin == pytest.approx((r - c) * w / 4, rel=1e-9)


def _bump_fn(height=0.04, t0=0.1, length=0.15):
    """Haversine (half-sine squared) bump height sin^2(pi (t - t0)/length) and its rate:
    C1, so the fixed-step RK4 keeps its order across the bump's ends."""

    def road(t):
        t = np.asarray(t, dtype=float)
        x = (t - t0) / length
        on = (x > 0) & (x < 1)
        q = np.where(on, height * np.sin(np.pi * x) ** 2, 0.0)
        qd = np.where(on, height * np.pi / length * np.sin(2 * np.pi * x), 0.0)
        return q, qd

    return road, (t0, t0 + length)


def test_valve_quarter_car_agrees_with_solve_ivp(valve_car):
    """RK4 (simulate) against DOP853 (rtol 1e-8) on the model's own vector field, a
    bump run with an asymmetric 5-segment valve whose rates cross every knot."""
    p = _damped(valve_car, [3e3, 4e3, 5e3, 6e3, 8e3], [8e3, 1e4, 1.2e4, 1.5e4, 2e4],
                knots=(0.01, 0.03, 0.08, 0.2))
    prep = MODEL.prepare(p)
    road, (ta, tb) = _bump_fn()
    T, dt = 0.8, 2.5e-4
    n = int(round(T / dt))

    @jax.jit
    def f(y, q, qd):
        d = MODEL.vector_field(0.0, QuarterCarState(*y), (prep, SineRoad(q, qd)))
        return jnp.stack(d)

    def rhs(t, y):
        q, qd = road(t)
        return np.asarray(f(jnp.asarray(y), q, qd))

    t_eval = np.linspace(0.0, T, 81)
    y, ts, ys = np.zeros(4), [], []
    for a, b in ((0.0, ta), (ta, tb), (tb, T)):  # pieces: the input's kinks at the ends
        te = t_eval[(t_eval >= a) & (t_eval < b)] if b < T else t_eval[t_eval >= a]
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-8, atol=1e-12,
                        dense_output=True)
        assert sol.success
        ts.append(te)
        ys.append(sol.sol(te))
        y = sol.y[:, -1]
    ref = np.concatenate(ys, axis=1)
    grid = 0.5 * dt * np.arange(2 * n + 1)
    q, qd = road(grid)
    out = simulate(MODEL, p, SineRoad(jnp.asarray(q), jnp.asarray(qd)), dt, keep_states=True)
    k = np.rint(np.concatenate(ts) / dt).astype(int)
    rate = np.asarray(out.out["stroke_rate"])
    assert np.max(rate) > 0.2 and np.min(rate) < -0.08  # past the knots both ways
    errs = [np.max(np.abs(np.asarray(x)[k] - ref[i])) / np.max(np.abs(ref[i]))
            for i, x in enumerate(out.ys)]
    assert max(errs) < 1e-6, errs
