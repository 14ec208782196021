"""Small shared helpers for the tests (smooth analytic inputs on the half-step grid)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax.identify.params import ParamSpec
from trackjax.progress import Progress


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


class Recorder(Progress):
    """A quiet Progress that records stage messages and ticks (done, total, label)."""

    def __init__(self):
        super().__init__(quiet=True)
        self.messages, self.ticks = [], []

    def __call__(self, message):
        self.messages.append(message)

    def update(self, done, total, label=""):
        self.ticks.append((done, total, label))


def oscillator(theta, t):
    """Damped oscillator A exp(-t/tau) sin(2 pi f t + phi) + offset (a fit test problem)."""
    return theta["A"] * jnp.exp(-t / theta["tau"]) * jnp.sin(
        2 * jnp.pi * theta["f"] * t + theta["phi"]) + theta["offset"]


OSC_TRUE = {"A": 2.0, "tau": 0.8, "f": 3.2, "phi": 0.4, "offset": 0.1}
OSC_SPEC = {
    "A": ParamSpec(1.0),
    "tau": ParamSpec(0.5),
    "f": ParamSpec(3.0, "logit", lower=1.0, upper=6.0),
    "phi": ParamSpec(0.0, "none", scale=1.0),
    "offset": ParamSpec(0.0, "none", scale=0.5),
}
