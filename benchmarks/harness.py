"""Benchmark harness: one command, every method on the same workload, one table.

    python benchmarks/harness.py                       # full run (sizes 1, 64, 1024, 8192)
    python benchmarks/harness.py --quick               # B = 2, 0.2 s: the smoke test
    python benchmarks/harness.py --sizes 1,64 --methods numpy,trackjax-f64
    python benchmarks/harness.py --workload tracked    # the in-plane tracked vehicle

The workloads (what is computed, by which methods) are in benchmarks/workloads/, the
worker processes, timing and memory in benchmarks/runner.py, the agreement checks,
tables, targets and figures in benchmarks/report.py. See benchmarks/README.md for the
results and their caveats.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from report import check_and_report, tracked_unit_comparison  # noqa: E402
from runner import measure  # noqa: E402
from workloads import TRACKED_UNIT_LABELS, TRACKED_UNITS, WORKLOADS  # noqa: E402

QUICK = {"sizes": [2], "grad_sizes": [2], "duration": 0.2, "settle": 0.05, "ivp_seeds": 1,
         "curve_seeds": 2, "curve_durations": [0.2], "layout_sizes": [2]}
"""What ``--quick`` sets (the smoke test's size)."""


def _overrides(s):
    """'k=v,k2=v2' -> {k: literal v} (Python literals: True, 1e-3, ...)."""
    out = {}
    for item in filter(None, s.split(",")):
        key, _, val = item.partition("=")
        out[key.strip()] = ast.literal_eval(val.strip())
    return out


def _ints(s):
    return [int(x) for x in s.split(",") if x]


def _floats(s):
    return [float(x) for x in s.split(",") if x]


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workload", default="quarter_car", choices=[*sorted(WORKLOADS), "all"])
    ap.add_argument("--quick", action="store_true",
                    help="tiny run for the smoke test: B=2, 0.2 s, settle 0.05 s")
    ap.add_argument("--sizes", type=_ints, default=[1, 64, 1024, 8192])
    ap.add_argument("--grad-sizes", type=_ints, default=[1, 64, 1024])
    ap.add_argument("--methods", type=lambda s: s.split(","), default=None)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ivp-seeds", type=int, default=3)
    ap.add_argument("--curve-seeds", type=int, default=None,
                    help="B of the memory curve (default 1024; tracked: 64)")
    ap.add_argument("--layout-sizes", type=_ints, default=[64],
                    help="B of the state-layout rows (tracked vehicle; '' for none)")
    ap.add_argument("--curve-durations", type=_floats, default=[0.5, 1.0, 2.0, 5.0, 10.0])
    ap.add_argument("--no-curve", dest="curve", action="store_false")
    ap.add_argument("--no-sharding-check", dest="sharding_check", action="store_false")
    ap.add_argument("--in-process", action="store_true",
                    help="run rows in this process (faster; no per-row peak memory)")
    ap.add_argument("--out-dir", type=Path, default=HERE)
    ap.add_argument("--update-readme", action="store_true",
                    help="replace the results section of benchmarks/README.md")
    ap.add_argument("--timeout", type=float, default=3600.0)
    ap.add_argument("--qc-overrides", type=_overrides, default={},
                    help="quarter-car preset fields, e.g. 'tire_lift_off=False,end_stops=False' "
                         "(seed 003 as written: linear tyre, no end stops)")
    ap.add_argument("--tracked-unit", default="default", choices=[*TRACKED_UNITS, "both"],
                    help="HPS unit of the tracked workload: trackjax's default unit (oil column, "
                         "cavitation, thermal gas), the paper's (PAPER_AS_WRITTEN; results in "
                         "OUT_DIR/paper_unit), or both in one run with a per-seed-step "
                         "comparison (OUT_DIR/tracked_unit_comparison.md)")
    a = ap.parse_args(argv)
    if a.quick:  # options given explicitly on the command line keep their values
        for key, val in QUICK.items():
            if getattr(a, key) == ap.get_default(key):
                setattr(a, key, val)
    return a


def main(argv=None):
    a = parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    rc = 0
    for name in (sorted(WORKLOADS) if a.workload == "all" else [a.workload]):
        if name != "tracked":
            record = measure(argparse.Namespace(**dict(vars(a), workload=name)))
            rc |= check_and_report(record, a.out_dir, update_readme=a.update_readme)
            continue
        units = ["paper", "default"] if a.tracked_unit == "both" else [a.tracked_unit]
        records = {}
        for unit in units:
            print(f"tracked workload, {TRACKED_UNIT_LABELS[unit]}", flush=True)
            record = measure(argparse.Namespace(**dict(vars(a), workload=name,
                                                       tracked_unit=unit)))
            record["tracked_unit"] = unit
            paper = unit == "paper"
            rc |= check_and_report(record, a.out_dir / "paper_unit" if paper else a.out_dir,
                                   update_readme=a.update_readme and not paper)
            records[unit] = record
        if len(records) == 2:
            tracked_unit_comparison(records, a.out_dir)
    return rc


if __name__ == "__main__":
    sys.exit(main())
