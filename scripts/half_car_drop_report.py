"""Identify every half-car drop file of ../shared/data/half_car_rig/ and write the report.

Usage: python scripts/half_car_drop_report.py [--data DIR] [--out docs] [--files a.lvm ...]

Writes docs/half_car_rig.md, docs/half_car_rig.json and docs/figures/half_car/*.png
(measured vs model per channel, residuals). Skips cleanly (exit 0, a message) when the
data folder is absent. Method: trackjax/identify/drop.py (its docstring). Per file: the
loop of close_drop_loop (base fit, candidate effects while one qualifies); for roll (lhs)
files the roll inertia is a base check parameter, and the README inertia is refitted for
comparison; the final model is refitted with the sensor arm free (do the sprung sensors
sit at the +/-0.75 m stations?). Added mass (units undocumented): decided from the
measured bounce frequency of the mass file against the files without added mass.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
# every candidate fit compiles its residual and Jacobian; the persistent cache makes the
# second start of a candidate (same program, new closure) cheap
jax.config.update("jax_compilation_cache_dir", str(Path(tempfile.gettempdir()) / "trackjax_jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from trackjax import json_ready, write_json  # noqa: E402
from trackjax.identify import drop as D  # noqa: E402
from trackjax.identify.data import load_half_car_drop  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MASS_UNITS = {"kg": 100.0, "lb": 100 * 0.45359237, "g": 0.1}  # readings of "mass100" [kg]


def bounce_frequency(data, skip_s=0.3):
    """Measured bounce natural frequency [Hz] (free_decay of (L+R)/2, model-free)."""
    t, m = np.asarray(data.t), np.asarray(data.meas)
    i = (t >= data.t_release0 + skip_s) & (t <= data.t_settle)
    return D.free_decay(t[i], 0.5 * (m[0, i] + m[1, i]), 1.4)["f_hz"]


def artefact_lag(rec, onset_s):
    """Step of each channel at the acquisition noise onset divided by its velocity there
    (quadratic fits to 6 ms before / 40 ms after): the time lag [s] of the samples before
    the onset if the step is a lag of a smooth signal; None without an onset."""
    if onset_s is None:
        return None
    t = np.asarray(rec.time_s)
    i = int(np.searchsorted(t, onset_s))
    lags = {}
    for c in D.CHANNELS:
        x = np.asarray(rec.channels[c])
        pre = np.polyfit(t[i - 30:i], x[i - 30:i], 2)
        post = np.polyfit(t[i:i + 200], x[i:i + 200], 2)
        v = np.polyval(np.polyder(pre), t[i])
        if abs(v) > 5e-3:  # a step is only measurable where the channel moves (> 5 mm/s)
            lags[c] = float((np.polyval(post, t[i]) - np.polyval(pre, t[i])) / v)
    return lags


def decide_added_mass(datas, metas):
    """Added mass [kg] of files with ``added_mass`` > 0 from the bounce frequency:
    M = m_b ((f_ref / f)^2 - 1), f_ref the mean of the files without added mass, sigma
    from their scatter; the unit reading (kg, lb, g) closest in sigma is chosen."""
    f = {k: bounce_frequency(d) for k, d in datas.items()}
    ref = [f[k] for k in f if metas[k].get("added_mass", 0) == 0]
    f_ref, s_ref = float(np.mean(ref)), float(np.std(ref, ddof=1)) if len(ref) > 1 else 0.02
    out = {"bounce_frequency_hz": f, "f_ref_hz": f_ref, "f_ref_std_hz": s_ref, "files": {}}
    for k in f:
        label = metas[k].get("added_mass", 0)
        if not label:
            continue
        m_est = D.RIG["m_body"] * ((f_ref / f[k]) ** 2 - 1.0)
        sig = 2.0 * D.RIG["m_body"] * s_ref / f_ref
        z = {u: abs(m_est - label / 100 * v) / sig for u, v in MASS_UNITS.items()}
        unit = min(z, key=z.get)
        out["files"][k] = {"label": label, "m_est_kg": m_est, "sigma_kg": sig, "z": z,
                           "unit": unit, "added_mass_kg": label / 100 * MASS_UNITS[unit]}
    return out


def modal_comparison(rig, theta, data, split, skip_s=0.3, min_share=0.25):
    """Bounce ((L+R)/2 [m]) and roll ((L-R)/(2d) [rad]) free-decay fits to the measured and
    the model's sprung channels over [t_release + skip_s, t_settle] (skip_s leaves out the
    release transient), with the eigenvalues of the model's linear part; a mode whose
    station amplitude is < min_share of the other's is marked not excited."""
    d = float(theta.get("sensor_arm", D.RIG["arm"]))
    meas = np.asarray(data.meas)
    model = meas + D.channel_errors(rig, theta, data, split)["residual"]
    t = np.asarray(data.t)
    i = (t >= float(theta["t_release"]) + skip_s) & (t <= data.t_settle)
    eig = D.model_modes(rig, theta)
    out = {}
    for src, s in (("measured", meas), ("model_response", model)):
        sig = {"bounce": 0.5 * (s[0] + s[1]), "roll": (s[0] - s[1]) / (2 * d)}
        amp = {"bounce": np.ptp(sig["bounce"][i]), "roll": d * np.ptp(sig["roll"][i])}
        for mode, x in sig.items():
            r = D.free_decay(t[i], x[i], eig.get(mode, {"f_hz": 1.5})["f_hz"])
            r["excited"] = bool(amp[mode] >= min_share * max(amp.values()))
            out.setdefault(mode, {})[src] = r
    for mode in ("bounce", "roll"):
        out[mode]["eigen"] = eig.get(mode)
    out["wheel_hop"] = {k: v for k, v in eig.items() if k.startswith("wheel")}
    return out


