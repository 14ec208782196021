"""``python -m optimize [STUDY.toml] [--out DIR] [--fresh]``: run one study end to end.

Without a study the built-in default runs (optimize/studies/default.toml: the seed-003
quarter car, orifice areas A12, A13 and charge pressure p0 for minimum DLC on ISO classes
C-E under a stroke constraint, small size: about 2 minutes on 2 cores). Writes
results.json, report.md and figures to DIR (default optimize_out/<study name>) and prints
the optimum against the baseline design. A study whose checkpoint exists in DIR resumes
from it (``--fresh`` starts over; ``--tiny`` runs a smoke-test size).
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m optimize", description=__doc__.split("\n")[0])
    ap.add_argument("study", nargs="?", default="default",
                    help="a study TOML file or the name of one in optimize/studies/")
    ap.add_argument("--out", default=None, help="output folder (default optimize_out/NAME)")
    ap.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--tiny", action="store_true",
                    help="smoke-test size: 2 seeds, 2 s runs, 3 iterations, 2-point grid")
    args = ap.parse_args(argv)

    import jax

    from trackjax.studies.seed001 import use_all_cores

    use_all_cores()
    jax.config.update("jax_enable_x64", True)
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


if __name__ == "__main__":
    sys.exit(main())
