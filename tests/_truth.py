"""Synthetic truth for the calibration-loop tests (tests/test_campaign.py), generated
independently of the models being fitted (trackjax issue 13, item 8).

What "independently" means here:
* the excitation is analytic (:func:`multisine`): x(t), v(t) = x'(t), a(t) = x''(t) exact,
  with an optional smoothstep fade-in (product rule for the derivatives), so the truth
  never sees the Savitzky-Golay derivatives that the rigs compute from the noisy record
  (trackjax.identify.rig.rig_data);
* the force laws are written here, in numpy, from the equations (not by calling the rig
  classes): gas spring, digressive valve, Coulomb friction, x|v| damping, a series mount
  spring (an ODE) and a 2-DOF quarter car (an ODE);
* stateful truths are integrated by scipy.integrate.solve_ivp (DOP853, rtol 1e-9, adaptive
  steps no longer than one output step), evaluated on a fine grid fs_fine = k fs_out (k >= 4
  an integer) and sampled at fs_out; the rigs use their own integrators (SDIRK2, RK4) on
  the data grid, from smoothed derivatives;
* a sensor delay is applied analytically: the force channel at t_k holds the truth at
  t_k - delta (the excitation is evaluated there, the ODE integrated to there);
* measurement noise: white Gaussian noise of std ``noise_x`` on the displacement channel
  and AR(1) coloured noise on the force channel (e_k = ar e_{k-1} + sqrt(1 - ar^2)
  noise_f w_k, w_k ~ N(0, 1), e_0 ~ N(0, noise_f^2): stationary, marginal std noise_f,
  lag-1 correlation ar; Box & Jenkins, Time Series Analysis, 1970, ch. 3).

Conventions of trackjax.identify: stroke x compression positive [m], v = dx/dt [m/s],
force push-apart positive [N] (a damper resisting compression, v > 0, gives F > 0).

Force laws (SI):
* gas spring (polytropic, absolute charge p0 at gas volume V0 at x = 0)::
      F_gas = (p0 (V0/(V0 - A x))^n - p_atm) A
* digressive (blow-off) valve, each side (Dixon, The Shock Absorber Handbook, 2007,
  ch. 5: a shim stack opening at the knee velocity v_b)::
      F_side(v) = c v / sqrt(1 + (v/v_b)^2) + chi v
  blended by the logistic sigmoid s(v) = 1/(1 + exp(-v/w_v)), w_v = 5e-3 m/s:
  F_valve = s F_comp + (1 - s) F_reb. The blend is part of the valve law of
  GasDamperRig (its documented smooth switch), reproduced here from the equation.
* Coulomb friction F_c tanh(v/v_eps), v_eps = 2e-3 m/s (the rig's smooth sign width);
* position-dependent damping k x |v| (exact |v|; in no effect library);
* series mount spring k_m between the dyno and the damper: measured stroke x = x_d +
  F/k_m, F = F_gas(x_d) + F_valve(v_d), so with the state x_d::
      x_d' = v_d,   F_valve(v_d) = k_m (x - x_d) - F_gas(x_d)
  integrated index-reduced (the constraint differentiated in time, ``Damper.rhs``) from a
  start on the constraint; ``Damper.constraint`` checks it on the solution.
* quarter car driven by the road q = x (seed 003 eqs. 15-16, no gravity), s = z_a - z_b::
      m_b z_b'' = k_s s + c_s s',   m_a z_a'' = -(k_s s + c_s s') + k_t (q - z_a)
  output: the body acceleration z_b''.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.signal import lfilter

from trackjax.identify.data import StrutRecord
from trackjax.identify.fit import nrmse
from trackjax.identify.loop import split_three

P_ATM = 101325.0  # [Pa]
PSI = 6894.757293168  # [Pa/psi]
VALVE_WIDTH = 5e-3  # w_v of the valve's compression/rebound blend [m/s]
FRICTION_WIDTH = 2e-3  # v_eps of the smooth Coulomb sign [m/s]


def charge_abs(psi_gauge: float) -> float:
    """Absolute charge pressure [Pa] of a gauge reading [psi]."""
    return float(psi_gauge) * PSI + P_ATM


# ----------------------------------------------------------------------------- excitation
@dataclasses.dataclass(frozen=True)
class Multisine:
    """x(t) = offset + w(t) sum_i amp_i sin(2 pi f_i t + phi_i) [m], w a quintic
    smoothstep fade-in over ``fade`` s (w = 0 for t <= 0, 1 for t >= fade; fade = 0:
    w = 1), with exact v = x', a = x'' (product rule)."""

    freqs: tuple
    amps: tuple
    phases: tuple
    offset: float = 0.0
    fade: float = 0.0

    def _s(self, t):
        """sum_i amp_i sin(w_i t + phi_i) and its first two derivatives."""
        if isinstance(t, float):  # the integrators' scalar calls: plain floats, no arrays
            s = ds = d2s = 0.0
            for fi, ai, pi in zip(self.freqs, self.amps, self.phases, strict=True):
                wi = 2 * math.pi * fi
                sn, cs = math.sin(wi * t + pi), math.cos(wi * t + pi)
                s, ds, d2s = s + ai * sn, ds + ai * wi * cs, d2s - ai * wi * wi * sn
            return s, ds, d2s
        w = 2 * np.pi * np.asarray(self.freqs, float)
        arg = np.multiply.outer(np.asarray(t, float), w) + np.asarray(self.phases, float)
        amp = np.asarray(self.amps, float)
        return (np.sin(arg) @ amp, np.cos(arg) @ (amp * w), -np.sin(arg) @ (amp * w * w))

    def _w(self, t):
        """Quintic smoothstep fade w = u^3 (10 - 15 u + 6 u^2), u = t/fade clipped to
        [0, 1]: w, w', w'' continuous (w'' = 0 at both ends), so a(t) is continuous."""
        if self.fade <= 0:
            return 1.0, 0.0, 0.0
        if isinstance(t, float):
            u = min(max(t / self.fade, 0.0), 1.0)
        else:
            u = np.clip(np.asarray(t, float) / self.fade, 0.0, 1.0)
        k = 1.0 / self.fade
        return (u**3 * (10 - 15 * u + 6 * u * u), 30 * k * u * u * (1 - u) ** 2,
                60 * k * k * u * (1 - u) * (1 - 2 * u))

    def x(self, t):
        return self.offset + self._w(t)[0] * self._s(t)[0]

    def v(self, t):
        (w, dw, _), (s, ds, _) = self._w(t), self._s(t)
        return dw * s + w * ds

    def a(self, t):
        (w, dw, d2w), (s, ds, d2s) = self._w(t), self._s(t)
        return d2w * s + 2 * dw * ds + w * d2s