def figure(res, name, outdir):
    t = np.asarray(res.data.t)
    m = np.asarray(res.data.meas) * 1e3
    yb = m + res.errors_before["residual"] * 1e3
    ya = m + res.errors_after["residual"] * 1e3
    paths = []
    for kind in ("fit", "residual"):
        fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
        for i, (ax, ch) in enumerate(zip(axes, D.CHANNELS, strict=True)):
            if kind == "fit":
                ax.plot(t, m[i], "k", lw=1.0, label="measured")
                ax.plot(t, yb[i], "C0", lw=0.8, label="base model")
                ax.plot(t, ya[i], "C3", lw=0.8, ls="--", label="final model")
            else:
                ax.plot(t, m[i] - yb[i], "C0", lw=0.7, label="measured - base")
                ax.plot(t, m[i] - ya[i], "C3", lw=0.7, label="measured - final")
            if res.data.onset_s is not None:
                ax.axvline(res.data.onset_s, color="0.6", lw=0.6, ls=":")
            ax.set_ylabel(f"{ch} [mm]")
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[0].set_title(f"{name}: {kind} (final: {', '.join(res.rig.effects) or 'base'}; "
                          "dotted: acquisition noise onset)", fontsize=9)
        axes[-1].set_xlabel("time [s]")
        fig.tight_layout()
        path = outdir / f"{Path(name).stem}_{kind}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(str(path.relative_to(outdir.parent.parent)))  # relative to the .md
    return paths


def run_file(path, added_mass_kg, figdir, log):
    rec = load_half_car_drop(path)
    data = D.drop_data(rec)
    roll = rec.meta.get("motion") == "roll"
    rig = D.HalfCarDropRig(added_mass_kg=added_mass_kg, fit_roll_inertia=roll)
    t0 = time.time()
    res = D.close_drop_loop(data, rig, progress=log)
    checks = {}
    if roll:  # the README inertia, for comparison with the fitted one
        f_readme, e_readme = D.fit_drop(D.HalfCarDropRig(added_mass_kg=added_mass_kg), data,
                                        res.split, n_starts=2)
        checks["readme_inertia_base"] = {
            "nrmse": {k: v for k, v in e_readme.items() if k != "residual"},
            "c_LH": f_readme.theta["c_LH"], "c_RH": f_readme.theta["c_RH"]}
        arm_rig = D.HalfCarDropRig(effects=res.rig.effects, added_mass_kg=added_mass_kg,
                                   fit_roll_inertia=True, fit_sensor_arm=True)
        f_arm, e_arm = min((D.fit_drop(arm_rig, data, res.split, n_starts=1,
                                       init=res.fit.theta | {"sensor_arm": d0})
                            for d0 in (0.75, 0.85)), key=lambda fe: fe[0].cost)
        f_ref = D.fit_drop(dataclasses.replace(arm_rig, fit_sensor_arm=False), data, res.split,
                           n_starts=1, init=res.fit.theta)[1]
        checks["sensor_arm"] = {"value": f_arm.theta["sensor_arm"],
                                "stderr": f_arm.stderr["sensor_arm"],
                                "nrmse_validation": e_arm["validation"]["combined"],
                                "nrmse_validation_at_0.75": f_ref["validation"]["combined"]}
    modes = {"base": modal_comparison(res.base_rig, res.base_fit.theta, data, res.split),
             "final": modal_comparison(res.rig, res.fit.theta, data, res.split)}
    return {"file": path.name, "meta": {k: v for k, v in rec.meta.items()},
            "artefact_lag_s": artefact_lag(rec, data.onset_s), "facts": data_facts(rec, data),
            "release_s": res.fit.theta["t_release"], "loop": res.report, "checks": checks,
            "modes": modes, "figures": figure(res, path.name, figdir),
            "wall_s": time.time() - t0}, res


