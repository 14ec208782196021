"""Shard a batch of road seeds across devices (issue 7): the harness' use of ``trackjax.batch``.

``jax.vmap`` puts the whole seed batch on one device. On a CPU that means one thread
runs the time loop (XLA does not split a loop body over (B,) vectors between cores), so
a 2-core machine idles one core. Splitting the batch over devices fixes that: on CPU,
start Python with ``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`` and each
"device" runs its shard of seeds in its own thread; on GPUs/TPUs or several hosts the
same code spreads the seeds over accelerators (README "Sharding").

The batch axis is the leading axis of every input leaf; it is padded (by repeating the
last seed) to a multiple of the device count and trimmed afterwards, so any B works.
Each seed's computation is independent of the others, so the result is the single-device
result to rounding (checked by :func:`check` and ``tests/test_bench_smoke.py``).

    python benchmarks/sharding.py --check        # 4 host devices vs 1, prints max deviation
"""

from __future__ import annotations

import os
import sys

__all__ = ["seed_mesh", "shard_seeds", "many", "simulate_many", "check"]

AXIS = "seeds"  # = trackjax.batch.AXIS; jax is imported lazily (XLA_FLAGS first)


def seed_mesh(devices=None):
    """``trackjax.batch.seed_mesh``: 1-D mesh named "seeds" (default: all devices)."""
    from trackjax.batch import seed_mesh as _seed_mesh

    return _seed_mesh(devices)


def shard_seeds(tree, mesh):
    """``trackjax.batch.shard_seeds``: pad the seed axis to the mesh size and place it."""
    from trackjax.batch import shard_seeds as _shard_seeds

    return _shard_seeds(tree, mesh)


def many(fn, mesh):
    """``fn`` over seed-sharded inputs: ``trackjax.batch.many(fn, sharding=mesh)`` (one
    vmap per device under ``jax.shard_map``; params replicated)."""
    from trackjax.batch import many as batch_many

    return batch_many(fn, sharding=mesh)


def simulate_many(fn, params, inputs, mesh=None):
    """Run ``fn(params, inputs[i])`` for every seed i, the seeds split across ``mesh``.

    Returns the per-seed results (leading axis B, as numpy arrays on the host).
    """
    import jax
    import numpy as np

    mesh = seed_mesh() if mesh is None else mesh
    sharded, b = shard_seeds(inputs, mesh)
    out = many(fn, mesh)(params, sharded)
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:b], out)


def check(n_seeds=6, duration=0.5, dt=1e-3, settle=0.1):
    """Quarter-car DLC per seed on all devices vs on one device: (max rel. deviation, info)."""
    import jax
    import numpy as np
    from harness import quarter_car_workload

    wl = quarter_car_workload(duration=duration, dt=dt, settle=settle)
    inputs = wl.make_inputs(n_seeds)
    fn, params = wl.jax_per_seed(np.float64)
    one = simulate_many(fn, params, inputs, seed_mesh(jax.devices()[:1]))
    all_ = simulate_many(fn, params, inputs, seed_mesh())
    dev = float(np.max(np.abs(all_[0] / one[0] - 1.0)))
    return dev, {"devices": jax.device_count(), "seeds": n_seeds, "duration_s": duration,
                 "max_rel_dev_dlc": dev,
                 "max_abs_dev_state": float(np.max(np.abs(all_[1] - one[1])))}


def main(argv=None):
    import argparse
    import json

    ap = argparse.ArgumentParser(description="check sharded == single-device results")
    ap.add_argument("--check", action="store_true", required=True)
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--duration", type=float, default=0.5)
    a = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    dev, info = check(a.seeds, a.duration, settle=min(0.1, a.duration / 2))
    print("SHARDING " + json.dumps(info), flush=True)
    return 0 if dev <= 1e-12 else 1


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    sys.exit(main())
