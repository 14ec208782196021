"""``trackjax reproduce seed000``: docs/seed000.md (findings, qualitative comparison with
seed 000, tables), docs/seed000_results.json and docs/figures/seed000/*.png from the
results of :func:`trackjax.papers.seed000.run`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from trackjax._io import write_json, write_text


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
        by_f: dict[float, list] = {}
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
        f"Generated by `trackjax reproduce seed000` (trackjax/papers/seed000.py): "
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
    from matplotlib.figure import Figure

    cfg = res["config"]
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    fig = Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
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
    paths.append(p)
    cases = cfg["comfort_cases"]
    fig = Figure(figsize=(4 * len(cases), 6.5))
    axes = fig.subplots(2, len(cases), squeeze=False)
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
    paths.append(p)
    return paths


def write(res, outdir) -> Path:
    """docs/seed000.md, docs/seed000_results.json, docs/figures/seed000/*.png."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figs = figures(res, outdir / "figures" / "seed000")
    md = markdown(res) + "\n## Figures\n\n" + "\n".join(
        f"![{p.stem}](figures/seed000/{p.name})" for p in figs) + "\n"
    write_text(outdir / "seed000.md", md)
    write_json(outdir / "seed000_results.json", res, indent=1)
    return outdir / "seed000.md"
