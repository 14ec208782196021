"""The ``trackjax`` command.

    trackjax simulate quarter-car [--strut model1] [--road-class C] [--speed-kmh 40]
                                  [--seeds 16] [--duration 60] [--dt 0.001] [--out DIR]
    trackjax reproduce seed003 [--seeds 64] [--out docs]
    trackjax reproduce seed001 | seed000 | seed002 | halfcar [--small] [--out docs] ...
    trackjax calibrate DATA --model strut --preset han2017_unit --report report.json ...
    trackjax optimize [STUDY] [--out DIR] [--fresh] [--tiny]   (= python -m optimize)

Every option is validated here (the boundary): a bad value exits with status 2 and a
message naming the option and its allowed range. The reproductions compute in
trackjax/papers/ and write their documents with trackjax/reproduce/.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["number", "build_parser", "main", "load_any", "write_report",
           "add_optimize_arguments", "run_optimize"]


# ----------------------------------------------------------------------------- options
def number(name, integer=False, minimum=0.0, open_lo=True):
    """argparse ``type`` for a finite number (``integer``: an int) above ``minimum``
    (``open_lo``: strictly above, else at least); the error names the option and range."""

    def conv(text):
        try:
            v = int(text) if integer else float(text)
        except ValueError as exc:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is not {kind}") from exc
        bad = (v <= minimum if open_lo else v < minimum) or v != v or v == float("inf")
        if bad:
            rng = f"> {minimum:g}" if open_lo else f">= {minimum:g}"
            raise argparse.ArgumentTypeError(f"{name} = {text!r}; allowed range: {rng} (finite)")
        return v

    return conv


def _count(name):
    return number(name, integer=True, minimum=1, open_lo=False)


def _enable_x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _start_jax():
    """One CPU device per core (before any JAX computation), then float64."""
    from trackjax.batch import use_all_cores

    n = use_all_cores()
    _enable_x64()
    return n


def _say(message):
    print(message, flush=True)


# ----------------------------------------------------------------------------- simulate
def _cmd_simulate_quarter_car(args) -> int:
    _enable_x64()
    import numpy as np

    from trackjax.montecarlo import quarter_car_monte_carlo, summarize
    from trackjax.plots import quarter_car_figure
    from trackjax.vehicles.quarter_car import quarter_car_preset

    params = quarter_car_preset(args.preset, strut=args.strut)
    speed = args.speed_kmh / 3.6
    res = quarter_car_monte_carlo(params, args.road_class, speed, args.seeds, seed=args.seed,
                                  duration=args.duration, dt=args.dt, settle=args.settle,
                                  road_method=args.road_method)
    print(f"trackjax quarter car: preset {args.preset}, strut {args.strut}, ISO 8608 class "
          f"{args.road_class}, {args.speed_kmh:g} km/h, {args.seeds} road seeds x "
          f"{args.duration:g} s, dt = {args.dt * 1e3:g} ms (RK4)")
    units = {"dlc": "-", "body_acc_rms": "m/s^2", "body_acc_wk_rms": "m/s^2",
             "absorbed_power": "W", "stroke_rms": "m", "tire_force_min": "N",
             "lift_off_fraction": "-"}
    print(f"{'metric':<18}{'unit':>7}{'mean':>12}{'95% CI of mean':>26}{'min':>11}{'max':>11}")
    for k, v in res.items():
        s = summarize(v)
        ci = f"[{s['ci95'][0]:.4g}, {s['ci95'][1]:.4g}]" if s["ci95"] else "-"
        print(f"{k:<18}{units[k]:>7}{s['mean']:>12.4g}{ci:>26}{np.min(v):>11.4g}{np.max(v):>11.4g}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig = quarter_car_figure(params, args.road_class, speed, args.duration, args.dt, res,
                             out / "quarter_car.png", seed=args.seed)
    print(f"figure written: {fig}")
    return 0


# ----------------------------------------------------------------------------- reproduce
def _cmd_seed003(args) -> int:
    _enable_x64()
    from trackjax.papers import seed003
    from trackjax.reproduce import seed003 as report

    res = seed003.run(n_seeds=args.seeds, duration=args.duration, dt=args.dt, progress=_say)
    print(f"table written: {report.write(res, Path(args.out))}")
    return 0


def _cmd_seed001(args) -> int:
    _start_jax()
    from trackjax.papers import seed001
    from trackjax.reproduce import seed001 as report

    kw = {"n_seeds": args.seeds, "duration": args.duration, "dt": args.dt,
          "settle": args.settle, "data_dir": args.data}
    cfg = (seed001.small_config(**{k: v for k, v in kw.items() if k in ("data_dir",)})
           if args.small else seed001.Config(**kw).validate())
    res = seed001.run(config=cfg, progress=_say)
    for path in report.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_seed000(args) -> int:
    _start_jax()
    from trackjax.papers import seed000
    from trackjax.reproduce import seed000 as report

    cfg = seed000.small_config() if args.small else seed000.Config(duration=args.duration)
    res = seed000.run(config=cfg, progress=_say)
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _cmd_seed002(args) -> int:
    _start_jax()
    from trackjax.papers import seed002
    from trackjax.reproduce import seed002 as report

    cfg = seed002.small_config() if args.small else seed002.Config(dt=args.dt)
    res = seed002.run(config=cfg, progress=_say,
                      sensitivity=not (args.small or args.no_sensitivity))
    for c in res["claims"]:
        print(f"[{c['verdict']}] {c['claim']}: {c['ours']}")
    for path in report.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_halfcar(args) -> int:
    _start_jax()
    from trackjax.papers import halfcar_validation as hv
    from trackjax.reproduce import halfcar_validation as report

    res = hv.run(data_dir=args.data, files=args.files, progress=_say)
    if res is None:
        print(f"half-car data not found under {args.data or hv.default_data_dir()}: skipped")
        return 0
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _add_reproduce(repsub) -> None:
    s3 = repsub.add_parser("seed003", help="DLC of Model 1 vs 2 over class, speed, mass")
    s3.add_argument("--seeds", type=_count("--seeds"), default=64)
    s3.add_argument("--duration", type=number("--duration"), default=60.0)
    s3.add_argument("--dt", type=number("--dt"), default=1e-3)
    s3.add_argument("--out", default="docs")
    s3.set_defaults(func=_cmd_seed003)

    s1 = repsub.add_parser("seed001", help="tracked vehicle ride safety: sweeps of tube "
                           "diameter, charge and tensioner pressure (Figs. 8-14)")
    s1.add_argument("--seeds", type=number("--seeds", integer=True, minimum=2, open_lo=False),
                    default=32, help="road seeds per point (>= 2)")
    s1.add_argument("--duration", type=number("--duration"), default=8.0, help="[s]")
    s1.add_argument("--settle", type=number("--settle", minimum=0.0, open_lo=False),
                    default=1.0, help="discarded start [s]")
    s1.add_argument("--dt", type=number("--dt"), default=1e-3, help="[s]")
    s1.add_argument("--data", default=None, help="shared data folder (default ../shared/data)")
    s1.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    s1.add_argument("--out", default="docs")
    s1.set_defaults(func=_cmd_seed001)

    s0 = repsub.add_parser("seed000", help="sinusoidal inputs, frequency response and ride "
                           "comfort of the seed-000 vehicle")
    s0.add_argument("--duration", type=number("--duration"), default=10.0, help="[s]")
    s0.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    s0.add_argument("--out", default="docs")
    s0.set_defaults(func=_cmd_seed000)

    s2 = repsub.add_parser("seed002", help="2S1 platform: torsion bars vs spiral-spring packs "
                           "over a one-sided obstacle, absorbed power / RCAP, claims table")
    s2.add_argument("--dt", type=number("--dt"), default=1e-3, help="[s]")
    s2.add_argument("--no-sensitivity", action="store_true",
                    help="skip the runs with alternative spring-pack estimates")
    s2.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    s2.add_argument("--out", default="docs")
    s2.set_defaults(func=_cmd_seed002)

    hc = repsub.add_parser("halfcar", help="in-plane model against the half-car drop rig")
    hc.add_argument("--data", default=None, help="half_car_rig folder "
                    "(default ../shared/data/half_car_rig)")
    hc.add_argument("--files", nargs="*", default=None, help="file names (default: all .lvm)")
    hc.add_argument("--out", default="docs")
    hc.set_defaults(func=_cmd_halfcar)


# ----------------------------------------------------------------------------- calibrate
def load_any(path, fmt="auto", columns=None):
    """Load a strut-rig record: native CSV, damper-dyno CSV, or any CSV via a column map."""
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


def _cmd_calibrate(args) -> int:
    _enable_x64()
    from trackjax.identify.loop import close_the_loop, make_rig

    rec = load_any(args.data, args.format, args.columns)
    fit_offset = True if args.fit_offset else (not rec.meta.get("displacement_zero_known", True))
    rig = make_rig(args.model, args.preset, fit_offset)
    win = None
    if args.smooth_hz:
        from trackjax.identify.rig import default_window

        win = default_window(1.0 / rec.dt, 3, args.smooth_hz)
    res = close_the_loop(rec, rig=rig, n_starts=args.starts, max_effects=args.max_effects,
                         split_mode=args.split, smooth_window=win, progress=_say)
    write_report(res, args.report)
    r = res.report
    print(f"effects added: {', '.join(r['effects_added']) or '(none)'}")
    print(f"NRMSE train    {r['nrmse_train_before']:.4f} -> {r['nrmse_train_after']:.4f}")
    print(f"NRMSE hold-out {r['nrmse_holdout_before']:.4f} -> {r['nrmse_holdout_after']:.4f}")
    print(f"outcome: {r['outcome']}")
    print(f"report written: {args.report}")
    if args.plots:
        from trackjax.plots import calibration_figures

        for p in calibration_figures(res, Path(args.plots)):
            print(f"figure written: {p}")
    return 0


def _add_calibrate(cal) -> None:
    cal.add_argument("data",
                     help="data file (native CSV, damper-dyno CSV, .lvm, or CSV + --columns)")
    cal.add_argument("--columns", default=None,
                     help="column map 'time=NAME:UNIT,displacement=NAME:UNIT,force=NAME:UNIT'")
    cal.add_argument("--format", default="auto", choices=("auto", "native", "dyno", "csv"))
    cal.add_argument("--model", default="strut", choices=("strut", "quarter-car"))
    cal.add_argument("--preset", default="han2017_unit",
                     help="han2017_unit (seed-001 unit), gas_damper (generic), or a .toml path")
    cal.add_argument("--fit-offset", action="store_true",
                     help="fit the displacement zero (for data whose zero is unknown)")
    cal.add_argument("--report", default="report.json")
    cal.add_argument("--plots", default=None)
    cal.add_argument("--starts", type=_count("--starts"), default=3)
    cal.add_argument("--max-effects", type=int, default=3)
    cal.add_argument("--split", default="interleaved", choices=("interleaved", "tail"),
                     help="hold-out segments interleaved through the record, or its tail")
    cal.add_argument("--smooth-hz", type=number("--smooth-hz"), default=None,
                     help="Savitzky-Golay smoothing cutoff for v and a [Hz] (default 50)")
    cal.set_defaults(func=_cmd_calibrate)


# ----------------------------------------------------------------------------- optimize
def add_optimize_arguments(ap) -> None:
    """The options of ``trackjax optimize`` and ``python -m optimize`` (the same command)."""
    ap.add_argument("study", nargs="?", default="default",
                    help="a study TOML file or the name of one in optimize/studies/")
    ap.add_argument("--out", default=None, help="output folder (default optimize_out/NAME)")
    ap.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--tiny", action="store_true",
                    help="smoke-test size: 2 seeds, 2 s runs, 3 iterations, 2-point grid")
    ap.set_defaults(func=run_optimize)


def run_optimize(args) -> int:
    """Run one optimize/ study end to end (results.json, report.md, figures in args.out)
    and print the optimum against the baseline design."""
    _start_jax()
    from optimize import report
    from optimize.study import load_study, reduce_study, run_study

    st = load_study(args.study)
    if args.tiny:
        st = reduce_study(st, "tiny")
    st["_file"] = args.study if args.study.endswith(".toml") else f"{args.study}"
    out = args.out or f"optimize_out/{st['name']}"
    t0 = time.time()
    res = run_study(st, out, resume=not args.fresh)
    res["study"]["_file"] = st["_file"]
    md = report.write(res, out)
    print(f"\n== {st['name']}: {st.get('title', '')}  ({time.time() - t0:.0f} s)")
    if res["kind"] == "d_sweep":
        for r in res["rows"]:
            print(f"  {r['metric']:6s} {r['speed_kmh']:4.0f} km/h: gradient d = "
                  f"{r['grad_d_mm']:.3f} mm, sweep minimum {r['grid_min_d_mm']:g} mm "
                  f"(step {r['grid_step_mm']:g}): within one step: {r['within_one_step']}")
    else:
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

        print(f"  simulations to within 1 % of the best J found ({c['J_best']:.5g}): gradient "
              f"{n(c['gradient_all_starts'])}, grid {n(c['grid'])}, Nelder-Mead "
              f"{n(c['nelder_mead'])} (forward-simulation equivalents; a gradient "
              f"evaluation = {res['grad_cost']['grad_cost']:.2f} forward)")
        if "comfort_limit" in res:
            cl = res["comfort_limit"]
            for key in ("baseline", "optimum"):
                print(f"  highest speed with {cl['metric']} <= {cl['limit']:g} ({key}): "
                      f"{n(cl[key]['limit_speed_kmh'])} km/h; constraints also met: "
                      f"{n(cl[key]['limit_speed_feasible_kmh'])} km/h")
    print(f"  results: {out}/results.json, report: {md}")
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from trackjax.montecarlo import ROAD_METHODS
    from trackjax.road import ISO8608_GQ0
    from trackjax.vehicles.quarter_car import STRUT_KINDS

    ap = argparse.ArgumentParser(prog="trackjax", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate a vehicle on random roads")
    simsub = sim.add_subparsers(dest="vehicle", required=True)
    qc = simsub.add_parser("quarter-car", help="seed-003 quarter car, Monte Carlo over roads")
    qc.add_argument("--preset", default="seed003_truck")
    qc.add_argument("--strut", default="model1", choices=STRUT_KINDS)
    qc.add_argument("--road-class", default="C", choices=sorted(ISO8608_GQ0))
    qc.add_argument("--road-method", default="filtered_noise", choices=ROAD_METHODS)
    qc.add_argument("--speed-kmh", type=number("--speed-kmh"), default=40.0)
    qc.add_argument("--seeds", type=_count("--seeds"), default=16)
    qc.add_argument("--seed", type=int, default=0)
    qc.add_argument("--duration", type=number("--duration"), default=60.0, help="[s]")
    qc.add_argument("--settle", type=float, default=5.0, help="discarded start [s]")
    qc.add_argument("--dt", type=number("--dt"), default=1e-3, help="[s]")
    qc.add_argument("--out", default="trackjax_out")
    qc.set_defaults(func=_cmd_simulate_quarter_car)

    rep = sub.add_parser("reproduce", help="reproduce a seed paper's study")
    _add_reproduce(rep.add_subparsers(dest="study", required=True))

    _add_calibrate(sub.add_parser("calibrate", help="fit a strut model to measured data, "
                                  "close the loop"))
    add_optimize_arguments(sub.add_parser("optimize", help="run a design study of "
                                          "optimize/studies/ (as python -m optimize)"))
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"trackjax: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
