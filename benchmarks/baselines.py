"""Hand-written baselines for the quarter-car benchmark, outside trackjax.

The workload: the seed-003 quarter car (eqs. 15-16) with the Model-1 strut (eq. 12, as
implemented in ``trackjax.hydraulics.strut.Seed003Strut``) and trackjax's two additions
to it (the unilateral tyre of ``trackjax.vehicles.quarter_car`` and the strut's end stops
of ``trackjax.hydraulics.stops``), written out by hand::

    s  = z_a - z_b,  s' = v_a - v_b                 (stroke, compression positive; s_st = 0)
    F_h = p0 a2 (max(V0/(V0 - a3 s), 0)^n - 1) + c2 |s'| s' - F_stop,
          c2 = rho (a1-a2)^3/(2 cd^2 a13^2)
    F_stop = k_s (d_lo - d_hi) - c_s s' (sig(s - s_b, w_s) + sig(-s_r - s, w_s)),   (end_stops)
          d_hi = sp(s - s_b, w_s),  d_lo = sp(-s_r - s, w_s)
    F_lin = k_t (q - z_a) + c_t (q' - v_a)
    F_t,dyn = sp(F_s + F_lin, w_F) - F_s         (tire_lift_off; else F_t,dyn = F_lin)
    z_b'' = F_h / m_b,   z_a'' = (F_t,dyn - F_h) / m_a            (no gravity: deviation model)

    sp(x, w)  = w log(1 + exp(x/w)), evaluated as w (max(x/w, 0) + log1p(exp(-|x/w|)))
                (the numerically stable form of jnp.logaddexp(0, x/w) in
                trackjax.hydraulics.smooth.softplus)
    sig(x, w) = 0.5 (1 + tanh(0.5 x / w))        (trackjax.hydraulics.smooth.sigmoid)

with F_s = (m_b + m_a) g the static tyre load, w_F = ``tire_lift_width``, s_b / s_r =
``stop_bump`` / ``stop_rebound``, k_s, c_s, w_s = ``stop_stiffness``, ``stop_damping``,
``stop_width``. Each effect follows its switch in the params (``params.tire_lift_off``,
``params.strut.end_stops``): switched off, the baseline leaves it out (seed 003 as
written). (p0 a3 + p0 (a2 - a3) = p0 a2: Model 1's spring and gas-compliance terms share
the factor (V0/V_a)^n - 1.) Classical RK4 with the road on the half-step grid (stage
inputs 2k, 2k+1, 2k+1, 2k+2, as trackjax.simulate), DLC = RMS(F_t,dyn) / F_s over the
samples after step k >= k0 (sample k uses the state after step k and the input 2k).

Every baseline takes the same numpy arrays ``q, qdot`` of shape (B, 2N+1) and returns
``(dlc (B,), y_final (4, B))`` with y = (z_b, v_b, z_a, v_a):

* :func:`dlc_solve_ivp`: ``scipy.integrate.solve_ivp`` per seed, the road linearly
  interpolated with ``np.interp`` (what a user writes first);
* :func:`dlc_numpy_rk4`: RK4 in numpy, vectorised over seeds, time loop in Python;
* :func:`dlc_numba_rk4`: ``numba.njit(parallel=True)`` RK4, ``prange`` over seeds, the
  time loop compiled, DLC accumulated in the loop (the hand-written native baseline); one
  kernel per combination of the two switches (switched-off effects are not compiled in).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = [
    "QCConstants",
    "qc_constants",
    "dlc_solve_ivp",
    "dlc_numpy_rk4",
    "time_major",
    "dlc_numba_rk4",
    "numba_available",
]


class QCConstants(NamedTuple):
    """Loop constants of the hand-written quarter car (SI, floats; switches 1.0 / 0.0)."""

    p0a2: float  # p0 * a2 [N]
    v0: float  # gas volume [m^3]
    a3: float  # floating-piston area [m^2]
    n: float  # polytropic exponent [-]
    c2: float  # quadratic damping coefficient [N s^2/m^2]
    kt: float  # tyre stiffness [N/m]
    ct: float  # tyre damping [N s/m]
    mb: float  # body mass [kg]
    ma: float  # axle mass [kg]
    fs: float  # static tyre load (m_b + m_a) g [N]
    lift: float  # 1.0: unilateral tyre (params.tire_lift_off), 0.0: linear tyre
    wf: float  # tyre smoothing width w_F (params.tire_lift_width) [N]
    stops: float  # 1.0: strut end stops (strut.end_stops), 0.0: none
    s_lo: float  # rebound stop, -strut.stop_rebound [m]
    s_hi: float  # bump stop, strut.stop_bump [m]
    ks: float  # stop stiffness [N/m]
    cs: float  # stop damping [N s/m]
    ws: float  # stop smoothing width [m]


_I = {name: i for i, name in enumerate(QCConstants._fields)}
"""Field -> index in the float64 array the numba kernel reads."""


def qc_constants(params) -> QCConstants:
    """Constants from a trackjax ``QuarterCarParams`` with a Model-1 ``Seed003Strut``."""
    st = params.strut
    if getattr(st, "model", None) != 1 or st.uses_gravity:
        raise ValueError("the hand-written baselines implement the Model-1 Seed003Strut only")
    f = float
    c2 = f(st.rho) * (f(st.a1) - f(st.a2)) ** 3 / (2.0 * f(st.cd) ** 2 * f(st.a13) ** 2)
    return QCConstants(
        p0a2=f(st.p0) * f(st.a2), v0=f(st.v0), a3=f(st.a3), n=f(st.n), c2=c2,
        kt=f(params.tire_stiffness), ct=f(params.tire_damping), mb=f(params.body_mass),
        ma=f(params.axle_mass), fs=f(params.static_load()),
        lift=1.0 if params.tire_lift_off else 0.0, wf=f(params.tire_lift_width),
        stops=1.0 if st.end_stops else 0.0, s_lo=-f(st.stop_rebound), s_hi=f(st.stop_bump),
        ks=f(st.stop_stiffness), cs=f(st.stop_damping), ws=f(st.stop_width),
    )


class _Ops(NamedTuple):
    """Elementary functions of one backend (Python scalars or numpy arrays)."""

    pow: Callable
    abs: Callable
    max: Callable
    log1p: Callable
    exp: Callable
    tanh: Callable


_SCALAR = _Ops(math.pow, abs, max, math.log1p, math.exp, math.tanh)
_NUMPY = _Ops(np.power, np.abs, np.maximum, np.log1p, np.exp, np.tanh)


def _softplus(x, w, o: _Ops):
    """w log(1 + exp(x/w)) in the stable form of jnp.logaddexp(0, x/w)."""
    y = x / w
    return w * (o.max(y, 0.0) + o.log1p(o.exp(-o.abs(y))))


def _sigmoid(x, w, o: _Ops):
    return 0.5 * (1.0 + o.tanh(0.5 * x / w))


def _tire_force_dyn(c: QCConstants, za, va, q, qd, o: _Ops):
    """F_t,dyn: the unilateral tyre's sp(F_s + F_lin, w_F) - F_s, or F_lin."""
    f_lin = c.kt * (q - za) + c.ct * (qd - va)
    if c.lift:
        return _softplus(c.fs + f_lin, c.wf, o) - c.fs
    return f_lin


