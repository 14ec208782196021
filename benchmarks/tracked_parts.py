"""The tracked vehicle's vector field by part: trackjax vs numba vs the arithmetic floor.

    python benchmarks/tracked_profile.py --parts parts --vf-states 16384
    python benchmarks/tracked_parts.py --vf-states 16384 --unit default    # the same

Parts of one evaluation of ``InplaneModel.vector_field`` (one seed: 6 road-wheel
stations, two sides lumped), each timed alone over B random states near the static
equilibrium (the states of ``tracked_profile.py --parts vf``):

1. ``kinematics``: ``HPSSuspension.stroke_and_ratio(f)`` (stroke and lever ratio, jvp of
   ``kinematics.stroke_from_travel``);
2. ``track``: ``track.loop_length_gradient``, ``track.tension``, ``Q = -n T dL/df``, the
   sprocket-side chord, ``track.span_stiffness`` and the jumping-span acceleration;
3. ``units``: ``HPSUnit.evaluate(state, s, s')`` of the 6 units (force and state rates;
   the paper unit: ``HPSUnit.force``);
4. ``contact``: ``track.contact_force`` (x n) and ``track.track_gap`` (the gap is used by
   the outputs only);
5. ``outputs``: ``InplaneModel.outputs`` restricted to the harness outputs (gap,
   wheel_force_dyn, span_jump; XLA drops the rest); the numba kernel computes a sample
   as the whole right-hand side + D + F - W_i (``baselines_tracked_parts.outputs``);
6. ``vector_field``: the whole ``InplaneModel.vector_field`` (``--parts vf``).

trackjax side: ``jit(vmap(part))`` over B states (seed-major (B, 6) leaves, the layout of
simulate's carry), parameters closed over (constants, as in ``--parts vf``); numba side:
``baselines_tracked_parts`` (the equations of ``baselines_tracked.numba_kernels`` cut into
the same parts; serial loop over the seeds). Both agree to ``AGREE_RTOL`` (max |a - b| /
max |b| per output array) on the same states; the run fails otherwise.

Arithmetic floor: the operations of each part for ONE seed in XLA's optimised HLO with
the fusion pass off (``compile(compiler_options=NO_FUSION)``: constants folded, common
subexpressions merged, nothing duplicated into several fusions), counted per element
(opcode x elements of its result; a reduce counts its input minus output elements), times
the per-element cost of each opcode measured on this machine (CPU time of 20 calls, least
of 3): the least of XLA (8 independent ``op(x + k 1e-3)`` summed, over 2^17 float64 in
cache, minus the same sum without op, / 8),
numpy (``op(x, out=)``) and a numba scalar loop (libm, as the numba baseline calls it).
Data movement (broadcast, slice, concatenate, copy, ...) costs 0 in the floor. "executed":
the same count on the batched program as it runs (fused; per seed), and ``xla-op`` its
cost at XLA's per-op costs; "unfused": the batched program compiled without fusion.
Per seed-step: 4 vector fields per RK4 step + the outputs every ``SAVE_EVERY`` steps (+
the RK4 combinations, 8 flops per state variable and step in the floor); the loop check
times simulate (harness outputs) and the numba RK4 kernel on one thread over
``LOOP_STEPS`` steps at B = ``--loop-seeds``, and the standalone vector field at that B.

CPU time (``time.process_time``, all threads of the process), minimum of 3 repeats.
Writes benchmarks/tracked_parts_results.json (trackjax.write_json) with the load average.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

PARTS = ("kinematics", "track", "units", "contact", "outputs", "vector_field")
OUTPUTS = ("gap", "wheel_force_dyn", "span_jump")
SAVE_EVERY = 5
LOOP_STEPS = 100
DT = 1e-3
AGREE_RTOL = 1e-10
RESULTS = HERE / "tracked_parts_results.json"

# HLO opcodes with their own measured cost; every other arithmetic opcode is a "flop"
COSTLY = ("exponential", "log", "log-plus-one", "exponential-minus-one", "tanh", "sqrt",
          "rsqrt", "sine", "cosine", "atan2", "divide", "power", "logistic", "cbrt")
FREE = {"parameter", "constant", "tuple", "get-tuple-element", "bitcast", "broadcast",
        "reshape", "slice", "dynamic-slice", "dynamic-update-slice", "concatenate", "copy",
        "transpose", "iota", "pad", "reverse", "gather", "fusion", "call", "convert",
        "bitcast-convert", "after-all", "custom-call", "while", "conditional", "sort"}
NO_FUSION = {"xla_disable_hlo_passes": "fusion"}
_HLO_LINE = re.compile(r"^\s*(?:ROOT\s+)?%?\S+\s*=\s*(\w+)\[([\d,]*)\]\S*\s+([\w\-]+)\((.*)$")
_SHAPE = re.compile(r"\w+\[([\d,]*)\]")


def cpu_time(fn, repeats=3):
    """Least CPU time [s] of ``repeats`` calls of fn after one warm-up call."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def _elements(dims):
    return math.prod(int(d) for d in dims.split(",") if d) if dims else 1


