"""Hand-written baselines for the in-plane tracked-vehicle benchmark, outside trackjax.

The workload: ``inplane_preset("han2017_vehicle")`` (6 road-wheel stations, two sides
lumped, seed-001 HPS unit on the trailing arm, track pad contact, track tension with the
tensioner law, jumping span), the equations of ``trackjax/vehicles/inplane.py`` written
out by hand with the constants taken from the parameters and from trackjax's static
``prepare`` (level-ground equilibrium: L_st, l_s, the static z, theta, w and wheel loads).
Per wheel i (n = sides = 2, x_i the station)::

    f = w - z - x theta,  f' = w' - z' - x theta'                       (travel, hull frame)
    alpha = arcsin(sin alpha0 + f/R),  L = |P(alpha) - A|,  s = L(alpha0) - L        (stroke)
    i = ds/df = -(dL/dalpha) / (R cos alpha),   s' = i f'               (lever ratio)
    F_unit = F_hyd + F_f + F_stop, with the seal friction and end stops
      F_f    = tanh(s'/v_eps) sum_j (1 - mu_j smin(|s'|, v_trj)/v_trj) F_j
      F_stop = -[k (sp(-s) - sp(s - s_max)) - c s' (sig(s - s_max) + sig(-s))]
    and the hydraulic force of the unit mode (HPSUnit.evaluate, trackjax/hydraulics/strut.py):
      paper (PAPER_AS_WRITTEN, stateless):
        F_hyd = (p0 (V0/(V0 - A s))^n - p_atm) A + A dp_tube(A s')     (gas, laminar/turbulent)
      default (oil column, cavitation floor, thermal ideal gas; states dV, Q, T per unit):
        p_lin = p_atm + beta dV / V_c,   p_c = p_cav + softplus(p_lin - p_cav, w_cav)
        X = A s - (dV - dV_ref),  V_g = V0 - X,  p_g = p0 (V0/V_g)(T/T0)
        F_hyd = (p_c - p_atm) A
        dV' = A s' - Q,  Q' = (p_c - p_g - dp_tube(Q)) / I_t,  I_t = rho l / A_t  (Q: tube flow)
        T' = (T_w - T)/tau - (gamma - 1) T (-Q)/V_g                     (gas.thermal_gas_rhs)
      any other combination of the flags oil_column, cavitation and gas_model "polytropic"
      / "thermal" follows the same switches as HPSUnit.evaluate (stateless cavitation:
      p_c = floor(p_g + dp_tube(A s')), as HPSUnit.force). gas_model "thermal_real" (BWR
      nitrogen) is not ported: tracked_constants refuses it.
    F_s = n i F_unit,  F_c = n softplus(k_p (q - w) + c_p (q' - w'), k_p eps_c)
    L_loop = sum_i |(dx_i, f_i+1 - f_i)| + |(a_F, b_F - f_1)| + |(a_R, b_R - f_N)|,
    T = softplus(p_T A_T + k_T (L_loop - L_st) + c_T dL/df . f', eps_T),  Q = -n T dL/df
    m_s z'' = sum (F_s - Q) - m_s g,   I theta'' = sum x (F_s - Q),
    n m_u w'' = -F_s + F_c + Q - n m_u g,
    m_W u'' = -(4 T / l_s) (u - c) - c_W (u' - c'),  c = (z - z_st + x_s (theta - theta_st)
                                                     + w_k - w_k,st) / 2   (sprocket span)

State y = (z, vz, theta, vtheta, w_0..w_5, vw_0..vw_5, span_u, span_v) (18 values), then the
unit states present, each (6,): dV (oil column), Q (oil column), T (thermal gas) (36 values
in the default mode): the order of trackjax's ``InplaneState`` leaves flattened. The mode
is read from the unit's flags (``TrackedConstants.flags``); its static initial state comes
from trackjax (``initial_state``, the unit states at rest included). Classical RK4 with
the road on the half-step grid (stage inputs 2k, 2k+1, 2k+1, 2k+2). Metric per seed (the
seed-001 criteria of ``benchmarks/tracked_vehicle.py``), over the samples k = 0, 5, 10, ...
after the settling time (sample k: the state after step k with input 2k)::

    J = mean_i D_rms,i / (58/3 mm) + mean_i F_rms,i / (W_i/3) + W_rms / (50/3 mm)

D = softplus(w - q, eps_D) the track-wheel gap, F = F_c/n - W_i the dynamic pad force, W
the span jump u - c. Every baseline takes numpy arrays ``q, qdot`` (B, 2N+1, 6) and the
initial state ``y0`` (B, S), S = ``c.n_state`` (trackjax's ``initial_state`` on the road,
computed once in the set-up) and returns ``(J (B,), y_final (S, B))``:

* :func:`metric_solve_ivp`: ``scipy.integrate.solve_ivp`` per seed (road by ``np.interp``);
* :func:`metric_numpy_rk4`: RK4 in numpy, vectorised over seeds, time loop in Python;
* :func:`metric_numba_rk4`: ``numba.njit(parallel=True)`` RK4, ``prange`` over seeds, the
  state of a seed in local arrays, J accumulated in the loop.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "TrackedConstants",
    "tracked_constants",
    "vector_field_np",
    "outputs_np",
    "metric_from_sums",
    "metric_solve_ivp",
    "metric_numpy_rk4",
    "metric_numba_rk4",
    "numba_rhs",
    "numba_kernels",
    "pack_state",
    "unpack_state",
    "time_major",
    "N_STATE",
    "static_state",
    "state_scale",
    "D_REF",
    "W_REF",
]

N_STATE = 18  # mechanical states (the paper mode's whole state; + unit states: n_state)
D_REF = 0.058 / 3.0  # seed 001: D_rms criterion [m]
W_REF = 0.05 / 3.0  # span-jump criterion [m]

# layout of the flat constant vector used by the numba kernel
_SCALARS = (
    "n", "ms", "inertia", "mu", "g",
    "sin_a0", "arm_r", "rs", "phi", "ax", "ay", "len0", "asin_lim",
    "area", "p0", "v0", "n_gas", "p_atm",
    "tube_a", "tube_d", "nu", "re_crit", "re_w", "lam_c", "turb_c",
    "f_piston", "f_rod", "mu1", "mu2", "vtr1", "vtr2", "v_eps",
    "s_max", "k_stop", "c_stop", "w_stop",
    "kp", "cp", "eps_c", "eps_d",
    "t0", "k_t", "c_t", "eps_t", "f_dx", "f_dy", "r_dx", "r_dy",
    "l_st", "l_s", "m_w", "c_w", "x_s", "k_span", "z_st", "th_st", "w_k_st",
    "beta", "v_c", "dv_ref", "p_cav", "w_cav", "inert", "tau", "gamma", "t_w", "t_charge",
)
IDX = {k: i for i, k in enumerate(_SCALARS)}


class TrackedConstants(NamedTuple):
    """Loop constants of the hand-written tracked vehicle (SI floats / (6,) arrays)."""

    scalars: dict  # name -> float (see _SCALARS)
    x: np.ndarray  # stations (6,) [m]
    wheel_load: np.ndarray  # level-ground static pad force per wheel and side (6,) [N]
    flat: np.ndarray  # scalars as a float64 vector in _SCALARS order (numba)
    flags: tuple = (False, False, False)  # unit mode: (oil_column, cavitation, thermal gas)

    @property
    def stateful(self) -> bool:
        """True when the units carry states (oil column and/or thermal gas)."""
        return self.flags[0] or self.flags[2]

    @property
    def n_state(self) -> int:
        """Length of the flat state: 18 + 6 per unit state (dV, Q with the oil column; T)."""
        nw = self.x.size
        return 6 + nw * (2 + 2 * self.flags[0] + self.flags[2])


def tracked_constants(params, static=None) -> TrackedConstants:
    """Constants from an ``InplaneParams`` with an HPS suspension and a track (+ ``prepare``).

    static: ``InplaneModel().prepare(params).static`` (computed here when None).
    The unit mode (``flags``) follows the unit's oil_column, cavitation and gas_model;
    gas_model "thermal_real" (BWR real gas) is not ported to the baselines (ValueError).
    """
    import trackjax as tj

    sus, tr = params.suspension, params.track
    if not isinstance(sus, tj.HPSSuspension) or tr is None:
        raise ValueError("the hand-written tracked baselines need an HPS suspension and a track")
    u, arm = sus.unit, sus.arm
    if u.gas_model not in ("polytropic", "thermal"):
        raise ValueError(f"unit.gas_model = {u.gas_model!r} is not ported to the hand-written "
                         "baselines; allowed: 'polytropic' or 'thermal'")
    if static is None:
        static = tj.InplaneModel().prepare(params).static
    f = float
    x = np.asarray(params.stations, dtype=float)
    k = 0 if tr.sprocket_front else x.size - 1
    x_s = x[0] + f(tr.front_span_dx) if tr.sprocket_front else x[-1] - f(tr.rear_span_dx)
    a0p = f(arm.alpha_rebound) + f(arm.crank_phase)
    len0 = math.hypot(f(arm.crank_radius) * math.cos(a0p) - f(arm.anchor_x),
                      f(arm.crank_radius) * math.sin(a0p) - f(arm.anchor_y))
    d, rho, nu, ell = f(u.tube_diameter), f(u.rho), f(u.nu), f(u.tube_length)
    sc = {
        "n": f(params.sides), "ms": f(params.sprung_mass), "inertia": f(params.pitch_inertia),
        "mu": f(params.unsprung_mass), "g": f(params.gravity),
        "sin_a0": math.sin(f(arm.alpha_rebound)), "arm_r": f(arm.arm_length),
        "rs": f(arm.crank_radius), "phi": f(arm.crank_phase), "ax": f(arm.anchor_x),
        "ay": f(arm.anchor_y), "len0": len0, "asin_lim": 1.0 - 1e-12,
        "area": f(u.area), "p0": f(u.p0), "v0": f(u.v0), "n_gas": f(u.n), "p_atm": f(u.p_atm),
        "tube_a": 0.25 * math.pi * d * d, "tube_d": d, "nu": nu, "re_crit": f(u.re_crit),
        "re_w": f(u.re_width), "lam_c": 40.0 * rho * nu * ell / d**2,
        "turb_c": 0.1582 * rho * ell * nu**0.25 * d**-1.25,
        "f_piston": f(u.f_piston), "f_rod": f(u.f_rod), "mu1": f(u.mu_d1), "mu2": f(u.mu_d2),
        "vtr1": f(u.v_tr1), "vtr2": f(u.v_tr2), "v_eps": f(u.friction_width),
        "s_max": f(u.stroke_max), "k_stop": f(u.stop_stiffness), "c_stop": f(u.stop_damping),
        "w_stop": f(u.stop_width),
        "kp": f(params.contact.pad_stiffness), "cp": f(params.contact.pad_damping),
        "eps_c": f(params.contact.contact_width), "eps_d": f(params.contact.gap_width),
        "t0": f(tr.tension_pressure) * f(tr.tensioner_area), "k_t": f(tr.tensioner_stiffness),
        "c_t": f(tr.tensioner_damping), "eps_t": f(tr.tension_width),
        "f_dx": f(tr.front_span_dx), "f_dy": f(tr.front_span_dy),
        "r_dx": f(tr.rear_span_dx), "r_dy": f(tr.rear_span_dy),
        "l_st": f(static.loop_length), "l_s": f(static.span_length), "m_w": f(tr.span_mass),
        "c_w": f(tr.span_damping), "x_s": x_s, "k_span": float(k),
        "z_st": f(static.z), "th_st": f(static.theta), "w_k_st": f(np.asarray(static.w)[k]),
        # dynamic unit (HPSUnit.dvol_ref, inertance, cavitation_floor, thermal gas)
        "beta": f(u.oil_bulk_modulus), "v_c": f(u.cylinder_oil_volume),
        "dv_ref": (f(u.p0) - f(u.p_atm)) * f(u.cylinder_oil_volume) / f(u.oil_bulk_modulus),
        "p_cav": f(u.cavitation_pressure), "w_cav": f(u.cavitation_width),
        "inert": rho * ell / (0.25 * math.pi * d**2), "tau": f(u.gas_time_constant),
        "gamma": f(u.gas_gamma), "t_w": f(u.wall_temperature),
        "t_charge": f(u.charge_temperature),
    }
    flat = np.asarray([sc[name] for name in _SCALARS], dtype=np.float64)
    flags = (bool(u.oil_column), bool(u.cavitation), u.gas_model == "thermal")
    return TrackedConstants(sc, x, np.asarray(static.wheel_load, dtype=float), flat, flags)


# ----------------------------------------------------------------------------- numpy


def _softplus(x, eps):
    return eps * np.logaddexp(0.0, x / eps)


def _sigmoid(x, eps):
    return 0.5 * (1.0 + np.tanh(0.5 * x / eps))


def _safe_pow(x, p):
    pos = x > 0
    return np.where(pos, np.exp(p * np.log(np.where(pos, x, 1.0))), 0.0)


def _unit_np(c: TrackedConstants, stroke, sd, hyd):
    """(unit force [N], rates of the unit states (tuple, state order)) (HPSUnit.evaluate).

    stroke s, rate s' and the unit states ``hyd`` ((dV, Q) with the oil column, then T with
    the thermal gas), arrays of any common shape."""
    s_ = c.scalars
    oil, cav, thermal = c.flags
    area = s_["area"]
    if oil:
        dvol, flow = hyd[0], hyd[1]
        xg = area * stroke - (dvol - s_["dv_ref"])
        qf = flow
    else:
        xg = area * stroke
        qf = area * sd
    vg = s_["v0"] - xg
    if thermal:
        temp = hyd[-1]
        p_g = s_["p0"] * (s_["v0"] / vg) * (temp / s_["t_charge"])
    else:
        p_g = s_["p0"] * _safe_pow(s_["v0"] / vg, s_["n_gas"])
    v = qf / s_["tube_a"]
    re = np.abs(v) * s_["tube_d"] / s_["nu"]
    blend = _sigmoid(re - s_["re_crit"], s_["re_w"])
    dp = ((1.0 - blend) * s_["lam_c"] * v
          + blend * s_["turb_c"] * v * _safe_pow(np.abs(v), 0.75))
    veps = s_["v_eps"]
    av = np.sqrt(sd * sd + veps * veps) - veps
    smin1 = av - _softplus(av - s_["vtr1"], veps)
    smin2 = av - _softplus(av - s_["vtr2"], veps)
    mag = ((1.0 - s_["mu1"] * smin1 / s_["vtr1"]) * s_["f_piston"]
           + (1.0 - s_["mu2"] * smin2 / s_["vtr2"]) * s_["f_rod"])
    fric = np.tanh(sd / veps) * mag
    ws, smax = s_["w_stop"], s_["s_max"]
    stop_end = (s_["k_stop"] * (_softplus(-stroke, ws) - _softplus(stroke - smax, ws))
                - s_["c_stop"] * sd * (_sigmoid(stroke - smax, ws) + _sigmoid(-stroke, ws)))
    if c.stateful or cav:
        p_lin = s_["p_atm"] + s_["beta"] * dvol / s_["v_c"] if oil else p_g + dp
        p_c = s_["p_cav"] + _softplus(p_lin - s_["p_cav"], s_["w_cav"]) if cav else p_lin
        hyd_force = (p_c - s_["p_atm"]) * area
    else:  # the paper's stateless unit (HPSUnit.force)
        hyd_force = (p_g - s_["p_atm"]) * area + dp * area
    rates = ()
    if oil:
        rates += (area * sd - qf, (p_c - p_g - dp) / s_["inert"])
    if thermal:
        heat = (s_["t_w"] - temp) / s_["tau"]
        rates += (heat - (s_["gamma"] - 1.0) * temp * (-qf) / vg,)
    return hyd_force + fric - stop_end, rates


def _loads_np(c: TrackedConstants, z, vz, th, vth, w, vw, su, q, qd, hyd=()):
    """Forces for wheel arrays (6, ...) and hull scalars (...); numpy, any batch shape.

    hyd: the unit states (tuple of (6, ...) arrays, state order; empty in the paper mode)."""
    s_ = c.scalars
    x = c.x.reshape((-1,) + (1,) * (np.ndim(w) - 1))
    n = s_["n"]
    f = w - z - x * th
    fd = vw - vz - x * vth
    # stroke and lever ratio
    xa_raw = s_["sin_a0"] + f / s_["arm_r"]
    lim = s_["asin_lim"]
    xa = np.clip(xa_raw, -lim, lim)
    dxa = np.where(np.abs(xa_raw) <= lim, 1.0, 0.0)
    alpha = np.arcsin(xa)
    a = alpha + s_["phi"]
    px, py = s_["rs"] * np.cos(a), s_["rs"] * np.sin(a)
    ddx, ddy = px - s_["ax"], py - s_["ay"]
    length = np.sqrt(ddx * ddx + ddy * ddy)
    stroke = s_["len0"] - length
    dlen = (-ddx * py + ddy * px) / length  # dL/dalpha
    ratio = -dlen * dxa / (s_["arm_r"] * np.sqrt(1.0 - xa * xa))
    sd = ratio * fd
    unit, hdot = _unit_np(c, stroke, sd, hyd)
    fs = n * ratio * unit
    delta = q - w
    kp = s_["kp"]
    fc = n * _softplus(kp * delta + s_["cp"] * (qd - vw), kp * s_["eps_c"])
    # track
    dxs = (c.x[:-1] - c.x[1:]).reshape(x[:-1].shape)
    dff = f[1:] - f[:-1]
    ell = np.sqrt(dxs * dxs + dff * dff)
    rise_f = s_["f_dy"] - f[0]
    rise_r = s_["r_dy"] - f[-1]
    ell_f = np.sqrt(s_["f_dx"] ** 2 + rise_f * rise_f)
    ell_r = np.sqrt(s_["r_dx"] ** 2 + rise_r * rise_r)
    sin_seg = dff / ell
    grad = np.zeros_like(f)
    grad[:-1] -= sin_seg
    grad[1:] += sin_seg
    grad[0] -= rise_f / ell_f
    grad[-1] -= rise_r / ell_r
    loop = np.sum(ell, axis=0) + ell_f + ell_r
    rate = np.sum(grad * fd, axis=0)
    t = _softplus(s_["t0"] + s_["k_t"] * (loop - s_["l_st"]) + s_["c_t"] * rate, s_["eps_t"])
    qf = -n * t * grad
    net = fs - qf
    az = (np.sum(net, axis=0) - s_["ms"] * s_["g"]) / s_["ms"]
    ath = np.sum(x * net, axis=0) / s_["inertia"]
    aw = (-fs + fc + qf - n * s_["mu"] * s_["g"]) / (n * s_["mu"])
    return az, ath, aw, t, fc, delta, hdot


def _span(c: TrackedConstants, z, vz, th, vth, w, vw, su, sv, t):
    s_ = c.scalars
    k = int(s_["k_span"])
    xs = s_["x_s"]
    ch = 0.5 * (z - s_["z_st"] + xs * (th - s_["th_st"]) + w[k] - s_["w_k_st"])
    chd = 0.5 * (vz + xs * vth + vw[k])
    jump = su - ch
    aspan = (-(4.0 * t / s_["l_s"]) * jump - s_["c_w"] * (sv - chd)) / s_["m_w"]
    return jump, aspan


def vector_field_np(c: TrackedConstants, y, q, qd):
    """dy/dt for y = (z, vz, th, vth, w (6, ...), vw (6, ...), su, sv, *unit states (6, ...));
    q, qd (6, ...)."""
    z, vz, th, vth, w, vw, su, sv, *hyd = y
    az, ath, aw, t, _, _, hdot = _loads_np(c, z, vz, th, vth, w, vw, su, q, qd, tuple(hyd))
    _, aspan = _span(c, z, vz, th, vth, w, vw, su, sv, t)
    return (vz, az, vth, ath, vw, aw, sv, aspan, *hdot)


def outputs_np(c: TrackedConstants, y, q, qd):
    """(gap D (6, ...), dynamic pad force F (6, ...), span jump W (...)) at one instant."""
    z, vz, th, vth, w, vw, su, sv, *hyd = y
    _, _, _, t, fc, delta, _ = _loads_np(c, z, vz, th, vth, w, vw, su, q, qd, tuple(hyd))
    jump, _ = _span(c, z, vz, th, vth, w, vw, su, sv, t)
    wl = c.wheel_load.reshape((-1,) + (1,) * (np.ndim(w) - 1))
    return _softplus(-delta, c.scalars["eps_d"]), fc / c.scalars["n"] - wl, jump


def static_state(c: TrackedConstants, static):
    """Flat state (n_state,) at the level-ground rest of ``static`` (InplaneStatic): hull and
    wheels at rest, span at its static position, the unit states at rest (unit_state)."""
    nw = c.x.size
    parts = [[float(static.z), 0.0, float(static.theta), 0.0], np.asarray(static.w, float),
             np.zeros(nw), [0.0, 0.0]]
    if c.stateful:
        h = static.unit_state
        parts += [np.asarray(v, float) for v in (h.dvol, h.flow, h.temp) if v is not None]
    y = np.concatenate(parts)
    assert y.size == c.n_state, (y.size, c.n_state)
    return y


def state_scale(c: TrackedConstants):
    """Typical excursions of every state variable (n_state,) (for random test states):
    hull and wheels as on the class-E road; dV 2e-6 m^3 (beta/V_c x dV = 2.7 MPa, so some
    states reach the cavitation floor), Q 1e-3 m^3/s (laminar and turbulent tube flow),
    T 10 K."""
    nw = c.x.size
    parts = [[0.02, 0.3, 0.01, 0.1], [0.03] * nw, [0.5] * nw, [0.01, 0.2]]
    if c.flags[0]:
        parts += [[2e-6] * nw, [1e-3] * nw]
    if c.flags[2]:
        parts += [[10.0] * nw]
    return np.concatenate(parts)


def metric_from_sums(c: TrackedConstants, sum_d, sum_f, sum_w, count):
    """J from the sums of squares over ``count`` samples: sum_d, sum_f (6, B), sum_w (B,)."""
    wl = c.wheel_load.reshape(-1, 1)
    d_rms = np.sqrt(sum_d / count)
    f_rms = np.sqrt(sum_f / count)
    return (np.mean(d_rms, axis=0) / D_REF + np.mean(f_rms / (wl / 3.0), axis=0)
            + np.sqrt(sum_w / count) / W_REF)


def unpack_state(y, nw=6):
    """(S, ...) -> the state tuple (wheel parts and unit states (nw, ...))."""
    hyd = tuple(y[6 + nw * j:6 + nw * (j + 1)] for j in range(2, (y.shape[0] - 6) // nw))
    return (y[0], y[1], y[2], y[3], y[4:4 + nw], y[4 + nw:4 + 2 * nw], y[4 + 2 * nw],
            y[5 + 2 * nw], *hyd)


def pack_state(t):
    """The state tuple of :func:`unpack_state` -> the flat state (S, ...)."""
    z, vz, th, vth, w, vw, su, sv, *hyd = t
    return np.concatenate([np.stack([z, vz, th, vth]), w, vw, np.stack([su, sv]), *hyd])


def _sample_steps(n, save_every, k0):
    """Steps whose state is a metric sample: multiples of save_every, >= k0 (steps)."""
    return [k for k in range(0, n + 1, save_every) if k >= k0]


# ----------------------------------------------------------------------------- solve_ivp


def metric_solve_ivp(q, qdot, y0, dt, save_every, k0, c: TrackedConstants, method="RK45",
                     rtol=1e-6, atol=1e-6):
    """solve_ivp per seed (adaptive; solution at the sample times), road by np.interp."""
    from scipy.integrate import solve_ivp

    b, m, nw = q.shape
    n = (m - 1) // 2
    t_half = 0.5 * dt * np.arange(m)
    ks = np.asarray(_sample_steps(n, save_every, k0))
    t_eval = dt * ks
    out = np.empty(b)
    y_final = np.empty((c.n_state, b))
    for i in range(b):
        qi, qdi = np.asarray(q[i], float), np.asarray(qdot[i], float)

        def rhs(t, y, qi=qi, qdi=qdi):
            qt = np.array([np.interp(t, t_half, qi[:, j]) for j in range(nw)])
            qdt = np.array([np.interp(t, t_half, qdi[:, j]) for j in range(nw)])
            return pack_state(vector_field_np(c, unpack_state(y), qt, qdt))

        sol = solve_ivp(rhs, (0.0, n * dt), np.asarray(y0[i], float), method=method,
                        rtol=rtol, atol=atol, t_eval=t_eval)
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed on seed {i}: {sol.message}")
        ys = sol.y  # (n_state, S)
        gap, fdyn, jump = outputs_np(c, unpack_state(ys), qi[2 * ks].T, qdi[2 * ks].T)
        out[i] = metric_from_sums(c, np.sum(gap**2, axis=1)[:, None],
                                  np.sum(fdyn**2, axis=1)[:, None], np.sum(jump**2)[None],
                                  ks.size)[0]
        if ks[-1] == n:
            y_final[:, i] = ys[:, -1]
        else:
            y_final[:, i] = np.nan
    return out, y_final


# ----------------------------------------------------------------------------- numpy RK4


def time_major(x):
    """(B, 2N+1, 6) -> contiguous (2N+1, 6, B), the layout the numpy loop reads."""
    return np.ascontiguousarray(np.transpose(np.asarray(x, dtype=float), (1, 2, 0)))


def metric_numpy_rk4(qt, qdt, y0, dt, save_every, k0, c: TrackedConstants):
    """RK4 vectorised over seeds: (B,) / (6, B) arrays, time loop in Python.

    qt, qdt: road inputs time-major (2N+1, 6, B) (:func:`time_major`); y0 (S, B).
    """
    n = (qt.shape[0] - 1) // 2
    y = unpack_state(np.array(y0, dtype=float))
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0
    b = qt.shape[2]
    sum_d, sum_f, sum_w = np.zeros((6, b)), np.zeros((6, b)), np.zeros(b)
    count = 0

    def axpy(a, k, yy):
        return tuple(yi + a * ki for yi, ki in zip(yy, k, strict=True))

    def sample(yy, j):
        nonlocal sum_d, sum_f, sum_w, count
        gap, fdyn, jump = outputs_np(c, yy, qt[j], qdt[j])
        sum_d += gap * gap
        sum_f += fdyn * fdyn
        sum_w += jump * jump
        count += 1

    if k0 == 0:
        sample(y, 0)
    for k in range(n):
        j = 2 * k
        k1 = vector_field_np(c, y, qt[j], qdt[j])
        k2 = vector_field_np(c, axpy(h2, k1, y), qt[j + 1], qdt[j + 1])
        k3 = vector_field_np(c, axpy(h2, k2, y), qt[j + 1], qdt[j + 1])
        k4 = vector_field_np(c, axpy(h, k3, y), qt[j + 2], qdt[j + 2])
        y = tuple(yi + h6 * (a + 2.0 * bb + 2.0 * cc + d)
                  for yi, a, bb, cc, d in zip(y, k1, k2, k3, k4, strict=True))
        if (k + 1) % save_every == 0 and k + 1 >= k0:
            sample(y, j + 2)
    return metric_from_sums(c, sum_d, sum_f, sum_w, count), pack_state(y)


# ----------------------------------------------------------------------------- numba RK4

_NUMBA = {}


def numba_kernels(flags=(False, False, False)):
    """Compile (lazily, once per process and unit mode) the numba right-hand side and RK4
    kernel. flags: ``TrackedConstants.flags`` (oil_column, cavitation, thermal gas), frozen
    into the kernel as compile-time constants (the branches of the other modes vanish)."""
    flags = tuple(bool(v) for v in flags)
    if flags in _NUMBA:
        return _NUMBA[flags]
    import numba

    OIL, CAV, THERM = flags
    STATEFUL = OIL or THERM

    ix = IDX
    opts = dict(error_model="numpy", cache=False)

    @numba.njit(inline="always", **opts)
    def softplus(x, eps):
        t = x / eps
        return eps * (max(t, 0.0) + math.log1p(math.exp(-abs(t))))

    @numba.njit(inline="always", **opts)
    def sigmoid(x, eps):
        return 0.5 * (1.0 + math.tanh(0.5 * x / eps))

    @numba.njit(inline="always", **opts)
    def safe_pow(x, p):
        return math.exp(p * math.log(x)) if x > 0.0 else 0.0

    # constant indices (numba needs compile-time ints: read from the dict once here)
    N, MS, INER, MU, G = ix["n"], ix["ms"], ix["inertia"], ix["mu"], ix["g"]
    SA0, ARMR, RS, PHI, AX, AY, LEN0, LIM = (ix["sin_a0"], ix["arm_r"], ix["rs"], ix["phi"],
                                             ix["ax"], ix["ay"], ix["len0"], ix["asin_lim"])
    AREA, P0, V0, NG, PATM = ix["area"], ix["p0"], ix["v0"], ix["n_gas"], ix["p_atm"]
    TA, TD, NU, REC, REW, LAMC, TURBC = (ix["tube_a"], ix["tube_d"], ix["nu"], ix["re_crit"],
                                         ix["re_w"], ix["lam_c"], ix["turb_c"])
    FP, FR, MU1, MU2, VTR1, VTR2, VEPS = (ix["f_piston"], ix["f_rod"], ix["mu1"], ix["mu2"],
                                          ix["vtr1"], ix["vtr2"], ix["v_eps"])
    SMAX, KST, CST, WST = ix["s_max"], ix["k_stop"], ix["c_stop"], ix["w_stop"]
    KP, CP, EPSC, EPSD = ix["kp"], ix["cp"], ix["eps_c"], ix["eps_d"]
    T0, KT, CT, EPST, FDX, FDY, RDX, RDY = (ix["t0"], ix["k_t"], ix["c_t"], ix["eps_t"],
                                            ix["f_dx"], ix["f_dy"], ix["r_dx"], ix["r_dy"])
    LST, LS, MW, CW, XS, KSP, ZST, THST, WKST = (ix["l_st"], ix["l_s"], ix["m_w"], ix["c_w"],
                                                 ix["x_s"], ix["k_span"], ix["z_st"],
                                                 ix["th_st"], ix["w_k_st"])
    BETA, VC, DVREF, PCAV, WCAV, INERT = (ix["beta"], ix["v_c"], ix["dv_ref"], ix["p_cav"],
                                          ix["w_cav"], ix["inert"])
    TAU, GAM, TW, TCH = ix["tau"], ix["gamma"], ix["t_w"], ix["t_charge"]

    @numba.njit(**opts)
    def rhs(c, x, y, q, qd, dy, f, fd, fs, fc, grad):
        """dy = f(y, q, qd); fills the per-wheel scratch f, fd, fs, fc, grad; returns T."""
        nw = x.shape[0]
        n = c[N]
        z, vz, th, vth = y[0], y[1], y[2], y[3]
        ho = 6 + 2 * nw  # unit states: dV, Q (oil column), then T (thermal gas)
        ht = ho + 2 * nw if OIL else ho
        for i in range(nw):
            w = y[4 + i]
            vw = y[4 + nw + i]
            fi = w - z - x[i] * th
            fdi = vw - vz - x[i] * vth
            f[i] = fi
            fd[i] = fdi
            xa = c[SA0] + fi / c[ARMR]
            dxa = 1.0
            if xa > c[LIM]:
                xa, dxa = c[LIM], 0.0
            elif xa < -c[LIM]:
                xa, dxa = -c[LIM], 0.0
            a = math.asin(xa) + c[PHI]
            px = c[RS] * math.cos(a)
            py = c[RS] * math.sin(a)
            ddx = px - c[AX]
            ddy = py - c[AY]
            length = math.sqrt(ddx * ddx + ddy * ddy)
            s = c[LEN0] - length
            ratio = -((-ddx * py + ddy * px) / length) * dxa / (c[ARMR] * math.sqrt(1.0 - xa * xa))
            sd = ratio * fdi
            area = c[AREA]
            dvol = 0.0
            temp = 0.0
            if OIL:
                dvol = y[ho + i]
                qf = y[ho + nw + i]
                xg = area * s - (dvol - c[DVREF])
            else:
                qf = area * sd
                xg = area * s
            vg = c[V0] - xg
            if THERM:
                temp = y[ht + i]
                pg = c[P0] * (c[V0] / vg) * (temp / c[TCH])
            else:
                pg = c[P0] * safe_pow(c[V0] / vg, c[NG])
            v = qf / c[TA]
            re = abs(v) * c[TD] / c[NU]
            bl = sigmoid(re - c[REC], c[REW])
            dp = (1.0 - bl) * c[LAMC] * v + bl * c[TURBC] * v * safe_pow(abs(v), 0.75)
            veps = c[VEPS]
            av = math.sqrt(sd * sd + veps * veps) - veps
            smin1 = av - softplus(av - c[VTR1], veps)
            smin2 = av - softplus(av - c[VTR2], veps)
            mag = ((1.0 - c[MU1] * smin1 / c[VTR1]) * c[FP]
                   + (1.0 - c[MU2] * smin2 / c[VTR2]) * c[FR])
            fric = math.tanh(sd / veps) * mag
            ws = c[WST]
            stop_end = (c[KST] * (softplus(-s, ws) - softplus(s - c[SMAX], ws))
                        - c[CST] * sd * (sigmoid(s - c[SMAX], ws) + sigmoid(-s, ws)))
            if STATEFUL or CAV:
                if OIL:
                    plin = c[PATM] + c[BETA] * dvol / c[VC]
                else:
                    plin = pg + dp
                pc = c[PCAV] + softplus(plin - c[PCAV], c[WCAV]) if CAV else plin
                fh = (pc - c[PATM]) * area
            else:  # the paper's stateless unit
                pc = 0.0
                fh = (pg - c[PATM]) * area + dp * area
            fs[i] = n * ratio * (fh + fric - stop_end)
            if OIL:
                dy[ho + i] = area * sd - qf
                dy[ho + nw + i] = (pc - pg - dp) / c[INERT]
            if THERM:
                heat = (c[TW] - temp) / c[TAU]
                dy[ht + i] = heat - (c[GAM] - 1.0) * temp * (-qf) / vg
            kp = c[KP]
            fc[i] = n * softplus(kp * (q[i] - w) + c[CP] * (qd[i] - vw), kp * c[EPSC])
            grad[i] = 0.0
        loop = 0.0
        for i in range(nw - 1):
            dxs = x[i] - x[i + 1]
            dff = f[i + 1] - f[i]
            ell = math.sqrt(dxs * dxs + dff * dff)
            loop += ell
            sn = dff / ell
            grad[i] -= sn
            grad[i + 1] += sn
        rise_f = c[FDY] - f[0]
        rise_r = c[RDY] - f[nw - 1]
        ell_f = math.sqrt(c[FDX] * c[FDX] + rise_f * rise_f)
        ell_r = math.sqrt(c[RDX] * c[RDX] + rise_r * rise_r)
        grad[0] -= rise_f / ell_f
        grad[nw - 1] -= rise_r / ell_r
        loop += ell_f + ell_r
        lrate = 0.0
        for i in range(nw):
            lrate += grad[i] * fd[i]
        t = softplus(c[T0] + c[KT] * (loop - c[LST]) + c[CT] * lrate, c[EPST])
        fsum = 0.0
        msum = 0.0
        for i in range(nw):
            qf = -n * t * grad[i]
            net = fs[i] - qf
            fsum += net
            msum += x[i] * net
            dy[4 + i] = y[4 + nw + i]
            dy[4 + nw + i] = (-fs[i] + fc[i] + qf - n * c[MU] * c[G]) / (n * c[MU])
        dy[0] = vz
        dy[1] = (fsum - c[MS] * c[G]) / c[MS]
        dy[2] = vth
        dy[3] = msum / c[INER]
        k = int(c[KSP])
        xs = c[XS]
        ch = 0.5 * (z - c[ZST] + xs * (th - c[THST]) + y[4 + k] - c[WKST])
        chd = 0.5 * (vz + xs * vth + y[4 + nw + k])
        jump = y[4 + 2 * nw] - ch
        dy[4 + 2 * nw] = y[5 + 2 * nw]
        dy[5 + 2 * nw] = (-(4.0 * t / c[LS]) * jump - c[CW] * (y[5 + 2 * nw] - chd)) / c[MW]
        return jump

    @numba.njit(parallel=True, **opts)
    def kernel(q, qdot, y0, dt, save_every, k0, c, x, wl, out, y_out):
        b_total, m, nw = q.shape
        ns = y0.shape[1]
        n = (m - 1) // 2
        h2 = 0.5 * dt
        h6 = dt / 6.0
        for b in numba.prange(b_total):
            y = y0[b].copy()
            yt = np.empty(ns)
            k1 = np.empty(ns)
            k2 = np.empty(ns)
            k3 = np.empty(ns)
            k4 = np.empty(ns)
            f = np.empty(nw)
            fd = np.empty(nw)
            fs = np.empty(nw)
            fc = np.empty(nw)
            grad = np.empty(nw)
            sum_d = np.zeros(nw)
            sum_f = np.zeros(nw)
            sum_w = 0.0
            count = 0
            for k in range(-1, n):
                if k >= 0:
                    j = 2 * k
                    rhs(c, x, y, q[b, j], qdot[b, j], k1, f, fd, fs, fc, grad)
                    for i in range(ns):
                        yt[i] = y[i] + h2 * k1[i]
                    rhs(c, x, yt, q[b, j + 1], qdot[b, j + 1], k2, f, fd, fs, fc, grad)
                    for i in range(ns):
                        yt[i] = y[i] + h2 * k2[i]
                    rhs(c, x, yt, q[b, j + 1], qdot[b, j + 1], k3, f, fd, fs, fc, grad)
                    for i in range(ns):
                        yt[i] = y[i] + dt * k3[i]
                    rhs(c, x, yt, q[b, j + 2], qdot[b, j + 2], k4, f, fd, fs, fc, grad)
                    for i in range(ns):
                        y[i] = y[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                step = k + 1
                if step % save_every == 0 and step >= k0:
                    j2 = 2 * step
                    jump = rhs(c, x, y, q[b, j2], qdot[b, j2], k1, f, fd, fs, fc, grad)
                    for i in range(nw):
                        gap = softplus(y[4 + i] - q[b, j2, i], c[EPSD])
                        fdyn = fc[i] / c[N] - wl[i]
                        sum_d[i] += gap * gap
                        sum_f[i] += fdyn * fdyn
                    sum_w += jump * jump
                    count += 1
            jm = 0.0
            for i in range(nw):
                jm += math.sqrt(sum_d[i] / count) / (0.058 / 3.0)
                jm += math.sqrt(sum_f[i] / count) / (wl[i] / 3.0)
            out[b] = jm / nw + math.sqrt(sum_w / count) / (0.05 / 3.0)
            for i in range(ns):
                y_out[i, b] = y[i]

    _NUMBA[flags] = (rhs, kernel)
    return _NUMBA[flags]


def numba_rhs(c: TrackedConstants, y, q, qd):
    """The numba right-hand side for one state (n_state,) (for the vector-field test)."""
    rhs = numba_kernels(c.flags)[0]
    nw = c.x.size
    dy = np.empty(c.n_state)
    scratch = [np.empty(nw) for _ in range(5)]
    rhs(c.flat, c.x, np.asarray(y, float), np.asarray(q, float), np.asarray(qd, float), dy,
        *scratch)
    return dy


def metric_numba_rk4(q, qdot, y0, dt, save_every, k0, c: TrackedConstants):
    """numba parallel RK4: prange over seeds (seed-major inputs (B, 2N+1, 6), y0 (B, S))."""
    kernel = numba_kernels(c.flags)[1]
    q = np.ascontiguousarray(q, dtype=np.float64)
    qdot = np.ascontiguousarray(qdot, dtype=np.float64)
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    out = np.empty(q.shape[0])
    y_out = np.empty((c.n_state, q.shape[0]))
    kernel(q, qdot, y0, float(dt), int(save_every), int(k0), c.flat, c.x, c.wheel_load, out,
           y_out)
    return out, y_out