def _accelerations(c: QCConstants, zb, vb, za, va, q, qd, o: _Ops):
    s = za - zb
    sd = va - vb
    rn = o.pow(o.max(c.v0 / (c.v0 - c.a3 * s), 0.0), c.n)
    fh = c.p0a2 * (rn - 1.0) + c.c2 * o.abs(sd) * sd
    if c.stops:  # stops.end_stop_force(s, s', -stop_rebound, stop_bump, ...), subtracted
        d_hi = _softplus(s - c.s_hi, c.ws, o)
        d_lo = _softplus(c.s_lo - s, c.ws, o)
        engaged = _sigmoid(s - c.s_hi, c.ws, o) + _sigmoid(c.s_lo - s, c.ws, o)
        fh = fh - (c.ks * (d_lo - d_hi) - c.cs * sd * engaged)
    ftd = _tire_force_dyn(c, za, va, q, qd, o)
    return fh / c.mb, (ftd - fh) / c.ma


# ----------------------------------------------------------------------------- solve_ivp


def dlc_solve_ivp(q, qdot, dt, k0, c: QCConstants, method="RK45", rtol=1e-6, atol=1e-6):
    """solve_ivp per seed (adaptive; solution at the step times), road by np.interp.

    Defaults are what a user writes first: RK45, rtol 1e-6, scipy's default atol 1e-6.
    """
    from scipy.integrate import solve_ivp

    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    b, m = q.shape
    n = (m - 1) // 2
    t_half = 0.5 * dt * np.arange(m)
    t_end = n * dt
    t_eval = dt * np.arange(k0, n + 1)
    t_eval[-1] = t_end
    dlcs = np.empty(b)
    y_final = np.empty((4, b))
    for i in range(b):
        qi, qdi = q[i], qdot[i]

        def rhs(t, y, qi=qi, qdi=qdi):
            zb, vb, za, va = y
            ab, aa = _accelerations(c, zb, vb, za, va, np.interp(t, t_half, qi),
                                    np.interp(t, t_half, qdi), _SCALAR)
            return (vb, ab, va, aa)

        sol = solve_ivp(rhs, (0.0, t_end), [qi[0], 0.0, qi[0], 0.0], method=method,
                        rtol=rtol, atol=atol, t_eval=t_eval)
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed on seed {i}: {sol.message}")
        za, va = sol.y[2], sol.y[3]
        j = 2 * np.arange(k0, n + 1)
        ftd = _tire_force_dyn(c, za, va, qi[j], qdi[j], _NUMPY)
        dlcs[i] = math.sqrt(np.mean(ftd * ftd)) / c.fs
        y_final[:, i] = sol.y[:, -1]
    return dlcs, y_final


