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
squares (trackjax.identify.fit.fit_least_squares, Levenberg-Marquardt, exact jax Jacobian)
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
other's is marked "not excited".
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._paths import portable
from trackjax._struct import replace
from trackjax.identify import drop as D
from trackjax.identify.data import load_half_car_drop
from trackjax.identify.fit import fit_least_squares, nrmse
from trackjax.identify.params import ParamSpec
from trackjax.road import RoadInput
from trackjax.simulate import simulate
from trackjax.studies.seed000 import rest_jacobian
from trackjax.vehicles.inplane import InplaneModel, InplaneState, inplane_preset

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
    params: object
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
    grid = DT * jnp.arange(n_steps + 1)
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

    n_starts: Levenberg-Marquardt starts per fit (the spec values, then random draws)."""
    folder = Path(data_dir) if data_dir else default_data_dir()
    if not folder.is_dir():
        return None
    paths = sorted(folder.glob("*.lvm")) if not files else [folder / f for f in files]
    if not paths:
        return None
    t0 = time.time()
    cases = [validate_case(load_case(p), progress, n_starts) for p in paths]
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


# ----------------------------------------------------------------------------- report
def _f(v, p=3):
    return "-" if v is None or not np.isfinite(v) else f"{v:.{p}g}"


def _mode_cell(m):
    if not m.get("excited", True):
        return "not excited"
    if m.get("at_bound"):
        return "no oscillation (fit at bound)"
    return f"{m['f_hz']:.3f} / {m['zeta']:.3f}"


def findings(res) -> list[str]:
    """Statements computed from the cases (each with its numbers)."""
    out = []
    for motion in ("bounce", "roll"):
        cs = [c for c in res["cases"] if c["meta"].get("motion") == motion]
        if not cs:
            continue
        spr = [c["nrmse_fitted"][k] for c in cs for k in CHANNELS[:2]]
        uns = [c["nrmse_fitted"][k] for c in cs for k in CHANNELS[2:]]
        df = [c["modal_fitted"]["bounce"]["f_hz"] / c["modal_measured"]["bounce"]["f_hz"] - 1
              for c in cs if not c["modal_measured"]["bounce"]["at_bound"]]
        out.append(f"{motion} drops ({len(cs)} files): fitted NRMSE sprung {min(spr):.2f}-"
                   f"{max(spr):.2f}, unsprung {min(uns):.2f}-{max(uns):.2f}; model bounce "
                   f"frequency {100 * min(df):+.1f} to {100 * max(df):+.1f} % off the measured.")
    roll = [c for c in res["cases"] if c["modal_measured"]["roll"]["excited"]
            and not c["modal_measured"]["roll"]["at_bound"]]
    for c in roll:
        fm, fs = c["modal_measured"]["roll"]["f_hz"], c["modal_fitted"]["roll"]["f_hz"]
        out.append(f"{c['name']}: roll {fm:.2f} Hz measured vs {fs:.2f} Hz model; with the "
                   f"README stiffness and arm this means a roll inertia of about "
                   f"{82.7 * (fs / fm) ** 2:.0f} kg m^2 instead of 82.7 (or a different "
                   "spring/sensor arm).")
    for s, v in res["settings"].items():
        if len(v["c_fit"]) > 1:
            out.append(f"setting {'undamped' if s == 0 else f'damped{s}'}: fitted c "
                       f"{min(v['c_fit']):.0f}-{max(v['c_fit']):.0f} N s/m across its files "
                       "(bounce vs roll drops): one linear c per side does not describe the "
                       "damper for both motions (candidates: seal friction, velocity-"
                       "dependent damping; effects the dedicated drop model can add).")
    return out


def markdown(res) -> str:
    lines = [
        "# Half-car drop rig: validation of the in-plane model",
        "",
        "Generated by `trackjax reproduce halfcar` (trackjax/studies/halfcar_validation.py; "
        f"method in its docstring), {len(res['cases'])} files of "
        f"{res['data_dir']} (public repository `DARKMOONlite/DS-C_B-Half-Car-Rig-Analysis`, "
        f"validation use only), wall time {res['wall_s']:.0f} s. Model: "
        "`inplane_preset(\"halfcar_rig\")` = 2-wheel InplaneModel (README constants: body "
        "433 kg, 82.7 kg m^2, wheels 56.1 kg, springs 20.5 kN/m, tyres 147.2 kN/m, stations "
        "+-0.75 m), RK4 at 1 ms from the measured held state. Nominal: c = 100 N s/m per side "
        "(README). Fitted: c (both sides) and release time on the two sprung channels. The "
        "dedicated drop model (trackjax/identify/drop.py, scripts/half_car_drop_report.py) "
        "also fits stiffness scales, the unsprung reading gain, friction and other effects; "
        "here only c and t_r are fitted, so the tracked-vehicle code path is checked with the "
        "README constants.",
        "",
        "## Findings",
        "",
        *[f"* {x}" for x in findings(res)],
        "",
        "## NRMSE per channel (RMS error / std of the measured channel)",
        "",
        "| file | setting | c nominal -> fitted [N s/m] | sprung LH | sprung RH | unsprung LH | "
        "unsprung RH |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in res["cases"]:
        nn, nf = c["nrmse_nominal"], c["nrmse_fitted"]
        cells = " | ".join(f"{_f(nn[k])} -> **{_f(nf[k])}**" for k in CHANNELS)
        se = f" +- {c['c_stderr']:.2g}" if c["c_stderr"] else ""
        added = c["meta"]["added_mass_kg"]
        mass = f", +{added:g} kg" if added else ""
        lines.append(f"| {c['name']} | {c['meta'].get('damper_setting', 0)}{mass} | "
                     f"{C_NOMINAL:g} -> {c['c_fit']:.0f}{se} | {cells} |")
    lines += ["", "Cells: nominal -> fitted. The unsprung channels are predicted, not fitted.",
              "", "## Natural frequency [Hz] / damping ratio [-]", "",
              "Free-decay fit over [t_r + 0.3 s, t_settle] of bounce (L+R)/2 and roll (L-R)/1.5 m; "
              "'linear' = eigenvalues of the fitted model at rest.", "",
              "| file | bounce measured | bounce model | bounce linear | roll measured | roll "
              "model | roll linear | wheel hop linear |", "|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        mm, mf, lin = c["modal_measured"], c["modal_fitted"], c["modes_fitted"]
        hop = lin.get("wheel_hop_1")
        lines.append(f"| {c['name']} | {_mode_cell(mm['bounce'])} | {_mode_cell(mf['bounce'])} | "
                     f"{_mode_cell(lin['bounce'])} | {_mode_cell(mm['roll'])} | "
                     f"{_mode_cell(mf['roll'])} | {_mode_cell(lin['roll'])} | "
                     f"{_mode_cell(hop) if hop else '-'} |")
    lines += ["", "## Fitted damping per setting", "",
              "| damper setting | files | c fitted [N s/m] | mean |", "|---|---|---|---|"]
    for s, v in res["settings"].items():
        lines.append(f"| {'undamped' if s == 0 else f'damped{s}'} | {', '.join(v['files'])} | "
                     f"{', '.join(f'{c:.0f}' for c in v['c_fit'])} | {v['c_mean']:.0f} |")
    for name, v in res.get("added_mass_check", {}).items():
        lines += ["", f"**Added mass of {name}.** Read as {v['label_kg']:g} kg at the centre; "
                  f"its measured bounce frequency {v['f_hz']:.3f} Hz against {v['f_ref_hz']:.3f} "
                  "Hz of the files without added mass implies m_b ((f_ref/f)^2 - 1) = "
                  f"{v['implied_kg']:.0f} +- {v['sigma_kg']:.0f} kg, so the {v['label_kg']:g} "
                  "kg reading is not supported by the data (the label's unit is undocumented); "
                  "the model with it is the 'bounce model' column above."]
    lines += ["", "## Unsprung reading gain at release", "",
              "Measured unsprung deviation at release / the model's (wheel at rest on its tyre "
              "under the held hull); 1 would mean the sensor reads the wheel centre:", ""]
    for c in res["cases"]:
        g = c["release_gain_unsprung"]
        lines.append(f"* {c['name']}: LH {_f(g[0])}, RH {_f(g[1])}")
    lines.append("")
    return "\n".join(lines)


def figures(res, outdir: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in res["cases"]:
        s = c["series"]
        fig, axes = plt.subplots(2, 2, figsize=(10, 5.5), sharex=True)
        for ax, i, ch in zip(axes.ravel(), range(4), CHANNELS, strict=True):
            ax.plot(s["t"], 1e3 * s["measured"][i], "k", lw=1, label="measured")
            ax.plot(s["t"], 1e3 * s["nominal"][i], "C1--", lw=1, label="nominal c")
            ax.plot(s["t"], 1e3 * s["fitted"][i], "C0", lw=1, label="fitted c")
            ax.set_title(ch, fontsize=9)
            ax.set_ylabel("mm")
        axes[0, 0].legend(fontsize=7)
        for ax in axes[1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"{c['name']}: in-plane model vs drop rig", fontsize=10)
        fig.tight_layout()
        p = outdir / f"{c['name']}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items() if k != "series"}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    return obj


def write(res, outdir) -> Path:
    """docs/halfcar_validation.md (+ .json, figures/halfcar_validation/*.png)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figs = figures(res, outdir / "figures" / "halfcar_validation")
    md = markdown(res) + "\n## Figures\n\n" + "\n".join(
        f"![{p.stem}](figures/halfcar_validation/{p.name})" for p in figs) + "\n"
    path = outdir / "halfcar_validation.md"
    path.write_text(md)
    (outdir / "halfcar_validation.json").write_text(portable(json.dumps(_clean(res), indent=1)))
    return path
