"""Benchmark harness (issue 7): one command, every method on the same workload, one table.

    python benchmarks/harness.py                       # full run (sizes 1, 64, 1024, 8192)
    python benchmarks/harness.py --quick               # B = 2, 0.2 s: the smoke test
    python benchmarks/harness.py --sizes 1,64 --methods numpy,trackjax-f64

A *workload* is one function returning a :class:`Workload`: how to make the inputs for B
seeds (numpy arrays on the half-step grid, made once per run and shared by every method),
the methods that compute the per-seed metric from them, and the trackjax gradient. The
quarter car is :func:`quarter_car_workload`; a second model (the tracked vehicle) plugs
in by writing one such function and adding it to :data:`WORKLOADS`. Methods the model has
no hand-written baseline for are simply absent from its ``methods``.

Every (method, B) row runs in a fresh worker process (``--worker``, spawned by the driver)
so that its peak memory is its own: VmHWM of /proc/self/status during the warm-up and
timed runs (reset after set-up and compilation through ``/proc/self/clear_refs``) minus
VmRSS at that reset, i.e. the working memory the runs add on top of the inputs already
in the layout, precision and device the method wants (set-up). ``tracemalloc`` does not
see XLA's allocations; XLA's own buffer assignment
(``compiled.memory_analysis().temp_size_in_bytes``) is reported beside it.
Timing: compile time separately (trace + lower + compile for JAX, the first call on a tiny
input for numba), then one warm-up run and the median of ``--repeats`` runs, each ended by
``block_until_ready``; wall time ("run s") and process CPU time of all threads ("cpu s").
solve_ivp is timed one seed at a time on the first ``--ivp-seeds`` seeds and scaled by B.
See benchmarks/README.md for the results and their caveats.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import baselines  # noqa: E402

# ----------------------------------------------------------------------------- interfaces


class SkipRow(Exception):
    """Raised by a set-up that cannot run on this machine (e.g. not enough memory)."""


def _mem_available_mb():
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


MEMORY_SHARE = 0.6
"""A gradient whose XLA temp exceeds this share of MemAvailable is skipped (not run)."""


def _check_memory(compiled):
    temp, avail = _xla_temp_mb(compiled), _mem_available_mb()
    if temp is not None and avail is not None and temp > MEMORY_SHARE * avail:
        raise SkipRow(f"skipped: XLA temp {temp:.0f} MB > {MEMORY_SHARE:.0%} of the "
                      f"{avail:.0f} MB available")


class Prepared(NamedTuple):
    """A method made ready for one input batch: ``run()`` -> (metric (B,), state (S, B))."""

    run: Callable[[], tuple]
    compile_s: float = 0.0
    xla_temp_mb: float | None = None
    xla_temp_fwd_mb: float | None = None


@dataclasses.dataclass(frozen=True)
class Method:
    """One way of computing the workload's metric.

    setup(inputs) -> Prepared: layout/dtype conversion, device placement, compilation
    (not timed as run time). family: the baseline it counts as ("solve_ivp", "numpy",
    "numba", "jax"). rtol: allowed relative deviation of the metric (and of the final
    state, relative to each state variable's largest magnitude) from the reference.
    per_seed: timed seed by seed on a few seeds and scaled by B (solve_ivp).
    env: environment variables of its worker (XLA_FLAGS must be set before JAX starts).
    requires: module that must be importable, else the row is skipped with a note.
    """

    name: str
    setup: Callable
    family: str
    rtol: float
    state_rtol: float | None
    per_seed: bool = False
    env: tuple = ()
    requires: str | None = None


@dataclasses.dataclass(frozen=True)
class Workload:
    """What the harness needs to know about one model (see module doc)."""

    name: str
    metric: str
    dt: float
    n_steps: int
    make_inputs: Callable  # B -> dict of numpy arrays, each (B, 2N+1)
    methods: dict  # name -> Method
    reference: str  # method name whose results the others are checked against
    gradient: Callable  # checkpoint chunk (int or None) -> Method (run -> (grad, None))
    design: tuple  # names of the design parameters of the gradient
    jax_per_seed: Callable  # dtype -> (fn(params, inputs_of_one_seed) -> (metric, state), params)
    description: str = ""
    layouts: tuple = ()  # state layouts compared by extra rows (--layout-sizes)
    layout_method: Callable | None = None  # (layout, "forward"|"gradient", chunk) -> Method


# ----------------------------------------------------------------------------- quarter car


def _jax_forward_method(per_seed, dtype, sharded=False, chunk=None):
    """trackjax ``jit(vmap(per-seed fn))`` on one device, or seed-sharded over all devices,
    or (chunk) ``jit(lax.map(fn, batch_size=chunk))``: a loop over vmapped seed chunks."""

    def setup(inputs):
        import jax
        from sharding import many, seed_mesh, shard_seeds

        fn, params = per_seed(dtype)
        host = {k: np.asarray(v, dtype=dtype) for k, v in inputs.items()}
        b = next(iter(host.values())).shape[0]
        if sharded and chunk:  # trackjax.batch: shard_map over devices, lax.map chunks in each
            from trackjax.batch import many as batch_many

            mesh = seed_mesh()
            placed, b = shard_seeds(host, mesh)
            f = batch_many(fn, sharding=mesh, batch_size=chunk)
        elif sharded:
            mesh = seed_mesh()
            placed, b = shard_seeds(host, mesh)
            f = many(fn, mesh)
        elif chunk:
            placed = jax.device_put(host)
            f = jax.jit(lambda p, x: jax.lax.map(lambda xi: fn(p, xi), x, batch_size=chunk))
        else:
            placed = jax.device_put(host)
            f = jax.jit(jax.vmap(fn, in_axes=(None, 0)))
        t0 = time.perf_counter()
        compiled = f.lower(params, placed).compile()
        compile_s = time.perf_counter() - t0

        def run():
            m, y = jax.block_until_ready(compiled(params, placed))
            return np.asarray(m)[:b], np.asarray(y)[:b].T

        return Prepared(run, compile_s, _xla_temp_mb(compiled))

    return setup


def _method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol, f32_rtol,
                  sharded_chunked=False):
    """The methods every workload runs: solve_ivp, numpy, numba and the trackjax rows
    (f64/f32 plain, chunked 1024, sharded over the cores, optionally sharded + chunked).
    ``f32_rtol``: the float32 rows' tolerance against the float64 reference."""
    ncores = os.cpu_count() or 1
    shard_env = (("XLA_FLAGS", f"--xla_force_host_platform_device_count={ncores}"),)
    methods = {
        "solve_ivp": Method("solve_ivp", ivp_setup, "solve_ivp", ivp_rtol, None,
                            per_seed=True),
        "numpy": Method("numpy", numpy_setup, "numpy", 1e-6, 1e-6),
        "numba": Method("numba", numba_setup, "numba", 1e-6, 1e-6, requires="numba"),
        "trackjax-f64": Method("trackjax-f64", _jax_forward_method(per_seed, np.float64),
                               "jax", 1e-6, 1e-6),
        "trackjax-f32": Method("trackjax-f32", _jax_forward_method(per_seed, np.float32),
                               "jax", f32_rtol, f32_rtol),
    }
    precisions = (("64", np.float64, 1e-6), ("32", np.float32, f32_rtol))
    for bits, dtype, tol in precisions:
        name = f"trackjax-f{bits} chunked 1024"
        methods[name] = Method(name, _jax_forward_method(per_seed, dtype, chunk=1024), "jax",
                               tol, tol)
    if ncores > 1:
        for bits, dtype, tol in precisions:
            name = f"trackjax-f{bits} sharded x{ncores}"
            methods[name] = Method(name, _jax_forward_method(per_seed, dtype, True), "jax",
                                   tol, tol, env=shard_env)
            if sharded_chunked:
                name = f"trackjax-f{bits} sharded x{ncores} chunked 1024"
                methods[name] = Method(name, _jax_forward_method(per_seed, dtype, True, 1024),
                                       "jax", tol, tol, env=shard_env)
    return methods


def _xla_temp_mb(compiled):
    try:
        return compiled.memory_analysis().temp_size_in_bytes / 2**20
    except Exception:  # not every backend reports it
        return None


def quarter_car_workload(duration=10.0, dt=1e-3, settle=1.0, road_class="C", speed=40 / 3.6,
                         seed=0, overrides=None):
    """Seed-003 truck quarter car, Model-1 strut, ISO 8608 road, metric DLC per seed.

    ``overrides``: fields of ``quarter_car_preset`` replaced by name (``--qc-overrides``),
    e.g. ``{"tire_lift_off": False, "end_stops": False}`` for seed 003 as written (the
    default has the unilateral tyre and the strut's end stops; the baselines follow).

    Road: seed 003 eq. 17 (``profile_filtered_noise``) sampled at dx = v dt/2, one profile
    per seed (key ``fold_in(PRNGKey(seed), i)``, so B seeds are the first B of any larger
    run), turned into q, qdot on the half-step grid by ``wheel_inputs``. DLC over the
    samples after ``settle`` seconds. RK4, fixed step dt.
    """
    import jax
    import jax.numpy as jnp

    from trackjax import (
        QuarterCar,
        RoadInput,
        profile_filtered_noise,
        quarter_car_preset,
        simulate,
        wheel_inputs,
    )
    from trackjax.metrics import dlc

    n = int(round(duration / dt))
    k0 = int(round(settle / dt))
    if not 0 <= k0 < n:
        raise ValueError(f"settle = {settle} s must lie in [0, duration = {duration}) s")
    overrides = dict(overrides or {})
    base = quarter_car_preset("seed003_truck", strut="model1", **overrides)
    consts = baselines.qc_constants(base)
    design = ("p0", "a13", "a12", "v0")
    model = QuarterCar()

    def make_inputs(b):
        dx = 0.5 * speed * dt
        length = speed * duration + dx

        @jax.jit
        def roads(idx):
            def one(i):
                key = jax.random.fold_in(jax.random.PRNGKey(seed), i)
                z = profile_filtered_noise(key, road_class, speed, length, dx)
                return wheel_inputs(z, dx, speed, dt, n)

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
            sol = simulate(model, p, RoadInput(inp["q"], inp["qdot"]), dt,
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
            fwd_temp = _xla_temp_mb(fwd.lower(params, placed).compile())

            def run():
                return np.asarray(jax.block_until_ready(compiled(theta, params, placed))), None

            return Prepared(run, compile_s, _xla_temp_mb(compiled), fwd_temp)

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
    methods = _method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol, 1e-3,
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


# ----------------------------------------------------------------------------- tracked vehicle

TRACKED_LAYOUTS = ("wheel arrays", "scalar leaves", "one vector")
"""State layouts of the tracked vehicle measured against each other (jax issue 40150):
InplaneState as it is (6 scalars + the (6,) wheel leaves: 8 leaves, + 3 unit-state leaves
dV, Q, T with the default unit), every wheel and unit variable a scalar leaf (18 leaves;
36 with the default unit), one stacked vector (1 leaf). See :func:`_layout_model`."""

TRACKED_UNITS = ("default", "paper")
"""HPS unit of the tracked workload (``--tracked-unit``): "default" = trackjax's default unit
(oil column, cavitation floor, thermal gas: the physics users get), "paper" =
``PAPER_AS_WRITTEN`` (seed 001's stateless unit, the unit of the earlier results)."""


def _tracked_preset(unit):
    from trackjax.hydraulics.strut import PAPER_AS_WRITTEN
    from trackjax.vehicles.inplane import inplane_preset

    if unit not in TRACKED_UNITS:
        raise ValueError(f"tracked unit {unit!r}; allowed: {', '.join(TRACKED_UNITS)}")
    unit_fields = PAPER_AS_WRITTEN if unit == "paper" else {}
    return inplane_preset("han2017_vehicle",
                          overrides={f"suspension.unit.{k}": v for k, v in unit_fields.items()})


def _layout_model(model, layout):
    """``model`` (InplaneModel) with its state re-laid out for the scan carry.

    The physics is the same function: the wrapper converts the carry to InplaneState,
    calls the model and converts back (XLA sees the stack/slice ops; they are part of
    what a layout costs). The unit states (oil_dvol, tube_flow, gas_temp: those the
    parameters' unit carries) follow the wheel leaves in InplaneState order."""
    if layout == "wheel arrays":
        return model
    import jax
    import jax.numpy as jnp

    from trackjax.vehicles.inplane import HPSSuspension, InplaneState

    def hyd_names(p):
        sus = p.suspension
        if not isinstance(sus, HPSSuspension):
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
            return InplaneState(c[0], c[1], c[2], c[3], jnp.stack(c[4:4 + nw]),
                                jnp.stack(c[4 + nw:4 + 2 * nw]), c[4 + 2 * nw], c[5 + 2 * nw],
                                **dict(zip(names, blocks, strict=True)))
        blocks = [c[6 + nw * j:6 + nw * (j + 1)] for j in range(2, 2 + len(names))]
        return InplaneState(c[0], c[1], c[2], c[3], c[4:4 + nw], c[4 + nw:4 + 2 * nw],
                            c[4 + 2 * nw], c[5 + 2 * nw], **dict(zip(names, blocks, strict=True)))

    class Relaid:
        def prepare(self, params):
            return model.prepare(params)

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

    Road as benchmarks/tracked_vehicle.py and the seed-001 study: ``profile_spectral`` (key
    ``fold_in(PRNGKey(seed), i)``) at dx = 3 cm, filtered by the track and delayed per wheel
    by ``inplane_inputs``. Outputs every ``save_every`` steps; J (baselines_tracked module
    doc: D_rms, F_rms and W_rms over the criteria) over the samples after ``settle`` s. The
    initial state (trackjax's ``initial_state`` on each road, float64) is computed once with
    the inputs and given to the hand-written baselines; the trackjax rows solve it
    themselves inside the timed call (so they do slightly more work).
    """
    import baselines_tracked as bt
    import jax
    import jax.numpy as jnp

    from trackjax import RoadInput, replace, simulate
    from trackjax.road import profile_spectral
    from trackjax.vehicles.inplane import InplaneModel, inplane_inputs

    n = int(round(duration / dt))
    k0 = int(round(settle / dt))
    if not 0 <= k0 < n or n % save_every or k0 % save_every:
        raise ValueError(f"settle = {settle} s, duration = {duration} s: need 0 <= settle < "
                         f"duration and both multiples of save_every * dt")
    base = _tracked_preset(unit)  # the baselines implement both units (their flags)
    model = InplaneModel()
    design = ("suspension.unit.p0", "suspension.unit.tube_diameter", "track.tension_pressure",
              "suspension.unit.v0")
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
                z = profile_spectral(key, road_class, length, dx)
                u = inplane_inputs(base, z, dx, speed, dt, n)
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

    def cast(tree, dtype):
        return jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), tree)

    def objective_parts(p, inp, dtype, checkpoint_chunk, layout):
        m = _layout_model(model, layout)
        sol = simulate(m, p, RoadInput(inp["q"], inp["qdot"]), dt, outputs=outputs,
                       save_every=save_every, dtype=dtype, checkpoint_chunk=checkpoint_chunk)
        o = sol.out
        load = model.prepare(p).static.wheel_load.astype(dtype)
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
                p = replace(p, dict(zip(design, th, strict=True)))
                return jnp.mean(jax.vmap(fn, in_axes=(None, 0))(p, inp)[0])

            t0 = time.perf_counter()
            compiled = jax.jit(jax.grad(objective)).lower(theta, params, placed).compile()
            compile_s = time.perf_counter() - t0
            _check_memory(compiled)
            fwd = jax.jit(jax.vmap(per_seed(jnp.float64, None, layout)[0], in_axes=(None, 0)))
            fwd_temp = _xla_temp_mb(fwd.lower(params, placed).compile())

            def run():
                return np.asarray(jax.block_until_ready(compiled(theta, params, placed))), None

            return Prepared(run, compile_s, _xla_temp_mb(compiled), fwd_temp)

        label = "no checkpoint" if chunk is None else f"checkpoint_chunk={chunk}"
        if layout != "wheel arrays":
            label += f", {layout}"
        return Method(f"trackjax-f64 grad ({label})", setup, "jax", 1e-9, None)

    def layout_method(layout, kind, chunk=None):
        if kind == "gradient":
            return gradient(chunk, layout)

        def ps(dtype, checkpoint_chunk=None):
            return per_seed(dtype, checkpoint_chunk, layout)

        return Method(f"trackjax-f64 ({layout})", _jax_forward_method(ps, np.float64), "jax",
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
    methods = _method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol,
                            TRACKED_F32_RTOL)
    return Workload(
        name="tracked_inplane", metric="J", dt=dt, n_steps=n, make_inputs=make_inputs,
        methods=methods, reference="numpy", gradient=gradient, design=design,
        jax_per_seed=per_seed, layouts=TRACKED_LAYOUTS, layout_method=layout_method,
        description=(f"in-plane tracked vehicle (han2017_vehicle: 6 stations, HPS units "
                     f"({TRACKED_UNIT_LABELS[unit]}), track), ISO 8608 class {road_class} "
                     f"at {speed * 3.6:.0f} km/h, "
                     f"{duration:g} s at {1 / dt:g} Hz RK4, J = D/F/W criteria every "
                     f"{save_every} steps after {settle:g} s"),
    )


TRACKED_UNIT_LABELS = {"default": "default unit: oil column, cavitation floor, thermal gas",
                       "paper": "paper unit: PAPER_AS_WRITTEN, stateless"}

TRACKED_F32_RTOL = 1e-2
"""float32 vs float64 on J and on the final state (relative to each variable's largest
magnitude) for the tracked vehicle (stiff pad and friction laws: see the README)."""

WORKLOADS = {"quarter_car": quarter_car_workload, "tracked": tracked_workload}
"""name -> workload function(duration, dt, settle) (``--workload``; "all" runs every one)."""

# ----------------------------------------------------------------------------- worker


def _status_mb(field):
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def _reset_peak():
    """Reset VmHWM to the current RSS (Linux >= 4.0); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _load_inputs(folder, b, m):
    out = {}
    for path in sorted(Path(folder).glob("input_*.npy")):
        arr = np.load(path, mmap_mode="r")
        out[path.stem[len("input_"):]] = np.array(arr[:b, :m])
    return out


def run_row(spec):
    """Measure one (method, B) row as described by ``spec``; returns the result dict."""
    import jax

    jax.config.update("jax_enable_x64", True)
    wl = WORKLOADS[spec["workload"]](**spec["config"])
    if spec["kind"] == "gradient":
        method = wl.gradient(spec["chunk"])
    elif spec["kind"].startswith("layout_"):
        method = wl.layout_method(spec["layout"], spec["kind"][len("layout_"):], spec["chunk"])
    else:
        method = wl.methods[spec["method"]]
    b = spec["B"]
    inputs = _load_inputs(spec["inputs_dir"], b, 2 * wl.n_steps + 1)
    runs, cpus = [], []
    if not method.per_seed:
        try:
            prep = method.setup(inputs)
        except SkipRow as exc:
            return {"error": str(exc)}
        del inputs
    if method.per_seed:
        preps = [method.setup({k: v[i:i + 1] for k, v in inputs.items()}) for i in range(b)]
        prep = preps[0]
        reset = _reset_peak()
        rss0 = _status_mb("VmRSS")
        outs = []
        for p in preps:
            t0, c0 = time.perf_counter(), time.process_time()
            outs.append(p.run())
            runs.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        metric = np.concatenate([o[0] for o in outs])
        state = np.concatenate([o[1] for o in outs], axis=1)
    else:
        reset = _reset_peak()
        rss0 = _status_mb("VmRSS")
        metric, state = prep.run()  # warm-up
        for _ in range(spec["repeats"]):
            t0, c0 = time.perf_counter(), time.process_time()
            metric, state = prep.run()
            runs.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    hwm = _status_mb("VmHWM")
    out_file = Path(spec["inputs_dir"]) / f"out_{spec['tag']}.npz"
    np.savez(out_file, metric=np.asarray(metric),
             state=np.zeros(0) if state is None else np.asarray(state))
    return {
        "compile_s": prep.compile_s, "runs_s": runs, "cpus_s": cpus,
        "run_s": statistics.median(runs), "cpu_s": statistics.median(cpus),
        "peak_mb": (hwm - rss0) if reset else None, "hwm_mb": hwm, "rss_before_runs_mb": rss0,
        "xla_temp_mb": prep.xla_temp_mb, "xla_temp_fwd_mb": prep.xla_temp_fwd_mb,
        "out_file": str(out_file),
    }


# ----------------------------------------------------------------------------- driver


def _spawn(spec, env_extra, timeout):
    env = dict(os.environ)
    env.update(dict(env_extra))
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker",
                           json.dumps(spec)], env=env, capture_output=True, text=True,
                          timeout=timeout)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
    raise RuntimeError(f"worker failed (rc {proc.returncode}): " + " | ".join(tail))


def _available(method):
    if method.requires is None:
        return None
    try:
        __import__(method.requires)
    except ImportError:
        return f"skipped: {method.requires} not installed (pip install '.[bench]')"
    return None


def measure(a):
    """Run every requested row; returns the run record (rows, machine, checks)."""
    from report import machine_info

    wl_fn = WORKLOADS[a.workload]
    config = {"duration": a.duration, "dt": a.dt, "settle": a.settle}
    if a.qc_overrides:  # quarter-car preset fields (tire_lift_off, end_stops, ...)
        if a.workload != "quarter_car":
            raise SystemExit("--qc-overrides applies to the quarter_car workload only")
        config["overrides"] = a.qc_overrides
    if a.workload == "tracked":
        config["unit"] = a.tracked_unit
    wl = wl_fn(**config)
    names = list(wl.methods) if a.methods is None else a.methods
    unknown = [m for m in names if m not in wl.methods]
    if unknown:
        raise SystemExit(f"unknown methods {unknown}; allowed: {list(wl.methods)}")
    a = _resolve_defaults(a, wl)
    skipped = _sizes_too_big(a, wl)
    b_max = max([*a.sizes, *a.grad_sizes, *(a.layout_sizes if wl.layouts else ()),
                 a.curve_seeds if a.curve else 0, a.ivp_seeds])
    record = {"workload": wl.name, "description": wl.description, "config": config,
              "n_steps": wl.n_steps, "command": " ".join([Path(sys.executable).name,
                                                          *sys.argv]),
              "machine": machine_info(), "rows": [], "grad_rows": [], "curve": [],
              "metric": wl.metric, "design": list(wl.design), "layout_rows": [],
              "skipped_sizes": skipped}
    tmp = tempfile.mkdtemp(prefix="trackjax_bench_")
    t0 = time.perf_counter()
    inputs = wl.make_inputs(b_max)
    record["inputs_s"] = time.perf_counter() - t0
    for k, v in inputs.items():
        np.save(Path(tmp) / f"input_{k}.npy", v)
    del inputs
    print(f"inputs: {b_max} seeds x {2 * wl.n_steps + 1} half-steps in "
          f"{record['inputs_s']:.1f} s -> {tmp}", flush=True)
    tag = iter(range(10**6))

    def row(kind, method, b, cfg, chunk=None, repeats=a.repeats, layout=None):
        spec = {"workload": a.workload, "config": cfg, "kind": kind, "method": method.name,
                "B": b, "repeats": repeats, "inputs_dir": tmp, "chunk": chunk,
                "tag": next(tag), "layout": layout}
        res = {"method": method.name, "family": method.family, "B": b, "kind": kind,
               "chunk": chunk, "duration": cfg["duration"], "rtol": method.rtol,
               "layout": layout,
               "state_rtol": method.state_rtol, "per_seed": method.per_seed}
        skip = _available(method)
        if skip:
            res["error"] = skip
            print(f"  {method.name:28s} B={b:<5d} {skip}", flush=True)
            return res
        try:
            if a.in_process and not method.env:
                res.update(run_row(spec))
                res["peak_mb"] = None  # shared process: not the row's own peak
            else:
                res.update(_spawn(spec, method.env, a.timeout))
        except Exception as exc:  # keep going; the row shows the failure
            res["error"] = f"failed: {exc}"
        print(f"  {method.name:28s} B={b:<5d} " + (res.get("error") or
              f"compile {res['compile_s']:6.2f} s  run {res['run_s']:8.3f} s  "
              f"cpu {res['cpu_s']:8.3f} s  peak {_mb(res['peak_mb'])} MB"),
              flush=True)
        return res

    if "solve_ivp" in names:
        k = min(a.ivp_seeds, b_max)
        res = row("forward", wl.methods["solve_ivp"], k, config)
        record["ivp"] = res
    for b in a.sizes:
        for name in names:
            if name != "solve_ivp":
                record["rows"].append(row("forward", wl.methods[name], b, config))
    for b in a.grad_sizes:
        for chunk in (None, _best_chunk(wl.n_steps)):
            record["grad_rows"].append(row("gradient", wl.gradient(chunk), b, config, chunk))
    for b in (a.layout_sizes if wl.layouts else ()):
        for lay in wl.layouts:
            chunk = _best_chunk(wl.n_steps)
            for kind in ("forward", "gradient"):
                m = wl.layout_method(lay, kind, chunk)
                record["layout_rows"].append(row("layout_" + kind, m, b, config, chunk,
                                                 layout=lay))
    if a.curve:
        for d in a.curve_durations:
            # same settling fraction as the main run (DLC only; memory does not depend on it)
            cfg = dict(config, duration=d, settle=a.settle * d / a.duration)
            n = int(round(d / a.dt))
            for chunk in (None, _best_chunk(n)):
                same = [r for r in record["grad_rows"] if r["B"] == a.curve_seeds
                        and r["duration"] == d and r["chunk"] == chunk]
                record["curve"].append(dict(same[0]) if same else
                                       row("gradient", wl.gradient(chunk), a.curve_seeds, cfg,
                                           chunk, repeats=1))
                record["curve"][-1]["n_steps"] = n
    if a.sharding_check and wl.name == "quarter_car":  # the tracked rows are checked row by row
        record["sharding"] = _sharding_check(a)
    record["inputs_dir"] = tmp
    return record


WORKLOAD_DEFAULTS = {
    # the tracked gradient without checkpointing stores every RK4 stage of 6 HPS units:
    # ~40 GB at B = 1024 x 10 s, so its memory curve runs at B = 64
    "tracked": {"curve_seeds": 64},
}
"""Per-workload defaults of options left unset on the command line."""


def _resolve_defaults(a, wl):
    a = argparse.Namespace(**vars(a))
    for key, val in WORKLOAD_DEFAULTS.get(a.workload, {}).items():
        if getattr(a, key) is None:
            setattr(a, key, val)
    if a.curve_seeds is None:
        a.curve_seeds = 1024
    return a


INPUT_MEMORY_FACTOR = 4.0
"""Sizes whose inputs times this (the worker's copy, device copies, strided views) exceed
MemAvailable are dropped from every row (reported as skipped sizes)."""


def _sizes_too_big(a, wl):
    """Drop the B values whose inputs cannot fit in memory; returns the dropped ones."""
    avail = _mem_available_mb()
    if avail is None:
        return []
    per_seed = sum(v.nbytes for v in wl.make_inputs(1).values()) / 2**20
    limit = avail / (INPUT_MEMORY_FACTOR * per_seed)
    dropped = sorted({b for b in [*a.sizes, *a.grad_sizes] if b > limit})
    if dropped:
        print(f"skipping B = {dropped}: inputs {per_seed:.1f} MB/seed x {INPUT_MEMORY_FACTOR:g} "
              f"> {avail:.0f} MB available", flush=True)
        a.sizes = [b for b in a.sizes if b <= limit]
        a.grad_sizes = [b for b in a.grad_sizes if b <= limit]
        if a.curve and a.curve_seeds > limit:
            a.curve = False
    return [{"B": b, "reason": f"inputs {per_seed:.1f} MB/seed x {INPUT_MEMORY_FACTOR:g} > "
             f"{avail:.0f} MB available"} for b in dropped]


def _mb(x):
    return "     n/a" if x is None else f"{x:8.1f}"


def _best_chunk(n):
    from trackjax.simulate import best_chunk

    return best_chunk(n)


def _sharding_check(a):
    env = dict(os.environ)
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    dur = min(a.duration, 0.5)
    proc = subprocess.run([sys.executable, str(HERE / "sharding.py"), "--check", "--seeds", "6",
                           "--duration", str(dur)], env=env, capture_output=True, text=True,
                          timeout=a.timeout)
    for line in proc.stdout.splitlines():
        if line.startswith("SHARDING "):
            info = json.loads(line[len("SHARDING "):])
            info["ok"] = proc.returncode == 0
            print(f"  sharding check: {info}", flush=True)
            return info
    return {"ok": False, "error": (proc.stderr or proc.stdout)[-500:]}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workload", default="quarter_car", choices=[*sorted(WORKLOADS), "all"])
    ap.add_argument("--quick", action="store_true",
                    help="tiny run for the smoke test: B=2, 0.2 s, settle 0.05 s")
    ap.add_argument("--sizes", type=_ints, default=[1, 64, 1024, 8192])
    ap.add_argument("--grad-sizes", type=_ints, default=[1, 64, 1024])
    ap.add_argument("--methods", type=lambda s: s.split(","), default=None)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ivp-seeds", type=int, default=3)
    ap.add_argument("--curve-seeds", type=int, default=None,
                    help="B of the memory curve (default 1024; tracked: 64)")
    ap.add_argument("--layout-sizes", type=_ints, default=[64],
                    help="B of the state-layout rows (tracked vehicle; '' for none)")
    ap.add_argument("--curve-durations", type=_floats, default=[0.5, 1.0, 2.0, 5.0, 10.0])
    ap.add_argument("--no-curve", dest="curve", action="store_false")
    ap.add_argument("--no-sharding-check", dest="sharding_check", action="store_false")
    ap.add_argument("--in-process", action="store_true",
                    help="run rows in this process (faster; no per-row peak memory)")
    ap.add_argument("--out-dir", type=Path, default=HERE)
    ap.add_argument("--update-readme", action="store_true",
                    help="replace the results section of benchmarks/README.md")
    ap.add_argument("--timeout", type=float, default=3600.0)
    ap.add_argument("--qc-overrides", type=_overrides, default={},
                    help="quarter-car preset fields, e.g. 'tire_lift_off=False,end_stops=False' "
                         "(seed 003 as written: linear tyre, no end stops)")
    ap.add_argument("--tracked-unit", default="default", choices=[*TRACKED_UNITS, "both"],
                    help="HPS unit of the tracked workload: trackjax's default unit (oil column, "
                         "cavitation, thermal gas), the paper's (PAPER_AS_WRITTEN; results in "
                         "OUT_DIR/paper_unit), or both in one run with a per-seed-step "
                         "comparison (OUT_DIR/tracked_unit_comparison.md)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.quick:  # options given explicitly on the command line keep their values
        for key, val in QUICK.items():
            if getattr(a, key) == ap.get_default(key):
                setattr(a, key, val)
    return a


QUICK = {"sizes": [2], "grad_sizes": [2], "duration": 0.2, "settle": 0.05, "ivp_seeds": 1,
         "curve_seeds": 2, "curve_durations": [0.2], "layout_sizes": [2]}
"""What ``--quick`` sets (the smoke test's size)."""


def _overrides(s):
    """'k=v,k2=v2' -> {k: literal v} (Python literals: True, 1e-3, ...)."""
    import ast

    out = {}
    for item in filter(None, s.split(",")):
        key, _, val = item.partition("=")
        out[key.strip()] = ast.literal_eval(val.strip())
    return out


def _ints(s):
    return [int(x) for x in s.split(",") if x]


def _floats(s):
    return [float(x) for x in s.split(",") if x]


def main(argv=None):
    a = parse_args(argv)
    if a.worker is not None:
        print("RESULT " + json.dumps(run_row(json.loads(a.worker))), flush=True)
        return 0
    import jax

    jax.config.update("jax_enable_x64", True)
    from report import check_and_report

    rc = 0
    for name in (sorted(WORKLOADS) if a.workload == "all" else [a.workload]):
        if name != "tracked":
            record = measure(argparse.Namespace(**dict(vars(a), workload=name)))
            rc |= check_and_report(record, a.out_dir, update_readme=a.update_readme)
            continue
        units = ["paper", "default"] if a.tracked_unit == "both" else [a.tracked_unit]
        records = {}
        for unit in units:
            print(f"tracked workload, {TRACKED_UNIT_LABELS[unit]}", flush=True)
            record = measure(argparse.Namespace(**dict(vars(a), workload=name,
                                                       tracked_unit=unit)))
            record["tracked_unit"] = unit
            paper = unit == "paper"
            rc |= check_and_report(record, a.out_dir / "paper_unit" if paper else a.out_dir,
                                   update_readme=a.update_readme and not paper)
            records[unit] = record
        if len(records) == 2:
            _tracked_unit_comparison(records, a.out_dir)
    return rc


def _tracked_unit_comparison(records, out_dir):
    """Per seed-step cost of every row, paper unit ("before") vs default unit ("after"),
    from one harness run; writes OUT_DIR/tracked_unit_comparison.{md,json}."""
    rows = []
    for unit, rec in records.items():
        n = rec["n_steps"]
        for r in rec["rows"]:
            if "run_s" in r:
                rows.append({"unit": unit, "method": r["method"], "B": r["B"],
                             "us_per_seed_step": 1e6 * r["run_s"] / (r["B"] * n),
                             "cpu_us_per_seed_step": 1e6 * r["cpu_s"] / (r["B"] * n),
                             "dev": r.get("dev"), "ok": r.get("ok")})

    def get(unit, method, b, key="us_per_seed_step"):
        return next((r[key] for r in rows if (r["unit"], r["method"], r["B"]) == (unit, method,
                                                                                     b)), None)

    def f(x, fmt="{:.3g}"):
        return "—" if x is None else fmt.format(x)

    lines = ["| method | B | paper unit µs/seed-step (before) | default unit µs/seed-step "
             "(after) | after / before | paper cpu µs | default cpu µs |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    keys = sorted({(r["B"], r["method"]) for r in rows})
    for b, m in keys:
        t0, t1 = get("paper", m, b), get("default", m, b)
        lines.append(f"| {m} | {b} | {f(t0)} | {f(t1)} | "
                     f"{f(t1 / t0 if t0 and t1 else None, '{:.2f}×')} | "
                     f"{f(get('paper', m, b, 'cpu_us_per_seed_step'))} | "
                     f"{f(get('default', m, b, 'cpu_us_per_seed_step'))} |")
    lines += ["", "| B | unit | trackjax-f64 / numba, wall time (> 1: trackjax slower) | "
              "trackjax-f64 / numba, cpu time |", "|---:|---|---:|---:|"]
    ratios = {}
    for b in sorted({r["B"] for r in rows}):
        for unit in records:
            pair = []
            for key in ("us_per_seed_step", "cpu_us_per_seed_step"):
                tj, nb = get(unit, "trackjax-f64", b, key), get(unit, "numba", b, key)
                pair.append(tj / nb if tj and nb else None)
            ratios[f"{unit}, B={b}"] = {"wall": pair[0], "cpu": pair[1]}
            lines.append(f"| {b} | {unit} | {f(pair[0], '{:.2f}×')} | {f(pair[1], '{:.2f}×')} |")
    rec = records["default"]
    md = ("### Tracked vehicle: paper unit (before) vs default unit (after), one run\n\n"
          f"- command: `{rec['command']}`\n- {rec['n_steps']} steps; µs per seed-step = "
          "run s (median wall time) / (B × steps) × 1e6 (cpu: CPU time of all threads)\n"
          "- load average (1 min) at the start / end: "
          f"{(records['paper']['machine'].get('loadavg_start') or [math.nan])[0]:.3g} / "
          f"{(rec['machine'].get('loadavg_end') or [math.nan])[0]:.3g} on "
          f"{rec['machine'].get('cores', '?')} cores\n\n" + "\n".join(lines) + "\n")
    out_dir = Path(out_dir)
    (out_dir / "tracked_unit_comparison.md").write_text(md)
    (out_dir / "tracked_unit_comparison.json").write_text(json.dumps(
        {"command": rec["command"], "n_steps": rec["n_steps"], "rows": rows,
         "trackjax_over_numba": ratios}, indent=1))
    print(md)


if __name__ == "__main__":
    sys.exit(main())