def multisine(freqs, v_amp=None, x_amp=None, offset=0.0, seed=0, fade=0.0) -> Multisine:
    """Multisine of lines ``freqs`` [Hz], each of velocity amplitude ``v_amp`` [m/s] (equal
    velocity per line, displacement v_amp/(2 pi f)) or displacement amplitude ``x_amp``
    [m]; phases from numpy's default_rng(seed)."""
    f = np.atleast_1d(np.asarray(freqs, float))
    if (v_amp is None) == (x_amp is None):
        raise ValueError("give exactly one of v_amp [m/s] and x_amp [m]")
    amps = (np.full(f.size, float(x_amp)) if x_amp is not None
            else float(v_amp) / (2 * np.pi * f))
    ph = np.random.default_rng(seed).uniform(0, 2 * np.pi, f.size)
    return Multisine(tuple(map(float, f)), tuple(map(float, amps)), tuple(map(float, ph)),
                     float(offset), float(fade))


# ----------------------------------------------------------------------------- force laws
def gas_force(x, p0, v0, area, n=1.3):
    """(p0 (V0/(V0 - A x))^n - p_atm) A [N]."""
    vol = v0 - area * np.asarray(x, float)
    if np.any(vol <= 0):
        raise ValueError("gas volume V0 - A x <= 0 in the truth; allowed: x < V0/A")
    return (p0 * (v0 / vol) ** n - P_ATM) * area


def digressive_valve(v, c_comp, vb_comp, chi_comp, c_reb, vb_reb, chi_reb,
                     width=VALVE_WIDTH):
    """s F_comp + (1 - s) F_reb, F_side = c v/sqrt(1 + (v/v_b)^2) + chi v [N] (module doc)."""
    v = np.asarray(v, float)
    s = 0.5 * (1.0 + np.tanh(0.5 * v / width))  # = 1/(1 + exp(-v/w)), overflow-free
    side = lambda c, vb, chi: c * v / np.sqrt(1.0 + (v / vb) ** 2) + chi * v
    return s * side(c_comp, vb_comp, chi_comp) + (1 - s) * side(c_reb, vb_reb, chi_reb)