def hlo_op_counts(hlo_text):
    """{opcode: elements} of the arithmetic in an (optimised) HLO module's text."""
    counts = {}
    for line in hlo_text.splitlines():
        m = _HLO_LINE.match(line)
        if not m:
            continue
        _, dims, op, rest = m.groups()
        if op in FREE:
            continue
        n = _elements(dims)
        if op == "reduce":
            first = _SHAPE.search(rest)
            n = (_elements(first.group(1)) if first else n) - n
        counts[op] = counts.get(op, 0) + n
    return counts


def arithmetic_ns(trans, flops, costs, column):
    """Cost [ns] of the counted operations at the per-op costs ``costs[op][column]``.

    ``atan2`` appears in the HLO here only as XLA's lowering of arcsin (2 atan2(x, 1 +
    sqrt(1 - x^2))): its floor is the cheaper of atan2 and a libm arcsin."""
    total = flops * costs["flop"][column]
    for op, n in trans.items():
        cost = costs[op][column]
        if op == "atan2" and column == "floor":
            cost = min(cost, costs["asin"]["floor"])
        total += n * cost
    return total


def split_counts(counts):
    """(transcendental and divide counts {opcode: n}, number of other flops)."""
    trans = {k: v for k, v in counts.items() if k in COSTLY}
    return trans, sum(v for k, v in counts.items() if k not in COSTLY)


