"""Run a per-seed function over a batch of seeds: one call, any batch size, any devices.

``simulate_many(fn, params, inputs, sharding=..., batch_size=...)`` evaluates
``fn(params, inputs[i])`` for every seed ``i`` (the leading axis of every input leaf):

* ``sharding=None``: one device, ``jit(vmap(fn))``;
* ``sharding="all"`` (or a 1-D :class:`jax.sharding.Mesh`, or a sequence of devices): the
  seeds are split over the devices with ``jax.shard_map`` over a 1-D mesh named
  ``"seeds"`` (``NamedSharding(mesh, PartitionSpec("seeds"))`` for the inputs, parameters
  replicated). On a CPU, start Python with
  ``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`` so that each core is a
  device: XLA runs the time loop of one device on one thread, so without this a 2-core
  machine idles a core (benchmarks/README.md, "Sharding"). On several GPUs, or several
  hosts after ``jax.distributed.initialize()``, ``jax.devices()`` spans all of them and
  the same call spreads the seeds over every accelerator (recipe in
  benchmarks/README.md).
* ``batch_size=k``: on each device the local seeds run ``k`` at a time
  (``lax.map(..., batch_size=k)``, a loop over vmapped chunks). Large vmapped batches
  leave the cache: at B = 8192 chunks of 1024 were 2.0x (float64) / 2.7x (float32)
  faster than one vmap and used 1/8 of the temporary memory (benchmarks/variants.py #14).

The batch is padded to a multiple of the device count by repeating the last seed and
trimmed afterwards, so any B works. Seeds are independent, so every layout gives the
single-device result to rounding (tests/test_batch.py checks 4 host devices against 1).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import numpy as np
from jax import lax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["AXIS", "CPU_SHARD_CHUNK", "seed_mesh", "shard_seeds", "many", "simulate_many",
           "use_all_cores"]

AXIS = "seeds"


def seed_mesh(devices: Sequence | None = None) -> Mesh:
    """1-D mesh named ``"seeds"`` over ``devices`` (default: all devices of all hosts)."""
    devices = jax.devices() if devices is None else list(devices)
    if not devices:
        raise ValueError("devices: allowed: a non-empty sequence of jax devices")
    return Mesh(np.asarray(devices), (AXIS,))


def _mesh_of(sharding) -> Mesh | None:
    if sharding is None:
        return None
    if isinstance(sharding, Mesh):
        if sharding.axis_names != (AXIS,):
            raise ValueError(f"sharding: a Mesh must be 1-D with axis name {AXIS!r}; "
                             f"got axis names {sharding.axis_names}")
        return sharding
    if isinstance(sharding, str):
        if sharding != "all":
            raise ValueError(f"sharding = {sharding!r}; allowed: None, 'all', a 1-D Mesh "
                             "or a sequence of devices")
        return seed_mesh()
    return seed_mesh(sharding)


def _check_batch_size(batch_size):
    if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
        raise ValueError(f"batch_size = {batch_size!r}; allowed: None or an integer >= 1")


CPU_SHARD_CHUNK = 256
"""Seeds per vmapped chunk on each device of a multi-device CPU mesh when ``batch_size`` is
None (:func:`many`). Why: with 2 host devices on the 2-core machine, jax/jaxlib 0.10.2,
the sharded tracked vehicle deadlocks once a device's vmapped batch reaches 512 seeds
(B = 1024; B = 768 runs), for any run length: every XLA thread waits in Eigen's thread
pool (``WaitForWork``) and none holds work, an XLA:CPU runtime hang we could not
reduce further (benchmarks/README.md, "The sharded hang"). Chunks of 256 run, as
per-device batches of up to 384 did."""


def _per_device(fn, batch_size, cpu_mesh=False):
    if batch_size is None and not cpu_mesh:
        return jax.vmap(fn, in_axes=(None, 0))

    def body(p, xs):
        k = batch_size
        if k is None:  # multi-device CPU mesh: the safe chunk (CPU_SHARD_CHUNK)
            n = jax.tree_util.tree_leaves(xs)[0].shape[0]
            if n <= CPU_SHARD_CHUNK:
                return jax.vmap(fn, in_axes=(None, 0))(p, xs)
            k = CPU_SHARD_CHUNK
        return lax.map(lambda x: fn(p, x), xs, batch_size=int(k))

    return body


def many(fn: Callable, *, sharding=None, batch_size: int | None = None) -> Callable:
    """Compiled batched form of ``fn(params, inputs_of_one_seed) -> pytree``.

    Returns ``g(params, inputs)`` mapping inputs with a leading seed axis (already padded
    to a multiple of the device count when sharded; :func:`simulate_many` does that) to
    results with the same leading axis. Build it once and call it many times: each
    ``many`` call makes a new compiled function. On a mesh of several CPU devices,
    ``batch_size=None`` runs each device's seeds in chunks of :data:`CPU_SHARD_CHUNK`
    (a deadlock of XLA:CPU at larger per-device batches; see there).
    """
    _check_batch_size(batch_size)
    mesh = _mesh_of(sharding)
    cpu_mesh = (mesh is not None and mesh.devices.size > 1
                and all(d.platform == "cpu" for d in mesh.devices.flat))
    body = _per_device(fn, batch_size, cpu_mesh)
    if mesh is None:
        return jax.jit(body)
    spec = PartitionSpec(AXIS)
    mapped = jax.shard_map(body, mesh=mesh, in_specs=(PartitionSpec(), spec), out_specs=spec)
    return jax.jit(mapped, in_shardings=(NamedSharding(mesh, PartitionSpec()),
                                         NamedSharding(mesh, spec)),
                   out_shardings=NamedSharding(mesh, spec))


def shard_seeds(tree, mesh: Mesh):
    """Pad the leading (seed) axis of every leaf to a multiple of the mesh size (repeating
    the last seed) and place the leaves on the mesh, split along it. Returns (tree, B)."""
    leaves = jax.tree_util.tree_leaves(tree)
    if not leaves:
        raise ValueError("inputs: allowed: a pytree with at least one array (leading axis = seeds)")
    b = leaves[0].shape[0]
    for leaf in leaves:
        if leaf.shape[0] != b:
            raise ValueError(f"inputs: every leaf needs the same leading (seed) axis; got "
                             f"{[lf.shape[0] for lf in leaves]}")
    pad = -b % mesh.devices.size
    sharding = NamedSharding(mesh, PartitionSpec(AXIS))

    def fix(x):
        x = np.asarray(x)
        if pad:
            x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)], axis=0)
        return jax.device_put(x, sharding)

    return jax.tree_util.tree_map(fix, tree), b


def simulate_many(fn: Callable, params, inputs, *, sharding=None, batch_size: int | None = None):
    """``fn(params, inputs[i])`` for every seed ``i``; see the module docstring.

    Args:
      fn: per-seed function ``fn(params, inputs_of_one_seed) -> pytree`` (e.g. a
        ``simulate`` call followed by a metric).
      params: parameter pytree, shared by all seeds (replicated on every device).
      inputs: pytree whose leaves have the seed axis first, shape (B, ...).
      sharding: None (one device), "all", a 1-D Mesh named "seeds", or devices.
      batch_size: seeds per vmapped chunk on each device, or None (one vmap).

    Returns:
      the per-seed results, leading axis B (jax arrays).
    """
    mesh = _mesh_of(sharding)
    g = many(fn, sharding=mesh, batch_size=batch_size)
    if mesh is None:
        return g(params, inputs)
    sharded, b = shard_seeds(inputs, mesh)
    return jax.tree_util.tree_map(lambda x: x[:b], g(params, sharded))


def use_all_cores() -> int:
    """One CPU device per core if JAX's backend is not started yet; the device count.

    Call it before any JAX computation (the CLI and the reproduction commands do): once
    the backend is initialised (tests, notebooks) its devices are kept.
    """
    import os

    try:
        jax.config.update("jax_num_cpu_devices", os.cpu_count() or 1)
    except RuntimeError:
        pass  # backend already initialised: keep its devices
    return len(jax.devices())
