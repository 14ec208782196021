"""Validate the in-plane model (2 wheels, preset ``halfcar_rig``) on the half-car drop rig.

Data: ../shared/data/half_car_rig/*.lvm (``DARKMOONlite/DS-C_B-Half-Car-Rig-Analysis``,
README parameters in trackjax/presets/halfcar_rig.toml), loaded by
trackjax.identify.data.load_half_car_drop and windowed by trackjax.identify.drop.drop_data
(release time from the quadratic start of the fall, window release - 20 ms to 1 s after
the sprung channels settle, 250 Hz). The dedicated drop model of identify/drop.py is NOT
used for the simulation: this module runs trackjax.vehicles.inplane.InplaneModel (hull
bounce + "pitch" = the rig's roll, wheels at x = +-0.75 m, linear spring-damper, unilateral
tyre pad, gravity) through trackjax.simulate, so it validates the tracked-vehicle code path.

Mapping: LH = wheel 0 at x = +0.75 m, RH = wheel 1 at x = -0.75 m; a sprung sensor reads
the hull at its station (z + x theta), an unsprung sensor the wheel centre w; readings are
compared as deviations from their final rest values (the last 0.3 s mean = the static
equilibrium of the model). Initial state at release: hull z, theta from the sprung
readings just before release (held at rest by the hoist); each wheel at rest on its tyre
under the held hull (the linear spring/pad balance, Delta w = k/(k + k_t) (Delta z +
x Delta theta)); velocities 0. Before the release the model output is that state.

Runs per file: (1) nominal, damping c = 100 N s/m per side (the README's nominal value);
(2) fitted: c (log, one value for both sides) and the release time t_r, weighted least
squares (trackjax.identify.fit.fit_least_squares, scipy.optimize.least_squares, exact JAX Jacobian)
on the two SPRUNG channels (weights 1/variance, so each counts equally); the unsprung
channels are predictions, not fitted (drop.py found their reading to be ~0.4-0.9 of the
wheel motion, a gain we do not fit here). Damper settings: file-name label
"undamped" / "damped1000" (units undocumented); "mass100" read as 100 kg added at the
body centre (pitch inertia unchanged).

Reported: NRMSE per channel = RMS(model - measured)/std(measured) over the window;
natural frequency and damping ratio of bounce ((L+R)/2) and roll ((L-R)/(2 x 0.75 m)) from a
damped-sinusoid fit (drop.free_decay) to the measured and to the simulated free decay over
[t_r + 0.3 s, t_settle], and the eigenvalues of the model's linearisation at rest
(jax.jacfwd of the vector field); a mode whose station amplitude is below 25 % of the
other's is marked "not excited". Findings, tables and figures: ``trackjax reproduce
halfcar`` (trackjax/reproduce/halfcar_validation.py).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import replace
from trackjax.identify import drop as D
from trackjax.identify.data import load_half_car_drop
from trackjax.identify.fit import fit_least_squares, nrmse
from trackjax.identify.params import ParamSpec
from trackjax.papers.seed000 import rest_jacobian
from trackjax.progress import tick
from trackjax.road import RoadInput
from trackjax.simulate import simulate
from trackjax.vehicles.inplane import InplaneModel, InplaneParams, InplaneState, inplane_preset

MODEL = InplaneModel()
DT = 1e-3  # [s]
C_NOMINAL = 100.0  # README nominal damping per side [N s/m]
ADDED_MASS_KG_PER_UNIT = 1.0  # "mass100" read as 100 kg
MIN_SHARE = 0.25
CHANNELS = D.CHANNELS


def default_data_dir() -> Path:
    env = os.environ.get("TRACKJAX_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"
    return base / "half_car_rig"


@dataclasses.dataclass(frozen=True)
class Case:
    """One drop file: data (DropData), base parameters, rig metadata."""

    name: str
    data: D.DropData
    params: InplaneParams
    meta: dict
    n_steps: int


def load_case(path) -> Case:
    rec = load_half_car_drop(path)
    data = D.drop_data(rec, dt_sim=DT)
    added = float(rec.meta.get("added_mass", 0) or 0) * ADDED_MASS_KG_PER_UNIT
    p = inplane_preset("halfcar_rig")
    p = replace(p, {"sprung_mass": p.sprung_mass + added, "suspension.damping": C_NOMINAL})
    t = np.asarray(data.t)
    n_steps = int(math.ceil((t[-1] - data.t_release0 + 0.1) / DT))
    return Case(Path(path).stem, data, p, dict(rec.meta) | {"added_mass_kg": added}, n_steps)


def _initial_state(prep, data):
    """Held hull from the pre-release sprung readings, wheels at rest under it."""
    p, st = prep
    x = p.stations
    dev = data.pre - data.final
    dz = 0.5 * (dev[0] + dev[1])
    dth = (dev[0] - dev[1]) / (x[0] - x[1])
    k, kt = p.suspension.stiffness, p.contact.pad_stiffness
    dw = k / (k + kt) * (dz + x * dth)
    zero = jnp.zeros_like(st.z)
    return InplaneState(z=st.z + dz, vz=zero, theta=st.theta + dth, vtheta=zero, w=st.w + dw,
                        vw=jnp.zeros_like(st.w), span_u=zero, span_v=zero)


def simulate_case(params, data, n_steps, t_release):
    """Model readings (4, n) [m] at the data times (deviation + final reading)."""
    prep = MODEL.prepare(params)
    p, st = prep
    y0 = _initial_state(prep, data)
    zeros = jnp.zeros((2 * n_steps + 1, 2))
    ys = simulate(MODEL, params, RoadInput(zeros, zeros), DT, y0=y0, keep_states=True).ys
    x = p.stations
    grid = DT * jnp.arange(n_steps + 1, dtype=jnp.result_type(float))
    tau = data.t - t_release
    hull = [ys.z + xi * ys.theta - (st.z + xi * st.theta) for xi in (x[0], x[1])]
    wheel = [ys.w[:, i] - st.w[i] for i in (0, 1)]
    out = [jnp.interp(tau, grid, s) for s in hull + wheel]
    return jnp.stack(out) + data.final[:, None]


@functools.partial(jax.jit, static_argnums=(3,))
def _predict(theta, params, data, n_steps):
    p = replace(params, {"suspension.damping": theta["c"]})
    return simulate_case(p, data, n_steps, theta["t_release"]).ravel()


def modes(params) -> dict:
    """Linear modes at rest: {name: {f_hz, zeta}} from jax.jacfwd of the vector field."""
    lam, vec = np.linalg.eig(np.asarray(rest_jacobian(params)))
    names = ["z", "vz", "theta", "vtheta", "w0", "w1", "vw0", "vw1", "span_u", "span_v"]
    pos = [names.index(k) for k in ("z", "theta", "w0", "w1")]
    out, hop = {}, 0
    for i in sorted(np.flatnonzero(lam.imag > 1e-6), key=lambda i: abs(lam[i])):
        v = np.abs(vec[pos, i])
        v[1] *= 0.75  # rotation as station displacement
        kind = ["bounce", "roll", "wheel", "wheel"][int(np.argmax(v))]
        if kind == "wheel":
            hop += 1
            kind = f"wheel_hop_{hop}"
        out[kind] = {"f_hz": float(abs(lam[i]) / (2 * np.pi)),
                     "zeta": float(-lam[i].real / abs(lam[i]))}
    return out


def _modal(t, m, t0, t1):
    """Free-decay fits of bounce and roll of readings m (4, n); 'excited' flags."""
    i = (t >= t0) & (t <= t1)
    bounce = 0.5 * (m[0, i] + m[1, i])
    roll = (m[0, i] - m[1, i]) / 1.5
    out = {}
    for name, x, f0 in (("bounce", bounce, 1.4), ("roll", roll, 2.4)):
        fit = D.free_decay(t[i], x, f0)
        # free_decay bounds: f in [0.3, 3] f0, zeta <= 0.95; a fit there is no oscillation
        fit["at_bound"] = bool(fit["zeta"] > 0.94 or not 0.31 * f0 < fit["f_hz"] < 2.99 * f0)
        out[name] = fit
    amp_b, amp_r = abs(out["bounce"]["amplitude"]), abs(out["roll"]["amplitude"]) * 0.75
    out["bounce"]["excited"] = bool(amp_b >= MIN_SHARE * amp_r)
    out["roll"]["excited"] = bool(amp_r >= MIN_SHARE * amp_b)
    return out


def validate_case(case: Case, progress=None, n_starts=2) -> dict:
    say = progress or (lambda m: None)
    d, t = case.data, np.asarray(case.data.t)
    meas = np.asarray(d.meas)
    n = d.n
    t0 = time.time()
    nominal = np.asarray(_predict({"c": jnp.asarray(C_NOMINAL),
                                   "t_release": jnp.asarray(d.t_release0)},
                                  case.params, d, case.n_steps)).reshape(4, n)
    spec = {"c": ParamSpec(300.0, "log", 10.0, 1e4, unit="N s/m", doc="damping per side"),
            "t_release": ParamSpec(d.t_release0, "none", scale=0.01, unit="s", doc="release")}
    rows = np.arange(2 * n)  # sprung channels only
    w = np.repeat(np.asarray(d.weights), n)
    fit = fit_least_squares(lambda th, dd: _predict(th, case.params, dd, case.n_steps), d,
                            meas.ravel(), spec, rows, weights=w, n_starts=n_starts, max_iter=40)
    th = {k: jnp.asarray(v) for k, v in fit.theta.items()}
    fitted = np.asarray(_predict(th, case.params, d, case.n_steps)).reshape(4, n)
    t_a, t_b = fit.theta["t_release"] + 0.3, d.t_settle
    p_fit = replace(case.params, {"suspension.damping": fit.theta["c"]})
    res = {
        "name": case.name, "meta": case.meta, "n": n, "t_release0": d.t_release0,
        "t_settle": d.t_settle,
        "nrmse_nominal": {c: nrmse(nominal[i] - meas[i], meas[i]) for i, c in enumerate(CHANNELS)},
        "nrmse_fitted": {c: nrmse(fitted[i] - meas[i], meas[i]) for i, c in enumerate(CHANNELS)},
        "c_fit": fit.theta["c"], "c_stderr": fit.stderr.get("c"),
        "t_release_fit": fit.theta["t_release"], "fit_converged": fit.converged,
        "modal_measured": _modal(t, meas, t_a, t_b),
        "modal_fitted": _modal(t, fitted, t_a, t_b),
        "modal_nominal": _modal(t, nominal, t_a, t_b),
        "modes_fitted": modes(p_fit), "modes_nominal": modes(case.params),
        "release_gain_unsprung": [float((d.pre[i] - d.final[i]) / (fitted[i, 0] - d.final[i]))
                                  if abs(float(fitted[i, 0] - d.final[i])) > 1e-5 else None
                                  for i in (2, 3)],
        "series": {"t": t, "measured": meas, "nominal": nominal, "fitted": fitted},
        "wall_s": time.time() - t0,
    }
    say(f"{case.name}: c = {res['c_fit']:.0f} N s/m, NRMSE fitted "
        + ", ".join(f"{c} {v:.3f}" for c, v in res["nrmse_fitted"].items())
        + f" ({res['wall_s']:.0f} s)")
    return res


def run(data_dir=None, files=None, progress=print, n_starts=2):
    """Validate every drop file (or ``files``); None when the data folder is absent.

    n_starts: least-squares starts per fit (the spec values, then random draws)."""
    folder = Path(data_dir) if data_dir else default_data_dir()
    if not folder.is_dir():
        return None
    paths = sorted(folder.glob("*.lvm")) if not files else [folder / f for f in files]
    if not paths:
        return None
    t0 = time.time()
    cases = []
    for i, p in enumerate(paths):
        tick(progress, i, len(paths), "half-car records")
        cases.append(validate_case(load_case(p), progress, n_starts))
    tick(progress, len(paths), len(paths), "half-car records")
    by_setting = {}
    for c in cases:
        by_setting.setdefault(int(c["meta"].get("damper_setting", 0)), []).append(c)
    settings = {s: {"files": [c["name"] for c in cs], "c_fit": [c["c_fit"] for c in cs],
                    "c_mean": float(np.mean([c["c_fit"] for c in cs]))}
                for s, cs in sorted(by_setting.items())}
    ref = [c["modal_measured"]["bounce"]["f_hz"] for c in cases
           if not c["meta"]["added_mass_kg"] and not c["modal_measured"]["bounce"]["at_bound"]]
    implied = {}
    for c in cases:
        if c["meta"]["added_mass_kg"] and ref:
            f = c["modal_measured"]["bounce"]["f_hz"]
            m_b = float(inplane_preset("halfcar_rig").sprung_mass)
            sig = 2.0 * m_b * (float(np.std(ref, ddof=1)) if len(ref) > 1 else 0.01) / np.mean(ref)
            implied[c["name"]] = {"label_kg": c["meta"]["added_mass_kg"], "f_hz": f,
                                  "f_ref_hz": float(np.mean(ref)), "sigma_kg": sig,
                                  "implied_kg": m_b * ((float(np.mean(ref)) / f) ** 2 - 1.0)}
    return {"cases": cases, "settings": settings, "wall_s": time.time() - t0,
            "data_dir": str(folder), "added_mass_check": implied}