# ------------------------------------------------------------------ per-op costs
def op_costs(m=1 << 17, repeats=3):
    """Per-element cost [ns] of each COSTLY opcode and of one flop, measured 3 ways.

    Returns {opcode: {"xla": ns, "numpy": ns, "numba": ns (if numba), "floor": least}}.
    """
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(3)
    x = rng.uniform(0.1, 0.9, m)
    y = rng.uniform(0.1, 0.9, m)
    jx, jy = jnp.asarray(x), jnp.asarray(y)
    table = {
        "exponential": (jnp.exp, np.exp, lambda a, b: math.exp(a)),
        "log": (jnp.log, np.log, lambda a, b: math.log(a)),
        "log-plus-one": (jnp.log1p, np.log1p, lambda a, b: math.log1p(a)),
        "exponential-minus-one": (jnp.expm1, np.expm1, lambda a, b: math.expm1(a)),
        "tanh": (jnp.tanh, np.tanh, lambda a, b: math.tanh(a)),
        "sqrt": (jnp.sqrt, np.sqrt, lambda a, b: math.sqrt(a)),
        "rsqrt": (lambda a: 1.0 / jnp.sqrt(a), lambda a, out: np.divide(1.0, np.sqrt(a), out=out),
                  lambda a, b: 1.0 / math.sqrt(a)),
        "sine": (jnp.sin, np.sin, lambda a, b: math.sin(a)),
        "cosine": (jnp.cos, np.cos, lambda a, b: math.cos(a)),
        "atan2": (lambda a: jnp.arctan2(a, jy), lambda a, out: np.arctan2(a, y, out=out),
                  lambda a, b: math.atan2(a, b)),
        "divide": (lambda a: 1.0 / a, lambda a, out: np.divide(a, y, out=out),
                   lambda a, b: a / b),
        "power": (lambda a: a**jy, lambda a, out: np.power(a, y, out=out), lambda a, b: a**b),
        "asin": (jnp.arcsin, np.arcsin, lambda a, b: math.asin(a)),
        "logistic": (jax.nn.sigmoid, None, None),
        "cbrt": (jnp.cbrt, np.cbrt, None),
    }
    def fanout(fj):  # 8 independent applications in one fusion: compute, not memory, bound
        return lambda a: sum(fj(a + 1e-3 * k) for k in range(8))

    base = jax.jit(fanout(lambda a: a)).lower(jx).compile()
    t_base = min(_per_call(lambda: jax.block_until_ready(base(jx))) for _ in range(repeats))
    out = {}
    buf = np.empty(m)
    nb = _numba_op_loops({k: v[2] for k, v in table.items() if v[2] is not None})
    for op, (fj, fn, _) in table.items():
        co = jax.jit(fanout(fj)).lower(jx).compile()
        t = min(_per_call(lambda co=co: jax.block_until_ready(co(jx))) for _ in range(repeats))
        row = {"xla": max(t - t_base, 0.0) / (8 * m) * 1e9}
        if fn is not None:
            t = min(_per_call(lambda fn=fn: fn(x, out=buf)) for _ in range(repeats))
            row["numpy"] = t / m * 1e9
        if op in nb:
            nb[op](x, y)
            t = min(_per_call(lambda f=nb[op]: f(x, y)) for _ in range(repeats))
            row["numba"] = t / m * 1e9
        row["floor"] = min(row.values())
        out[op] = row
    # one flop: 8 chains of 16 x = a x + b (8 x 32 flops) fused, minus the base
    def chain(a):
        for _ in range(16):
            a = a * 0.999 + 1e-3
        return a

    co = jax.jit(fanout(chain)).lower(jx).compile()
    t = min(_per_call(lambda: jax.block_until_ready(co(jx))) for _ in range(repeats))
    row = {"xla": max(t - t_base, 0.0) / (8 * 32 * m) * 1e9}
    if "flop" in nb:
        nb["flop"](x, y)
        t = min(_per_call(lambda: nb["flop"](x, y)) for _ in range(repeats))
        row["numba"] = t / (32 * m) * 1e9
    row["floor"] = min(row.values())
    out["flop"] = row
    return out


def _per_call(fn, calls=20):
    """CPU time [s] of one call of fn: ``calls`` calls timed together (process_time)."""
    t0 = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - t0) / calls


def _numba_op_loops(exprs):
    """{opcode: njit (x, y) -> sum over i of expr(x[i], y[i])} (scalar libm calls, no SVML;
    numba inlines expr), and "flop": 16 fused a x + b per element; {} without numba."""
    try:
        import numba
    except ImportError:
        return {}

    def reduction(expr):
        op = numba.njit(error_model="numpy")(expr)

        @numba.njit(error_model="numpy")
        def loop(x, y):
            acc = 0.0
            for i in range(x.shape[0]):
                acc += op(x[i], y[i])
            return acc

        return loop

    def chain16(a, b):
        for _ in range(16):
            a = a * 0.999 + 1e-3
        return a

    return {k: reduction(e) for k, e in exprs.items()} | {"flop": reduction(chain16)}


# ------------------------------------------------------------------ states and parts
def make_inputs(a_unit, b, seed=0):
    """Parameters, prepared model and seed-major random states near static (numpy)."""
    import baselines_tracked as bt
    import jax
    from workloads.tracked import tracked_preset

    import trackjax as tj

    params, model = tracked_preset(a_unit), tj.InplaneModel()
    prep = jax.jit(model.prepare)(params)
    c = bt.tracked_constants(params, prep.static)
    rng = np.random.default_rng(seed)
    y_st, scale = bt.static_state(c, prep.static), bt.state_scale(c)
    ys = np.ascontiguousarray((y_st[:, None] + rng.normal(size=(c.n_state, b))
                               * scale[:, None]).T)
    qs = np.ascontiguousarray(rng.normal(size=(b, 6)) * 0.02)
    qds = np.ascontiguousarray(rng.normal(size=(b, 6)) * 0.3)
    return params, model, prep, c, ys, qs, qds


