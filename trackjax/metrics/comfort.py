"""Ride-comfort metrics: RMS, ISO 2631-1 Wk weighting, absorbed power (TACOM), CAP and RCAP.

Every function takes a 1-D signal of one instance sampled at a constant step ``dt`` [s] (batch
with ``jax.vmap``), is pure ``jax.numpy`` and is jit/vmap/grad-safe. Spectral weightings are
applied with the FFT, i.e. the record is treated as one period of a periodic signal: a sinusoid
with a whole number of periods in the record is weighted exactly; otherwise skip the settling
transient with ``discard`` and use a record long compared with the slowest period of interest.

1. RMS (ISO 2631-1:1997, clause 6.1, eq. 1, discrete form)::

       a_rms = sqrt( mean_{n >= discard} x_n^2 )

2. ISO 2631-1:1997 Annex A frequency weighting Wk (vertical, seat surface, comfort/health),
   H(s) = H_h H_l H_t H_s, s = j 2 pi f, omega_i = 2 pi f_i (Annex A, Table A.2; the same
   parameters are tabulated in ISO 8041 for Wk):

       band-limiting high pass  H_h = s^2 / (s^2 + omega_1 s / Q_1 + omega_1^2)
       band-limiting low pass   H_l = omega_2^2 / (s^2 + omega_2 s / Q_2 + omega_2^2)
       a-v transition           H_t = (1 + s/omega_3) / (1 + s/(Q_4 omega_4) + s^2/omega_4^2)
       upward step              H_s = (omega_5/omega_6)^2 (1 + s/(Q_5 omega_5) + s^2/omega_5^2)
                                                        / (1 + s/(Q_6 omega_6) + s^2/omega_6^2)

   with f1 = 0.4 Hz, Q1 = Q2 = 1/sqrt(2), f2 = 100 Hz, f3 = f4 = 12.5 Hz, Q4 = 0.63,
   f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91, gain K = 1. Its magnitude reproduces the
   one-third-octave factors of ISO 2631-1 Table 3 to within 0.3 % (tests/test_metrics.py).
   The weighted RMS (ISO 2631-1 eq. 1 applied to the weighted signal) is computed with the
   discrete Parseval theorem::

       a_w^2 = (1/N^2) sum_k c_k |H(j 2 pi f_k)|^2 |X_k|^2,  f_k = k/(N dt),

   c_k = 2 except 1 at DC and at Nyquist (N even); ``wk_filter`` returns the weighted time
   signal irfft(H X).

3. Absorbed power, Lee-Pradko / TACOM method (Pradko, Lee & Kaluza 1966, ASME 66-WA/BHF-15;
   Lee & Pradko 1968, SAE 680091; human response filter of Lee & Lins 1973, as cited by seed 002
   section 6.1; used for the 6-W ride-limiting speed of the NATO Reference Mobility Model).
   The body is a filter whose squared output is the power it dissipates: P(t) = y(t)^2 with
   y = H_ap * a, the vertical acceleration a taken in ft/s^2 (the US Army unit), y in sqrt(W).
   H_ap here is the third-order human response filter of Project Chrono's
   ``ChAbsorbedPowerVertical`` (src/chrono/utils/ChFilters.cpp, used by its 6-W absorbed power
   speed tool; authors R. Serban, R. Gericke). Its published form is the bilinear (Tustin)
   discretisation; the continuous filter it discretises, recovered exactly (the test checks that
   ``scipy.signal.bilinear`` of it returns Chrono's coefficients), is::

       H_ap(s) = 14.5 s (s + 44) / ((s + 63)(s^2 + 24 s + 750))        [sqrt(W) / (ft/s^2)]

   For a sinusoid of RMS a_rms [m/s^2] at frequency f the mean absorbed power is
   P = K(f) a_rms^2 with K(f) = |H_ap(j 2 pi f)|^2 / 0.3048^2 [W/(m/s^2)^2] (peak near 4-5 Hz:
   K(5 Hz) = 2.109 W/(m/s^2)^2 = 0.1959 W/(ft/s^2)^2, so 6 W is reached at 1.69 m/s^2 = 0.172 g
   RMS at 5 Hz). NOTE: the coefficients above are not checked against the primary US Army
   sources (no original Lee-Pradko K(f) table or Lins filter report is in the reference
   material); treat absolute watts as the Chrono-TACOM formulation, and relative comparisons
   (RCAP) as the robust use.
   The mean absorbed power is the Parseval sum (1/N^2) sum_k c_k K(f_k) |X_k|^2.

4. Cumulative absorbed power and its relative value (seed 002, eq. 6.1)::

       CAP(T) = (1/T) integral_0^T P dt,        RCAP = CAP / CAP_max,

   discretised with T_k = (k+1) dt as CAP_k = sum_{i<=k} P_i dt / ((k+1) dt), so that the last
   value is the mean of P over the record. The comfort limit is 6 W (seed 002, citing Donahue &
   Hedrick 2003): ``ABSORBED_POWER_LIMIT_W``.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp

from trackjax._validate import check_positive
from trackjax.metrics.signal import (
    abs2,
    as_signal,
    check_discard,
    complex_dtype,
    onesided_weights,
    rfft_freqs,
    safe_sqrt,
)

# ISO 2631-1:1997 Annex A, Table A.2 (and ISO 8041), weighting Wk.
WK_F1 = 0.4  # band-limiting high-pass corner [Hz]
WK_Q1 = 1.0 / math.sqrt(2.0)
WK_F2 = 100.0  # band-limiting low-pass corner [Hz]
WK_Q2 = 1.0 / math.sqrt(2.0)
WK_F3 = 12.5  # a-v transition [Hz]
WK_F4 = 12.5
WK_Q4 = 0.63
WK_F5 = 2.37  # upward step [Hz]
WK_Q5 = 0.91
WK_F6 = 3.35
WK_Q6 = 0.91

# Human response filter for vertical absorbed power (Chrono ChAbsorbedPowerVertical, see 3.).
AP_GAIN = 14.5  # [sqrt(W) s / ft]
AP_ZERO = 44.0  # [1/s]
AP_POLE = 63.0  # [1/s]
AP_B1 = 24.0  # [1/s]
AP_B0 = 750.0  # [1/s^2]
M_PER_FT = 0.3048  # exact (international foot)
ABSORBED_POWER_LIMIT_W = 6.0  # comfort limit, seed 002 (Donahue & Hedrick 2003) [W]


def _signal_and_dt(name, x, dt, discard):
    check_positive("dt", dt, "s")
    x = as_signal(name, x)
    d = check_discard(discard, x.shape[0])
    return x[d:]


@partial(jax.jit, static_argnums=2)
def _parseval_weighted(x, dt, gain2_of_f):
    """(1/N^2) sum_k c_k g(f_k) |X_k|^2: mean square of x after a filter with |H|^2 = g."""
    n = x.shape[0]
    c = jnp.asarray(onesided_weights(n))
    g = gain2_of_f(rfft_freqs(n, dt))
    return jnp.sum(c * g * abs2(jnp.fft.rfft(x))) / n**2


@partial(jax.jit, static_argnums=2)
def _fft_filter(x, dt, h_of_f):
    """Circular FFT filtering of a real signal by the complex response H(j 2 pi f)."""
    n = x.shape[0]
    return jnp.fft.irfft(jnp.fft.rfft(x) * h_of_f(rfft_freqs(n, dt)), n=n)


# --------------------------------------------------------------------------- RMS
def rms(x, discard=0):
    """Root mean square of x[discard:] (ISO 2631-1 eq. 1) [unit of x].

    x: signal, shape (N,). discard: number of initial samples skipped (settling), static int.
    The square root uses the double-`where` trick, so the gradient is finite at x = 0.
    """
    x = as_signal("x", x)
    d = check_discard(discard, x.shape[0])
    return safe_sqrt(jnp.mean(x[d:] ** 2))


# --------------------------------------------------------------------------- ISO 2631-1 Wk
def _wk_complex(f):
    """Complex ISO 2631-1 Wk response H(j 2 pi f) at frequencies f [Hz] (dimensionless)."""
    f = jnp.asarray(f)
    s = 2j * jnp.pi * f.astype(complex_dtype(f.dtype))
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * v for v in (WK_F1, WK_F2, WK_F3, WK_F4, WK_F5, WK_F6))
    h_h = s**2 / (s**2 + w1 * s / WK_Q1 + w1**2)
    h_l = w2**2 / (s**2 + w2 * s / WK_Q2 + w2**2)
    h_t = (1.0 + s / w3) / (1.0 + s / (WK_Q4 * w4) + (s / w4) ** 2)
    h_s = (
        (w5 / w6) ** 2
        * (1.0 + s / (WK_Q5 * w5) + (s / w5) ** 2)
        / (1.0 + s / (WK_Q6 * w6) + (s / w6) ** 2)
    )
    return h_h * h_l * h_t * h_s


def _wk_gain2(f):
    return abs2(_wk_complex(f))


def wk_weighting(f):
    """Magnitude |Wk(f)| of the ISO 2631-1:1997 Annex A weighting at frequencies f [Hz] [-]."""
    return jnp.abs(_wk_complex(f))


def wk_weighted_rms(acc, dt, discard=0):
    """Wk frequency-weighted RMS acceleration a_w [m/s^2] (ISO 2631-1 eq. 1 on Wk-weighted a).

    acc: vertical seat acceleration [m/s^2], shape (N,). dt: sample step [s] > 0.
    discard: initial samples skipped before weighting (settling), static int.
    Applied in the frequency domain: |H(f)|^2 times the periodogram, summed (Parseval).
    """
    x = _signal_and_dt("acc", acc, dt, discard)
    ms = _parseval_weighted(x, dt, _wk_gain2)
    return safe_sqrt(ms)


def wk_filter(acc, dt):
    """Wk-weighted acceleration time signal a_w(t) [m/s^2], shape (N,) (circular FFT filter).

    acc: acceleration [m/s^2], shape (N,). dt: sample step [s] > 0.
    """
    check_positive("dt", dt, "s")
    return _fft_filter(as_signal("acc", acc), dt, _wk_complex)


# --------------------------------------------------------------------------- absorbed power
def _ap_complex(f):
    """H_ap(j 2 pi f) [sqrt(W)/(ft/s^2)] of the vertical human response filter (see 3.)."""
    f = jnp.asarray(f)
    s = 2j * jnp.pi * f.astype(complex_dtype(f.dtype))
    return AP_GAIN * s * (s + AP_ZERO) / ((s + AP_POLE) * (s**2 + AP_B1 * s + AP_B0))


def absorbed_power_coefficient(f):
    """K(f) = |H_ap(j 2 pi f)|^2 / 0.3048^2 [W/(m/s^2)^2]: mean absorbed power per squared RMS
    vertical acceleration of a sinusoid of frequency f [Hz] (P = K a_rms^2)."""
    return abs2(_ap_complex(f)) / M_PER_FT**2


def absorbed_power(acc, dt, discard=0):
    """Mean vertical absorbed power [W] (Lee-Pradko / TACOM, see module docstring, 3.).

    acc: vertical acceleration at the occupant [m/s^2], shape (N,). dt: sample step [s] > 0.
    discard: initial samples skipped (settling), static int.
    Computed as (1/N^2) sum_k c_k K(f_k) |X_k|^2 (Parseval).
    """
    x = _signal_and_dt("acc", acc, dt, discard)
    return _parseval_weighted(x, dt, absorbed_power_coefficient)


def absorbed_power_series(acc, dt):
    """Instantaneous absorbed power P(t) = (H_ap * a)^2 [W], shape (N,).

    acc: vertical acceleration [m/s^2], shape (N,) (converted to ft/s^2 for the filter).
    dt: sample step [s] > 0. Circular FFT filtering: skip the start (or use `discard` of the
    mean functions) if the record does not start in steady state.
    """
    check_positive("dt", dt, "s")
    x = as_signal("acc", acc)
    y = _fft_filter(x / M_PER_FT, dt, _ap_complex)
    return y**2


def cap(p, dt):
    """Cumulative absorbed power CAP(T_k) = (1/T_k) int_0^T_k P dt [W] (seed 002 eq. 6.1).

    p: instantaneous absorbed power [W], shape (N,). dt: sample step [s] > 0.
    Returns the time history, shape (N,), with T_k = (k+1) dt; the last value is mean(p).
    """
    check_positive("dt", dt, "s")
    p = as_signal("p", p)
    t = dt * jnp.arange(1, p.shape[0] + 1, dtype=p.dtype)
    return jnp.cumsum(p * dt) / t


def rcap(cap, cap_max):
    """Relative cumulative absorbed power RCAP = CAP / CAP_max [-] (seed 002 eq. 6.1).

    cap: CAP value or history [W]. cap_max: reference CAP [W] > 0 (seed 002 uses the basic
    model's CAP at the same point).
    """
    check_positive("cap_max", cap_max, "W")
    return jnp.asarray(cap) / cap_max
