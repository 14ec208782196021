"""Seed-001 tube-diameter sweep with and without the oil column: docs/seed001_oil_column.md.

The d-sweep of seed 001 sec. 4.1 (Figs. 8-10) on ISO 8608 class E (the study's full class,
trackjax/papers/seed001.py docstring), run by the study's own code (``seed001.evaluate``:
same roads, metrics, worst-wheel rule, divergence rule) for three unit models of the
``han2017_vehicle`` preset:

* ``paper``: PAPER_AS_WRITTEN, the stateless unit of the paper (eqs. 9, 13-17);
* ``oil column``: oil-column inertia + compressible cylinder oil + cavitation floor, the
  paper's polytropic gas (separates the oil column from the gas model);
* ``default``: the preset's default (oil column, cavitation floor, thermal gas).

Reduced size (stated in the report): ``--seeds`` road seeds (12), ``--duration`` s (6, the
first 1 s discarded), speeds 20/30/40/47 km/h, d = 4, 5, 6, 7, 8, 10, 12 mm; ~5 min on
2 shared CPU cores. Also written: the RK4 stability numbers of the new states (linearised
vehicle at rest, d = 4-10 mm; one unit in turbulent tube flow at dp = 50 MPa) and a
cavitation diagnostic (one seed, 47 km/h, d = 4 and 6 mm).

Usage: python scripts/seed001_oil_column.py [--seeds 12] [--duration 6] [--out docs]
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import time
from pathlib import Path

import jax

from trackjax import replace, use_all_cores
from trackjax.papers import seed001 as S

N_DEV = use_all_cores()  # before any computation starts the backend
jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from trackjax import stepsize  # noqa: E402
from trackjax.hydraulics.strut import PAPER_AS_WRITTEN, HPSState  # noqa: E402
from trackjax.road import RoadInput  # noqa: E402
from trackjax.simulate import simulate  # noqa: E402

MODES = {
    "paper": PAPER_AS_WRITTEN,
    "oil column": {"gas_model": "polytropic"},
    "default": {},
}
METRICS = ("D_rms", "F_rms", "S_rms", "W_rms")
SPEEDS = (20.0, 30.0, 40.0, 47.0)
DIAMETERS = (4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)
STAB_D = (4.0, 5.0, 6.0, 8.0, 10.0)


def config(seeds, duration):
    return S.Config(n_seeds=seeds, duration=duration, settle=1.0, batch=16, speeds_kmh=SPEEDS,
                    diameters_mm=DIAMETERS, measured=False).validate()


def sweep(cfg, progress=print):
    """{mode: {speed: {d: {metric: (mean, lo, hi)}, "opt": {metric: (d*, lo, hi, sig)}}}}."""
    out = {}
    for mode, kw in MODES.items():
        over = {f"suspension.unit.{k}": v for k, v in kw.items()}
        base = S.inplane_preset(S.PRESET, overrides=over)
        pts = [S.nominal_point(f"iso:{cfg.full_class}", v, d_mm=d) for v in cfg.speeds_kmh
               for d in cfg.diameters_mm]
        t0 = time.time()
        res = S.evaluate(pts, cfg, None, params=base)
        progress(f"  {mode}: {len(pts)} points x {cfg.n_seeds} seeds in {time.time() - t0:.0f} s")
        per_speed = {}
        for v in cfg.speeds_kmh:
            rows = [r for r in res if r["point"].speed_kmh == v]
            rows.sort(key=lambda r: r["point"].d_mm)
            x = np.array([r["point"].d_mm for r in rows])
            cell = {"n_ok": [r["n_ok"] for r in rows]}
            for r in rows:
                sm = S.summary(r)
                cell[r["point"].d_mm] = {
                    k: (sm[k]["mean"], *(sm[k]["ci95"] or (math.nan, math.nan)))
                    for k in METRICS}
            cell["opt"] = {}
            for k in ("D_rms", "F_rms"):
                seeds = np.stack([r["seeds"][k] for r in rows])
                ok = np.stack([r["ok"] for r in rows])
                d_opt, (lo, hi), _, sig = S.optimum(x, seeds, ok)
                cell["opt"][k] = (d_opt, lo, hi, sig)
            per_speed[v] = cell
        out[mode] = per_speed
    return out


def stability(dt=1e-3):
    """RK4 numbers of the default units (module doc)."""
    model = S.MODEL
    z = jnp.zeros((3, 6))
    rows = []
    for d in STAB_D:
        p = S.inplane_preset(S.PRESET, overrides={"suspension.unit.tube_diameter": d * 1e-3})
        eig = stepsize.linear_eigenvalues(model, p, RoadInput(z, z))["static equilibrium"]
        osc = eig[eig.imag > 1e-6]
        fast = osc[np.argmax(np.abs(osc))]
        free = replace(p, {
            "suspension.unit.f_piston": 0.0,
            "suspension.unit.f_rod": 0.0,
        })  # in motion: seals slipping
        eig_f = stepsize.linear_eigenvalues(model, free, RoadInput(z, z))["static equilibrium"]
        osc_f = eig_f[eig_f.imag > 1e-6]
        fast_f = osc_f[np.argmax(np.abs(osc_f))]
        unit = p.suspension.unit
        h = unit.rest_state(0.06)
        q = 1e-3
        for _ in range(60):  # Q with dp_tube(Q) = 50 MPa (turbulent, fixed point)
            q *= (5e7 / float(unit.tube_dp(q))) ** 0.5

        def rates(y, u=unit):
            r = u.evaluate(HPSState(y[0], y[1], y[2]), 0.06, 0.0)[1]
            return jnp.stack([r.dvol, r.flow, r.temp])

        lam_u = np.linalg.eigvals(np.asarray(jax.jacfwd(rates)(
            jnp.stack([h.dvol, jnp.asarray(q), h.temp]))))
        rows.append({
            "d_mm": d, "m_eq_kg": float(unit.equivalent_mass()),
            "f_held_hz": math.sqrt((float(unit.oil_bulk_modulus / unit.cylinder_oil_volume)
                                    ) / float(unit.inertance())) / (2 * math.pi),
            "f_vehicle_hz": abs(fast) / (2 * math.pi), "zeta": -fast.real / abs(fast),
            "lam_dt_osc": abs(fast) * dt, "dt_stable_rest_s": stepsize.max_stable_dt(eig),
            "f_free_hz": abs(fast_f) / (2 * math.pi), "zeta_free": -fast_f.real / abs(fast_f),
            "lam_dt_free": abs(fast_f) * dt, "dt_stable_free_s": stepsize.max_stable_dt(eig_f),
            "lam_turb": float(np.min(lam_u.real)), "lam_dt_turb": float(np.max(np.abs(lam_u))) * dt,
            "dt_stable_turb_s": stepsize.max_stable_dt(lam_u), "q_turb": q})
    return rows


@functools.partial(jax.jit, static_argnames=("dt", "keep"))
def _cav_run(p, u, dt, keep):
    return simulate(S.MODEL, p, u, dt, outputs=keep).out


def cavitation(cfg):
    """One seed at 47 km/h: minimum paper cylinder pressure, time share below p_cav, cavity."""
    out = []
    for d in (4.0, 6.0):
        row = {"d_mm": d}
        for mode in ("paper", "default"):
            over = {f"suspension.unit.{k}": v for k, v in MODES[mode].items()}
            p = S.inplane_preset(S.PRESET, overrides={"suspension.unit.tube_diameter": d * 1e-3,
                                                     **over})
            z = S.road_profiles(f"iso:{cfg.full_class}", cfg, S.road_length(cfg, p))[:1]
            u = S.road_inputs(p, z, cfg, 47.0)
            u = type(u)(jnp.asarray(u.q[0]), jnp.asarray(u.qdot[0]))
            keep = ("cylinder_pressure",) + (("cavity_volume",) if mode == "default" else ())
            o = _cav_run(p, u, cfg.dt, keep)
            k0 = int(round(cfg.settle / cfg.dt))
            pc = np.asarray(o["cylinder_pressure"])[k0:]
            row[mode] = {"p_c_min_mpa": float(pc.min()) / 1e6,
                         "share_below_pcav": float(np.mean(pc < 1.5e4))}
            if mode == "default":
                row[mode]["cavity_max_cm3"] = float(np.max(o["cavity_volume"])) * 1e6
        out.append(row)
    return out


INTERPRETATION = """\
Interpretation (written for the 12-seed run; the tables and the paragraph above are
regenerated on every run, this one is not). The oil column moves the F_rms-optimal
diameter down by 0.3-0.5 mm at every speed (bootstrap intervals apart) and leaves the
D_rms-optimal diameter where it was (shifts of 0.0-0.3 mm, intervals overlapping). At
d = 4 mm F_rms falls by 8-10 % and W_rms by 12-17 %; at d >= 6 mm F_rms rises (up to
+23 % at 20 km/h, 7-8 mm) and W_rms by 7-45 %; S_rms changes by a few per cent. This is
consistent with the slug (~200 kg at the wheel through the lever) being held by the loss
of a thin tube, which leaves the cylinder oil as a compliance in series, and following
the wheel through a wide tube, where its inertial pressure I dQ/dt adds to the loss (not
separately tested). The paper's law puts the cylinder below vacuum on fast rebounds (5 %
of the time at 6 mm, 18 % at 4 mm, 47 km/h, one seed); with the oil column the cylinder
sits at the gas-release floor 17 % and 36 % of the time, with cavities up to 30 and 130
cm^3: on rebound this unit is cavitation-limited, and the rebound damping the paper's law
computes there is not available. The thermal gas changes the dynamic criteria by a few
per cent only (oil column vs default columns), but it is isothermal at rest: the static
stroke is ~12 mm deeper than with the paper's polytropic law from the charge (0.059 vs
0.047 m at the front wheel), away from Table 2's static arm angle alpha_j = -14 deg."""


