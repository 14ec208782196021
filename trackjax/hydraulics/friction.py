"""Seal friction of the actuation cylinder (seed 001 eqs. 10-12) and a Stribeck law.

Seed 001 (AMESim's piston/rod seal model)::

    F_f = F_sta                      for v_M = 0                              (eq. 10)
    F_sta = F_piston + F_rod                                                 (eq. 11)
    F_dyn = (1 - mu_D1 min(|v_M|, v_tr1)/v_tr1) F_piston
          + (1 - mu_D2 min(|v_M|, v_tr2)/v_tr2) F_rod                        (eq. 12)

and the force opposes the motion. The paper prints ``min(v_M, v_tr)``; we read it as
``min(|v_M|, v_tr)`` (otherwise the friction would grow without bound for negative v_M).
Smooth form used here: the stick branch (eq. 10) becomes a steep tanh through zero
velocity of width ``v_eps`` [m/s], |v| -> smooth_abs and min -> smooth_min of the same
width::

    F_f = -tanh(v/v_eps) * sum_j (1 - mu_Dj smin(|v|, v_trj)/v_trj) F_j

so |F_f| -> F_sta as v -> 0 and -> (1 - mu_D) F_j beyond the transition velocity.

Stribeck + Coulomb + viscous (Armstrong-Helouvry, Dupont & Canudas de Wit, Automatica 30
(1994) 1083, eq. for the steady-state friction curve)::

    F_f = -[F_c + (F_s - F_c) exp(-(v/v_s)^2)] tanh(v/v_eps) - c_v v

Hysteretic (presliding) friction: LuGre (Canudas de Wit, Olsson, Astrom & Lischinsky,
IEEE Trans. Autom. Control 40 (1995) 419, eqs. 2-5), a bristle deflection z [m]::

    dz/dt = v - sigma0 |v| z / g(v),   g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)
    F = sigma0 z + sigma1 dz/dt          (the viscous part sigma2 v is left out here)

Dahl (Dahl, The Aerospace Corp. TR-0158(3107-18)-1 1968; AIAA J. 14 (1976) 1675; the
exponent-1 model) is LuGre with g = F_c and sigma1 = 0: dF/dx = sigma0 (1 - F sgn(v)/F_c).
At constant v the steady state is z = sgn(v) g(v)/sigma0, F = sgn(v) g(v) (the Stribeck
curve above); for a small displacement from rest F = sigma0 x (presliding stiffness).
Sign convention: F is the force that opposes v as a damper does, F > 0 for steady v > 0
(push-apart positive with compression positive, as in trackjax.identify); it is the
negative of ``stribeck_friction``'s force on the rod.

Smoothing: |v| -> |v|_eps = v coth(v/eps) (eps [m/s]; even, smooth, |v| <= |v|_eps <=
|v| + eps, = eps at v = 0, series eps (1 + (v/eps)^2/3) for |v| < 1e-4 eps). Then the
steady force is g(v) v/|v|_eps = g(v) tanh(v/eps): exactly the smooth-sign Stribeck law
of ``stribeck_friction`` (and of the rigs' seal_friction) with v_eps = eps, so that law is
the sigma0 -> inf limit of LuGre (nested models). smooth_abs (exact at 0) would instead
give g v/(sqrt(v^2+eps^2) - eps), exceeding g by the factor 1 + eps/|v| and diverging as
v -> 0. At rest the smoothed bristle relaxes with the time constant g/(sigma0 eps) (the
exact model holds z): g = 20 N, sigma0 = 1e6 N/m, eps = 2e-3 m/s: 10 ms; the presliding
hysteresis is made at |v| > eps after a reversal, where |v|_eps = |v| to exp(-2|v|/eps).

Integration. One step with v and g held (``lugre_step``): with a = sigma0 |v|_eps/g > 0,

    z1 = exp(-a h) z0 + (v/a) (1 - exp(-a h)) = exp(-a h) z0 + v h phi(a h),
    phi(y) = (1 - exp(-y))/y = -expm1(-y)/y   (series 1 - y/2 + y^2/6 - y^3/24, y < 1e-3)

which -> z0 + v h as a -> 0: the exact solution for constant v, unconditionally stable
(0 < exp(-a h) < 1 for every sigma0, h). Over a history (``lugre_friction``) the ODE is
written dz/dt = a(t) (z_ss(t) - z), z_ss = g(v) tanh(v/eps)/sigma0 (the steady state),
and integrated by the exponential integrator of ``etd_weights`` (Hochbruck & Ostermann,
Acta Numerica 19 (2010) 209): a frozen at the mid-step velocity, z_ss quadratic through
the step's (0, h/2, h) values,

    z1 = exp(-a_m h) z0 + c0 z_ss(v0) + ch z_ss(v_m) + c1 z_ss(v1),

the step above when v is constant (exact), unconditionally stable, and z1 = z_ss(v1)
exactly in the stiff limit a h -> inf, so that the smooth Stribeck law is the discrete
sigma0 -> inf limit too (holding v at the mid-step instead lags the steady state by h/2:
an RMS error of 12 % (500 Hz) and 7 % (1 kHz) of the RMS friction force on a 2 Hz +-20 mm
sine, eps = 2e-3 m/s). Second order in h; measured against scipy's Radau (rtol 1e-10) on
a 2 Hz sine: max error 1.6e-4 (1 kHz), 1.5e-5 (4 kHz) of max |F| for sigma0 = 1e5 N/m,
+-4 mm, eps = 1e-4 m/s; 1.3 % (1 kHz) and 5 % (500 Hz) for sigma0 = 1.5e6 N/m, +-20 mm,
eps = 2e-3 m/s (the presliding stroke of 20 um then takes ~3 ms, one or two steps).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from jax import lax

from trackjax._validate import check_positive
from trackjax.hydraulics.smooth import smooth_abs, smooth_min

__all__ = ["seal_friction_han", "stribeck_friction", "lugre_g", "bristle_abs", "lugre_step",
           "lugre_steady_force", "lugre_friction", "dahl_friction", "etd_weights"]

PHI_SERIES = 1e-3  # a h below which phi(a h) uses its series (error < (a h)^4/120)
_S1 = [1.0 / math.factorial(j + 2) for j in range(16)]
_S2 = [2.0 / math.factorial(j + 3) for j in range(16)]


def seal_friction_han(v, f_piston, f_rod, mu_d1, mu_d2, v_tr1, v_tr2, v_eps=1e-3):
    """Seal friction force [N] on the rod, opposing relative velocity v [m/s] (eqs. 10-12)."""
    av = smooth_abs(v, v_eps)
    mag = (1.0 - mu_d1 * smooth_min(av, v_tr1, v_eps) / v_tr1) * f_piston + (
        1.0 - mu_d2 * smooth_min(av, v_tr2, v_eps) / v_tr2
    ) * f_rod
    return -jnp.tanh(v / v_eps) * mag


def stribeck_friction(v, f_coulomb, f_static, v_stribeck, c_viscous, v_eps=1e-3):
    """Coulomb + Stribeck + viscous friction force [N] opposing v [m/s]."""
    mag = f_coulomb + (f_static - f_coulomb) * jnp.exp(-((v / v_stribeck) ** 2))
    return -mag * jnp.tanh(v / v_eps) - c_viscous * v


def lugre_g(v, f_c, f_s, v_s):
    """Stribeck curve g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2) [N] of the LuGre model."""
    return f_c + (f_s - f_c) * jnp.exp(-((v / v_s) ** 2))


def bristle_abs(v, eps):
    """|v|_eps = v coth(v/eps) [m/s] (module doc; series for |v| < 1e-4 eps, gradient-safe)."""
    r = v / eps
    small = jnp.abs(r) < 1e-4
    rs = jnp.where(small, 1.0, r)
    return jnp.where(small, eps * (1.0 + r * r / 3.0), eps * rs / jnp.tanh(rs))


def _phi(y):
    """(1 - exp(-y))/y for y >= 0, series below PHI_SERIES (gradient-safe at 0)."""
    small = y < PHI_SERIES
    ys = jnp.where(small, 1.0, y)
    series = 1.0 - y / 2.0 + y * y / 6.0 - y * y * y / 24.0
    return jnp.where(small, series, -jnp.expm1(-ys) / ys)


def lugre_step(z, v, h, sigma0, g, eps):
    """One exponential step of dz/dt = v - sigma0 |v|_eps z/g, v and g held (module doc):
    z1 = exp(-a h) z + v h phi(a h), a = sigma0 |v|_eps/g. z [m], v [m/s], h [s],
    sigma0 [N/m], g [N] (> 0), eps [m/s]; elementwise, pure jnp."""
    ah = sigma0 * bristle_abs(v, eps) / g * h
    return jnp.exp(-ah) * z + v * h * _phi(ah)


def lugre_steady_force(v, f_c, f_s, v_s, eps):
    """Steady LuGre (and Dahl: f_s = f_c) force at constant v: g(v) v/|v|_eps = g(v)
    tanh(v/eps) [N], the smooth sgn(v) g(v) (= -stribeck_friction(v, f_c, f_s, v_s, 0,
    eps))."""
    return lugre_g(v, f_c, f_s, v_s) * jnp.tanh(v / eps)


def _series(coef, z):
    acc = jnp.zeros_like(z)
    for c in reversed(coef):
        acc = acc * (-z) + c
    return z * acc


def etd_weights(z):
    """exp(-z) and the weights (c0, ch, c1) of int_0^1 z e^{-z(1-u)} g(u) du for g quadratic
    through g(0), g(1/2), g(1) (z = h/tau >= 0): the exponential integrator of y' = (g(t)
    - y)/tau over one step, y1 = e^-z y0 + c0 g0 + ch gm + c1 g1 (Hochbruck & Ostermann,
    Acta Numerica 19 (2010) 209). M_k = int_0^1 u^k z e^{-z(1-u)} du by series for
    z < 0.5; z -> 0: Simpson's weights times z; z -> inf: (0, 0, 1)."""
    small = z < 0.5
    zs = jnp.where(small, z, 0.0)
    zl = jnp.where(small, 1.0, z)
    m0 = -jnp.expm1(-z)
    m0l = -jnp.expm1(-zl)
    m1 = jnp.where(small, _series(_S1, zs), 1.0 - m0l / zl)
    m2 = jnp.where(small, _series(_S2, zs), 1.0 - 2.0 / zl + 2.0 * m0l / zl**2)
    return jnp.exp(-z), 2 * m2 - 3 * m1 + m0, 4 * (m1 - m2), 2 * m2 - m1


