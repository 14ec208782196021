"""What a benchmark workload is: :class:`Workload`, its :class:`Method` rows, and the
trackjax rows every workload shares (plain, chunked, seed-sharded; float64 and float32).

A *workload* is one function returning a :class:`Workload`: how to make the inputs for B
seeds (numpy arrays on the half-step grid, made once per run and shared by every method),
the methods that compute the per-seed metric from them, and the trackjax gradient.
Methods a model has no hand-written baseline for are simply absent from its ``methods``.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = [
    "MEMORY_SHARE",
    "Method",
    "Prepared",
    "SkipRow",
    "Workload",
    "check_memory",
    "jax_forward_method",
    "mem_available_mb",
    "method_table",
    "xla_temp_mb",
]


class SkipRow(Exception):
    """Raised by a set-up that cannot run on this machine (e.g. not enough memory)."""


def mem_available_mb():
    """MemAvailable of /proc/meminfo [MB], or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def xla_temp_mb(compiled):
    """XLA's temporary buffers of a compiled program [MB] (None where not reported)."""
    try:
        return compiled.memory_analysis().temp_size_in_bytes / 2**20
    except Exception:  # not every backend reports it
        return None


MEMORY_SHARE = 0.6
"""A gradient whose XLA temp exceeds this share of MemAvailable is skipped (not run)."""


def check_memory(compiled):
    """Raise :class:`SkipRow` when the compiled program's XLA temp does not fit."""
    temp, avail = xla_temp_mb(compiled), mem_available_mb()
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
    """What the runner needs to know about one model (see the module docstring).

    layouts / layout_method: state layouts of the scan carry compared by extra rows
    (``--layout-sizes``); carry_leaves(layout) -> number of leaves of that carry.
    """

    name: str
    metric: str
    dt: float
    n_steps: int
    make_inputs: Callable  # B -> dict of numpy arrays, each (B, 2N+1, ...)
    methods: dict  # name -> Method
    reference: str  # method name whose results the others are checked against
    gradient: Callable  # checkpoint chunk (int or None) -> Method (run -> (grad, None))
    design: tuple  # names of the design parameters of the gradient
    jax_per_seed: Callable  # dtype -> (fn(params, inputs_of_one_seed) -> (metric, state), params)
    description: str = ""
    layouts: tuple = ()
    layout_method: Callable | None = None  # (layout, "forward"|"gradient", chunk) -> Method
    carry_leaves: Callable | None = None  # layout -> leaves of the scan carry


def jax_forward_method(per_seed, dtype, sharded=False, chunk=None):
    """trackjax ``jit(vmap(per-seed fn))`` on one device, or seed-sharded over all devices
    (``trackjax.many`` over ``trackjax.seed_mesh()``), or (chunk)
    ``jit(lax.map(fn, batch_size=chunk))``: a loop over vmapped seed chunks."""

    def setup(inputs):
        import jax

        import trackjax as tj

        fn, params = per_seed(dtype)
        host = {k: np.asarray(v, dtype=dtype) for k, v in inputs.items()}
        b = next(iter(host.values())).shape[0]
        if sharded:  # shard_map over the devices; with chunk, lax.map chunks on each
            mesh = tj.seed_mesh()
            placed, b = tj.shard_seeds(host, mesh)
            f = tj.many(fn, sharding=mesh, batch_size=chunk)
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

        return Prepared(run, compile_s, xla_temp_mb(compiled))

    return setup


def method_table(per_seed, ivp_setup, numpy_setup, numba_setup, ivp_rtol, f32_rtol,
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
        "trackjax-f64": Method("trackjax-f64", jax_forward_method(per_seed, np.float64),
                               "jax", 1e-6, 1e-6),
        "trackjax-f32": Method("trackjax-f32", jax_forward_method(per_seed, np.float32),
                               "jax", f32_rtol, f32_rtol),
    }
    precisions = (("64", np.float64, 1e-6), ("32", np.float32, f32_rtol))
    for bits, dtype, tol in precisions:
        name = f"trackjax-f{bits} chunked 1024"
        methods[name] = Method(name, jax_forward_method(per_seed, dtype, chunk=1024), "jax",
                               tol, tol)
    if ncores > 1:
        for bits, dtype, tol in precisions:
            name = f"trackjax-f{bits} sharded x{ncores}"
            methods[name] = Method(name, jax_forward_method(per_seed, dtype, True), "jax",
                                   tol, tol, env=shard_env)
            if sharded_chunked:
                name = f"trackjax-f{bits} sharded x{ncores} chunked 1024"
                methods[name] = Method(name, jax_forward_method(per_seed, dtype, True, 1024),
                                       "jax", tol, tol, env=shard_env)
    return methods
