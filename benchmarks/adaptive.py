"""Adaptive reference solves: diffrax Tsit5 / Kvaerno5 against trackjax's fixed-step RK4.

    python benchmarks/adaptive.py [--duration 10] [--repeats 3] [--out benchmarks/adaptive]

One quarter car (seed003_truck, consistent strut), ISO 8608 class D at 10 m/s, one road
seed, ``duration`` s, float64. Every row integrates the same road: the fixed-grid road of
trackjax.road (the same q(t) for every dt), sampled at the row's grid. Columns: compile
time and run time (median of ``repeats`` after the compiling call, block_until_ready)
separately; step attempts (accepted/rejected) for the adaptive rows; vector-field
evaluations (counted on the host by trackjax.adaptive.count_rhs_evaluations in a
separate, untimed run; RK4: 4 per step); the largest deviation of z_b, z_a [m] and v_a
[m/s] from the fine reference, RK4 at dt_ref = 0.125 ms, at the 1 ms instants.
The adaptive solves read the inputs stored at dt_ref (knots every 62.5 us), so that the
interpolated road is the fine reference's road to O(h^2) at the kinks.
Writes ``<out>_results.json`` (trackjax.write_json, with provenance) and ``<out>_results.md``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

import trackjax as tj  # noqa: E402
from trackjax.adaptive import count_rhs_evaluations, simulate_adaptive  # noqa: E402  (to be re-exported by trackjax)

DT_REF = 1.25e-4
DT_OUT = 1e-3
SIGNALS = ("z_b", "z_a", "v_a")


def timed(fn, *args, repeats):
    t0 = time.perf_counter()
    lowered = fn.lower(*args)
    compiled = lowered.compile()
    compile_s = time.perf_counter() - t0
    runs, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t0)
    return compile_s, statistics.median(runs), out


def deviation(ys, ref_ys, stride):
    return {k: float(jnp.max(jnp.abs(getattr(ys, k)[::stride] - getattr(ref_ys, k))))
            for k in SIGNALS}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="run length [s] (default 10)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per row (default 3)")
    ap.add_argument("--out", default="benchmarks/adaptive", help="output prefix")
    args = ap.parse_args(argv)
    model = tj.QuarterCar()
    p = tj.quarter_car_preset(strut="consistent")
    key = jax.random.PRNGKey(0)

    def road(dt):
        r = tj.quarter_car_road(key, "D", 10.0, args.duration, dt,
                                contact_length=p.tire_contact_length)
        return tj.RoadInput(jnp.asarray(r.q), jnp.asarray(r.qdot))

    u_ref = road(DT_REF)
    stride_out = int(round(DT_OUT / DT_REF))

    def rk4(dt):
        k = int(round(DT_OUT / dt))
        return jax.jit(lambda pp, uu: tj.simulate(model, pp, uu, dt, keep_states=True,
                                                  save_every=k, check_dt=False))

    rows = []
    c, r, ref = timed(rk4(DT_REF), p, u_ref, repeats=args.repeats)
    n_ref = int(round(args.duration / DT_REF))
    rows.append(dict(solver="trackjax RK4 (reference)", setting=f"dt = {DT_REF * 1e3:g} ms",
                     compile_s=c, run_s=r, steps=n_ref, rejected=0, rhs_evals=4 * n_ref,
                     deviation={k: 0.0 for k in SIGNALS}))
    for dt in (1e-3, 5e-4):
        c, r, sol = timed(rk4(dt), p, road(dt), repeats=args.repeats)
        n = int(round(args.duration / dt))
        rows.append(dict(solver="trackjax RK4", setting=f"dt = {dt * 1e3:g} ms", compile_s=c,
                         run_s=r, steps=n, rejected=0, rhs_evals=4 * n,
                         deviation=deviation(sol.ys, ref.ys, 1)))
    for method, rtol in (("tsit5", 1e-6), ("tsit5", 1e-8), ("kvaerno5", 1e-6),
                         ("kvaerno5", 1e-8)):
        atol = rtol * 1e-2
        kw = dict(method=method, rtol=rtol, atol=atol, keep_states=True,
                  save_every=stride_out, max_steps=2_000_000)
        fn = jax.jit(lambda pp, uu, kw=kw: simulate_adaptive(model, pp, uu, DT_REF, **kw))
        c, r, sol = timed(fn, p, u_ref, repeats=args.repeats)
        _, evals = count_rhs_evaluations(model, p, u_ref, DT_REF, **kw)
        s = sol.solver
        rows.append(dict(solver=f"diffrax {method.capitalize()}",
                         setting=f"rtol = {rtol:g}, atol = {atol:g}", compile_s=c, run_s=r,
                         steps=int(s["num_steps"]), rejected=int(s["num_rejected_steps"]),
                         rhs_evals=evals, deviation=deviation(sol.ys, ref.ys, 1)))
        print(rows[-1], flush=True)

    machine = (f"{platform.processor() or platform.machine()}, {jax.device_count()} "
               f"{jax.default_backend()} device(s), jax {jax.__version__}")
    result = dict(workload=f"quarter car seed003_truck consistent strut, ISO D, 10 m/s, "
                           f"{args.duration:g} s, float64", machine=machine, rows=rows)
    tj.write_json(f"{args.out}_results.json", result, digits=4)
    lines = [f"Workload: {result['workload']}. Machine: {machine}.", "",
             "| solver | setting | compile s | run s | steps (rejected) | rhs evals | "
             "max dev z_b [m] | max dev z_a [m] | max dev v_a [m/s] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for row in rows:
        d = row["deviation"]
        lines.append(f"| {row['solver']} | {row['setting']} | {row['compile_s']:.2f} | "
                     f"{row['run_s']:.3f} | {row['steps']} ({row['rejected']}) | "
                     f"{row['rhs_evals']} | {d['z_b']:.1e} | {d['z_a']:.1e} | "
                     f"{d['v_a']:.1e} |")
    tj.write_text(f"{args.out}_results.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
