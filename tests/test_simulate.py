"""trackjax.simulate: order of convergence, loop layouts, input streams, transforms, errors.

The test model is a forced, damped linear oscillator (a trackjax.Model),

    x'' + 2 zeta omega x' + omega^2 x = u(t),   u(t) = F sin(Omega t),

whose exact solution is the particular response Im(G e^{i Omega t}), G = F / (omega^2 -
Omega^2 + 2 i zeta omega Omega), plus the damped free response e^{-zeta omega t} (A cos
omega_d t + B sin omega_d t), omega_d = omega sqrt(1 - zeta^2), with A, B from x(0), x'(0).
The forcing is stored on the half-step grid, so the orders below also check that every
stage of each method reads its input at the right time (RK4: t, t + h/2, t + h/2, t + h).
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax import Model, StepSizeWarning, params_dataclass
from trackjax.road import filtered_noise_stream, filtered_noise_stream_profile, wheel_inputs
from trackjax.simulate import InputStream, half_step_times, simulate

OMEGA, ZETA, FORCE, OMEGA_U = 2.0 * np.pi, 0.1, 3.0, 5.0  # [rad/s], [-], [m/s^2], [rad/s]
T_END = 2.0  # [s]


class OscState(NamedTuple):
    x: jax.Array  # displacement [m]
    v: jax.Array  # velocity [m/s]


@params_dataclass
class OscParams:
    """omega [rad/s] > 0, zeta [-], x0 [m], v0 [m/s]: all scalars."""

    omega: float
    zeta: float
    x0: float = 0.01
    v0: float = -0.02

    def validate(self):
        if not float(self.omega) > 0:
            raise ValueError(f"omega = {self.omega!r}; allowed: > 0 rad/s")


@dataclasses.dataclass(frozen=True)
class Oscillator(Model):
    """x'' = u - 2 zeta omega x' - omega^2 x; the input is a scalar array or a RoadInput
    (then u = gain * q, the road elevation as a forcing)."""

    gain: float = 1.0

    def initial_state(self, params, inputs):
        return OscState(jnp.asarray(params.x0), jnp.asarray(params.v0))

    def _force(self, u):
        return self.gain * (u.q if hasattr(u, "q") else u)

    def vector_field(self, t, y, args):
        p, u = args
        return OscState(y.v, self._force(u) - 2.0 * p.zeta * p.omega * y.v - p.omega**2 * y.x)

    def outputs(self, p, y, u):
        return {"x": y.x, "v": y.v, "u": self._force(u),
                "energy": 0.5 * (y.v**2 + p.omega**2 * y.x**2)}


@dataclasses.dataclass(frozen=True)
class Echo(Model):
    """No dynamics; outputs the inputs it is given (to read an input stream back)."""

    def initial_state(self, params, inputs):
        return jnp.zeros(())

    def vector_field(self, t, y, args):
        return jnp.zeros(())

    def outputs(self, p, y, u):
        return {"q": u.q, "qdot": u.qdot}


OSC = Oscillator()
P = OscParams(OMEGA, ZETA)


def forcing(dt, n):
    """u = F sin(Omega t) on the half-step grid t_j = j dt/2, j = 0 .. 2n."""
    return FORCE * jnp.sin(OMEGA_U * half_step_times(n * dt, dt))


def exact(t, p=P):
    """(x, v) of the forced damped oscillator (module docstring) at times t."""
    w, z = float(p.omega), float(p.zeta)
    g = FORCE / (w**2 - OMEGA_U**2 + 2j * z * w * OMEGA_U)
    xp0, vp0 = np.imag(g), np.imag(1j * OMEGA_U * g)
    s, wd = z * w, w * np.sqrt(1.0 - z * z)
    a = float(p.x0) - xp0
    b = (float(p.v0) - vp0 + s * a) / wd
    e, c, sn = np.exp(-s * t), np.cos(wd * t), np.sin(wd * t)
    x = e * (a * c + b * sn) + np.imag(g * np.exp(1j * OMEGA_U * t))
    v = e * ((-s * a + wd * b) * c + (-s * b - wd * a) * sn) + np.imag(
        1j * OMEGA_U * g * np.exp(1j * OMEGA_U * t))
    return x, v


def max_error(method, dt):
    n = int(round(T_END / dt))
    sol = simulate(OSC, P, forcing(dt, n), dt, method=method, check_dt=False)
    x, v = exact(np.asarray(sol.ts))
    return max(np.max(np.abs(np.asarray(sol.out["x"]) - x)),
               np.max(np.abs(np.asarray(sol.out["v"]) - v)) / OMEGA)


# ---------------------------------------------------------------- order of convergence
@pytest.mark.parametrize("method, order, dts", [
    ("rk4", 4, (0.02, 0.01, 0.005)),
    ("heun", 2, (0.01, 0.005, 0.0025)),
    ("euler", 1, (0.0025, 0.00125, 0.000625)),
])
def test_order_of_convergence(method, order, dts):
    """Halving dt divides the largest error over the run by 2^order (observed order within
    +-0.1 of the method's: the errors are well above rounding and in the asymptotic range)."""
    errs = [max_error(method, dt) for dt in dts]
    observed = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(observed - order) < 0.1), (method, errs, observed)


