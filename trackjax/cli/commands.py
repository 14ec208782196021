"""``trackjax reproduce``, ``calibrate``, ``optimize`` (= ``python -m optimize``) and
``bench``: options, runs and printed summaries."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from trackjax._paths import REPO
from trackjax.cli.options import (
    add_quiet,
    count,
    enable_x64,
    nonneg,
    number,
    progress_of,
    start_jax,
    subparser,
)

__all__ = ["add_reproduce", "load_any", "write_report", "add_calibrate", "OPTIMIZE_EPILOG",
           "add_optimize_arguments", "run_optimize", "add_bench", "BENCH_HARNESS"]

BENCH_HARNESS = REPO / "benchmarks" / "harness.py"
"""The benchmark harness of a source checkout (absent from an installed package)."""


# ----------------------------------------------------------------------------- reproduce
def _cmd_seed003(args) -> int:
    enable_x64()
    from trackjax.papers import seed003
    from trackjax.reproduce import seed003 as report

    with progress_of(args) as pr:
        res = seed003.run(n_seeds=args.seeds, duration=args.duration, dt=args.dt, progress=pr)
    print(f"table written: {report.write(res, Path(args.out))}")
    return 0


def _cmd_seed001(args) -> int:
    start_jax()
    from trackjax.papers import seed001
    from trackjax.reproduce import seed001 as report

    kw = {"n_seeds": args.seeds, "duration": args.duration, "dt": args.dt,
          "settle": args.settle, "data_dir": args.data}
    cfg = (seed001.small_config(**{k: v for k, v in kw.items() if k in ("data_dir",)})
           if args.small else seed001.Config(**kw).validate())
    with progress_of(args) as pr:
        res = seed001.run(config=cfg, progress=pr)
    for path in report.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_seed000(args) -> int:
    start_jax()
    from trackjax.papers import seed000
    from trackjax.reproduce import seed000 as report

    cfg = seed000.small_config() if args.small else seed000.Config(duration=args.duration)
    with progress_of(args) as pr:
        res = seed000.run(config=cfg, progress=pr)
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _cmd_seed002(args) -> int:
    start_jax()
    from trackjax.papers import seed002
    from trackjax.reproduce import seed002 as report

    cfg = seed002.small_config() if args.small else seed002.Config(dt=args.dt)
    with progress_of(args) as pr:
        res = seed002.run(config=cfg, progress=pr,
                          sensitivity=not (args.small or args.no_sensitivity))
    for c in res["claims"]:
        print(f"[{c['verdict']}] {c['claim']}: {c['ours']}")
    for path in report.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_halfcar(args) -> int:
    start_jax()
    from trackjax.papers import halfcar_validation as hv
    from trackjax.reproduce import halfcar_validation as report

    with progress_of(args) as pr:
        res = hv.run(data_dir=args.data, files=args.files, progress=pr)
    if res is None:
        print(f"half-car data not found under {args.data or hv.default_data_dir()}: skipped")
        return 0
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _out(p) -> None:
    p.add_argument("--out", default="docs", help="folder for the report and figures")
    add_quiet(p)


def add_reproduce(repsub) -> None:
    """The ``reproduce`` subcommands (one per seed paper and the half-car rig) on ``repsub``."""
    s3 = subparser(repsub, "seed003", "seed 003: DLC of Model 1 vs 2 over road class, speed, mass",
                 "trackjax reproduce seed003 --seeds 16 --duration 20 --out /tmp/docs")
    s3.add_argument("--seeds", type=count("--seeds"), default=64, help="road seeds [-]")
    s3.add_argument("--duration", type=number("--duration"), default=60.0,
                    help="run length [s]")
    s3.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    _out(s3)
    s3.set_defaults(func=_cmd_seed003)

    s1 = subparser(repsub, "seed001", "seed 001: tracked-vehicle ride safety, sweeps of tube "
                 "diameter, charge and tensioner pressure (Figs. 8-14)",
                 "trackjax reproduce seed001 --small --out /tmp/docs")
    s1.add_argument("--seeds", type=count("--seeds", minimum=2), default=32,
                    help="road seeds per point [-] (>= 2)")
    s1.add_argument("--duration", type=number("--duration"), default=8.0, help="run length [s]")
    s1.add_argument("--settle", type=nonneg("--settle"), default=1.0,
                    help="start-up time left out [s]")
    s1.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    s1.add_argument("--data", default=None,
                    help="shared data folder (default: $TRACKJAX_SHARED_DATA or ../shared/data)")
    s1.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s1)
    s1.set_defaults(func=_cmd_seed001)

    s0 = subparser(repsub, "seed000", "seed 000: sinusoidal inputs, frequency response and ride "
                 "comfort of the seed-000 vehicle", "trackjax reproduce seed000 --small")
    s0.add_argument("--duration", type=number("--duration"), default=10.0,
                    help="run length [s]")
    s0.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s0)
    s0.set_defaults(func=_cmd_seed000)

    s2 = subparser(repsub, "seed002", "seed 002: 2S1 platform, torsion bars vs spiral-spring "
                 "packs over a one-sided obstacle, absorbed power / RCAP, claims table",
                 "trackjax reproduce seed002 --no-sensitivity --out /tmp/docs")
    s2.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    s2.add_argument("--no-sensitivity", action="store_true",
                    help="skip the runs with alternative spring-pack estimates")
    s2.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s2)
    s2.set_defaults(func=_cmd_seed002)

    hc = subparser(repsub, "halfcar", "the in-plane model against the half-car drop rig "
                 "(measured data, skipped when absent)", "trackjax reproduce halfcar --out /tmp")
    hc.add_argument("--data", default=None, help="half_car_rig folder "
                    "(default: ../shared/data/half_car_rig)")
    hc.add_argument("--files", nargs="*", default=None,
                    help="file names in that folder (default: every .lvm)")
    _out(hc)
    hc.set_defaults(func=_cmd_halfcar)


# ----------------------------------------------------------------------------- calibrate
def load_any(path, fmt="auto", columns=None):
    """Load a strut-rig record: native CSV, damper-dyno CSV, or any CSV via a column map
    (a half-car .lvm goes to the drop rig: ``trackjax calibrate`` handles it)."""
    from trackjax.identify.data import load_csv, load_damper_dyno, load_native, parse_column_map

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"DATA = {str(path)!r} is not a file")
    if columns:
        return load_csv(path, parse_column_map(columns))
    if fmt == "auto":
        with open(path) as fh:
            head = fh.readline()
            while head.startswith("#"):
                head = fh.readline()
        if head.strip().startswith("Timestamp") or "Force (N)" in head:
            fmt = "dyno"
        elif "time_s" in head:
            fmt = "native"
        else:
            raise ValueError(
                f"cannot tell the format of {path.name} from its header {head.strip()[:80]!r}; "
                "allowed: native (time_s,displacement_m,force_N[,temperature_C,pressure_Pa]), "
                "damper-dyno CSV, or any CSV with --columns 'time=NAME:UNIT,...'"
            )
    if fmt == "dyno":
        return load_damper_dyno(path)
    if fmt == "native":
        return load_native(path)
    raise ValueError(f"--format {fmt!r} needs --columns for a generic CSV")


def write_report(result, path) -> Path:
    """The calibration report (``result.report``) as JSON, written atomically."""
    from trackjax._io import write_json

    return write_json(path, result.report, indent=1)


def _check_rig_preset(model, preset) -> None:
    from trackjax.presets import available_presets, load_preset

    if model != "strut" or preset in ("gas_damper", "gas-damper"):
        return
    fits = [p for p in available_presets() if "unit" in load_preset(p)]
    try:
        ok = "unit" in load_preset(preset)
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"--preset = {preset!r} has no [unit] table; allowed: gas_damper, "
                         f"{', '.join(fits)} or a .toml path with a [unit] table")


def _calibrate_drop(args) -> int:
    """A half-car drop record (.lvm): the same loop on the drop rig (identify/drop.py)."""
    from trackjax.identify.data import load_half_car_drop
    from trackjax.identify.drop import HalfCarDropRig, close_drop_loop, drop_data

    if len(args.data) != 1:
        raise ValueError("DATA: one .lvm drop record at a time (a drop campaign is not "
                         "supported); got " + ", ".join(args.data))
    for flag, val in (("--export", args.export), ("--per-record", args.per_record),
                      ("--fit-area", args.fit_area), ("--plots", args.plots)):
        if val:
            raise ValueError(f"{flag} is for strut and quarter-car records; a .lvm drop "
                             "record takes --report, --starts, --max-effects, --candidates")
    lv = load_half_car_drop(args.data[0])
    data = drop_data(lv)
    rig = HalfCarDropRig(added_mass_kg=float(lv.meta.get("added_mass") or 0.0),
                         fit_roll_inertia=lv.meta.get("motion") == "roll")
    with progress_of(args) as pr:
        res = close_drop_loop(data, rig, n_starts=args.starts, max_effects=args.max_effects,
                              candidates=_names(args.candidates), progress=pr)
    write_report(res, args.report)
    _print_summary(res.report, args.report)
    return 0


def _names(text):
    """'a,b' -> ['a', 'b']; empty or None -> None (every applicable candidate)."""
    out = [n.strip() for n in (text or "").split(",") if n.strip()]
    return out or None


def _print_summary(r, report_path) -> None:
    from trackjax.identify.loop import format_value

    print(f"effects added: {', '.join(r['effects_added']) or '(none)'}")
    print(f"NRMSE train      {r['nrmse_train_before']:.4f} -> {r['nrmse_train_after']:.4f}")
    if "nrmse_validation_before" in r:
        print(f"NRMSE validation {r['nrmse_validation_before']:.4f} -> "
              f"{r['nrmse_validation_after']:.4f}  (chose the effects)")
    print(f"NRMSE hold-out   {r['nrmse_holdout_before']:.4f} -> {r['nrmse_holdout_after']:.4f}"
          "  (seen by no fit and no choice)")
    for name, e in r.get("parameters", {}).items():
        print("  " + format_value(name, e))
    for rec in r.get("records", []):
        loro = rec.get("nrmse_loro")
        print(f"record {rec['source']}: hold-out NRMSE {rec['nrmse_holdout_before']:.4f} -> "
              f"{rec['nrmse_holdout_after']:.4f}"
              + (f", leave-one-record-out {loro:.4f}" if loro is not None else ""))
        for name, e in rec["parameters"].items():
            print("    " + format_value(name, e))
    for c in r.get("confounded", []):
        print(f"confounded: {' vs '.join(c['effects'])} ({c['resolution']})")
    print(f"outcome: {r['outcome']}")
    print(f"report written: {report_path}")


def _cmd_calibrate(args) -> int:
    enable_x64()
    if any(str(d).lower().endswith(".lvm") for d in args.data):
        return _calibrate_drop(args)
    from trackjax.identify.loop import close_the_loop, make_rig

    if args.preset != "auto":
        _check_rig_preset(args.model, args.preset)
    if args.fit_area and (args.model != "strut" or args.preset not in (
            "auto", "gas_damper", "gas-damper")):
        raise ValueError(f"--fit-area with --model {args.model} --preset {args.preset}; "
                         "allowed only with --model strut --preset gas_damper")
    recs = [load_any(d, args.format, args.columns) for d in args.data]
    preset = args.preset
    if preset == "auto":
        preset = "gas_damper" if all(r.meta.get("format") == "damper_dyno" for r in recs) \
            else "han2017_unit"
    _check_rig_preset(args.model, preset)
    per = tuple(n for n in (args.per_record or "").split(",") if n)
    if args.fit_area and (args.model != "strut" or preset not in ("gas_damper", "gas-damper")):
        raise ValueError(f"--fit-area with --model {args.model} --preset {preset}; allowed "
                         "only with --model strut --preset gas_damper")
    rigs = [make_rig(args.model, preset, bool(args.fit_offset), valve=args.valve,
                     p0=rec.meta.get("gas_charge_abs_Pa"), fit_area=args.fit_area)
            for rec in recs]
    campaign = len(recs) > 1
    with progress_of(args) as pr:
        res = close_the_loop(recs if campaign else recs[0], rig=rigs if campaign else rigs[0],
                             n_starts=args.starts, max_effects=args.max_effects,
                             split_mode=args.split, smooth_hz=args.smooth_hz,
                             per_record=per, prior_width=args.prior_width,
                             candidates=_names(args.candidates), progress=pr)
    write_report(res, args.report)
    _print_summary(res.report, args.report)
    if args.export:
        from trackjax.identify.loop import export_result

        print(f"calibrated preset written: {export_result(res, args.export, args.export_record)}")
    if args.plots:
        from trackjax.plots import calibration_figures

        for i in range(len(recs)):
            sub = res.record(i) if campaign else res
            stem = Path(recs[i].source).stem if campaign else "calibration"
            for p in calibration_figures(sub, Path(args.plots), stem=stem):
                print(f"figure written: {p}")
    return 0


def add_calibrate(cal) -> None:
    """The options of ``trackjax calibrate`` on the parser ``cal``."""
    cal.add_argument("data", nargs="+",
                     help="data file(s): native CSV, damper-dyno CSV, CSV + --columns (strut or "
                          "quarter-car records; several = one campaign, one model), or one "
                          "half-car drop record (.lvm, the drop rig)")
    cal.add_argument("--columns", default=None,
                     help="column map 'time=NAME:UNIT,displacement=NAME:UNIT,force=NAME:UNIT' "
                          "(default: none, the format is read from the header)")
    cal.add_argument("--format", default="auto", choices=("auto", "native", "dyno", "csv"),
                     help="record format (auto: from the header)")
    cal.add_argument("--model", default="strut", choices=("strut", "quarter-car"),
                     help="rig model fitted to the record")
    cal.add_argument("--preset", default="auto",
                     help="gas_damper (generic gas damper), han2017_unit (seed-001 unit), or a "
                          ".toml path with a [unit] table (default auto: gas_damper for "
                          "damper-dyno files, else han2017_unit)")
    cal.add_argument("--valve", default="digressive", choices=("digressive", "quadratic"),
                     help="valve law of the gas damper (default: digressive, the docs' pipeline)")
    cal.add_argument("--fit-offset", action="store_true",
                     help="fit the displacement zero x_off in place of the gas volume v0 "
                          "(default: v0 absorbs an unknown zero)")
    cal.add_argument("--fit-area", action="store_true",
                     help="fit the gas damper's rod area (identifiable in a campaign with "
                          "--per-record p0 and declared charges)")
    cal.add_argument("--per-record", default="",
                     help="parameters fitted per record, comma separated (e.g. p0,v0); the "
                          "others are shared by the campaign (default: none)")
    cal.add_argument("--candidates", default="",
                     help="candidate effects, comma separated (default: every effect that "
                          "applies to the rig and the data)")
    cal.add_argument("--prior-width", type=number("--prior-width"), default=0.1,
                     help="relative sd of the prior on a per-record p0 at its declared charge "
                          "[-] (default 0.1)")
    cal.add_argument("--report", default="report.json", help="report JSON path")
    cal.add_argument("--export", default=None,
                     help="write the calibrated strut/unit as a preset TOML (parameters, "
                          "effects, covariance) for simulate and the studies")
    cal.add_argument("--export-record", type=count("--export-record", minimum=0), default=0,
                     help="record whose per-record parameters the export carries [-] "
                          "(default 0)")
    cal.add_argument("--plots", default=None,
                     help="folder for the calibration figures (default: none)")
    cal.add_argument("--starts", type=count("--starts"), default=2,
                     help="multi-start fits of the base model [-]")
    cal.add_argument("--max-effects", type=count("--max-effects", minimum=0), default=4,
                     help="most candidate effects added [-]")
    cal.add_argument("--split", default="interleaved", choices=("interleaved", "tail"),
                     help="validation/hold-out segments interleaved through the record, or "
                          "its tail")
    cal.add_argument("--smooth-hz", type=number("--smooth-hz"), default=None,
                     help="Savitzky-Golay smoothing cutoff for v and a [Hz] (default: auto, "
                          "5x the displacement's highest content within 10-50 Hz: 10-11 Hz "
                          "on the dyno files, the docs' pipeline)")
    add_quiet(cal)
    cal.set_defaults(func=_cmd_calibrate)


# ----------------------------------------------------------------------------- optimize
OPTIMIZE_EPILOG = """example:
  trackjax optimize --list
  trackjax optimize seed003_dlc --tiny --out /tmp/opt
  python -m optimize default --fresh --quiet"""


def add_optimize_arguments(ap) -> None:
    """The options of ``trackjax optimize`` and ``python -m optimize`` (the same command)."""
    ap.add_argument("study", nargs="?", default="default",
                    help="a study TOML file or the name of one in optimize/studies/ "
                         "(--list shows them)")
    ap.add_argument("--list", action="store_true",
                    help="list the studies of optimize/studies/ with their titles and exit")
    ap.add_argument("--out", default=None,
                    help="output folder (default: optimize_out/NAME)")
    ap.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--tiny", action="store_true",
                    help="smoke-test size: 2 seeds, 2 s runs, 3 iterations, 2-point grid")
    add_quiet(ap)
    ap.set_defaults(func=run_optimize)


def _print_studies() -> int:
    from optimize.study import list_studies

    rows = list_studies()
    width = max(len(n) for n in rows) if rows else 0
    for name, title in rows.items():
        print(f"{name:<{width}}  {title}")
    return 0


def run_optimize(args) -> int:
    """Run one optimize/ study end to end (results.json, report.md, figures in args.out)
    and print the optimum against the baseline design (``--list``: the studies)."""
    if args.list:
        return _print_studies()
    from optimize.study import load_study, reduce_study

    st = load_study(args.study)  # ValueError naming the study and the allowed names/keys
    start_jax()
    from optimize import report
    from optimize.study import run_study

    if args.tiny:
        st = reduce_study(st, "tiny")
    st["_file"] = args.study if args.study.endswith(".toml") else f"{args.study}"
    out = args.out or f"optimize_out/{st['name']}"
    t0 = time.time()
    with progress_of(args) as pr:
        res = run_study(st, out, progress=pr, resume=not args.fresh)
    res["study"]["_file"] = st["_file"]
    md = report.write(res, out)
    print(f"\n== {st['name']}: {st.get('title', '')}  ({time.time() - t0:.0f} s)")
    if res["kind"] == "scaling":
        for r in res["rows"]:
            print(f"  d = {r['d']:3d}: sims to within 1 % of J_best = {r['J_best']:.5g}: "
                  + ", ".join(f"{m} " + (f"> {x['budget_sims']:.0f}" if x["sims_to_1pct"] is None
                                         else f"{x['sims_to_1pct']:.0f}")
                              for m, x in r["methods"].items()))
    elif res["kind"] == "d_sweep":
        for r in res["rows"]:
            print(f"  {r['metric']:6s} {r['speed_kmh']:4.0f} km/h: gradient d = "
                  f"{r['grad_d_mm']:.3f} mm, sweep minimum {r['grid_min_d_mm']:g} mm "
                  f"(step {r['grid_step_mm']:g}): within one step: {r['within_one_step']}")
    else:
        _print_optimum(res)
    print(f"  results: {out}/results.json, report: {md}")
    return 0


def _print_optimum(res) -> None:
    names = [v["name"] for v in res["variables"]]
    units = {v["name"]: (v["scale"], v["unit"]) for v in res["variables"]}
    print(f"  {'':10s}" + "".join(f"{n + ' [' + units[n][1] + ']':>16s}" for n in names)
          + f"{'J':>12s}")
    for key in ("baseline", "optimum"):
        x = res[key]["x"]
        print(f"  {key:10s}" + "".join(f"{xi * units[n][0]:16.4g}" for n, xi in
                                       zip(names, x, strict=True))
              + f"{res[key]['J']:12.5g}")
    keys = list(res["terms"]) + [k for k in res["constraints"] if k not in res["terms"]]
    for cond in res["baseline"]["metrics"]:
        b, o = res["baseline"]["metrics"][cond], res["optimum"]["metrics"][cond]
        print(f"  {cond:10s}" + "  ".join(f"{k}: {b[k]:.4g} -> {o[k]:.4g}"
                                          + (f" (limit {res['constraints'][k]:g})"
                                             if k in res["constraints"] else "")
                                          for k in keys))
    c = res["comparison"]

    def n(v):
        return "not reached" if v is None else f"{v:.0f}"

    others = "".join(f", {label} {n(c[key])}" for key, label in (("cma_es", "CMA-ES"),
                                                                  ("random", "random search"))
                     if key in c)
    print(f"  simulations to within 1 % of the best J found ({c['J_best']:.5g}): gradient "
          f"{n(c['gradient_all_starts'])}, grid {n(c['grid'])}, Nelder-Mead "
          f"{n(c['nelder_mead'])}{others} (forward-simulation equivalents; a gradient "
          f"evaluation = {res['grad_cost']['grad_cost']:.2f} forward)")
    if "comfort_limit" in res:
        cl = res["comfort_limit"]
        for key in ("baseline", "optimum"):
            print(f"  highest speed with {cl['metric']} <= {cl['limit']:g} ({key}): "
                  f"{n(cl[key]['limit_speed_kmh'])} km/h; constraints also met: "
                  f"{n(cl[key]['limit_speed_feasible_kmh'])} km/h")


# ----------------------------------------------------------------------------- bench
def _cmd_bench(args) -> int:
    """Run benchmarks/harness.py (a source checkout only) in a child process."""
    if not BENCH_HARNESS.is_file():
        print("trackjax bench: error: the benchmarks ship with the source tree, not with the "
              f"installed package ({BENCH_HARNESS} is absent); allowed: run it from a clone of "
              "the repository (python benchmarks/harness.py)", file=sys.stderr)
        return 2
    cmd = [sys.executable, str(BENCH_HARNESS)]
    cmd += ["--help"] if args.harness_help else ["--workload", args.name, *args.harness_args]
    return subprocess.call(cmd)


def add_bench(b) -> None:
    """The options of ``trackjax bench`` on the parser ``b`` (the rest go to the harness)."""
    b.add_argument("name", nargs="?", default="quarter_car",
                   help="workload: quarter_car, tracked or all (default: quarter_car)")
    b.add_argument("--harness-help", action="store_true",
                   help="show the harness's own options (--quick, --sizes, --methods, ...)")
    b.set_defaults(func=_cmd_bench, harness_args=[])
