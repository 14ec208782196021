"""Road inputs: ISO 8608 random profiles, tyre contact filter, obstacles, measured profiles.

Every profile is a 1-D array ``z`` [m] of elevations on the uniform spatial grid
``x_k = k*dx``, ``k = 0 .. M-1``, ``M = round(length/dx) + 1`` (both ends included).
:func:`wheel_inputs` turns a profile into the input arrays ``q``, ``qdot`` on the
half-step time grid of :mod:`trackjax.simulate` (``t_j = j*dt/2``, ``j = 0 .. 2N``).
All generators are pure ``jax.numpy``: ``jit`` and ``vmap`` over ``key`` pass through;
``length``, ``dx``, ``contact_length`` and ``road_class`` are static Python values (they fix
array shapes).

Equations and sources
---------------------
(E1) ISO 8608:2016 displacement PSD, also seed 001 (Han et al. 2017) eq. 8::

        Gd(n) = Gd(n0) * (n/n0)**(-w),   n0 = 0.1 cycles/m,  w = 2 (waviness)

     one-sided in spatial frequency n [cycles/m], unit m^3, so that the variance is
     ``int_0^inf Gd(n) dn``. ``Gd(n0)`` per class is the class's geometric mean
     (:data:`ISO8608_GQ0`): A = 16e-6 m^3, each further class x4, H = 262144e-6 m^3.
     The papers write it ``Gq``; here ``Gq(n0)`` and ``Gd(n0)`` are the same number.

(E2) Filtered white noise, seed 003 eq. 17, as implemented here (see ambiguity 1, 2)::

        q'(t) + 2*pi*f0*q(t) = 2*pi*n0*sqrt(Gq(n0)*v) * w(t),
        E[w(t) w(t+tau)] = (1/2) delta(tau)     (one-sided PSD of w equal to 1)

     with f0 = 0.0628 Hz (the paper's value) and constant speed v [m/s]. Its one-sided
     spatial PSD is ``Gq(n0) n0^2 / (n^2 + (f0/v)^2)``, i.e. E1 with w = 2 for
     ``n >> f0/v`` and flat below the corner ``f0/v`` [cycles/m]. The stationary
     variance is ``sigma^2 = pi n0^2 Gq(n0) v / (2 f0)``. E2 is a statement about the
     road, not about the integrator: it is sampled in space (E3) on a spacing chosen for
     the road (:data:`ROAD_DX`), never on the time step (ambiguity 11).

(E3) Exact discretisation of E2 (an Ornstein-Uhlenbeck process) on ``x_k = k*dx``,
     i.e. time step ``h = dx/v`` (Gillespie 1996, Phys. Rev. E 54, 2084, eq. 1.8)::

        q_{k+1} = phi q_k + sigma sqrt(1 - phi^2) xi_{k+1},  phi = exp(-2 pi f0 h),
        q_0 = sigma xi_0,  xi_k ~ N(0, 1) i.i.d.

     exact in distribution for every ``dx`` (no discretisation error) and stationary
     from the first sample (no transient). The sampled sequence is an AR(1) whose PSD is
     E2 aliased about the Nyquist frequency ``1/(2 dx)``; for ``f0/v << n`` this is
     ``Gq(n0) n0^2 pi^2 dx^2 / sin^2(pi n dx)``, i.e. E1 times
     ``(pi n dx)^2/sin^2(pi n dx)`` (+0.8 % at n = 2 cycles/m with dx = 0.025 m, +3.4 %
     with dx = 0.05 m). The road is band-limited by its spacing: the piecewise-linear
     profile the wheel rolls over (E7) carries E1 times about ``sinc^2(pi n dx)`` up to
     ``1/(2 dx)`` and little above. Its slope has the one-sided PSD
     ``(2 pi n)^2 Gd(n) = (2 pi n0)^2 Gq(n0)`` (flat, "white"): the slope variance grows
     like ``1/dx``, which is why a point-contact tyre with damping needs E8.

(E4) Spectral synthesis, ISO 8608:2016 Annex (random-phase sum of cosines) with E1::

        z(x) = sum_i sqrt(2 Gd(n_i) dn) cos(2 pi n_i x + phi_i),
        n_i = i dn,  dn = 1/L,  L = (M-1) dx,  phi_i ~ U[0, 2 pi) i.i.d.,

     over ``n_min <= n_i <= n_max`` (other components zero, the mean too), summed by one
     inverse real FFT (``jnp.fft.irfft``) of length ``M - 1``. Each component carries
     variance ``Gd(n_i) dn``. The profile is periodic with period ``L``
     (``z[M-1] == z[0]``), so a run longer than L repeats it.

(E5) Sinusoid, seed 000 (Solomon & Padmanabhan 2011, ``Z_g``, wavelength lambda)::

        z(x) = 0 for x < x_s,   z(x) = A sin(2 pi (x - x_s)/lambda) for x >= x_s.

(E6) Triangular obstacle, seed 002 (2S1 platform: base b = 142 mm, height h = 71 mm)::

        z(x) = (2h/b) [r(x - x_p) - 2 r(x - x_p - b/2) + r(x - x_p - b)],  r(u) = max(0, u)

     an isosceles triangle whose rise starts at ``x_p`` (``position``), apex at
     ``x_p + b/2`` (for s = 0 evaluated as ``h max(0, 1 - |x - x_p - b/2|/(b/2))``, exactly
     zero off the obstacle). With ``smooth = s > 0``, ``r(u) = s log(1 + exp(u/s))`` (DESIGN.md
     item 5): three smooth corners, apex lowered by ``(4 ln 2) h s / b``, exact as s -> 0.

(E7) Wheel inputs: wheel i, a distance ``d_i >= 0`` behind the leading wheel, sees::

        q_i(t) = z(x_s + v t - d_i),        qdot_i(t) = v z'(x_s + v t - d_i)

     with ``z`` linearly interpolated and ``z'`` the central-difference slope
     ``(z_{k+1} - z_{k-1})/(2 dx)`` (one-sided at the two ends) interpolated linearly, at
     the half-step times ``t_j = j dt/2``: the interpolation happens in x, at any ratio of
     ``dx`` to ``v dt/2``, so q(t) and qdot(t) are functions of t that do not depend on
     dt (a smaller dt samples the same functions more densely; only when ``v dt/2`` is a
     multiple of ``dx`` are they plain slices of the nodes). Hence
     ``q_i(t) = q_0(t - d_i/v)``: the following wheel sees the same profile delayed by
     ``d_i/v``. ``qdot`` is continuous in t (the exact derivative of the piecewise
     linear q jumps at every node); it equals dq/dt to O(dx^2) on smooth profiles.

(E8) Tyre contact-patch (enveloping) filter, the "fixed footprint" tyre of Captain,
     Boghani & Wormley (1979, Vehicle System Dynamics 8, 1-32): a tyre of contact length
     ``l_c`` follows the mean of the road over its footprint, so the point contact of the
     vehicle model is fed::

        z_c(x) = (1/l_c) int_{x - l_c/2}^{x + l_c/2} z_lin(s) ds,   l_c > 0
        H(n) = sin(pi n l_c)/(pi n l_c) = sinc(pi n l_c)          (transfer function)

     with ``z_lin`` the piecewise-linear profile (E7); ``l_c = 0`` is the point contact.
     It is evaluated exactly at the nodes, ``z_c,k = sum_j w_j z_{k+j}``, ``|j| <= J =
     floor(l_c/(2 dx)) + 1``, ``w_j = (1/(2a)) int_{-a}^{a} hat(u - j) du`` with
     ``a = l_c/(2 dx)`` and ``hat(u) = max(0, 1 - |u|)`` (so ``sum_j w_j = 1``), and then
     interpolated as in E7. The node filter's gain (:func:`contact_filter_gain`) is
     ``W(n) = sum_k H(n + k/dx) sinc^2(pi (n + k/dx) dx)``: H times the linear
     interpolation's ``sinc^2(pi n dx)`` (0.992 at 1 cycle/m, 0.968 at 2 cycles/m for
     dx = 0.05 m) plus aliases below 1e-3. Numbers for the seed003_truck tyre (l_c =
     0.477 m, quarter_car preset): |H|^2 = 1/2 at n = 0.93 cycles/m (wavelength 1.08 m,
     10.3 Hz at 40 km/h), first zero at 1/l_c = 2.10 cycles/m, side lobes
     ``|H| <= 1/(pi n l_c)`` (0.067 at the 10 cycles/m Nyquist of dx = 0.05 m). The slope
     the tyre damper sees has variance ``(2 pi n0)^2 Gq(n0) / (2 l_c)`` (from
     ``int_0^inf sinc^2(pi n l) dn = 1/(2 l)``), finite and independent of dx and dt,
     instead of ``(2 pi n0)^2 Gq(n0) / (2 dx)``: about dx/l_c = 1/10 of it at dx = 0.05 m,
     1/86 of the half-step grid's (dx = v dt/2) at 40 km/h and dt = 1 ms. The moving average as a
     linear low-pass model of tyre enveloping: also Beres (1987, Int. J. Vehicle Design 8,
     485-503).

(E9) Quarter-car road (:func:`quarter_car_road`): E3 (or E4) on the fixed spacing ``dx``
     (default :data:`ROAD_DX` = 0.05 m, band limit 10 cycles/m: E8 with the preset l_c
     leaves ``|H|^2 <= 0.0045`` of the power there), filtered by E8 and fed
     by E7 with the wheel starting on node 1 (a central slope from the first step). Why
     0.05 m: the share of E8's slope variance above the band limit n_N = 1/(2 dx) is
     about ``1/(pi^2 l_c n_N)`` = 2 % for l_c = 0.477 m, and the position PSD is within
     3.4 % of E1 |H|^2 up to 2 cycles/m (E3, E8). Measured (seed003_truck Model 2, class
     C, 40 km/h, 96 seeds x 20 s, dt = 0.5 ms, independent roads per dx): mean DLC 0.119
     / 0.124 / 0.121 / 0.119 (standard error 0.003) at dx = 0.1 / 0.05 / 0.025 /
     0.0125 m, flat; with a point contact (l_c = 0) it grows, 0.129 / 0.137 / 0.142 /
     0.152, as the slope variance ~1/dx says it must. :func:`filtered_noise_stream`
     builds the same road inside the time loop. The half-step grid ``grid="half_step"``
     is E3/E4 at ``dx = v dt/2`` without E8, so the road itself changes with dt
     (ambiguity 11).

Ambiguities resolved
--------------------
1. Seed 003 eq. 17 prints ``2 pi n0 sqrt(Gq(n0)) v(t) w(t)``. With ``w`` white noise
   [s^-1/2], that right-hand side has the wrong unit and gives a spatial PSD growing like
   v; dimensional analysis (and the derivation from E1 with x = v t) requires
   ``sqrt(Gq(n0) v)``. We use ``sqrt(v)``.
2. "Unit white noise" is ambiguous by a factor 2 (one- vs two-sided). We fix the noise
   intensity so that the spatial PSD of E2 equals E1 for ``n >> f0/v``: that is a white
   noise of one-sided PSD 1 (two-sided 1/2), see E2.
3. Seed 003 calls n0 "0.1 m"; it is 0.1 cycles/m (ISO 8608). It also writes "ISO 8068".
4. f0 = 0.0628 Hz is a temporal frequency, so E2's spatial corner ``f0/v`` moves with
   speed (0.0057 cycles/m at 40 km/h); below it the PSD is flat, not E1.
5. ISO 8608 classes are ranges; a class letter stands for its geometric-mean ``Gd(n0)``.
6. E4: the Nyquist component (if ``M - 1`` is even and ``n_max`` reaches it) is
   ``A cos(phi) (-1)^k``, of expected variance ``Gd dn`` like the others. The sum runs
   over ``n_i = i/L`` with ``L = round(length/dx)*dx`` (``length`` rounded to the grid).
7. E5 starts at phase 0: z is continuous at ``x_s`` but its slope jumps by
   ``2 pi A/lambda`` (a real road would start smoothly; add a ramp outside if needed).
8. E6: ``position`` is the start of the rise (where the first wheel "reaches the
   obstacle" in seed 002), not the apex.
9. :func:`load_profile` returns stations and elevations as in the file (absolute
   elevation, station origin of the survey). :func:`wheel_inputs` measures distance from
   the first sample, so resample with ``dx`` first and remove any offset or trend you
   do not want the vehicle to see.
10. :func:`repeat_profile` tiles the samples (period M*dx): a measured surface is not
    periodic, so every seam is a step of ``z[0] - z[-1]`` over one dx (6.5 mm for the
    shared Belgian-block scan). It adds content at ``1/(M dx)`` and its harmonics.
11. A road sampled at ``dx = v dt/2`` ("one sample per half step: no interpolation
    error") has, with E3, the band limit 1/(2 dx) = 1/(v dt) and a slope white up to it:
    the tyre damper's force ``c_t (qdot - z_a')`` then has a variance growing like 1/dt,
    and seed003_truck Model 2 on class C at 40 km/h gives a mean DLC of 0.141 / 0.180 /
    0.190 / 0.239 / 0.309 at dt = 4 / 2 / 1 / 0.5 / 0.25 ms. The road is therefore defined
    in space (dx, l_c) and only sampled in time; the half-step sampling is available as
    ``grid="half_step"`` and warns (:class:`StepDependentRoadWarning`) when it feeds a
    damped tyre.
"""