def test_rk4_accuracy_against_exact_solution():
    """At 100 steps per forcing period the RK4 trajectory is within 1e-8 of the exact one
    (the leading error term (omega dt)^4 |x| / 120-ish: about 1e-9 m here)."""
    assert max_error("rk4", 0.0025) < 1e-8


def test_lossless_oscillator_energy():
    """Undamped, unforced: the energy drifts by the RK4 amplitude error (omega dt)^6/144 per
    step relative, i.e. 1.2e-11 over 800 steps at omega dt = 0.016 (module doc of
    trackjax.stepsize), far below 1e-9."""
    p, dt, n = OscParams(OMEGA, 0.0, x0=0.02, v0=0.0), 0.0025, 800
    sol = simulate(OSC, p, jnp.zeros(2 * n + 1), dt, outputs=("energy",))
    e = np.asarray(sol.out["energy"])
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-9


# ---------------------------------------------------------------- loop layouts
DT, N = 0.005, 240
U = forcing(DT, N)


def plain():
    return simulate(OSC, P, U, DT, keep_states=True)


@pytest.mark.parametrize("save_every, chunk", [(1, 16), (4, None), (4, 24), (3, 48),
                                               (1, 240), (240, None)])
def test_save_every_and_checkpoint_chunk_give_the_plain_trajectory(save_every, chunk):
    ref = plain()
    sol = simulate(OSC, P, U, DT, keep_states=True, save_every=save_every,
                   checkpoint_chunk=chunk)
    np.testing.assert_allclose(sol.ts, ref.ts[::save_every], rtol=0, atol=1e-14)
    for name in ref.out:
        np.testing.assert_allclose(sol.out[name], ref.out[name][::save_every], rtol=0,
                                   atol=1e-14 * float(jnp.max(jnp.abs(ref.out[name]))))
    for a, b in zip(sol.ys, ref.ys, strict=True):
        np.testing.assert_allclose(a, b[::save_every], rtol=0, atol=1e-14)
    for a, b in zip(sol.y_final, ref.y_final, strict=True):
        assert float(a) == pytest.approx(float(b), abs=1e-14)


def test_checkpointed_gradient_equals_plain_and_finite_differences():
    def final_x(omega, chunk):
        p = dataclasses.replace(P, omega=omega)
        return simulate(OSC, p, U, DT, outputs=(), checkpoint_chunk=chunk).y_final.x

    g_plain = float(jax.grad(final_x)(OMEGA, None))
    g_chunk = float(jax.grad(final_x)(OMEGA, 16))
    h = 1e-5 * OMEGA
    fd = (float(final_x(OMEGA + h, None)) - float(final_x(OMEGA - h, None))) / (2 * h)
    assert g_chunk == pytest.approx(g_plain, rel=1e-12)
    assert g_plain == pytest.approx(fd, rel=1e-6)


def test_outputs_selection_and_keep_states():
    ref = plain()
    assert set(ref.out) == {"x", "v", "u", "energy"}
    assert ref.ts.shape == (N + 1,) and ref.out["x"].shape == (N + 1,)
    assert float(ref.ts[-1]) == pytest.approx(N * DT, abs=1e-12)
    assert float(ref.ys.x[0]) == float(P.x0) and float(ref.ys.v[0]) == float(P.v0)
    assert float(ref.ys.x[-1]) == float(ref.y_final.x)
    np.testing.assert_array_equal(ref.ys.x, ref.out["x"])
    np.testing.assert_array_equal(ref.out["u"], U[::2])  # outputs read the sample inputs
    only = simulate(OSC, P, U, DT, outputs=("x",))
    assert set(only.out) == {"x"} and only.ys is None
    np.testing.assert_array_equal(only.out["x"], ref.out["x"])
    assert simulate(OSC, P, U, DT, outputs=()).out == {}


