"""``trackjax reproduce seed001 | seed000 | seed002 | halfcar``: study subcommands.

The lead wires them into trackjax/cli.py with ``add_subcommands(repsub)``, where
``repsub`` is the sub-parser group of ``trackjax reproduce``. Options are validated by
argparse types (a bad value exits with status 2 naming the option).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _number(name, integer=False, minimum=0.0, open_lo=True):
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


def _start_jax():
    """One CPU device per core (before any JAX computation), then float64."""
    import jax

    from trackjax.studies.seed001 import use_all_cores

    n = use_all_cores()
    jax.config.update("jax_enable_x64", True)
    return n


def _cmd_seed001(args) -> int:
    _start_jax()
    from trackjax.studies import seed001

    kw = {"n_seeds": args.seeds, "duration": args.duration, "dt": args.dt,
          "settle": args.settle, "data_dir": args.data}
    cfg = (seed001.small_config(**{k: v for k, v in kw.items() if k in ("data_dir",)})
           if args.small else seed001.Config(**kw).validate())
    res = seed001.run(config=cfg, progress=lambda m: print(m, flush=True))
    for path in seed001.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_seed000(args) -> int:
    _start_jax()
    from trackjax.studies import seed000

    cfg = seed000.small_config() if args.small else seed000.Config(duration=args.duration)
    res = seed000.run(config=cfg, progress=lambda m: print(m, flush=True))
    print(f"written: {seed000.write(res, Path(args.out))}")
    return 0


def _cmd_halfcar(args) -> int:
    _start_jax()
    from trackjax.studies import halfcar_validation as hv

    res = hv.run(data_dir=args.data, files=args.files, progress=lambda m: print(m, flush=True))
    if res is None:
        print(f"half-car data not found under {args.data or hv.default_data_dir()}: skipped")
        return 0
    print(f"written: {hv.write(res, Path(args.out))}")
    return 0


def _cmd_seed002(args) -> int:
    _start_jax()
    from trackjax.studies import seed002

    cfg = seed002.small_config() if args.small else seed002.Config(dt=args.dt)
    res = seed002.run(config=cfg, progress=lambda m: print(m, flush=True),
                      sensitivity=not (args.small or args.no_sensitivity))
    for c in res["claims"]:
        print(f"[{c['verdict']}] {c['claim']}: {c['ours']}")
    for path in seed002.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def add_subcommands(repsub) -> None:
    """Register seed001, seed000, seed002 and halfcar under ``trackjax reproduce``."""
    s1 = repsub.add_parser("seed001", help="tracked vehicle ride safety: sweeps of tube "
                           "diameter, charge and tensioner pressure (Figs. 8-14)")
    s1.add_argument("--seeds", type=_number("--seeds", integer=True, minimum=2, open_lo=False),
                    default=32, help="road seeds per point (>= 2)")
    s1.add_argument("--duration", type=_number("--duration"), default=8.0, help="[s]")
    s1.add_argument("--settle", type=_number("--settle", minimum=0.0, open_lo=False),
                    default=1.0, help="discarded start [s]")
    s1.add_argument("--dt", type=_number("--dt"), default=1e-3, help="[s]")
    s1.add_argument("--data", default=None, help="shared data folder (default ../shared/data)")
    s1.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    s1.add_argument("--out", default="docs")
    s1.set_defaults(func=_cmd_seed001)

    s0 = repsub.add_parser("seed000", help="sinusoidal inputs, frequency response and ride "
                           "comfort of the seed-000 vehicle")
    s0.add_argument("--duration", type=_number("--duration"), default=10.0, help="[s]")
    s0.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    s0.add_argument("--out", default="docs")
    s0.set_defaults(func=_cmd_seed000)

    s2 = repsub.add_parser("seed002", help="2S1 platform: torsion bars vs spiral-spring packs "
                           "over a one-sided obstacle, absorbed power / RCAP, claims table")
    s2.add_argument("--dt", type=_number("--dt"), default=1e-3, help="[s]")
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