from __future__ import annotations

import math
import warnings
from functools import partial
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from trackjax._validate import check_choice, check_nonnegative, check_positive, check_range
from trackjax.metrics.signal import complex_dtype
from trackjax.simulate import InputStream

__all__ = [
    "ISO8608_GQ0",
    "ISO8608_N0",
    "ROAD_DX",
    "ROAD_GRIDS",
    "ROAD_METHODS",
    "RoadInput",
    "StepDependentRoadWarning",
    "contact_filter_gain",
    "quarter_car_road",
    "iso8608_gq0",
    "iso8608_psd",
    "profile_filtered_noise",
    "filtered_noise_stream",
    "filtered_noise_stream_profile",
    "profile_spectral",
    "sinusoid_profile",
    "triangular_obstacle_profile",
    "load_profile",
    "repeat_profile",
    "wheel_inputs",
]

ISO8608_N0 = 0.1
"""Reference spatial frequency n0 of ISO 8608 [cycles/m]."""

ISO8608_GQ0 = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
"""Geometric-mean displacement PSD Gd(n0) per ISO 8608 class [m^3], A = 16e-6 .. H."""

_CLASSES = tuple(ISO8608_GQ0)


class RoadInput(NamedTuple):
    """Road input on the half-step time grid (a pytree for :func:`trackjax.simulate`).

    q: road elevation under each wheel [m], shape (2N+1,) or (2N+1, n_wheels).
    qdot: its time derivative [m/s], same shape.
    """

    q: jax.Array
    qdot: jax.Array


