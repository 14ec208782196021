"""Tracked-vehicle workload: seed-001 in-plane vehicle, ISO 8608 class E, metric J per seed,
and the state layouts of the scan carry measured against each other."""

from __future__ import annotations

import time

import numpy as np

from .base import (
    Method,
    Prepared,
    Workload,
    check_memory,
    jax_forward_method,
    method_table,
    xla_temp_mb,
)

__all__ = [
    "DESIGN",
    "TRACKED_F32_RTOL",
    "TRACKED_LAYOUTS",
    "TRACKED_UNITS",
    "TRACKED_UNIT_LABELS",
    "layout_model",
    "tracked_preset",
    "tracked_workload",
]

TRACKED_LAYOUTS = ("wheel arrays", "scalar leaves", "one vector")
"""State layouts of the tracked vehicle measured against each other (jax issue 40150):
InplaneState as it is (6 scalars, the (6,) wheel leaves and one (6,) leaf per unit state
the unit carries: dV, Q with the oil column, T with the thermal gas), every wheel and
unit variable a scalar leaf, one stacked vector. The leaf counts of a run are counted
from the model (``Workload.carry_leaves``). See :func:`layout_model`."""

TRACKED_UNITS = ("default", "paper")
"""HPS unit of the tracked workload (``--tracked-unit``): "default" = trackjax's default unit
(oil column, cavitation floor, thermal gas: the physics users get), "paper" =
``PAPER_AS_WRITTEN`` (seed 001's stateless unit, the unit of the earlier results)."""

TRACKED_UNIT_LABELS = {"default": "default unit: oil column, cavitation floor, thermal gas",
                       "paper": "paper unit: PAPER_AS_WRITTEN, stateless"}

TRACKED_F32_RTOL = 1e-2
"""float32 vs float64 on J and on the final state (relative to each variable's largest
magnitude) for the tracked vehicle (stiff pad and friction laws: see the README)."""

DESIGN = ("suspension.unit.p0", "suspension.unit.tube_diameter", "track.tension_pressure",
          "suspension.unit.v0")
"""Parameter paths of the gradient rows (``trackjax.replace``)."""


def tracked_preset(unit):
    """``han2017_vehicle`` with the HPS unit of :data:`TRACKED_UNITS`."""
    import trackjax as tj

    if unit not in TRACKED_UNITS:
        raise ValueError(f"tracked unit {unit!r}; allowed: {', '.join(TRACKED_UNITS)}")
    unit_fields = tj.PAPER_AS_WRITTEN if unit == "paper" else {}
    return tj.inplane_preset("han2017_vehicle",
                             overrides={f"suspension.unit.{k}": v for k, v in unit_fields.items()})


def layout_model(model, layout):
    """``model`` (InplaneModel) with its state re-laid out for the scan carry.

    The physics is the same function: the wrapper converts the carry to InplaneState,
    calls the model and converts back (XLA sees the stack/slice ops; they are part of
    what a layout costs). The unit states (oil_dvol, tube_flow, gas_temp: those the
    parameters' unit carries) follow the wheel leaves in InplaneState order."""
    if layout == "wheel arrays":
        return model
    import jax
    import jax.numpy as jnp

    import trackjax as tj

    def hyd_names(p):
        sus = p.suspension
        if not isinstance(sus, tj.HPSSuspension):
            return ()
        u = sus.unit
        return ("oil_dvol", "tube_flow") * u.oil_column + ("gas_temp",) * u.thermal

    def to_carry(y):
        if layout == "scalar leaves":
            hyd = [v for v in (y.oil_dvol, y.tube_flow, y.gas_temp) if v is not None]
            nw = y.w.shape[0]
            return (y.z, y.vz, y.theta, y.vtheta, *[y.w[i] for i in range(nw)],
                    *[y.vw[i] for i in range(nw)], y.span_u, y.span_v,
                    *[v[i] for v in hyd for i in range(nw)])
        return jnp.concatenate([jnp.ravel(v) for v in jax.tree_util.tree_leaves(y)])

    def from_carry(c, p):
        nw, names = p.n_wheels, hyd_names(p)
        if layout == "scalar leaves":
            blocks = [jnp.stack(c[6 + nw * j:6 + nw * (j + 1)]) for j in range(2, 2 + len(names))]
            return tj.InplaneState(c[0], c[1], c[2], c[3], jnp.stack(c[4:4 + nw]),
                                   jnp.stack(c[4 + nw:4 + 2 * nw]), c[4 + 2 * nw],
                                   c[5 + 2 * nw], **dict(zip(names, blocks, strict=True)))
        blocks = [c[6 + nw * j:6 + nw * (j + 1)] for j in range(2, 2 + len(names))]
        return tj.InplaneState(c[0], c[1], c[2], c[3], c[4:4 + nw], c[4 + nw:4 + 2 * nw],
                               c[4 + 2 * nw], c[5 + 2 * nw],
                               **dict(zip(names, blocks, strict=True)))

    class Relaid(tj.Model):
        """``model`` on the re-laid-out carry (same prepare, same physics)."""

        stage_loop = model.stage_loop

        def prepare(self, params):
            return model.prepare(params)

        def prepare_and_start(self, params, inputs):
            prep, y0 = model.prepare_and_start(params, inputs)
            return prep, to_carry(y0)

        def initial_state(self, params, inputs):
            return to_carry(model.initial_state(params, inputs))

        def vector_field(self, t, y, args):
            return to_carry(model.vector_field(t, from_carry(y, args[0].params), args))

        def outputs(self, prep, y, u):
            return model.outputs(prep, from_carry(y, prep.params), u)

    return Relaid()