def fmt(v, se=None, d=3):
    if v is None or not math.isfinite(v):
        return "n/a"
    s = f"{v:.{d}g}"
    return s if se is None else s + (f" ± {se:.2g}" if se is not None and math.isfinite(se)
                                     else " ± inf")


def par(step, k):
    p = step["parameters"].get(k)
    return (p["value"], p["stderr"] if p["stderr"] is not None else math.inf) if p else (None, None)


def mode_cell(md, mode):
    m = md[mode]
    e = m["eigen"] or {}
    ms, mr = m["measured"], m["model_response"]
    if not ms["excited"]:
        return f"{fmt(e.get('f_hz'))} Hz / ζ {fmt(e.get('zeta'), d=2)} (model); not excited"
    if ms["zeta"] > 0.94:
        return (f"{fmt(e.get('f_hz'))} Hz / ζ {fmt(e.get('zeta'), d=2)} (model); measured: no "
                "damped oscillation (fit at the ζ bound)")
    return (f"{fmt(e.get('f_hz'))} / {fmt(mr['f_hz'])} / {fmt(ms['f_hz'])} Hz; "
            f"ζ {fmt(e.get('zeta'), d=2)} / {fmt(mr['zeta'], d=2)} / {fmt(ms['zeta'], d=2)}")


def data_facts(rec, data):
    """Model-free numbers: unsprung / sprung peak-to-peak ratio per side (window from
    release to settling) and the 5-30 Hz spectral peak of the unsprung channels [Hz]."""
    from scipy.signal import butter, sosfiltfilt, welch

    t, out = np.asarray(rec.time_s), {}
    i = (t >= data.t_release0) & (t <= data.t_settle)
    sos = butter(4, [5.0, 30.0], "bandpass", fs=1.0 / rec.dt, output="sos")
    for side in ("LH", "RH"):
        s, u = (np.asarray(rec.channels[f"{k}_{side}"]) for k in ("sprung", "unsprung"))
        out[f"amplitude_ratio_{side}"] = float(np.ptp(u[i]) / np.ptp(s[i]))
        f, p = welch(sosfiltfilt(sos, u)[i], fs=1.0 / rec.dt, nperseg=min(8192, int(i.sum())))
        band = (f > 5.0) & (f < 30.0)
        out[f"unsprung_peak_hz_{side}"] = float(f[band][np.argmax(p[band])])
    n_end = int(round(0.5 / rec.dt))  # at rest: the tyres carry the weight, friction or not
    out["unsprung_final_m"] = float(np.mean([np.asarray(rec.channels[f"unsprung_{sd}"])[-n_end:]
                                             for sd in ("LH", "RH")]))
    # longest spell 0.05-0.8 s after release with the LH sprung station slower than 20 mm/s
    lh, rh = (savgol(np.asarray(rec.channels[c]), 251) for c in ("sprung_LH", "sprung_RH"))
    win = (t > data.t_release0 + 0.05) & (t < data.t_release0 + 0.8)
    idx = np.flatnonzero((np.abs(np.gradient(lh, t)) < 0.02) & win)
    if idx.size:
        run = max(np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1), key=len)
        a, b = run[0], run[-1] + 1
        out["lh_hold"] = {"after_release_s": float(t[a] - data.t_release0),
                          "duration_s": float(t[b - 1] - t[a]),
                          "lh_range_m": float(np.ptp(lh[a:b])),
                          "rh_range_m": float(np.ptp(rh[a:b]))}
    return out