def _grid_size(length, dx) -> int:
    """Number of samples M of a profile of ``length`` on spacing ``dx`` (both validated)."""
    check_positive("length", length, "m")
    check_positive("dx", dx, "m")
    m = int(round(length / dx)) + 1
    if m < 3:
        raise ValueError(
            f"length = {length!r} m with dx = {dx!r} m gives {m} samples; "
            "allowed: length >= 2*dx (at least 3 samples)"
        )
    return m


def iso8608_gq0(road_class: str) -> float:
    """Gd(n0) [m^3] of ISO 8608 class ``road_class`` ("A" .. "H", geometric mean)."""
    check_choice("road_class", road_class, _CLASSES)
    return ISO8608_GQ0[road_class]


def _check_waviness(waviness) -> None:
    check_range("waviness", waviness, 0.0, 5.0, lo_open=True)


def _psd(n, gq0, waviness):
    """E1 without validation; ``n`` must be > 0."""
    return gq0 * jnp.exp(-waviness * jnp.log(n / ISO8608_N0))


def iso8608_psd(n, road_class: str, waviness=2.0):
    """One-sided ISO 8608 displacement PSD Gd(n) [m^3] (E1).

    n: spatial frequency [cycles/m], > 0, any shape. waviness: exponent w, (0, 5].
    """
    gq0 = iso8608_gq0(road_class)
    check_positive("n", n, "cycles/m")
    _check_waviness(waviness)
    return _psd(jnp.asarray(n, dtype=jnp.result_type(float)), gq0, waviness)


def profile_filtered_noise(key, road_class: str, speed, length, dx, f0=0.0628):
    """Random profile from seed 003 eq. 17 (E2), sampled exactly (E3).

    Args:
      key: ``jax.random`` key.
      road_class: ISO 8608 class "A" .. "H".
      speed: vehicle speed v [m/s], > 0 (may be traced).
      length: profile length [m], > 0 (static).
      dx: sample spacing [m], > 0 (static).
      f0: lower boundary frequency of eq. 17 [Hz], > 0 (seed 003: 0.0628 Hz).

    Returns:
      z [m], shape (round(length/dx) + 1,), stationary zero-mean OU samples at x_k = k*dx.
    """
    gq0 = iso8608_gq0(road_class)
    check_positive("speed", speed, "m/s")
    check_positive("f0", f0, "Hz")
    m = _grid_size(length, dx)
    sigma = jnp.sqrt(math.pi * ISO8608_N0**2 * gq0 * speed / (2.0 * f0))
    a_h = 2.0 * math.pi * f0 * dx / speed  # decay per sample, 2 pi f0 h
    return _ou_samples(key, sigma, jnp.exp(-a_h), sigma * jnp.sqrt(-jnp.expm1(-2.0 * a_h)), m)


def _ou_constants(road_class, speed, dx, f0):
    """E3 constants (sigma, phi, sqrt(1 - phi^2)) for spacing dx [m]; speed may be traced."""
    gq0 = iso8608_gq0(road_class)
    check_positive("speed", speed, "m/s")
    check_positive("f0", f0, "Hz")
    sigma = jnp.sqrt(math.pi * ISO8608_N0**2 * gq0 * speed / (2.0 * f0))
    a_h = 2.0 * math.pi * f0 * dx / speed  # decay per sample, 2 pi f0 h
    return sigma, jnp.exp(-a_h), jnp.sqrt(-jnp.expm1(-2.0 * a_h))


# ----------------------------------------------------------------- contact filter (E8)


def _hat_integral(u):
    """P(u) = int_{-inf}^u max(0, 1 - |s|) ds."""
    u = np.clip(u, -1.0, 1.0)
    return np.where(u < 0.0, 0.5 * (1.0 + u) ** 2, 1.0 - 0.5 * (1.0 - u) ** 2)


def _contact_weights(contact_length, dx) -> np.ndarray:
    """E8 node weights w_j, j = -J .. J (numpy, shape (2J+1,), sum 1); [1.] for l_c = 0."""
    check_nonnegative("contact_length", contact_length, "m")
    check_positive("dx", dx, "m")
    a = float(contact_length) / (2.0 * float(dx))
    if a == 0.0:
        return np.ones(1)
    j = np.arange(-(math.floor(a) + 1), math.floor(a) + 2, dtype=float)
    w = (_hat_integral(a - j) - _hat_integral(-a - j)) / (2.0 * a)
    return w / w.sum()