def _state(tj, ys, flags, nw=6):
    """InplaneState from flat states (..., S) (the baselines' order)."""
    names = ("oil_dvol", "tube_flow") * flags[0] + ("gas_temp",) * flags[2]
    hyd = {k: ys[..., 6 + nw * (2 + j):6 + nw * (3 + j)] for j, k in enumerate(names)}
    return tj.InplaneState(ys[..., 0], ys[..., 1], ys[..., 2], ys[..., 3], ys[..., 4:4 + nw],
                           ys[..., 4 + nw:4 + 2 * nw], ys[..., 4 + 2 * nw], ys[..., 5 + 2 * nw],
                           **hyd)


def jax_parts(params, model, prep, flags):
    """{part: per-seed function of arrays} built from trackjax's public functions."""
    import jax
    import jax.numpy as jnp

    import trackjax as tj
    from trackjax.vehicles import track as trk

    p, st = prep
    sus, tr, n, x = p.suspension, p.track, p.sides, p.stations
    k = 0 if tr.sprocket_front else p.n_wheels - 1
    x_s = x[0] + tr.front_span_dx if tr.sprocket_front else x[-1] - tr.rear_span_dx

    def kinematics(f):
        return sus.stroke_and_ratio(f)

    def track(f, fd, z, th, vz, vth, w, vw, su, sv):
        length, grad = trk.loop_length_gradient(tr, x, f)
        t = trk.tension(tr, length - st.loop_length, jnp.sum(grad * fd))
        c = 0.5 * (z - st.z + x_s * (th - st.theta) + w[k] - st.w[k])
        cd = 0.5 * (vz + x_s * vth + vw[k])
        k_w = trk.span_stiffness(t, st.span_length)
        aspan = (-k_w * (su - c) - tr.span_damping * (sv - cd)) / tr.span_mass
        return t, -n * t * grad, aspan

    def units(s, sd, dv, q, temp):
        u = sus.unit
        if not u.has_state:
            return (u.force(s, sd),)
        h = tj.HPSState(dv if u.oil_column else None, q if u.oil_column else None,
                        temp if u.thermal else None)
        force, rates, _ = u.evaluate(h, s, sd)
        return (force, *(r for r in rates if r is not None))

    def contact(q, qd, w, vw):
        delta = q - w
        return n * trk.contact_force(p.contact, delta, qd - vw), trk.track_gap(p.contact, delta)

    def outputs(y, q, qd):
        o = model.outputs(prep, _state(tj, y, flags), tj.RoadInput(q, qd))
        return tuple(o[name] for name in OUTPUTS)

    def vector_field(y, q, qd):
        d = model.vector_field(0.0, _state(tj, y, flags), (prep, tj.RoadInput(q, qd)))
        return jnp.concatenate([jnp.ravel(v) for v in jax.tree_util.tree_leaves(d)])

    return dict(kinematics=kinematics, track=track, units=units, contact=contact,
                outputs=outputs, vector_field=vector_field)