def tracked_workload(duration=10.0, dt=1e-3, settle=1.0, road_class="E", speed=47 / 3.6,
                     seed=0, save_every=5, dx=0.03, unit="default"):
    """Seed-001 tracked vehicle (``han2017_vehicle``), ISO 8608 class E at 47 km/h, metric J.

    unit: the HPS unit of every method (:data:`TRACKED_UNITS`): "default" (trackjax's
    default unit, 18 + 18 unit states) or "paper" (``PAPER_AS_WRITTEN``, 18 states); the
    hand-written baselines follow the same switch (baselines_tracked, ``flags``).

    Road as benchmarks/tracked_vehicle.py and the seed-001 reproduction:
    ``profile_spectral`` (key ``fold_in(PRNGKey(seed), i)``) at dx = 3 cm, filtered by the
    track and delayed per wheel by ``inplane_inputs``. Outputs every ``save_every`` steps;
    J (baselines_tracked module doc: D_rms, F_rms and W_rms over the seed-001 criteria)
    over the samples after ``settle`` s. The initial state (trackjax's ``initial_state``
    on each road, float64) is computed once with the inputs and given to the hand-written
    baselines; the trackjax rows solve it themselves inside the timed call (so they do
    slightly more work).
    """
    import baselines_tracked as bt
    import jax
    import jax.numpy as jnp

    import trackjax as tj

    n = int(round(duration / dt))
    k0 = int(round(settle / dt))
    if not 0 <= k0 < n or n % save_every or k0 % save_every:
        raise ValueError(f"settle = {settle} s, duration = {duration} s: need 0 <= settle < "
                         f"duration and both multiples of save_every * dt")
    base = tracked_preset(unit)  # the baselines implement both units (their flags)
    model = tj.InplaneModel()
    design = DESIGN
    outputs = ("gap", "wheel_force_dyn", "span_jump")
    consts_cache = []

    def consts():
        if not consts_cache:
            static = jax.jit(model.prepare)(base).static
            consts_cache.append(bt.tracked_constants(base, static))
        return consts_cache[0]

    def make_inputs(b):
        x = np.asarray(base.stations)
        length = speed * duration + float(x[0] - x[-1]) + 0.2

        @jax.jit
        def roads(idx):
            def one(i):
                key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
                z = tj.profile_spectral(key, road_class, length, dx)
                u = tj.inplane_inputs(base, z, dx, speed, dt, n)
                y0 = model.initial_state(base, u)
                return u.q, u.qdot, jnp.concatenate(
                    [jnp.ravel(leaf) for leaf in jax.tree_util.tree_leaves(y0)])

            return jax.vmap(one)(idx)

        q = np.empty((b, 2 * n + 1, base.n_wheels))
        qdot = np.empty_like(q)
        y0 = None  # (b, n_state): 18 + the unit states trackjax's initial_state carries
        chunk = 64
        for i in range(0, b, chunk):
            r = roads(jnp.arange(i, min(i + chunk, b)))
            if y0 is None:
                y0 = np.empty((b, r[2].shape[1]))
            q[i:i + chunk], qdot[i:i + chunk], y0[i:i + chunk] = (np.asarray(v) for v in r)
        return {"q": q, "qdot": qdot, "y0": y0}

    def carry_leaves(layout):
        m = layout_model(model, layout)
        grid = jax.ShapeDtypeStruct((3, base.n_wheels), jnp.float64)  # one step's inputs
        y0 = jax.eval_shape(lambda u: m.initial_state(base, u), tj.RoadInput(grid, grid))
        return len(jax.tree_util.tree_leaves(y0))

    def cast(tree, dtype):
        return jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), tree)

    def objective_parts(p, inp, dtype, checkpoint_chunk, layout):
        m = layout_model(model, layout)
        sol = tj.simulate(m, p, tj.RoadInput(inp["q"], inp["qdot"]), dt, outputs=outputs,
                          save_every=save_every, dtype=dtype, checkpoint_chunk=checkpoint_chunk)
        o = sol.out
        load = sol.prepared.static.wheel_load.astype(dtype)  # the run's own static solve
        j0 = k0 // save_every

        def rms(v):
            return jnp.sqrt(jnp.mean(v[j0:] ** 2, axis=0))

        metric = (jnp.mean(rms(o["gap"])) / bt.D_REF
                  + jnp.mean(rms(o["wheel_force_dyn"]) / (load / 3.0))
                  + rms(o["span_jump"]) / bt.W_REF)
        return metric, jnp.concatenate([jnp.ravel(leaf) for leaf in
                                        jax.tree_util.tree_leaves(sol.y_final)])

    def per_seed(dtype, checkpoint_chunk=None, layout="wheel arrays"):
        dtype = jnp.float64 if np.dtype(dtype) == np.float64 else jnp.float32

        def fn(p, inp):
            return objective_parts(p, inp, dtype, checkpoint_chunk, layout)

        return fn, cast(base, dtype)

    def gradient(chunk, layout="wheel arrays"):
        def setup(inputs):
            fn, params = per_seed(jnp.float64, chunk, layout)
            unit, track = base.suspension.unit, base.track
            theta = jnp.asarray([float(unit.p0), float(unit.tube_diameter),
                                 float(track.tension_pressure), float(unit.v0)])
            placed = jax.device_put({k: inputs[k] for k in ("q", "qdot")})

            def objective(th, p, inp):
                p = tj.replace(p, dict(zip(design, th, strict=True)))
                return jnp.mean(jax.vmap(fn, in_axes=(None, 0))(p, inp)[0])

            t0 = time.perf_counter()
            compiled = jax.jit(jax.grad(objective)).lower(theta, params, placed).compile()
            compile_s = time.perf_counter() - t0
            check_memory(compiled)
            fwd = jax.jit(jax.vmap(per_seed(jnp.float64, None, layout)[0], in_axes=(None, 0)))
            fwd_temp = xla_temp_mb(fwd.lower(params, placed).compile())

            def run():
                return np.asarray(jax.block_until_ready(compiled(theta, params, placed))), None

            return Prepared(run, compile_s, xla_temp_mb(compiled), fwd_temp)

        label = "no checkpoint" if chunk is None else f"checkpoint_chunk={chunk}"
        if layout != "wheel arrays":
            label += f", {layout}"
        return Method(f"trackjax-f64 grad ({label})", setup, "jax", 1e-9, None)

    def layout_method(layout, kind, chunk=None):
        if kind == "gradient":
            return gradient(chunk, layout)

        def ps(dtype, checkpoint_chunk=None):
            return per_seed(dtype, checkpoint_chunk, layout)

        return Method(f"trackjax-f64 ({layout})", jax_forward_method(ps, np.float64), "jax",
                      1e-6, 1e-6)

    def ivp_setup(inputs):
        c = consts()
        return Prepared(lambda: bt.metric_solve_ivp(inputs["q"], inputs["qdot"], inputs["y0"],
                                                    dt, save_every, k0, c))

    def numpy_setup(inputs):
        c = consts()
        q, qdot = bt.time_major(inputs["q"]), bt.time_major(inputs["qdot"])
        y0 = np.ascontiguousarray(inputs["y0"].T)
        return Prepared(lambda: bt.metric_numpy_rk4(q, qdot, y0, dt, save_every, k0, c))

    def numba_setup(inputs):
        c = consts()
        tiny = np.zeros((1, 3, base.n_wheels))
        t0 = time.perf_counter()
        bt.metric_numba_rk4(tiny, tiny, inputs["y0"][:1], dt, 1, 0, c)  # compiles the kernel
        compile_s = time.perf_counter() - t0
        q, qdot = np.ascontiguousarray(inputs["q"]), np.ascontiguousarray(inputs["qdot"])
        y0 = np.ascontiguousarray(inputs["y0"])
        return Prepared(lambda: bt.metric_numba_rk4(q, qdot, y0, dt, save_every, k0, c),
                        compile_s)

    # solve_ivp integrates the linearly interpolated road exactly, RK4 at dt sees it at the
    # stage times only: a slightly different problem (see the README for the measured gap).
    ivp_rtol = 2e-3 if duration - settle >= 1.0 else 1e-2
    methods = method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol,
                           TRACKED_F32_RTOL)
    return Workload(
        name="tracked_inplane", metric="J", dt=dt, n_steps=n, make_inputs=make_inputs,
        methods=methods, reference="numpy", gradient=gradient, design=design,
        jax_per_seed=per_seed, layouts=TRACKED_LAYOUTS, layout_method=layout_method,
        carry_leaves=carry_leaves,
        description=(f"in-plane tracked vehicle (han2017_vehicle: 6 stations, HPS units "
                     f"({TRACKED_UNIT_LABELS[unit]}), track), ISO 8608 class {road_class} "
                     f"at {speed * 3.6:.0f} km/h, "
                     f"{duration:g} s at {1 / dt:g} Hz RK4, J = D/F/W criteria every "
                     f"{save_every} steps after {settle:g} s"),
    )