def coulomb(v, f_c, width=FRICTION_WIDTH):
    """F_c tanh(v/v_eps) [N] (opposes the stroke rate: > 0 for v > 0)."""
    return f_c * np.tanh(np.asarray(v, float) / width)


@dataclasses.dataclass(frozen=True)
class Damper:
    """A gas damper truth (module doc): gas spring + digressive valve + optional Coulomb
    friction f_c [N] and position-dependent damping k_xv x |v| [N s/m^2]; with k_mount
    [N/m] a series mount spring (stateful). Callable as force(t, x, v, a) when stateless."""

    p0: float = 8.0e5
    v0: float = 3.0e-5
    area: float = 1.27e-4
    n: float = 1.3
    c_comp: float = 1800.0
    vb_comp: float = 0.08
    chi_comp: float = 500.0
    c_reb: float = 3500.0
    vb_reb: float = 0.06
    chi_reb: float = 900.0
    f_c: float = 0.0
    k_xv: float = 0.0
    k_mount: float | None = None

    def valve(self, v):
        return digressive_valve(v, self.c_comp, self.vb_comp, self.chi_comp, self.c_reb,
                                self.vb_reb, self.chi_reb)

    def damper_force(self, x, v):
        """Force of the damper itself at its own stroke x and rate v [N]."""
        f = gas_force(x, self.p0, self.v0, self.area, self.n) + self.valve(v)
        if self.f_c:
            f = f + coulomb(v, self.f_c)
        if self.k_xv:
            f = f + self.k_xv * np.asarray(x, float) * np.abs(v)
        return f

    def __call__(self, t, x, v, a):
        if self.k_mount is not None:
            raise ValueError("a Damper with k_mount is stateful: truth_record integrates it")
        return self.damper_force(x, v)

    # -- stateful protocol (series mount): state z = [x_d, v_d]
    @property
    def stateful(self) -> bool:
        return self.k_mount is not None

    def valve_slope(self, v):
        """dF_valve/dv [N s/m] (analytic; > 0: the valve law is strictly increasing)."""
        w = VALVE_WIDTH
        if isinstance(v, float):  # scalar calls of the integrator: math, no arrays
            tanh, sqrt = math.tanh, math.sqrt
        else:
            v, tanh, sqrt = np.asarray(v, float), np.tanh, np.sqrt
        s = 0.5 * (1.0 + tanh(0.5 * v / w))
        ds = s * (1.0 - s) / w
        side = lambda c, vb, chi: c * v / sqrt(1.0 + (v / vb) ** 2) + chi * v
        dside = lambda c, vb, chi: c / (1.0 + (v / vb) ** 2) ** 1.5 + chi
        fc, fr = (side(self.c_comp, self.vb_comp, self.chi_comp),
                  side(self.c_reb, self.vb_reb, self.chi_reb))
        return (ds * (fc - fr) + s * dside(self.c_comp, self.vb_comp, self.chi_comp)
                + (1 - s) * dside(self.c_reb, self.vb_reb, self.chi_reb))

    def gas_stiffness(self, x):
        """dF_gas/dx = n p0 A^2 V0^n / (V0 - A x)^(n+1) [N/m]."""
        vol = self.v0 - self.area * np.asarray(x, float)
        return self.n * self.p0 * self.area**2 * self.v0**self.n / vol ** (self.n + 1)

    def constraint(self, x, z):
        """F_valve(v_d) - (k_m (x - x_d) - F_gas(x_d)): zero on the solution [N]."""
        x_d, v_d = z[0], z[1]
        return self.valve(v_d) - (self.k_mount * (np.asarray(x, float) - x_d)
                                  - gas_force(x_d, self.p0, self.v0, self.area, self.n))

    def initial(self, t, x, v, a):
        """State z = [x_d, v_d] on the constraint: x_d from one quasi-static pass, v_d by
        a bracketed root of the constraint (scipy.optimize.brentq)."""
        if self.f_c or self.k_xv:
            raise ValueError("the series-mount truth carries gas + valve only")
        x_d = x - self.damper_force(x, v) / self.k_mount
        g = lambda u: float(self.constraint(x, (x_d, u)))
        lo, hi = -1.0, 1.0
        while g(lo) > 0:
            lo *= 2
        while g(hi) < 0:
            hi *= 2
        return np.array([x_d, brentq(g, lo, hi, xtol=1e-15, rtol=1e-14)])

    def rhs(self, t, z, x, v, a):
        """Index-reduced series mount: x_d' = v_d and, differentiating the constraint
        F_valve(v_d) = k_m (x - x_d) - F_gas(x_d) in time,
        v_d' = [k_m (v - v_d) - k_gas(x_d) v_d] / F_valve'(v_d)."""
        x_d, v_d = float(z[0]), float(z[1])
        acc = (self.k_mount * (v - v_d) - self.gas_stiffness(x_d) * v_d) / self.valve_slope(v_d)
        return np.array([v_d, acc])

    def output(self, t, z, x, v, a):
        return self.k_mount * (np.asarray(x, float) - z[0])


