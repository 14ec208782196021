"""Small shared helpers for the tests (smooth analytic inputs on the half-step grid)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class SineRoad(NamedTuple):
    q: jax.Array
    qdot: jax.Array


def sine_road(dt, n_steps, amps=(0.01, 0.004), freqs=(1.3, 7.1), phase=0.3):
    """Sum of sinusoids q(t) and its exact derivative on the half-step grid."""
    t = 0.5 * dt * np.arange(2 * n_steps + 1)
    q = sum(a * np.sin(2 * np.pi * f * t + phase) for a, f in zip(amps, freqs, strict=True))
    qd = sum(a * 2 * np.pi * f * np.cos(2 * np.pi * f * t + phase)
             for a, f in zip(amps, freqs, strict=True))
    return SineRoad(jnp.asarray(q), jnp.asarray(qd))


def sine_road_fn(amps=(0.01, 0.004), freqs=(1.3, 7.1), phase=0.3):
    def f(t):
        q = sum(a * np.sin(2 * np.pi * fr * t + phase) for a, fr in zip(amps, freqs, strict=True))
        qd = sum(a * 2 * np.pi * fr * np.cos(2 * np.pi * fr * t + phase)
                 for a, fr in zip(amps, freqs, strict=True))
        return q, qd

    return f
