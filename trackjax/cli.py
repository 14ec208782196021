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
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from trackjax._paths import REPO

__all__ = ["number", "build_parser", "main", "load_any", "write_report", "HelpFormatter",
           "OPTIMIZE_EPILOG", "add_optimize_arguments", "run_optimize", "run_guarded",
           "BENCH_HARNESS"]

BENCH_HARNESS = REPO / "benchmarks" / "harness.py"
"""The benchmark harness of a source checkout (absent from an installed package)."""


# ----------------------------------------------------------------------------- options
class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Descriptions and epilogs as written (examples keep their lines), and "(default: X)"
    after every option's help unless the help already says its default or it has none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is v for v in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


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


def _count(name, minimum=1):
    return number(name, integer=True, minimum=minimum, open_lo=False)


def _nonneg(name):
    return number(name, minimum=0.0, open_lo=False)


def _enable_x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _start_jax():
    """One CPU device per core (before any JAX computation), then float64."""
    from trackjax.batch import use_all_cores

    n = use_all_cores()
    _enable_x64()
    return n


def _progress(args):
    from trackjax.progress import Progress

    return Progress(quiet=getattr(args, "quiet", False))


def _add_quiet(p) -> None:
    p.add_argument("--quiet", action="store_true",
                   help="no progress messages or bars (results are still printed)")


def _parser(sub, name, help, epilog, description=None):
    return sub.add_parser(name, help=help, description=description or help[:1].upper() + help[1:],
                          epilog="example:\n" + epilog, formatter_class=HelpFormatter)


# ----------------------------------------------------------------------------- presets
_PRESET_KINDS = {  # vehicle: (tables the preset must have, what it is)
    "quarter-car": (("vehicle", "strut"), "a quarter-car preset ([vehicle] and [strut])"),
    "tracked": (("vehicle", "suspension", "contact", "track"),
                "an in-plane tracked-vehicle preset ([vehicle], [suspension], [track])"),
    "platform": (("vehicle", "config", "manoeuvre"),
                 "a platform preset ([vehicle], [config.*], [manoeuvre])"),
}


def _check_preset(vehicle: str, name: str) -> dict:
    """Load preset ``name`` and check that it describes ``vehicle`` (ValueError naming
    --preset and the presets that do)."""
    from trackjax.presets import available_presets, load_preset

    need, what = _PRESET_KINDS[vehicle]
    fits = [p for p in available_presets() if all(t in load_preset(p) for t in need)]
    try:
        data = load_preset(name)
    except ValueError:
        data = None
    if data is None or not all(t in data for t in need):
        raise ValueError(f"--preset = {name!r} is not {what}; allowed: {', '.join(fits)} or a "
                         f".toml path with those tables")
    return data


# ----------------------------------------------------------------------------- roads
_MEASURED_HELP = "sorel (0.25 m IRI profile, 544 m), belgian_block (10 m, tiled)"


def _data_dir(args) -> Path:
    from trackjax.papers import seed001

    return seed001.data_dir(seed001.Config(data_dir=args.data))


def _measured_file(args) -> Path | None:
    """The profile file of --profile (a name or a path); None when the shared data folder of
    a named profile is absent (the caller skips)."""
    from trackjax.papers.seed001 import MEASURED

    if args.profile is None:
        raise ValueError(f"--road measured needs --profile; allowed: {', '.join(MEASURED)} or "
                         "a profile file (station [m], elevation [m])")
    if args.profile in MEASURED:
        folder = _data_dir(args) / "road_profiles"
        path = folder / MEASURED[args.profile]
        return path if path.is_file() else None
    path = Path(args.profile)
    if not path.is_file():
        raise ValueError(f"--profile = {args.profile!r} is neither a known profile nor a file; "
                         f"allowed: {', '.join(MEASURED)} or the path of a profile file")
    return path


