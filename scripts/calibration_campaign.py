"""Calibration campaigns on the damper-dyno records and docs/calibration_campaigns.md.

    python scripts/calibration_campaign.py [--data ../shared/data] [--out docs] [--starts 1]
                                           [--only family,heat,single]

Runs (each written to docs/figures/calibration_campaign/<name>.json as soon as it ends,
reused on a rerun unless --fresh):
* family: the t1_1_1_18_18 records (50 / 100 / 150 psi declared; speed settings 5, 1, 5)
  as ONE campaign: GasDamperRig(valve="digressive", fit_area=True), per-record p0 (prior
  at the declared charge, 10 %) and v0 (each record's unknown displacement zero), the rod
  area, the valve law, delay and compliances shared; leave-one-record-out validation;
  the calibrated unit exported (record 150 psi) to docs/figures/calibration_campaign/
  dyno_damper.toml for the design path (docs/calibrated_design.md).
* single: the 150 psi record alone with fit_area=True (a campaign of one): shows that the
  rod area is not identifiable from one record (only p0 A_rod is).
* heat: the heat-gun pair t1_3_3_24_24 s5 100 psi (n10 at room temperature, n100 heated
  27 -> 70 degC) as one campaign, temperature effects in the pool, decimated 2x (150 Hz):
  does the data carry a temperature effect?
Skips cleanly when the data are absent.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

REPO = Path(__file__).resolve().parents[1]
FAMILY = ["t1_1_1_18_18_s5_n10_50psi.csv", "t1_1_1_18_18_s1_n10_100psi.csv",
          "t1_1_1_18_18_s5_n10_150psi.csv"]
HEAT = ["t1_3_3_24_24_s5_n10_100psi.csv", "t1_3_3_24_24_s5_n100_100psi_with_heat_gun.csv"]


def _run(name, files, data_dir, out, starts, fresh, fit_area=True, per_record=("p0", "v0"),
         export=None, decimate=1):
    from trackjax.identify.data import load_damper_dyno
    from trackjax.identify.loop import close_the_loop, export_result, make_rig

    path = out / f"{name}.json"
    if path.exists() and not fresh:
        print(f"{name}: reusing {path}")
        return json.loads(path.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        recs = [load_damper_dyno(data_dir / "damper_dyno" / f) for f in files]
    rigs = [make_rig("strut", "gas_damper", False, valve="digressive",
                     p0=r.meta["gas_charge_abs_Pa"], fit_area=fit_area) for r in recs]
    t0 = time.time()
    res = close_the_loop(recs if len(recs) > 1 else recs[0],
                         rig=rigs if len(recs) > 1 else rigs[0],
                         per_record=per_record if len(recs) > 1 else (), n_starts=starts,
                         decimate=decimate,
                         progress=lambda m: print(f"  [{name}] {m}", flush=True))
    rep = dict(res.report)
    rep["files"] = files
    rep["wall_s"] = time.time() - t0
    if export is not None:
        rep["export"] = str(export_result(res, out / export, len(recs) - 1).relative_to(REPO))
    path.write_text(json.dumps(rep, indent=1, allow_nan=False))
    print(f"{name}: {rep['effects_added']} hold-out {rep['nrmse_holdout_before']:.4f} -> "
          f"{rep['nrmse_holdout_after']:.4f} ({rep['wall_s']:.0f} s)", flush=True)
    return rep


def _param_lines(params):
    from trackjax.identify.loop import format_value

    return [f"  - {format_value(k, v)}" + (f" (prior {v['prior'][0]:.4g}, sd {v['prior'][1]:g})"
                                           if v.get("prior") else "")
            for k, v in params.items()]


def _section(title, rep):
    lines = [f"### {title}", "",
             f"* records: {', '.join(rep['files'])}; {rep['n_samples']} samples, wall time "
             f"{rep['wall_s']:.0f} s ({rep.get('n_fits', '?')} fits) on the 2-core VM.",
             f"* effects added: {', '.join(rep['effects_added']) or '(none)'}; outcome: "
             f"{rep['outcome']}",
             f"* NRMSE (combined over records) train {rep['nrmse_train_before']:.4f} -> "
             f"{rep['nrmse_train_after']:.4f}, validation {rep['nrmse_validation_before']:.4f} "
             f"-> {rep['nrmse_validation_after']:.4f}, hold-out "
             f"{rep['nrmse_holdout_before']:.4f} -> {rep['nrmse_holdout_after']:.4f}.",
             "* shared parameters (1-sigma with the correlated residual counted as n_eff "
             "samples):"]
    lines += _param_lines(rep["parameters"])
    if rep.get("records"):
        lines += ["", "| record | hold-out NRMSE before -> after | leave-one-record-out | "
                      "per-record parameters |", "|---|---|---|---|"]
        for r in rep["records"]:
            from trackjax.identify.loop import format_value

            pp = "; ".join(format_value(k, v) for k, v in r["parameters"].items()) or "–"
            lo = "–" if r.get("nrmse_loro") is None else f"{r['nrmse_loro']:.4f}"
            lines.append(f"| {Path(r['source']).name} | {r['nrmse_holdout_before']:.4f} -> "
                         f"{r['nrmse_holdout_after']:.4f} | {lo} | {pp} |")
    for c in rep.get("confounded") or []:
        lines.append(f"* confounded: {' vs '.join(c['effects'])} at step {c['step']} "
                     f"(validation {c['nrmse_validation'][0]:.4g} vs "
                     f"{c['nrmse_validation'][1]:.4g}); {c['resolution']}. {c.get('why', '')}")
    for c in rep.get("confounded_parameters") or []:
        lines.append(f"* correlated parameters: {c['parameters'][0]} / {c['parameters'][1]} "
                     f"(correlation {c['correlation']:+.3f})")
    for b in rep.get("backward") or []:
        lines.append(f"* backward elimination, {b['effect']}: validation without "
                     f"{b['nrmse_validation_without']:.4g}, with {b['nrmse_validation_with']:.4g}"
                     f", LR p = {b['lr_p']:.2g}: {'removed' if b['removed'] else 'kept'}")
    d = rep.get("discovery")
    if d:
        lines.append(f"* discovery: {d.get('name') or '(no term)'}: {d.get('reason')}"
                     + (" (accepted)" if d.get("accepted") else " (not accepted)"))
    for s in rep["steps"][1:]:
        lines.append(f"* step: {s['note']}")
    return lines + [""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--out", default=str(REPO / "docs"))
    ap.add_argument("--starts", type=int, default=1)
    ap.add_argument("--only", default="family,single,heat")
    ap.add_argument("--fresh", action="store_true")
    a = ap.parse_args(argv)
    # relative to the working directory: no absolute path goes into the committed results
    data_dir, docs = Path(os.path.relpath(a.data)), Path(a.out)
    if not (data_dir / "damper_dyno").is_dir():
        print(f"no damper_dyno data under {data_dir}: skipped")
        return 0
    out = docs / "figures" / "calibration_campaign"
    out.mkdir(parents=True, exist_ok=True)
    only = a.only.split(",")
    reps = {}
    if "family" in only:
        reps["family"] = _run("family", FAMILY, data_dir, out, a.starts, a.fresh,
                              export="dyno_damper.toml")
    if "single" in only:
        reps["single"] = _run("single", FAMILY[2:], data_dir, out, a.starts, a.fresh)
    if "heat" in only:
        # decimated 2x (150 Hz: the content is below 2.2 Hz and the smoother cuts at ~11 Hz)
        # to keep the 32k-sample pair within minutes
        reps["heat"] = _run("heat", HEAT, data_dir, out, a.starts, a.fresh, fit_area=False,
                            decimate=2)
    for k in ("family", "single", "heat"):  # the report shows every finished run
        if k not in reps and (out / f"{k}.json").exists():
            reps[k] = json.loads((out / f"{k}.json").read_text())
    md = ["# Calibration campaigns on the damper dyno", "",
          "Generated by `python scripts/calibration_campaign.py` (trackjax.identify.loop."
          "close_the_loop on a list of records; see docs/closing_the_loop.md for the loop). "
          "NRMSE = RMS(residual)/RMS(measured - mean), per record, combined as the RMS over "
          "records. Validation segments choose the effects; hold-out segments are used for "
          "nothing else.", ""]
    titles = {"family": "t1_1_1_18_18 family: one damper, three charges, two speeds",
              "single": "The 150 psi record alone (rod area fitted)",
              "heat": "Heat-gun pair: is there a temperature effect?"}
    for k, rep in reps.items():
        md += _section(titles[k], rep)
    (out / "campaigns.md").write_text("\n".join(md) + "\n")
    print(f"written: {out / 'campaigns.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
