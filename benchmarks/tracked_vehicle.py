"""Benchmark: the in-plane tracked vehicle (seed 001), forward and reverse mode.

    python benchmarks/tracked_vehicle.py                      # 256 seeds x 10 s, f64 + f32
    python benchmarks/tracked_vehicle.py --seeds 8 --duration 1 --repeats 1   # quick
    python benchmarks/tracked_vehicle.py --unit paper         # the paper's stateless unit

Workload: preset ``han2017_vehicle`` (6 road-wheel stations, HPS units on trailing arms,
track tension and jumping span; ``--unit default``: trackjax's default unit with oil column,
cavitation floor and thermal gas, ``--unit paper``: PAPER_AS_WRITTEN), one ISO 8608
class E road per seed at 47 km/h (road.profile_spectral through the track filter,
inplane_inputs), 10 s at dt = 1 ms (N = 10 000 RK4 steps), outputs every 5 steps, first
1 s discarded. Objective per seed:
J = D_rms/(58/3 mm) + F_rms/(W/3) + W_rms/(50/3 mm), the seed-001 Table 1 ratios (mean over
wheels of the first two), averaged over seeds. Rows:

* forward: ``jit(vmap(J))`` over the seeds at the nominal design;
* gradient: ``jit(grad(mean J))`` w.r.t. (p0, tube diameter, p_T) in reverse mode, with
  two-level checkpointing ``simulate(..., checkpoint_chunk=best_chunk(N))``.

Timing (DESIGN.md item 10): compile time (``jit(f).lower(...).compile()``) separately, then
the median of ``--repeats`` runs, each ended by ``block_until_ready``; float64 and float32
(parameters, inputs and state cast by simulate's ``dtype``). The seed axis is split over
the CPU devices (one per core, ``--devices``). Writes benchmarks/tracked_vehicle_results.json
with the machine, its load averages before and after, and every number.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import jax


def _args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=256)
    ap.add_argument("--duration", type=float, default=10.0, help="[s]")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of the forward row")
    ap.add_argument("--grad-repeats", type=int, default=1, help="timed runs of the gradient")
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--unit", default="default", choices=("default", "paper"),
                    help="HPS unit: trackjax's default or the paper's (PAPER_AS_WRITTEN)")
    ap.add_argument("--out", default=str(Path(__file__).with_name("tracked_vehicle_results.json")))
    return ap.parse_args(argv)


ARGS = _args(sys.argv[1:] if __name__ == "__main__" else [])
jax.config.update("jax_num_cpu_devices", ARGS.devices)
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import trackjax as tj  # noqa: E402

MODEL = tj.InplaneModel()
DT, SAVE, SETTLE, SPEED, DX = 1e-3, 5, 1.0, 47 / 3.6, 0.03


def make_inputs(params, n_seeds, duration):
    n = int(round(duration / DT))
    x = np.asarray(params.stations)
    length = SPEED * duration + float(x[0] - x[-1]) + 0.2
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(0), i))(jnp.arange(n_seeds))
    z = jax.vmap(lambda k: tj.profile_spectral(k, "E", length, DX))(keys)
    u = jax.jit(jax.vmap(lambda zz: tj.inplane_inputs(params, zz, DX, SPEED, DT, n)))(z)
    return jax.tree_util.tree_map(np.asarray, u), n


def objective(base, theta, u, n, dtype, chunk):
    p = tj.replace(base, {
        "suspension.unit.p0": theta[0],
        "suspension.unit.tube_diameter": theta[1],
        "track.tension_pressure": theta[2],
    })
    k0 = int(round(SETTLE / (DT * SAVE)))
    sol = tj.simulate(MODEL, p, u, DT, outputs=("gap", "wheel_force_dyn", "span_jump"),
                      save_every=SAVE, checkpoint_chunk=chunk, dtype=dtype)
    o, load = sol.out, sol.prepared.static.wheel_load  # the run's own static solve

    def rms(x):
        return jnp.sqrt(jnp.mean(x[k0:] ** 2, axis=0))

    return (jnp.mean(rms(o["gap"])) / (0.058 / 3)
            + jnp.mean(rms(o["wheel_force_dyn"]) / (load.astype(o["gap"].dtype) / 3))
            + rms(o["span_jump"]) / (0.05 / 3))


def shard(tree):
    """Seeds split over the devices (``trackjax.shard_seeds``) when B divides evenly; else
    one device (padding would change the mean over seeds)."""
    devs = jax.devices()
    if len(devs) < 2 or ARGS.seeds % len(devs):
        return jax.device_put(tree)
    return tj.shard_seeds(tree, tj.seed_mesh(devs))[0]


def _time(compiled, args, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), times, out


def main():
    load0 = os.getloadavg()
    unit_fields = tj.PAPER_AS_WRITTEN if ARGS.unit == "paper" else {}
    base = tj.inplane_preset(
        "han2017_vehicle", overrides={f"suspension.unit.{k}": v for k, v in unit_fields.items()})
    u_np, n = make_inputs(base, ARGS.seeds, ARGS.duration)
    chunk = tj.best_chunk(n)
    rows = []
    for name in ARGS.dtypes.split(","):
        dtype = {"float64": jnp.float64, "float32": jnp.float32}[name]
        theta = jnp.asarray([6.8e6, 6e-3, 6.2e6], dtype=dtype)
        u = shard(jax.tree_util.tree_map(lambda a, dt=dtype: jnp.asarray(a, dt), u_np))

        def fwd(th, uu, dtype=dtype):
            return jax.vmap(lambda x: objective(base, th, x, n, dtype, None))(uu)

        def grad(th, uu, dtype=dtype):
            f = lambda t: jnp.mean(jax.vmap(lambda x: objective(base, t, x, n, dtype, chunk))(uu))
            return jax.value_and_grad(f)(th)

        for kind, fn, reps in (("forward", fwd, ARGS.repeats), ("gradient", grad,
                                                                ARGS.grad_repeats)):
            t0 = time.perf_counter()
            compiled = jax.jit(fn).lower(theta, u).compile()
            t_compile = time.perf_counter() - t0
            mem = compiled.memory_analysis()
            med, times, out = _time(compiled, (theta, u), reps)
            row = {"dtype": name, "kind": kind, "compile_s": t_compile, "run_s": med,
                   "runs_s": times, "steps_per_s": ARGS.seeds * n / med,
                   "xla_temp_mb": getattr(mem, "temp_size_in_bytes", 0) / 1e6,
                   "load_avg": os.getloadavg()}
            if kind == "forward":
                row["J_mean"] = float(jnp.mean(out))
            else:
                row["J_mean"], row["grad"] = float(out[0]), [float(g) for g in out[1]]
                row["grad_names"] = ["p0 [1/Pa]", "tube_diameter [1/m]", "p_T [1/Pa]"]
            rows.append(row)
            print(f"{name:8s} {kind:9s} compile {t_compile:7.1f} s  run {med:8.2f} s  "
                  f"({row['steps_per_s'] / 1e6:.3f} M seed-steps/s)  J = {row['J_mean']:.5g}"
                  + (f"  grad = {row['grad']}" if kind == "gradient" else ""), flush=True)
    for r in rows:
        if r["kind"] == "gradient":
            f = next(x for x in rows if x["dtype"] == r["dtype"] and x["kind"] == "forward")
            r["grad_over_forward"] = r["run_s"] / f["run_s"]
    res = {"workload": {"preset": "han2017_vehicle", "unit": ARGS.unit, "seeds": ARGS.seeds,
                        "duration_s": ARGS.duration, "dt_s": DT, "n_steps": n,
                        "checkpoint_chunk": chunk, "road": "ISO 8608 class E, 47 km/h",
                        "save_every": SAVE},
           "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                       "devices": len(jax.devices()), "jax": jax.__version__,
                       "load_avg_before": load0, "load_avg_after": os.getloadavg()},
           "rows": rows}
    tj.write_json(ARGS.out, res, indent=1)
    print(f"written: {ARGS.out}")


if __name__ == "__main__":
    main()
