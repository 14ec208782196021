"""Fixed-step integration of every trackjax model (DESIGN.md items 4, 11).

One time loop for all models. A model is a :class:`trackjax.protocols.Model`, with the
pure methods

* ``initial_state(params, inputs) -> y0``  static equilibrium, solved (not guessed);
* ``vector_field(t, y, args) -> dy/dt``    diffrax's signature, ``args = (params, u)``
  where ``u`` is the input pytree evaluated at time ``t``;
* ``outputs(params, y, u) -> dict``        named output signals at one instant;
* ``prepare(params) -> prepared``          called once before the loop (e.g. to solve
  the static equilibrium); ``vector_field`` and ``outputs`` then receive ``prepared`` in
  place of ``params``. Gradients flow through ``prepare`` (the default is the identity).

Order of accuracy (tests/test_simulate.py checks it against an exact solution): RK4 4,
Heun 2, Euler 1; the stability limits are in trackjax.stepsize.

Inputs live on the **half-step grid** ``t_j = t0 + j*dt/2``, ``j = 0 .. 2N``: a pytree of
arrays whose leading axis has length ``2N + 1``. The classical RK4 stages of step ``k``
then use inputs ``2k`` (stage 1), ``2k+1`` (stages 2 and 3) and ``2k+2`` (stage 4), so no
interpolation happens inside the loop (Butcher 2008, *Numerical Methods for ODEs*, §23;
the stage times of RK4 are t, t+h/2, t+h/2, t+h). Explicit Euler (``method="euler"``) and
Heun (``"heun"``) are available for order-of-convergence checks.

Reverse mode over long runs: with ``checkpoint_chunk = c`` the N steps are split into
N/c chunks; an outer ``lax.scan`` runs over chunks and each chunk (an inner scan over c
steps) is wrapped in ``jax.checkpoint``, so the backward pass stores one state per chunk
and recomputes inside a chunk: memory O(N/c + c), minimal at c ≈ √N (Griewank & Walther
2008, *Evaluating Derivatives*, ch. 12, two-level checkpointing).

Precision: ``dtype=jnp.float32`` or ``jnp.float64`` casts parameters, inputs and the
state; float64 needs ``jax.config.update("jax_enable_x64", True)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from trackjax._struct import params_dataclass, static_field
from trackjax._validate import check_choice, check_positive
from trackjax.protocols import prepare_and_start

__all__ = ["InputStream", "Solution", "simulate", "half_step_times", "n_steps_of",
           "cast_floats"]

_METHODS = ("rk4", "heun", "euler")


class Solution(NamedTuple):
    """Result of :func:`simulate`.

    ts: output times [s], shape (M+1,), including t0.
    ys: state pytree, each leaf shape (M+1, ...), or None when not kept.
    out: dict of output signals, each shape (M+1, ...).
    y_final: state after the last step (for chaining runs).
    stats: running statistics of the ``running`` outputs (see :func:`simulate`), or None.
    prepared: ``model.prepare(params)`` as the run used it (e.g. the tracked vehicle's
      static wheel loads, ``prepared.static.wheel_load``), so that an objective needs no
      second static solve in its program.
    """

    ts: jax.Array
    ys: Any
    out: dict
    y_final: Any
    stats: dict | None = None
    prepared: Any = None


@params_dataclass
class InputStream:
    """Inputs generated inside the time loop instead of stored on the half-step grid.

    For long runs and memory-lean reverse mode: a stored input costs (2N+1) values per
    signal and seed, and ``lax.scan`` keeps a time-major copy of it; a stream keeps only
    its generator state in the loop carry (recomputed inside checkpointed chunks), so
    memory no longer grows with N (benchmarks/README.md, "Gradient memory").

    state: generator state at half-step 0 (pytree of arrays; traced, vmappable).
    advance: ``advance(state, j) -> state`` moves the generator to half-step j (called
      for j = 1 .. 2N in order); static (a module-level function, hashable).
    emit: ``emit(state) -> u``, the model's input pytree at the current half-step; static.
    n_steps: number of integrator steps N >= 1; static.
    """

    state: Any
    advance: Callable = static_field()
    emit: Callable = static_field()
    n_steps: int = static_field()


def half_step_times(t_end: float, dt: float, t0: float = 0.0):
    """Times of the half-step input grid for a run of duration ``t_end - t0``.

    Returns a numpy-free jnp array of length 2N+1 with N = round((t_end - t0)/dt).
    """
    check_positive("dt", dt, "s")
    n = int(round((t_end - t0) / dt))
    if n < 1:
        raise ValueError(f"t_end - t0 = {t_end - t0!r} s is shorter than one step dt = {dt} s")
    return t0 + 0.5 * dt * jnp.arange(2 * n + 1, dtype=jnp.result_type(float))


def n_steps_of(inputs) -> int:
    """Number of time steps an input pytree (or InputStream) drives: its leading axis."""
    if isinstance(inputs, InputStream):
        n = inputs.n_steps
        if int(n) != n or n < 1:
            raise ValueError(f"InputStream.n_steps = {n!r}; allowed: integer >= 1")
        return int(n)
    leaves = jax.tree_util.tree_leaves(inputs)
    if not leaves:
        raise ValueError("inputs must hold at least one array on the half-step grid")
    length = leaves[0].shape[0]
    for leaf in leaves:
        if leaf.shape[0] != length:
            raise ValueError(
                "all input arrays must share the half-step grid length 2N+1; got "
                f"{[lf.shape[0] for lf in leaves]}"
            )
    if length < 3 or length % 2 != 1:
        raise ValueError(
            f"inputs leading axis = {length}; allowed: odd length 2N+1 >= 3 (half-step grid)"
        )
    return (length - 1) // 2


def cast_floats(tree, dtype):
    """``tree`` with every floating leaf cast to ``dtype`` (None: unchanged)."""
    if dtype is None:
        return tree

    def f(x):
        x = jnp.asarray(x)
        return x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(f, tree)


def _axpy(a, x, y):
    """y + a*x over matching pytrees."""
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def _make_step(f, params, dt, method, stage_loop=False):
    def rk4(t, y, u0, uh, u1):
        k1 = f(t, y, (params, u0))
        k2 = f(t + 0.5 * dt, _axpy(0.5 * dt, k1, y), (params, uh))
        k3 = f(t + 0.5 * dt, _axpy(0.5 * dt, k2, y), (params, uh))
        k4 = f(t + dt, _axpy(dt, k3, y), (params, u1))
        return jax.tree_util.tree_map(
            lambda yi, a, b, c, d: yi + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), y, k1, k2, k3, k4
        )

    def rk4_loop(t, y, u0, uh, u1):
        # rk4's arithmetic (stage state y + c_i k_{i-1}, sum ((k1 + 2 k2) + 2 k3) + k4)
        # with the vector field traced once, in a scan over the four stages
        tmap = jax.tree_util.tree_map
        us = tmap(lambda a, b, c: jnp.stack([a, b, b, c]), u0, uh, u1)
        dtype = jnp.result_type(*jax.tree_util.tree_leaves(y))
        cs = jnp.asarray([0.0, 0.5 * dt, 0.5 * dt, dt], dtype=dtype)
        ws = jnp.asarray([1.0, 2.0, 2.0, 1.0], dtype=dtype)

        def stage(carry, xs):
            k, acc = carry
            c, w, u = xs
            ki = f(t + c, _axpy(c, k, y), (params, u))
            return (ki, tmap(lambda s, kk: s + w * kk, acc, ki)), None

        # zeros that carry y's batch dimension under vmap (y * 0, not zeros_like), so
        # that the scan's batching rule finds its carry batched on the first pass
        # instead of re-batching the vector field once more at every loop level
        zeros = tmap(lambda a: a * 0, y)
        (_, acc), _ = lax.scan(stage, (zeros, zeros), (cs, ws, us))
        return tmap(lambda yi, a: yi + (dt / 6.0) * a, y, acc)

    def heun(t, y, u0, uh, u1):
        k1 = f(t, y, (params, u0))
        k2 = f(t + dt, _axpy(dt, k1, y), (params, u1))
        return jax.tree_util.tree_map(lambda yi, a, b: yi + 0.5 * dt * (a + b), y, k1, k2)

    def euler(t, y, u0, uh, u1):
        return _axpy(dt, f(t, y, (params, u0)), y)

    if method == "rk4" and stage_loop:
        return rk4_loop
    return {"rk4": rk4, "heun": heun, "euler": euler}[method]


def simulate(
    model,
    params,
    inputs,
    dt: float,
    *,
    y0=None,
    t0: float = 0.0,
    outputs: tuple[str, ...] | None = None,
    keep_states: bool = False,
    save_every: int = 1,
    checkpoint_chunk: int | None = None,
    method: str = "rk4",
    dtype=None,
    running: tuple[str, ...] = (),
    running_from: int = 0,
    check_dt: bool = True,
    stage_loop: bool | None = None,
) -> Solution:
    """Integrate ``model`` over the input grid with a fixed step.

    Args:
      model: a :class:`trackjax.protocols.Model` (see module doc).
      params: parameter pytree of the model.
      inputs: pytree of arrays on the half-step grid, leading axis 2N+1, or an
        :class:`InputStream` that generates them inside the loop.
      dt: step [s], > 0 (a Python float: it is static).
      y0: initial state; default ``model.initial_state(params, inputs)``.
      outputs: names of the outputs to keep (None keeps all the model returns; ``()``
        keeps none, e.g. when only ``running`` statistics are wanted).
      keep_states: also return the state trajectory.
      save_every: keep every k-th step (k divides N and the checkpoint chunk).
      checkpoint_chunk: steps per ``jax.checkpoint`` chunk (divides N), or None.
      method: "rk4" (default), "heun" or "euler".
      dtype: None, jnp.float32 or jnp.float64.
      running: names of outputs whose running statistics are accumulated in the loop
        carry at **every** step (independent of ``save_every``), so that metrics such as
        RMS, DLC or a stroke extremum need no stored (N+1,) signal and, in reverse mode,
        no stored cotangent. Returned in ``Solution.stats[name]`` as ``count``, ``mean``,
        ``var`` (population), ``mean_square``, ``min``, ``max``; mean and variance by
        Welford's update (Welford 1962, Technometrics 4(3); stable in float32).
      running_from: first sample index included in the statistics (sample i is the
        instant t0 + i*dt, i = 0 .. N; e.g. the settle time / dt), in [0, N].
      check_dt: with concrete (untraced) parameters and inputs, refuse a dt beyond the
        method's stability limit for the model's fastest linearised mode and warn above
        the accuracy estimate (:func:`trackjax.stepsize.check_step`); under ``jit`` /
        ``vmap`` nothing is checked (call ``check_step`` at the boundary instead).
      stage_loop: RK4's four stages as a ``lax.scan`` over one traced vector field (True)
        or written out (False); None takes the model's ``stage_loop`` attribute (False
        when it has none). Same arithmetic (results agree to rounding); the loop cuts the
        compiled program by about three vector fields, which is much of the tracked
        vehicle's compile time (benchmarks/README.md, "Compile time").

    Returns:
      :class:`Solution` with outputs at t0 and after every ``save_every`` steps.

    Loop layout (the fastest measured on CPU, benchmarks/README.md): the steps are
    scanned directly when ``save_every == 1`` (no nested scan), and only two input
    streams (mid-step and end-of-step values) are scanned; the start-of-step input is the
    previous step's end value, carried.
    """
    check_positive("dt", dt, "s")
    check_choice("method", method, _METHODS)
    if int(save_every) != save_every or save_every < 1:
        raise ValueError(f"save_every = {save_every!r}; allowed: integer >= 1")
    save_every = int(save_every)
    n = n_steps_of(inputs)
    if int(running_from) != running_from or not 0 <= running_from <= n:
        raise ValueError(f"running_from = {running_from!r}; allowed: integer in [0, N = {n}]")
    running = tuple(running)
    params = cast_floats(params, dtype)
    inputs = cast_floats(inputs, dtype)
    stream = inputs if isinstance(inputs, InputStream) else None
    tmap = jax.tree_util.tree_map
    u0 = stream.emit(stream.state) if stream is not None else tmap(lambda a: a[0], inputs)
    # a stream gives initial_state a one-sample grid (models read inputs at t0)
    grid = tmap(lambda a: jnp.asarray(a)[None], u0) if stream is not None else inputs
    if y0 is None:  # one static solve where the model offers it (protocols.py)
        run_params, y0 = prepare_and_start(model, params, grid)
    else:
        run_params = model.prepare(params)
    y0 = cast_floats(y0, dtype)
    if check_dt:
        from trackjax.stepsize import check_step

        check_step(model, params, grid, dt, method)
    if n % save_every:
        raise ValueError(f"save_every = {save_every} must divide the number of steps N = {n}")
    chunk = n if checkpoint_chunk is None else int(checkpoint_chunk)
    if chunk < 1 or n % chunk:
        raise ValueError(
            f"checkpoint_chunk = {checkpoint_chunk!r} must be an integer in [1, N] dividing "
            f"N = {n} steps (try {best_chunk(n)})"
        )
    if chunk % save_every:
        raise ValueError(f"save_every = {save_every} must divide checkpoint_chunk = {chunk}")

    if stage_loop is None:
        stage_loop = bool(getattr(model, "stage_loop", False))
    step = _make_step(model.vector_field, run_params, dt, method, stage_loop)
    fdtype = dtype or jnp.result_type(float)
    t_start = t0 + dt * jnp.arange(n, dtype=fdtype)
    k_next = jnp.arange(1, n + 1)  # sample index reached by each step

    def select(out):
        if outputs is None:
            return out
        missing = [k for k in outputs if k not in out]
        if missing:
            raise ValueError(f"unknown outputs {missing}; the model provides {sorted(out)}")
        return {k: out[k] for k in outputs}

    out_first = model.outputs(run_params, y0, u0)
    missing = [k for k in running if k not in out_first]
    if missing:
        raise ValueError(
            f"unknown running outputs {missing}; the model provides {sorted(out_first)}"
        )

    def record(y, o):
        o = select(o)
        return (o, y) if keep_states else (o, None)

    def stats_update(acc, o, k):
        if not running:
            return acc
        w = (k >= running_from).astype(fdtype)
        new = {}
        for name in running:
            x = jnp.asarray(o[name], fdtype)
            cnt, mean, m2, lo, hi = acc[name]
            cnt1 = cnt + w
            delta = x - mean
            mean1 = mean + w * delta / jnp.maximum(cnt1, 1.0)
            m21 = m2 + w * delta * (x - mean1)
            on = k >= running_from
            new[name] = (cnt1, mean1, m21, jnp.where(on, jnp.minimum(lo, x), lo),
                         jnp.where(on, jnp.maximum(hi, x), hi))
        return new

    def stats_init():
        acc = {}
        for name in running:
            x = jnp.asarray(out_first[name], fdtype)
            z = jnp.zeros_like(x)
            acc[name] = (z, z, z, jnp.full_like(x, jnp.inf), jnp.full_like(x, -jnp.inf))
        return stats_update(acc, out_first, jnp.asarray(0))

    # carry = (y, u at the start of the step, stream state or None, running statistics);
    # xs = (step start time, sample index reached k, [u mid-step, u end-of-step])
    def advance(carry, xs):
        y, ua, g, acc = carry
        t, k = xs[0], xs[1]
        if stream is not None:
            g = stream.advance(g, 2 * k - 1)
            uh = stream.emit(g)
            g = stream.advance(g, 2 * k)
            ub = stream.emit(g)
        else:
            uh, ub = xs[2], xs[3]
        y = step(t, y, ua, uh, ub)
        o = model.outputs(run_params, y, ub) if running else None
        return (y, ub, g, stats_update(acc, o, k)), o

    def one_step_saved(carry, xs):
        carry, o = advance(carry, xs)
        y, ub = carry[0], carry[1]
        return carry, record(y, o if o is not None else model.outputs(run_params, y, ub))

    def saved_block(carry, xs):
        carry, _ = lax.scan(lambda c, x: (advance(c, x)[0], None), carry, xs)
        y, ub = carry[0], carry[1]
        return carry, record(y, model.outputs(run_params, y, ub))

    def reshape(tree, *shape):
        return tmap(lambda a: a.reshape(shape + a.shape[1:]), tree)

    xs_flat: tuple  # (t, k) with a stream, (t, k, u mid-step, u end-of-step) without
    if stream is not None:
        xs_flat = (t_start, k_next)
    else:
        xs_flat = (t_start, k_next, tmap(lambda a: a[1::2], inputs),
                   tmap(lambda a: a[2::2], inputs))
    n_save = n // save_every
    body = one_step_saved if save_every == 1 else saved_block
    xs = xs_flat if save_every == 1 else reshape(xs_flat, n_save, save_every)
    carry0 = (y0, u0, stream.state if stream is not None else None, stats_init())

    if checkpoint_chunk is None:
        carry, rec = lax.scan(body, carry0, xs)
    else:
        per_chunk = chunk // save_every

        @jax.checkpoint
        def chunk_fn(c, xc):
            return lax.scan(body, c, xc)

        shape = (n // chunk, per_chunk) if save_every == 1 else (n // chunk, per_chunk, save_every)
        carry, rec = lax.scan(chunk_fn, carry0, reshape(xs_flat, *shape))
        rec = tmap(lambda a: a.reshape((n_save,) + a.shape[2:]), rec)
    y_final, acc = carry[0], carry[3]

    out0, ys0 = record(y0, out_first)
    prepend = lambda first, rest: jnp.concatenate([jnp.asarray(first)[None], rest], axis=0)
    out = tmap(prepend, out0, rec[0])
    ys = tmap(prepend, ys0, rec[1]) if keep_states else None
    ts = t0 + dt * save_every * jnp.arange(n_save + 1, dtype=jnp.result_type(float))
    stats = None
    if running:
        stats = {}
        for name, (cnt, mean, m2, lo, hi) in acc.items():
            var = m2 / jnp.maximum(cnt, 1.0)
            stats[name] = {"count": cnt, "mean": mean, "var": var,
                           "mean_square": var + mean * mean, "min": lo, "max": hi}
    return Solution(ts=ts, ys=ys, out=out, y_final=y_final, stats=stats, prepared=run_params)


def best_chunk(n: int, multiple_of: int = 1) -> int:
    """Checkpoint chunk for two-level checkpointing of an n-step loop (``checkpoint_chunk``).

    The divisor c of n that is a multiple of ``multiple_of`` (pass ``save_every``: it must
    divide every chunk) closest to √n on a log scale, i.e. with the smallest
    max(c², n) / min(c², n) (memory ~ c + n/c; compared in exact integer arithmetic); a tie
    (c and n/c) goes to the smaller chunk. With ``multiple_of = 1`` that is the largest
    divisor <= √n.
    """
    for name, v in (("n", n), ("multiple_of", multiple_of)):
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise ValueError(f"best_chunk: {name} = {v!r}; allowed: integer >= 1")
    n, m = int(n), int(multiple_of)
    if n % m:
        raise ValueError(f"best_chunk: multiple_of = {m} must divide n = {n}")
    small = [d for d in range(1, math.isqrt(n) + 1) if n % d == 0]
    divisors = sorted(set(small) | {n // d for d in small})
    best: int | None = None
    best_key = (0, 0)  # set with best on the first admissible divisor
    for c in divisors:
        if c % m:
            continue
        key = (c * c, n) if c * c >= n else (n, c * c)  # the ratio key[0] / key[1] >= 1
        if best is None or key[0] * best_key[1] < best_key[0] * key[1]:
            best, best_key = c, key
    assert best is not None  # n itself is an admissible divisor (m divides n)
    return best
