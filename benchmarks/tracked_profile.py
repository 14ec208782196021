"""Where the tracked vehicle's time goes (README "Reading the tracked-vehicle" section).

    python benchmarks/tracked_profile.py                       # all parts, B = 1024, N = 400
    python benchmarks/tracked_profile.py --parts vf,loop --seeds 64 --steps 100
    python benchmarks/tracked_profile.py --unit paper          # the paper's stateless unit

``--unit``: the HPS unit (workloads.tracked.TRACKED_UNITS): "default" = trackjax's default unit (oil
column, cavitation floor, thermal gas; 36 states), "paper" = PAPER_AS_WRITTEN (18 states).

Parts (CPU time, ``time.process_time``: all threads of this process):

* ``vf``: one ``jit(vmap(InplaneModel.vector_field))`` call over ``--vf-states`` random
  states vs the hand-written numba right-hand side (serial loop) and numpy vectorised
  (benchmarks/baselines_tracked.py): ns per evaluation, HLO fusion and transcendental
  counts;
* ``loop``: per seed-step cost of simulate (the harness row's outputs), simulate with one
  output at the end, and a lean ``lax.scan`` RK4 with no outputs;
* ``static``: ``prepare`` + ``initial_state`` (the static solves) per seed;
* ``layout``: forward per seed-step and compile time, wheel arrays vs 18 scalar leaves;
* ``compile``: trace / lower / compile time of the pieces and of the 4-parameter gradient;
* ``parts``: the vector field by part (kinematics, track, HPS units, contact, outputs,
  whole) over ``--vf-states`` states, trackjax vs the same part in numba vs the arithmetic
  floor, per evaluation and per seed-step, + a loop check at B = ``--seeds``
  (benchmarks/tracked_parts.py; writes benchmarks/tracked_parts_results.json).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

DT = 1e-3
OUTPUTS = ("gap", "wheel_force_dyn", "span_jump")


from tracked_parts import cpu_time as _cpu  # noqa: E402  (least CPU time after a warm-up)


def _setup(b, n, unit):
    import jax
    import jax.numpy as jnp
    from workloads.tracked import tracked_preset

    import trackjax as tj

    params, model = tracked_preset(unit), tj.InplaneModel()
    rng = np.random.default_rng(1)
    q = jnp.asarray(rng.normal(size=(b, 2 * n + 1, params.n_wheels)) * 0.005)
    return jax, params, model, tj.RoadInput(q, jnp.zeros_like(q))


def part_vf(a):
    import baselines_tracked as bt
    import jax
    import jax.numpy as jnp
    from workloads.tracked import tracked_preset

    import trackjax as tj

    params, model = tracked_preset(a.unit), tj.InplaneModel()
    prep = jax.jit(model.prepare)(params)
    c, st, b = bt.tracked_constants(params, prep.static), prep.static, a.vf_states
    rng = np.random.default_rng(0)
    y_st, scale = bt.static_state(c, st), bt.state_scale(c)
    ys = y_st[:, None] + rng.normal(size=(c.n_state, b)) * scale[:, None]
    qs, qds = rng.normal(size=(6, b)) * 0.02, rng.normal(size=(6, b)) * 0.3
    names = ("oil_dvol", "tube_flow") * c.flags[0] + ("gas_temp",) * c.flags[2]

    def vf(y, q, qd):
        hyd = {k: y[18 + 6 * j:24 + 6 * j] for j, k in enumerate(names)}
        s = tj.InplaneState(y[0], y[1], y[2], y[3], y[4:10], y[10:16], y[16], y[17], **hyd)
        d = model.vector_field(0.0, s, (prep, tj.RoadInput(q, qd)))
        return jnp.concatenate([jnp.ravel(v) for v in jax.tree_util.tree_leaves(d)])

    args = tuple(jnp.asarray(v) for v in (ys, qs, qds))
    co = jax.jit(jax.vmap(vf, in_axes=(1, 1, 1), out_axes=1)).lower(*args).compile()
    hlo = co.as_text()
    trans = sum(hlo.count(k) for k in ("exponential(", "log(", "tanh(", "sqrt(", "atan2(",
                                       "cosine(", "sine(", "log-plus-one(", "power("))
    t_jax = _cpu(lambda: jax.block_until_ready(co(*args)))
    t_np = _cpu(lambda: bt.vector_field_np(c, bt.unpack_state(ys), qs, qds))
    line = (f"vf: per evaluation (one seed, 6 wheels), CPU ns: trackjax vmap {t_jax / b * 1e9:.0f}"
            f", numpy vectorised {t_np / b * 1e9:.0f}")
    if importlib.util.find_spec("numba") is not None:
        import numba

        rhs = bt.numba_kernels(c.flags)[0]

        @numba.njit
        def loop(cf, x, yy, q, qd, out):
            dy = np.empty(out.shape[0])
            s1, s2, s3, s4, s5 = (np.empty(6), np.empty(6), np.empty(6), np.empty(6),
                                  np.empty(6))
            for i in range(yy.shape[1]):
                rhs(cf, x, yy[:, i].copy(), q[:, i].copy(), qd[:, i].copy(), dy, s1, s2, s3,
                    s4, s5)
                out[:, i] = dy

        out = np.empty((c.n_state, b))
        t_nb = _cpu(lambda: loop(c.flat, c.x, ys, qs, qds, out))
        line += f", numba serial {t_nb / b * 1e9:.0f}"
    print(line + f"; HLO: {hlo.count('fusion(')} fusions, {trans} transcendental ops "
          f"({a.unit} unit)", flush=True)


def part_loop(a):
    jax, params, model, u = _setup(a.seeds, a.steps, a.unit)
    from jax import lax

    import trackjax as tj

    def lean(p, uu):
        prep, y0 = model.prepare(p), model.initial_state(p, uu)
        f = model.vector_field

        def step(y, xs):
            ua, ub, uc = xs

            def axpy(h, k):
                return jax.tree_util.tree_map(lambda yi, ki: yi + h * ki, y, k)

            k1 = f(0.0, y, (prep, ua))
            k2 = f(0.0, axpy(DT / 2, k1), (prep, ub))
            k3 = f(0.0, axpy(DT / 2, k2), (prep, ub))
            k4 = f(0.0, axpy(DT, k3), (prep, uc))
            return jax.tree_util.tree_map(
                lambda yi, w, x, z, v: yi + DT / 6 * (w + 2 * x + 2 * z + v), y, k1, k2, k3,
                k4), None

        def tm(s):
            return jax.tree_util.tree_map(lambda v: v[s], uu)

        y, _ = lax.scan(step, y0, (tm(slice(0, -1, 2)), tm(slice(1, None, 2)),
                                   tm(slice(2, None, 2))))
        return y.z

    def sim(p, uu):
        return tj.simulate(model, p, uu, DT, outputs=OUTPUTS, save_every=5).y_final.z

    def sim_end(p, uu):
        return tj.simulate(model, p, uu, DT, outputs=("z",), save_every=a.steps).y_final.z

    for name, fn in (("simulate (harness outputs)", sim), ("simulate, one output", sim_end),
                     ("lean scan, no outputs", lean)):
        co = jax.jit(jax.vmap(fn, in_axes=(None, 0))).lower(params, u).compile()
        t = _cpu(lambda co=co: jax.block_until_ready(co(params, u)), 2)
        print(f"loop: B={a.seeds} {name:28s} {t / (a.seeds * a.steps) * 1e6:6.1f} us CPU per "
              "seed-step", flush=True)


def part_static(a):
    jax, params, model, u = _setup(a.seeds, a.steps, a.unit)
    f = jax.jit(jax.vmap(lambda p, uu: model.initial_state(p, uu).z, in_axes=(None, 0)))
    co = f.lower(params, u).compile()
    t = _cpu(lambda: jax.block_until_ready(co(params, u)))
    print(f"static: prepare + initial_state {t / a.seeds * 1e6:.0f} us CPU per seed "
          f"({t / a.seeds / 1e4 * 1e6:.3f} us per seed-step at N = 10 000)", flush=True)


def part_layout(a):
    from workloads.tracked import TRACKED_LAYOUTS, layout_model

    jax, params, model, u = _setup(a.seeds, a.steps, a.unit)
    import trackjax as tj

    for lay in TRACKED_LAYOUTS:
        m = layout_model(model, lay)

        def fn(p, uu, m=m):
            sol = tj.simulate(m, p, uu, DT, outputs=("gap",), save_every=5)
            return jax.tree_util.tree_leaves(sol.y_final)[0]

        t0 = time.process_time()
        co = jax.jit(jax.vmap(fn, in_axes=(None, 0))).lower(params, u).compile()
        tc = time.process_time() - t0
        t = _cpu(lambda co=co: jax.block_until_ready(co(params, u)), 2)
        print(f"layout: B={a.seeds} {lay:14s} compile {tc:5.1f} s CPU, "
              f"{t / (a.seeds * a.steps) * 1e6:5.1f} us CPU per seed-step", flush=True)


def part_compile(a):
    jax, params, model, u = _setup(1, a.steps, a.unit)
    import jax.numpy as jnp

    import trackjax as tj

    u = jax.tree_util.tree_map(lambda v: v[0], u)
    y0 = jax.jit(model.initial_state)(params, u)

    def timed(name, f, *args):
        t0, c0 = time.perf_counter(), time.process_time()
        tr = jax.jit(f).trace(*args)
        t1 = time.perf_counter()
        lo = tr.lower()
        t2 = time.perf_counter()
        lo.compile()
        t3 = time.perf_counter()
        print(f"compile: {name:34s} trace {t1 - t0:5.1f}  lower {t2 - t1:5.1f}  compile "
              f"{t3 - t2:6.1f} s wall ({time.process_time() - c0:6.1f} s CPU)", flush=True)

    def u_at(k):
        return jax.tree_util.tree_map(lambda v: v[k], u)

    timed("prepare", model.prepare, params)
    timed("initial_state", model.initial_state, params, u)
    timed("vector_field", lambda p, y: model.vector_field(0.0, y, (model.prepare(p), u_at(0))),
          params, y0)
    timed("simulate, y0 given", lambda p: tj.simulate(model, p, u, DT, y0=y0, outputs=OUTPUTS,
                                                      save_every=5).out["gap"], params)
    timed("simulate", lambda p: tj.simulate(model, p, u, DT, outputs=OUTPUTS,
                                            save_every=5).out["gap"], params)
    theta = jnp.asarray([6.8e6, 6e-3, 6.2e6, 0.85e-3])

    def objective(th, chunk):
        p = tj.replace(params, {
            "suspension.unit.p0": th[0],
            "suspension.unit.tube_diameter": th[1],
            "track.tension_pressure": th[2],
            "suspension.unit.v0": th[3],
        })
        out = tj.simulate(model, p, u, DT, outputs=OUTPUTS, save_every=5,
                          checkpoint_chunk=chunk).out
        return jnp.mean(out["gap"])

    timed("grad (4 parameters), checkpointed", jax.grad(lambda t: objective(t, 10)), theta)
    timed("grad (4 parameters), plain", jax.grad(lambda t: objective(t, None)), theta)


def part_parts(a):
    import tracked_parts

    tracked_parts.run(a.unit, a.vf_states, a.seeds)


PARTS = {"vf": part_vf, "loop": part_loop, "static": part_static, "layout": part_layout,
         "compile": part_compile, "parts": part_parts}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--seeds", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=400, help="N (compile part: 200 is plenty)")
    ap.add_argument("--vf-states", type=int, default=16384)
    ap.add_argument("--unit", default="default", choices=("default", "paper"),
                    help="HPS unit: trackjax's default (oil column, cavitation, thermal gas) "
                         "or the paper's (PAPER_AS_WRITTEN)")
    a = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    for name in a.parts.split(","):
        PARTS[name](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