def _segments(path, n, dx, length, say):
    """``n`` detrended segments of ``length`` [m] of the profile in ``path`` at spacing dx,
    at evenly spaced starts; a profile shorter than a segment is tiled (seams included)."""
    import numpy as np

    from trackjax.road import load_profile

    _, z = load_profile(path, dx=dx)
    m = int(round(length / dx)) + 1
    z = np.asarray(z, dtype=float)
    period = z.size
    if z.size < m + 1:
        say(f"profile {Path(path).name} ({(z.size - 1) * dx:.4g} m) is shorter than the run "
            f"({length:.4g} m): tiled, with a step at every seam")
        z = np.tile(z, int(math.ceil((m + z.size) / z.size)) + 1)
    span = min(z.size - m, period)
    out = np.stack([z[s:s + m] for s in (np.arange(n) * span) // max(n, 1)])
    xs = np.arange(m) * dx
    for row in out:
        row -= np.polyval(np.polyfit(xs, row, 1), xs)
    return out


def _obstacle(args, length, position):
    """Obstacle profile (road.py E6 triangle or E5 sine from ``position``) [m]."""
    import numpy as np

    from trackjax.road import sinusoid_profile, triangular_obstacle_profile

    if args.obstacle == "triangle":
        z = triangular_obstacle_profile(length, args.dx, position, args.obstacle_base,
                                        args.obstacle_height, args.obstacle_smooth)
    else:
        z = sinusoid_profile(length, args.dx, args.wavelength, args.amplitude, position)
    return np.asarray(z, dtype=float)


def _profiles(args, wheelbase, say, sides=1):
    """(S, sides, M) road profiles on x = k dx for --road; S = 1 for an obstacle. None when a
    named measured profile's data folder is absent."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from trackjax.road import profile_spectral

    v = args.speed_kmh / 3.6
    length = v * args.duration + wheelbase + 5 * args.dx
    if args.road == "iso":
        base = jax.random.PRNGKey(args.seed)

        def one(i):
            k = jax.random.fold_in(base, i)
            return jnp.stack([profile_spectral(jax.random.fold_in(k, s) if sides > 1 else k,
                                               args.road_class, length, args.dx)
                              for s in range(sides)])

        return np.asarray(jax.vmap(one)(np.arange(args.seeds)))
    if args.road == "measured":
        path = _measured_file(args)
        if path is None:
            return None
        seg = _segments(path, args.seeds, args.dx, length, say)
        return np.repeat(seg[:, None, :], sides, axis=1)
    t_hit = args.settle + 0.5 if args.obstacle_at is None else args.obstacle_at
    if not 0 <= t_hit < args.duration:
        raise ValueError(f"--obstacle-at = {t_hit:g} s; allowed: [0, --duration = "
                         f"{args.duration:g}) s")
    z = _obstacle(args, length, wheelbase + v * t_hit)
    rows = [z if (sides == 1 or args.side in ("both", ("left", "right")[s])) else 0 * z
            for s in range(sides)]
    return np.stack(rows)[None]


def _road_text(args) -> str:
    if args.road == "iso":
        return f"ISO 8608 class {args.road_class}, {args.seeds} random seeds"
    if args.road == "measured":
        return f"measured profile {args.profile}, {args.seeds} segments"
    if args.obstacle == "triangle":
        shape = (f"triangular obstacle {args.obstacle_base * 1e3:g} x "
                 f"{args.obstacle_height * 1e3:g} mm")
    else:
        shape = f"sine, wavelength {args.wavelength:g} m, amplitude {args.amplitude * 1e3:g} mm"
    return shape + (f" under the {args.side} track" if hasattr(args, "side") else "")


def _road_dx(args):
    if args.dx is None:
        args.dx = {"obstacle": args.obstacle_dx}.get(args.road, args.iso_dx)
    if args.road == "obstacle" and args.seeds != 1:
        args.seeds = 1  # one deterministic run


# ----------------------------------------------------------------------------- runs
def _batched_metrics(fn, inputs):
    import jax
    import numpy as np

    res = jax.jit(jax.vmap(fn))(inputs)
    return {k: np.asarray(v) for k, v in res.items()}


def _seed_inputs(inputs):
    import jax

    return lambda i: jax.tree_util.tree_map(lambda a: a[i], inputs)


def _check_save(args, kind, n_steps) -> None:
    """Fail before the run on bad --save, --save-outputs, --save-every, --save-seeds."""
    from trackjax.histories import HISTORY_FORMATS, OUTPUT_UNITS, check_outputs, parse_outputs

    if args.save is None:
        return
    if Path(args.save).suffix.lower() not in HISTORY_FORMATS:
        raise ValueError(f"--save = {args.save!r}; allowed: a file name ending in "
                         f"{' or '.join(HISTORY_FORMATS)}")
    outs = parse_outputs(args.save_outputs)
    if outs is not None:
        check_outputs(outs, tuple(OUTPUT_UNITS[kind]), "--save-outputs")
    if n_steps % args.save_every:
        raise ValueError(f"--save-every = {args.save_every} does not divide the {n_steps} "
                         f"steps of the run; allowed: a divisor of {n_steps}")
    from trackjax.histories import parse_seeds

    seeds = parse_seeds(args.save_seeds, args.seeds, "--save-seeds")
    if Path(args.save).suffix.lower() == ".csv" and len(seeds) > 1:
        raise ValueError(f"--save-seeds = {args.save_seeds!r} names {len(seeds)} seeds but "
                         f"--save = {args.save!r} is CSV (one run); allowed: one seed, or a .nc "
                         "file")


def _n_steps(args):
    n = int(round(args.duration / args.dt))
    if n < 1:
        raise ValueError(f"--duration = {args.duration:g} s is shorter than --dt = "
                         f"{args.dt:g} s; allowed: --duration >= --dt")
    if not 0 <= args.settle < args.duration:
        raise ValueError(f"--settle = {args.settle:g} s; allowed: [0, --duration = "
                         f"{args.duration:g}) s")
    return n


def _finish(args, vehicle, kind, metrics, units, model, params, inputs_of, attrs, say,
            coords=None):
    """Print the metrics table, write the summary JSON, the histories and per-seed table."""
    import numpy as np

    from trackjax._io import write_json
    from trackjax.montecarlo import summarize

    metrics = {k: np.asarray(metrics[k]) for k in units}  # the table's order
    ok = np.all([np.isfinite(v) for v in metrics.values()], axis=0)
    if not ok.any():
        raise FloatingPointError("every seed diverged (non-finite metrics); allowed: a stable "
                                 "run - reduce --dt")
    if not ok.all():
        say(f"{int((~ok).sum())} of {ok.size} seeds diverged (non-finite metrics): left out "
            "of the summary")
    print(f"{'metric':<18}{'unit':>7}{'mean':>12}{'95% CI of mean':>26}{'min':>11}{'max':>11}")
    summary = {}
    for k, v in metrics.items():
        s = summarize(v[ok])
        summary[k] = s | {"unit": units[k]}
        ci = f"[{s['ci95'][0]:.4g}, {s['ci95'][1]:.4g}]" if s["ci95"] else "-"
        print(f"{k:<18}{units[k]:>7}{s['mean']:>12.4g}{ci:>26}{np.min(v[ok]):>11.4g}"
              f"{np.max(v[ok]):>11.4g}")
    out = Path(args.out)
    js = write_json(out / f"{vehicle.replace('-', '_')}_metrics.json",
                    {"vehicle": vehicle, "summary": summary,
                     "config": {k: v for k, v in attrs.items() if k != "provenance"},
                     "per_seed": {k: v.tolist() for k, v in metrics.items()},
                     "diverged_seeds": np.flatnonzero(~ok).tolist(),
                     "provenance": attrs["provenance"]})
    print(f"metrics written: {js}")
    if args.save is None:
        return
    from trackjax.histories import (
        metrics_path,
        parse_outputs,
        parse_seeds,
        simulate_histories,
        write_history,
        write_metrics_csv,
    )

    seeds = parse_seeds(args.save_seeds, ok.size, "--save-seeds")
    say(f"re-simulating seed(s) {', '.join(map(str, seeds))} with full outputs ...")
    hist = simulate_histories(kind, model, params, inputs_of, seeds, args.dt,
                              outputs=parse_outputs(args.save_outputs),
                              save_every=args.save_every, attrs=attrs, coords=coords,
                              field="--save-outputs")
    print(f"time histories written: {write_history(args.save, hist)}")
    print(f"per-seed metrics written: "
          f"{write_metrics_csv(metrics_path(args.save), metrics, units, attrs)}")


def _attrs(args, vehicle, **extra):
    from trackjax._io import provenance

    a = {"vehicle": vehicle, "preset": args.preset, "road": _road_text(args),
         "road_kind": args.road, "speed_kmh": args.speed_kmh, "duration_s": args.duration,
         "dt_s": args.dt, "settle_s": args.settle, "integrator": "RK4", "n_seeds": args.seeds,
         "seed": args.seed, "road_dx_m": args.dx, "save_every": args.save_every}
    if args.road == "iso":
        a["road_class"] = args.road_class
    if args.road == "measured":
        a["profile"] = args.profile
    prov = provenance(["trackjax", *args.argv])
    return a | extra | {"command": prov["command"], "provenance": prov}


_QC_UNITS = {"dlc": "-", "body_acc_rms": "m/s^2", "body_acc_wk_rms": "m/s^2",
             "absorbed_power": "W", "stroke_rms": "m", "tire_force_min": "N",
             "lift_off_fraction": "-"}


def _cmd_simulate_quarter_car(args) -> int:
    _enable_x64()
    import numpy as np

    from trackjax.metrics.vehicles import QUARTER_CAR_OUTPUTS, quarter_car_metrics
    from trackjax.montecarlo import MONTE_CARLO_METRICS, quarter_car_monte_carlo
    from trackjax.road import quarter_car_road, wheel_inputs
    from trackjax.simulate import simulate
    from trackjax.stepsize import check_step
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset
    from trackjax.vehicles.track import filter_profile

    _check_preset("quarter-car", args.preset)
    _road_dx(args)
    n = _n_steps(args)
    _check_save(args, "quarter_car", n)
    say = _progress(args)
    params = quarter_car_preset(args.preset, strut=args.strut)
    model = QuarterCar()
    speed = args.speed_kmh / 3.6
    l_c = float(params.tire_contact_length)
    print(f"trackjax quarter car: preset {args.preset}, strut {args.strut}, {_road_text(args)}, "
          f"{args.speed_kmh:g} km/h, {args.duration:g} s, dt = {args.dt * 1e3:g} ms (RK4)")
    attrs = _attrs(args, "quarter-car", strut=args.strut)
    if args.road == "iso":
        say(f"Monte Carlo: {args.seeds} seeds x {args.duration:g} s ...")
        res = quarter_car_monte_carlo(params, args.road_class, speed, args.seeds, seed=args.seed,
                                      duration=args.duration, dt=args.dt, settle=args.settle,
                                      road_method=args.road_method, road_dx=args.dx)
        import jax

        keys = jax.random.split(jax.random.PRNGKey(args.seed), args.seeds)  # the MC's keys

        def inputs_of(i):
            return quarter_car_road(keys[i], args.road_class, speed, args.duration, args.dt,
                                    dx=args.dx, contact_length=l_c, method=args.road_method,
                                    tire_damping=float(params.tire_damping))
        attrs["road_method"] = args.road_method
    else:
        prof = _profiles(args, 0.0, say)
        if prof is None:
            return _skip(args)
        z = np.stack([np.asarray(filter_profile(p[0], args.dx, l_c)) for p in prof])
        import jax

        inputs = jax.vmap(lambda zz: wheel_inputs(zz, args.dx, speed, args.dt, n))(z)
        inputs_of = _seed_inputs(inputs)
        check_step(model, params, inputs_of(0), args.dt)
        say(f"simulating {len(z)} run(s) ...")

        def one(u):
            o = simulate(model, params, u, args.dt, outputs=QUARTER_CAR_OUTPUTS,
                         check_dt=False).out
            m = quarter_car_metrics(params, o, args.dt, args.settle)
            return {k: m[k] for k in MONTE_CARLO_METRICS}

        res = _batched_metrics(one, inputs)
        attrs["contact_filter"] = f"box of the tyre contact length {l_c:g} m"
    _finish(args, "quarter-car", "quarter_car", res, _QC_UNITS, model, params, inputs_of,
            attrs, say)
    if args.road == "iso" and not args.no_figure:
        from trackjax.plots import quarter_car_figure

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        fig = quarter_car_figure(params, args.road_class, speed, args.duration, args.dt, res,
                                 out / "quarter_car.png", seed=args.seed)
        print(f"figure written: {fig}")
    return 0


def _skip(args) -> int:
    print(f"trackjax: measured profile {args.profile!r} not found under "
          f"{_data_dir(args) / 'road_profiles'} (the shared data folder; set --data or "
          "TRACKJAX_SHARED_DATA): skipped", file=sys.stderr)
    return 0


_TRACKED_UNITS = {"D_rms": "m", "D_rms_front": "m", "F_rms": "N", "F_ratio": "-",
                  "S_rms": "m", "S_abs_rms": "m", "W_rms": "m", "F_D": "N",
                  "hull_acc_rms": "m/s^2", "driver_wk_rms": "m/s^2", "driver_ap": "W",
                  "lift_fraction": "-", "peak_acc": "m/s^2"}


def _cmd_simulate_tracked(args) -> int:
    """Seed 001's in-plane tracked vehicle; metrics of trackjax.metrics.vehicles.tracked_metrics
    (worst road wheel per seed; seed 001 Table 1), outputs every 5 steps as in seed 001."""
    _start_jax()
    import jax
    import numpy as np

    from trackjax.metrics.vehicles import TRACKED_OUTPUTS, tracked_metrics
    from trackjax.simulate import simulate
    from trackjax.stepsize import check_step
    from trackjax.vehicles.inplane import InplaneModel, inplane_inputs, inplane_preset

    _check_preset("tracked", args.preset)
    _road_dx(args)
    n = _n_steps(args)
    _check_save(args, "inplane", n)
    say = _progress(args)
    params = inplane_preset(args.preset)
    model = InplaneModel()
    x = np.asarray(params.stations, dtype=float)
    speed = args.speed_kmh / 3.6
    print(f"trackjax tracked vehicle: preset {args.preset}, {_road_text(args)}, "
          f"{args.speed_kmh:g} km/h, {args.duration:g} s, dt = {args.dt * 1e3:g} ms (RK4)")
    prof = _profiles(args, float(x[0] - x[-1]), say)
    if prof is None:
        return _skip(args)
    inputs = jax.jit(jax.vmap(lambda z: inplane_inputs(params, z, args.dx, speed, args.dt, n)))(
        prof[:, 0])
    inputs_of = _seed_inputs(inputs)
    check_step(model, params, inputs_of(0), args.dt)
    k = 5 if n % 5 == 0 else 1
    load = model.prepare(params).static.wheel_load
    unit = getattr(params.suspension, "unit", None)
    say(f"simulating {prof.shape[0]} run(s) ...")

    def one(u):
        o = simulate(model, params, u, args.dt, outputs=TRACKED_OUTPUTS, save_every=k,
                     check_dt=False).out
        m = tracked_metrics(o, load, args.dt * k, args.settle, unit=unit)
        return {name: m[name] for name in _TRACKED_UNITS}

    res = _batched_metrics(one, inputs)
    coords = {"station": (("wheel",), x, "m", "road-wheel station from the CG, forward")}
    _finish(args, "tracked", "inplane", res, _TRACKED_UNITS, model, params, inputs_of,
            _attrs(args, "tracked", metrics_sample_step_s=args.dt * k), say, coords)
    return 0


_PLATFORM_UNITS = {"hull_acc_rms": "m/s^2", "hull_acc_peak": "m/s^2", "absorbed_power": "W",
                   "pitch_rate_rms": "deg/s", "pitch_rate_peak": "deg/s",
                   "roll_rate_rms": "deg/s", "roll_rate_peak": "deg/s",
                   "travel_dyn_peak": "m", "wheel_force_min": "N"}


def _platform_metrics(o, dt, settle):
    """Ride metrics of one platform run after ``settle`` s (samples every dt): hull
    vertical acceleration RMS and peak, absorbed power (metrics.comfort.absorbed_power,
    Lee-Pradko vertical), pitch and roll rate RMS and peak [deg/s], the largest wheel
    travel from its value at t = 0, the smallest pad force (0: a wheel off the track)."""
    import jax.numpy as jnp

    from trackjax.metrics.comfort import absorbed_power

    k0 = int(round(settle / dt))
    deg = 180.0 / math.pi
    acc = o["hull_acc"][k0:]
    pr, rr = o["pitch_rate"][k0:] * deg, o["roll_rate"][k0:] * deg

    def rms(x):
        return jnp.sqrt(jnp.mean(x**2))

    return {"hull_acc_rms": rms(acc), "hull_acc_peak": jnp.max(jnp.abs(acc)),
            "absorbed_power": absorbed_power(o["hull_acc"], dt, k0),
            "pitch_rate_rms": rms(pr), "pitch_rate_peak": jnp.max(jnp.abs(pr)),
            "roll_rate_rms": rms(rr), "roll_rate_peak": jnp.max(jnp.abs(rr)),
            "travel_dyn_peak": jnp.max(jnp.abs(o["travel"][k0:] - o["travel"][0])),
            "wheel_force_min": jnp.min(o["wheel_force"][k0:])}


def _cmd_simulate_platform(args) -> int:
    """Seed 002's 2S1 platform (bounce, pitch, roll, two tracks)."""
    _start_jax()
    import jax
    import numpy as np

    from trackjax.simulate import simulate
    from trackjax.stepsize import check_step
    from trackjax.vehicles.platform import (
        PlatformModel,
        platform_inputs,
        platform_preset,
        wheel_envelope,
    )

    data = _check_preset("platform", args.preset)
    if args.config not in data["config"]:
        raise ValueError(f"--config = {args.config!r}; allowed: {', '.join(data['config'])}")
    _road_dx(args)
    n = _n_steps(args)
    _check_save(args, "platform", n)
    say = _progress(args)
    params = platform_preset(args.config, name=args.preset)
    model = PlatformModel()
    x = np.asarray(params.stations, dtype=float)
    speed = args.speed_kmh / 3.6
    print(f"trackjax platform: preset {args.preset}, {args.config}, {_road_text(args)}, "
          f"{args.speed_kmh:g} km/h, {args.duration:g} s, dt = {args.dt * 1e3:g} ms (RK4)")
    prof = _profiles(args, float(x[0] - x[-1]), say, sides=2)
    if prof is None:
        return _skip(args)
    radius = float(data["arm"]["wheel_radius"])
    env = np.stack([[wheel_envelope(p, args.dx, radius) for p in seed] for seed in prof])
    inputs = jax.jit(jax.vmap(lambda z: platform_inputs(params, z[0], z[1], args.dx, speed,
                                                        args.dt, n)))(env)
    inputs_of = _seed_inputs(inputs)
    check_step(model, params, inputs_of(0), args.dt)
    k = 5 if n % 5 == 0 else 1
    say(f"simulating {prof.shape[0]} run(s) ...")

    def one(u):
        o = simulate(model, params, u, args.dt, save_every=k, check_dt=False,
                     outputs=("hull_acc", "pitch_rate", "roll_rate", "travel", "wheel_force")).out
        return _platform_metrics(o, args.dt * k, args.settle)

    res = _batched_metrics(one, inputs)
    coords = {"station": (("wheel",), x, "m", "road-wheel station from the CG, forward")}
    _finish(args, "platform", "platform", res, _PLATFORM_UNITS, model, params, inputs_of,
            _attrs(args, "platform", config=args.config, wheel_envelope_radius_m=radius,
                   metrics_sample_step_s=args.dt * k), say, coords)
    return 0


def _add_simulate(simsub) -> None:
    from trackjax.montecarlo import ROAD_METHODS
    from trackjax.papers.seed001 import MEASURED
    from trackjax.road import ISO8608_GQ0
    from trackjax.vehicles.platform import PLATFORM_CONFIGS
    from trackjax.vehicles.quarter_car import STRUT_KINDS

    common: dict[str, dict[str, Any]] = {  # vehicle: defaults
        "quarter-car": dict(preset="seed003_truck", road="iso", cls="C", speed=40.0, seeds=16,
                            duration=60.0, settle=5.0, iso_dx=0.05, obstacle_dx=0.005,
                            cmd=_cmd_simulate_quarter_car,
                            help="seed-003 quarter car (body, axle, HPS strut, tyre)",
                            ex="trackjax simulate quarter-car --road-class D --seeds 32 "
                               "--save qc.nc --save-seeds 0,3\n"
                               "  trackjax simulate quarter-car --road obstacle "
                               "--obstacle-height 0.05 --duration 10 --save qc.csv"),
        "tracked": dict(preset="han2017_vehicle", road="iso", cls="E", speed=30.0, seeds=8,
                        duration=8.0, settle=1.0, iso_dx=0.03, obstacle_dx=0.005,
                        cmd=_cmd_simulate_tracked,
                        help="seed-001 in-plane tracked vehicle (hull bounce + pitch, 6 road "
                             "wheels with HPS units, track tension)",
                        ex="trackjax simulate tracked --road-class E --speed-kmh 47 --seeds 8\n"
                           "  trackjax simulate tracked --road measured --profile sorel "
                           "--save tracked.nc --save-outputs gap,wheel_force_dyn"),
        "platform": dict(preset="seed002_2s1", road="obstacle", cls="C", speed=3.8, seeds=4,
                         duration=10.0, settle=0.5, iso_dx=0.01, obstacle_dx=0.002,
                         cmd=_cmd_simulate_platform,
                         help="seed-002 2S1 tracked platform (bounce, pitch, roll, two tracks)",
                         ex="trackjax simulate platform --config first_modernised "
                            "--save platform.nc\n"
                            "  trackjax simulate platform --road iso --road-class D "
                            "--speed-kmh 20 --seeds 4"),
    }
    for vehicle, d in common.items():
        p = _parser(simsub, vehicle, d["help"] + ": Monte Carlo over roads, metrics table",
                    d["ex"])
        p.add_argument("--preset", default=d["preset"],
                       help=f"parameter preset (name in trackjax/presets/ or a .toml path; "
                            f"default: {d['preset']})")
        if vehicle == "quarter-car":
            p.add_argument("--strut", default="model1", choices=STRUT_KINDS,
                           help="strut model: seed-003 Model 1 / 2 as written, or the "
                                "consistent strut")
        if vehicle == "platform":
            p.add_argument("--config", default="basic", choices=PLATFORM_CONFIGS,
                           help="seed-002 configuration (torsion bars; spring packs)")
        g = p.add_argument_group("road")
        g.add_argument("--road", default=d["road"], choices=("iso", "measured", "obstacle"),
                       help="ISO 8608 random roads, a measured profile, or one obstacle "
                            "(one run)")
        g.add_argument("--road-class", default=d["cls"], choices=sorted(ISO8608_GQ0),
                       help="ISO 8608 class for --road iso (A smooth .. H)")
        if vehicle == "quarter-car":
            g.add_argument("--road-method", default="filtered_noise", choices=ROAD_METHODS,
                           help="ISO road synthesis: seed-003 filtered noise or spectral")
        g.add_argument("--profile", default=None,
                       help=f"for --road measured: {', '.join(MEASURED)} ({_MEASURED_HELP}; "
                            "from the shared data folder) or a profile file (station [m], "
                            "elevation [m]); required with --road measured")
        g.add_argument("--data", default=None,
                       help="shared data folder (default: $TRACKJAX_SHARED_DATA or "
                            "../shared/data)")
        g.add_argument("--dx", type=number("--dx"), default=None,
                       help=f"road sample spacing [m] (default: {d['iso_dx']:g} m; "
                            f"{d['obstacle_dx']:g} m for --road obstacle)")
        g.add_argument("--obstacle", default="triangle", choices=("triangle", "sine"),
                       help="obstacle shape (road.py E6 triangle, E5 sine from the obstacle "
                            "position on)")
        g.add_argument("--obstacle-base", type=number("--obstacle-base"), default=0.142,
                       help="triangle base length [m]")
        g.add_argument("--obstacle-height", type=_nonneg("--obstacle-height"), default=0.071,
                       help="triangle height [m]")
        g.add_argument("--obstacle-smooth", type=_nonneg("--obstacle-smooth"), default=0.0,
                       help="triangle corner rounding width [m] (0: sharp)")
        g.add_argument("--wavelength", type=number("--wavelength"), default=2.0,
                       help="sine wavelength [m]")
        g.add_argument("--amplitude", type=_nonneg("--amplitude"), default=0.05,
                       help="sine amplitude (half peak-to-peak) [m]")
        g.add_argument("--obstacle-at", type=_nonneg("--obstacle-at"), default=None,
                       help="time at which the leading wheel reaches the obstacle [s] "
                            "(default: --settle + 0.5 s)")
        if vehicle == "platform":
            g.add_argument("--side", default="right", choices=("left", "right", "both"),
                           help="track(s) that meet the obstacle (seed 002: right)")
        r = p.add_argument_group("run")
        r.add_argument("--speed-kmh", type=number("--speed-kmh"), default=d["speed"],
                       help="forward speed [km/h]")
        r.add_argument("--seeds", type=_count("--seeds"), default=d["seeds"],
                       help="road seeds (random roads or profile segments) [-]; 1 for "
                            f"--road obstacle (default: {d['seeds']})")
        r.add_argument("--seed", type=_count("--seed", minimum=0), default=0,
                       help="base random seed of the road seeds [-]")
        r.add_argument("--duration", type=number("--duration"), default=d["duration"],
                       help="simulated time per run [s]")
        r.add_argument("--settle", type=_nonneg("--settle"), default=d["settle"],
                       help="start-up time left out of the metrics [s]")
        r.add_argument("--dt", type=number("--dt"), default=1e-3,
                       help="RK4 step [s] (checked against the model's stability limit)")
        o = p.add_argument_group("output")
        o.add_argument("--out", default="trackjax_out",
                       help="folder for the metrics JSON (and the quarter car's figure)")
        if vehicle == "quarter-car":
            o.add_argument("--no-figure", action="store_true",
                           help="do not draw quarter_car.png (--road iso)")
        o.add_argument("--save", default=None, metavar="FILE",
                       help="write time histories: FILE.nc (netCDF, any seeds) or FILE.csv "
                            "(one seed), plus FILE_metrics.csv (per-seed metrics, all seeds); "
                            "default: none")
        o.add_argument("--save-seeds", default="0",
                       help="seeds to save, comma-separated indices [-]")
        o.add_argument("--save-outputs", default=None,
                       help="outputs to save, comma-separated (default: all the model "
                            "returns; names in trackjax.histories.OUTPUT_UNITS)")
        o.add_argument("--save-every", type=_count("--save-every"), default=1,
                       help="keep every N-th step in the saved histories [-]")
        _add_quiet(o)
        p.set_defaults(func=d["cmd"], iso_dx=d["iso_dx"], obstacle_dx=d["obstacle_dx"])


# ----------------------------------------------------------------------------- reproduce
def _cmd_seed003(args) -> int:
    _enable_x64()
    from trackjax.papers import seed003
    from trackjax.reproduce import seed003 as report

    with _progress(args) as pr:
        res = seed003.run(n_seeds=args.seeds, duration=args.duration, dt=args.dt, progress=pr)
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
    with _progress(args) as pr:
        res = seed001.run(config=cfg, progress=pr)
    for path in report.write(res, Path(args.out)):
        print(f"written: {path}")
    return 0


def _cmd_seed000(args) -> int:
    _start_jax()
    from trackjax.papers import seed000
    from trackjax.reproduce import seed000 as report

    cfg = seed000.small_config() if args.small else seed000.Config(duration=args.duration)
    with _progress(args) as pr:
        res = seed000.run(config=cfg, progress=pr)
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _cmd_seed002(args) -> int:
    _start_jax()
    from trackjax.papers import seed002
    from trackjax.reproduce import seed002 as report

    cfg = seed002.small_config() if args.small else seed002.Config(dt=args.dt)
    with _progress(args) as pr:
        res = seed002.run(config=cfg, progress=pr,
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

    with _progress(args) as pr:
        res = hv.run(data_dir=args.data, files=args.files, progress=pr)
    if res is None:
        print(f"half-car data not found under {args.data or hv.default_data_dir()}: skipped")
        return 0
    print(f"written: {report.write(res, Path(args.out))}")
    return 0


def _out(p) -> None:
    p.add_argument("--out", default="docs", help="folder for the report and figures")
    _add_quiet(p)


def _add_reproduce(repsub) -> None:
    s3 = _parser(repsub, "seed003", "seed 003: DLC of Model 1 vs 2 over road class, speed, mass",
                 "trackjax reproduce seed003 --seeds 16 --duration 20 --out /tmp/docs")
    s3.add_argument("--seeds", type=_count("--seeds"), default=64, help="road seeds [-]")
    s3.add_argument("--duration", type=number("--duration"), default=60.0,
                    help="run length [s]")
    s3.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    _out(s3)
    s3.set_defaults(func=_cmd_seed003)

    s1 = _parser(repsub, "seed001", "seed 001: tracked-vehicle ride safety, sweeps of tube "
                 "diameter, charge and tensioner pressure (Figs. 8-14)",
                 "trackjax reproduce seed001 --small --out /tmp/docs")
    s1.add_argument("--seeds", type=_count("--seeds", minimum=2), default=32,
                    help="road seeds per point [-] (>= 2)")
    s1.add_argument("--duration", type=number("--duration"), default=8.0, help="run length [s]")
    s1.add_argument("--settle", type=_nonneg("--settle"), default=1.0,
                    help="start-up time left out [s]")
    s1.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    s1.add_argument("--data", default=None,
                    help="shared data folder (default: $TRACKJAX_SHARED_DATA or ../shared/data)")
    s1.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s1)
    s1.set_defaults(func=_cmd_seed001)

    s0 = _parser(repsub, "seed000", "seed 000: sinusoidal inputs, frequency response and ride "
                 "comfort of the seed-000 vehicle", "trackjax reproduce seed000 --small")
    s0.add_argument("--duration", type=number("--duration"), default=10.0,
                    help="run length [s]")
    s0.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s0)
    s0.set_defaults(func=_cmd_seed000)

    s2 = _parser(repsub, "seed002", "seed 002: 2S1 platform, torsion bars vs spiral-spring "
                 "packs over a one-sided obstacle, absorbed power / RCAP, claims table",
                 "trackjax reproduce seed002 --no-sensitivity --out /tmp/docs")
    s2.add_argument("--dt", type=number("--dt"), default=1e-3, help="RK4 step [s]")
    s2.add_argument("--no-sensitivity", action="store_true",
                    help="skip the runs with alternative spring-pack estimates")
    s2.add_argument("--small", action="store_true", help="tiny size (smoke test)")
    _out(s2)
    s2.set_defaults(func=_cmd_seed002)

    hc = _parser(repsub, "halfcar", "the in-plane model against the half-car drop rig "
                 "(measured data, skipped when absent)", "trackjax reproduce halfcar --out /tmp")
    hc.add_argument("--data", default=None, help="half_car_rig folder "
                    "(default: ../shared/data/half_car_rig)")
    hc.add_argument("--files", nargs="*", default=None,
                    help="file names in that folder (default: every .lvm)")
    _out(hc)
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


def _cmd_calibrate(args) -> int:
    _enable_x64()
    from trackjax.identify.loop import close_the_loop, make_rig

    _check_rig_preset(args.model, args.preset)
    rec = load_any(args.data, args.format, args.columns)
    fit_offset = True if args.fit_offset else (not rec.meta.get("displacement_zero_known", True))
    rig = make_rig(args.model, args.preset, fit_offset)
    win = None
    if args.smooth_hz:
        from trackjax.identify.rig import default_window

        win = default_window(1.0 / rec.dt, 3, args.smooth_hz)
    with _progress(args) as pr:
        res = close_the_loop(rec, rig=rig, n_starts=args.starts, max_effects=args.max_effects,
                             split_mode=args.split, smooth_window=win, progress=pr)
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
                     help="column map 'time=NAME:UNIT,displacement=NAME:UNIT,force=NAME:UNIT' "
                          "(default: none, the format is read from the header)")
    cal.add_argument("--format", default="auto", choices=("auto", "native", "dyno", "csv"),
                     help="record format (auto: from the header)")
    cal.add_argument("--model", default="strut", choices=("strut", "quarter-car"),
                     help="rig model fitted to the record")
    cal.add_argument("--preset", default="han2017_unit",
                     help="han2017_unit (seed-001 unit), gas_damper (generic), or a .toml path "
                          "with a [unit] table (default: han2017_unit)")
    cal.add_argument("--fit-offset", action="store_true",
                     help="fit the displacement zero (for data whose zero is unknown)")
    cal.add_argument("--report", default="report.json", help="report JSON path")
    cal.add_argument("--plots", default=None,
                     help="folder for the calibration figures (default: none)")
    cal.add_argument("--starts", type=_count("--starts"), default=3,
                     help="multi-start fits per model [-]")
    cal.add_argument("--max-effects", type=_count("--max-effects", minimum=0), default=3,
                     help="most candidate effects added [-]")
    cal.add_argument("--split", default="interleaved", choices=("interleaved", "tail"),
                     help="hold-out segments interleaved through the record, or its tail")
    cal.add_argument("--smooth-hz", type=number("--smooth-hz"), default=None,
                     help="Savitzky-Golay smoothing cutoff for v and a [Hz] (default: 50 Hz)")
    _add_quiet(cal)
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
    _add_quiet(ap)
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
    _start_jax()
    from optimize import report
    from optimize.study import run_study

    if args.tiny:
        st = reduce_study(st, "tiny")
    st["_file"] = args.study if args.study.endswith(".toml") else f"{args.study}"
    out = args.out or f"optimize_out/{st['name']}"
    t0 = time.time()
    with _progress(args) as pr:
        res = run_study(st, out, progress=pr, resume=not args.fresh)
    res["study"]["_file"] = st["_file"]
    md = report.write(res, out)
    print(f"\n== {st['name']}: {st.get('title', '')}  ({time.time() - t0:.0f} s)")
    if res["kind"] == "d_sweep":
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