def savgol(x, window):
    from scipy.signal import savgol_filter

    return savgol_filter(x, window, 2)


def findings(results, mass):
    """'What the data show': every number computed from the results."""
    fin = {r["file"]: r["loop"]["steps"][-1]["parameters"] for r in results}
    val = lambda f, k: fin[f][k]["value"] if k in fin[f] else math.nan
    ho = lambda r, w: r["loop"][f"nrmse_{w}"]["holdout"]["combined"]
    good = [r for r in results if ho(r, "after") < 0.3]
    bad = [r for r in results if ho(r, "after") >= 0.3]
    L = ["## What the data show", "",
         "| file | damper setting | c_LH | c_RH [N s/m] | F_c LH | F_c RH [N] | k_s_scale | "
         "k_t_scale | gain_unsprung | i_roll [kg m²] | hold-out NRMSE after |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    keys = ("c_LH", "c_RH", "f_coulomb_LH", "f_coulomb_RH", "k_s_scale", "k_t_scale",
            "gain_unsprung", "i_roll")
    for r in results:
        cells = " | ".join(fmt(val(r["file"], k), d=3) for k in keys)
        L.append(f"| {r['file']} | {r['meta'].get('damper_setting')} | {cells} | "
                 f"{ho(r, 'after'):.3f} |")
    L.append("")
    if good:
        names = ", ".join(r["file"] for r in good)
        cs = [val(r["file"], k) for r in good for k in ("c_LH", "c_RH")]
        fc = [val(r["file"], k) for r in good for k in ("f_coulomb_LH", "f_coulomb_RH")]
        c0 = [r["loop"]["steps"][0]["parameters"][k]["value"] for r in good
              for k in ("c_LH", "c_RH")]
        ratio = np.array(c0) / np.array(cs)
        L.append(f"- Damping ({names}: final hold-out NRMSE < 0.3): viscous c = {min(cs):.0f}–"
                 f"{max(cs):.0f} N s/m per side = {min(cs) / D.RIG['c_nominal']:.1f}–"
                 f"{max(cs) / D.RIG['c_nominal']:.1f} × the README's nominal 100 N s/m, plus "
                 f"Coulomb friction F_c = {np.nanmin(fc):.0f}–{np.nanmax(fc):.0f} N per side. "
                 f"The viscous-only base fits need {ratio.min():.1f}–{ratio.max():.1f} × that c, "
                 "because they must absorb the friction, and still cannot stop the motion the "
                 "way the data stop (abruptly; figures).")
        mean_c = {}
        for setting in sorted({r["meta"].get("damper_setting") for r in good}):
            fs = [r["file"] for r in good if r["meta"].get("damper_setting") == setting]
            mean_c[setting] = np.mean([val(f, k) for f in fs for k in ("c_LH", "c_RH")])
            L.append(f"  - {'undamped' if setting == 0 else f'damped_{setting}'}: c = "
                     f"{mean_c[setting]:.0f} N s/m (mean of both sides of {', '.join(fs)})")
        for setting in (k for k in mean_c if k and 0 in mean_c):
            L.append(f"  - damped_{setting} adds {mean_c[setting] - mean_c[0]:.0f} N s/m to the "
                     f"undamped files' c: the setting {setting} is not a damping in N s/m.")
        ks, kt, g = ([val(r["file"], k) for r in good] for k in keys[4:7])
        hop = [v["f_hz"] for r in good for v in r["modes"]["final"]["wheel_hop"].values()]
        rho = [r["facts"][f"amplitude_ratio_{s}"] for r in good for s in ("LH", "RH")]
        peak = [r["facts"][f"unsprung_peak_hz_{s}"] for r in good for s in ("LH", "RH")]
        k_s, k_t, m_u = D.RIG["k_s"], D.RIG["k_t"], D.RIG["m_unsprung"]
        kt_need = k_s * (1 - np.mean(rho)) / np.mean(rho)
        hz = lambda k: math.sqrt((k_s + k) / m_u) / (2 * math.pi)
        L.append(f"- Rig data: k_s = {np.mean(ks):.3f} ± {np.std(ks):.3f} × 20.5 kN/m, k_t = "
                 f"{np.mean(kt):.2f} ± {np.std(kt):.2f} × 147.2 kN/m, unsprung channels read "
                 f"{np.mean(g):.2f} ± {np.std(g):.2f} × the wheel motion (mean ± sd). With gain "
                 f"1, the measured unsprung/sprung peak-to-peak ratio {np.mean(rho):.3f} would "
                 f"need k_t = {kt_need / k_t:.1f} × README (quasi-static k_s/(k_s + k_t)), and the "
                 f"wheel hop would be at {hz(kt_need):.1f} Hz; the unsprung channels' 5–30 Hz "
                 f"peak is at {min(peak):.1f}–{max(peak):.1f} Hz and the fitted models put the "
                 f"hop at {min(hop):.1f}–{max(hop):.1f} Hz (README values: {hz(k_t):.1f} Hz). "
                 "Only a gain below 1 reconciles both.")
    rolls = [r for r in good if r["checks"]]
    for r in rolls:
        ck, f, m = r["checks"], r["file"], r["modes"]["final"]["roll"]
        arm = ck["sensor_arm"]
        i_fit = val(f, "i_roll")
        L.append(f"- Roll ({f}): i_roll = {i_fit:.1f} kg m² (README 82.7 = m L²/12 of a "
                 f"uniform beam of L = {math.sqrt(12 * D.RIG['i_roll'] / D.RIG['m_body']):.2f} m, "
                 f"the wheel track; {i_fit:.0f} kg m² is L = "
                 f"{math.sqrt(12 * i_fit / D.RIG['m_body']):.2f} m). Base hold-out NRMSE with the "
                 f"README inertia {ck['readme_inertia_base']['nrmse']['holdout']['combined']:.3f}"
                 f" vs {ho(r, 'before'):.3f} fitted. Roll frequency measured "
                 f"{fmt(m['measured']['f_hz'])} Hz vs model {fmt((m['eigen'] or {}).get('f_hz'))}"
                 f" Hz. Sprung sensor arm fitted: {fmt(arm['value'], arm['stderr'], 4)} m "
                 f"(validation NRMSE {arm['nrmse_validation']:.3f} vs "
                 f"{arm['nrmse_validation_at_0.75']:.3f} with the sensors at the ±0.75 m "
                 "stations).")
    lags = [v for r in results for v in (r["artefact_lag_s"] or {}).values()]
    spans = [r["loop"]["onset_s"] - r["release_s"] for r in results if r["loop"]["onset_s"]]
    if lags:
        L.append(f"- Acquisition artefact: each file is noise-free until an onset "
                 f"{min(spans):.2f}–{max(spans):.2f} s after release, where all four channels "
                 f"step; step / velocity = {1e3 * np.median(lags):.1f} ms (median; "
                 f"{1e3 * min(lags):.1f}–{1e3 * max(lags):.1f} ms over the moving channels): "
                 "the samples before the onset lag the later ones by that much. "
                 "acquisition_lag models it; its validation gain comes from that short span only.")
    for k, v in mass["files"].items():
        dev = abs(mass["bounce_frequency_hz"][k] - mass["f_ref_hz"]) / mass["f_ref_std_hz"]
        L.append(f"- Added mass ({k}): bounce frequency {dev:.1f} sd from the files without "
                 f"mass, M = {v['m_est_kg']:.0f} ± {v['sigma_kg']:.0f} kg: '100' read as 100 "
                 f"{v['unit']} ({v['added_mass_kg']:.3g} kg).")
        ref = [r["file"] for r in results if r["file"] not in mass["files"]]
        u_end = {r["file"]: r["facts"]["unsprung_final_m"] for r in results}
        u_off = u_end.get
        if ref and good:
            du = u_off(k) - np.mean([u_off(f) for f in ref])
            sd = np.std([u_off(f) for f in ref], ddof=1) if len(ref) > 1 else math.nan
            kt_g = np.mean([val(r["file"], "k_t_scale") / val(r["file"], "gain_unsprung")
                            for r in good]) * D.RIG["k_t"]
            m_static = -2.0 * du * kt_g / D.RIG["g"]
            L.append(f"  - static check: its unsprung readings at rest (last 0.5 s, mean of "
                     "both sides; at rest the tyres carry the whole weight whatever friction "
                     "holds) "
                     f"differ by {1e3 * du:+.3f} mm from the other files' mean (sd "
                     f"{1e3 * sd:.3f} mm); as a tyre load (fitted k_t / gain) that is "
                     f"{m_static:.0f} kg, {abs(m_static - v['m_est_kg']) / v['sigma_kg']:.1f} "
                     "sigma from the frequency estimate (100 kg would lower them by "
                     f"{1e3 * 50 * D.RIG['g'] / kt_g:.2f} mm, 100 lb by "
                     f"{1e3 * 22.68 * D.RIG['g'] / kt_g:.2f} mm); a moved sensor zero "
                     "would look the same.")
    for r in bad:
        h = r["facts"].get("lh_hold")
        hold = (f" {1e3 * h['after_release_s']:.0f} ms after release the LH sprung station "
                f"stops for {1e3 * h['duration_s']:.0f} ms (it moves {1e3 * h['lh_range_m']:.1f}"
                f" mm) while the RH one moves {1e3 * h['rh_range_m']:.1f} mm: the body turns "
                "about a held LH station, which no candidate (and no linear damper) "
                "reproduces; the fitted parameters of this file are not meaningful."
                if h and h["rh_range_m"] > 5 * h["lh_range_m"] else "")
        L.append(f"- Not explained: {r['file']} (hold-out NRMSE {ho(r, 'after'):.2f} after "
                 f"{', '.join(r['loop']['effects_added']) or 'no effect'}).{hold}")
    return L + [""]


