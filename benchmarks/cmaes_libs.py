"""CMA-ES libraries side by side: ``cmaes`` (numpy, ask one / tell all) and ``evosax``
(jax: ask / tell of the whole population, jit-compiled), at d = 48 and the default
population lambda = 4 + floor(3 ln d) = 15.

    python benchmarks/cmaes_libs.py --lib cmaes            # in the project venv
    /tmp/evx/bin/python benchmarks/cmaes_libs.py --lib evosax   # evosax in its own venv

(evosax pulls flax / orbax and pins its own jax: install it in a throwaway venv,
``python3 -m venv /tmp/evx && /tmp/evx/bin/pip install evosax``, never in the project's.)

Measured, median over ``--repeats`` blocks of ``--gens`` generations, after a warm-up
block (compilation excluded):

1. ``ask_tell_ms``: one generation's ask + tell with the objective excluded (fitness
   values drawn beforehand); cmaes with bounds [0, 1]^d (how optimize.gradient_free uses
   it: a sample outside the box is redrawn, up to 100 times) and without, and with bounds
   plus the ``should_stop`` test each generation (as ``cma_es`` runs it);
2. ``gens_per_s``: generations per second including the evaluation of a rotated
   ellipsoid f(x) = sum_i 10^(6 (i-1)/(d-1)) (R (x - 0.3))_i^2 (R a fixed random
   rotation), jitted and vmapped over the population in jax for both libraries; for
   evosax also one fused ``lax.scan`` over the whole block (no Python per generation).

In optimize/ the objective is a batch of simulations, 10^-1 to 10^2 s per generation, so
the library's own cost (below 1 ms per generation here) does not decide the choice.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

D = 48


def _ellipsoid(d, seed=0):
    import jax
    import jax.numpy as jnp
    import numpy as np

    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(d, d)))
    r = jnp.asarray(q)
    scale = jnp.asarray(10.0 ** (6.0 * np.arange(d) / (d - 1)))

    def f(x):
        y = r @ (x - 0.3)
        return jnp.sum(scale * y ** 2)

    return jax.jit(jax.vmap(f))


def _median_block(step, gens, repeats):
    """Median seconds per generation of ``repeats`` blocks of ``gens`` calls of step()
    after one warm-up block."""
    step(gens)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        step(gens)
        out.append((time.perf_counter() - t0) / gens)
    return statistics.median(out)


def bench_cmaes(gens, repeats):
    import cmaes
    import numpy as np

    lam = 4 + math.floor(3 * math.log(D))
    f = _ellipsoid(D)
    res = {"library": f"cmaes {cmaes.__version__}", "d": D, "popsize": lam}
    rng = np.random.default_rng(0)

    def make(bounds):
        es = cmaes.CMA(mean=np.full(D, 0.5), sigma=0.3, seed=0, population_size=lam,
                       bounds=np.tile([0.0, 1.0], (D, 1)) if bounds else None)
        return es

    for bounds in (True, False):
        es = make(bounds)

        def ask_tell(n, es=es):
            for _ in range(n):
                xs = [es.ask() for _ in range(lam)]
                fit = rng.random(lam)
                es.tell(list(zip(xs, fit.tolist(), strict=True)))

        key = "ask_tell_ms_bounds" if bounds else "ask_tell_ms_nobounds"
        res[key] = 1e3 * _median_block(ask_tell, gens, repeats)
        if bounds:  # as optimize.gradient_free.cma_es runs it: the stopping test each time
            es = make(True)

            def ask_tell_stop(n, es=es):
                for _ in range(n):
                    xs = [es.ask() for _ in range(lam)]
                    es.tell(list(zip(xs, rng.random(lam).tolist(), strict=True)))
                    es.should_stop()

            res["ask_tell_stop_ms_bounds"] = 1e3 * _median_block(ask_tell_stop, gens, repeats)

        es = make(bounds)

        def full(n, es=es):
            for _ in range(n):
                x = np.array([es.ask() for _ in range(lam)])
                fit = np.asarray(f(x))
                es.tell(list(zip(x, fit.tolist(), strict=True)))

        key = "gens_per_s_bounds" if bounds else "gens_per_s_nobounds"
        res[key] = 1.0 / _median_block(full, gens, repeats)
    return res


def bench_evosax(gens, repeats):
    import evosax
    import jax
    import jax.numpy as jnp
    from evosax.algorithms import CMA_ES

    jax.config.update("jax_enable_x64", True)
    lam = 4 + math.floor(3 * math.log(D))
    f = _ellipsoid(D)
    es = CMA_ES(population_size=lam, solution=jnp.zeros(D))
    params = es.default_params.replace(std_init=0.3)
    key = jax.random.PRNGKey(0)
    state0 = es.init(key, jnp.full(D, 0.5), params)
    ask = jax.jit(es.ask)
    tell = jax.jit(es.tell)
    version = getattr(evosax, "__version__", None)
    if version is None:
        from importlib.metadata import version as _v

        version = _v("evosax")
    res = {"library": f"evosax {version}", "jax": jax.__version__, "d": D, "popsize": lam}
    st = {"s": state0, "k": key}

    def ask_tell(n):
        s, k = st["s"], st["k"]
        for _ in range(n):
            k, k1, k2, k3 = jax.random.split(k, 4)
            x, s = ask(k1, s, params)
            fit = jax.random.uniform(k3, (lam,))
            s, _ = tell(k2, x, fit, s, params)
        jax.block_until_ready(s)
        st["s"], st["k"] = s, k

    res["ask_tell_ms"] = 1e3 * _median_block(ask_tell, gens, repeats)

    @jax.jit
    def step(s, k):
        k, k1, k2 = jax.random.split(k, 3)
        x, s = es.ask(k1, s, params)
        s, _ = es.tell(k2, x, f(x), s, params)
        return s, k

    st = {"s": state0, "k": key}

    def full(n):
        s, k = st["s"], st["k"]
        for _ in range(n):
            s, k = step(s, k)
        jax.block_until_ready(s)
        st["s"], st["k"] = s, k

    res["gens_per_s_jit_step"] = 1.0 / _median_block(full, gens, repeats)

    @jax.jit
    def scan(s, k):
        def body(c, _):
            return step(*c), None

        (s, k), _ = jax.lax.scan(body, (s, k), None, length=gens)
        return s, k

    def fused(n):
        assert n == gens
        s, k = scan(st["s"], st["k"])
        jax.block_until_ready(s)
        st["s"], st["k"] = s, k

    st = {"s": state0, "k": key}
    res["gens_per_s_scan"] = 1.0 / _median_block(fused, gens, repeats)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lib", choices=("cmaes", "evosax"), required=True)
    ap.add_argument("--gens", type=int, default=200, help="generations per timed block")
    ap.add_argument("--repeats", type=int, default=5, help="timed blocks (median)")
    a = ap.parse_args(argv)
    if a.gens < 1 or a.repeats < 1:
        raise ValueError(f"--gens = {a.gens}, --repeats = {a.repeats}; allowed: >= 1")
    import jax

    jax.config.update("jax_enable_x64", True)
    res = (bench_cmaes if a.lib == "cmaes" else bench_evosax)(a.gens, a.repeats)
    res.update({"gens": a.gens, "repeats": a.repeats, "device": str(jax.devices()[0])})
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
