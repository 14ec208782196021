"""Quarter-car workload: seed-003 truck, Model-1 strut, ISO 8608 road, DLC per seed."""

from __future__ import annotations

import dataclasses
import time

import baselines
import numpy as np

from .base import Method, Prepared, Workload, method_table, xla_temp_mb

__all__ = ["DESIGN", "quarter_car_workload"]

DESIGN = ("p0", "a13", "a12", "v0")
"""Strut fields of the gradient rows (``QuarterCarParams.strut``)."""


def quarter_car_workload(duration=10.0, dt=1e-3, settle=1.0, road_class="C", speed=40 / 3.6,
                         seed=0, overrides=None):
    """Seed-003 truck quarter car, Model-1 strut, ISO 8608 road, metric DLC per seed.

    ``overrides``: fields of ``quarter_car_preset`` replaced by name (``--qc-overrides``),
    e.g. ``{"tire_lift_off": False, "end_stops": False}`` for seed 003 as written (the
    default has the unilateral tyre and the strut's end stops; the baselines follow).

    Road: seed 003 eq. 17 (``profile_filtered_noise``) sampled at dx = v dt/2, one profile
    per seed (key ``fold_in(PRNGKey(seed), i)``, so B seeds are the first B of any larger
    run), turned into q, qdot on the half-step grid by ``wheel_inputs``. DLC (seed 003
    eq. 18) over the samples after ``settle`` seconds. RK4, fixed step dt.
    """
    import jax
    import jax.numpy as jnp

    import trackjax as tj
    from trackjax.metrics import dlc

    n = int(round(duration / dt))
    k0 = int(round(settle / dt))
    if not 0 <= k0 < n:
        raise ValueError(f"settle = {settle} s must lie in [0, duration = {duration}) s")
    overrides = dict(overrides or {})
    base = tj.quarter_car_preset("seed003_truck", strut="model1", **overrides)
    consts = baselines.qc_constants(base)
    design = DESIGN
    model = tj.QuarterCar()

    def make_inputs(b):
        dx = 0.5 * speed * dt
        length = speed * duration + dx

        @jax.jit
        def roads(idx):
            def one(i):
                key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
                z = tj.profile_filtered_noise(key, road_class, speed, length, dx)
                return tj.wheel_inputs(z, dx, speed, dt, n)

            return jax.vmap(one)(idx)

        q = np.empty((b, 2 * n + 1))
        qdot = np.empty((b, 2 * n + 1))
        chunk = 256
        for i in range(0, b, chunk):
            r = roads(jnp.arange(i, min(i + chunk, b)))
            q[i:i + chunk], qdot[i:i + chunk] = np.asarray(r.q), np.asarray(r.qdot)
        return {"q": q, "qdot": qdot}

    def cast(tree, dtype):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), tree)

    def per_seed(dtype, checkpoint_chunk=None):
        dtype = jnp.float64 if np.dtype(dtype) == np.float64 else jnp.float32

        def fn(p, inp):
            sol = tj.simulate(model, p, tj.RoadInput(inp["q"], inp["qdot"]), dt,
                              outputs=("tire_force",), dtype=dtype,
                              checkpoint_chunk=checkpoint_chunk)
            return dlc(sol.out["tire_force"][k0:], p.static_load()), jnp.stack(sol.y_final)

        return fn, cast(base, dtype)

    def gradient(chunk):
        def setup(inputs):
            fn, params = per_seed(jnp.float64, chunk)
            theta = jnp.asarray([float(getattr(base.strut, d)) for d in design])

            def objective(th, p, inp):
                strut = dataclasses.replace(p.strut, **dict(zip(design, th, strict=True)))
                p = dataclasses.replace(p, strut=strut)
                return jnp.mean(jax.vmap(fn, in_axes=(None, 0))(p, inp)[0])

            placed = jax.device_put(dict(inputs))
            t0 = time.perf_counter()
            compiled = jax.jit(jax.grad(objective)).lower(theta, params, placed).compile()
            compile_s = time.perf_counter() - t0
            fwd = jax.jit(jax.vmap(per_seed(jnp.float64)[0], in_axes=(None, 0)))
            fwd_temp = xla_temp_mb(fwd.lower(params, placed).compile())

            def run():
                return np.asarray(jax.block_until_ready(compiled(theta, params, placed))), None

            return Prepared(run, compile_s, xla_temp_mb(compiled), fwd_temp)

        label = "no checkpoint" if chunk is None else f"checkpoint_chunk={chunk}"
        return Method(f"trackjax-f64 grad ({label})", setup, "jax", 1e-9, None)

    def ivp_setup(inputs):
        return Prepared(lambda: baselines.dlc_solve_ivp(inputs["q"], inputs["qdot"], dt, k0,
                                                        consts))

    def numpy_setup(inputs):
        q, qdot = baselines.time_major(inputs["q"]), baselines.time_major(inputs["qdot"])
        return Prepared(lambda: baselines.dlc_numpy_rk4(q, qdot, dt, k0, consts))

    def numba_setup(inputs):
        tiny = np.zeros((1, 5))
        t0 = time.perf_counter()
        baselines.dlc_numba_rk4(tiny, tiny, dt, 0, consts)  # compiles the kernel
        compile_s = time.perf_counter() - t0
        q, qdot = np.ascontiguousarray(inputs["q"]), np.ascontiguousarray(inputs["qdot"])
        return Prepared(lambda: baselines.dlc_numba_rk4(q, qdot, dt, k0, consts), compile_s)

    # solve_ivp integrates the linearly interpolated road exactly; RK4 at dt sees it only
    # at the stage times. On this rough road the two DLCs differ by <= 1e-4 over 9 s of
    # statistics (measured, 3 seeds) but by up to 1e-3 over a 0.15 s window (independent
    # of atol down to 1e-12): a short run (the smoke test) gets a wider tolerance.
    ivp_rtol = 1e-3 if duration - settle >= 1.0 else 2e-3
    methods = method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol, 1e-3,
                           sharded_chunked=True)
    return Workload(
        name="quarter_car", metric="DLC", dt=dt, n_steps=n, make_inputs=make_inputs,
        methods=methods, reference="numpy", gradient=gradient, design=design,
        jax_per_seed=per_seed,
        description=(f"quarter car (seed003_truck, Model-1 strut"
                     f"{''.join(f', {k}={v}' for k, v in overrides.items())}), ISO 8608 class "
                     f"{road_class} at {speed * 3.6:.0f} km/h, {duration:g} s at {1 / dt:g} Hz "
                     f"RK4, DLC after {settle:g} s"),
    )
