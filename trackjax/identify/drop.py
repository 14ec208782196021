"""Half-car drop rig (``DARKMOONlite/DS-C_B-Half-Car-Rig-Analysis``): model, data, loop.

Model: linear 4-DOF half car, bounce z and roll phi of a beam on two wheels (e.g. Jazar
2008, *Vehicle Dynamics*, sec. 15.4), positive up, coordinates = deviations from the
static equilibrium, so gravity cancels against the static spring and tyre preloads::

    s_j = z + y_j phi - u_j,   y_L = +a, y_R = -a   (a = 0.75 m, spring/damper stations)
    F_j = -k_s s_j - c_j s_j' [- c2_j s_j'|s_j'| + F_f(s_j') + k_stop softplus(-s_j - gap, w)]
    m_b z'' = F_L + F_R,   I phi'' = a (F_L - F_R),   m_u u_j'' = -F_j - k_t u_j [- c_t u_j']

F_j acts up on the body; [] terms are candidate effects. README constants (SI): m_b = 433
(+ added mass at the centre), I = 82.7, m_u = 56.1, k_s = 20.5e3, k_t = 147.2e3. Base fit:
c_LH, c_RH (log), t_release and the sensor zeros off_* (none: reading at equilibrium), and,
as checks of the rig data (not effects; logit-bounded): k_s_scale, k_t_scale, gain_unsprung
(unsprung reading / wheel motion: the unsprung/sprung amplitude ratio and the wheel-hop
frequency cannot both hold with gain 1), i_roll (``fit_roll_inertia``, roll tests only),
sensor_arm (sprung sensors at +/-d). Outputs: sprung_j = z + y_j (d/a) phi +
off, unsprung_j = gain u_j + off.

Initial state: at rest (held by the hoist) until t_release: positions = pre-release mean
readings minus offsets (unsprung / gain), velocities 0 (exact for a body at rest; no
differentiated data); the model reads that state before t_release. RK4 (trackjax.simulate,
dt_sim = 2 ms) from t_release, cubic Hermite of the state to the sample times.

Data (``drop_data``): window t_release - 20 ms to 1 s after the sprung channels settle
(last time their 50 ms mean is > 0.5 mm off the final value), decimated to 250 Hz. Weights
1/var(channel in window): the cost is the sum of squared per-channel NRMSE, so the 2-3 mm
unsprung channels count as much as the 40 mm sprung ones. Acquisition artefact: samples
are noise-free until a noise onset (first |2nd difference| > 0.05 mm of a sprung channel),
where all four channels step by velocity x 6-9 ms (``acquisition_lag``: samples before the
onset read the model at t - acq_lag).

Effects (names as identify/effects.py where physical): seal_friction (Coulomb F_c and
Stribeck excess dF_s per side, ``stribeck_friction`` of hydraulics/friction.py, smoothing
width v_eps = 2 mm/s, Stribeck velocity fixed at 10 mm/s: it is not identifiable from
these records); end_stop (bump stop, gap from equilibrium, w = 1 mm); sensor_delay
(unsprung channels read at t - delay); quadratic_damping (c2 per side); tire_damping
(c_t); acquisition_lag; breakaway_friction (``breakaway_law``: a static friction F_s per
side that decays with the stroke rate, no Coulomb part, smoothing width tied to the
integrator so that it can hold a station: see below).

breakaway_friction (stiction / breakaway force per side; Stribeck curve with a Gaussian
decay, Armstrong-Helouvry, Dupont & Canudas de Wit, Automatica 30 (1994) 1083; tanh
regularisation of the stick branch, Pennestri et al., Nonlinear Dyn. 83 (2016) 1785)::

    F_b,j = -F_s,j exp(-(s_j'/v_b)^2) tanh(s_j'/w_j),  w_j = sqrt(v_0^2 + (F_s,j/C)^2)

F_s,j = f_break_j (the breakaway force, log-parameter, draws 5..1000 N), v_b = v_break
(shared, log, draws 3..200 mm/s), v_0 = ``v_stick`` (1 mm/s), C = ``stick_damping``
(2e4 N s/m): the law's slope at s' = 0 is F_s/w <= C, the station is held to a creep
rate <= w atanh(load/F_s) while the load on it stays below F_s. C bounds the stiff mode
it makes: with slope C on both struts (B = [b_L, b_R] the strut directions in (z, phi,
u_l, u_r), M = diag(m_b, I, m_u, m_u)) the fastest eigenvalue is lambda = -C/mu, mu = 1/
eig_max(B^T M^-1 B) = 1/(1/m_u + 1/m_b + a^2/I + |1/m_b - a^2/I|) (the struts' relative
motion in roll); explicit RK4 is stable for C dt_sim/mu < 2.785 (trackjax.stepsize), and
``check_data`` refuses dt_sim with C dt_sim/mu_min > ``STICK_CFL_MAX`` = 2 (mu_min at the
smallest roll inertia the fit may reach: 21.8 kg, dt_sim <= 2.2 ms at the defaults). A
narrower smoothing (the seal friction's 2 mm/s with F_s = 300 N: slope 1.5e5 N s/m,
lambda dt = 9.4 at mu = 31.8 kg) is beyond that limit at dt_sim = 2 ms; a LuGre bristle
state (hydraulics/friction.py) is stiffer still when it slides (relaxation rate sigma0
|v|/g: 3e5 N/m x 0.2 m/s / 20 N = 3000 1/s, x dt = 6).

Loop (``close_drop_loop``): the one loop of identify/loop.py (``run_loop`` over the
``drop_target``): split_three (10 contiguous time segments, 60/20/20 train/validation/
hold-out, interleaved, the same rows of every channel); groups = the four channels
(combined NRMSE = RMS over channels); candidates judged by the combined validation NRMSE,
the likelihood-ratio test and the identifiability gate (DROP_NEUTRAL: the neutral values);
each candidate is fitted from the nested start (parent + neutral effect), the parent +
the effect's start values, and that with c, k and gain re-started at their defaults (so
no compensation is inherited); the lower train cost is kept; backward elimination after.
Modes: eigenvalues of the linear part (``model_modes``); ``free_decay`` fits
a damped sinusoid to a measured (or modelled) free response.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from trackjax._io import json_ready
from trackjax._struct import params_dataclass, static_field
from trackjax.hydraulics.friction import stribeck_friction
from trackjax.hydraulics.smooth import softplus
from trackjax.identify.data import LvmRecord
from trackjax.identify.diagnose import diagnose
from trackjax.identify.fit import FitResult, fit_least_squares, nrmse
from trackjax.identify.loop import LoopResult, Target, param_table, run_loop, split_three
from trackjax.identify.params import ParamSpec
from trackjax.protocols import Model
from trackjax.simulate import simulate

__all__ = ["RIG", "CHANNELS", "DROP_EFFECTS", "DropData", "drop_data", "make_drop_data",
           "HalfCarDropRig", "fit_drop", "channel_errors", "signals", "close_drop_loop",
           "drop_target", "DROP_NEUTRAL", "DropLoopResult", "breakaway_law",
           "model_modes", "free_decay"]

RIG = {"m_body": 433.0, "i_roll": 82.7, "m_unsprung": 56.1, "k_s": 20.5e3, "k_t": 147.2e3,
       "c_nominal": 100.0, "arm": 0.75, "g": 9.81}  # README half_car_rig, SI
CHANNELS = ("sprung_LH", "sprung_RH", "unsprung_LH", "unsprung_RH")
OFFSETS = tuple(f"off_{c}" for c in CHANNELS)
BASE_PHYSICS = ("c_LH", "c_RH", "k_s_scale", "k_t_scale", "gain_unsprung")
MAX_ITER = 150  # trial evaluations per start: the seal_friction refit of centre_undamped
# needs ~100 to meet scipy's ftol (at 40 it stopped at twice the converged cost)
P = ParamSpec
DROP_EFFECTS = {
    "seal_friction": {
        "f_coulomb_LH": P(20.0, "log", 1.0, 200.0, unit="N", doc="Coulomb friction LH"),
        "f_coulomb_RH": P(20.0, "log", 1.0, 200.0, unit="N", doc="Coulomb friction RH"),
        "df_stribeck_LH": P(5.0, "logit", 0.0, 100.0, unit="N", doc="breakaway - Coulomb LH"),
        "df_stribeck_RH": P(5.0, "logit", 0.0, 100.0, unit="N", doc="breakaway - Coulomb RH")},
    "end_stop": {
        "stop_gap": P(0.02, "log", 0.005, 0.05, unit="m", doc="bump gap from equilibrium"),
        "k_stop": P(1e5, "log", 1e4, 1e6, unit="N/m", doc="bump stop stiffness")},
    "sensor_delay": {"delay_unsprung": P(0.0, "none", scale=5e-3, unit="s")},
    "quadratic_damping": {
        "c2_LH": P(500.0, "log", 10.0, 1e4, unit="N s^2/m^2", doc="c2 v|v| LH"),
        "c2_RH": P(500.0, "log", 10.0, 1e4, unit="N s^2/m^2", doc="c2 v|v| RH")},
    "tire_damping": {"c_t": P(50.0, "log", 5.0, 1000.0, unit="N s/m", doc="tyre damping")},
    "acquisition_lag": {"acq_lag": P(0.0, "none", scale=0.01, unit="s")},
    "breakaway_friction": {
        "f_break_LH": P(30.0, "log", 5.0, 1000.0, unit="N", doc="breakaway force LH"),
        "f_break_RH": P(30.0, "log", 5.0, 1000.0, unit="N", doc="breakaway force RH"),
        "v_break": P(0.02, "log", 3e-3, 0.2, unit="m/s", doc="breakaway decay velocity")},
}
STICK_CFL_MAX = 2.0  # largest stick_damping dt_sim / mu accepted (RK4 real-axis limit 2.785)


class HalfCarState(NamedTuple):
    """Deviation from static equilibrium: z [m], phi [rad] (LH up), wheels u_l, u_r [m]
    (up); vz, vphi, vu_l, vu_r their rates. Scalars (DESIGN.md item 11)."""

    z: jax.Array
    phi: jax.Array
    u_l: jax.Array
    u_r: jax.Array
    vz: jax.Array
    vphi: jax.Array
    vu_l: jax.Array
    vu_r: jax.Array


@params_dataclass
class DropData:
    """t: sample times (n,) [s]; meas: (4, n) [m] (CHANNELS order); pre: (4,) readings at
    rest before release [m]; final: (4,) last-0.3-s means [m]; weights: (4,) [1/m^2];
    static: t_release0 (estimate) [s], n_steps, dt_sim [s], t_settle [s], onset_s [s] (noise
    onset) or None, source."""

    t: jax.Array
    meas: jax.Array
    pre: jax.Array
    final: jax.Array
    weights: jax.Array
    t_release0: float = static_field()
    n_steps: int = static_field()
    dt_sim: float = static_field()
    t_settle: float = static_field()
    onset_s: float | None = static_field()
    source: str = static_field(default="")

    n = property(lambda self: int(self.t.shape[0]))


def make_drop_data(t, meas, pre, t_release0, *, onset_s=None, t_settle=None, dt_sim=2e-3,
                   source="") -> DropData:
    """DropData from arrays (SI); weights 1/var per channel (floored at (10 um)^2)."""
    t, meas, pre = np.asarray(t, float), np.asarray(meas, float), np.asarray(pre, float)
    if (meas.shape != (4, t.size) or pre.shape != (4,) or not np.all(np.isfinite(meas))
            or not dt_sim > 0 or not t[0] < t_release0 < t[-1]):
        raise ValueError(f"need finite meas (4, {t.size}) [m], pre (4,) [m], dt_sim > 0 [s], "
                         f"t_release0 in ({t[0]:.4g}, {t[-1]:.4g}) [s]; got {meas.shape}, "
                         f"{pre.shape}, {dt_sim}, {t_release0}")
    nf = max(1, int(round(0.3 / np.median(np.diff(t)))))
    n_steps = int(math.ceil((t[-1] - t_release0 + 0.06) / dt_sim))
    w = 1.0 / np.maximum(meas.var(axis=1), 1e-10)
    return DropData(jnp.asarray(t), jnp.asarray(meas), jnp.asarray(pre),
                    jnp.asarray(meas[:, -nf:].mean(axis=1)), jnp.asarray(w),
                    float(t_release0), n_steps, float(dt_sim),
                    float(t[-1] if t_settle is None else t_settle), onset_s, source)


def drop_data(record: LvmRecord, decimate: int = 20, dt_sim: float = 2e-3,
              tail_s: float = 1.0) -> DropData:
    """Fit data from ``load_half_car_drop``. Release: the moving channel's deviation grows
    as (t - t_r)^2 at release, so sqrt(deviation) in [0.1, 2] mm is fitted by a line."""
    t = np.asarray(record.time_s)
    X = np.stack([np.asarray(record.channels[c]) for c in CHANNELS])
    dt = float(np.median(np.diff(t)))
    i_drop = record.meta.get("drop_index")
    if i_drop is None:
        raise ValueError(f"{record.source}: no drop found (no channel moves by 1 mm)")
    pre0 = X[:, max(0, i_drop - int(0.3 / dt)):max(i_drop - int(0.05 / dt), 5)].mean(axis=1)
    ch = int(np.argmax(np.abs(X[:, i_drop + int(0.01 / dt)] - pre0)))
    win = np.arange(max(0, i_drop - int(0.08 / dt)), i_drop + int(0.02 / dt))
    dev = np.abs(X[ch, win] - pre0[ch])
    ok = (dev > 1e-4) & (dev < 2e-3)
    if ok.sum() < 5:
        raise ValueError(f"{record.source}: cannot locate the release (too few samples)")
    slope, icpt = np.polyfit(t[win][ok], np.sqrt(dev[ok]), 1)
    t_r = -icpt / slope
    i_r = int(np.searchsorted(t, t_r))
    pre = X[:, max(0, i_r - int(0.2 / dt)):max(i_r - int(0.01 / dt), 2)].mean(axis=1)
    d2 = np.abs(np.diff(X[:2], 2, axis=1)).max(axis=0)
    big = np.flatnonzero(d2[i_r:] > 5e-5)
    onset_s = None
    if big.size and big[0] > 0.05 / dt and np.median(d2[i_r:i_r + big[0]]) < 5e-6:
        onset_s = float(t[i_r + big[0] + 1])
    k = max(1, int(round(0.05 / dt)))
    sm = np.stack([np.convolve(x, np.ones(k) / k, mode="same") for x in X[:2]])
    fin = X[:2, -int(0.5 / dt):].mean(axis=1, keepdims=True)
    moving = np.flatnonzero((np.abs(sm - fin) > 5e-4).any(axis=0)[:-k])
    t_settle = float(t[moving[-1]]) if moving.size else float(t[-1])
    i0 = int(np.searchsorted(t, t_r - 0.02))
    i1 = min(t.size, int(np.searchsorted(t, t_settle + tail_s)))
    idx = np.arange(i0, i1, int(decimate))
    return make_drop_data(t[idx], X[:, idx], pre, t_r, onset_s=onset_s,
                          t_settle=min(t_settle, float(t[idx[-1]])), dt_sim=dt_sim,
                          source=str(record.source))


def breakaway_law(v, f_break, v_break, stick_damping=2e4, v_stick=1e-3):
    """Breakaway (static) friction force [N], push-apart positive, of a strut at stroke
    rate v [m/s] (module doc): -F_s exp(-(v/v_b)^2) tanh(v/w), w = sqrt(v_stick^2 +
    (F_s/stick_damping)^2); f_break F_s [N] > 0, v_break v_b [m/s] > 0, stick_damping
    [N s/m] (the slope bound at v = 0), v_stick [m/s]. Pure jnp, smooth in every argument
    (``stribeck_friction`` with no Coulomb part and the width w)."""
    w = jnp.sqrt(v_stick**2 + (f_break / stick_damping) ** 2)
    return stribeck_friction(v, 0.0, f_break, v_break, 0.0, w)


def _hermite(pos, vel, tau, dt):
    """Cubic Hermite of grid samples (pos, vel) at k*dt, at tau (clamped to the grid)."""
    n = pos.shape[0] - 1
    x = jnp.clip(tau / dt, 0.0, float(n))
    i = jnp.clip(jnp.floor(x).astype(int), 0, n - 1)
    fi = i.astype(x.dtype)
    s, r = x - fi, 1.0 - (x - fi)
    return (r * r * (1 + 2 * s) * pos[i] + s * r * r * dt * vel[i] + s * s * (3 - 2 * s)
            * pos[i + 1] - s * s * r * dt * vel[i + 1])


@dataclasses.dataclass(frozen=True)
class HalfCarDropRig(Model):
    """Drop-rig model (a trackjax.protocols.Rig): ``param_spec(data)``,
    ``initial_theta(data)`` (start values from the record: release time, sensor zeros),
    ``predict(theta, data) -> (4n,)`` [m] (channels concatenated in CHANNELS order),
    ``with_effect(name)``, ``check_data(data)``; also the simulate.py model (vector field
    of the module docstring, params a dict of scalars, effects static).
    added_mass_kg: at the body centre [kg]; fit_*: base check parameters; v_eps [m/s],
    v_stribeck [m/s], stop_width [m]: smoothing widths and the fixed Stribeck velocity;
    stick_damping [N s/m], v_stick [m/s]: C and v_0 of breakaway_friction (module doc)."""

    effects: tuple = ()
    added_mass_kg: float = 0.0
    fit_stiffness: bool = True
    fit_unsprung_gain: bool = True
    fit_roll_inertia: bool = False
    fit_sensor_arm: bool = False
    v_eps: float = 2e-3
    v_stribeck: float = 1e-2
    stop_width: float = 1e-3
    stick_damping: float = 2e4
    v_stick: float = 1e-3

    def __post_init__(self):
        bad = [e for e in self.effects if e not in DROP_EFFECTS]
        if bad or len(set(self.effects)) != len(self.effects):
            raise ValueError(f"effects {self.effects}: allowed once each: {list(DROP_EFFECTS)}")
        if not self.added_mass_kg >= 0:
            raise ValueError(f"added_mass_kg = {self.added_mass_kg}; allowed: >= 0 [kg]")
        if not (self.stick_damping > 0 and self.v_stick > 0):
            raise ValueError(f"stick_damping = {self.stick_damping}, v_stick = {self.v_stick}; "
                             "allowed: > 0 [N s/m], > 0 [m/s]")
        object.__setattr__(self, "effects", tuple(e for e in DROP_EFFECTS if e in self.effects))

    def initial_state(self, params, inputs):  # the measured rest state (module docstring)
        return params["y0"]

    def outputs(self, params, y, u):  # the states are kept (keep_states) and interpolated
        return {}

    def _strut(self, p, side, s, ds):
        f = -p["k_s"] * s - p[f"c_{side}"] * ds
        if "quadratic_damping" in self.effects:
            f = f - p[f"c2_{side}"] * ds * jnp.abs(ds)
        if "seal_friction" in self.effects:
            fc = p[f"f_coulomb_{side}"]
            f = f + stribeck_friction(ds, fc, fc + p[f"df_stribeck_{side}"], self.v_stribeck,
                                      0.0, self.v_eps)
        if "breakaway_friction" in self.effects:
            f = f + breakaway_law(ds, p[f"f_break_{side}"], p["v_break"], self.stick_damping,
                                  self.v_stick)
        if "end_stop" in self.effects:
            f = f + p["k_stop"] * softplus(-s - p["stop_gap"], self.stop_width)
        return f

    def stick_mass(self) -> float:
        """Smallest eigen-mass mu [kg] of the struts' relative motions the fit can reach
        (module doc; roll inertia at its lower bound when fitted, README otherwise)."""
        i_min = 40.0 if self.fit_roll_inertia else RIG["i_roll"]
        ib, ir = 1.0 / (RIG["m_body"] + self.added_mass_kg), RIG["arm"] ** 2 / i_min
        return 1.0 / (1.0 / RIG["m_unsprung"] + ib + ir + abs(ib - ir))

    def vector_field(self, t, y, args):
        p, _ = args
        a = p["arm"]
        f_l = self._strut(p, "LH", y.z + a * y.phi - y.u_l, y.vz + a * y.vphi - y.vu_l)
        f_r = self._strut(p, "RH", y.z - a * y.phi - y.u_r, y.vz - a * y.vphi - y.vu_r)
        ct = p["c_t"] if "tire_damping" in self.effects else 0.0
        return HalfCarState(
            y.vz, y.vphi, y.vu_l, y.vu_r, (f_l + f_r) / p["m_body"],
            a * (f_l - f_r) / p["i_roll"], (-f_l - p["k_t"] * y.u_l - ct * y.vu_l) / p["m_u"],
            (-f_r - p["k_t"] * y.u_r - ct * y.vu_r) / p["m_u"])

    def with_effect(self, name: str) -> HalfCarDropRig:  # the rig with one more effect
        return dataclasses.replace(self, effects=self.effects + (name,))

    def available(self, data: DropData) -> list[str]:  # acquisition_lag needs an onset
        return [e for e in DROP_EFFECTS if e not in self.effects
                and (e != "acquisition_lag" or data.onset_s is not None)]

    def check_data(self, data: DropData) -> None:
        """ValueError unless ``data`` is a DropData with (4, n) channels, n >= 3."""
        if not isinstance(data, DropData):
            raise ValueError(f"data is a {type(data).__name__}; allowed: DropData "
                             "(make_drop_data or drop_data)")
        n = int(data.t.shape[0])
        if n < 3 or tuple(data.meas.shape) != (4, n) or tuple(data.pre.shape) != (4,) or tuple(
                data.weights.shape) != (4,):
            raise ValueError(f"data.meas {tuple(data.meas.shape)}, pre {tuple(data.pre.shape)}, "
                             f"weights {tuple(data.weights.shape)}; allowed: (4, n) with n = "
                             f"len(t) = {n} >= 3, (4,), (4,)")
        if "breakaway_friction" in self.effects:
            dt_max = STICK_CFL_MAX * self.stick_mass() / self.stick_damping
            if data.dt_sim > dt_max:
                raise ValueError(f"data.dt_sim = {data.dt_sim} s with breakaway_friction "
                                 f"(stick_damping {self.stick_damping} N s/m); allowed: <= "
                                 f"{dt_max:.3g} s (RK4 stability, module doc)")

    def param_spec(self, data: DropData) -> dict[str, ParamSpec]:
        """Base parameters (start values from ``data``), then those of each effect."""
        c0 = RIG["c_nominal"]
        s = {"c_LH": P(c0, "log", 20.0, 3000.0, unit="N s/m", doc="damper LH"),
             "c_RH": P(c0, "log", 20.0, 3000.0, unit="N s/m", doc="damper RH"),
             "t_release": P(data.t_release0, "none", scale=0.01, unit="s", doc="release")}
        for name, v, sc in zip(OFFSETS, np.asarray(data.final), (3e-3, 3e-3, 5e-4, 5e-4),
                               strict=True):
            s[name] = P(float(v), "none", scale=sc, unit="m", doc="reading at equilibrium")
        if self.fit_stiffness:
            s["k_s_scale"] = P(1.0, "logit", 0.5, 2.0, doc="k_s / 20.5 kN/m")
            s["k_t_scale"] = P(1.0, "logit", 0.5, 4.0, doc="k_t / 147.2 kN/m")
        if self.fit_unsprung_gain:
            s["gain_unsprung"] = P(0.9, "logit", 0.2, 1.5, doc="unsprung reading / wheel motion")
        if self.fit_roll_inertia:
            s["i_roll"] = P(RIG["i_roll"], "logit", 40.0, 200.0, unit="kg m^2", doc="roll inertia")
        if self.fit_sensor_arm:
            s["sensor_arm"] = P(RIG["arm"], "logit", 0.4, 1.2, unit="m", doc="sprung sensor arm")
        for e in self.effects:
            s.update({k: dataclasses.replace(v, effect=e) for k, v in DROP_EFFECTS[e].items()})
        return s

    def initial_theta(self, data: DropData) -> dict[str, float]:
        """{name: start value} of ``param_spec(data)`` [SI]."""
        return {k: s.value for k, s in self.param_spec(data).items()}

    def physical(self, theta) -> dict:
        """Parameters of the vector field (SI) from theta (fitted and fixed values)."""
        g = theta.get
        p = {"m_body": RIG["m_body"] + self.added_mass_kg, "i_roll": g("i_roll", RIG["i_roll"]),
             "m_u": RIG["m_unsprung"], "arm": RIG["arm"], "k_s": RIG["k_s"] * g("k_s_scale", 1.0),
             "k_t": RIG["k_t"] * g("k_t_scale", 1.0)}
        keys = ["c_LH", "c_RH"] + [k for e in self.effects for k in DROP_EFFECTS[e]]
        return p | {k: theta[k] for k in keys}

    def solve(self, theta, data: DropData) -> HalfCarState:
        """State trajectory on the grid t_release + k dt_sim, leaves (n_steps + 1,)."""
        p = self.physical(theta)
        d, g = theta.get("sensor_arm", RIG["arm"]), theta.get("gain_unsprung", 1.0)
        a = [data.pre[i] - theta[OFFSETS[i]] for i in range(4)]
        p["y0"] = HalfCarState(0.5 * (a[0] + a[1]), (a[0] - a[1]) / (2 * d), a[2] / g, a[3] / g,
                               *[jnp.zeros(())] * 4)
        return simulate(self, p, jnp.zeros(2 * data.n_steps + 1), data.dt_sim,
                        keep_states=True).ys

    def _taus(self, theta, data):
        tau = data.t - theta["t_release"]
        if "acquisition_lag" in self.effects and data.onset_s is not None:
            tau = tau - theta["acq_lag"] * (data.t < data.onset_s)
        tau_u = tau - theta["delay_unsprung"] if "sensor_delay" in self.effects else tau
        return tau, tau_u

    def predict(self, theta, data: DropData):
        ys, (tau, tau_u), h = self.solve(theta, data), self._taus(theta, data), data.dt_sim
        d, g = theta.get("sensor_arm", RIG["arm"]), theta.get("gain_unsprung", 1.0)
        z, phi = _hermite(ys.z, ys.vz, tau, h), _hermite(ys.phi, ys.vphi, tau, h)
        out = [z + d * phi, z - d * phi, g * _hermite(ys.u_l, ys.vu_l, tau_u, h),
               g * _hermite(ys.u_r, ys.vu_r, tau_u, h)]
        return jnp.concatenate([o + theta[k] for o, k in zip(out, OFFSETS, strict=True)])


@functools.partial(jax.jit, static_argnums=0)
def _predict(rig, theta, data):
    return rig.predict(theta, data)


def _j(theta):  # parameter dict -> float arrays for the jitted functions
    return {k: jnp.asarray(v, dtype=float) for k, v in theta.items()}


# ----------------------------------------------------------------------------- fitting
def channel_errors(rig: HalfCarDropRig, theta, data: DropData, split) -> dict:
    """NRMSE per set and channel, ``combined`` (RMS over channels), residual (4, n) [m]."""
    m = np.asarray(data.meas)
    e = np.asarray(_predict(rig, _j(theta), data)).reshape(4, -1) - m
    out = {}
    for name, idx in zip(("train", "validation", "holdout"), split, strict=True):
        per = {c: nrmse(e[i], m[i], idx) for i, c in enumerate(CHANNELS)}
        out[name] = per | {"combined": float(np.sqrt(np.mean(np.square(list(per.values())))))}
    return out | {"residual": e}


def _inside(v, s):  # a start value that ran to a bound (log: 0, logit: an end), just inside
    if s.transform == "logit":
        e = 1e-6 * (s.upper - s.lower)
        return float(np.clip(v, s.lower + e, s.upper - e))
    return max(v, 1e-6 * s.value) if s.transform == "log" else v


def fit_drop(rig: HalfCarDropRig, data: DropData, split, *, n_starts=2, seed=0, init=None,
             max_iter=MAX_ITER) -> tuple[FitResult, dict]:
    """Weighted least-squares fit (fit_least_squares) on the train segments; returns
    (FitResult, errors). The result's ``nrmse_holdout`` is replaced by the combined
    VALIDATION NRMSE (what ranking uses). max_iter: trial evaluations per start
    (``MAX_ITER``)."""
    rig.check_data(data)
    spec = rig.param_spec(data)
    if init:
        spec = {k: dataclasses.replace(s, value=_inside(float(init[k]), s)) if k in init else s
                for k, s in spec.items()}
    n = data.n
    rows = lambda idx: np.concatenate([np.asarray(idx) + c * n for c in range(4)])
    fit = fit_least_squares(functools.partial(_predict, rig), data,
                            np.asarray(data.meas).ravel(), spec, rows(split[0]),
                            holdout_idx=rows(split[1]),
                            weights=np.repeat(np.asarray(data.weights), n), n_starts=n_starts,
                            key_or_seed=seed, max_iter=max_iter)
    err = channel_errors(rig, fit.theta, data, split)
    return dataclasses.replace(fit, nrmse_holdout=err["validation"]["combined"]), err


def signals(theta, data, err) -> dict:
    """Model strokes s_j (extension +) [m], stroke rates and wheel velocities [m/s] at the
    sample times, from the model's outputs (measured + residual; sensors at the stations
    assumed; rates by np.gradient of the smooth model outputs): no extra compilation."""
    y, t, out = np.asarray(data.meas) + err["residual"], np.asarray(data.t), {}
    off = [theta[k] for k in OFFSETS]
    for j, side in enumerate(("LH", "RH")):
        u = (y[2 + j] - off[2 + j]) / theta.get("gain_unsprung", 1.0)
        out[f"stroke_{side}"] = y[j] - off[j] - u
        out[f"stroke_rate_{side}"] = np.gradient(out[f"stroke_{side}"], t)
        out[f"wheel_velocity_{side}"] = np.gradient(u, t)
    return out


def _diagnoses(rig: HalfCarDropRig, theta, data: DropData, err):
    sig, t, out = signals(theta, data, err), np.asarray(data.t), {}
    for i, c in enumerate(CHANNELS):
        names = ("stroke_rate", "stroke") + ("wheel_velocity",) * c.startswith("unsprung")
        out[c] = diagnose(err["residual"][i], t, {nm: sig[f"{nm}_{c[-2:]}"] for nm in names}
                          | {"time": t})
    return out


DropLoopResult = LoopResult  # one result type for every rig (identify/loop.py)

DROP_NEUTRAL = {
    "seal_friction": {"f_coulomb_LH": 1e-9, "f_coulomb_RH": 1e-9, "df_stribeck_LH": 1e-4,
                      "df_stribeck_RH": 1e-4},
    "quadratic_damping": {"c2_LH": 1e-9, "c2_RH": 1e-9},
    "tire_damping": {"c_t": 1e-9},
    "sensor_delay": {"delay_unsprung": 0.0},
    "acquisition_lag": {"acq_lag": 0.0},
    "end_stop": {"k_stop": 1e-9},
    "breakaway_friction": {"f_break_LH": 1e-9, "f_break_RH": 1e-9},
}
"""Parameter values at which each drop-rig effect reproduces the model without it (the
nested start and the identifiability gate of identify/loop.py)."""


def drop_target(data: DropData, rig: HalfCarDropRig, candidates=None, fresh_start=True,
                max_iter=MAX_ITER) -> Target:
    """The loop's Target of a drop record (identify/loop.py): the four channels
    concatenated, weights 1/var per channel, the split of every channel, groups = channels,
    per-channel diagnoses, the fresh start (c, k and gain back at their defaults)."""
    rig.check_data(data)
    n = data.n
    sp = split_three(n, 10, "interleaved")
    rows = lambda idx: np.concatenate([np.asarray(idx) + c * n for c in range(4)])
    groups = {c: np.arange(i * n, (i + 1) * n) for i, c in enumerate(CHANNELS)}

    def diag(r, theta, e):
        err = {"residual": np.asarray(e).reshape(4, -1)}
        return _diagnoses(r, theta, data, err)

    def starts(theta):
        return [{k: v for k, v in theta.items() if k not in BASE_PHYSICS}] if fresh_start else []

    return Target(data=data, measured=np.asarray(data.meas).ravel(),
                  weights=np.repeat(np.asarray(data.weights), n),
                  split=tuple(rows(s) for s in sp), groups=groups, diagnose=diag,
                  pool=rig.available(data) if candidates is None else list(candidates),
                  starts=starts, features=None, max_iter=max_iter, kind="drop",
                  neutral=DROP_NEUTRAL)


def close_drop_loop(data: DropData, rig: HalfCarDropRig | None = None, *, candidates=None,
                    n_starts=2, max_effects=3, min_rel_improvement=0.02, fresh_start=True,
                    seed=0, max_iter=MAX_ITER, backward=True, progress=None) -> LoopResult:
    """The loop of identify/loop.py (``run_loop``) on a drop record: base fit, candidates
    while one qualifies, backward elimination (no discovery: the drop rig has no state
    feature library). progress: ``progress(message)`` per stage and
    ``trackjax.progress.tick`` over the candidate fits of each step."""
    t0, rig = time.time(), rig or HalfCarDropRig()
    target = drop_target(data, rig, candidates, fresh_start, max_iter)
    out = run_loop(rig, target, n_starts=n_starts, max_effects=max_effects,
                   min_rel_improvement=min_rel_improvement, seed=seed, backward=backward,
                   discover=False, screen_iter=60, progress=progress)
    split = tuple(np.asarray(s)[: len(s) // 4] for s in target.split)
    e0 = out["err0"] | {"residual": np.asarray(out["e0"]).reshape(4, -1)}
    e1 = out["err1"] | {"residual": np.asarray(out["e1"]).reshape(4, -1)}
    spec = out["rig"].param_spec(data)
    report = {"source": data.source, "n_samples": data.n, "t_settle": data.t_settle,
              "onset_s": data.onset_s, "added_mass_kg": rig.added_mass_kg,
              "effects_added": out["effects_added"],
              "nrmse_before": out["err0"], "nrmse_after": out["err1"],
              "nrmse_train_before": out["err0"]["train"]["combined"],
              "nrmse_train_after": out["err1"]["train"]["combined"],
              "nrmse_holdout_before": out["err0"]["holdout"]["combined"],
              "nrmse_holdout_after": out["err1"]["holdout"]["combined"],
              "parameters": param_table(out["fit"], spec, list(out["fit"].theta)),
              "records": [], "outcome": out["outcome"], "confounded": out["confounded"],
              "confounded_parameters": out["confounded_parameters"],
              "backward": out["backward"], "steps": out["steps"], "wall_s": time.time() - t0}
    return LoopResult(json_ready(report), out["rig"], out["fit"], rig, out["base_fit"], data,
                      split, out["e0"], out["e1"], target, e0, e1)


# ----------------------------------------------------------------------------- modes
def model_modes(rig: HalfCarDropRig, theta) -> dict[str, dict]:
    """f_hz = |lambda|/2pi and zeta = -Re(lambda)/|lambda| of the linear part (k_s, k_t,
    c_j, c_t; c2, friction and stops left out), named by the coordinate with the largest
    kinetic share: bounce, roll, else wheel_hop_1, _2 by frequency (overdamped omitted)."""
    p = {k: float(v) for k, v in rig.physical(theta).items()}
    a = p["arm"]
    b = [np.array([1.0, a, -1.0, 0.0]), np.array([1.0, -a, 0.0, -1.0])]
    M = np.diag([p["m_body"], p["i_roll"], p["m_u"], p["m_u"]])
    T = np.diag([0.0, 0.0, 1.0, 1.0])
    K = p["k_s"] * sum(np.outer(v, v) for v in b) + p["k_t"] * T
    C = sum(p[f"c_{s}"] * np.outer(v, v) for s, v in zip(("LH", "RH"), b, strict=True))
    C = C + p.get("c_t", 0.0) * T
    A = np.block([[np.zeros((4, 4)), np.eye(4)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam, V = np.linalg.eig(A)
    out, hop = {}, []
    for i in sorted(np.flatnonzero(lam.imag > 0), key=lambda i: abs(lam[i])):
        j = int(np.argmax(np.diag(M) * np.abs(V[:4, i]) ** 2))
        mode = {"f_hz": float(abs(lam[i]) / (2 * np.pi)), "zeta": float(-lam[i].real / abs(lam[i]))}
        if j < 2:
            out[("bounce", "roll")[j]] = mode
        else:
            hop.append(mode)
    return out | {f"wheel_hop_{k + 1}": m for k, m in enumerate(hop)}


def free_decay(t, x, f0: float) -> dict:
    """Damped sinusoid x = A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + ph) + C fitted by
    least squares from 8 phase starts; f_hz = w/2pi (undamped natural frequency), zeta,
    amplitude (units of x), nrmse of the fit."""
    t, x = np.asarray(t, float) - float(t[0]), np.asarray(x, float)

    def res(q):
        amp, z, f, ph, c = q
        w = 2 * np.pi * f
        return amp * np.exp(-z * w * t) * np.cos(w * np.sqrt(1 - z * z) * t + ph) + c - x

    best, span, mx = None, max(float(np.ptp(x)), 1e-12), float(abs(x.mean()))
    lo, hi = [0, 0, 0.3 * f0, -10, -10 * span - mx], [10 * span, 0.95, 3 * f0, 20, 10 * span + mx]
    for ph in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
        r = least_squares(res, [span / 2, 0.05, f0, ph, float(x.mean())], bounds=(lo, hi),
                          x_scale=[span, 0.05, f0, 1.0, span])
        best = r if best is None or r.cost < best.cost else best
    assert best is not None  # eight starts ran
    amp, z, f, _, _ = best.x
    return {"f_hz": float(f), "zeta": float(z), "amplitude": float(amp),
            "nrmse": float(np.sqrt(np.mean(best.fun**2)) / max(float(np.std(x)), 1e-30))}
