"""Compile time of a 43-parameter design gradient of the tracked vehicle.

    python benchmarks/tracked_design_gradient.py

The objective of benchmarks/tracked_vehicle.py (4 seeds x 1 s, class E at 47 km/h,
checkpointed reverse mode, 2 CPU devices) differentiated w.r.t. 7 HPS-unit fields per
road-wheel station (p0, tube diameter, V0, tube length, the two seal frictions, the
cylinder oil volume: 42 values) and the tensioner pressure: the size of the per-station
designs of the high-dimensional design issue. Prints compile and run time (wall).
"""

import os
import sys
import time

import jax

jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

sys.argv = sys.argv[:1] + ["--seeds", "4", "--duration", "1"]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tracked_vehicle as tv  # noqa: E402

import trackjax as tj  # noqa: E402

FIELDS = ("p0", "tube_diameter", "v0", "tube_length", "f_piston", "f_rod",
          "cylinder_oil_volume")


def main():
    base = tj.inplane_preset("han2017_vehicle")
    u_np, n = tv.make_inputs(base, 4, 1.0)
    u = tv.shard(jax.tree_util.tree_map(jnp.asarray, u_np))
    unit = base.suspension.unit
    theta = jnp.concatenate([jnp.full(6, float(getattr(unit, f))) for f in FIELDS]
                            + [jnp.asarray([6.2e6])])
    chunk = tj.best_chunk(n)

    def obj(th, x):
        over = {f"suspension.unit.{f}": th[6 * i:6 * i + 6] for i, f in enumerate(FIELDS)}
        over["track.tension_pressure"] = th[-1]
        p = tj.replace(base, over)
        sol = tj.simulate(tv.MODEL, p, x, tv.DT, outputs=("gap", "wheel_force_dyn", "span_jump"),
                          save_every=tv.SAVE, checkpoint_chunk=chunk)
        o, load = sol.out, sol.prepared.static.wheel_load
        k0 = int(round(tv.SETTLE / (tv.DT * tv.SAVE)))

        def rms(a):
            return jnp.sqrt(jnp.mean(a[k0:] ** 2, axis=0))

        return (jnp.mean(rms(o["gap"])) / (0.058 / 3)
                + jnp.mean(rms(o["wheel_force_dyn"]) / (load / 3))
                + rms(o["span_jump"]) / (0.05 / 3))

    def grad(th, uu):
        return jax.value_and_grad(lambda t: jnp.mean(jax.vmap(lambda x: obj(t, x))(uu)))(th)

    t0 = time.perf_counter()
    co = jax.jit(grad).lower(theta, u).compile()
    tc = time.perf_counter() - t0
    t0 = time.perf_counter()
    v, g = jax.block_until_ready(co(theta, u))
    tr = time.perf_counter() - t0
    print(f"{theta.size}-parameter gradient: compile {tc:.1f} s, run {tr:.2f} s, "
          f"J = {float(v):.4f}, "
          f"finite {bool(jnp.all(jnp.isfinite(g)))}, nonzero {int(jnp.sum(g != 0))}", flush=True)


if __name__ == "__main__":
    main()