def test_running_statistics_equal_the_stored_signal():
    k0 = 40
    sol = simulate(OSC, P, U, DT, running=("x",), running_from=k0)
    x = np.asarray(sol.out["x"])[k0:]
    st = sol.stats["x"]
    assert float(st["count"]) == x.size
    assert float(st["mean"]) == pytest.approx(x.mean(), rel=1e-12)
    assert float(st["var"]) == pytest.approx(x.var(), rel=1e-10)
    assert float(st["mean_square"]) == pytest.approx(np.mean(x**2), rel=1e-10)
    assert (float(st["min"]), float(st["max"])) == (x.min(), x.max())


def test_y0_and_t0_and_dtype():
    y0 = OscState(jnp.asarray(0.0), jnp.asarray(1.0))
    sol = simulate(OSC, P, U, DT, y0=y0, t0=1.5, outputs=("x",))
    assert float(sol.ts[0]) == 1.5 and float(sol.out["x"][0]) == 0.0
    f32 = simulate(OSC, P, U, DT, outputs=("x",), dtype=jnp.float32)
    assert f32.out["x"].dtype == jnp.float32
    np.testing.assert_allclose(f32.out["x"], plain().out["x"], atol=1e-6)


# ---------------------------------------------------------------- input streams
V = 40 / 3.6  # [m/s]


