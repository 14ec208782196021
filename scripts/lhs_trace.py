"""Trace the LHS damped half-car 'model fails' (docs/half_car_rig.md, issue 13 item 8).

Usage: python scripts/lhs_trace.py [--data DIR] [--out docs] [--pool all|friction]
       [--files a.lvm ...]

Writes docs/figures/half_car/lhs_trace.json and lhs_trace.png (measured vs model LH / RH
sprung stations: base model, the breakaway-friction fit, the lagged-damper fit, the final
loop model). Skips
cleanly (exit 0, a message) when the data folder is absent. The hypothesis traced: a
breakaway (stick-slip) friction at the LH damper holds the LH sprung station for ~100 ms
after release while the RH station moves 12 mm. Steps, per file (the roll rig of
scripts/half_car_drop_report.py: ``HalfCarDropRig(fit_roll_inertia=True, added_mass_kg)``,
the '100' of the mass file read as 100 g as that report decides):

1. the hold (the report's definition: the longest spell 0.05-0.8 s after release with
   the LH sprung station slower than 20 mm/s, Savitzky-Golay 50 ms) and raw-channel
   checks inside it (repeated / flat / saturated samples: an acquisition artefact, not
   physics; the noise onset of drop.drop_data).
2. force balance (``force_balance``): from the measured 5 kHz motions (20 ms boxcar, which
   nulls the 50 Hz ripple of the channels, then Savitzky-Golay order 3 over 21 ms for
   rates and accelerations), the strut forces on the body from its bounce and roll
   equations (drop.py module doc: m_b z'' = F_L + F_R, I phi'' = a (F_L - F_R)), and the
   tyre-side check F_j = -k_t u_j - m_u u_j''; the force beyond the strut's spring and
   viscous damper, F_j + k_s s_j + c_j s_j', during the hold and elsewhere; its part odd
   in the stroke rate (a friction) by the regression F_x = F0 + dk s - F_c tanh(s'/5 mm/s)
   - dc s' over the moving record. Two parameter sets: the loop's base fit, and the rig as
   the other files measure it (c 190 N s/m, k_s 0.94, k_t 1.27, gain 0.56 x README,
   i_roll 100.8 kg m^2, zeros = final readings).
3. forward: the base fit plus a breakaway force F_s at the LH strut (breakaway_friction,
   v_break 30 mm/s, RH off) on a grid: does any F_s make the model hold the LH station,
   and what does it cost?
4. profile: f_break_LH held on a grid, the rest refitted (train set): the train and
   validation NRMSE against F_s (the data's answer to "how much breakaway?").
5. the loop (drop.close_drop_loop) with breakaway_friction in the pool (``--pool all``: every
   drop effect; ``friction``: seal_friction and breakaway_friction), and the
   breakaway-friction model fitted outright (from the base optimum + F_s 150 N and from the
   default start): hold-out NRMSE, the model's hold, F_s +/- stderr.
6. what else: a bump stop (the stroke in the hold against equilibrium), an acquisition
   artefact (step 1), and a lagged (compliant, Maxwell) damper: model-free
   (``lag_regression``: the strut force beyond its spring against a first-order lag of
   the viscous force) and fitted (``LaggedDamperRig``, a diagnostic rig of this script,
   not a library effect).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import NamedTuple

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", str(Path(tempfile.gettempdir()) / "trackjax_jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.signal import lfilter, savgol_filter  # noqa: E402

from trackjax import json_ready, write_json  # noqa: E402
from trackjax.identify import drop as D  # noqa: E402
from trackjax.identify.data import load_half_car_drop  # noqa: E402
from trackjax.identify.fit import fit_least_squares  # noqa: E402
from trackjax.identify.loop import split_three  # noqa: E402
from trackjax.identify.params import ParamSpec  # noqa: E402
from trackjax.stepsize import StepSizeWarning, linear_eigenvalues, max_stable_dt  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FILES = ("lhs_damped1000_test18_1.lvm", "lhs_damped1000_mass100_test25_1.lvm")
ADDED_MASS = {"lhs_damped1000_mass100_test25_1.lvm": 0.1}  # '100' = 100 g (the report)
PLAUSIBLE = {"c": 190.0, "k_s_scale": 0.94, "k_t_scale": 1.27, "gain_unsprung": 0.56,
             "i_roll": 100.8}  # the rig as the other files measure it (docs/half_car_rig.md)
F_GRID = (0.0, 50.0, 150.0, 400.0, 1000.0)  # forward breakaway forces at LH [N]
PROFILE = (50.0, 150.0, 400.0)  # profile fits, f_break_LH held [N]
V_BREAK = 0.03  # [m/s] of the forward runs and the profile
FINE_DT = 1e-3  # grid of the hold detector for measured and model signals [s]


def savgol(x, window):
    return savgol_filter(x, window, 3)


class LaggedState(NamedTuple):
    """HalfCarState plus the two damper forces fd_l, fd_r [N] (push-apart positive)."""

    z: jax.Array
    phi: jax.Array
    u_l: jax.Array
    u_r: jax.Array
    vz: jax.Array
    vphi: jax.Array
    vu_l: jax.Array
    vu_r: jax.Array
    fd_l: jax.Array
    fd_r: jax.Array


@dataclasses.dataclass(frozen=True)
class LaggedDamperRig(D.HalfCarDropRig):
    """Diagnostic of step 6 (not a library effect): each damper in series with a spring
    (a Maxwell element; Tschoegl, *The Phenomenological Theory of Linear Viscoelastic
    Behavior*, Springer 1989, ch. 3), its force a first-order lag of the viscous force::

        tau_j F_d,j' = -c_j s_j' - F_d,j,   strut force -k_s s_j + F_d,j (+ effects)

    series stiffness k_m = c_j / tau_j; tau -> 0 is the base model. tau_j logit 2..300 ms
    (the lag's eigenvalue -1/tau stays inside RK4's region at dt_sim = 2 ms). F_d = 0 at
    rest before release."""

    def param_spec(self, data):
        s = super().param_spec(data)
        for side in ("LH", "RH"):
            s[f"tau_{side}"] = ParamSpec(0.02, "logit", 0.002, 0.3, unit="s",
                                         doc=f"damper lag {side}", effect="damper_lag")
        return s

    def physical(self, theta):
        return super().physical(theta) | {k: theta[k] for k in ("tau_LH", "tau_RH")}

    def initial_state(self, params, inputs):
        y = params["y0"]
        return LaggedState(*y, 0.0 * y.z, 0.0 * y.z)

    def vector_field(self, t, y, args):
        p, _ = args
        a = p["arm"]
        q = p | {"c_LH": 0.0 * p["c_LH"], "c_RH": 0.0 * p["c_RH"]}  # the lag carries c
        ds_l, ds_r = y.vz + a * y.vphi - y.vu_l, y.vz - a * y.vphi - y.vu_r
        f_l = self._strut(q, "LH", y.z + a * y.phi - y.u_l, ds_l) + y.fd_l
        f_r = self._strut(q, "RH", y.z - a * y.phi - y.u_r, ds_r) + y.fd_r
        ct = p["c_t"] if "tire_damping" in self.effects else 0.0
        return LaggedState(
            y.vz, y.vphi, y.vu_l, y.vu_r, (f_l + f_r) / p["m_body"],
            a * (f_l - f_r) / p["i_roll"], (-f_l - p["k_t"] * y.u_l - ct * y.vu_l) / p["m_u"],
            (-f_r - p["k_t"] * y.u_r - ct * y.vu_r) / p["m_u"],
            (-p["c_LH"] * ds_l - y.fd_l) / p["tau_LH"], (-p["c_RH"] * ds_r - y.fd_r) / p["tau_RH"])


def find_hold(t, lh, rh, t_release, win_s=0.05):
    """The report's hold: the longest spell 0.05-0.8 s after release with |d lh/dt| < 20
    mm/s (Savitzky-Golay order 3 over win_s); dict (after_release_s, duration_s,
    lh_range_m, rh_range_m, i0, i1) or None."""
    dt = float(np.median(np.diff(t)))
    w = int(round(win_s / dt)) | 1
    lhs, rhs = savgol(lh, w), savgol(rh, w)
    win = (t > t_release + 0.05) & (t < t_release + 0.8)
    idx = np.flatnonzero((np.abs(np.gradient(lhs, t)) < 0.02) & win)
    if not idx.size:
        return None
    run = max(np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1), key=len)
    a, b = int(run[0]), int(run[-1]) + 1
    return {"after_release_s": float(t[a] - t_release), "duration_s": float(t[b - 1] - t[a]),
            "lh_range_m": float(np.ptp(lhs[a:b])), "rh_range_m": float(np.ptp(rhs[a:b])),
            "t0": float(t[a]), "t1": float(t[b - 1])}


def raw_checks(rec, data, hold):
    """Acquisition checks of every channel inside the hold (5 kHz raw samples): unique
    values, zero differences, longest run of equal samples, distance to the channel's
    extremes (saturation), RMS second difference against the 100 ms before the hold; up
    to the noise onset where it falls inside the hold (the quantised raw samples after it
    repeat values by design)."""
    t = np.asarray(rec.time_s)
    end = hold["t1"] if data.onset_s is None else min(hold["t1"], data.onset_s - 2e-3)
    i = (t >= hold["t0"]) & (t <= end)
    j = (t >= hold["t0"] - 0.1) & (t < hold["t0"])
    out = {"onset_s": data.onset_s, "checked_until_s": float(end), "hold_before_onset": bool(
        data.onset_s is None or hold["t1"] < data.onset_s)}
    for c in D.CHANNELS:
        x = np.asarray(rec.channels[c])
        xi, dx = x[i], np.diff(x[i])
        eq = np.concatenate([[0], np.flatnonzero(dx != 0) + 1, [xi.size]])
        out[c] = {"n": int(xi.size), "unique": int(np.unique(xi).size),
                  "zero_diff_fraction": float(np.mean(dx == 0)),
                  "longest_equal_run": int(np.max(np.diff(eq))),
                  "margin_to_extremes_m": float(min(xi.min() - x.min(), x.max() - xi.max())),
                  "rms_d2_m": float(np.sqrt(np.mean(np.diff(xi, 2) ** 2))),
                  "rms_d2_before_m": float(np.sqrt(np.mean(np.diff(x[j], 2) ** 2)))}
    return out


def hold_changes(rec, hold):
    """Change of each channel over the hold [m] (smoothed as force_balance): a stuck strut
    (stroke constant) needs unsprung change / gain = sprung change."""
    t = np.asarray(rec.time_s)
    X = np.stack([np.asarray(rec.channels[c]) for c in D.CHANNELS])
    P = _smooth(X, float(np.median(np.diff(t))))[0]
    i0, i1 = np.searchsorted(t, [hold["t0"], hold["t1"]])
    return {c: float(P[k, i1] - P[k, i0]) for k, c in enumerate(D.CHANNELS)}


def seal_stability(forces=(20.0, 60.0, 90.0, 150.0, 300.0)):
    """Largest stable RK4 step of the rig with seal_friction at rest (trackjax.stepsize),
    static force F_c at LH (README inertia, c 150 / 220 N s/m): the effect's tanh width
    2 mm/s makes a slope F_c/2 mm/s that the 2 ms step no longer resolves above ~100 N."""
    rig = D.HalfCarDropRig(effects=("seal_friction",), fit_roll_inertia=True)
    out = []
    for fc in forces:
        th = {"c_LH": 150.0, "c_RH": 220.0, "i_roll": D.RIG["i_roll"], "f_coulomb_LH": fc,
              "f_coulomb_RH": 1e-9, "df_stribeck_LH": 1e-9, "df_stribeck_RH": 1e-9}
        p = rig.physical({k: jax.numpy.asarray(v) for k, v in th.items()})
        p["y0"] = D.HalfCarState(*[jax.numpy.zeros(())] * 8)
        lam = linear_eigenvalues(rig, p, jax.numpy.zeros(3), states={"rest": p["y0"]})["rest"]
        out.append({"f_static_LH_N": fc, "fastest_1_s": float(np.min(lam.real)),
                    "max_stable_dt_s": float(max_stable_dt(lam))})
    return out


def _smooth(X, dt):
    k = int(round(0.02 / dt))  # 20 ms boxcar: zeros at 50 Hz and its harmonics
    Y = np.stack([np.convolve(x, np.ones(k) / k, mode="same") for x in X])
    w = int(round(0.021 / dt)) | 1
    return [savgol_filter(Y, w, 3, deriv=n, delta=dt, axis=1) for n in (0, 1, 2)]


def force_balance(rec, data, pars, hold, added_mass_kg):
    """The LH / RH strut forces on the body from the measured motions (module doc, step 2)
    and the force beyond spring + viscous damper. pars: c_LH, c_RH, k_s_scale, k_t_scale,
    gain_unsprung, i_roll, off_* (zeros) [SI]. Returns per side: the mean / max needed
    force in the hold, its mean at |s'| < 20 mm/s outside the hold, the stroke and
    stroke-rate ranges in the hold, the tyre-side mean force in the hold, the momentum
    mean force (velocity change over the hold) and the friction regression."""
    t = np.asarray(rec.time_s)
    dt = float(np.median(np.diff(t)))
    off = np.array([pars[k] for k in ("off_sprung_LH", "off_sprung_RH", "off_unsprung_LH",
                                      "off_unsprung_RH")])
    X = np.stack([np.asarray(rec.channels[c]) for c in D.CHANNELS]) - off[:, None]
    P, V, A = _smooth(X, dt)
    a, g = D.RIG["arm"], pars["gain_unsprung"]
    m_b, inertia = D.RIG["m_body"] + added_mass_kg, pars["i_roll"]
    ks, kt = D.RIG["k_s"] * pars["k_s_scale"], D.RIG["k_t"] * pars["k_t_scale"]
    zdd, phdd = 0.5 * (A[0] + A[1]), (A[0] - A[1]) / (2 * a)
    zd, phd = 0.5 * (V[0] + V[1]), (V[0] - V[1]) / (2 * a)
    body = {"LH": 0.5 * (m_b * zdd + inertia * phdd / a),
            "RH": 0.5 * (m_b * zdd - inertia * phdd / a)}
    ih = (t >= hold["t0"]) & (t <= hold["t1"])
    i0, i1 = np.flatnonzero(ih)[[0, -1]]
    T = t[i1] - t[i0]
    dz, dph = zd[i1] - zd[i0], phd[i1] - phd[i0]
    mom = {"LH": 0.5 * (m_b * dz + inertia * dph / a) / T,
           "RH": 0.5 * (m_b * dz - inertia * dph / a) / T}
    moving = (t > data.t_release0 + 0.03) & (t < data.t_settle)
    if data.onset_s is not None:
        moving &= np.abs(t - data.onset_s) > 0.03
    out = {}
    for j, side in enumerate(("LH", "RH")):
        s, ds = P[j] - P[2 + j] / g, V[j] - V[2 + j] / g
        extra = body[side] + ks * s + pars[f"c_{side}"] * ds
        tyre = -kt * P[2 + j] / g - D.RIG["m_unsprung"] * A[2 + j] / g
        slow = moving & ~ih & (np.abs(ds) < 0.02)
        m = moving
        M = np.stack([np.ones(m.sum()), s[m], -np.tanh(ds[m] / 5e-3), -ds[m]], 1)
        coef, *_ = np.linalg.lstsq(M, extra[m], rcond=None)
        e = extra[m] - M @ coef
        n_eff = m.sum() * dt / 0.02  # ~ one independent sample per 20 ms of smoothing
        cov = np.linalg.inv(M.T @ M) * e.var() * m.sum() / n_eff
        sd = np.sqrt(np.diag(cov))
        out[side] = {
            "hold_mean_N": float(extra[ih].mean()), "hold_max_N": float(extra[ih].max()),
            "hold_min_N": float(extra[ih].min()),
            "strut_force_body_hold_mean_N": float(body[side][ih].mean()),
            "strut_force_momentum_hold_N": float(mom[side]),
            "strut_force_tyre_hold_mean_N": float(tyre[ih].mean()),
            "spring_hold_mean_N": float(-ks * s[ih].mean()),
            "viscous_hold_mean_N": float(-pars[f"c_{side}"] * ds[ih].mean()),
            "stroke_change_hold_m": float(s[i1] - s[i0]),
            "stroke_rate_hold_m_s": [float(ds[ih].min()), float(ds[ih].max())],
            "slow_elsewhere_mean_N": float(extra[slow].mean()) if slow.any() else None,
            "slow_elsewhere_n": int(slow.sum()),
            "by_stroke_rate": _bins(extra, ds, t, ih, moving & (t > hold["t1"])),
            "regression": {"F0_N": float(coef[0]), "dk_N_m": float(coef[1]),
                           "F_c_N": float(coef[2]), "F_c_sd_N": float(sd[2]),
                           "dc_N_s_m": float(coef[3]), "rms_N": float(e.std())}}
    return out


RATE_BINS = (-0.04, -0.02, 0.0)  # compression rates of the hold [m/s]


def _bins(extra, ds, t, ih, post):
    """Mean force beyond spring + viscous per stroke-rate bin, in the hold and after it
    (a friction is a function of the stroke rate: it gives the same force in both)."""
    dt = float(np.median(np.diff(t)))
    out = []
    for lo, hi in zip(RATE_BINS[:-1], RATE_BINS[1:], strict=True):
        b = (ds >= lo) & (ds < hi)
        row = {"stroke_rate_m_s": [lo, hi]}
        for k, m in (("hold", b & ih), ("after_hold", b & post)):
            row[k + "_N"] = float(extra[m].mean()) if m.sum() * dt >= 0.01 else None
            row[k + "_s"] = float(m.sum() * dt)
        out.append(row)
    return out


LAGS = (0.0, 0.01, 0.02, 0.04, 0.08, 0.16)  # [s] of the lag regression


def lag_regression(rec, data, pars, added_mass_kg):
    """Model-free test of a lagged (compliant) damper: the strut force beyond its spring,
    F_j + k_s s_j (body equations as force_balance), regressed on F0 + c L_tau(-s_j') -
    F_c tanh(s_j'/5 mm/s), L_tau a first-order lag of time constant tau (L_0 = identity),
    over the moving record before the noise onset; RMS residual [N] and c per tau."""
    t = np.asarray(rec.time_s)
    dt = float(np.median(np.diff(t)))
    off = np.array([pars[k] for k in D.OFFSETS])
    X = np.stack([np.asarray(rec.channels[c]) for c in D.CHANNELS]) - off[:, None]
    P, V, A = _smooth(X, dt)
    a, g = D.RIG["arm"], pars["gain_unsprung"]
    m_b, inertia, ks = (D.RIG["m_body"] + added_mass_kg, pars["i_roll"],
                        D.RIG["k_s"] * pars["k_s_scale"])
    zdd, phdd = 0.5 * (A[0] + A[1]), (A[0] - A[1]) / (2 * a)
    body = {"LH": 0.5 * (m_b * zdd + inertia * phdd / a),
            "RH": 0.5 * (m_b * zdd - inertia * phdd / a)}
    end = data.t_settle if data.onset_s is None else min(data.t_settle, data.onset_s - 0.02)
    m = (t > data.t_release0 + 0.03) & (t < end)
    out = {"window_s": float(m.sum() * dt)}
    for j, side in enumerate(("LH", "RH")):
        s, ds = P[j] - P[2 + j] / g, V[j] - V[2 + j] / g
        y = body[side] + ks * s
        rows = []
        for tau in LAGS:
            x = -ds if tau == 0 else lfilter([dt / tau], [1.0, dt / tau - 1.0], -ds)
            M = np.stack([np.ones(m.sum()), x[m], -np.tanh(ds[m] / 5e-3)], 1)
            coef, *_ = np.linalg.lstsq(M, y[m], rcond=None)
            rows.append({"tau_s": tau, "c_N_s_m": float(coef[1]), "F_c_N": float(coef[2]),
                         "rms_N": float((y[m] - M @ coef).std())})
        out[side] = rows
    return out


def window_error(t, y, meas, hold):
    """RMS of measured - model of the sprung LH / RH in the measured hold window [m]."""
    i = (t >= hold["t0"]) & (t <= hold["t1"])
    return {s: float(np.sqrt(np.mean((meas[j, i] - y[j, i]) ** 2)))
            for j, s in enumerate(("LH", "RH"))}


def fine_data(rec, data):
    """DropData at FINE_DT over the fit window (the hold detector's grid), same release
    estimate and pre-release readings."""
    t = np.asarray(rec.time_s)
    k = int(round(FINE_DT / float(np.median(np.diff(t)))))
    X = np.stack([np.asarray(rec.channels[c]) for c in D.CHANNELS])
    i = np.flatnonzero((t >= float(data.t[0])) & (t <= float(data.t[-1])))[::k]
    return D.make_drop_data(t[i], X[:, i], np.asarray(data.pre), data.t_release0,
                            onset_s=data.onset_s, t_settle=data.t_settle, dt_sim=data.dt_sim,
                            source=data.source)


@functools.partial(jax.jit, static_argnums=0)
def _predict(rig, theta, data):
    return rig.predict(theta, data)


def model_hold(rig, theta, fine, hold=None):
    """(hold of the model's LH / RH sprung outputs on the fine grid, with the model's LH /
    RH travel inside the measured hold window ``hold`` when given; outputs (4, n))."""
    th = {k: jax.numpy.asarray(v, dtype=float) for k, v in theta.items()}
    y = np.asarray(_predict(rig, th, fine)).reshape(4, -1)
    t = np.asarray(fine.t)
    h = find_hold(t, y[0], y[1], float(theta["t_release"]))
    if h is not None and hold is not None:
        i = (t >= hold["t0"]) & (t <= hold["t1"])
        h["in_measured_window"] = {"lh_range_m": float(np.ptp(y[0, i])),
                                   "rh_range_m": float(np.ptp(y[1, i]))}
    return h, y


def nrmse_of(rig, theta, data, split):
    err = D.channel_errors(rig, theta, data, split)
    return {k: {c: float(v) for c, v in err[k].items()} for k in ("train", "validation",
                                                                   "holdout")}


def _inside(v, s):
    """A start value just inside a logit range (a fitted value may sit on its bound)."""
    if s.transform != "logit":
        return v
    e = 1e-6 * (s.upper - s.lower)
    return float(np.clip(v, s.lower + e, s.upper - e))


def profile_fit(rig, data, split, theta0, f_lh, max_iter):
    """f_break_LH held at f_lh [N], the rest of rig's parameters refitted on the train
    segments from theta0 (the base optimum + breakaway start values)."""
    spec = rig.param_spec(data)
    spec = {k: dataclasses.replace(s, value=_inside(float(theta0[k]), s)) if k in theta0
            else s for k, s in spec.items()}
    n = data.n
    rows = lambda idx: np.concatenate([np.asarray(idx) + c * n for c in range(4)])  # noqa: E731
    return fit_least_squares(functools.partial(_predict, rig), data,
                             np.asarray(data.meas).ravel(), spec, rows(split[0]),
                             holdout_idx=rows(split[1]),
                             weights=np.repeat(np.asarray(data.weights), n),
                             fixed={"f_break_LH": f_lh}, n_starts=1, max_iter=max_iter)


def _hold_text(h):
    if h is None:
        return "no hold"
    w = h.get("in_measured_window", {})
    return (f"longest LH spell < 20 mm/s {1e3 * h['duration_s']:.0f} ms at "
            f"{h['after_release_s']:.3f} s; in the measured hold LH moves "
            f"{1e3 * w.get('lh_range_m', np.nan):.2f} mm, RH "
            f"{1e3 * w.get('rh_range_m', np.nan):.1f} mm")


def run_file(path, pool, log):
    name = path.name
    rec = load_half_car_drop(path)
    data = D.drop_data(rec)
    mass = ADDED_MASS.get(name, 0.0)
    rig = D.HalfCarDropRig(fit_roll_inertia=True, added_mass_kg=mass)
    split = split_three(data.n, 10, "interleaved")
    t = np.asarray(rec.time_s)
    lh, rh = (np.asarray(rec.channels[c]) for c in ("sprung_LH", "sprung_RH"))
    hold = find_hold(t, lh, rh, data.t_release0)
    out = {"file": name, "added_mass_kg": mass, "t_release0": data.t_release0,
           "hold_measured": hold, "raw_checks": raw_checks(rec, data, hold),
           "hold_channel_change_m": hold_changes(rec, hold)}
    log(f"{name}: hold {hold['after_release_s']:.3f} s after release, "
        f"{1e3 * hold['duration_s']:.0f} ms, LH {1e3 * hold['lh_range_m']:.2f} mm, RH "
        f"{1e3 * hold['rh_range_m']:.1f} mm")
    t0 = time.time()
    base, err0 = D.fit_drop(rig, data, split, n_starts=2)
    log(f"  base fit {time.time() - t0:.0f} s: hold-out {err0['holdout']['combined']:.3f}")
    fine = fine_data(rec, data)
    hb, yb = model_hold(rig, base.theta, fine, hold)
    out["base"] = {"theta": base.theta, "nrmse": nrmse_of(rig, base.theta, data, split),
                   "hold": hb, "hold_window_rms_m": window_error(np.asarray(fine.t), yb,
                                                                 np.asarray(fine.meas), hold)}
    plaus = {"c_LH": PLAUSIBLE["c"], "c_RH": PLAUSIBLE["c"]} | {
        k: v for k, v in PLAUSIBLE.items() if k != "c"} | {
        k: float(v) for k, v in zip(D.OFFSETS, np.asarray(data.final), strict=True)}
    out["force_balance"] = {"base_fit": force_balance(rec, data, base.theta, hold, mass),
                            "rig_as_measured": force_balance(rec, data, plaus, hold, mass)}
    fb = out["force_balance"]
    for k, v in fb.items():
        lh, reg = v["LH"], v["LH"]["regression"]
        log(f"  force balance ({k}): LH needs {lh['hold_mean_N']:.0f} N mean (max "
            f"{lh['hold_max_N']:.0f}) in the hold, {lh['slow_elsewhere_mean_N']:.0f} N at "
            f"|s'| < 20 mm/s elsewhere; friction regression F_c {reg['F_c_N']:.0f} +/- "
            f"{reg['F_c_sd_N']:.0f} N")
    # 3. forward runs
    rb = rig.with_effect("breakaway_friction")
    fwd = []
    for fs in F_GRID:
        th = dict(base.theta) | {"f_break_LH": max(fs, 1e-9), "f_break_RH": 1e-9,
                                 "v_break": V_BREAK}
        h, _ = model_hold(rb, th, fine, hold)
        fwd.append({"f_break_LH_N": fs, "hold": h, "nrmse": nrmse_of(rb, th, data, split)})
        log(f"  forward F_s {fs:.0f} N: train NRMSE {fwd[-1]['nrmse']['train']['combined']:.3f}, "
            f"model: {_hold_text(h)}")
    out["forward"] = fwd
    # 4. profile
    start = dict(base.theta) | {"f_break_RH": 30.0, "v_break": V_BREAK}
    prof = []
    for fs in PROFILE:
        t0 = time.time()
        f = profile_fit(rb, data, split, start, fs, D.MAX_ITER)
        h, _ = model_hold(rb, f.theta, fine, hold)
        prof.append({"f_break_LH_N": fs, "theta": f.theta, "hold": h,
                     "nrmse": nrmse_of(rb, f.theta, data, split)})
        log(f"  profile F_s {fs:.0f} N ({time.time() - t0:.0f} s): train "
            f"{prof[-1]['nrmse']['train']['combined']:.3f}, validation "
            f"{prof[-1]['nrmse']['validation']['combined']:.3f} (base "
            f"{out['base']['nrmse']['train']['combined']:.3f} / "
            f"{out['base']['nrmse']['validation']['combined']:.3f})")
    out["profile"] = prof
    # 5. breakaway model fitted outright, and the loop
    fits = []
    for label, init in (("base optimum + F_s 150 N", dict(start) | {"f_break_LH": 150.0}),
                        ("default start", None)):
        t0 = time.time()
        f, e = D.fit_drop(rb, data, split, n_starts=1, init=init)
        h, _ = model_hold(rb, f.theta, fine, hold)
        fits.append({"start": label, "theta": f.theta, "stderr": f.stderr, "hold": h,
                     "nrmse": nrmse_of(rb, f.theta, data, split),
                     "hold_window_rms_m": window_error(np.asarray(fine.t), model_hold(
                         rb, f.theta, fine)[1], np.asarray(fine.meas), hold)})
        log(f"  breakaway fit ({label}, {time.time() - t0:.0f} s): F_s LH "
            f"{f.theta['f_break_LH']:.3g} +/- {f.stderr['f_break_LH']:.3g} N, hold-out "
            f"{e['holdout']['combined']:.3f}; model: {_hold_text(h)}")
    out["breakaway_fits"] = fits
    # 6. what else: a lagged (compliant) damper, model-free and fitted (diagnostic rig)
    out["lag_regression"] = lag_regression(rec, data, plaus, mass)
    lr = LaggedDamperRig(fit_roll_inertia=True, added_mass_kg=mass)
    lag_fits = []
    for label, init in (("base optimum + tau 40 ms", dict(base.theta) | {"tau_LH": 0.04,
                                                                         "tau_RH": 0.04}),
                        ("default start", None)):
        t0 = time.time()
        f, e = D.fit_drop(lr, data, split, n_starts=2, init=init)
        h, y = model_hold(lr, f.theta, fine, hold)
        lag_fits.append({"start": label, "theta": f.theta, "stderr": f.stderr, "hold": h,
                         "nrmse": nrmse_of(lr, f.theta, data, split),
                         "hold_window_rms_m": window_error(np.asarray(fine.t), y,
                                                           np.asarray(fine.meas), hold)})
        log(f"  lagged damper fit ({label}, {time.time() - t0:.0f} s): tau LH "
            f"{1e3 * f.theta['tau_LH']:.1f} ms, RH {1e3 * f.theta['tau_RH']:.1f} ms, hold-out "
            f"{e['holdout']['combined']:.3f}, validation {e['validation']['combined']:.3f}; "
            f"model: {_hold_text(h)}")
    out["lagged_damper_fits"] = lag_fits
    cands = None if pool == "all" else ("seal_friction", "breakaway_friction")
    t0 = time.time()
    res = D.close_drop_loop(data, rig, candidates=cands, progress=None)
    h, y_final = model_hold(res.rig, res.fit.theta, fine, hold)
    out["loop"] = {"pool": pool if cands is None else list(cands),
                   "effects_added": res.report["effects_added"],
                   "outcome": res.report["outcome"],
                   "nrmse_holdout_before": res.report["nrmse_holdout_before"],
                   "nrmse_holdout_after": res.report["nrmse_holdout_after"],
                   "nrmse_before": res.report["nrmse_before"],
                   "nrmse_after": res.report["nrmse_after"],
                   "parameters": res.report["parameters"],
                   "candidates": [s.get("candidates") for s in res.report["steps"]],
                   "hold": h, "wall_s": time.time() - t0,
                   "hold_window_rms_m": window_error(np.asarray(fine.t), y_final,
                                                     np.asarray(fine.meas), hold)}
    log(f"  loop ({time.time() - t0:.0f} s): added {res.report['effects_added']}, hold-out "
        f"{res.report['nrmse_holdout_before']:.3f} -> {res.report['nrmse_holdout_after']:.3f}; "
        f"model: {_hold_text(h)}")
    best = min(fits, key=lambda f: f["nrmse"]["train"]["combined"])
    curves = {"t": np.asarray(fine.t), "measured": np.asarray(fine.meas),
              "base": model_hold(rig, base.theta, fine)[1],
              "breakaway": model_hold(rb, best["theta"], fine)[1], "loop": y_final,
              "lagged": model_hold(lr, min(lag_fits, key=lambda f: f["nrmse"]["train"][
                  "combined"])["theta"], fine)[1],
              "loop_effects": res.report["effects_added"], "hold": hold}
    return out, curves


def figure(curves, path):
    fig, axes = plt.subplots(2, len(curves), figsize=(6 * len(curves), 7), sharex="col",
                             squeeze=False)
    for col, (name, c) in enumerate(curves.items()):
        for row, side in enumerate(("LH", "RH")):
            ax = axes[row, col]
            ax.plot(c["t"], 1e3 * c["measured"][row], "k", lw=1.2, label="measured")
            ax.plot(c["t"], 1e3 * c["base"][row], "C0", lw=0.9, label="base model")
            ax.plot(c["t"], 1e3 * c["breakaway"][row], "C3", lw=0.9, ls="--",
                    label="+ breakaway_friction (fitted)")
            ax.plot(c["t"], 1e3 * c["lagged"][row], "C1", lw=0.9, ls="-.",
                    label="lagged damper (diagnostic, fitted)")
            ax.plot(c["t"], 1e3 * c["loop"][row], "C2", lw=0.9, ls=":",
                    label=f"loop final ({', '.join(c['loop_effects']) or 'no effect'})")
            ax.axvspan(c["hold"]["t0"], c["hold"]["t1"], color="0.85", zorder=0)
            ax.set_ylabel(f"sprung {side} [mm]")
            ax.set_xlim(c["t"][0], c["hold"]["t1"] + 0.6)
            if row == 0:
                ax.set_title(name, fontsize=9)
                ax.legend(fontsize=7)
        axes[1, col].set_xlabel("time [s] (grey: measured LH hold)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "half_car_rig"))
    ap.add_argument("--out", default=str(REPO / "docs"))
    ap.add_argument("--pool", choices=("all", "friction"), default="all")
    ap.add_argument("--files", nargs="*", default=list(FILES))
    a = ap.parse_args(argv)
    data_dir = Path(a.data)
    if not data_dir.is_dir():
        print(f"lhs_trace: {data_dir} not present; nothing to do")
        return 0
    figdir = Path(a.out) / "figures" / "half_car"
    figdir.mkdir(parents=True, exist_ok=True)
    warnings.simplefilter("ignore", StepSizeWarning)  # the stick mode is stable (module doc)
    t0 = time.time()
    results, curves = [], {}
    for f in a.files:
        r, c = run_file(data_dir / f, a.pool, lambda m: print(m, flush=True))
        results.append(r)
        curves[f] = c
    figure(curves, figdir / "lhs_trace.png")
    write_json(figdir / "lhs_trace.json", json_ready(
        {"command": "python scripts/lhs_trace.py " + " ".join(sys.argv[1:] if argv is None
                                                               else argv),
         "wall_s": time.time() - t0, "jax": jax.__version__,
         "seal_friction_stability": seal_stability(), "files": results}))
    print(f"wrote {figdir / 'lhs_trace.json'} and lhs_trace.png ({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