def contact_filter_gain(n, contact_length, dx=None):
    """Gain of the tyre contact-patch filter (E8) at spatial frequency n [cycles/m].

    dx None: the continuous moving average over ``contact_length`` l_c [m] (>= 0),
    ``sinc(pi n l_c)``; dx [m] > 0: the exact gain ``sum_j w_j cos(2 pi n j dx)`` of the
    filter as applied to nodes of spacing dx (E8's W(n)). n: any shape, >= 0.
    """
    n = np.asarray(n, dtype=float)
    if dx is None:
        check_nonnegative("contact_length", contact_length, "m")
        return np.sinc(n * float(contact_length))  # numpy's sinc(x) = sin(pi x)/(pi x)
    w = _contact_weights(contact_length, dx)
    j = np.arange(w.size) - (w.size - 1) // 2
    return np.cos(2.0 * math.pi * n[..., None] * j * dx) @ w


def _fir(window, w):
    """sum_j w_j window[j], summed in a fixed order (the stream and the array agree)."""
    out = w[0] * window[0]
    for j in range(1, w.shape[0]):
        out = out + w[j] * window[j]
    return out


def _contact_filter(z, w):
    """E8 on nodes: 'valid' moving average, len(z) - len(w) + 1 samples."""
    m = z.shape[0] - w.shape[0] + 1
    return _fir([lax.slice_in_dim(z, j, j + m) for j in range(w.shape[0])], w)


# ----------------------------------------------------------------- quarter-car road (E9)

ROAD_DX = 0.05
"""Default node spacing of the quarter-car roads [m]: band limit 1/(2 dx) = 10 cycles/m."""

ROAD_GRIDS = ("fixed", "half_step")
ROAD_METHODS = ("filtered_noise", "spectral")


class StepDependentRoadWarning(UserWarning):
    """A road sampled on the integrator's half-step grid (dx = v dt/2) feeds a damped tyre.

    Its slope is white up to 1/(v dt), so the tyre damper's force, and DLC and the
    accelerations with it, change with dt (module doc, ambiguity 11).
    """


def _concrete_float(name, value, why):
    if isinstance(value, jax.core.Tracer):
        raise TypeError(f"{name} is traced; allowed: a concrete number ({why})")
    return float(value)


def quarter_car_road(key, road_class: str, speed, duration, dt, *, contact_length,
                     dx=ROAD_DX, method: str = "filtered_noise", grid: str = "fixed",
                     tire_damping=None, f0: float = 0.0628) -> RoadInput:
    """Random ISO 8608 road under one wheel on the half-step grid (E9), for the quarter car.

    Args:
      key: ``jax.random`` key (one road seed).
      road_class: ISO 8608 class "A" .. "H".
      speed: v [m/s], > 0, concrete (it sets the profile length).
      duration: run length T [s], > 0; N = round(T/dt) steps.
      dt: integrator step [s], > 0; inputs at t_j = j dt/2, j = 0 .. 2N.
      contact_length: tyre contact length l_c [m], >= 0 (0: point contact), static; the
        quarter car's ``params.tire_contact_length``.
      dx: road node spacing [m], > 0 (static; default :data:`ROAD_DX`).
      method: "filtered_noise" (seed 003 eq. 17, E2/E3) or "spectral" (E4).
      grid: "fixed" (nodes every dx, E8 filter, the same road for every dt) or
        "half_step" (dx = v dt/2, no filter, ``dx`` and ``contact_length``
        unused; the road changes with dt, warns with :class:`StepDependentRoadWarning`
        unless ``tire_damping`` is 0).
      tire_damping: c_t [N s/m] of the tyre this road feeds, only for that warning
        (None or traced: unknown, warns).
      f0: lower boundary frequency of eq. 17 [Hz], > 0 (filtered_noise only).

    Returns:
      :class:`RoadInput` with q [m], qdot [m/s] of shape (2N+1,). On the fixed grid the
      profile depends on (key, class, speed, duration, dx, l_c) only: two step sizes
      whose runs cover the same distance see the same q(t), qdot(t).
    """
    check_choice("method", method, ROAD_METHODS)
    check_choice("grid", grid, ROAD_GRIDS)
    speed = _concrete_float("speed", speed, "quarter_car_road sizes the profile from it")
    check_positive("speed", speed, "m/s")
    check_positive("duration", duration, "s")
    check_positive("dt", dt, "s")
    n = int(round(duration / dt))
    if n < 1:
        raise ValueError(f"duration = {duration!r} s with dt = {dt!r} s gives {n} steps; "
                         "allowed: duration >= dt/2")
    if grid == "half_step":
        damped = tire_damping is None or isinstance(tire_damping, jax.core.Tracer) or (
            float(tire_damping) > 0.0)
        h = 0.5 * speed * dt
        if damped:
            warnings.warn(
                f"grid = 'half_step' samples the road at dx = v dt/2 = {h:.4g} m: its slope "
                f"is white up to {1 / (2 * h):.4g} cycles/m and reaches the tyre damper "
                "directly, so DLC and accelerations grow as dt shrinks (no contact filter "
                "on this grid); use grid = 'fixed'", StepDependentRoadWarning, stacklevel=2)
        length = speed * duration + h
        if method == "filtered_noise":
            z = profile_filtered_noise(key, road_class, speed, length, h, f0)
        else:
            z = profile_spectral(key, road_class, length, h)
        return wheel_inputs(z, h, speed, dt, n)
    w = _contact_weights(contact_length, dx)
    n_seg = math.ceil(speed * max(duration, n * dt) / dx - 1e-9)
    m_raw = n_seg + 4 + w.size - 1  # nodes 0 .. n_seg + 3 after the 'valid' filter
    length = (m_raw - 1) * dx
    if method == "filtered_noise":
        z = profile_filtered_noise(key, road_class, speed, length, dx, f0)
    else:
        z = profile_spectral(key, road_class, length, dx)
    return wheel_inputs(_contact_filter(z, jnp.asarray(w, z.dtype)), dx, speed, dt, n,
                        x_start=dx)


# ----------------------------------------------------------------- streamed road


def _stream_normal(key, r):
    """Standard normal of stream sample r = 0, 1, ... (float32, as _ou_samples)."""
    return jax.random.normal(jax.random.fold_in(key, r), (), dtype=jnp.float32)


