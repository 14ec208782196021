"""Gas springs: polytropic (seed 001 eq. 17, seed 003 eqs. 3-4) and thermal (energy eq.).

Polytropic gas, absolute pressures throughout::

    p V^n = p0 V0^n                          (seed 001 eq. 17; seed 003 eq. 3)
    p(V)  = p0 (V0/V)^n,   1 <= n <= 1.67     (n = 1 isothermal, 1.4 adiabatic diatomic)
    F_gas = (p - p_atm) A                    (seed 001 eq. 3: force on area A)
    k_gas = -dF/dx = n p A^2 / V  for V = V_ext - A x   (seed 001 eq. 4 with w = V/A)

``p0`` is the absolute charge pressure at gas volume ``V0`` (the volume at full extension
of the unit). The volume must never reach zero: units place the bump stop at a stroke
where V stays positive and their constructors check it; in addition ``gas_pressure``
evaluates the power with :func:`safe_pow`, so a (non-physical) V <= 0 inside a trial
step of an optimiser returns finite numbers rather than NaN (the constructors and the
optimiser's checks are what reject such states).

Thermal gas (for the ``gas_heat_transfer`` effect): ideal gas of fixed mass m in volume
V with a wall at temperature T_w and a thermal time constant tau (Pourmovahed & Otis,
"An experimental thermal time-constant correlation for hydraulic accumulators",
J. Dyn. Sys. Meas. Control 112 (1990) 116-121)::

    dT/dt = (T_w - T)/tau - (gamma - 1) T (dV/dt)/V        (energy balance, c_v const)
    p     = p0 (V0/V) (T/T0)                               (ideal gas, m R = p0 V0/T0)

In the limits tau -> 0 (isothermal, n = 1) and tau -> inf (adiabatic, n = gamma) it
reduces to the polytropic law.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from trackjax.hydraulics.smooth import safe_pow

P_ATM = 101325.0  # standard atmosphere [Pa]; seed 001 Table 2 rounds it to 1.01e5

__all__ = [
    "P_ATM",
    "check_gas_spring",
    "gas_pressure",
    "gas_force",
    "gas_stiffness",
    "gas_energy",
    "thermal_gas_rhs",
    "thermal_gas_pressure",
]


def gas_pressure(volume, p0, v0, n):
    """Absolute polytropic pressure p0 (V0/V)^n [Pa] (seed 001 eq. 17)."""
    return p0 * safe_pow(v0 / volume, n)


def gas_force(x, p0, v0, n, area, p_atm=P_ATM):
    """Force of a gas spring compressed by stroke x [m] (compression positive) [N].

    V = V0 - A x, F = (p(V) - p_atm) A  (seed 001 eqs. 3, 17).
    """
    volume = v0 - area * x
    return (gas_pressure(volume, p0, v0, n) - p_atm) * area


def gas_stiffness(x, p0, v0, n, area):
    """dF/dx = n p A^2 / V [N/m] (seed 001 eq. 4)."""
    volume = v0 - area * x
    return n * gas_pressure(volume, p0, v0, n) * area**2 / volume


def gas_energy(x, p0, v0, n, area, p_atm=P_ATM):
    """Work stored by compressing from x = 0 to x: integral of F dx [J].

    W = p0 V0^n (V^(1-n) - V0^(1-n))/(n-1) - p_atm (V0 - V)   (n != 1),
    W = p0 V0 ln(V0/V) - p_atm (V0 - V)                       (n == 1).
    """
    volume = v0 - area * x
    if float(n) == 1.0:
        return p0 * v0 * jnp.log(v0 / volume) - p_atm * (v0 - volume)
    return p0 * v0 * ((v0 / volume) ** (n - 1.0) - 1.0) / (n - 1.0) - p_atm * (v0 - volume)


def thermal_gas_pressure(volume, temperature, p0, v0, t0):
    """Ideal-gas pressure of the fixed gas mass charged to (p0, V0, T0) [Pa]."""
    return p0 * (v0 / volume) * (temperature / t0)


def thermal_gas_rhs(temperature, volume, volume_rate, wall_temperature, tau, gamma=1.4):
    """dT/dt of the gas [K/s] (energy equation, Pourmovahed & Otis 1990)."""
    heat = (wall_temperature - temperature) / tau
    return heat - (gamma - 1.0) * temperature * volume_rate / volume


def check_gas_spring(p0, v0, area, stroke_max, p_atm=P_ATM) -> None:
    """Boundary checks of a gas spring of charge p0 (absolute) and volume v0 at full
    extension, compressed by area * stroke up to the bump stop at stroke_max: p0 > p_atm,
    and V = v0 - area * stroke_max > 0 (the stop engages before the gas volume vanishes).
    Raises ValueError naming ``strut.p0`` / ``strut.stroke_max`` and the allowed range."""
    if np.any(np.asarray(p0) <= np.asarray(p_atm)):
        raise ValueError(f"strut.p0 = {p0} Pa is an absolute charge pressure and must exceed "
                         f"p_atm = {p_atm} Pa")
    vmax = np.asarray(v0) / np.asarray(area)
    if np.any(np.asarray(stroke_max) >= vmax):
        raise ValueError(f"strut.stroke_max = {stroke_max} m leaves no gas volume: allowed range "
                         f"(0, {np.array2string(vmax, precision=4)}) m (v0/a2); the bump stop "
                         "must engage before V reaches 0")
