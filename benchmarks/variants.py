"""Speed habits (DESIGN.md item 11) and proposed changes to simulate.py, measured.

    python benchmarks/variants.py [--seeds 1024] [--duration 10] [--repeats 3]

Same workload and inputs as the harness (benchmarks/workloads/quarter_car.py: quarter
car, Model-1 strut, DLC per seed). Every variant computes the same DLC (deviation from
trackjax.simulate in float64 printed) and is timed like the harness (compile separately,
one warm-up; wall and CPU time; XLA temp buffers), except that the repeats are
interleaved over the variants and the minimum is reported, which is what survives a
machine shared with other jobs.

Models here subclass ``trackjax.Model`` (DESIGN.md item 4) and are written from the
same equations as benchmarks/baselines.py, in variants: state as a NamedTuple of scalars
or stacked in a (4,) vector; ``x**n`` as ``exp(n log x)`` or ``jnp.power``;
loop constants (c2, p0 a2, 1/m) computed once in ``prepare`` or in the vector field.
``lean_rk4`` is simulate's RK4 loop reduced to what this workload needs, in variants:
``unroll``; three input streams (u_start, u_half, u_end: as simulate) or two (u_half,
u_end, with u_start carried from the previous step); the tyre force stored per step
(as simulate) or the DLC's sum of squares accumulated in the carry; inputs seed-major
(B, 2N+1) or time-major (2N+1, B) (vmap in_axes=1: no transpose in the program); and
the batch vmapped whole or in chunks of 1024 seeds (``lax.map(..., batch_size=1024)``:
a loop over vmapped chunks).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

import trackjax as tj

sys.path.insert(0, str(Path(__file__).resolve().parent))


class S(NamedTuple):
    z_b: object
    v_b: object
    z_a: object
    v_a: object


class HandQC(tj.Model):
    """Quarter car with the Model-1 strut, written out (see benchmarks/baselines.py)."""

    def __init__(self, state="tuple", power="explog", hoist=False):
        self.state, self.power, self.hoist = state, power, hoist

    def prepare(self, p):
        st = p.strut
        c2 = st.rho * (st.a1 - st.a2) ** 3 / (2.0 * st.cd**2 * st.a13**2)
        if self.hoist:
            return dict(p0a2=st.p0 * st.a2, v0=st.v0, a3=st.a3, n=st.n, c2=c2,
                        kt=p.tire_stiffness, ct=p.tire_damping, inv_mb=1.0 / p.body_mass,
                        inv_ma=1.0 / p.axle_mass, fs=p.static_load())
        return p

    def _acc(self, c, zb, vb, za, va, q, qd):
        import jax.numpy as jnp

        if self.hoist:
            p0a2, v0, a3, n, c2 = c["p0a2"], c["v0"], c["a3"], c["n"], c["c2"]
            kt, ct = c["kt"], c["ct"]
        else:
            st = c.strut
            p0a2, v0, a3, n = st.p0 * st.a2, st.v0, st.a3, st.n
            c2 = st.rho * (st.a1 - st.a2) ** 3 / (2.0 * st.cd**2 * st.a13**2)
            kt, ct = c.tire_stiffness, c.tire_damping
        s, sd = za - zb, va - vb
        x = v0 / (v0 - a3 * s)
        if self.power == "explog":
            pos = x > 0
            rn = jnp.where(pos, jnp.exp(n * jnp.log(jnp.where(pos, x, 1.0))), 0.0)
        else:
            rn = jnp.power(jnp.maximum(x, 0.0), n)
        fh = p0a2 * (rn - 1.0) + c2 * jnp.abs(sd) * sd
        ftd = kt * (q - za) + ct * (qd - va)
        if self.hoist:
            return fh * c["inv_mb"], (ftd - fh) * c["inv_ma"], ftd
        return fh / c.body_mass, (ftd - fh) / c.axle_mass, ftd

    def initial_state(self, params, inputs):
        import jax.numpy as jnp

        q0 = inputs.q[0]
        z = jnp.zeros_like(q0)
        y = S(q0, z, q0, z)
        return jnp.stack(y) if self.state == "vector" else y

    def vector_field(self, t, y, args):
        import jax.numpy as jnp

        c, u = args
        zb, vb, za, va = (y[0], y[1], y[2], y[3]) if self.state == "vector" else y
        ab, aa, _ = self._acc(c, zb, vb, za, va, u.q, u.qdot)
        return jnp.stack([vb, ab, va, aa]) if self.state == "vector" else S(vb, ab, va, aa)

    def outputs(self, c, y, u):
        za, va = (y[2], y[3]) if self.state == "vector" else (y.z_a, y.v_a)
        ftd = (c["kt"] if self.hoist else c.tire_stiffness) * (u.q - za) + \
            (c["ct"] if self.hoist else c.tire_damping) * (u.qdot - va)
        fs = c["fs"] if self.hoist else c.static_load()
        return {"tire_force": fs + ftd}


def lean_rk4(model, params, q, qd, dt, k0, *, streams=3, accumulate=False, unroll=1,
             t_stream=False, blocks=False):
    """simulate()'s RK4 loop for one seed, reduced: returns (DLC, final state).

    t_stream: also scan over the step start times (an (N,) array, as simulate does).
    blocks: scan over xs reshaped to (N, 1, ...) with an inner scan of length 1 per step
    (simulate's save_every structure at save_every = 1).
    """
    import jax
    import jax.numpy as jnp
    from jax import lax

    c = model.prepare(params)
    f = model.vector_field
    tmap = jax.tree_util.tree_map
    n = (q.shape[0] - 1) // 2
    fs = c["fs"] if model.hoist else c.static_load()

    def rk4(y, u0, uh, u1):
        k1 = f(0.0, y, (c, u0))
        k2 = f(0.0, tmap(lambda a, b: a + 0.5 * dt * b, y, k1), (c, uh))
        k3 = f(0.0, tmap(lambda a, b: a + 0.5 * dt * b, y, k2), (c, uh))
        k4 = f(0.0, tmap(lambda a, b: a + dt * b, y, k3), (c, u1))
        return tmap(lambda a, b1, b2, b3, b4: a + (dt / 6.0) * (b1 + 2 * b2 + 2 * b3 + b4),
                    y, k1, k2, k3, k4)

    def ftd(y, u):
        return model.outputs(c, y, u)["tire_force"] - fs

    y0 = model.initial_state(params, tj.RoadInput(q, qd))
    u = lambda sl: tj.RoadInput(q[sl], qd[sl])
    ustart, uhalf, uend = u(slice(0, -1, 2)), u(slice(1, None, 2)), u(slice(2, None, 2))
    acc0 = jnp.where(k0 == 0, ftd(y0, u(0)) ** 2, 0.0)

    def body(carry, xs):
        if t_stream:
            xs, t = xs
            carry = (tmap(lambda v: v + 0.0 * t, carry[0]),) + carry[1:]  # t is used
        if streams == 3:
            y, acc, k = carry
            u0, uh, u1 = xs
        else:
            y, acc, k, u0 = carry
            uh, u1 = xs
        y = rk4(y, u0, uh, u1)
        f_t = ftd(y, u1)
        if accumulate:
            acc = acc + jnp.where(k + 1 >= k0, f_t * f_t, 0.0)
            rec = None
        else:
            rec = f_t
        carry = (y, acc, k + 1) if streams == 3 else (y, acc, k + 1, u1)
        return carry, rec

    if streams == 3:
        carry0, xs = (y0, acc0, 0), (ustart, uhalf, uend)
    else:
        carry0, xs = (y0, acc0, 0, u(0)), (uhalf, uend)
    if t_stream:
        xs = (xs, dt * jnp.arange(n, dtype=q.dtype))
    if blocks:
        def outer(c, xb):
            c, r = lax.scan(body, c, xb)
            return c, tmap(lambda v: v[-1], r)

        xs = tmap(lambda v: v.reshape((n, 1) + v.shape[1:]), xs)
        carry, rec = lax.scan(outer, carry0, xs)
    else:
        carry, rec = lax.scan(body, carry0, xs, unroll=unroll)
    y_final = carry[0]
    if accumulate:
        sumsq = carry[1]
    else:
        sumsq = acc0 + jnp.sum(jnp.where(jnp.arange(1, n + 1) >= k0, rec * rec, 0.0))
    dlc = jnp.sqrt(sumsq / (n + 1 - k0)) / fs
    return dlc, (jnp.stack(y_final) if isinstance(y_final, tuple) else y_final)


def indexed_rk4(model, params, q, qd, dt, k0, checkpoint_chunk=None):
    """RK4 reading the inputs by step index (no sliced copies), DLC accumulated in the carry,
    optionally two-level checkpointed: the memory-lean loop of proposals 2-3 (README)."""
    import jax
    import jax.numpy as jnp
    from jax import lax

    c = model.prepare(params)
    f = model.vector_field
    tmap = jax.tree_util.tree_map
    n = (q.shape[0] - 1) // 2
    fs = c.static_load()
    at = lambda j: tj.RoadInput(lax.dynamic_index_in_dim(q, j, keepdims=False),
                                lax.dynamic_index_in_dim(qd, j, keepdims=False))

    def body(carry, k):
        y, acc = carry
        u0, uh, u1 = at(2 * k), at(2 * k + 1), at(2 * k + 2)
        k1 = f(0.0, y, (c, u0))
        k2 = f(0.0, tmap(lambda a, b: a + 0.5 * dt * b, y, k1), (c, uh))
        k3 = f(0.0, tmap(lambda a, b: a + 0.5 * dt * b, y, k2), (c, uh))
        k4 = f(0.0, tmap(lambda a, b: a + dt * b, y, k3), (c, u1))
        y = tmap(lambda a, b1, b2, b3, b4: a + (dt / 6.0) * (b1 + 2 * b2 + 2 * b3 + b4),
                 y, k1, k2, k3, k4)
        f_t = model.outputs(c, y, u1)["tire_force"] - fs
        return (y, acc + jnp.where(k + 1 >= k0, f_t * f_t, 0.0)), None

    y0 = model.initial_state(params, tj.RoadInput(q, qd))
    acc0 = jnp.where(k0 == 0, (model.outputs(c, y0, at(0))["tire_force"] - fs) ** 2, 0.0)
    ks = jnp.arange(n)
    if checkpoint_chunk is None:
        (y, acc), _ = lax.scan(body, (y0, acc0), ks)
    else:
        chunk = jax.checkpoint(lambda cr, kc: lax.scan(body, cr, kc))
        (y, acc), _ = lax.scan(chunk, (y0, acc0), ks.reshape(n // checkpoint_chunk, -1))
    return jnp.sqrt(acc / (n + 1 - k0)) / fs, jnp.stack(y)


def grad_memory(a):
    """XLA temp of the gradient of the mean DLC, simulate vs indexed_rk4, plain and √N."""
    import dataclasses

    import jax
    import jax.numpy as jnp
    from workloads.base import xla_temp_mb
    from workloads.quarter_car import DESIGN, quarter_car_workload

    print(f"gradient of mean DLC w.r.t. (p0, a13, a12, v0), B = {a.seeds}, float64; "
          "XLA temp MB (compile only), then one checked run at the longest duration")
    print("| N | simulate plain | simulate √N | indexed_rk4 plain | indexed_rk4 √N | "
          "indexed √N / plain |\n|---:|---:|---:|---:|---:|---:|")
    design = DESIGN
    for d in a.grad_durations:
        wl = quarter_car_workload(duration=d, settle=0.1 * d)
        n, k0 = wl.n_steps, int(round(0.1 * d / 1e-3))
        fn_sim = lambda ck, wl=wl: wl.jax_per_seed(jnp.float64, ck)[0]
        p = wl.jax_per_seed(jnp.float64)[1]
        th = jnp.asarray([float(getattr(p.strut, k)) for k in design])
        shape = jax.ShapeDtypeStruct((a.seeds, 2 * n + 1), jnp.float64)
        shape_t = jax.ShapeDtypeStruct((2 * n + 1, a.seeds), jnp.float64)

        def objective(fn, axis):
            def obj(t, p, inp):
                p = dataclasses.replace(p, strut=dataclasses.replace(
                    p.strut, **dict(zip(design, t, strict=True))))
                return jnp.mean(jax.vmap(fn, in_axes=(None, axis))(p, inp)[0])
            return jax.jit(jax.grad(obj))

        cells, comps = [], {}
        for name, ck in (("sim", None), ("sim_ck", tj.best_chunk(n))):
            g = objective(fn_sim(ck), 0)
            comps[name] = g.lower(th, p, {"q": shape, "qdot": shape}).compile()
            cells.append(xla_temp_mb(comps[name]))
        for name, ck in (("idx", None), ("idx_ck", tj.best_chunk(n))):
            fn = lambda p, inp, ck=ck, k0=k0: indexed_rk4(HandQC(), p, inp["q"], inp["qdot"],
                                                          1e-3, k0, ck)
            g = objective(fn, 1)
            comps[name] = g.lower(th, p, {"q": shape_t, "qdot": shape_t}).compile()
            cells.append(xla_temp_mb(comps[name]))
        print(f"| {n} | " + " | ".join(f"{x:.1f}" for x in cells) +
              f" | {100 * cells[3] / cells[2]:.2f} % |", flush=True)
    host = wl.make_inputs(a.seeds)
    bm = jax.device_put(host)
    tm = jax.device_put({k: v.T.copy() for k, v in host.items()})
    res = {}
    for name, x in (("sim_ck", bm), ("idx_ck", tm), ("idx", tm)):
        out = jax.block_until_ready(comps[name](th, p, x))
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(comps[name](th, p, x))
        res[name] = (np.asarray(out), time.perf_counter() - t0, time.process_time() - c0)
    fwd = jax.jit(jax.vmap(lambda p, inp: indexed_rk4(HandQC(), p, inp["q"], inp["qdot"], 1e-3,
                                                      k0), in_axes=(None, 1)))
    jax.block_until_ready(fwd(p, tm))
    t0, c0 = time.perf_counter(), time.process_time()
    jax.block_until_ready(fwd(p, tm))
    fw = (time.perf_counter() - t0, time.process_time() - c0)
    ref = res["sim_ck"][0]
    for name, (g, w, cpu) in res.items():
        dev = np.max(np.abs(g - ref)) / np.max(np.abs(ref))
        print(f"{name}: grad {g}, rel. dev. from simulate {dev:.1e}, run {w:.2f} s wall, "
              f"{cpu:.2f} s cpu")
    print(f"indexed_rk4 forward (DLC per seed): {fw[0]:.2f} s wall, {fw[1]:.2f} s cpu; "
          f"checkpointed grad / forward (cpu) = {res['idx_ck'][2] / fw[1]:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1024)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", default=None, help="comma-separated variant numbers")
    ap.add_argument("--grad-memory", action="store_true",
                    help="gradient memory: simulate vs indexed_rk4 (proposals 2-3)")
    ap.add_argument("--grad-durations", type=lambda s: [float(x) for x in s.split(",")],
                    default=[0.5, 1.0, 2.0, 5.0, 10.0])
    a = ap.parse_args(argv)
    if a.grad_memory:
        import jax

        jax.config.update("jax_enable_x64", True)
        return grad_memory(a)
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from workloads.base import xla_temp_mb
    from workloads.quarter_car import quarter_car_workload

    dt = 1e-3
    wl = quarter_car_workload(duration=a.duration, dt=dt, settle=a.settle)
    k0 = int(round(a.settle / dt))
    host = wl.make_inputs(a.seeds)
    lean = lambda model, **kw: (lambda p, inp: lean_rk4(model, p, inp["q"], inp["qdot"], dt, k0,
                                                        **kw))
    from trackjax.metrics import dlc as dlc_metric

    def via_simulate(model):
        def fn(p, inp):
            sol = tj.simulate(model, p, tj.RoadInput(inp["q"], inp["qdot"]), dt,
                              outputs=("tire_force",))
            y = sol.y_final
            return (dlc_metric(sol.out["tire_force"][k0:], p.static_load()),
                    jnp.stack(y) if isinstance(y, tuple) else y)
        return fn

    variants = [
        ("1", "simulate + QuarterCar (the harness row)", None, "B"),
        ("2", "simulate + HandQC (same equations, sanity)", via_simulate(HandQC()), "B"),
        ("3", "simulate + HandQC, state stacked in a (4,) vector",
         via_simulate(HandQC(state="vector")), "B"),
        ("4", "simulate + HandQC, jnp.power instead of exp(n log x)",
         via_simulate(HandQC(power="pow")), "B"),
        ("5", "simulate + HandQC, constants and 1/m in prepare",
         via_simulate(HandQC(hoist=True)), "B"),
        ("6", "simulate + QuarterCar, time-major inputs (vmap in_axes=1)", None, "T"),
        ("7", "lean_rk4, 3 streams, tyre force stored (= simulate)", lean(HandQC()), "B"),
        ("8", "lean_rk4 as 7, unroll=2", lean(HandQC(), unroll=2), "B"),
        ("9", "lean_rk4 as 7, unroll=4", lean(HandQC(), unroll=4), "B"),
        ("10", "lean_rk4, 2 streams (u_start carried)", lean(HandQC(), streams=2), "B"),
        ("11", "lean_rk4, 3 streams, DLC accumulated in the carry",
         lean(HandQC(), accumulate=True), "B"),
        ("12", "lean_rk4, 2 streams + accumulated + hoisted",
         lean(HandQC(hoist=True), streams=2, accumulate=True), "B"),
        ("13", "as 12 with time-major inputs",
         lean(HandQC(hoist=True), streams=2, accumulate=True), "T"),
        ("16", "lean_rk4 as 7 + the (N,) step-time stream of simulate",
         lean(HandQC(), t_stream=True), "B"),
        ("17", "lean_rk4 as 7 + simulate's (N, 1) blocks with an inner scan",
         lean(HandQC(), blocks=True), "B"),
        ("18", "lean_rk4 as 7 + both (should match #2)",
         lean(HandQC(), t_stream=True, blocks=True), "B"),
        ("14", "as 1, seeds in chunks of 1024 (lax.map batch_size)", None, "M"),
        ("15", "as 12, seeds in chunks of 1024 (lax.map batch_size)",
         lean(HandQC(hoist=True), streams=2, accumulate=True), "M"),
    ]
    only = None if a.only is None else set(a.only.split(",")) | {"1"}
    n = wl.n_steps
    print(f"B = {a.seeds}, N = {n}; {a.repeats} interleaved rounds; CPU time = all threads "
          "of this process; ratio = min CPU time of #1 / min CPU time of the row", flush=True)
    print("| # | variant | dtype | compile s | run s (min) | cpu s (min) | cpu s (median) | "
          "ns/seed-step (cpu) | vs #1 (cpu) | XLA temp MB | DLC rel. dev. |\n"
          "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|", flush=True)
    ref_d = None
    for dtype in (jnp.float64, jnp.float32):
        p = wl.jax_per_seed(dtype)[1]
        placed = {}
        runs = []
        for key, label, fn, layout in variants:
            if only is not None and key not in only:
                continue
            fn = fn or wl.jax_per_seed(dtype)[0]
            axis = 1 if layout == "T" else 0
            if axis not in placed:
                placed[axis] = jax.device_put(
                    {k: (v.T.copy() if axis else v).astype(dtype) for k, v in host.items()})
            if layout == "M":
                f = jax.jit(lambda p, x, fn=fn: jax.lax.map(lambda xi: fn(p, xi), x,
                                                            batch_size=1024))
            else:
                f = jax.jit(jax.vmap(fn, in_axes=(None, axis)))
            t0 = time.perf_counter()
            comp = f.lower(p, placed[axis]).compile()
            c_s = time.perf_counter() - t0
            d = np.asarray(jax.block_until_ready(comp(p, placed[axis]))[0])  # warm-up
            if ref_d is None:
                ref_d = d
            runs.append(dict(key=key, label=label, comp=comp, x=placed[axis], c_s=c_s,
                             dev=float(np.max(np.abs(d / ref_d - 1.0))), walls=[], cpus=[]))
        for _ in range(a.repeats):  # interleaved: contention drifts hit every variant alike
            for r in runs:
                t0, c0 = time.perf_counter(), time.process_time()
                jax.block_until_ready(r["comp"](p, r["x"]))
                r["walls"].append(time.perf_counter() - t0)
                r["cpus"].append(time.process_time() - c0)
        base = min(runs[0]["cpus"])
        for r in runs:
            cpu = min(r["cpus"])
            print(f"| {r['key']} | {r['label']} | {jnp.dtype(dtype).name} | {r['c_s']:.2f} | "
                  f"{min(r['walls']):.3f} | {cpu:.3f} | {statistics.median(r['cpus']):.3f} | "
                  f"{cpu / (a.seeds * n) * 1e9:.1f} | {base / cpu:.2f}× | "
                  f"{xla_temp_mb(r['comp']):.0f} | {r['dev']:.1e} |", flush=True)
        del runs, placed


if __name__ == "__main__":
    main()
