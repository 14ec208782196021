"""InputStream: inputs generated inside the time loop equal the stored-grid inputs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.road import (
    filtered_noise_stream,
    filtered_noise_stream_profile,
    profile_filtered_noise,
    wheel_inputs,
)
from trackjax.simulate import InputStream, simulate
from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

MODEL = QuarterCar()
DT, N, V = 1e-3, 600, 40 / 3.6


@pytest.mark.parametrize("m", [1, 3])
def test_stream_equals_stored_profile_inputs(m):
    key = jax.random.PRNGKey(7)
    p = quarter_car_preset(strut="model1")
    stream = filtered_noise_stream(key, "D", V, DT, N, half_steps_per_sample=m)
    z, dx = filtered_noise_stream_profile(key, "D", V, DT, N, half_steps_per_sample=m)
    grid = wheel_inputs(z, dx, V, DT, N, x_start=dx)
    kw = dict(outputs=("tire_force", "body_acc"), running=("tire_force",), running_from=100)
    a = simulate(MODEL, p, stream, DT, **kw)
    b = simulate(MODEL, p, grid, DT, **kw)
    scale = float(jnp.max(jnp.abs(b.out["tire_force"])))
    np.testing.assert_allclose(a.out["tire_force"], b.out["tire_force"], atol=1e-11 * scale)
    np.testing.assert_allclose(a.out["body_acc"], b.out["body_acc"], rtol=1e-9, atol=1e-9)
    assert float(a.stats["tire_force"]["var"]) == pytest.approx(
        float(b.stats["tire_force"]["var"]), rel=1e-9)


def test_stream_gradient_checkpointed_equals_stored():
    key = jax.random.PRNGKey(3)
    base = quarter_car_preset(strut="model1")
    z, dx = filtered_noise_stream_profile(key, "C", V, DT, N)
    grid = wheel_inputs(z, dx, V, DT, N, x_start=dx)

    def var(p0, use_stream):
        p = dataclasses.replace(base, strut=dataclasses.replace(base.strut, p0=p0))
        u = filtered_noise_stream(key, "C", V, DT, N) if use_stream else grid
        s = simulate(MODEL, p, u, DT, outputs=(), running=("tire_force",), running_from=50,
                     checkpoint_chunk=24 if use_stream else None)
        return s.stats["tire_force"]["var"]

    g_stream = float(jax.grad(var)(base.strut.p0, True))
    g_grid = float(jax.grad(var)(base.strut.p0, False))
    assert np.isfinite(g_stream) and g_stream != 0.0
    assert g_stream == pytest.approx(g_grid, rel=1e-8)


def test_stream_profile_has_the_iso_variance_and_vmaps():
    """The streamed profile is the same OU process as profile_filtered_noise: its sample
    variance over many seeds matches sigma^2 (checked against the array generator)."""
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    zs = jax.vmap(lambda k: filtered_noise_stream_profile(k, "C", V, DT, 300)[0])(keys)
    ref = jax.vmap(lambda k: profile_filtered_noise(k, "C", V, 300 * V * DT, V * DT / 2))(keys)
    v_stream, v_ref = float(jnp.var(zs)), float(jnp.var(ref))
    assert v_stream == pytest.approx(v_ref, rel=0.25)
    p = quarter_car_preset(strut="model1")

    def var(k):
        u = filtered_noise_stream(k, "C", V, DT, 100)
        return simulate(MODEL, p, u, DT, outputs=(), running=("tire_force",)).stats[
            "tire_force"]["var"]

    run = jax.vmap(var)
    out = run(keys[:4])
    assert out.shape == (4,) and bool(jnp.all(jnp.isfinite(out))) and len(set(map(float, out))) == 4


def test_stream_bad_arguments():
    key = jax.random.PRNGKey(0)
    with pytest.raises(ValueError, match="half_steps_per_sample"):
        filtered_noise_stream(key, "C", V, DT, 10, half_steps_per_sample=0)
    with pytest.raises(ValueError, match="n_steps"):
        filtered_noise_stream(key, "C", V, DT, 0)
    with pytest.raises(ValueError, match="speed"):
        filtered_noise_stream(key, "C", -1.0, DT, 10)
    with pytest.raises(ValueError, match="n_steps"):
        simulate(MODEL, quarter_car_preset(), InputStream({}, None, None, 0), DT)