# ----------------------------------------------------------------------------- numpy RK4


def time_major(x):
    """(B, 2N+1) -> contiguous (2N+1, B), the layout the numpy loop reads row by row."""
    return np.ascontiguousarray(np.asarray(x, dtype=float).T)


def dlc_numpy_rk4(qt, qdt, dt, k0, c: QCConstants):
    """RK4 vectorised over seeds: one numpy (B,) array per state variable, time loop in Python.

    qt, qdt: road inputs **time-major**, shape (2N+1, B) (see :func:`time_major`).
    """
    n = (qt.shape[0] - 1) // 2
    acc = lambda zb, vb, za, va, j: _accelerations(c, zb, vb, za, va, qt[j], qdt[j], _NUMPY)
    ftd = lambda za, va, j: _tire_force_dyn(c, za, va, qt[j], qdt[j], _NUMPY)
    zb = qt[0].copy()
    za = qt[0].copy()
    vb = np.zeros_like(zb)
    va = np.zeros_like(zb)
    sumsq = np.zeros_like(zb)
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0
    if k0 == 0:
        sumsq += ftd(za, va, 0) ** 2
    for k in range(n):
        j = 2 * k
        a1b, a1a = acc(zb, vb, za, va, j)
        z2b, v2b, z2a, v2a = zb + h2 * vb, vb + h2 * a1b, za + h2 * va, va + h2 * a1a
        a2b, a2a = acc(z2b, v2b, z2a, v2a, j + 1)
        z3b, v3b, z3a, v3a = zb + h2 * v2b, vb + h2 * a2b, za + h2 * v2a, va + h2 * a2a
        a3b, a3a = acc(z3b, v3b, z3a, v3a, j + 1)
        z4b, v4b, z4a, v4a = zb + h * v3b, vb + h * a3b, za + h * v3a, va + h * a3a
        a4b, a4a = acc(z4b, v4b, z4a, v4a, j + 2)
        zb = zb + h6 * (vb + 2.0 * v2b + 2.0 * v3b + v4b)
        vb = vb + h6 * (a1b + 2.0 * a2b + 2.0 * a3b + a4b)
        za = za + h6 * (va + 2.0 * v2a + 2.0 * v3a + v4a)
        va = va + h6 * (a1a + 2.0 * a2a + 2.0 * a3a + a4a)
        if k + 1 >= k0:
            sumsq += ftd(za, va, j + 2) ** 2
    count = n + 1 - k0
    return np.sqrt(sumsq / count) / c.fs, np.stack([zb, vb, za, va])


# ----------------------------------------------------------------------------- numba RK4


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


_NUMBA_KERNELS = {}

# indices of the constants in the kernel's float64 array (module globals: numba constants)
P0A2, V0, A3, N, C2, KT, CT, MB, MA, FS = (_I[k] for k in
                                           ("p0a2", "v0", "a3", "n", "c2", "kt", "ct", "mb",
                                            "ma", "fs"))
WF, S_LO, S_HI, KS, CS, WS = (_I[k] for k in ("wf", "s_lo", "s_hi", "ks", "cs", "ws"))