def part_arguments(c, ys, qs, qds, s_i):
    """Seed-major numpy inputs of every part: {part: tuple of arrays (B, ...)}."""
    nw = c.x.size
    z, vz, th, vth = ys[:, 0], ys[:, 1], ys[:, 2], ys[:, 3]
    w, vw = ys[:, 4:4 + nw], ys[:, 4 + nw:4 + 2 * nw]
    su, sv = ys[:, 4 + 2 * nw], ys[:, 5 + 2 * nw]
    f = np.ascontiguousarray(w - z[:, None] - c.x * th[:, None])
    fd = np.ascontiguousarray(vw - vz[:, None] - c.x * vth[:, None])
    zeros = np.zeros_like(f)
    hyd = [np.ascontiguousarray(ys[:, 6 + nw * j:6 + nw * (j + 1)])
           for j in range(2, c.n_state // nw - 1)]
    oil, _, thermal = c.flags
    dv, q = (hyd[0], hyd[1]) if oil else (zeros, zeros)
    temp = hyd[-1] if thermal else zeros
    args = {"kinematics": (f,), "track": (f, fd, z, th, vz, vth, w, vw, su, sv),
            "contact": (qs, qds, w, vw), "outputs": (ys, qs, qds),
            "vector_field": (ys, qs, qds)}
    if s_i is not None:
        s, i = s_i
        args["units"] = (np.ascontiguousarray(s), np.ascontiguousarray(i * fd), dv, q, temp)
    return args


def numba_calls(c, args):
    """{part: (zero-argument call, outputs list)} of the numba parts on ``args``."""
    from baselines_tracked_parts import part_kernels

    kern = part_kernels(c.flags)
    b = args["kinematics"][0].shape[0]
    nw = c.x.size

    def wheel(k=1):
        return [np.empty((b, nw)) for _ in range(k)]

    oil, _, thermal = c.flags
    o = {"kinematics": wheel(2), "track": [np.empty(b), np.empty((b, nw)), np.empty(b)],
         "units": wheel(4), "contact": wheel(2),
         "outputs": [np.empty((b, nw)), np.empty((b, nw)), np.empty(b)],
         "vector_field": [np.empty((b, c.n_state))]}
    calls = {
        "kinematics": lambda: kern["kinematics"](c.flat, *args["kinematics"], *o["kinematics"]),
        "track": lambda: kern["track"](c.flat, c.x, *args["track"], *o["track"]),
        "units": lambda: kern["units"](c.flat, *args["units"], *o["units"]),
        "contact": lambda: kern["contact"](c.flat, *args["contact"], *o["contact"]),
        "outputs": lambda: kern["outputs"](c.flat, c.x, c.wheel_load, *args["outputs"],
                                           *o["outputs"]),
        "vector_field": lambda: kern["vector_field"](c.flat, c.x, *args["vector_field"],
                                                     *o["vector_field"]),
    }
    unit_out = [o["units"][0]] + ([o["units"][1], o["units"][2]] if oil else []) + (
        [o["units"][3]] if thermal else [])
    outs = dict(o, units=unit_out)
    return calls, outs


def relative_error(a, b):
    """max |a - b| / max |b| (b: the numba reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / (scale if scale > 0 else 1.0)


# ------------------------------------------------------------------ the loop cross-check
def loop_check(params, model, c, static, b, n_steps, vf=None, vf_args=None):
    """CPU us per seed-step: trackjax simulate (harness outputs, save_every 5) and the numba
    RK4 kernel on one thread, B seeds, n_steps steps, a small random road; with ``vf``
    (per-seed function) and its arguments, also the standalone vector field at this B."""
    import baselines_tracked as bt
    import jax
    import jax.numpy as jnp

    import trackjax as tj

    rng = np.random.default_rng(1)
    q = rng.normal(size=(b, 2 * n_steps + 1, c.x.size)) * 0.005
    qd = np.zeros_like(q)
    u = tj.RoadInput(jnp.asarray(q), jnp.asarray(qd))

    def sim(p, uu):
        return tj.simulate(model, p, uu, DT, outputs=OUTPUTS, save_every=SAVE_EVERY).y_final.z

    co = jax.jit(jax.vmap(sim, in_axes=(None, 0))).lower(params, u).compile()
    t_jax = cpu_time(lambda: jax.block_until_ready(co(params, u)), 2)
    row = {"seeds": b, "steps": n_steps,
           "trackjax_simulate_us": t_jax / (b * n_steps) * 1e6}
    if vf_args is not None:  # the standalone vector field at the loop's B
        args = tuple(jnp.asarray(v[:b]) for v in vf_args)
        cv = jax.jit(jax.vmap(vf)).lower(*args).compile()
        t = cpu_time(lambda: jax.block_until_ready(cv(*args)))
        row["trackjax_vector_field_ns"] = t / b * 1e9
    try:
        import numba
    except ImportError:
        return row
    y0 = np.tile(bt.static_state(c, static), (b, 1))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        t_nb = cpu_time(lambda: bt.metric_numba_rk4(q, qd, y0, DT, SAVE_EVERY, 0, c), 2)
    finally:
        numba.set_num_threads(threads)
    row["numba_rk4_one_thread_us"] = t_nb / (b * n_steps) * 1e6
    return row


# ------------------------------------------------------------------ main
def run(unit="default", b=16384, loop_seeds=1024, loop_steps=LOOP_STEPS, out=RESULTS):
    """Measure every part; print the table; write ``out`` (JSON). Returns the result dict."""
    import jax
    import jax.numpy as jnp

    import trackjax as tj

    load = os.getloadavg()
    params, model, prep, c, ys, qs, qds = make_inputs(unit, b)
    fns = jax_parts(params, model, prep, c.flags)
    s_i = jax.jit(jax.vmap(fns["kinematics"]))(jnp.asarray(part_arguments(c, ys, qs, qds,
                                                                          None)["kinematics"][0]))
    args = part_arguments(c, ys, qs, qds, tuple(np.asarray(v) for v in s_i))
    calls, nb_out = numba_calls(c, args)
    costs = op_costs()
    rows = {}
    for name in PARTS:
        jargs = tuple(jnp.asarray(v) for v in args[name])
        lowered = jax.jit(jax.vmap(fns[name])).lower(*jargs)
        co = lowered.compile()
        res = co(*jargs)
        res = res if isinstance(res, tuple) else (res,)
        t_jax = cpu_time(lambda co=co, jargs=jargs: jax.block_until_ready(co(*jargs)))
        co_nf = lowered.compile(compiler_options=NO_FUSION)
        t_nf = cpu_time(lambda co=co_nf, jargs=jargs: jax.block_until_ready(co(*jargs)))
        calls[name]()
        err = max(relative_error(r, ref) for r, ref in zip(res, nb_out[name], strict=True))
        t_nb = cpu_time(calls[name])
        # executed: the batched program as it runs (per seed); floor: one seed, unfused
        ex_trans, ex_flops = split_counts({k: v / b for k, v in
                                           hlo_op_counts(co.as_text()).items()})
        one = tuple(v[0] for v in jargs)
        hlo = jax.jit(fns[name]).lower(*one).compile(compiler_options=NO_FUSION).as_text()
        trans, flops = split_counts(hlo_op_counts(hlo))
        rows[name] = {"trackjax_ns": t_jax / b * 1e9, "numba_ns": t_nb / b * 1e9,
                      "floor_ns": arithmetic_ns(trans, flops, costs, "floor"),
                      "trackjax_unfused_ns": t_nf / b * 1e9,
                      "xla_arithmetic_ns": arithmetic_ns(ex_trans, ex_flops, costs, "xla"),
                      "floor_ops": trans, "floor_flops": flops,
                      "executed_ops": ex_trans, "executed_flops": ex_flops,
                      "fusions": co.as_text().count(" fusion("), "rel_err_vs_numba": err}
    rk4_flops = 8 * c.n_state
    per_step = {}
    for key in ("trackjax_ns", "numba_ns", "floor_ns"):
        v = 4 * rows["vector_field"][key] + rows["outputs"][key] / SAVE_EVERY
        if key == "floor_ns":
            v += rk4_flops * costs["flop"]["floor"]
        per_step[key] = v
    per_step["trackjax_unfused_ns"] = (4 * rows["vector_field"]["trackjax_unfused_ns"]
                                       + rows["outputs"]["trackjax_unfused_ns"] / SAVE_EVERY)
    loop = loop_check(params, model, c, prep.static, loop_seeds, loop_steps,
                      fns["vector_field"], args["vector_field"]) if loop_seeds else {}
    result = {
        "unit": unit, "states": b, "load_avg_start": list(load), "load_avg_end":
        list(os.getloadavg()), "cpu_count": os.cpu_count(), "jax": jax.__version__,
        "parts": rows, "sum_parts_1_4": {k: sum(rows[p][k] for p in PARTS[:4])
                                         for k in ("trackjax_ns", "numba_ns", "floor_ns")},
        "per_seed_step": per_step, "per_seed_step_structure":
        f"4 vector_field + outputs / {SAVE_EVERY} (+ {rk4_flops} RK4 flops in the floor)",
        "loop_check": loop, "op_cost_ns": costs, "agree_rtol": AGREE_RTOL,
    }
    print_table(result)
    tj.write_json(out, result, indent=1, digits=4)
    bad = {k: r["rel_err_vs_numba"] for k, r in rows.items()
           if not r["rel_err_vs_numba"] <= AGREE_RTOL}
    if bad:
        raise RuntimeError(f"trackjax and numba parts disagree beyond {AGREE_RTOL}: {bad}")
    return result


def print_table(r):
    print(f"parts ({r['unit']} unit, B = {r['states']}, load {r['load_avg_start'][0]:.2f} -> "
          f"{r['load_avg_end'][0]:.2f}), CPU ns per evaluation (one seed):", flush=True)
    print(f"  {'part':13s} {'trackjax':>8s} {'unfused':>8s} {'numba':>7s} {'floor':>6s} "
          f"{'tj/nb':>5s} {'xla-op':>6s} {'fus':>3s} {'flops ex/fl':>11s}  "
          "transcendental + divide per seed, executed (floor)  rel.err")
    for name, x in r["parts"].items():
        tr = ", ".join(f"{k} {v:g}" + (f" ({x['floor_ops'].get(k, 0)})"
                                       if x["floor_ops"].get(k, 0) != v else "")
                       for k, v in sorted(x["executed_ops"].items()))
        print(f"  {name:13s} {x['trackjax_ns']:8.0f} {x['trackjax_unfused_ns']:8.0f} "
              f"{x['numba_ns']:7.0f} {x['floor_ns']:6.0f} "
              f"{x['trackjax_ns'] / x['numba_ns']:5.2f} {x['xla_arithmetic_ns']:6.0f} "
              f"{x['fusions']:3d} {x['executed_flops']:5.0f}/{x['floor_flops']:<5d}  "
              f"{tr}  {x['rel_err_vs_numba']:.0e}")
    s = r["sum_parts_1_4"]
    print(f"  {'sum 1-4':13s} {s['trackjax_ns']:8.0f} {'':8s} {s['numba_ns']:7.0f} "
          f"{s['floor_ns']:6.0f}")
    p = r["per_seed_step"]
    print(f"  per seed-step ({r['per_seed_step_structure']}): trackjax "
          f"{p['trackjax_ns'] / 1e3:.2f} us (unfused {p['trackjax_unfused_ns'] / 1e3:.2f}), "
          f"numba {p['numba_ns'] / 1e3:.2f} us, floor {p['floor_ns'] / 1e3:.2f} us")
    if r["loop_check"]:
        lc = r["loop_check"]
        line = (f"  loop check B = {lc['seeds']}, N = {lc['steps']}: trackjax simulate "
                f"{lc['trackjax_simulate_us']:.2f} us per seed-step (vector field alone at "
                f"this B: {lc.get('trackjax_vector_field_ns', float('nan')):.0f} ns)")
        if "numba_rk4_one_thread_us" in lc:
            line += f", numba RK4 one thread {lc['numba_rk4_one_thread_us']:.2f} us"
        print(line)
    print("  per-op cost, ns per element (xla / numpy / numba -> floor): " + "; ".join(
        f"{k} " + "/".join(f"{v[m]:.2f}" if m in v else "-" for m in ("xla", "numpy", "numba"))
        + f" -> {v['floor']:.2f}" for k, v in r["op_cost_ns"].items()), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vf-states", type=int, default=16384)
    ap.add_argument("--unit", default="default", choices=("default", "paper"))
    ap.add_argument("--loop-seeds", type=int, default=1024, help="0: skip the loop check")
    ap.add_argument("--out", default=str(RESULTS))
    a = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    run(a.unit, a.vf_states, a.loop_seeds, out=a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
