"""trackjax.batch.simulate_many: chunked and sharded batches equal one vmap."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.batch import seed_mesh, simulate_many

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from trackjax.batch import simulate_many
    from trackjax.simulate import simulate
    from trackjax.road import RoadInput
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

    model, params, dt, n = QuarterCar(), quarter_car_preset(strut="model1"), 1e-3, 200
    t = 0.5 * dt * np.arange(2 * n + 1)
    amp = np.linspace(0.005, 0.02, 7)[:, None]  # 7 seeds: not a multiple of 4 devices
    q = amp * np.sin(2 * np.pi * 3.0 * t)
    qd = amp * 2 * np.pi * 3.0 * np.cos(2 * np.pi * 3.0 * t)

    def fn(p, u):
        s = simulate(model, p, u, dt, outputs=(), running=("tire_force",))
        return s.stats["tire_force"]["var"], s.y_final.z_b

    ref = simulate_many(fn, params, RoadInput(q, qd))
    res = {}
    import trackjax.batch as tb
    tb.CPU_SHARD_CHUNK = 1  # the multi-device CPU default chunks (2 seeds per device here)
    out = simulate_many(fn, params, RoadInput(q, qd), sharding="all")
    res["sharded_default_chunk"] = [float(np.max(np.abs(np.asarray(o) / np.asarray(r) - 1)))
                                    for o, r in zip(out, ref)] + [int(out[0].shape[0])]
    tb.CPU_SHARD_CHUNK = 256
    for name, kw in {"sharded": dict(sharding="all"),
                     "sharded_chunked": dict(sharding="all", batch_size=2),
                     "chunked": dict(batch_size=3)}.items():
        out = simulate_many(fn, params, RoadInput(q, qd), **kw)
        res[name] = [float(np.max(np.abs(np.asarray(o) / np.asarray(r) - 1)))
                     for o, r in zip(out, ref)] + [int(out[0].shape[0])]
    print("RESULT " + json.dumps({"devices": jax.device_count(), **res}))
    """
)


def test_sharded_and_chunked_equal_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    run = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    import json

    line = [ln for ln in run.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    res = json.loads(line[len("RESULT "):])
    assert res["devices"] == 4
    for name in ("sharded", "sharded_chunked", "chunked", "sharded_default_chunk"):
        dev_var, dev_z, b = res[name]
        assert b == 7, name  # padding trimmed
        assert dev_var <= 1e-12 and dev_z <= 1e-12, (name, dev_var, dev_z)


def test_bad_arguments_rejected():
    f = lambda p, x: x * p
    x = jnp.arange(4.0)
    with pytest.raises(ValueError, match="batch_size"):
        simulate_many(f, 1.0, x, batch_size=0)
    with pytest.raises(ValueError, match="sharding"):
        simulate_many(f, 1.0, x, sharding="some")
    with pytest.raises(ValueError, match="leading"):
        simulate_many(f, 1.0, (x, jnp.arange(3.0)), sharding="all")
    with pytest.raises(ValueError, match="devices"):
        seed_mesh([])
    np.testing.assert_allclose(simulate_many(f, 2.0, x, sharding=jax.devices()[:1]), 2 * x)
