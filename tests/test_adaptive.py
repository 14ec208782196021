"""trackjax.adaptive: diffrax reference solves against RK4, scipy, stiff end stops, transforms.

All quarter-car solves share one input length (N = 1000 steps of the grid dt = 0.5 ms,
0.5 s) and one jitted function with traced tolerances, so diffrax compiles once per
method. Bounds are stated with their reason next to each assertion.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests._helpers import sine_road
from trackjax.adaptive import count_rhs_evaluations, interpolate_inputs, simulate_adaptive
from trackjax.protocols import Model
from trackjax.road import RoadInput, quarter_car_road
from trackjax.simulate import InputStream, simulate
from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

MODEL = QuarterCar()
DT = 5e-4  # input/output grid [s]
N = 1000  # 0.5 s
STATE = ("z_b", "v_b", "z_a", "v_a")
STIFF_STOP = dict(stop_stiffness=1e9, stop_damping=1e7, stop_width=1e-4)


def _solve(method):
    def run(p, u, rtol, atol):
        return simulate_adaptive(MODEL, p, u, DT, method=method, rtol=rtol, atol=atol,
                                 keep_states=True, max_steps=50_000)

    return jax.jit(run)


SOLVE = {"tsit5": _solve("tsit5"), "kvaerno5": _solve("kvaerno5")}


def road_input(r):
    return RoadInput(jnp.asarray(r.q), jnp.asarray(r.qdot))


def bump(dt, n, height=0.2, t_start=0.1, length=0.3):
    """Raised-cosine bump q = H (1 - cos(2 pi (t - t_s)/L))/2 on [t_s, t_s + L] and its
    exact rate, on the half-step grid (a smooth input that drives the strut to a stop)."""
    t = 0.5 * dt * np.arange(2 * n + 1)
    on = (t > t_start) & (t < t_start + length)
    ph = np.clip((t - t_start) / length, 0.0, 1.0)
    q = 0.5 * height * (1.0 - np.cos(2 * np.pi * ph))
    qd = np.where(on, 0.5 * height * 2 * np.pi / length * np.sin(2 * np.pi * ph), 0.0)
    return RoadInput(jnp.asarray(q), jnp.asarray(qd))


def max_state_error(ys_a, ys_b, stride_a=1):
    return {k: float(jnp.max(jnp.abs(getattr(ys_a, k)[::stride_a] - getattr(ys_b, k))))
            for k in STATE}


@pytest.fixture(scope="module")
def iso_case():
    p = quarter_car_preset(strut="consistent")
    u = road_input(quarter_car_road(jax.random.PRNGKey(3), "D", 10.0, N * DT, DT,
                                    contact_length=p.tire_contact_length))
    ref = SOLVE["tsit5"](p, u, 1e-10, 1e-12)
    return p, u, ref


def test_tsit5_matches_rk4_on_iso_road(iso_case):
    p, u, ref = iso_case
    rk4 = simulate(MODEL, p, u, DT, keep_states=True, check_dt=False)
    err = max_state_error(rk4.ys, ref.ys)
    # RK4 at dt = 0.5 ms integrates the ODE driven by the same interpolant (it reads only
    # samples), so the difference is its truncation error: the road is piecewise linear
    # (kinks every dx/v = 5 ms), which lowers RK4 to about second order; measured
    # 1.0e-7 m (z_a), 8e-7 m/s (v_b), 7.4e-6 m/s (v_a); bounds 5x that.
    assert err["z_b"] < 5e-7 and err["z_a"] < 5e-7
    assert err["v_b"] < 4e-6 and err["v_a"] < 4e-5, err
    assert float(jnp.std(ref.out["z_a"])) > 1e-3  # the road really moved the axle
    np.testing.assert_array_equal(np.asarray(ref.ts), np.asarray(rk4.ts))
    assert set(ref.out) == set(rk4.out)
    s = ref.solver
    assert int(s["num_accepted_steps"]) + int(s["num_rejected_steps"]) == int(s["num_steps"])


def test_tsit5_matches_scipy_dop853_on_the_same_interpolant(iso_case):
    p, u, ref = iso_case
    n_cmp = 200  # first 0.1 s: DOP853 through Python callbacks is slow
    prepared = MODEL.prepare(p)
    u_of_t = interpolate_inputs(u, DT)

    @jax.jit
    def rhs(t, y):
        dy = MODEL.vector_field(t, type(ref.y_final)(*y), (prepared, u_of_t(t)))
        return jnp.stack(dy)

    y0 = np.array([float(getattr(ref.ys, k)[0]) for k in STATE])
    ts = np.asarray(ref.ts[: n_cmp + 1])
    sol = solve_ivp(lambda t, y: np.asarray(rhs(t, y)), (0.0, ts[-1]), y0, method="DOP853",
                    t_eval=ts, rtol=1e-11, atol=1e-13)
    assert sol.success
    for i, k in enumerate(STATE):
        # both at tolerances 1e-10..1e-11 on |z| ~ 1e-2 m, |v| ~ 0.3 m/s
        scale = 1e-9 if k.startswith("z") else 1e-7
        np.testing.assert_allclose(np.asarray(getattr(ref.ys, k)[: n_cmp + 1]), sol.y[i],
                                   rtol=0, atol=scale, err_msg=k)


def test_interpolant_order_and_samples():
    # exact at the samples, fourth order (hermite) / second order (linear) in between
    for kind, order in (("hermite", 4), ("linear", 2)):
        errs = []
        for dt in (0.02, 0.01):
            m = int(round(0.8 / dt))
            t = 0.5 * dt * np.arange(2 * m + 1)
            y = jnp.asarray(np.sin(7.0 * t))
            f = interpolate_inputs(y, dt, interpolation=kind)
            np.testing.assert_allclose(np.asarray(jax.vmap(f)(jnp.asarray(t))), np.asarray(y),
                                       atol=1e-14)
            tm = np.linspace(0.0, 0.8, 1001)
            errs.append(float(np.max(np.abs(np.asarray(jax.vmap(f)(jnp.asarray(tm)))
                                            - np.sin(7.0 * tm)))))
        assert order - 0.5 < np.log2(errs[0] / errs[1]) < order + 1.0, (kind, errs)


@pytest.mark.filterwarnings("ignore::trackjax.stepsize.StepSizeWarning")
def test_rk4_fourth_order_against_adaptive_reference():
    p = quarter_car_preset(strut="consistent")
    s = sine_road(DT, N, amps=(0.02, 0.004), freqs=(1.3, 7.1))
    ref = SOLVE["tsit5"](p, RoadInput(s.q, s.qdot), 1e-12, 1e-14)
    errs = []
    for k in (8, 4, 2):  # RK4 steps 4, 2, 1 ms read the reference's samples [::k]
        u = RoadInput(s.q[::k], s.qdot[::k])
        rk4 = simulate(MODEL, p, u, DT * k, keep_states=True, check_dt=False)
        errs.append(float(jnp.max(jnp.abs(rk4.ys.z_a - ref.ys.z_a[::k]))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # smooth input: RK4's global error ~ dt^4 (the reference's own error, ~1e-12 m, and the
    # interpolant's O(h^4) are far below errs[-1])
    assert np.all((orders > 3.5) & (orders < 4.6)), (errs, orders)
    assert errs[-1] > 100 * 1e-12


def test_stiff_end_stop_kvaerno5_and_rk4_step():
    p = quarter_car_preset(strut="consistent", **STIFF_STOP)
    u = bump(DT, N)
    kv = SOLVE["kvaerno5"](p, u, 1e-6, 1e-9)
    ts = SOLVE["tsit5"](p, u, 1e-6, 1e-9)
    stroke = np.asarray(kv.out["stroke"])
    # the strut reaches its rebound stop (s = 0): within 2 smoothing widths (the stop
    # force there is k w ln(1 + e^-2) = 1.3e4 N, and its damping 1e7 N s/m is on)
    assert stroke.min() < 2 * STIFF_STOP["stop_width"]
    # the stop's linearised mode is lambda ~ -7e4 1/s: the L-stable Kvaerno5 needs fewer
    # step attempts than the explicit Tsit5 (measured 190 vs 313)
    n_kv, n_ts = int(kv.solver["num_steps"]), int(ts.solver["num_steps"])
    assert n_kv < 0.8 * n_ts, (n_kv, n_ts)
    # the two agree to their global error at rtol 1e-6 (measured 4e-7 m, 7.6e-5 m/s; the
    # stop contact amplifies the local tolerance ~100x)
    err = max_state_error(kv.ys, ts.ys)
    assert err["z_b"] < 2e-6 and err["z_a"] < 2e-6 and err["v_a"] < 4e-4, err
    # RK4 at the default 1 ms is refused (stability limit ~ 2.8/7e4 s = 40 us) ...
    with pytest.raises(ValueError, match="dt"):
        simulate(MODEL, p, bump(1e-3, N // 2), 1e-3)
    # ... and needs dt = 25 us (20 x fewer than the grid) to reach a tight reference
    ref = SOLVE["kvaerno5"](p, u, 1e-9, 1e-12)
    k = 20
    rk4 = simulate(MODEL, p, bump(DT / k, N * k), DT / k, keep_states=True, check_dt=False)
    err = max_state_error(rk4.ys, ref.ys, stride_a=k)
    assert err["z_b"] < 1e-6 and err["z_a"] < 1e-6 and err["v_a"] < 1e-4, err


def test_jit_and_vmap_over_params_and_inputs(iso_case):
    p, u, _ = iso_case
    s = sine_road(DT, N)
    u2 = RoadInput(s.q, s.qdot)
    ps = [p, dataclasses.replace(p, tire_damping=4000.0)]
    pb = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *ps)
    ub = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), u, u2)
    run = lambda pp, uu: simulate_adaptive(MODEL, pp, uu, DT, rtol=1e-8, atol=1e-10,
                                           outputs=("body_acc",), save_every=10,
                                           max_steps=50_000).out["body_acc"]
    batched = jax.jit(jax.vmap(run))(pb, ub)
    assert batched.shape == (2, N // 10 + 1)
    for i, (pi, ui) in enumerate(((ps[0], u), (ps[1], u2))):
        single = run(pi, ui)  # eager (not jitted): also checks jit(f) == f
        # not bitwise: the batched program rounds its vectorised transcendental functions
        # differently, which flips step accept/reject decisions, so the two agree to the
        # global error at rtol 1e-8 (measured 8.5e-6 m/s^2 on |a| ~ 4 m/s^2)
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(single), rtol=0,
                                   atol=4e-5)


def test_grad_matches_central_differences():
    p = quarter_car_preset(strut="consistent")
    n = 200  # 0.1 s
    s = sine_road(DT, n, amps=(0.02, 0.004), freqs=(1.3, 7.1))
    u = RoadInput(s.q, s.qdot)

    def objective(c_t):
        pp = dataclasses.replace(p, tire_damping=c_t)
        sol = simulate_adaptive(MODEL, pp, u, DT, rtol=1e-11, atol=1e-13,
                                outputs=("body_acc",), max_steps=20_000)
        return jnp.mean(sol.out["body_acc"] ** 2)

    c0, h = 2100.0, 1.0
    g = float(jax.jit(jax.grad(objective))(jnp.asarray(c0)))
    f = jax.jit(objective)
    fd = (float(f(jnp.asarray(c0 + h))) - float(f(jnp.asarray(c0 - h)))) / (2 * h)
    # central difference error ~ h^2 f''' / 6 and the solve's tolerance / h: both ~1e-7 rel
    assert g == pytest.approx(fd, rel=1e-5)
    assert abs(g) > 0


class Decay(NamedTuple):
    x: jax.Array


@dataclasses.dataclass(frozen=True)
class Relaxation(Model):
    """x' = -x/tau + u(t), tau = params [s]."""

    def initial_state(self, params, inputs):
        return Decay(jnp.asarray(1.0))

    def vector_field(self, t, y, args):
        tau, u = args
        return Decay(-y.x / tau + u)

    def outputs(self, tau, y, u):
        return {"x": y.x}


