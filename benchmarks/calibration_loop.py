"""Wall time of the whole calibration loop (issue 13's speed targets).

    python benchmarks/calibration_loop.py [--out benchmarks/calibration_loop_results.json]

Two workloads, each through the WHOLE loop (base fit, every applicable candidate per step,
null refits, backward elimination, discovery, LORO), default settings of
trackjax.identify.loop.close_the_loop (n_starts = 2, max_effects = 4):
* one 20 s, 1 kHz record (20 001 samples): a synthetic gas damper (digressive valve) with
  a 6 ms sensor delay and Coulomb seal friction, 1 % force noise; target <= 3 min;
* a 3-record campaign: three such records (charges 3.5 / 8 / 11 bar, 20 s each at 1 kHz,
  different multisine seeds), per-record p0 (prior at the declared charge) and v0, rod
  area fitted; target <= 10 min.
Targets are measured, not asserted. The machine and the wall times go to the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)


def _record(seed, p0, delay=6e-3, fc=25.0):
    from trackjax.identify.data import StrutRecord
    from trackjax.identify.effects import default_excitation
    from trackjax.identify.rig import GasDamperRig, simulate_rig_record

    rig = GasDamperRig(fit_offset=False, valve="digressive", p0=p0,
                       effects=("seal_friction", "sensor_delay"))
    t, x = default_excitation("multisine", seed=seed, duration=20.0, fs=1000.0,
                              amplitude=0.018, f_lo=0.5, f_hi=8.0)
    truth = {"delay": delay, "f_coulomb": fc, "df_stribeck": 1e-6, "p0": p0}
    clean = simulate_rig_record(rig, truth, t, x)
    noise = 0.01 * float(clean.force_N.std())
    rec = simulate_rig_record(rig, truth, t, x, noise_std=noise,
                              key=jax.random.PRNGKey(seed))
    return StrutRecord(rec.time_s, rec.displacement_m, rec.force_N, source=f"synthetic {seed}",
                       meta={"gas_charge_abs_Pa": p0})


def main(argv=None) -> int:
    from trackjax.identify.loop import close_the_loop, make_rig

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(Path(__file__).with_name(
        "calibration_loop_results.json")))
    ap.add_argument("--only", default="single,campaign")
    a = ap.parse_args(argv)
    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "jax": jax.__version__, "rows": []}
    if "single" in a.only:
        rec = _record(1, 8e5)
        t0 = time.time()
        res = close_the_loop(rec, rig=make_rig("strut", "gas_damper", False, p0=8e5))
        out["rows"].append({"workload": "one 20 s 1 kHz record, whole loop",
                            "n_samples": rec.n, "wall_s": time.time() - t0,
                            "target_s": 180, "effects_added": res.report["effects_added"],
                            "n_fits": res.report["n_fits"]})
        print(out["rows"][-1], flush=True)
    if "campaign" in a.only:
        recs = [_record(s, p) for s, p in ((2, 3.5e5), (3, 8e5), (4, 1.1e6))]
        rigs = [make_rig("strut", "gas_damper", False, p0=r.meta["gas_charge_abs_Pa"],
                         fit_area=True) for r in recs]
        t0 = time.time()
        res = close_the_loop(recs, rig=rigs, per_record=("p0", "v0"))
        out["rows"].append({"workload": "3-record campaign (3 x 20 s at 1 kHz), whole loop",
                            "n_samples": sum(r.n for r in recs), "wall_s": time.time() - t0,
                            "target_s": 600, "effects_added": res.report["effects_added"],
                            "n_fits": res.report["n_fits"]})
        print(out["rows"][-1], flush=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    print(f"written: {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
