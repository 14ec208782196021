"""Seed 000 (Solomon & Padmanabhan 2011): sinusoidal inputs and ride comfort, qualitatively.

The seed-000 text we have is truncated after the introduction: the abstract says the
validated hydro-gas model (polytropic gas spring, orifice conductance) was put in an in-plane
model and run "for sinusoidal inputs of different wavelengths, amplitudes and vehicle
speeds", then used to study "the influence of suspension parameters on the ride comfort";
none of its numbers, figures or vehicle data are available. So this study makes the same
kind of runs on our estimate of such a vehicle (preset ``solomon2011_vehicle``: ~58 t,
7 road-wheel stations, seed-001 HPS unit with an orifice-equivalent tube; every number is
an estimate, see the preset) and compares only qualitatively.

Runs (trackjax/vehicles/inplane.py, RK4 at dt = 1 ms, first ``settle`` s discarded; one
jit(vmap) over all runs, each with its own parameters and road input):

* grid: sinusoids z = A sin(2 pi x / lambda) (road.sinusoid_profile, every wheel on the
  sine from t = 0) for wavelengths x amplitudes x speeds at the nominal design; the
  excitation frequency is f = v / lambda. Reported: RMS hull (CG) acceleration vs speed,
  and the "frequency response" RMS hull acceleration / amplitude vs f (for a linear
  vehicle one curve for all amplitudes; the spread between amplitudes measures the
  nonlinearity of the gas spring, orifice and lift-off);
* comfort: charge pressure p0 x tube diameter d at three excitations (low, mid, high f):
  ISO 2631-1 Wk-weighted RMS and absorbed power (Lee-Pradko, trackjax.metrics) of the
  vertical acceleration at the driver station;
* linear modes: eigenvalues of jax.jacfwd of the vector field at rest, seal friction off
  (its smoothed sign would read as a huge viscous term at zero velocity).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from trackjax._struct import replace
from trackjax.metrics import absorbed_power, wk_weighted_rms
from trackjax.road import RoadInput, sinusoid_profile
from trackjax.simulate import simulate
from trackjax.stepsize import check_step
from trackjax.studies.seed001 import (
    DIVERGED_ACC,
    LIFT_GAP_M,
    _sharded,
    static_vs_p0,
    use_all_cores,
)
from trackjax.vehicles.inplane import (
    InplaneModel,
    InplaneState,
    inplane_inputs,
    inplane_preset,
)

PRESET = "solomon2011_vehicle"
MODEL = InplaneModel()
OUTPUTS = ("hull_acc", "driver_acc", "z", "pitch", "stroke_dyn", "gap")


@dataclasses.dataclass(frozen=True)
class Config:
    """Sizes: wavelengths [m], amplitudes [m], speeds [km/h], p0 [MPa], d [mm], times [s].

    comfort_cases: (speed [km/h], wavelength [m], amplitude [m]) of the comfort sweep.
    """

    duration: float = 10.0
    settle: float = 3.0
    dt: float = 1e-3
    save_every: int = 2
    dx: float = 0.02
    batch: int = 32
    wavelengths: tuple = (1.0, 2.0, 4.0, 8.0, 16.0)
    amplitudes: tuple = (0.01, 0.025, 0.05)
    speeds_kmh: tuple = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
    p0_mpa: tuple = (4.0, 6.0, 8.5, 11.0, 14.0)
    d_mm: tuple = (4.0, 6.0, 8.0, 12.0, 16.0)
    comfort_cases: tuple = ((30.0, 8.0, 0.025), (30.0, 2.0, 0.025), (40.0, 1.0, 0.01))

    def validate(self):
        if not 0 <= self.settle < self.duration:
            raise ValueError(f"settle = {self.settle} s; allowed: [0, duration = {self.duration})")
        if int(round(self.duration / self.dt)) % self.save_every:
            raise ValueError(f"save_every = {self.save_every} must divide the number of steps")
        return self


def small_config(**kw) -> Config:
    """Tiny size (tests): 2 s, 2 x 1 x 2 grid, 2 x 2 comfort sweep at one excitation."""
    base = dict(duration=2.0, settle=0.5, batch=4, wavelengths=(2.0, 8.0), amplitudes=(0.025,),
                speeds_kmh=(20.0, 40.0), p0_mpa=(6.0, 11.0), d_mm=(6.0, 12.0),
                comfort_cases=((30.0, 2.0, 0.025),))
    return Config(**(base | kw)).validate()


def _nominal(params):
    u = params.suspension.unit
    return float(u.p0) / 1e6, float(u.tube_diameter) * 1e3


def runs(cfg: Config, params) -> list[dict]:
    p0, d = _nominal(params)
    out = [dict(kind="grid", speed_kmh=v, wavelength=lam, amplitude=a, p0_mpa=p0, d_mm=d)
           for lam in cfg.wavelengths for a in cfg.amplitudes for v in cfg.speeds_kmh]
    out += [dict(kind="comfort", speed_kmh=v, wavelength=lam, amplitude=a, p0_mpa=pp, d_mm=dd)
            for (v, lam, a) in cfg.comfort_cases for pp in cfg.p0_mpa for dd in cfg.d_mm]
    return out


def _inputs(params, run, cfg: Config):
    x = np.asarray(params.stations, dtype=float)
    v = run["speed_kmh"] / 3.6
    n = int(round(cfg.duration / cfg.dt))
    length = v * cfg.duration + float(x[0] - x[-1]) + 5 * cfg.dx
    z = sinusoid_profile(length, cfg.dx, run["wavelength"], run["amplitude"])
    return inplane_inputs(params, z, cfg.dx, v, cfg.dt, n)


def _one(base, theta, u, k0, dt, save_every):
    p = replace(base, {"suspension.unit.p0": theta[0], "suspension.unit.tube_diameter": theta[1]})
    o = simulate(MODEL, p, u, dt, outputs=OUTPUTS, save_every=save_every).out
    h = dt * save_every

    def rms(x):
        return jnp.sqrt(jnp.mean(x[k0:] ** 2, axis=0))

    z = o["z"][k0:]
    return {
        "hull_acc_rms": rms(o["hull_acc"]), "driver_acc_rms": rms(o["driver_acc"]),
        "driver_wk_rms": wk_weighted_rms(o["driver_acc"], h, k0),
        "driver_ap": absorbed_power(o["driver_acc"], h, k0),
        "z_rms": jnp.sqrt(jnp.mean((z - jnp.mean(z)) ** 2)),
        "pitch_rms": jnp.sqrt(jnp.mean((o["pitch"][k0:] - jnp.mean(o["pitch"][k0:])) ** 2)),
        "stroke_rms": jnp.max(rms(o["stroke_dyn"])),
        "lift_fraction": jnp.max(jnp.mean(o["gap"][k0:] > LIFT_GAP_M, axis=0)),
        "peak_acc": jnp.max(jnp.abs(o["hull_acc"])),
    }


@functools.partial(jax.jit, static_argnames=("k0", "dt", "save_every"))
def _kernel(base, theta, u, k0, dt, save_every):
    return jax.vmap(lambda th, uu: _one(base, th, uu, k0, dt, save_every))(theta, u)


@jax.jit
def rest_jacobian(params):
    """d(vector field)/d(state) at the static equilibrium on level ground (flat state in
    InplaneState order: z, vz, theta, vtheta, w (N), vw (N), span_u, span_v)."""
    prep = MODEL.prepare(params)
    st = prep.static
    zero = jnp.zeros_like(st.z)
    y0 = InplaneState(z=st.z, vz=zero, theta=st.theta, vtheta=zero, w=st.w,
                      vw=jnp.zeros_like(st.w), span_u=zero, span_v=zero)
    u = RoadInput(jnp.zeros_like(st.w), jnp.zeros_like(st.w))
    flat, unravel = ravel_pytree(y0)

    def f(v):
        return ravel_pytree(MODEL.vector_field(0.0, unravel(v), (prep, u)))[0]

    return jax.jacfwd(f)(flat)


def linear_modes(params) -> list[dict]:
    """Damped modes of the linearisation at rest, seal friction off: f [Hz], zeta, kind."""
    p = replace(params, {"suspension.unit.f_piston": 0.0, "suspension.unit.f_rod": 0.0})
    nw = p.n_wheels
    lam, vec = np.linalg.eig(np.asarray(rest_jacobian(p)))
    half = 0.5 * float(np.ptp(np.asarray(p.stations)))
    pos = np.r_[0, 2, 4:4 + nw, 4 + 2 * nw]  # z, theta, w_i, span_u
    out = []
    for i in sorted(np.flatnonzero(lam.imag > 1e-6), key=lambda i: abs(lam[i])):
        amp = np.abs(vec[pos, i])
        amp[1] *= half
        j = int(np.argmax(amp))
        kind = "bounce" if j == 0 else "pitch" if j == 1 else (
            "track span" if j == len(pos) - 1 else f"wheel {j - 1}")
        out.append({"kind": kind, "f_hz": float(abs(lam[i]) / (2 * np.pi)),
                    "zeta": float(-lam[i].real / abs(lam[i]))})
    return out


def run(config: Config | None = None, progress=print, all_cores=True) -> dict:
    """Every sinusoid run of ``config``; JSON-ready dict (all_cores as seed001.run)."""
    cfg = (config or Config()).validate()
    n_dev = use_all_cores() if all_cores else len(jax.devices())
    batch = cfg.batch + (-cfg.batch) % n_dev
    base = inplane_preset(PRESET)
    t0 = time.time()
    rs = runs(cfg, base)
    flat = jnp.zeros((3, base.n_wheels), dtype=jnp.result_type(float))
    for p0, d in sorted({(r["p0_mpa"], r["d_mm"]) for r in rs}):  # the boundary dt check
        check_step(MODEL, replace(base, {
            "suspension.unit.p0": p0 * 1e6,
            "suspension.unit.tube_diameter": d * 1e-3,
        }),
                   RoadInput(flat, flat), cfg.dt)
    k0 = int(round(cfg.settle / (cfg.dt * cfg.save_every)))
    progress(f"seed000: {len(rs)} sinusoid runs of {cfg.duration:g} s, {n_dev} device(s)")
    results = []
    for b0 in range(0, len(rs), batch):
        chunk = rs[b0:b0 + batch]
        full = chunk + [chunk[-1]] * (batch - len(chunk))
        us = [_inputs(base, r, cfg) for r in full]
        u = RoadInput(np.stack([np.asarray(x.q) for x in us]),
                      np.stack([np.asarray(x.qdot) for x in us]))
        theta = jnp.asarray([[r["p0_mpa"] * 1e6, r["d_mm"] * 1e-3] for r in full])
        m = _kernel(base, _sharded(theta), _sharded(u), k0, cfg.dt, cfg.save_every)
        m = {k: np.asarray(v) for k, v in m.items()}
        for i, r in enumerate(chunk):
            vals = {k: float(v[i]) for k, v in m.items()}
            ok = all(math.isfinite(x) for x in vals.values()) and vals["peak_acc"] < DIVERGED_ACC
            results.append(r | vals | {"f_hz": r["speed_kmh"] / 3.6 / r["wavelength"], "ok": ok})
        progress(f"  batch {b0 // batch + 1}/{math.ceil(len(rs) / batch)} "
                 f"({time.time() - t0:.0f} s)")
    p0, d = _nominal(base)
    return {"config": dataclasses.asdict(cfg), "runs": results, "modes": linear_modes(base),
            "nominal": {"p0_mpa": p0, "d_mm": d}, "wall_s": time.time() - t0, "devices": n_dev,
            "static_vs_p0": static_vs_p0(base, cfg.p0_mpa)}


# ----------------------------------------------------------------------------- report
def _grid(res, **sel):
    return [r for r in res["runs"] if r["kind"] == "grid"
            and all(abs(r[k] - v) < 1e-9 for k, v in sel.items())]


def findings(res) -> list[str]:
    """Qualitative statements computed from the runs (each with its numbers)."""
    cfg = res["config"]
    out = []
    modes = [m for m in res["modes"] if m["kind"] in ("bounce", "pitch")]
    wheel = [m["f_hz"] for m in res["modes"] if m["kind"].startswith("wheel")]
    out.append("Linear modes at rest (seal friction off): " + ", ".join(
        f"{m['kind']} {m['f_hz']:.2f} Hz (zeta {m['zeta']:.2f})" for m in modes[:2])
        + (f"; wheel modes {min(wheel):.1f}-{max(wheel):.1f} Hz." if wheel else "."))
    a_mid = cfg["amplitudes"][len(cfg["amplitudes"]) // 2]
    for lam in cfg["wavelengths"]:
        rs = sorted(_grid(res, wavelength=lam, amplitude=a_mid), key=lambda r: r["speed_kmh"])
        if len(rs) < 2:
            continue
        acc = [r["hull_acc_rms"] for r in rs]
        k = int(np.argmax(acc))
        out.append(f"lambda = {lam:g} m, A = {a_mid * 1e3:g} mm: RMS hull acceleration "
                   f"{acc[0]:.3g} m/s^2 at {rs[0]['speed_kmh']:g} km/h -> {acc[-1]:.3g} at "
                   f"{rs[-1]['speed_kmh']:g} km/h, largest {acc[k]:.3g} at {rs[k]['speed_kmh']:g} "
                   f"km/h (f = {rs[k]['f_hz']:.2f} Hz)"
                   + ("" if all(r["ok"] for r in rs) else " (some runs diverged)") + ".")
    g = [r for r in res["runs"] if r["kind"] == "grid" and r["ok"]]
    if g and len(cfg["amplitudes"]) > 1:
        f_all = np.array([r["f_hz"] for r in g])
        gain = np.array([r["hull_acc_rms"] / (r["amplitude"] / math.sqrt(2)) for r in g])
        amps = np.array([r["amplitude"] for r in g])
        lo, hi = amps == min(cfg["amplitudes"]), amps == max(cfg["amplitudes"])
        if lo.any() and hi.any():
            fl, fh = f_all[lo], f_all[hi]
            common = [f for f in fl if np.any(np.isclose(fh, f))]
            ratio = [gain[hi][np.isclose(fh, f)][0] / gain[lo][np.isclose(fl, f)][0]
                     for f in common]
            out.append(f"Nonlinearity: acceleration gain (RMS acc / RMS road) at A = "
                       f"{max(cfg['amplitudes']) * 1e3:g} mm over A = "
                       f"{min(cfg['amplitudes']) * 1e3:g}"
                       f" mm, same f: median {np.median(ratio):.2f} (range {min(ratio):.2f}-"
                       f"{max(ratio):.2f}); a linear vehicle gives 1.")
    same_f = []
    for a in cfg["amplitudes"]:
        by_f = {}
        for r in g:
            if r["amplitude"] == a:
                by_f.setdefault(round(r["f_hz"], 6), []).append(r)
        same_f += [(max(x["hull_acc_rms"] for x in rs) / min(x["hull_acc_rms"] for x in rs),
                    k, a, sorted(x["wavelength"] for x in rs))
                   for k, rs in by_f.items() if len(rs) > 1]
    if same_f:
        q, f, a, lams = max(same_f)
        out.append(f"Wavelength filtering: at the same excitation frequency, different "
                   f"wavelengths give RMS hull accelerations up to {q:.1f}x apart (f = {f:.2f} Hz, "
                   f"A = {a * 1e3:g} mm, lambda = {', '.join(f'{x:g}' for x in lams)} m): the "
                   "wheel stations (0.8 m apart) see the road with wavelength-dependent phases.")
    for v, lam, a in cfg["comfort_cases"]:
        rs = [r for r in res["runs"] if r["kind"] == "comfort" and abs(r["speed_kmh"] - v) < 1e-9
              and abs(r["wavelength"] - lam) < 1e-9 and abs(r["amplitude"] - a) < 1e-9 and r["ok"]]
        if not rs:
            continue
        best = min(rs, key=lambda r: r["driver_wk_rms"])
        worst = max(rs, key=lambda r: r["driver_wk_rms"])
        dd = sorted({r["d_mm"] for r in rs})
        pp = sorted({r["p0_mpa"] for r in rs})
        by_d = [np.mean([r["driver_wk_rms"] for r in rs if r["d_mm"] == x]) for x in dd]
        by_p = [np.mean([r["driver_wk_rms"] for r in rs if r["p0_mpa"] == x]) for x in pp]
        out.append(
            f"Comfort at {v:g} km/h, lambda = {lam:g} m, A = {a * 1e3:g} mm (f = "
            f"{v / 3.6 / lam:.2f} Hz): driver Wk RMS {best['driver_wk_rms']:.3g} m/s^2 (p0 = "
            f"{best['p0_mpa']:g} MPa, d = {best['d_mm']:g} mm) to {worst['driver_wk_rms']:.3g} "
            f"(p0 = {worst['p0_mpa']:g}, d = {worst['d_mm']:g}); mean over p0 vs d: "
            + ", ".join(f"{x:g} mm {y:.3g}" for x, y in zip(dd, by_d, strict=True))
            + "; mean over d vs p0: "
            + ", ".join(f"{x:g} MPa {y:.3g}" for x, y in zip(pp, by_p, strict=True))
            + f"; absorbed power {min(r['driver_ap'] for r in rs):.3g}-"
              f"{max(r['driver_ap'] for r in rs):.3g} W.")
    return out


COMPARISON = """\
* Seed 000 (abstract): hydro-gas units are non-linear (polytropic gas, orifice
  conductance). Ours: the acceleration gain depends on the amplitude at the same frequency
  (the nonlinearity finding above): orifice damping grows with flow, the gas spring
  stiffens with stroke, and wheels lift off at large amplitude and frequency.