@dataclasses.dataclass(frozen=True)
class PolyDamper:
    """Gas spring + c v + c2 v|v| (a turbulent-tube-like law; HanUnitRig's end-to-end
    test). Stateless: force(t, x, v, a) [N]."""

    p0: float
    v0: float
    area: float
    n: float = 1.3
    c: float = 2000.0
    c2: float = 2.0e4
    stateful = False

    def __call__(self, t, x, v, a):
        v = np.asarray(v, float)
        return (gas_force(x, self.p0, self.v0, self.area, self.n) + self.c * v
                + self.c2 * v * np.abs(v))


@dataclasses.dataclass(frozen=True)
class QuarterCarTruth:
    """2-DOF quarter car on the road q = x (module doc); output body acceleration
    [m/s^2]. State z = [z_b, z_b', z_a, z_a'] from rest."""

    k_s: float = 20.5e3
    c_s: float = 1500.0
    k_t: float = 147.2e3
    m_b: float = 216.5
    m_a: float = 56.1
    stateful = True

    def initial(self, t, x, v, a):
        return np.zeros(4)

    def _strut(self, z):
        return self.k_s * (z[2] - z[0]) + self.c_s * (z[3] - z[1])

    def rhs(self, t, z, x, v, a):
        f = self._strut(z)
        return np.array([z[1], f / self.m_b, z[3], (-f + self.k_t * (x - z[2])) / self.m_a])

    def output(self, t, z, x, v, a):
        return self._strut(z) / self.m_b


# ----------------------------------------------------------------------------- records
@dataclasses.dataclass
class Truth:
    """A synthetic record and what generated it: record (StrutRecord), force_clean [N] and
    x_clean [m] at the output samples, force_noise, x_noise (the added noise)."""

    record: StrutRecord
    force_clean: np.ndarray
    x_clean: np.ndarray
    force_noise: np.ndarray
    x_noise: np.ndarray

    def noise_floor(self, idx) -> float:
        """NRMSE a perfect model would score on ``idx``: RMS(force noise)/RMS(F - mean)."""
        return nrmse(self.force_noise, self.record.force_N, idx)


def noise_floor(truths, part: str = "holdout", n_segments: int = 10,
                mode: str = "interleaved") -> float:
    """Combined noise floor over records (RMS over records of each record's floor on its
    ``part`` of trackjax.identify.loop.split_three), as the loop combines its NRMSE."""
    k = ("train", "validation", "holdout").index(part)
    vals = [t.noise_floor(split_three(t.record.n, n_segments, mode)[k]) for t in truths]
    return float(np.sqrt(np.mean(np.square(vals))))


