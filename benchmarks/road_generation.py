"""Cost of road generation next to the simulation it feeds (trackjax/road.py).

    python benchmarks/road_generation.py [--seeds 1024] [--duration 10] [--road-file FILE]

Times, for B seeds of the Monte Carlo workload (seed 003 eq. 17 road, class C, 40 km/h,
dx = v dt/2, dt = 1 ms): the profiles alone, profiles + ``wheel_inputs`` (the road
inputs), ``simulate`` alone on precomputed inputs, and road + simulate fused in one
``jit(vmap)`` (what ``trackjax.montecarlo`` runs). ``--road-file`` loads
``profile_filtered_noise`` and ``wheel_inputs`` from another copy of road.py, e.g. the
previous version for a before/after comparison::

    git show HEAD:trackjax/road.py > /tmp/road_before.py
    python benchmarks/road_generation.py --road-file /tmp/road_before.py

Wall time (median) and CPU time of all threads (median), after one warm-up call.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import statistics
import time
import types


def _timed(fn, arg, repeats):
    import jax

    jax.block_until_ready(fn(arg))
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(arg))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1024)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--road-file", default=None)
    a = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import trackjax as tj

    if a.road_file:
        spec = importlib.util.spec_from_file_location("road_under_test", a.road_file)
        road = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(road)
        road_file = a.road_file
    else:  # trackjax's own road functions
        road = types.SimpleNamespace(profile_filtered_noise=tj.profile_filtered_noise,
                                     wheel_inputs=tj.wheel_inputs)
        road_file = inspect.getsourcefile(tj.profile_filtered_noise)
    speed, dt = 40 / 3.6, 1e-3
    n = int(round(a.duration / dt))
    dx = 0.5 * speed * dt
    length = speed * a.duration + dx
    params = tj.quarter_car_preset(strut="model1")
    keys = jax.random.split(jax.random.PRNGKey(0), a.seeds)

    def profile(k):
        return road.profile_filtered_noise(k, "C", speed, length, dx)

    def inputs(k):
        return road.wheel_inputs(profile(k), dx, speed, dt, n)

    def sim(r):
        return tj.simulate(tj.QuarterCar(), params, r, dt,
                           outputs=("tire_force",)).out["tire_force"]

    def fused(k):
        return jnp.sqrt(jnp.mean(sim(inputs(k)) ** 2))

    pre = jax.jit(jax.vmap(inputs))(keys)
    rows = [("profiles", jax.jit(jax.vmap(profile)), keys),
            ("road inputs (profiles + wheel_inputs)", jax.jit(jax.vmap(inputs)), keys),
            ("simulate on precomputed inputs", jax.jit(jax.vmap(sim)), pre),
            ("road + simulate fused", jax.jit(jax.vmap(fused)), keys)]
    print(f"road.py: {road_file}; B = {a.seeds}, N = {n}")
    print("| stage | run s (wall) | cpu s |\n|---|---:|---:|")
    for name, fn, arg in rows:
        w, c = _timed(fn, arg, a.repeats)
        print(f"| {name} | {w:.3f} | {c:.3f} |", flush=True)


if __name__ == "__main__":
    main()