* Seed 000 (abstract): the response to sinusoids depends on wavelength, amplitude and
  speed. Ours: RMS hull acceleration follows the excitation frequency v/lambda, with peaks
  near the pitch and bounce modes (about 0.8-1.1 Hz) and a rise again above ~5 Hz towards
  the wheel and track modes, but also the wavelength itself (the wheel-spacing filter in
  the findings); at a fixed wavelength it is not monotone in speed.
* Seed 000 (abstract): suspension parameters change ride comfort. Ours: the orifice
  (tube diameter) is the dominant parameter and its best value depends on the excitation:
  a small tube (more damping) is best at the body resonance (~1 Hz), a large one above the
  body modes (4-11 Hz), the classical damping compromise. The charge pressure moves the
  body resonance (near 1 Hz comfort changes several-fold with p0, a detuning effect, not a
  trend); above the body modes it matters little until it exceeds the static gas pressure
  (14 MPa here, table below): the unit then rests on its rebound stop and every excitation
  gets worse.
* What we cannot check: seed 000's numbers, its APG-course validation and its vehicle."""


def markdown(res) -> str:
    cfg = res["config"]
    n_div = sum(not r["ok"] for r in res["runs"])
    lines = [
        "# Seed 000: sinusoidal inputs and ride comfort (qualitative)",
        "",
        f"Generated by `trackjax reproduce seed000` (trackjax/studies/seed000.py): "
        f"{len(res['runs'])} runs of {cfg['duration']:g} s (first {cfg['settle']:g} s "
        f"discarded), RK4 at {cfg['dt'] * 1e3:g} ms, wall time {res['wall_s']:.0f} s on "
        f"{res['devices']} CPU device(s); {n_div} run(s) diverged (left out).",
        "",
        "**What can be compared.** The seed-000 text available to us stops after the "
        "introduction and nomenclature: it states that sinusoidal inputs of several "
        "wavelengths, amplitudes and speeds were simulated and that the influence of the "
        "suspension parameters on ride comfort was studied, but none of the paper's vehicle "
        "data, figures or numbers are in the text. The vehicle here is our estimate "
        "(`solomon2011_vehicle`, all values marked as estimates in the preset), so the "
        "comparison is qualitative only: the kinds of dependence, not values.",
        "",
        f"Nominal design: p0 = {res['nominal']['p0_mpa']:g} MPa, orifice-equivalent tube "
        f"d = {res['nominal']['d_mm']:g} mm. Driver station 2.6 m ahead of the CG.",
        "",
        "## Findings",
        "",
    ]
    lines += [f"* {s}" for s in findings(res)]
    lines += ["", "## Qualitative comparison with seed 000", "", COMPARISON, "",
              "Static state vs charge pressure (level ground, front to rear wheel):", "",
              "| p0 [MPa] | static stroke [mm] | gas pressure [MPa] |", "|---|---|---|"]
    for row in res.get("static_vs_p0", []):
        lines.append(f"| {row['p0_mpa']:g} | {', '.join(f'{v:.0f}' for v in row['stroke_mm'])}"
                     f" | {', '.join(f'{v:.1f}' for v in row['gas_pressure_mpa'])} |")
    lines += ["", "## RMS hull acceleration [m/s^2] at the nominal design", ""]
    for a in cfg["amplitudes"]:
        lines += [f"A = {a * 1e3:g} mm:", "",
                  "| lambda [m] | " + " | ".join(f"{v:g} km/h" for v in cfg["speeds_kmh"]) + " |",
                  "|---|" + "---|" * len(cfg["speeds_kmh"])]
        for lam in cfg["wavelengths"]:
            cells = []
            for v in cfg["speeds_kmh"]:
                r = _grid(res, wavelength=lam, amplitude=a, speed_kmh=v)
                cells.append(f"{r[0]['hull_acc_rms']:.3g}" if r and r[0]["ok"] else "div.")
            lines.append(f"| {lam:g} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Comfort sweep: driver Wk RMS [m/s^2] / absorbed power [W]", ""]
    for v, lam, a in cfg["comfort_cases"]:
        lines += [f"{v:g} km/h, lambda = {lam:g} m, A = {a * 1e3:g} mm "
                  f"(f = {v / 3.6 / lam:.2f} Hz):",
                  "", "| p0 [MPa] \\ d [mm] | " + " | ".join(f"{d:g}" for d in cfg["d_mm"]) + " |",
                  "|---|" + "---|" * len(cfg["d_mm"])]
        for p in cfg["p0_mpa"]:
            cells = []
            for d in cfg["d_mm"]:
                r = [x for x in res["runs"] if x["kind"] == "comfort" and x["p0_mpa"] == p
                     and x["d_mm"] == d and x["speed_kmh"] == v and x["wavelength"] == lam]
                cells.append(f"{r[0]['driver_wk_rms']:.3g} / {r[0]['driver_ap']:.3g}"
                             if r and r[0]["ok"] else "div.")
            lines.append(f"| {p:g} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Linear modes (seal friction off)", "", "| mode | f [Hz] | zeta |",
              "|---|---|---|"]
    lines += [f"| {m['kind']} | {m['f_hz']:.2f} | {m['zeta']:.3f} |" for m in res["modes"]]
    lines.append("")
    return "\n".join(lines)