def _add_bench(b) -> None:
    b.add_argument("name", nargs="?", default="quarter_car",
                   help="workload: quarter_car, tracked or all (default: quarter_car)")
    b.add_argument("--harness-help", action="store_true",
                   help="show the harness's own options (--quick, --sizes, --methods, ...)")
    b.set_defaults(func=_cmd_bench, harness_args=[])


# ----------------------------------------------------------------------------- parser
def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("trackjax")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="trackjax", formatter_class=HelpFormatter,
        description="trackjax: differentiable simulation of hydro-pneumatic suspensions of "
                    "tracked and wheeled vehicles.",
        epilog="examples:\n  trackjax simulate quarter-car --seeds 8 --duration 20\n"
               "  trackjax simulate tracked --save tracked.nc\n"
               "  trackjax optimize --list\n"
               "  trackjax <command> --help    (options of one command)")
    ap.add_argument("--version", action="version", version=f"trackjax {_version()}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = _parser(sub, "simulate", "simulate a vehicle on ISO, measured or obstacle roads",
                  "trackjax simulate quarter-car --road-class D --save qc.nc")
    _add_simulate(sim.add_subparsers(dest="vehicle", required=True, metavar="VEHICLE"))
    rep = _parser(sub, "reproduce", "reproduce a seed paper's study (report and figures)",
                  "trackjax reproduce seed002 --small --out /tmp/docs")
    _add_reproduce(rep.add_subparsers(dest="study", required=True, metavar="STUDY"))
    _add_calibrate(_parser(sub, "calibrate", "fit a strut model to measured data and close "
                           "the loop (residual, candidate effects, refit)",
                           "trackjax calibrate ../shared/data/damper_dyno/"
                           "t1_1_1_18_18_s5_n10_50psi.csv --preset gas_damper "
                           "--report cal.json --plots cal"))
    opt = sub.add_parser("optimize", help="run a design study of optimize/studies/ (the same "
                         "as python -m optimize)", formatter_class=HelpFormatter,
                         description="Run a design study of optimize/studies/ (the same as "
                                     "python -m optimize).", epilog=OPTIMIZE_EPILOG)
    add_optimize_arguments(opt)
    _add_bench(_parser(sub, "bench", "run the benchmark harness (benchmarks/harness.py, "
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
    ap = build_parser()
    args, extra = ap.parse_known_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command line, for provenance
    if extra:
        if args.command != "bench":
            ap.error(f"unrecognized arguments: {' '.join(extra)}")
        args.harness_args = list(extra)
    return run_guarded(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
