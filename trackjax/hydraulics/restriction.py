"""Hydraulic restrictions: sharp-edged orifice, damping tube, fluid inertia.

Sharp-edged orifice (seed 003 eqs. 7-9; Merritt, *Hydraulic Control Systems*, 1967, §3.2)::

    Q  = Cd A sqrt(2 |dp| / rho) sign(dp)                       (eq. 7)
    dp = rho Q |Q| / (2 Cd^2 A^2)                                (eq. 9, inverted form)

The inverted form is what a displacement-driven strut needs (Q is set by the piston).
``|Q|`` is replaced by ``smooth_abs(Q, q_eps)`` so that d(dp)/dQ is smooth at Q = 0;
``q_eps`` [m^3/s] is the documented width (default 1e-7 m^3/s, i.e. 0.1 cm^3/s; the
paper's law is recovered as q_eps -> 0).

Damping tube (seed 001 eqs. 13-16, Darcy-Weisbach; the paper cites [24])::

    dp = lambda (l/d) rho v_F^2 / 2 sign(v_F),   v_F = Q / (pi d^2 / 4)    (eq. 13)
    lambda = 80/Re (Re < 2000),   0.3164 Re^-0.25 (2000 < Re <= 1e5)      (eq. 14, Blasius)
    Re = |v_F| d / nu                                                     (eq. 15)

Note: the paper's laminar coefficient is 80/Re, not the Hagen-Poiseuille 64/Re of a
fully developed circular pipe flow; 80/Re is kept as written (it is commonly used for
short tubes with entrance effects). The laminar branch is written as the linear law
dp_lam = 40 rho nu l v_F / d^2 (exact algebra of eqs. 13-15, regular at v_F = 0). The two
branches are blended smoothly::

    s(Re) = sigmoid((Re - Re_c) / w_Re),    dp = (1 - s) dp_lam + s dp_turb

with Re_c = 2000 and the blend width ``re_width`` (default 100) a parameter; as
re_width -> 0 this is the paper's switch. At Re = 2000 the paper's law jumps from
lambda = 0.0400 to 0.0473 (18 %); the blend removes that jump. sign(v_F) (eq. 16) is
exact through the odd forms v|v|^0.75 used here. Validity: the Blasius law is used up
to Re = 1e5 in the paper; beyond that we keep it (no clipping) and flag nothing — the
tube velocities of the seed vehicles stay below Re = 1e5.

Fluid inertia of the oil slug in a tube of length l and area A (e.g. Merritt §5.3)::

    dp_inertia = (rho l / A) dQ/dt   (inertance I = rho l / A [kg/m^4])
"""

from __future__ import annotations

import jax.numpy as jnp

from trackjax.hydraulics.smooth import safe_pow, sigmoid, smooth_abs

__all__ = [
    "orifice_flow",
    "orifice_dp",
    "tube_area",
    "tube_dp",
    "tube_friction_factor",
    "reynolds",
    "inertance",
]


def orifice_flow(dp, area, cd, rho, dp_eps=1.0):
    """Q = Cd A sqrt(2|dp|/rho) sign(dp) [m^3/s] (seed 003 eq. 7).

    Smooth |dp| of width dp_eps [Pa].
    """
    mag = jnp.sqrt(2.0 * jnp.sqrt(dp * dp + dp_eps * dp_eps) / rho)
    return cd * area * mag * jnp.tanh(dp / dp_eps)


def orifice_dp(q, area, cd, rho, q_eps=1e-7):
    """dp = rho Q|Q| / (2 Cd^2 A^2) [Pa] (seed 003 eq. 9), positive in the flow direction."""
    return rho * q * smooth_abs(q, q_eps) / (2.0 * cd**2 * area**2)


def tube_area(d):
    """Cross-section pi d^2 / 4 [m^2] of a tube of inner diameter ``d`` [m]."""
    return 0.25 * jnp.pi * d**2


def reynolds(q, d, nu):
    """Re = |v_F| d / nu with v_F = Q / (pi d^2/4) (seed 001 eq. 15)."""
    return jnp.abs(q / tube_area(d)) * d / nu


def tube_friction_factor(re, re_crit=2000.0, re_width=100.0):
    """Blended Darcy friction factor: 80/Re laminar, 0.3164 Re^-0.25 turbulent (eq. 14)."""
    s = sigmoid(re - re_crit, re_width)
    re_safe = jnp.where(re > 0, re, 1.0)
    lam = jnp.where(re > 0, 80.0 / re_safe, jnp.inf)
    turb = 0.3164 * safe_pow(re_safe, -0.25)
    return (1.0 - s) * lam + s * turb


def tube_dp(q, d, length, rho, nu, re_crit=2000.0, re_width=100.0):
    """Pressure loss along the damping tube [Pa] for flow q [m^3/s] (seed 001 eqs. 13-16).

    Positive in the direction of q. Smooth in q (C-infinity away from q = 0; the turbulent
    branch v|v|^0.75 is C1 at q = 0 where its weight s is ~e^-20 anyway).
    """
    a = tube_area(d)
    v = q / a
    re = jnp.abs(v) * d / nu
    s = sigmoid(re - re_crit, re_width)
    dp_lam = 40.0 * rho * nu * length * v / d**2
    # 0.3164 Re^-0.25 (l/d) rho v|v|/2 = 0.1582 rho l nu^0.25 d^-1.25 v |v|^0.75
    dp_turb = 0.1582 * rho * length * nu**0.25 * d**-1.25 * v * safe_pow(jnp.abs(v), 0.75)
    return (1.0 - s) * dp_lam + s * dp_turb


def inertance(rho, length, area):
    """Fluid inertance I = rho l / A [kg/m^4]: dp = I dQ/dt."""
    return rho * length / area