def figures(res, outdir: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    cfg = res["config"]
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    a_mid = cfg["amplitudes"][len(cfg["amplitudes"]) // 2]
    for lam in cfg["wavelengths"]:
        rs = sorted([r for r in _grid(res, wavelength=lam, amplitude=a_mid) if r["ok"]],
                    key=lambda r: r["speed_kmh"])
        axes[0].plot([r["speed_kmh"] for r in rs], [r["hull_acc_rms"] for r in rs], "o-",
                     ms=3, label=f"lambda {lam:g} m")
    axes[0].set_xlabel("speed [km/h]")
    axes[0].set_ylabel(f"RMS hull acceleration [m/s^2] (A = {a_mid * 1e3:g} mm)")
    axes[0].legend(fontsize=7)
    for a, mk in zip(cfg["amplitudes"], "osd^v", strict=False):
        rs = sorted([r for r in res["runs"] if r["kind"] == "grid" and r["amplitude"] == a
                     and r["ok"]], key=lambda r: r["f_hz"])
        axes[1].loglog([r["f_hz"] for r in rs],
                       [r["hull_acc_rms"] / r["amplitude"] for r in rs], mk, ms=4,
                       label=f"A = {a * 1e3:g} mm")
    for m in res["modes"]:
        if m["kind"] in ("bounce", "pitch"):
            axes[1].axvline(m["f_hz"], color="k", ls=":", lw=0.8)
    axes[1].set_xlabel("excitation frequency v / lambda [Hz]")
    axes[1].set_ylabel("RMS hull acceleration / amplitude [1/s^2]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    p = outdir / "sinusoid_response.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    cases = cfg["comfort_cases"]
    fig, axes = plt.subplots(2, len(cases), figsize=(4 * len(cases), 6.5), squeeze=False)
    for j, (v, lam, a) in enumerate(cases):
        for pp in cfg["p0_mpa"]:
            rs = sorted([r for r in res["runs"] if r["kind"] == "comfort" and r["p0_mpa"] == pp
                         and r["speed_kmh"] == v and r["wavelength"] == lam and r["ok"]],
                        key=lambda r: r["d_mm"])
            for i, key in enumerate(("driver_wk_rms", "driver_ap")):
                axes[i, j].plot([r["d_mm"] for r in rs], [r[key] for r in rs], "o-", ms=3,
                                label=f"p0 {pp:g} MPa")
        axes[0, j].set_title(f"{v:g} km/h, lambda {lam:g} m, A {a * 1e3:g} mm", fontsize=9)
        axes[0, j].set_ylabel("driver Wk RMS [m/s^2]")
        axes[1, j].set_ylabel("absorbed power [W]")
        axes[1, j].set_xlabel("tube diameter d [mm]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    p = outdir / "comfort_sweep.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    return paths


def write(res, outdir) -> Path:
    """docs/seed000.md, docs/seed000_results.json, docs/figures/seed000/*.png."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figs = figures(res, outdir / "figures" / "seed000")
    md = markdown(res) + "\n## Figures\n\n" + "\n".join(
        f"![{p.stem}](figures/seed000/{p.name})" for p in figs) + "\n"
    (outdir / "seed000.md").write_text(md)
    (outdir / "seed000_results.json").write_text(json.dumps(res, indent=1, default=float))
    return outdir / "seed000.md"