def ar1_noise(n: int, sd: float, ar: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise of marginal std ``sd`` and lag-1 correlation ``ar``."""
    if not -1.0 < ar < 1.0:
        raise ValueError(f"ar = {ar!r}; allowed: -1 < ar < 1")
    w = rng.standard_normal(n) * sd * math.sqrt(1.0 - ar * ar)
    e0 = rng.standard_normal() * sd
    return lfilter([1.0], [1.0, -ar], w, zi=[ar * e0])[0]


def truth_record(force_fn: Callable, t: float, x_fn: Callable, v_fn: Callable, fs_fine: float,
                 fs_out: float, noise_x: float, noise_f: float, ar: float = 0.8, seed: int = 0,
                 *, a_fn: Callable | None = None, delay: float = 0.0, run_in: float = 0.5,
                 meta: dict | None = None, source: str = "truth") -> Truth:
    """A synthetic rig record of duration ``t`` [s] sampled at ``fs_out`` [Hz].

    force_fn: stateless ``force_fn(t, x, v, a) -> F`` (arrays), or a stateful object
    (attribute ``stateful`` true) with ``initial(t, x, v, a) -> z0``, ``rhs(t, z, x, v, a)
    -> z'`` and ``output(t, z, x, v, a) -> F``, integrated by solve_ivp (method
    ``force_fn.method``, default DOP853, the explicit Runge-Kutta 8(5,3) of Hairer, Norsett
    & Wanner, Solving ODEs I, 1993, sec. II.10; rtol 1e-9, atol ``force_fn.atol`` (default
    1e-11, state units), no step longer than 1/fs_out) from ``run_in`` s before the first
    sample (transients decay), evaluated on the fine grid (fs_fine/fs_out an integer >= 4)
    and sampled at fs_out. x_fn, v_fn, a_fn: the exact excitation (a_fn: default zero,
    for force laws that do not use it). delay [s]: the force channel holds the truth at
    t - delay. noise_x [m]: white noise std on x; noise_f [N]: AR(1) force noise (module
    doc) of marginal std noise_f and coefficient ``ar``; seed: numpy default_rng seed.
    meta: the record's meta (e.g. {"gas_charge_abs_Pa": ...}), completed with the truth's
    settings."""
    ratio = fs_fine / fs_out
    if not (abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 4):
        raise ValueError(f"fs_fine/fs_out = {ratio!r}; allowed: an integer >= 4")
    k = int(round(ratio))
    n_out = int(round(t * fs_out)) + 1
    t_out = np.arange(n_out) / fs_out
    t_fine = np.arange((n_out - 1) * k + 1) / fs_fine
    a_fn = a_fn or (lambda tt: np.zeros_like(np.asarray(tt, float)))
    tq = t_fine - delay  # the force channel lags: truth evaluated at t - delay
    if getattr(force_fn, "stateful", False):
        t0 = tq[0] - run_in
        z0 = np.asarray(force_fn.initial(t0, x_fn(t0), v_fn(t0), a_fn(t0)), float)
        rhs = lambda s, z: force_fn.rhs(s, z, x_fn(float(s)), v_fn(float(s)), a_fn(float(s)))
        sol = solve_ivp(rhs, (t0, tq[-1]), z0, method=getattr(force_fn, "method", "DOP853"),
                        t_eval=tq, rtol=1e-9, atol=getattr(force_fn, "atol", 1e-11),
                        max_step=1.0 / fs_out)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        f_fine = np.asarray(force_fn.output(tq, sol.y, x_fn(tq), v_fn(tq), a_fn(tq)), float)
        check = getattr(force_fn, "constraint", None)
        if check is not None:  # an index-reduced DAE must stay on its constraint
            drift = float(np.max(np.abs(check(x_fn(tq), sol.y))))
            if not drift <= 1e-6 * max(float(np.max(np.abs(f_fine))), 1.0):
                raise RuntimeError(f"truth left its constraint by {drift:.3g} N")
    else:
        f_fine = np.asarray(force_fn(tq, x_fn(tq), v_fn(tq), a_fn(tq)), float)
    f_clean = f_fine[::k]
    x_clean = np.asarray(x_fn(t_out), float)
    rng = np.random.default_rng(seed)
    e_x = noise_x * rng.standard_normal(n_out)
    e_f = ar1_noise(n_out, noise_f, ar, rng)
    info = {"synthetic": True, "truth": type(force_fn).__name__, "fs_fine_Hz": float(fs_fine),
            "noise_x_m": float(noise_x), "noise_f_N": float(noise_f), "noise_ar": float(ar),
            "delay_s": float(delay), "seed": int(seed)}
    rec = StrutRecord(t_out, x_clean + e_x, f_clean + e_f, source=source,
                      meta={**info, **(meta or {})})
    return Truth(rec, f_clean, x_clean, e_f, e_x)