def _stream_samples(key, sigma, phi, gain, count):
    """E3 samples r = 0 .. count-1 of a stream: z_0 = sigma xi_0, z_r = phi z_r-1 + gain xi_r."""
    dtype = jnp.result_type(float)
    xi = jax.vmap(lambda r: _stream_normal(key, r))(jnp.arange(count)).astype(dtype)
    innov = jnp.where(jnp.arange(count) == 0, sigma, gain) * xi
    _, z = lax.scan(lambda q, e: (phi * q + e, phi * q + e), jnp.zeros((), dtype), innov)
    return z


def _check_stream_args(n_steps, dt, half_steps_per_sample, contact_length):
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps = {n_steps!r} is not allowed; allowed: integer >= 1")
    check_positive("dt", dt, "s")
    m = half_steps_per_sample
    if m is not None:
        if int(m) != m or m < 1:
            raise ValueError(f"half_steps_per_sample = {m!r}; allowed: integer >= 1 (or None "
                             "for the fixed spacing dx)")
        if contact_length != 0.0:
            raise ValueError(f"contact_length = {contact_length!r} m with "
                             f"half_steps_per_sample = {m!r}; allowed: 0 (the "
                             "half-step grid has no contact filter), or "
                             "half_steps_per_sample = None")


def _check_node_crossing(speed, dt, dx):
    """At most one node per half-step: v dt/2 <= dx (checked when speed is concrete)."""
    if isinstance(speed, jax.core.Tracer):
        return
    h = 0.5 * float(speed) * dt
    if h > dx * (1.0 + 1e-12):
        raise ValueError(
            f"dt = {dt!r} s at speed = {speed!r} m/s moves v dt/2 = {h!r} m per half-step, "
            f"more than dx = {dx!r} m (the stream crosses at most one road node per "
            f"half-step); allowed: dt <= 2 dx/speed = {2 * dx / float(speed)!r} s, or "
            f"dx >= {h!r} m")


def filtered_noise_stream(key, road_class: str, speed, dt: float, n_steps: int,
                          half_steps_per_sample: int | None = None, f0: float = 0.0628, *,
                          dx: float = ROAD_DX, contact_length: float = 0.0) -> InputStream:
    """Seed 003 eq. 17 road generated inside the time loop (an :class:`InputStream`).

    The same road as :func:`quarter_car_road` (E3 samples on the fixed spacing ``dx``,
    the contact filter E8 of ``contact_length``, wheel input E7 with the wheel starting on
    node 1), for a single wheel, generated sample by sample: only a window of 2J + 1 raw
    samples (the support of the newest filtered node, E8) and four filtered nodes
    (z_c,i-1 .. z_c,i+2 around the current segment i, the interpolation stencil of E7) are
    kept. Raw sample r = 0, 1, ... uses the normal ``normal(fold_in(key, r))``, so a
    stream is reproducible and the profile it walks over is available from
    :func:`filtered_noise_stream_profile` (a different realisation from
    :func:`quarter_car_road`'s for the same key, with the same statistics).

    ``half_steps_per_sample = m`` (an integer) instead selects the half-step grid,
    dx = m v dt/2, without contact filter (``contact_length`` must be 0): that road
    changes with dt (module doc, ambiguity 11).

    Args: key (PRNG key), road_class "A".."H", speed v [m/s] > 0 (may be traced), dt [s]
    > 0, n_steps N >= 1, half_steps_per_sample None or integer m >= 1, f0 [Hz] > 0,
    dx [m] > 0 with v dt/2 <= dx (at most one node per half-step; checked for a concrete
    speed), contact_length l_c [m] >= 0 (static).
    Returns an InputStream emitting :class:`RoadInput` (q [m], qdot [m/s]) scalars.
    """
    _check_stream_args(n_steps, dt, half_steps_per_sample, contact_length)
    dtype = jnp.result_type(float)
    if half_steps_per_sample is not None:
        m, h, sigma, phi, gain = _half_step_constants(road_class, speed, dt, half_steps_per_sample,
                                                   f0)
        state = {"key": key, "w": _stream_samples(key, sigma, phi, gain * sigma, 4),
                 "frac": jnp.zeros((), dtype), "phi": phi, "gain": gain * sigma,
                 "slope_rate": jnp.asarray(speed, dtype) / (2.0 * h), "m": jnp.asarray(m)}
        return InputStream(state=state, advance=_half_step_advance, emit=_half_step_emit,
                           n_steps=int(n_steps))
    check_positive("dx", dx, "m")
    _check_node_crossing(speed, dt, dx)
    sigma, phi, gain = _ou_constants(road_class, speed, dx, f0)
    w = jnp.asarray(_contact_weights(contact_length, dx), dtype)
    k = w.shape[0]
    raw = _stream_samples(key, sigma, phi, gain * sigma, k + 3)  # supports of z_c,0 .. z_c,3
    state = {"key": key, "raw": raw[3:], "c": jnp.stack([_fir(raw[i:i + k], w) for i in range(4)]),
             "i": jnp.asarray(1, jnp.int32), "frac": jnp.zeros((), dtype), "w": w,
             "phi": phi, "gain": gain * sigma, "v": jnp.asarray(speed, dtype),
             "dx": jnp.asarray(dx, dtype), "half_dt": jnp.asarray(0.5 * dt, dtype)}
    return InputStream(state=state, advance=_fixed_advance, emit=_fixed_emit,
                       n_steps=int(n_steps))


def _fixed_advance(g, j):
    """Move to half-step j: position u = (dx + v j dt/2)/dx in nodes, as wheel_inputs."""
    raw, c, w = g["raw"], g["c"], g["w"]
    u = (g["dx"] + g["v"] * (g["half_dt"] * j.astype(raw.dtype))) / g["dx"]
    shift = jnp.floor(u + _FLOOR_GUARD).astype(jnp.int32) > g["i"]  # as _interp_uniform
    r_new = g["i"] + 2 + w.shape[0]  # raw index of the sample that completes z_c,i+3
    z_new = g["phi"] * raw[-1] + g["gain"] * _stream_normal(g["key"], r_new).astype(raw.dtype)
    raw_s = jnp.concatenate([raw[1:], z_new[None]])
    c_s = jnp.concatenate([c[1:], _fir(raw_s, w)[None]])
    i = jnp.where(shift, g["i"] + 1, g["i"])
    return g | {"raw": jnp.where(shift, raw_s, raw), "c": jnp.where(shift, c_s, c), "i": i,
                "frac": u - i.astype(raw.dtype)}


def _fixed_emit(g):
    c, f = g["c"], g["frac"]
    slope_i, slope_n = (c[2] - c[0]) / (2.0 * g["dx"]), (c[3] - c[1]) / (2.0 * g["dx"])
    return RoadInput(q=c[1] + f * (c[2] - c[1]), qdot=g["v"] * (slope_i + f * (slope_n - slope_i)))