def test_filtered_noise_stream_equals_the_stored_input_it_generates():
    """The stream generated inside the loop is the road of filtered_noise_stream_profile
    fed by wheel_inputs (to rounding): read back at every sample, and as the forcing of
    the oscillator (whose RK4 stages also read the mid-step values)."""
    key, dt, n, lc = jax.random.PRNGKey(11), 1e-3, 400, 0.3
    stream = filtered_noise_stream(key, "D", V, dt, n, contact_length=lc)
    z, dx = filtered_noise_stream_profile(key, "D", V, dt, n, contact_length=lc)
    grid = wheel_inputs(z, dx, V, dt, n, x_start=dx)
    echo = simulate(Echo(), None, stream, dt, check_dt=False)
    scale = float(jnp.max(jnp.abs(grid.q)))
    np.testing.assert_allclose(echo.out["q"], grid.q[::2], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(echo.out["qdot"], grid.qdot[::2], rtol=0,
                               atol=1e-12 * float(jnp.max(jnp.abs(grid.qdot))))
    osc = Oscillator(gain=1e3)
    a = simulate(osc, P, stream, dt, outputs=("x",), check_dt=False).out["x"]
    b = simulate(osc, P, grid, dt, outputs=("x",), check_dt=False).out["x"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * float(jnp.max(jnp.abs(b))))


def _sine_advance(g, j):
    return g | {"j": j}


def _sine_emit(g):
    return FORCE * jnp.sin(OMEGA_U * g["half_dt"] * g["j"].astype(g["half_dt"].dtype))


def test_custom_stream_equals_stored_grid():
    """An InputStream called at half-steps j = 1 .. 2N in order reproduces the stored grid."""
    state = {"j": jnp.asarray(0), "half_dt": jnp.asarray(0.5 * DT)}
    stream = InputStream(state=state, advance=_sine_advance, emit=_sine_emit, n_steps=N)
    a = simulate(OSC, P, stream, DT, checkpoint_chunk=16)
    b = simulate(OSC, P, U, DT)
    for name in b.out:
        np.testing.assert_allclose(a.out[name], b.out[name], rtol=1e-13, atol=1e-15)


# ---------------------------------------------------------------- transforms
def test_jit_equals_eager():
    eager = simulate(OSC, P, U, DT, checkpoint_chunk=16).out
    jitted = jax.jit(lambda p, u: simulate(OSC, p, u, DT, checkpoint_chunk=16).out)(P, U)
    for name in eager:
        np.testing.assert_allclose(jitted[name], eager[name], rtol=1e-14, atol=1e-16)


def test_vmap_over_seeds_equals_loop():
    dt, n = 1e-3, 300
    osc = Oscillator(gain=1e3)

    def run(key):
        u = filtered_noise_stream(key, "C", V, dt, n)
        return simulate(osc, P, u, dt, outputs=("x",), check_dt=False).out["x"]

    keys = jax.random.split(jax.random.PRNGKey(5), 3)
    batched = jax.vmap(run)(keys)
    assert batched.shape == (3, n + 1)
    one_seed = jax.jit(run)  # compiled once for the loop below
    for i, key in enumerate(keys):
        one = one_seed(key)
        np.testing.assert_allclose(batched[i], one, rtol=0,
                                   atol=1e-13 * float(jnp.max(jnp.abs(one))))
    assert not np.allclose(batched[0], batched[1])  # the seeds give different roads


def test_no_recompilation_for_new_parameter_values():
    f = jax.jit(lambda p: simulate(OSC, p, U, DT, outputs=("x",)).out["x"])
    a = f(P)
    b = f(dataclasses.replace(P, omega=1.1 * OMEGA, x0=0.02))
    assert f._cache_size() == 1
    assert not np.allclose(a, b)
    x, _ = exact(np.asarray(plain().ts))
    np.testing.assert_allclose(a, x, atol=1e-6)


# ---------------------------------------------------------------- bad arguments
def _stream(n_steps):
    state = {"j": jnp.asarray(0), "half_dt": jnp.asarray(0.5 * DT)}
    return InputStream(state=state, advance=_sine_advance, emit=_sine_emit, n_steps=n_steps)


BAD = [
    (dict(dt=0.0), r"dt = 0.0 s is not allowed; allowed range: > 0"),
    (dict(dt=-1e-3), r"dt = -0.001 s is not allowed; allowed range: > 0"),
    (dict(method="rk5"), r"method = 'rk5' is not known; allowed: rk4, heun, euler"),
    (dict(save_every=0), r"save_every = 0; allowed: integer >= 1"),
    (dict(save_every=1.5), r"save_every = 1.5; allowed: integer >= 1"),
    (dict(save_every=7), r"save_every = 7 must divide the number of steps N = 240"),
    (dict(checkpoint_chunk=7), r"checkpoint_chunk = 7 must be an integer in \[1, N\] dividing "
                               r"N = 240"),
    (dict(checkpoint_chunk=0), r"checkpoint_chunk = 0 must be an integer in \[1, N\]"),
    (dict(save_every=8, checkpoint_chunk=12), r"save_every = 8 must divide checkpoint_chunk"),
    (dict(running_from=241), r"running_from = 241; allowed: integer in \[0, N = 240\]"),
    (dict(running_from=-1), r"running_from = -1; allowed: integer in \[0, N = 240\]"),
    (dict(running=("nope",)), r"unknown running outputs \['nope'\]; the model provides"),
    (dict(outputs=("nope",)), r"unknown outputs \['nope'\]; the model provides"),
    (dict(inputs=jnp.zeros(2 * N)), r"inputs leading axis = 480; allowed: odd length 2N\+1"),
    (dict(inputs=jnp.zeros(1)), r"inputs leading axis = 1; allowed: odd length 2N\+1 >= 3"),
    (dict(inputs={"a": jnp.zeros(5), "b": jnp.zeros(7)}), r"share the half-step grid length"),
    (dict(inputs={}), r"inputs must hold at least one array"),
    (dict(inputs=_stream(0)), r"InputStream.n_steps = 0; allowed: integer >= 1"),
]


@pytest.mark.parametrize("kw, message", BAD)
def test_bad_arguments_name_the_field_and_the_allowed_range(kw, message):
    kw = {"inputs": U, "dt": DT} | kw
    with pytest.raises(ValueError, match=message):
        simulate(OSC, P, kw.pop("inputs"), kw.pop("dt"), **kw)


def test_dt_beyond_the_stability_limit_is_refused():
    """RK4 is stable for |lambda| dt <= 2.83 on the imaginary axis: omega = 2 pi 100 rad/s
    limits dt to about 4.5 ms; check_dt (the default) refuses 5 ms, names the limit, and
    passes at 4 ms with a StepSizeWarning (above the accuracy estimate 0.6/|lambda|)."""
    p, n = OscParams(2 * np.pi * 100, 0.0), 10
    with pytest.raises(ValueError, match=r"dt = 0.005 s is beyond the RK4 stability limit "
                                         r"0.00450\d s .*allowed: dt <= 0.00450\d s"):
        simulate(OSC, p, jnp.zeros(2 * n + 1), 0.005)
    with pytest.warns(StepSizeWarning, match="dt = 0.004 s is stable but coarse"):
        simulate(OSC, p, jnp.zeros(2 * n + 1), 0.004)
    simulate(OSC, p, jnp.zeros(2 * n + 1), 0.005, check_dt=False)  # opted out


def test_half_step_times_bad_duration():
    with pytest.raises(ValueError, match=r"is shorter than one step dt = 0.01 s"):
        half_step_times(0.004, 0.01)


def test_model_protocol_defaults():
    """Models subclass trackjax.Model: prepare is the identity and there are no extra
    linearisation states unless a model says otherwise."""
    assert isinstance(OSC, Model) and isinstance(Echo(), Model)
    assert OSC.prepare(P) is P and OSC.linearisation_states(P, None) == {}