def markdown(results, mass, wall):
    L = ["# Half-car drop rig: identification report", "",
         "Generated by `scripts/half_car_drop_report.py` (model and method: "
         "`trackjax/identify/drop.py`). Data: `../shared/data/half_car_rig/` "
         "(DARKMOONlite/DS-C_B-Half-Car-Rig-Analysis @ 163ffdd, validation only). "
         f"Run time {wall:.0f} s on {platform.machine()} CPU ({os.cpu_count()} cores, shared "
         "with other jobs), jax float64.", "",
         "Model: linear 4-DOF half car (bounce, roll, two wheels) about static equilibrium, "
         "README masses and stiffnesses; free response from the measured rest state at "
         "release (velocities 0). Base fit: c_LH, c_RH, release time, four sensor zeros, "
         "and rig-data checks k_s_scale, k_t_scale, gain_unsprung (and i_roll on roll "
         "files). Weights 1/var per channel (each channel's NRMSE counts equally). Split: "
         "10 contiguous time segments, interleaved 60/20/20 train/validation/hold-out; "
         "effects chosen on validation NRMSE + BIC (rank_candidates, dBIC < -10 and > 2 % "
         "improvement); hold-out only reported. NRMSE = RMS(residual)/RMS(measured - mean) "
         "per channel; 'combined' = RMS over the four channels.", "",
         "## Summary", "",
         "| file | c_LH [N s/m] | c_RH [N s/m] | effects added | hold-out NRMSE "
         "before → after (combined) | bounce f: eig / model resp. / measured; ζ | roll |",
         "|---|---|---|---|---|---|---|"]
    for r in results:
        s0, s1 = r["loop"]["steps"][0], r["loop"]["steps"][-1]
        cl = fmt(*par(s0, "c_LH")) + " → " + fmt(*par(s1, "c_LH"))
        cr = fmt(*par(s0, "c_RH")) + " → " + fmt(*par(s1, "c_RH"))
        nb = r["loop"]["nrmse_before"]["holdout"]["combined"]
        na = r["loop"]["nrmse_after"]["holdout"]["combined"]
        eff = ", ".join(r["loop"]["effects_added"]) or "—"
        eff += " (model fails)" if r["loop"]["nrmse_after"]["holdout"]["combined"] >= 0.3 else ""
        L.append(f"| {r['file']} | {cl} | {cr} | {eff}"
                 f" | {nb:.3f} → {na:.3f} | {mode_cell(r['modes']['final'], 'bounce')} | "
                 f"{mode_cell(r['modes']['final'], 'roll')} |")
    L += ["", "c: base fit → final model, ± 1-sigma (least-squares stderr from J^T J; optimistic by about "
          "sqrt(n/n_eff) because the residuals are strongly correlated). Modes of the final "
          "model: eigenvalues of its linear part / a damped sinusoid fitted to the model's "
          "response / the same fit to the measured signal (from 0.3 s after release to "
          "settling), so friction shows as extra equivalent ζ in the last two.", ""]
    L += ["## Added mass (`mass100`)", ""]
    for k, v in mass["files"].items():
        L.append(f"- {k}: measured bounce frequency {mass['bounce_frequency_hz'][k]:.4f} Hz "
                 f"vs {mass['f_ref_hz']:.4f} ± {mass['f_ref_std_hz']:.4f} Hz (mean ± sd of "
                 f"the files without added mass) → M = {v['m_est_kg']:.1f} ± "
                 f"{v['sigma_kg']:.1f} kg. Readings of '100': 100 kg ({v['z']['kg']:.1f} "
                 f"sigma away), 100 lb = 45.4 kg ({v['z']['lb']:.1f} sigma), 100 g "
                 f"({v['z']['g']:.1f} sigma): chosen **{v['unit']}** → added mass "
                 f"{v['added_mass_kg']:.3g} kg at the body centre.")
    L += ["", "Per-file bounce frequencies [Hz]: " + ", ".join(
        f"{k} {f:.4f}" for k, f in mass["bounce_frequency_hz"].items()), ""]
    L += findings(results, mass)
    for r in results:
        L += file_section(r)
    return "\n".join(L) + "\n"


