"""The trackjax command: simulate, reproduce, calibrate, optimize, bench.

    trackjax simulate quarter-car|tracked|platform [--road iso|measured|obstacle] ...
                      [--save FILE.nc|FILE.csv --save-seeds 0,3 --save-outputs a,b]
    trackjax reproduce seed000|seed001|seed002|seed003|halfcar [--small] [--out docs]
    trackjax calibrate DATA --model strut --preset han2017_unit --report report.json
    trackjax optimize [STUDY] [--list] [--tiny] [--out DIR]   (same as python -m optimize)
    trackjax bench [NAME] [harness options]                   (source checkout only)
    trackjax --version

Every option is validated here (the boundary): a bad value exits with status 2 and a
message naming the option and its allowed values, never a traceback. ``simulate``
builds its road inputs, batched runs and metrics from the library (trackjax.road,
.simulate, .metrics.vehicles, .montecarlo); time histories and the per-seed metrics table
are written by trackjax/histories.py (``--save``); the reproductions compute in
trackjax/papers/ and write their documents with trackjax/reproduce/. Long work reports
through trackjax.progress.Progress (a bar with ETA on stderr), silenced by --quiet.
Compiled programs are kept in JAX's persistent compilation cache (trackjax/cache.py;
``--no-cache`` or ``TRACKJAX_CACHE_DIR=off`` turns it off).
"""

from __future__ import annotations

import argparse
import sys

from trackjax.cli.commands import (
    BENCH_HARNESS,
    OPTIMIZE_EPILOG,
    add_bench,
    add_calibrate,
    add_optimize_arguments,
    add_reproduce,
    load_any,
    run_optimize,
    write_report,
)
from trackjax.cli.options import HelpFormatter, add_no_cache, number, start_cache, subparser
from trackjax.cli.simulate import add_simulate

__all__ = ["number", "build_parser", "main", "load_any", "write_report", "HelpFormatter",
           "OPTIMIZE_EPILOG", "add_optimize_arguments", "run_optimize", "run_guarded",
           "BENCH_HARNESS"]


# ----------------------------------------------------------------------------- parser
def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("trackjax")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``trackjax`` command (every subcommand and option)."""
    ap = argparse.ArgumentParser(
        prog="trackjax", formatter_class=HelpFormatter,
        description="trackjax: differentiable simulation of hydro-pneumatic suspensions of "
                    "tracked and wheeled vehicles.",
        epilog="examples:\n  trackjax simulate quarter-car --seeds 8 --duration 20\n"
               "  trackjax simulate tracked --save tracked.nc\n"
               "  trackjax optimize --list\n"
               "  trackjax <command> --help    (options of one command)")
    ap.add_argument("--version", action="version", version=f"trackjax {_version()}")
    add_no_cache(ap)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = subparser(sub, "simulate", "simulate a vehicle on ISO, measured or obstacle roads",
                  "trackjax simulate quarter-car --road-class D --save qc.nc")
    add_simulate(sim.add_subparsers(dest="vehicle", required=True, metavar="VEHICLE"))
    rep = subparser(sub, "reproduce", "reproduce a seed paper's study (report and figures)",
                  "trackjax reproduce seed002 --small --out /tmp/docs")
    add_reproduce(rep.add_subparsers(dest="study", required=True, metavar="STUDY"))
    add_calibrate(subparser(sub, "calibrate", "fit a strut model to measured data and close "
                           "the loop (residual, candidate effects, refit)",
                           "trackjax calibrate ../shared/data/damper_dyno/"
                           "t1_1_1_18_18_s5_n10_50psi.csv --preset gas_damper "
                           "--report cal.json --plots cal"))
    opt = sub.add_parser("optimize", help="run a design study of optimize/studies/ (the same "
                         "as python -m optimize)", formatter_class=HelpFormatter,
                         description="Run a design study of optimize/studies/ (the same as "
                                     "python -m optimize).", epilog=OPTIMIZE_EPILOG)
    add_optimize_arguments(opt)
    add_bench(subparser(sub, "bench", "run the benchmark harness (benchmarks/harness.py, "
                       "source checkout only); further options go to the harness",
                       "trackjax bench quarter_car --quick\n"
                       "  trackjax bench tracked --sizes 1,64 --no-curve"))
    return ap


def run_guarded(func, args, prog="trackjax") -> int:
    """``func(args)`` with user errors turned into ``prog: error: ...`` and exit status 2.

    The boundary checks raise ValueError naming the option and its allowed values;
    FloatingPointError is a diverged run; FileNotFoundError a file named on the command
    line that is not there. Anything else is a bug and keeps its traceback."""
    try:
        return int(func(args) or 0)
    except ValueError as exc:
        msg = str(exc)
    except FloatingPointError as exc:
        msg = f"{exc} (a smaller --dt may help)"
    except FileNotFoundError as exc:
        msg = f"file not found: {exc.filename}; allowed: an existing file"
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    """Run the ``trackjax`` command on ``argv`` (default: sys.argv[1:]); the exit status."""
    ap = build_parser()
    args, extra = ap.parse_known_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for provenance
    if extra:
        if args.command != "bench":
            ap.error(f"unrecognized arguments: {' '.join(extra)}")
        args.harness_args = list(extra)
    start_cache(args)
    return run_guarded(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
