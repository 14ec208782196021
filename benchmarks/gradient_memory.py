"""Reverse-mode memory of a Monte Carlo objective vs run length.

Quarter car (preset ``seed003_truck``, Model-1 strut), B road seeds, ISO 8608 class C at
40 km/h (seed 003 eq. 17), RK4 at 1 kHz; objective = mean over seeds of the variance of
the tyre force after the first 10 % of the run (the DLC numerator, seed 003 eq. 18);
gradient w.r.t. (p0, a13, v0, a12). Three ways to feed and reduce the run, each plain
and with two-level checkpointing (chunks of best_chunk(N) ~ sqrt(N) steps):

* ``stored/stored``: roads stored on the half-step grid, the (N+1,) tyre force stored and
  reduced afterwards (what the harness' gradient row does);
* ``stored/running``: stored roads, the statistics accumulated in the loop carry
  (``simulate(..., running=...)``);
* ``stream/running``: the road generated inside the loop
  (``trackjax.road.filtered_noise_stream``: same process on nodes every 0.05 m with the
  tyre contact filter, a window of 2J + 1 raw samples and four filtered nodes kept) and the
  statistics in the carry: nothing in the program grows with N except the checkpoints.

Memory is XLA's buffer assignment of the compiled program
(``compiled.memory_analysis().temp_size_in_bytes``: all intermediate buffers, arguments
excluded; exact and noise-free, no run needed). The stored roads are arguments, so they
are not in these numbers; what the stored-road rows show on top of the stream rows is
the time-major copy of the inputs that ``lax.scan`` makes under ``vmap``.

    python benchmarks/gradient_memory.py                     # B = 1024, N = 1000 .. 10000
    python benchmarks/gradient_memory.py --seeds 8 --steps 200,400 --no-time   # smoke size
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONFIGS = ("stored/stored", "stored/running", "stream/running")


def build(n_seeds, n_steps, dt=1e-3, speed=40 / 3.6):
    import jax
    import jax.numpy as jnp

    import trackjax as tj

    model, base = tj.QuarterCar(), tj.quarter_car_preset(strut="model1")
    l_c = float(base.tire_contact_length)  # fixed-spacing road (ROAD_DX) + contact filter
    keys = jax.random.split(jax.random.PRNGKey(0), n_seeds)
    k0 = n_steps // 10
    theta = jnp.array([base.strut.p0, base.strut.a13, base.strut.v0, base.strut.a12])

    def grid_of(key):
        z, dx = tj.filtered_noise_stream_profile(key, "C", speed, dt, n_steps,
                                                 contact_length=l_c)
        return tj.wheel_inputs(z, dx, speed, dt, n_steps, x_start=dx)

    grids = jax.jit(jax.vmap(grid_of))(keys)

    def params(th):
        st = dataclasses.replace(base.strut, p0=th[0], a13=th[1], v0=th[2], a12=th[3])
        return dataclasses.replace(base, strut=st)

    def per_seed(config, chunk):
        feed, reduce = config.split("/")

        def f(th, key, grid):
            u = (tj.filtered_noise_stream(key, "C", speed, dt, n_steps, contact_length=l_c)
                 if feed == "stream" else grid)
            if reduce == "running":
                s = tj.simulate(model, params(th), u, dt, outputs=(), running=("tire_force",),
                                running_from=k0, checkpoint_chunk=chunk)
                return s.stats["tire_force"]["var"]
            s = tj.simulate(model, params(th), u, dt, outputs=("tire_force",),
                            checkpoint_chunk=chunk)
            return jnp.var(s.out["tire_force"][k0:])

        return f

    def objective(config, chunk):
        f = per_seed(config, chunk)
        return lambda th, k, g: jnp.mean(jax.vmap(lambda ki, gi: f(th, ki, gi))(k, g))

    return objective, theta, keys, grids, tj.best_chunk(n_steps)


def temp_mb(fn, *args):
    import jax

    t = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c.memory_analysis().temp_size_in_bytes / 1e6, time.perf_counter() - t, c


def measure(n_seeds, steps, timed_steps):
    import jax

    rows = []
    for n in steps:
        objective, theta, keys, grids, chunk = build(n_seeds, n)
        for config in CONFIGS:
            for ck in (None, chunk):
                obj = objective(config, ck)
                g_mb, g_compile, g_c = temp_mb(jax.grad(obj), theta, keys, grids)
                row = {"n_steps": n, "config": config, "checkpoint_chunk": ck,
                       "grad_temp_mb": g_mb, "grad_compile_s": g_compile}
                if ck is not None:  # the forward program does not depend on the chunking
                    f_mb, f_compile, f_c = temp_mb(obj, theta, keys, grids)
                    row |= {"forward_temp_mb": f_mb, "forward_compile_s": f_compile}
                if n == timed_steps and ck is not None:
                    for kind, c in (("forward", f_c), ("grad", g_c)):
                        jax.block_until_ready(c(theta, keys, grids))  # warm-up
                        ts = []
                        for _ in range(3):
                            t = time.perf_counter()
                            out = jax.block_until_ready(c(theta, keys, grids))
                            ts.append(time.perf_counter() - t)
                        row[f"{kind}_run_s"] = sorted(ts)[1]
                        row[f"{kind}_finite"] = bool(jax.numpy.all(jax.numpy.isfinite(out)))
                rows.append(row)
                print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                                  for k, v in row.items()}), flush=True)
    return rows


def table(rows, n_seeds):
    lines = [f"| N steps | feed / reduce | plain grad MB | √N grad MB | √N / plain | forward MB "
             f"(B = {n_seeds}) |", "|---:|---|---:|---:|---:|---:|"]
    by = {(r["n_steps"], r["config"], r["checkpoint_chunk"] is not None): r for r in rows}
    for n in sorted({r["n_steps"] for r in rows}):
        for config in CONFIGS:
            p, c = by[(n, config, False)], by[(n, config, True)]
            lines.append(f"| {n} | {config} | {p['grad_temp_mb']:.1f} | {c['grad_temp_mb']:.2f} "
                         f"| {100 * c['grad_temp_mb'] / p['grad_temp_mb']:.2f} % "
                         f"| {c['forward_temp_mb']:.2f} |")
    timed = [r for r in rows if "grad_run_s" in r]
    if timed:
        lines += ["", "| feed / reduce (√N) | N | forward run s | grad run s | grad / forward "
                  "| grad compile s |", "|---|---:|---:|---:|---:|---:|"]
        for r in timed:
            lines.append(f"| {r['config']} | {r['n_steps']} | {r['forward_run_s']:.2f} "
                         f"| {r['grad_run_s']:.2f} | {r['grad_run_s'] / r['forward_run_s']:.2f} "
                         f"| {r['grad_compile_s']:.1f} |")
    return "\n".join(lines) + "\n"


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for config, color in zip(CONFIGS, ("C0", "C1", "C2"), strict=True):
        for ck, style in ((False, "--"), (True, "-")):
            pts = sorted((r["n_steps"], r["grad_temp_mb"]) for r in rows
                         if r["config"] == config and (r["checkpoint_chunk"] is not None) == ck)
            ax.loglog(*zip(*pts, strict=True), style, color=color, marker="o",
                      label=f"{config}, {'√N checkpoint' if ck else 'plain'}")
    ax.set_xlabel("steps N (1 kHz)")
    ax.set_ylabel("gradient XLA temp [MB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1024)
    ap.add_argument("--steps", default="1000,2000,5000,10000")
    ap.add_argument("--timed-steps", type=int, default=10000)
    ap.add_argument("--no-time", action="store_true")
    ap.add_argument("--out-dir", default=str(HERE))
    a = ap.parse_args(argv)
    steps = [int(s) for s in a.steps.split(",") if s]
    if a.seeds < 1 or not steps or min(steps) < 10:
        ap.error("--seeds must be >= 1 and --steps a list of integers >= 10")
    import jax

    import trackjax as tj

    jax.config.update("jax_enable_x64", True)
    t0 = time.time()
    rows = measure(a.seeds, steps, None if a.no_time else a.timed_steps)
    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"seeds": a.seeds, "machine": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "jax": jax.__version__, "wall_s": time.time() - t0,
            "load_avg": os.getloadavg(), "date": time.strftime("%Y-%m-%dT%H:%M:%S")}
    tj.write_json(out / "gradient_memory.json", {"meta": meta, "rows": rows}, indent=1)
    (out / "gradient_memory.md").write_text(table(rows, a.seeds))
    figure(rows, out / "gradient_memory.png")
    print(table(rows, a.seeds))
    print(f"written: {out / 'gradient_memory.md'}, .json, .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