def _numba_kernel(lift, stops):
    """Compile (lazily, once per process and switch combination) the numba RK4 kernel.

    ``lift`` / ``stops`` (the unilateral tyre / the end stops) are closure constants of the
    kernel: numba prunes the branch of a switched-off effect, so it costs nothing."""
    key = (bool(lift), bool(stops))
    if key in _NUMBA_KERNELS:
        return _NUMBA_KERNELS[key]
    import numba

    lift, stops = key

    # error_model="numpy": no Python ZeroDivisionError checks in the loop (IEEE semantics,
    # as numpy and XLA); no fastmath, so the float semantics match the other methods.
    @numba.njit(inline="always", error_model="numpy")
    def softplus(x, w):  # stable form of jnp.logaddexp(0, x/w), as _softplus
        y = x / w
        return w * (max(y, 0.0) + math.log1p(math.exp(-abs(y))))

    @numba.njit(inline="always", error_model="numpy")
    def sigmoid(x, w):
        return 0.5 * (1.0 + math.tanh(0.5 * x / w))

    @numba.njit(inline="always", error_model="numpy")
    def tire_force_dyn(c, za, va, q, qd):
        f_lin = c[KT] * (q - za) + c[CT] * (qd - va)
        if lift:
            return softplus(c[FS] + f_lin, c[WF]) - c[FS]
        return f_lin

    @numba.njit(inline="always", error_model="numpy")
    def acc(c, zb, vb, za, va, q, qd):
        s = za - zb
        sd = va - vb
        rn = max(c[V0] / (c[V0] - c[A3] * s), 0.0) ** c[N]
        fh = c[P0A2] * (rn - 1.0) + c[C2] * abs(sd) * sd
        if stops:
            d_hi = softplus(s - c[S_HI], c[WS])
            d_lo = softplus(c[S_LO] - s, c[WS])
            engaged = sigmoid(s - c[S_HI], c[WS]) + sigmoid(c[S_LO] - s, c[WS])
            fh = fh - (c[KS] * (d_lo - d_hi) - c[CS] * sd * engaged)
        ftd = tire_force_dyn(c, za, va, q, qd)
        return fh / c[MB], (ftd - fh) / c[MA]

    @numba.njit(parallel=True, error_model="numpy")
    def kernel(q, qdot, dt, k0, c, dlc_out, y_out):
        b_total, m = q.shape
        n = (m - 1) // 2
        h2 = 0.5 * dt
        h6 = dt / 6.0
        for b in numba.prange(b_total):
            zb = q[b, 0]
            za = q[b, 0]
            vb = 0.0
            va = 0.0
            sumsq = 0.0
            if k0 == 0:
                f0 = tire_force_dyn(c, za, va, q[b, 0], qdot[b, 0])
                sumsq += f0 * f0
            for k in range(n):
                j = 2 * k
                a1b, a1a = acc(c, zb, vb, za, va, q[b, j], qdot[b, j])
                z2b = zb + h2 * vb
                v2b = vb + h2 * a1b
                z2a = za + h2 * va
                v2a = va + h2 * a1a
                a2b, a2a = acc(c, z2b, v2b, z2a, v2a, q[b, j + 1], qdot[b, j + 1])
                z3b = zb + h2 * v2b
                v3b = vb + h2 * a2b
                z3a = za + h2 * v2a
                v3a = va + h2 * a2a
                a3b, a3a = acc(c, z3b, v3b, z3a, v3a, q[b, j + 1], qdot[b, j + 1])
                z4b = zb + dt * v3b
                v4b = vb + dt * a3b
                z4a = za + dt * v3a
                v4a = va + dt * a3a
                a4b, a4a = acc(c, z4b, v4b, z4a, v4a, q[b, j + 2], qdot[b, j + 2])
                zb = zb + h6 * (vb + 2.0 * v2b + 2.0 * v3b + v4b)
                vb = vb + h6 * (a1b + 2.0 * a2b + 2.0 * a3b + a4b)
                za = za + h6 * (va + 2.0 * v2a + 2.0 * v3a + v4a)
                va = va + h6 * (a1a + 2.0 * a2a + 2.0 * a3a + a4a)
                if k + 1 >= k0:
                    ft = tire_force_dyn(c, za, va, q[b, j + 2], qdot[b, j + 2])
                    sumsq += ft * ft
            dlc_out[b] = math.sqrt(sumsq / (n + 1 - k0)) / c[FS]
            y_out[0, b] = zb
            y_out[1, b] = vb
            y_out[2, b] = za
            y_out[3, b] = va

    _NUMBA_KERNELS[key] = kernel
    return kernel


def dlc_numba_rk4(q, qdot, dt, k0, c: QCConstants):
    """numba parallel RK4: prange over seeds, scalar state per seed (seed-major inputs)."""
    kernel = _numba_kernel(c.lift, c.stops)
    q = np.ascontiguousarray(q, dtype=np.float64)
    qdot = np.ascontiguousarray(qdot, dtype=np.float64)
    dlc_out = np.empty(q.shape[0])
    y_out = np.empty((4, q.shape[0]))
    kernel(q, qdot, float(dt), int(k0), np.asarray(c, dtype=np.float64), dlc_out, y_out)
    return dlc_out, y_out