def _half_step_constants(road_class, speed, dt, half_steps_per_sample, f0):
    gq0 = iso8608_gq0(road_class)
    check_positive("speed", speed, "m/s")
    check_positive("f0", f0, "Hz")
    m = int(half_steps_per_sample)
    dx = m * speed * dt / 2.0
    sigma = jnp.sqrt(math.pi * ISO8608_N0**2 * gq0 * speed / (2.0 * f0))
    a_h = math.pi * f0 * m * dt  # 2 pi f0 dx / v
    return m, dx, sigma, math.exp(-a_h), math.sqrt(-math.expm1(-2.0 * a_h))


def _half_step_advance(g, j):
    m = g["m"]
    shift = (j % m) == 0
    w = g["w"]
    s_new = j // m + 3  # raw sample index
    z_new = g["phi"] * w[3] + g["gain"] * _stream_normal(g["key"], s_new).astype(w.dtype)
    w = jnp.where(shift, jnp.concatenate([w[1:], z_new[None]]), w)
    return g | {"w": w, "frac": (j % m).astype(w.dtype) / m.astype(w.dtype)}


def _half_step_emit(g):
    w, f = g["w"], g["frac"]
    slope_i, slope_n = w[2] - w[0], w[3] - w[1]  # times 1/(2 dx)
    return RoadInput(q=w[1] + f * (w[2] - w[1]),
                     qdot=g["slope_rate"] * (slope_i + f * (slope_n - slope_i)))