def file_section(r):
    lp, m = r["loop"], r["meta"]
    s0, s1 = lp["steps"][0], lp["steps"][-1]
    L = [f"## {r['file']}", "",
         f"Lift {m.get('lift')} ({m.get('motion')}), damper setting {m.get('damper_setting')}"
         f", added mass label {m.get('added_mass')} ({lp['added_mass_kg']:.3g} kg used). "
         f"Release at {r['release_s']:.4f} s (fitted); settles at {lp['t_settle']:.2f} s; "
         f"acquisition noise onset {fmt(lp['onset_s'], d=4)} s; {lp['n_samples']} samples "
         f"per channel at 250 Hz. Loop wall time {r['wall_s']:.0f} s.", "",
         "| parameter | base | final |", "|---|---|---|"]
    for k in s1["parameters"]:
        b = s0["parameters"].get(k)
        f = s1["parameters"][k]
        unit = f" [{f['unit']}]" if f["unit"] else ""
        L.append(f"| {k}{unit} | {fmt(b['value'], b['stderr'] or math.inf, 4) if b else '—'} "
                 f"| {fmt(f['value'], f['stderr'] or math.inf, 4)} |")
    L += ["", "| NRMSE | " + " | ".join(D.CHANNELS) + " | combined |",
          "|---|" + "---|" * 5]
    for when, key in (("before", "nrmse_before"), ("after", "nrmse_after")):
        for part in ("train", "validation", "holdout"):
            e = lp[key][part]
            L.append(f"| {part} {when} | " + " | ".join(f"{e[c]:.3f}" for c in D.CHANNELS)
                     + f" | {e['combined']:.3f} |")
    L += ["", "Steps of the loop (rank_candidates says 'hold-out'; here that is the "
          "validation set):"]
    for st in lp["steps"]:
        L.append(f"- {st['note']}")
        for c in st.get("candidates") or []:
            L.append(f"  - candidate {c['name']}: {c['reason']}"
                     + (" — qualifies" if c["qualifies"] else ""))
    if r["artefact_lag_s"]:
        L += ["", "Acquisition artefact: step at the noise onset / channel velocity = "
              + ", ".join(f"{c} {1e3 * v:.2f} ms" for c, v in r["artefact_lag_s"].items())
              + " (the samples before the onset lag the later ones)."]
    L += ["", "Modes (eigen / model response / measured):"]
    for when in ("base", "final"):
        md = r["modes"][when]
        hop = ", ".join(f"{v['f_hz']:.2f} Hz ζ {v['zeta']:.3f}" for v in md["wheel_hop"].values())
        L.append(f"- {when}: bounce {mode_cell(md, 'bounce')}; roll {mode_cell(md, 'roll')}; "
                 f"wheel hop (model) {hop}")
    if r["checks"]:
        ck = r["checks"]
        ri = ck["readme_inertia_base"]
        L += ["", f"Checks: base fit with the README roll inertia 82.7 kg m²: combined NRMSE "
              f"train / validation / hold-out {ri['nrmse']['train']['combined']:.3f} / "
              f"{ri['nrmse']['validation']['combined']:.3f} / "
              f"{ri['nrmse']['holdout']['combined']:.3f} (c_LH {ri['c_LH']:.3g}, c_RH "
              f"{ri['c_RH']:.3g} N s/m), against "
              f"{lp['nrmse_before']['train']['combined']:.3f} / "
              f"{lp['nrmse_before']['validation']['combined']:.3f} / "
              f"{lp['nrmse_before']['holdout']['combined']:.3f} with i_roll fitted. "
              f"Sprung sensor arm fitted with the final model: "
              f"{fmt(ck['sensor_arm']['value'], ck['sensor_arm']['stderr'], 4)} m "
              f"(validation NRMSE {ck['sensor_arm']['nrmse_validation']:.3f})."]
    L += ["", "Remaining structure (final model, per channel):"]
    for c, txt in s1["diagnosis"].items():
        L.append(f"- {c}: {txt}")
    last = (s1.get("candidates") or [None])[0]
    L += ["", "Outcome: " + (f"no further candidate qualifies; best tried {last['name']}: "
                             f"{last['reason']}" if last else lp["outcome"]), ""]
    L += [f"![{Path(p).stem}]({p})" for p in r["figures"]] + [""]
    return L


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "half_car_rig")
    ap.add_argument("--out", type=Path, default=REPO / "docs")
    ap.add_argument("--files", nargs="*", default=None)
    ap.add_argument("--from-json", action="store_true",
                    help="rewrite the .md from an existing .json (no fitting)")
    a = ap.parse_args(argv)
    if a.from_json:
        js = json.loads((a.out / "half_car_rig.json").read_text())
        for r in js["files"]:  # model-free numbers are cheap: (re)compute them
            rec = load_half_car_drop(a.data / r["file"])
            r["facts"] = data_facts(rec, D.drop_data(rec))
            r["artefact_lag_s"] = artefact_lag(rec, r["loop"]["onset_s"])
        write_json(a.out / "half_car_rig.json", js, indent=1)
        (a.out / "half_car_rig.md").write_text(markdown(js["files"], js["added_mass"],
                                                        js["wall_s"]))
        return 0
    files = sorted(a.data.glob("*.lvm")) if a.data.is_dir() else []
    if a.files:
        files = [f for f in files if f.name in a.files]
    if not files:
        print(f"half_car_drop_report: no .lvm files in {a.data}; nothing to do (the measured "
              "data are not part of the repository)")
        return 0
    t0 = time.time()
    figdir = a.out / "figures" / "half_car"
    figdir.mkdir(parents=True, exist_ok=True)
    recs = {f.name: load_half_car_drop(f) for f in files}
    datas = {k: D.drop_data(r) for k, r in recs.items()}
    mass = decide_added_mass(datas, {k: r.meta for k, r in recs.items()})
    print(json.dumps(json_ready(mass), indent=1))
    results = []
    for f in files:
        m = mass["files"].get(f.name, {}).get("added_mass_kg", 0.0)
        print(f"== {f.name} (added mass {m:.3g} kg)", flush=True)
        r, _ = run_file(f, m, figdir, lambda s: print("  " + s, flush=True))
        results.append(r)
        print(f"   done in {r['wall_s']:.0f} s: effects {r['loop']['effects_added']}", flush=True)
    wall = time.time() - t0
    out = {"generated_by": "scripts/half_car_drop_report.py", "wall_s": wall,
           "machine": f"{platform.machine()} {platform.processor()}", "python": sys.version,
           "jax": jax.__version__, "added_mass": mass, "files": results}
    write_json(a.out / "half_car_rig.json", out, indent=1)
    (a.out / "half_car_rig.md").write_text(markdown(results, mass, wall))
    print(f"wrote {a.out / 'half_car_rig.md'} and .json in {wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