def _f(x, scale=1.0, prec=3):
    return "-" if x is None or not np.isfinite(x) else f"{x * scale:.{prec}g}"


def markdown(res) -> str:
    cfg, sw = res["config"], res["sweep"]
    units = {"D_rms": (1e3, "mm"), "F_rms": (1e-3, "kN"), "S_rms": (1e3, "mm"),
             "W_rms": (1e3, "mm")}
    lines = [
        "# Seed 001: the tube-diameter sweep with and without the oil column", "",
        f"Written by `scripts/seed001_oil_column.py` ({res['wall_s'] / 60:.1f} min, "
        f"{res['machine']}). Class {cfg['full_class']} roads, {cfg['n_seeds']} seeds per point "
        f"(common random numbers across d and models), {cfg['duration']:g} s per run "
        f"(first {cfg['settle']:g} s discarded), RK4 at dt = {cfg['dt'] * 1e3:g} ms; metrics "
        "and worst-wheel rule of `trackjax/papers/seed001.py` (D, F, S, W = RMS track-wheel "
        "gap, dynamic wheel force, dynamic stroke, span jump). Reduced size: the full study "
        "(docs/seed001.md) uses 32 seeds x 8 s and is not re-run here.", "",
        "Unit models (trackjax/hydraulics/strut.py `HPSUnit`):", "",
        "* **paper**: `PAPER_AS_WRITTEN`, the stateless law of seed 001 (eqs. 9, 13-17);",
        "* **oil column**: oil-column inertia (slug of the tube, inertance rho l / A_t) with "
        "compressible cylinder oil (beta = 1 GPa over V_c = 0.75 L) and the cavitation floor "
        "(p_cav = 0.1 bar abs), polytropic gas n = 1.3 as in the paper;",
        "* **default**: as *oil column* with the thermal gas (ideal N2, tau = 10 s, T_w = T0 = "
        "293 K; isothermal at rest, so the static stroke is ~12 mm deeper than the paper's).",
        "", "## Optimal tube diameter per speed", "",
        "d* = parabolic vertex of the seed-mean curve at its minimum (log d), 95 % bootstrap "
        "interval over seeds; '(end)' = minimum at a grid end, 'ns' = not significant "
        "(seed001.optimum).", "",
        "| speed [km/h] | " + " | ".join(f"d*(D) {m}" for m in MODES) + " | "
        + " | ".join(f"d*(F) {m}" for m in MODES) + " |",
        "|---" * (1 + 2 * len(MODES)) + "|"]
    for v in cfg["speeds_kmh"]:
        cells = []
        for k in ("D_rms", "F_rms"):
            for m in MODES:
                d_opt, lo, hi, sig = sw[m][str(v)]["opt"][k]
                end = d_opt in (cfg["diameters_mm"][0], cfg["diameters_mm"][-1])
                cells.append(f"{d_opt:.1f} [{lo:.1f}, {hi:.1f}]"
                             + (" (end)" if end else "" if sig else " ns"))
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines += ["", "## Criteria", "",
              "Seed means (95 % CIs in seed001_oil_column.json). Per cell: paper / oil "
              "column / default.", ""]
    for k in METRICS:
        sc, un = units[k]
        lines += [f"**{k[0]}_rms [{un}]**", "",
                  "| speed [km/h] | " + " | ".join(f"d = {d:g} mm" for d in cfg["diameters_mm"])
                  + " |", "|---" * (1 + len(cfg["diameters_mm"])) + "|"]
        for v in cfg["speeds_kmh"]:
            cells = [" / ".join(_f(sw[m][str(v)][str(d)][k][0], sc) for m in MODES)
                     for d in cfg["diameters_mm"]]
            lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## RK4 stability of the new states", "",
              "Default units, dt = 1 ms (seed001 `Config.dt`, optimize/studies/seed001_*.toml). "
              "m_eq = rho l A_s^2/A_t; f_held = sqrt(beta/(V_c I))/2 pi (piston held, oil term "
              "only); vehicle: fastest oscillatory mode of the linearised vehicle at rest "
              "(trackjax.stepsize, seal friction on) and the RK4 limit of all its modes; "
              "free: the same with the seal friction off (in motion the seals slip; at rest "
              "the smooth friction law stiffens the piston); "
              "turbulent: one unit with the tube at dp = 50 MPa (fast real mode I/R).", "",
              "| d [mm] | m_eq [kg] | f_held [Hz] | vehicle mode [Hz] (zeta) | free [Hz] (zeta) "
              "| max |lambda| dt | dt_stable at rest / free [ms] | turbulent lambda [1/s] | "
              "dt_stable turbulent [ms] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in res["stability"]:
        lines.append(
            f"| {r['d_mm']:g} | {r['m_eq_kg']:.0f} | {r['f_held_hz']:.1f} | "
            f"{r['f_vehicle_hz']:.1f} ({r['zeta']:.3f}) | {r['f_free_hz']:.1f} "
            f"({r['zeta_free']:.3f}) | {max(r['lam_dt_osc'], r['lam_dt_free']):.2f} | "
            f"{r['dt_stable_rest_s'] * 1e3:.2f} / {r['dt_stable_free_s'] * 1e3:.2f} | "
            f"{r['lam_turb']:.0f} | "
            f"{r['dt_stable_turb_s'] * 1e3:.2f} |")
    lines += ["", "RK4's region reaches |lambda dt| = 2.83 on the imaginary axis and 2.79 on "
              "the negative real axis; the 1 ms step is inside it by the factor dt_stable/1 ms.",
              "", "## Cavitation (one seed, 47 km/h, class E)", "",
              "| d [mm] | paper: min p_c [MPa abs] | paper: time p_c < p_cav | default: min p_c "
              "[MPa] | default: time at the floor | default: max cavity [cm^3] |",
              "|---|---|---|---|---|---|"]
    for r in res["cavitation"]:
        a, b = r["paper"], r["default"]
        lines.append(f"| {r['d_mm']:g} | {a['p_c_min_mpa']:.2f} | "
                     f"{100 * a['share_below_pcav']:.1f} % | {b['p_c_min_mpa']:.3f} | "
                     f"{100 * b['share_below_pcav']:.1f} % | {b['cavity_max_cm3']:.1f} |")
    lines += ["", "## Reading", "", res.get("reading", "(see the tables)"), "",
              INTERPRETATION, ""]
    return "\n".join(lines)