def filtered_noise_stream_profile(key, road_class: str, speed, dt: float, n_steps: int,
                                  half_steps_per_sample: int | None = None,
                                  f0: float = 0.0628, *, dx: float = ROAD_DX,
                                  contact_length: float = 0.0):
    """The profile a :func:`filtered_noise_stream` (same arguments) walks over, as an array.

    Returns (z, dx): z [m], the filtered nodes (E8) at x = k dx, k = 0 .. K (K covers N
    steps plus the stream's look-ahead), so that ``wheel_inputs(z, dx, speed, dt, N,
    x_start=dx)`` gives the stream's inputs (up to rounding). On the fixed grid speed
    must be concrete (it sets K); on the half-step grid (``half_steps_per_sample``) it may
    be traced and dx = m v dt/2.
    """
    _check_stream_args(n_steps, dt, half_steps_per_sample, contact_length)
    if half_steps_per_sample is not None:
        m, h, sigma, phi, gain = _half_step_constants(road_class, speed, dt, half_steps_per_sample,
                                                   f0)
        return _stream_samples(key, sigma, phi, gain * sigma, (2 * int(n_steps)) // m + 4), h
    speed_c = _concrete_float("speed", speed, "the fixed-grid profile length depends on it")
    check_positive("dx", dx, "m")
    _check_node_crossing(speed_c, dt, dx)
    sigma, phi, gain = _ou_constants(road_class, speed, dx, f0)
    w = _contact_weights(contact_length, dx)
    n_nodes = math.floor(1.0 + speed_c * int(n_steps) * dt / dx + 1e-9) + 4
    raw = _stream_samples(key, sigma, phi, gain * sigma, n_nodes + w.size - 1)
    return _contact_filter(raw, jnp.asarray(w, raw.dtype)), dx


@partial(jax.jit, static_argnames=("m",))
def _ou_samples(key, sigma, phi, gain, m):
    """E3: m stationary AR(1) samples, q_0 = sigma xi_0, q_k+1 = phi q_k + gain xi_k+1.

    Speed (measured, benchmarks/README.md "Road generation"): the normals are drawn in
    float32 and widened (half the threefry bits and a float32 erfinv; the AR(1) recursion
    itself runs in the working precision), and the recursion starts from q_-1 = 0 with
    the first innovation sigma xi_0, so the scan output is the whole profile (no
    concatenation, which under ``vmap`` would force a transpose of the time-major scan
    output). float32 normals resolve 2^-24 and reach |xi| <= 5.4: irrelevant for a road.
    """
    dtype = jnp.result_type(float)
    xi = jax.random.normal(key, (m,), dtype=jnp.float32).astype(dtype)
    first = jnp.arange(m) == 0
    innov = jnp.where(first, sigma, gain) * xi

    def step(q, e):
        q = phi * q + e
        return q, q

    _, z = lax.scan(step, jnp.zeros((), dtype), innov)
    return z


def profile_spectral(key, road_class: str, length, dx, n_min=0.011, n_max=None, waviness=2.0):
    """Random ISO 8608 profile by spectral synthesis (E4), periodic over its length.

    Args:
      key: ``jax.random`` key (draws the phases).
      road_class: ISO 8608 class "A" .. "H".
      length: profile length [m], > 0 (static; period L = round(length/dx)*dx).
      dx: sample spacing [m], > 0 (static).
      n_min: lowest spatial frequency kept [cycles/m], > 0 (default 0.011).
      n_max: highest kept [cycles/m], in [n_min, 1/(2 dx)]; None: Nyquist 1/(2 dx).
      waviness: PSD exponent w of E1, (0, 5].

    Returns:
      z [m], shape (round(length/dx) + 1,), with z[-1] == z[0].
    """
    gq0 = iso8608_gq0(road_class)
    m = _grid_size(length, dx)
    nyquist = 0.5 / dx
    check_positive("n_min", n_min, "cycles/m")
    if n_max is None:
        n_max = nyquist
    check_range("n_max", n_max, n_min, nyquist, "cycles/m")
    _check_waviness(waviness)
    nfft = m - 1
    period = nfft * dx
    j = np.arange(nfft // 2 + 1)
    n = j / period
    tol = 1e-12
    keep = (j > 0) & (n >= n_min * (1 - tol)) & (n <= n_max * (1 + tol))
    # FFT weights: irfft gives (1/N)[c_0 + 2 Re sum c_j e^(i2pi jk/N) + Re(c_N/2)(-1)^k]
    weight = np.full(j.shape, 0.5 * nfft)
    if nfft % 2 == 0:
        weight[-1] = nfft
    weight = np.where(keep, weight, 0.0)
    n_safe = np.where(keep, n, 1.0)
    amp = jnp.sqrt(2.0 * _psd(jnp.asarray(n_safe), gq0, waviness) / period)
    return _synthesise(key, jnp.asarray(weight) * amp, nfft)


@partial(jax.jit, static_argnames=("nfft",))
def _synthesise(key, coef_abs, nfft):
    """E4 by irfft: |coefficients| with uniform random phases, periodic end sample added."""
    phase = jax.random.uniform(key, coef_abs.shape, dtype=coef_abs.dtype, maxval=2 * math.pi)
    cdtype = complex_dtype(coef_abs.dtype)
    z = jnp.fft.irfft(coef_abs.astype(cdtype) * jnp.exp(1j * phase.astype(cdtype)), n=nfft)
    return jnp.concatenate([z, z[:1]])


def _grid(length, dx):
    m = _grid_size(length, dx)
    return dx * jnp.arange(m, dtype=jnp.result_type(float))


def sinusoid_profile(length, dx, wavelength, amplitude, x_start=0.0):
    """Sinusoidal profile of seed 000 (E5): flat before ``x_start``, sine after.

    length, dx [m] > 0; wavelength [m] > 0; amplitude (half peak-to-peak) [m] >= 0;
    x_start [m] in [0, length]. Returns z [m], shape (round(length/dx) + 1,).
    """
    x = _grid(length, dx)
    check_positive("wavelength", wavelength, "m")
    check_range("amplitude", amplitude, 0.0, math.inf, "m")
    check_range("x_start", x_start, 0.0, length, "m")
    s = x - x_start
    return jnp.where(s >= 0.0, amplitude * jnp.sin(2.0 * math.pi * s / wavelength), 0.0)


def triangular_obstacle_profile(length, dx, position, base=0.142, height=0.071, smooth=0.0):
    """Single triangular obstacle of seed 002 (E6) on a flat road.

    length, dx [m] > 0; position: start of the rise [m], in [0, length - base];
    base [m] > 0 (seed 002: 0.142); height [m] >= 0 (seed 002: 0.071);
    smooth: corner rounding width [m] >= 0 (0: exact triangle).
    Returns z [m], shape (round(length/dx) + 1,).
    """
    x = _grid(length, dx)
    check_positive("base", base, "m")
    check_range("height", height, 0.0, math.inf, "m")
    check_range("smooth", smooth, 0.0, math.inf, "m")
    check_range("position", position, 0.0, max(length - base, 0.0), "m")
    u = x - position
    if smooth == 0.0:  # exact form, exactly zero off the obstacle
        return height * jnp.maximum(1.0 - jnp.abs(u - 0.5 * base) / (0.5 * base), 0.0)
    ramp = lambda r: smooth * jnp.logaddexp(0.0, r / smooth)
    tri = ramp(u) - 2.0 * ramp(u - 0.5 * base) + ramp(u - base)
    return (2.0 * height / base) * tri


def _parse_row(line: str):
    return line.replace(",", " ").split()


def load_profile(path, dx=None):
    """Read a measured longitudinal profile; optionally resample it to spacing ``dx``.

    Formats: whitespace-separated two columns (station [m], elevation [m]), or CSV with a
    header line (e.g. ``u_m,z_m``). Blank lines and lines starting with ``#`` are skipped;
    only the first two columns are used.

    Raises ValueError naming the column and row for a non-numeric, NaN or inf entry,
    and naming the row for a station that does not strictly increase (repeated or
    decreasing). Rows are counted from 0 over the data lines; the file line is given too.

    Args:
      path: file path.
      dx: None (return the samples as read) or a spacing [m] > 0: linear resampling on
        x = x[0] + k*dx up to the last station.

    Returns:
      (x, z): numpy float arrays [m], as in the file (ambiguity 9 in the module doc).
    """
    path = Path(path)
    if dx is not None:
        check_positive("dx", dx, "m")
    names = ("station (column 1)", "elevation (column 2)")
    rows, lines = [], []
    header_seen = False
    for lineno, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = _parse_row(line)
        if not rows and not header_seen:
            try:
                [float(f) for f in fields]
            except ValueError:
                header_seen = True
                if len(fields) < 2:
                    raise ValueError(
                        f"{path.name} line {lineno}: header {line!r} names {len(fields)} "
                        "column(s); allowed: at least 2 (station, elevation)"
                    ) from None
                names = (f"'{fields[0]}'", f"'{fields[1]}'")
                continue
        row = len(rows)
        if len(fields) < 2:
            raise ValueError(
                f"{path.name}: row {row} (line {lineno}) has {len(fields)} column(s); "
                "allowed: at least 2 (station, elevation)"
            )
        values = []
        for col in range(2):
            try:
                value = float(fields[col])
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ValueError(
                    f"{path.name}: column {names[col]} has the non-finite or non-numeric "
                    f"value {fields[col]!r} at row {row} (line {lineno}); "
                    "allowed: finite numbers [m]"
                )
            values.append(value)
        rows.append(values)
        lines.append(lineno)
    if len(rows) < 2:
        raise ValueError(f"{path.name}: {len(rows)} data row(s); allowed: at least 2")
    data = np.asarray(rows, dtype=float)
    x, z = data[:, 0], data[:, 1]
    bad = np.flatnonzero(np.diff(x) <= 0.0)
    if bad.size:
        r = int(bad[0]) + 1
        kind = "repeats" if x[r] == x[r - 1] else "decreases"
        raise ValueError(
            f"{path.name}: station column {names[0]} {kind} at row {r} (line {lines[r]}): "
            f"{x[r]!r} after {x[r - 1]!r}; allowed: strictly increasing stations"
        )
    if dx is None:
        return x, z
    n = int(math.floor((x[-1] - x[0]) / dx + 1e-9)) + 1
    if n < 2:
        raise ValueError(
            f"dx = {dx!r} m is longer than the profile ({x[-1] - x[0]!r} m); "
            "allowed: 0 < dx <= profile length"
        )
    xr = x[0] + dx * np.arange(n)
    return xr, np.interp(xr, x, z)


def repeat_profile(z, n: int):
    """Profile ``z`` tiled ``n`` times (period ``len(z)*dx``), for short measured profiles.

    The seams are steps of ``z[0] - z[-1]`` over one dx (ambiguity 10 in the module doc).
    n: number of copies, integer >= 1 (static). Returns shape (n*len(z),).
    """
    check_positive("n", n)
    if int(n) != n:
        raise ValueError(f"n = {n!r} is not allowed; allowed: integer >= 1")
    z = jnp.asarray(z)
    if z.ndim != 1 or z.shape[0] < 2:
        raise ValueError(f"z has shape {z.shape}; allowed: 1-D with at least 2 samples")
    return jnp.tile(z, int(n))


_FLOOR_GUARD = 1e-9  # segment index = floor(x/dx + guard): see _interp_uniform


def _interp_uniform(y, dx, x):
    """Linear interpolation of samples y at k*dx, evaluated at x (clamped to the ends).

    The segment is k = floor(x/dx + 1e-9), not floor(x/dx): XLA may recompute
    ``floor(x/dx)`` inside each fusion that uses it, with different rounding (e.g.
    ``x/dx`` as ``x*(1/dx)`` after folding the constants of x = x_s + v j dt/2), and a
    sample on a node (common: v dt/2 and dx are often commensurate) can then get two
    different k for y[k] and y[k+1], an O(1) error (seen on CPU in qdot at a run's last
    sample when the road and the simulation are compiled together). With the guard the
    index is unambiguous unless x/dx lies within rounding of an integer minus 1e-9 (not
    a special point); a sample up to 1e-9 dx before a node is taken from the next
    segment, f in [-1e-9, 1): the same value to 1e-9 of a segment's slope change.
    """
    u = x / dx
    k = jnp.clip(jnp.floor(u + _FLOOR_GUARD), 0, y.shape[0] - 2)
    f = u - k
    k = k.astype(jnp.int32)
    return y[k] + f * (y[k + 1] - y[k])


def wheel_inputs(z, dx, speed, dt, n_steps: int, offsets=0.0, x_start=None) -> RoadInput:
    """Road elevation and its rate under each wheel on the half-step time grid (E7).

    Args:
      z: profile [m] on x_k = k*dx, shape (M,), M >= 2 (may be traced).
      dx: profile spacing [m], > 0 (static).
      speed: forward speed v [m/s], > 0 (concrete for the run-off check; may be traced).
      dt: integrator step [s], > 0; inputs at t_j = j*dt/2, j = 0 .. 2*n_steps.
      n_steps: number of integrator steps N, integer >= 1 (static).
      offsets: distance of each wheel behind the leading wheel [m], >= 0: a scalar, or a
        sequence for several wheels (static).
      x_start: position of the leading wheel at t = 0 [m], >= max(offsets);
        default max(offsets), so that every wheel starts on the profile.

    Returns:
      :class:`RoadInput` (q [m], qdot [m/s]), each (2N+1,) for scalar ``offsets``, else
      (2N+1, n_wheels).

    Raises ValueError naming ``length`` and ``n_steps`` when the leading wheel would pass
    the profile end ``(M-1)*dx`` before t = N*dt.
    """
    check_positive("dx", dx, "m")
    check_positive("speed", speed, "m/s")
    check_positive("dt", dt, "s")
    if int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"n_steps = {n_steps!r} is not allowed; allowed: integer >= 1")
    n_steps = int(n_steps)
    z = jnp.asarray(z)
    if z.ndim != 1 or z.shape[0] < 2:
        raise ValueError(f"z has shape {z.shape}; allowed: 1-D with at least 2 samples")
    offs = np.asarray(offsets, dtype=float)
    if offs.ndim > 1 or offs.size == 0:
        raise ValueError(f"offsets has shape {offs.shape}; allowed: a scalar or a 1-D sequence")
    check_range("offsets", offs, 0.0, math.inf, "m")
    max_off = float(offs.max())
    if x_start is None:
        x_start = max_off
    check_range("x_start", x_start, max_off, math.inf, "m")
    length = (z.shape[0] - 1) * dx
    if not isinstance(speed, jax.core.Tracer):
        x_end = x_start + float(speed) * n_steps * dt
        if x_end > length * (1.0 + 1e-12):
            n_ok = int(math.floor((length - x_start) / (float(speed) * dt) * (1 + 1e-12)))
            raise ValueError(
                f"profile length = {length!r} m is too short for n_steps = {n_steps}: the "
                f"leading wheel would reach x = {x_end!r} m (x_start = {x_start!r} m, "
                f"speed = {speed!r} m/s, dt = {dt!r} s); allowed: n_steps <= {n_ok} or "
                f"length >= {x_end!r} m"
            )
    nodes = _node_aligned(dx, speed, dt, n_steps, x_start, offs)
    if nodes is not None:
        return _slice_road(z, dx, speed, *nodes, 2 * n_steps + 1, offs.ndim)
    t = 0.5 * dt * jnp.arange(2 * n_steps + 1, dtype=jnp.result_type(float))
    x_lead = x_start + speed * t
    x = x_lead - offs if offs.ndim == 0 else x_lead[:, None] - jnp.asarray(offs)[None, :]
    return _sample_road(z, dx, speed, x)


_NODE_TOL = 1e-9  # largest |x_j/dx - nearest integer| treated as "on a node"


def _node_aligned(dx, speed, dt, n_steps, x_start, offs):
    """(stride, first nodes) when every input time lands on a profile node, else None.

    That is the case when the half-step distance v dt/2 is an integer multiple r of dx
    and each wheel starts on a node (e.g. dx = v dt/2, as in trackjax.montecarlo): then
    E7's linear interpolation has weight 0 (within ``_NODE_TOL``) and q is the strided
    slice z[k0 :: r], with no gathers (benchmarks/README.md "Road generation").
    """
    if isinstance(speed, jax.core.Tracer) or isinstance(x_start, jax.core.Tracer):
        return None
    r = 0.5 * float(speed) * dt / dx
    stride = round(r)
    starts = (float(x_start) - np.atleast_1d(offs)) / dx
    first = np.rint(starts)
    drift = np.max(np.abs(starts - first)) + 2 * n_steps * abs(r - stride)
    if stride < 1 or drift > _NODE_TOL:
        return None
    return stride, tuple(int(k) for k in first)


@partial(jax.jit, static_argnums=(3, 4, 5, 6))
def _slice_road(z, dx, speed, stride, first, n_samples, offs_ndim):
    """E7 on node-aligned times: q = z[k0 + r j], qdot = v * slope[k0 + r j]."""
    slope = jnp.gradient(z, dx)
    span = stride * (n_samples - 1) + 1

    def take(y):
        cols = [lax.slice_in_dim(y, k, k + span, stride) for k in first]
        return cols[0] if offs_ndim == 0 else jnp.stack(cols, axis=1)

    return RoadInput(q=take(z), qdot=speed * take(slope))


@jax.jit
def _sample_road(z, dx, speed, x):
    """E7 at positions x: linear interpolation of z and of its central-difference slope."""
    slope = jnp.gradient(z, dx)
    return RoadInput(q=_interp_uniform(z, dx, x), qdot=speed * _interp_uniform(slope, dx, x))