def _check_history(v, h, eps):
    if np.ndim(v) != 1 or np.shape(v)[0] < 2:
        raise ValueError(f"v has shape {np.shape(v)}; allowed: 1-D with >= 2 samples")
    if np.ndim(h) not in (0, 1) or (np.ndim(h) == 1 and np.shape(h)[0] != np.shape(v)[0] - 1):
        raise ValueError(f"h has shape {np.shape(h)}; allowed: a scalar or (n - 1,) = "
                         f"({np.shape(v)[0] - 1},) steps [s]")
    check_positive("h", h, "s")
    check_positive("eps", eps, "m/s")


def lugre_friction(v, h, sigma0, sigma1, f_c, f_s, v_s, eps, z0=0.0, v_mid=None):
    """LuGre friction force [N] over a velocity history (module doc: exponential
    integrator with a frozen at the mid-step, quadratic steady state; lax.scan).

    v: (n,) velocities at the samples [m/s]; h: step [s], scalar or (n-1,); sigma0 [N/m]
    bristle stiffness, sigma1 [N s/m] bristle damping, f_c / f_s Coulomb / breakaway
    force [N] (g > 0), v_s Stribeck velocity [m/s], eps smoothing width of |v| [m/s];
    z0: bristle deflection at the first sample [m]; v_mid: (n-1,) mid-step velocities
    (default (v_k + v_k+1)/2). Returns F (n,), F_k = sigma0 z_k + sigma1 (dz/dt)_k with
    (dz/dt)_k = v_k - sigma0 |v_k|_eps z_k/g(v_k); F > 0 for steady v > 0 (opposes v as a
    damper does; -stribeck_friction at steady state). Pure jnp (jit/grad/vmap-safe)."""
    _check_history(v, h, eps)
    v = jnp.asarray(v)
    h = jnp.broadcast_to(jnp.asarray(h, v.dtype), (v.shape[0] - 1,))
    vm = 0.5 * (v[:-1] + v[1:]) if v_mid is None else jnp.asarray(v_mid, v.dtype)
    if vm.shape != h.shape:
        raise ValueError(f"v_mid has shape {vm.shape}; allowed: (n - 1,) = {h.shape}")
    a_m = sigma0 * bristle_abs(vm, eps) / lugre_g(vm, f_c, f_s, v_s)
    e, c0, ch, c1 = etd_weights(a_m * h)
    zss = lambda u: lugre_steady_force(u, f_c, f_s, v_s, eps) / sigma0
    zs = zss(v)
    b = c0 * zs[:-1] + ch * zss(vm) + c1 * zs[1:]

    def step(z, eb):
        z1 = eb[0] * z + eb[1]
        return z1, z1

    z0 = jnp.asarray(z0, v.dtype) + 0.0 * vm[0]
    z = jnp.concatenate([jnp.reshape(z0, (1,)), lax.scan(step, z0, (e, b))[1]])
    zdot = v - sigma0 * bristle_abs(v, eps) * z / lugre_g(v, f_c, f_s, v_s)
    return sigma0 * z + sigma1 * zdot


def dahl_friction(v, h, sigma0, f_c, eps, z0=0.0, v_mid=None):
    """Dahl friction force [N] (LuGre with g = F_c, sigma1 = 0; module doc): dF/dt =
    sigma0 (v - |v|_eps F/F_c). Arguments as ``lugre_friction``; F > 0 for steady v > 0."""
    return lugre_friction(v, h, sigma0, 0.0, f_c, f_c, 1.0, eps, z0=z0, v_mid=v_mid)
