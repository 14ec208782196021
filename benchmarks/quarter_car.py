"""Quarter-car benchmark: B road seeds x 10 s at 1 kHz (RK4), forward and gradient.

    python benchmarks/quarter_car.py [--seeds 1024] [--duration 10] [--repeats 3]

Reports compile time and run time (median of ``repeats`` after warm-up, with
``block_until_ready``) separately, in float64 and float32, for
(a) the forward Monte Carlo (mean DLC over B seeds) and
(b) its reverse-mode gradient w.r.t. (p0, a13) of the Model-1 strut, with two-level
    checkpointing (chunks of ~sqrt(N) steps).
Throughput is in seed-steps per second. The full side-by-side comparison against scipy,
numpy and numba is benchmarks/harness.py.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

import trackjax as tj  # noqa: E402


def timed(fn, *args, repeats=3):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    return compile_s, statistics.median(runs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1024)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    n = int(round(a.duration / a.dt))
    chunk = tj.best_chunk(n)
    base = tj.quarter_car_preset(strut="model1")
    l_c = float(base.tire_contact_length)  # static: the road's contact filter window
    keys = jax.random.split(jax.random.PRNGKey(0), a.seeds)
    rows = []
    for dtype in (jnp.float64, jnp.float32):
        def mean_dlc(theta, keys, ckpt=None, dtype=dtype):
            st = dataclasses.replace(base.strut, p0=theta[0], a13=theta[1])
            p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype),
                                       dataclasses.replace(base, strut=st))

            def one(k):
                return tj.quarter_car_road_metrics(p, k, "C", 40 / 3.6, duration=a.duration,
                                                   dt=a.dt, settle=1.0, checkpoint_chunk=ckpt,
                                                   contact_length=l_c, dtype=dtype)["dlc"]

            return jnp.mean(jax.vmap(one)(keys))

        theta = jnp.asarray([1.5e6, 7.5e-4], dtype)
        fwd = jax.jit(mean_dlc)
        grad = jax.jit(jax.grad(lambda th, k: mean_dlc(th, k, chunk)))
        for name, fn in (("forward", fwd), ("gradient (sqrt-N checkpoint)", grad)):
            c, r = timed(fn, theta, keys, repeats=a.repeats)
            rows.append({"dtype": jnp.dtype(dtype).name, "what": name, "seeds": a.seeds,
                         "steps": n, "compile_s": c, "run_s": r,
                         "seed_steps_per_s": a.seeds * n / r,
                         "ns_per_seed_step": r / (a.seeds * n) * 1e9})
            print(f"{rows[-1]['dtype']:8s} {name:30s} compile {c:7.2f} s  run {r:7.3f} s  "
                  f"{rows[-1]['ns_per_seed_step']:7.1f} ns/seed-step", flush=True)
    info = {"machine": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "jax": jax.__version__, "devices": [str(d) for d in jax.devices()], "rows": rows}
    if a.json:
        tj.write_json(a.json, info, indent=1)
    return info


if __name__ == "__main__":
    main()
