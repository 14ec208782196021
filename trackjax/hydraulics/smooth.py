"""Smooth replacements for the non-smooth functions of the papers (DESIGN.md item 5).

Every function has a width parameter ``eps`` (same unit as its argument) and tends to
the exact non-smooth function as ``eps -> 0``. All are finite with finite gradients
everywhere, including at the kink, by the double-``where`` trick where a square root or
power would otherwise be evaluated at zero.

* ``smooth_abs(x, eps) = sqrt(x^2 + eps^2) - eps``  (exact at 0, error <= eps)
* ``smooth_sign(x, eps) = tanh(x/eps)``
* ``softplus(x, eps) = eps*log(1 + exp(x/eps))``   (smooth max(0, x), error <= eps*ln 2)
* ``smooth_min(a, b, eps) = a - softplus(a - b, eps)``
* ``sigmoid(x, eps) = 1/(1 + exp(-x/eps))``        (smooth step)
* ``safe_pow(x, p)`` = ``exp(p*log x)`` for x > 0, 0 otherwise, with gradients safe at 0
  (and faster than XLA's float64 pow, DESIGN.md item 11).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["smooth_abs", "smooth_sign", "softplus", "smooth_min", "sigmoid", "safe_pow"]


def smooth_abs(x, eps):
    """|x| smoothed: sqrt(x^2 + eps^2) - eps (exact at 0, error <= eps)."""
    return jnp.sqrt(x * x + eps * eps) - eps


def smooth_sign(x, eps):
    """sign(x) smoothed: tanh(x / eps)."""
    return jnp.tanh(x / eps)


def softplus(x, eps):
    """max(0, x) smoothed: eps log(1 + exp(x / eps)) (error <= eps ln 2)."""
    return eps * jnp.logaddexp(0.0, x / eps)


def smooth_min(a, b, eps):
    """min(a, b) smoothed: a - softplus(a - b, eps)."""
    return a - softplus(a - b, eps)


def sigmoid(x, eps):
    """Step H(x) smoothed: 1 / (1 + exp(-x / eps)), width eps."""
    return 0.5 * (1.0 + jnp.tanh(0.5 * x / eps))


def safe_pow(x, p):
    """x**p for x >= 0 (0 at x <= 0) with finite gradients everywhere."""
    pos = x > 0
    xs = jnp.where(pos, x, 1.0)
    return jnp.where(pos, jnp.exp(p * jnp.log(xs)), 0.0)