def reading(res) -> str:
    """Short reading generated from the numbers (no hand-typed results)."""
    sw, cfg = res["sweep"], res["config"]
    parts = []
    for k in ("D_rms", "F_rms"):
        shifts = []
        for v in cfg["speeds_kmh"]:
            a = sw["paper"][str(v)]["opt"][k][0]
            b = sw["default"][str(v)]["opt"][k][0]
            shifts.append(f"{v:g} km/h {a:.1f} -> {b:.1f} mm")
        parts.append(f"Optimal d for {k} (paper -> default): " + "; ".join(shifts) + ".")
    rel = {}
    for k in METRICS:
        r = [sw["default"][str(v)][str(6.0)][k][0] / sw["paper"][str(v)][str(6.0)][k][0] - 1
             for v in cfg["speeds_kmh"]]
        rel[k] = f"{min(r) * 100:+.0f} to {max(r) * 100:+.0f} %"
    parts.append("At the nominal d = 6 mm the default model changes the criteria by "
                 + ", ".join(f"{k[0]} {v}" for k, v in rel.items())
                 + " relative to the paper over the four speeds.")
    cav = res["cavitation"]
    parts.append("The paper's law takes the cylinder to "
                 + ", ".join(f"{r['paper']['p_c_min_mpa']:.1f} MPa (d = {r['d_mm']:g} mm)"
                             for r in cav)
                 + " absolute at 47 km/h; with the floor the cylinder sits at p_cav "
                 + ", ".join(f"{100 * r['default']['share_below_pcav']:.1f} %" for r in cav)
                 + " of the time.")
    return " ".join(parts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"))
    ap.add_argument("--render", action="store_true",
                    help="rewrite the markdown from the JSON of the last run (no simulation)")
    a = ap.parse_args(argv)
    if a.render:
        res = json.loads((Path(a.out) / "seed001_oil_column.json").read_text())
        res["reading"] = reading(res)
        (Path(a.out) / "seed001_oil_column.md").write_text(markdown(res))
        return
    cfg = config(a.seeds, a.duration)
    t0 = time.time()
    print(f"seed001 oil column: {N_DEV} device(s), {a.seeds} seeds x {a.duration:g} s")
    res = {"config": {k: getattr(cfg, k) for k in ("n_seeds", "duration", "settle", "dt",
                                                    "full_class", "speeds_kmh",
                                                    "diameters_mm")}}
    res["stability"] = stability(cfg.dt)
    print(f"  stability done ({time.time() - t0:.0f} s)")
    res["cavitation"] = cavitation(cfg)
    print(f"  cavitation done ({time.time() - t0:.0f} s)")
    sw = sweep(cfg)
    res["sweep"] = {m: {str(v): {("opt" if k == "opt" else str(k)): c for k, c in cell.items()}
                        for v, cell in per.items()} for m, per in sw.items()}
    res["wall_s"] = time.time() - t0
    res["machine"] = (f"{platform.machine()}, {os.cpu_count()} cores, load average "
                      f"{', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end")
    res["reading"] = reading(res)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "seed001_oil_column.json").write_text(json.dumps(res, indent=1, default=float))
    (out / "seed001_oil_column.md").write_text(markdown(res))
    print(f"wrote {out / 'seed001_oil_column.md'} ({res['wall_s'] / 60:.1f} min)")


if __name__ == "__main__":
    main()
