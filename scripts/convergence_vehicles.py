"""Step-size confirmation for the tracked vehicle (seed 001) and the 2S1 platform (seed 002).

The same roads (seed-001 study: ISO class E spectral profiles at a fixed 3 cm spacing,
shoe filter) at dt = 2, 1, 0.5, 0.25 ms; the seed-001 criteria (D, F, S, W RMS and the
driver's Wk RMS) per seed, and their relative change against dt = 0.25 ms. The platform:
the seed-002 triangular-obstacle run of each configuration at its default dt, 1/2 and
1/4 of it (peak accelerations, absorbed power).

    python scripts/convergence_vehicles.py [--seeds 4] [--duration 6] [--out docs]

writes docs/convergence_vehicles.json and docs/convergence_vehicles.md (the tables).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

DTS_MS = (2.0, 1.0, 0.5, 0.25)
TRACKED_METRICS = ("D_rms", "F_rms", "S_rms", "W_rms", "driver_wk_rms")
PLATFORM_METRICS = ("acc_peak", "acc_rms_after_hit", "pitch_rate_peak_deg_s",
                    "roll_rate_peak_deg_s", "cap_max_w")


def tracked(n_seeds: int, duration: float, speed_kmh: float) -> dict:
    from trackjax.papers import seed001

    rows = {}
    for dt_ms in DTS_MS:
        dt = dt_ms * 1e-3
        save_every = max(1, int(round(5e-3 / dt)))  # outputs every 5 ms at every dt
        cfg = seed001.Config(n_seeds=n_seeds, duration=duration, settle=1.0, dt=dt,
                             save_every=save_every, batch=n_seeds, measured=False,
                             speeds_kmh=(speed_kmh,)).validate()
        t0 = time.time()
        res = seed001.evaluate([seed001.nominal_point("iso:E", speed_kmh)], cfg)[0]
        rows[dt_ms] = {k: np.asarray(res["seeds"][k], dtype=float).tolist()
                       for k in TRACKED_METRICS}
        rows[dt_ms]["wall_s"] = time.time() - t0
        print(f"tracked dt = {dt_ms} ms: " + ", ".join(
            f"{k} {np.mean(rows[dt_ms][k]):.5g}" for k in TRACKED_METRICS), flush=True)
    return rows


def platform() -> dict:
    from trackjax.papers import seed002

    base = seed002.Config()
    out = {}
    for frac in (1, 2, 4):
        cfg = dataclasses.replace(base, dt=base.dt / frac, save_every=base.save_every * frac)
        t0 = time.time()
        runs = {}
        for name in ("basic", "first_modernised", "second_modernised"):
            metrics, _ = seed002.evaluate(name, cfg, modes=False)
            runs[name] = {k: metrics[k] for k in PLATFORM_METRICS}
        out[base.dt / frac * 1e3] = {"runs": runs, "wall_s": time.time() - t0}
        print(f"platform dt = {base.dt / frac * 1e3:g} ms done ({time.time() - t0:.0f} s)",
              flush=True)
    return out


def rel(a, b) -> float:
    a, b = float(np.mean(a)), float(np.mean(b))
    return abs(a - b) / abs(b) if b else float("nan")


def markdown(tr: dict, pl: dict, n_seeds, duration, speed_kmh) -> str:
    lines = [f"### Tracked vehicle (seed 001 preset, class E, {speed_kmh:g} km/h, {n_seeds} "
             f"seeds x {duration:g} s)", "",
             "| metric | " + " | ".join(f"dt = {d:g} ms" for d in DTS_MS)
             + " | 0.5 vs 0.25 ms | 1 ms (default) vs 0.25 ms |",
             "|---" * (len(DTS_MS) + 3) + "|"]
    fine = tr[DTS_MS[-1]]
    for k in TRACKED_METRICS:
        vals = " | ".join(f"{np.mean(tr[d][k]):.5g}" for d in DTS_MS)
        lines.append(f"| {k} | {vals} | {100 * rel(tr[0.5][k], fine[k]):.3f} % | "
                     f"{100 * rel(tr[1.0][k], fine[k]):.3f} % |")
    if not pl:
        return "\n".join(lines) + "\n"
    dts = sorted(pl, reverse=True)
    keys = PLATFORM_METRICS
    lines += ["", "### 2S1 platform (seed 002 obstacle runs)", "",
              "| configuration | metric | " + " | ".join(f"dt = {d:g} ms" for d in dts)
              + " | default vs finest |", "|---" * (len(dts) + 3) + "|"]
    for name in pl[dts[0]]["runs"]:
        for k in keys:
            v = [pl[d]["runs"][name][k] for d in dts]
            r = abs(v[0] - v[-1]) / abs(v[-1]) if v[-1] else float("nan")
            lines.append(f"| {name} | {k} | " + " | ".join(f"{x:.5g}" for x in v)
                         + f" | {100 * r:.3f} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="road seeds (default 4)")
    ap.add_argument("--duration", type=float, default=6.0, help="run length [s] (default 6)")
    ap.add_argument("--speed-kmh", type=float, default=47.0, help="[km/h] (default 47)")
    ap.add_argument("--out", default="docs", help="output folder (default docs)")
    ap.add_argument("--skip-platform", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    size = {"seeds": a.seeds, "duration_s": a.duration, "speed_kmh": a.speed_kmh}
    tr = tracked(a.seeds, a.duration, a.speed_kmh)
    # the finished tracked part is written before the platform runs (nothing is lost)
    (out / "convergence_vehicles.json").write_text(json.dumps(
        {"tracked": {str(k): v for k, v in tr.items()}, "platform": {}, "size": size}, indent=1))
    pl = {} if a.skip_platform else platform()
    data = {"tracked": {str(k): v for k, v in tr.items()},
            "platform": {str(k): v for k, v in pl.items()}, "size": size}
    (out / "convergence_vehicles.json").write_text(json.dumps(data, indent=1))
    md = markdown(tr, pl, a.seeds, a.duration, a.speed_kmh)
    (out / "convergence_vehicles.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
