"""Spectral estimates of one sampled signal: periodogram, Welch PSD, coherence, band averages.

All functions take a 1-D signal of one instance (batch with ``jax.vmap`` from outside), sampled
at a constant step ``dt`` [s], and are pure ``jax.numpy`` (jit/vmap/grad-safe). Segmenting is
static: it depends only on the signal length and on ``nperseg``/``overlap``, never on values.

Equations (N samples x_n, step dt, X_k = sum_n x_n exp(-2 pi i k n / N), f_k = k / (N dt)):

* One-sided periodogram (Parseval-normalised, no window, no detrending)::

      P_k = c_k |X_k|^2 dt / N,   c_k = 2 except c_0 = 1 and c_{N/2} = 1 (N even),

  so that ``sum_k P_k * df = mean(x^2)`` with df = 1 / (N dt) (discrete Parseval theorem).
  This is the same estimate as ``scipy.signal.periodogram(x, fs, window='boxcar',
  detrend=False, scaling='density')``.
* Welch's method (Welch 1967, IEEE Trans. Audio Electroacoust. AU-15, 70-73): K segments of
  ``nperseg`` samples, consecutive segments shifted by ``nperseg - noverlap`` with
  ``noverlap = floor(overlap * nperseg)``, each detrended by its mean and multiplied by a window
  w_n; the density is::

      P_xy(f_k) = c_k * mean_segments( conj(X_k^w) Y_k^w ) * dt / sum_n w_n^2,

  matching ``scipy.signal.welch``/``csd`` defaults (periodic Hann window, ``detrend='constant'``,
  ``scaling='density'``, mean average). Welch's PSD of white noise of variance sigma^2 is flat at
  2 sigma^2 dt.
* Magnitude-squared coherence (Bendat & Piersol, Random Data, 4th ed., eq. 5.91)::

      C_xy(f) = |P_xy(f)|^2 / (P_xx(f) P_yy(f)),  0 <= C_xy <= 1.

* Band average: the arithmetic mean of the spectral values whose frequencies lie in each band
  [e_i, e_{i+1}) of the given edges (NaN for a band that contains no frequency).
"""

from __future__ import annotations

import operator
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._validate import check_choice, check_positive, check_range
from trackjax.metrics.signal import abs2, as_signal, onesided_weights, rfft_freqs

WINDOWS = ("hann", "boxcar")


# --------------------------------------------------------------------------- helpers
def _window(window, nperseg: int) -> jnp.ndarray:
    if isinstance(window, str):
        check_choice("window", window, WINDOWS)
        if window == "boxcar":
            return jnp.ones(nperseg)
        n = jnp.arange(nperseg, dtype=jnp.result_type(float))
        return 0.5 - 0.5 * jnp.cos(2.0 * jnp.pi * n / nperseg)  # periodic (DFT-even) Hann
    w = jnp.asarray(window, dtype=float)
    if w.shape != (nperseg,):
        raise ValueError(
            f"window must be 'hann', 'boxcar' or an array of shape ({nperseg},) "
            f"(got shape {w.shape})"
        )
    return w


def _check_segmenting(n: int, nperseg, overlap) -> tuple[int, int]:
    try:
        nps = operator.index(nperseg)
    except TypeError as exc:
        raise ValueError(
            f"nperseg = {nperseg!r} is not allowed; allowed: an int in [2, {n}]"
        ) from exc
    if nps < 2 or nps > n:
        raise ValueError(
            f"nperseg = {nps} is out of range; allowed range: [2, {n}] (signal length)"
        )
    check_range("overlap", overlap, 0.0, 1.0, hi_open=True)
    noverlap = int(np.floor(float(overlap) * nps))
    return nps, nps - noverlap


def _segment_spectra(x, dt, nperseg, overlap, window):
    """Windowed, mean-detrended segment FFTs (K, nperseg//2+1), one-sided scale, frequencies."""
    nps, step = _check_segmenting(x.shape[0], nperseg, overlap)
    return _segment_kernel(x, dt, _window(window, nps), step)


@partial(jax.jit, static_argnums=3)
def _segment_kernel(x, dt, w, step):
    n, nps = x.shape[0], w.shape[0]
    nseg = 1 + (n - nps) // step
    idx = np.arange(nps)[None, :] + step * np.arange(nseg)[:, None]  # static gather indices
    seg = x[idx]
    seg = seg - jnp.mean(seg, axis=1, keepdims=True)
    spec = jnp.fft.rfft(seg * w[None, :], axis=1)
    scale = jnp.asarray(onesided_weights(nps)) * dt / jnp.sum(w**2)
    return spec, scale, rfft_freqs(nps, dt)


