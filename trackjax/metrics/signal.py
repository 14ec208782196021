"""Shared helpers of the metrics modules: input checks and the discrete-Fourier pieces.

Used by comfort.py, safety.py and spectra.py (not re-exported by trackjax.metrics):

* ``as_signal``: a 1-D floating signal of one instance (batch with ``jax.vmap``).
* ``check_discard``: the number of initial (settling) samples skipped, a static int.
* ``onesided_weights``: c_k of the one-sided spectrum of an n-point real FFT,
  c_k = 2 except c_0 = 1 and c_{n/2} = 1 (n even), so that the discrete Parseval theorem
  reads ``mean(x^2) = (1/n^2) sum_k c_k |X_k|^2``.
* ``rfft_freqs``: f_k = k / (n dt) [Hz], k = 0 .. n//2.
* ``abs2``: |z|^2 = re^2 + im^2 (differentiable at z = 0, unlike abs(z)**2).
* ``safe_sqrt``: sqrt with the double-``where`` trick (DESIGN.md item 5): value 0 and
  gradient 0 at x = 0 instead of inf/NaN.
"""

from __future__ import annotations

import operator

import jax.numpy as jnp
import numpy as np

__all__ = ["as_signal", "check_discard", "onesided_weights", "rfft_freqs", "abs2",
           "safe_sqrt"]


def as_signal(name: str, x) -> jnp.ndarray:
    """Return x as a floating 1-D jnp array of at least two samples, or raise naming `name`."""
    x = jnp.asarray(x)
    if x.ndim != 1:
        raise ValueError(
            f"{name} must be a 1-D array for one instance (got shape {x.shape}); "
            "batch several instances with jax.vmap"
        )
    if x.shape[0] < 2:
        raise ValueError(f"{name} must hold at least 2 samples (got {x.shape[0]})")
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(float)
    return x


def check_discard(discard, n: int) -> int:
    """`discard` (initial samples skipped for settling) must be a static int in [0, n - 2]."""
    try:
        d = operator.index(discard)
    except TypeError as exc:
        raise ValueError(
            f"discard = {discard!r} is not allowed; allowed: a Python int in [0, {n - 2}]"
        ) from exc
    if d < 0 or d > n - 2:
        raise ValueError(
            f"discard = {d} is out of range; allowed range: [0, {n - 2}] "
            f"(the signal has {n} samples and at least 2 must remain)"
        )
    return d


def onesided_weights(n: int) -> np.ndarray:
    """c_k of the one-sided spectrum of an n-point real FFT: 2, except 1 at DC and Nyquist."""
    c = np.full(n // 2 + 1, 2.0)
    c[0] = 1.0
    if n % 2 == 0:
        c[-1] = 1.0
    return c


def rfft_freqs(n: int, dt) -> jnp.ndarray:
    """Frequencies f_k = k / (n dt) [Hz] of an n-point real FFT (dt may be traced)."""
    return jnp.arange(n // 2 + 1).astype(jnp.result_type(dt)) / (n * dt)


def abs2(z: jnp.ndarray) -> jnp.ndarray:
    """|z|^2 written as re^2 + im^2 (differentiable everywhere, unlike abs(z)**2 at 0)."""
    return jnp.real(z) ** 2 + jnp.imag(z) ** 2


def safe_sqrt(x: jnp.ndarray) -> jnp.ndarray:
    """sqrt with the double-`where` trick: value 0 and gradient 0 (not inf/NaN) at x = 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def complex_dtype(dtype):
    """The complex dtype of the same precision as the real ``dtype`` (complex128 for
    float64, complex64 otherwise): explicit, so that strict dtype promotion holds."""
    return jnp.complex128 if jnp.dtype(dtype) == jnp.float64 else jnp.complex64
