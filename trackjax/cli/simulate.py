"""``trackjax simulate quarter-car|tracked|platform``: road inputs (ISO 8608, measured,
obstacle), batched runs over seeds, the metrics table, and ``--save`` (time histories
and the per-seed metrics table through trackjax/histories.py)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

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

__all__ = ["add_simulate"]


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
    enable_x64()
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
    say = progress_of(args)
    if (args.strut == "calibrated") != (args.calibrated is not None):
        raise ValueError(f"--calibrated = {args.calibrated!r} with --strut {args.strut}; "
                         "allowed: --strut calibrated --calibrated FILE.toml (a calibration "
                         "written by trackjax.identify.export), e.g. with --preset "
                         "fsae_quarter_car")
    if args.strut == "calibrated":
        from trackjax.identify.export import calibrated_quarter_car

        params = calibrated_quarter_car(args.preset, args.calibrated)
    else:
        params = quarter_car_preset(args.preset, strut=args.strut)
    model = QuarterCar()
    speed = args.speed_kmh / 3.6
    l_c = float(params.tire_contact_length)
    print(f"trackjax quarter car: preset {args.preset}, strut {args.strut}, {_road_text(args)}, "
          f"{args.speed_kmh:g} km/h, {args.duration:g} s, dt = {args.dt * 1e3:g} ms (RK4)")
    attrs = _attrs(args, "quarter-car", strut=args.strut)
    if args.calibrated is not None:
        attrs["calibrated"] = str(args.calibrated)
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
    start_jax()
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
    say = progress_of(args)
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
    unit = getattr(params.suspension, "unit", None)
    say(f"simulating {prof.shape[0]} run(s) ...")

    def one(u):
        sol = simulate(model, params, u, args.dt, outputs=TRACKED_OUTPUTS, save_every=k,
                       check_dt=False)
        load = sol.prepared.static.wheel_load  # the run's own static solve
        m = tracked_metrics(sol.out, load, args.dt * k, args.settle, unit=unit)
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
    start_jax()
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
    say = progress_of(args)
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


def add_simulate(simsub) -> None:
    """The ``simulate`` subcommands (quarter-car, tracked, platform) on ``simsub``."""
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
        p = subparser(simsub, vehicle, d["help"] + ": Monte Carlo over roads, metrics table",
                    d["ex"])
        p.add_argument("--preset", default=d["preset"],
                       help=f"parameter preset (name in trackjax/presets/ or a .toml path; "
                            f"default: {d['preset']})")
        if vehicle == "quarter-car":
            p.add_argument("--strut", default="model1", choices=STRUT_KINDS,
                           help="strut model: seed-003 Model 1 / 2 as written, or the "
                                "consistent strut, or 'calibrated' (with --calibrated)")
            p.add_argument("--calibrated", default=None, metavar="FILE",
                           help="for --strut calibrated: a calibration TOML "
                                "(trackjax.identify.export; coil spring from --preset, e.g. "
                                "fsae_quarter_car)")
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
        g.add_argument("--obstacle-height", type=nonneg("--obstacle-height"), default=0.071,
                       help="triangle height [m]")
        g.add_argument("--obstacle-smooth", type=nonneg("--obstacle-smooth"), default=0.0,
                       help="triangle corner rounding width [m] (0: sharp)")
        g.add_argument("--wavelength", type=number("--wavelength"), default=2.0,
                       help="sine wavelength [m]")
        g.add_argument("--amplitude", type=nonneg("--amplitude"), default=0.05,
                       help="sine amplitude (half peak-to-peak) [m]")
        g.add_argument("--obstacle-at", type=nonneg("--obstacle-at"), default=None,
                       help="time at which the leading wheel reaches the obstacle [s] "
                            "(default: --settle + 0.5 s)")
        if vehicle == "platform":
            g.add_argument("--side", default="right", choices=("left", "right", "both"),
                           help="track(s) that meet the obstacle (seed 002: right)")
        r = p.add_argument_group("run")
        r.add_argument("--speed-kmh", type=number("--speed-kmh"), default=d["speed"],
                       help="forward speed [km/h]")
        r.add_argument("--seeds", type=count("--seeds"), default=d["seeds"],
                       help="road seeds (random roads or profile segments) [-]; 1 for "
                            f"--road obstacle (default: {d['seeds']})")
        r.add_argument("--seed", type=count("--seed", minimum=0), default=0,
                       help="base random seed of the road seeds [-]")
        r.add_argument("--duration", type=number("--duration"), default=d["duration"],
                       help="simulated time per run [s]")
        r.add_argument("--settle", type=nonneg("--settle"), default=d["settle"],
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
        o.add_argument("--save-every", type=count("--save-every"), default=1,
                       help="keep every N-th step in the saved histories [-]")
        add_quiet(o)
        p.set_defaults(func=d["cmd"], iso_dx=d["iso_dx"], obstacle_dx=d["obstacle_dx"])