# --------------------------------------------------------------------------- public API
def periodogram(x, dt):
    """One-sided periodogram of one signal.

    x: signal [unit], shape (N,). dt: sample step [s], scalar > 0.
    Returns (f, p): frequencies [Hz], shape (N//2+1,), and the one-sided PSD [unit^2/Hz] with
    ``sum(p) * df == mean(x**2)`` (df = 1/(N dt)); no window, no detrending.
    """
    check_positive("dt", dt, "s")
    x = as_signal("x", x)
    n = x.shape[0]
    p = jnp.asarray(onesided_weights(n)) * abs2(jnp.fft.rfft(x)) * dt / n
    return rfft_freqs(n, dt), p


def welch(x, dt, nperseg, overlap=0.5, window="hann"):
    """Welch power spectral density of one signal (segment-averaged, windowed periodograms).

    x: signal [unit], shape (N,). dt: sample step [s] > 0. nperseg: samples per segment, static
    int in [2, N]. overlap: fraction of a segment shared with the next, in [0, 1).
    window: 'hann' (periodic), 'boxcar', or an array of shape (nperseg,).
    Returns (f, p): frequencies [Hz], shape (nperseg//2+1,), one-sided PSD [unit^2/Hz].
    """
    check_positive("dt", dt, "s")
    x = as_signal("x", x)
    spec, scale, f = _segment_spectra(x, dt, nperseg, overlap, window)
    return f, scale * jnp.mean(abs2(spec), axis=0)


def cross_spectrum(x, y, dt, nperseg, overlap=0.5, window="hann"):
    """Welch one-sided cross-spectral density P_xy = <conj(X) Y> [unit_x unit_y / Hz].

    Same arguments as `welch`; x and y must have the same length. Returns (f, p_xy) (complex).
    """
    check_positive("dt", dt, "s")
    x = as_signal("x", x)
    y = as_signal("y", y)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same shape (got {x.shape} and {y.shape})")
    sx, scale, f = _segment_spectra(x, dt, nperseg, overlap, window)
    sy, _, _ = _segment_spectra(y, dt, nperseg, overlap, window)
    return f, scale * jnp.mean(jnp.conj(sx) * sy, axis=0)


def coherence(x, y, dt, nperseg, overlap=0.5, window="hann"):
    """Magnitude-squared coherence C_xy = |P_xy|^2 / (P_xx P_yy), in [0, 1] (0 where P = 0).

    Same arguments as `welch`. Returns (f, c): frequencies [Hz] and coherence [-].
    """
    check_positive("dt", dt, "s")
    x = as_signal("x", x)
    y = as_signal("y", y)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same shape (got {x.shape} and {y.shape})")
    sx, scale, f = _segment_spectra(x, dt, nperseg, overlap, window)
    sy, _, _ = _segment_spectra(y, dt, nperseg, overlap, window)
    pxx = scale * jnp.mean(abs2(sx), axis=0)
    pyy = scale * jnp.mean(abs2(sy), axis=0)
    cross = jnp.mean(jnp.conj(sx) * sy, axis=0)
    pxy = scale.astype(cross.dtype) * cross
    den = pxx * pyy
    ok = den > 0
    return f, jnp.where(ok, abs2(pxy) / jnp.where(ok, den, 1.0), 0.0)


def band_average(f, p, edges):
    """Mean of spectral values p over the frequency bands [edges[i], edges[i+1]).

    f: frequencies [Hz], shape (M,). p: values at f (any unit), shape (M,).
    edges: band edges [Hz], shape (B+1,), strictly increasing.
    Returns shape (B,): the mean of p over each band; NaN for a band holding no frequency.
    """
    f = jnp.asarray(f)
    p = jnp.asarray(p)
    edges_c = None if isinstance(edges, jax.core.Tracer) else np.asarray(edges)
    if f.ndim != 1 or p.shape != f.shape:
        raise ValueError(f"f and p must be 1-D of the same shape (got {f.shape} and {p.shape})")
    if edges_c is not None:
        if edges_c.ndim != 1 or edges_c.size < 2:
            raise ValueError(
                f"edges must be 1-D with at least 2 entries (got shape {edges_c.shape})"
            )
        if not np.all(np.isfinite(edges_c)) or np.any(np.diff(edges_c) <= 0):
            raise ValueError(f"edges = {edges_c!r} must be finite and strictly increasing [Hz]")
    e = jnp.asarray(edges)
    inside = (f[None, :] >= e[:-1, None]) & (f[None, :] < e[1:, None])
    count = jnp.sum(inside, axis=1)
    total = jnp.sum(jnp.where(inside, p[None, :], 0.0), axis=1)
    return jnp.where(count > 0, total / jnp.maximum(count, 1).astype(total.dtype), jnp.nan)