def test_rhs_evaluation_count_and_exact_linear_solution():
    n, dt = 100, 0.01
    t = 0.5 * dt * np.arange(2 * n + 1)
    u = jnp.asarray(np.zeros_like(t))
    for method, new_stages in (("tsit5", 6), ("kvaerno5", None)):
        sol, calls = count_rhs_evaluations(Relaxation(), jnp.asarray(0.3), u, dt, rtol=1e-9,
                                           atol=1e-12, method=method)
        steps = int(sol.solver["num_steps"])
        if new_stages is not None:  # FSAL: 6 new stages per attempt + start-up (<= 3)
            assert new_stages * steps <= calls <= new_stages * steps + 3, (method, calls, steps)
        else:  # 6 implicit stages, each >= 1 Newton iteration, + the explicit first stage
            assert calls >= 6 * steps
        np.testing.assert_allclose(np.asarray(sol.out["x"]), np.exp(-np.asarray(sol.ts) / 0.3),
                                   rtol=1e-7)


def test_bad_arguments_name_the_field():
    p = quarter_car_preset(strut="consistent")
    s = sine_road(DT, 10)
    u = RoadInput(s.q, s.qdot)
    cases = [
        (dict(method="rk45"), "method"),
        (dict(rtol=-1.0), "rtol"),
        (dict(rtol=1e-17), "rtol"),
        (dict(atol=0.0), "atol"),
        (dict(save_every=3), "save_every"),
        (dict(max_steps=0), "max_steps"),
        (dict(dt0=-1e-3), "dt0"),
        (dict(pcoeff=-0.1), "pcoeff"),
        (dict(interpolation="spline"), "interpolation"),
        (dict(outputs=("nope",)), "unknown outputs"),
    ]
    for kw, field in cases:
        with pytest.raises(ValueError, match=field):
            simulate_adaptive(MODEL, p, u, DT, **kw)
    with pytest.raises(ValueError, match="dt"):
        simulate_adaptive(MODEL, p, u, 0.0)
    stream = InputStream(state=jnp.zeros(()), advance=lambda g, j: g, emit=lambda g: g,
                         n_steps=10)
    with pytest.raises(ValueError, match="inputs: an InputStream"):
        simulate_adaptive(MODEL, p, stream, DT)
    with pytest.raises(ValueError, match="N >= 2"):
        interpolate_inputs(jnp.zeros(3), DT)
