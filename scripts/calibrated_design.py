"""Back into design: calibrations exported as presets drive the vehicles and a study.

    python scripts/calibrated_design.py [--data ../shared/data] [--draws 32] [--only a|b]
                                        [--quick]

Writes docs/figures/calibrated_design/ (fsae_damper.toml, seed001_unit.toml, results.json,
damper_band.png) and docs/calibrated_design.md. Two paths (trackjax issue 13, item 5):

(a) real data -> design. The gas damper of ../shared/data/damper_dyno (an Ohlins FSAE
    damper; record t1_1_1_18_18_s5_n10_150psi) is calibrated by the loop
    (trackjax.identify.loop.close_the_loop, GasDamperRig with the digressive valve, one
    effect at most, candidates restricted to those a force(s, v) strut carries:
    trackjax.identify.rig.DYNAMIC_EFFECTS are left out, since their parameters would be
    fitted jointly with a part the strut then drops), exported with its covariance
    (trackjax.identify.export), and becomes the strut of the FSAE quarter car
    (presets/fsae_quarter_car.toml: coil spring + the calibrated damper,
    trackjax.hydraulics.calibrated). Its ride metrics on ISO 8608 roads, with the
    calibration's parameter uncertainty propagated by sampling the covariance, and the
    study optimize/studies/qc_calibrated.toml (coil spring rate and damping scale) run
    on it (``python -m optimize qc_calibrated``).
    Skipped cleanly when ../shared/data is absent (the committed fsae_damper.toml stays).
(b) synthetic rig record -> seed-001 vehicle. The "true" unit is the seed-001 HPSUnit of
    the vehicle preset with its own dynamics (oil column, cavitation floor, thermal gas,
    seed-001 seal friction) and a changed charge, tube and friction (TRUTH), driven on a
    rig by the exact stroke x(t), v(t) of a multisine (the analytic form of
    trackjax.identify.effects.default_excitation, checked against it), integrated with
    scipy.integrate.solve_ivp (RK45, rtol 1e-9, steps <= 1/4 of the record's); the record
    carries displacement noise (white, 20 um) and coloured force noise (AR(1), rho =
    0.95, 100 N). It is fitted with a DIFFERENT model, HanUnitRig (quasi-static,
    polytropic, incompressible oil; the accumulator volume declared, v0 fixed), by the loop
    (two effects at most), exported, and the seed-001 vehicle (han2017_vehicle) runs with
    its units replaced by the calibrated values (trackjax.identify.export.unit_overrides),
    against the nominal units and the true ones, on class E at 30 and 47 km/h: the seed-001
    Table 1 safety criteria (trackjax.metrics.vehicles.tracked_metrics). The calibration's
    covariance is sampled (``--draws`` sets, one jit(vmap) over draws x road seeds, common
    random roads) and each metric's 2.5 / 97.5 % interval over the draws reported.

Covariance: ``FitResult.cov`` (the Gauss-Newton covariance with the correlated residual
counted as its AR(1) effective sample size, cov = corr sd sd n/n_eff), or the same built
from stderr and correlation where the fit result has no ``cov``; parameters the fit calls
unidentifiable are held at their fitted values when sampling (export.unidentified).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "docs" / "figures" / "calibrated_design"
DOC = REPO / "docs" / "calibrated_design.md"
DYNO_FILE = "t1_1_1_18_18_s5_n10_150psi.csv"
TRUTH = {"p0": 6.2e6, "tube_diameter": 5.5e-3, "f_piston": 400.0, "f_rod": 300.0}
"""The synthetic 'true' unit's departures from the seed-001 preset (charge lost 9 %, a
narrower tube, stiffer seals); everything else is the han2017_vehicle [unit] table."""
RIG = dict(seed=1, duration=12.0, fs=500.0, amplitude=0.03, f_lo=0.5, f_hi=8.0, n_freq=12,
           offset=0.06, ramp=1.0, v_max=0.25)
"""Rig excitation of path (b): multisine about the vehicle's static stroke (~0.06 m)."""
QC_CONDITIONS = (("B", 60.0), ("C", 40.0))
SAFETY = ("D_ratio", "F_ratio", "S_ratio", "W_ratio", "D_rms", "F_rms", "S_rms", "W_rms",
          "gas_frac_min", "driver_wk_rms")
QC_REPORT = ("dlc", "body_acc_wk_rms", "stroke_rms", "tire_force_min", "lift_off_fraction")


def say(msg):
    print(msg, flush=True)


def covariance_of(fit) -> tuple[np.ndarray, list[str]]:
    """(cov, names with infinite stderr, given zero variance and held when sampling)."""
    names = list(fit.param_names)
    cov = getattr(fit, "cov", None)
    sd = np.array([fit.stderr[n] for n in names], dtype=float)
    bad = [n for n, s in zip(names, sd, strict=True) if not math.isfinite(s)]
    if cov is None or not np.all(np.isfinite(cov)):
        infl = fit.n_train / fit.n_eff
        s = np.where(np.isfinite(sd), sd, 0.0)
        corr = np.where(np.isfinite(fit.correlation), fit.correlation, 0.0)
        cov = corr * np.outer(s, s) * infl
    return np.asarray(cov, float), bad


def interval(x) -> dict:
    x = np.asarray(x, float)
    lo, mid, hi = np.percentile(x, [2.5, 50.0, 97.5])
    return {"p2.5": float(lo), "median": float(mid), "p97.5": float(hi),
            "mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0}


def loop_meta(rec, res, extra=None) -> dict:
    from trackjax.identify.export import record_ranges

    rep = res.report
    meta = {"source": rec.source, "model": rep["model"], "effects_added": rep["effects_added"],
            "n_samples": rep["n_samples"], "outcome": rep["outcome"],
            "nrmse_holdout_before": rep["nrmse_holdout_before"],
            "nrmse_holdout_after": rep["nrmse_holdout_after"],
            "n_train": int(res.fit.n_train), "n_eff": float(res.fit.n_eff),
            "covariance": "Gauss-Newton, correlated residual counted as n_eff samples "
                          "(cov = corr sd sd n/n_eff)",
            **record_ranges(res.data)}
    return meta | (extra or {})


# ----------------------------------------------------------------------------- path (a)
def path_a(args) -> dict:
    from optimize.objectives import SimConfig, quarter_car_run
    from trackjax import RoadInput, quarter_car_road, replace, simulate, step_report
    from trackjax.identify import export as ex
    from trackjax.identify import rig as rigs
    from trackjax.identify.data import load_damper_dyno
    from trackjax.identify.effects import available_effects
    from trackjax.identify.loop import close_the_loop
    from trackjax.stepsize import check_step

    t0 = time.time()
    # relative to the working directory: no absolute path in the committed results
    path = Path(os.path.relpath(args.data)) / "damper_dyno" / DYNO_FILE
    if not path.is_file():
        say(f"path (a): {path} not found (the shared data folder): skipped")
        return {"skipped": f"{DYNO_FILE} not found under {args.data}"}
    rec = load_damper_dyno(path)
    fs = 1.0 / rec.dt
    rig = rigs.GasDamperRig(fit_offset=False, valve="digressive",
                            p0=rec.meta["gas_charge_abs_Pa"])
    cands = [e for e in available_effects(rig, rec) if e not in rigs.DYNAMIC_EFFECTS]
    say(f"path (a): calibrating {DYNO_FILE} ({rec.n} samples at {fs:.0f} Hz), candidates "
        f"{', '.join(cands)}")
    res = close_the_loop(rec, rig=rig, smooth_window=rigs.default_window(fs, 3, 10.0),
                         max_effects=1, n_starts=1, candidates=cands,
                         progress=lambda m: say("  " + m))
    cov, bad = covariance_of(res.fit)
    meta = loop_meta(rec, res, {
        "record": f"LucasDudley/damper_characterization @ 8974654 Test_Data/"
                  f"Phase1_temp_sensitivity/{DYNO_FILE} (../shared/data/damper_dyno)",
        "declared_charge_abs_Pa": float(rec.meta["gas_charge_abs_Pa"]),
        "unidentifiable": bad})
    file_a = ex.export_calibration(OUT / "fsae_damper.toml", res.rig, res.fit.theta,
                                   res.fit.param_names, cov, meta)
    cal = ex.load_calibration(file_a)
    hold = sorted(set(ex.unidentified(cal)) | set(bad))
    say(f"exported {file_a.relative_to(REPO)}: effects {list(cal.effects)}, hold-out NRMSE "
        f"{meta['nrmse_holdout_before']:.4f} -> {meta['nrmse_holdout_after']:.4f}; held when "
        f"sampling: {hold}")

    # damper curve and its band over the draws
    draws = ex.sample_parameters(cal, args.draws, seed=11, hold=hold)
    v = np.linspace(-0.3, 0.3, 61)
    x = np.full_like(v, cal.stroke_ref())
    f_nom = np.asarray(cal.rig.quasi_static_force(cal.theta, x, v))
    f_draw = np.stack([np.asarray(cal.rig.quasi_static_force(d, x, v)) for d in draws])
    curve = {"v_m_s": v.tolist(), "force_N": f_nom.tolist(),
             "p2.5": np.percentile(f_draw, 2.5, axis=0).tolist(),
             "p97.5": np.percentile(f_draw, 97.5, axis=0).tolist(),
             "record_velocity_range_m_s": meta["velocity_range_m_s"]}
    _band_figure(curve, OUT / "damper_band.png")

    # quarter car: nominal calibrated strut and the draws, common random roads
    from trackjax.identify.export import calibrated_quarter_car

    base = calibrated_quarter_car("fsae_quarter_car", cal)
    struts = [cal.strut(base.strut.spring_stiffness, theta=d) for d in draws]
    params = [base] + [replace(base, {"strut": s}) for s in struts]
    # dt: 0.4 ms, or the accuracy estimate of the stiffest draw (|lambda| dt <= 0.6 at the
    # static equilibrium, trackjax.stepsize), on a 10 us grid
    flat = jnp.zeros(3)
    reports = [step_report(_qc_model(), p, RoadInput(q=flat, qdot=flat)) for p in params]
    dt = math.floor(min([4e-4] + [r["dt_accurate"] for r in reports]) * 1e5) / 1e5
    sim = SimConfig(n_seeds=args.qc_seeds, duration=args.qc_duration, settle=1.0, dt=dt,
                    checkpoint=False)
    for p in params:
        check_step(_qc_model(), p, RoadInput(q=flat, qdot=flat), sim.dt)
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(b) for b in a]),
                                     *params)
    run = jax.jit(jax.vmap(lambda p, u: jax.vmap(lambda uu: quarter_car_run(p, uu, sim))(u),
                           in_axes=(0, None)))
    qc = {}
    for cls, kmh in QC_CONDITIONS:
        keys = jax.random.split(jax.random.PRNGKey(100), sim.n_seeds)
        u = jax.vmap(lambda k, cls=cls, kmh=kmh: quarter_car_road(
            k, cls, kmh / 3.6, sim.duration, sim.dt,
            contact_length=float(base.tire_contact_length),
            tire_damping=float(base.tire_damping)))(keys)
        m = run(stacked, u)  # (1 + draws, seeds)
        row = {}
        for name in QC_REPORT:
            arr = np.asarray(m[name], float)
            if not np.all(np.isfinite(arr)):
                raise FloatingPointError(f"quarter car: {name} not finite")
            per = arr.mean(axis=1)
            row[name] = {"calibrated": float(per[0]), "seed_std": float(arr[0].std(ddof=1)),
                         "draws": interval(per[1:])}
        # where the car runs the damper: stroke rates of the calibrated car against the
        # record's velocity range (beyond it the valve law is extrapolated)
        rate = np.asarray(jax.jit(jax.vmap(lambda uu: simulate(
            _qc_model(), base, uu, sim.dt, outputs=("stroke_rate", "stroke")).out))(u)[
                "stroke_rate"])[:, int(round(sim.settle / sim.dt)):]
        v_lo, v_hi = meta["velocity_range_m_s"]
        row["stroke_rate"] = {"p1_m_s": float(np.percentile(rate, 1)),
                              "p99_m_s": float(np.percentile(rate, 99)),
                              "outside_record_range": float(np.mean((rate < v_lo)
                                                                    | (rate > v_hi)))}
        qc[f"{cls}@{kmh:g}km/h"] = row
        say(f"  quarter car class {cls} {kmh:g} km/h: dlc {row['dlc']['calibrated']:.4f} "
            f"[{row['dlc']['draws']['p2.5']:.4f}, {row['dlc']['draws']['p97.5']:.4f}], "
            f"Wk {row['body_acc_wk_rms']['calibrated']:.3f} m/s^2 "
            f"[{row['body_acc_wk_rms']['draws']['p2.5']:.3f}, "
            f"{row['body_acc_wk_rms']['draws']['p97.5']:.3f}]")
    study = None if args.no_study else run_qc_study(args)
    return {"file": str(file_a.relative_to(REPO)), "effects": list(cal.effects),
            "dropped": cal.dropped, "theta": cal.theta, "stderr": cal.stderr,
            "names": list(cal.names), "held": hold, "meta": meta, "damper_curve": curve,
            "quarter_car": {"preset": "fsae_quarter_car",
                            "spring_stiffness": float(base.strut.spring_stiffness),
                            "dt": sim.dt, "n_seeds": sim.n_seeds, "duration": sim.duration,
                            "settle": sim.settle, "draws": args.draws,
                            "dt_stable_min": min(r["dt_stable"] for r in reports),
                            "lambda_max": max(r["lambda_max"] for r in reports),
                            "conditions": qc},
            "study": study, "wall_s": time.time() - t0}


def _qc_model():
    from trackjax import QuarterCar

    return QuarterCar()


def run_qc_study(args) -> dict:
    from optimize import report
    from optimize.study import load_study, reduce_study, run_study

    t0 = time.time()
    st = load_study("qc_calibrated")
    if args.quick:
        st = reduce_study(st, "tiny")
    out = OUT / "qc_calibrated"
    say(f"study qc_calibrated -> {out.relative_to(REPO)}")
    res = run_study(st, out, progress=lambda m: say("  " + m), resume=False)
    res["study"]["_file"] = "qc_calibrated"
    report.write(res, out)  # results.json, report.md and figures, as `python -m optimize`
    for ck in out.glob("checkpoint*"):  # a finished run needs no checkpoint
        ck.unlink()
    keep = {k: res[k] for k in ("baseline", "optimum", "comparison", "out_of_sample")
            if k in res}
    return {"results": str((out / "results.json").relative_to(REPO)),
            "variables": [v["name"] for v in st["variables"]], **keep,
            "wall_s": time.time() - t0}


def _band_figure(curve, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    v = np.asarray(curve["v_m_s"])
    ax.fill_between(v, curve["p2.5"], curve["p97.5"], alpha=0.3, label="2.5-97.5 % of draws")
    ax.plot(v, curve["force_N"], "k", label="calibrated")
    lo, hi = curve["record_velocity_range_m_s"]
    ax.axvspan(lo, hi, color="0.9", zorder=0, label="record's velocity range")
    ax.set_xlabel("stroke rate v [m/s] (compression +)")
    ax.set_ylabel("damper force F_d(x_ref, v) [N]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- path (b)
def multisine_exact(**kw):
    """(t, x_samples, x(t), v(t)): the analytic multisine of default_excitation(kind=
    "multisine", **kw): x = offset + K w(t) sum_j sin(2 pi f_j t + phi_j)/f_j, w the
    raised-cosine fade, K the scale default_excitation applied (least squares on its
    samples; the match is checked to 1e-12 m); v = dx/dt analytic."""
    from trackjax.identify.effects import default_excitation

    t, x_de = default_excitation("multisine", **kw)
    rng = np.random.default_rng(kw["seed"])
    f = np.geomspace(kw["f_lo"], kw["f_hi"], kw["n_freq"])
    ph = rng.uniform(0, 2 * np.pi, kw["n_freq"])
    T, ramp, off = t[-1], kw["ramp"], kw["offset"]

    def parts(tt):
        tt = np.asarray(tt, float)
        arg = 2 * np.pi * np.multiply.outer(tt, f) + ph
        raw, draw = np.sum(np.sin(arg) / f, -1), np.sum(2 * np.pi * np.cos(arg), -1)
        a, b = tt / ramp, (T - tt) / ramp
        s = np.clip(np.minimum(a, b), 0.0, 1.0)
        ds = np.where(s >= 1.0, 0.0, np.where(a <= b, 1.0 / ramp, -1.0 / ramp))
        w, dw = 0.5 * (1 - np.cos(np.pi * s)), 0.5 * np.pi * np.sin(np.pi * s) * ds
        return raw * w, draw * w + raw * dw

    g = parts(t)[0]
    K = float(np.sum((x_de - off) * g) / np.sum(g * g))
    err = float(np.max(np.abs(K * g + off - x_de)))
    if err > 1e-12:
        raise AssertionError(f"analytic multisine differs from default_excitation by {err} m")
    return t, x_de, (lambda tt: off + K * parts(tt)[0]), (lambda tt: K * parts(tt)[1]), err


def truth_record(unit, rng):
    """The synthetic rig record of path (b) (module doc) and what it is made of."""
    from scipy.integrate import solve_ivp

    from trackjax.hydraulics.strut import HPSState
    from trackjax.identify.data import StrutRecord

    t, _, xf, vf, err = multisine_exact(**RIG)

    @jax.jit
    def rhs_force(y, x, v):
        f, r, _ = unit.evaluate(HPSState(dvol=y[0], flow=y[1], temp=y[2]), x, v)
        return jnp.stack([r.dvol, r.flow, r.temp]), f

    s0 = unit.rest_state(jnp.asarray(xf(0.0)))
    y0 = np.array([float(s0.dvol), float(s0.flow), float(s0.temp)])
    dt = float(t[1] - t[0])
    sol = solve_ivp(lambda tk, y: np.asarray(rhs_force(jnp.asarray(y), xf(tk), vf(tk))[0]),
                    (0.0, float(t[-1])), y0, method="RK45", rtol=1e-9,
                    atol=[1e-15, 1e-12, 1e-9], max_step=dt / 4, dense_output=True)
    if sol.status != 0:
        raise RuntimeError(f"solve_ivp: {sol.message}")
    Y = sol.sol(t)
    force = np.asarray(jax.vmap(lambda y, x, v: rhs_force(y, x, v)[1])(
        jnp.asarray(Y.T), jnp.asarray(xf(t)), jnp.asarray(vf(t))))
    # noise: displacement white 20 um, force AR(1) rho 0.95 of std 100 N
    x_noise = 2e-5 * rng.standard_normal(t.size)
    e, c, rho = rng.standard_normal(t.size), np.zeros(t.size), 0.95
    c[0] = e[0]
    for k in range(1, t.size):
        c[k] = rho * c[k - 1] + math.sqrt(1 - rho**2) * e[k]
    rec = StrutRecord(t, xf(t) + x_noise, force + 100.0 * c, source="synthetic: HPSUnit "
                      "(oil column, cavitation, thermal gas, seed-001 friction), solve_ivp")
    info = {"excitation": RIG, "multisine_match_m": err, "solve_ivp_nfev": int(sol.nfev),
            "force_range_N": [float(force.min()), float(force.max())],
            "noise": {"displacement_std_m": 2e-5, "force_std_N": 100.0, "force_ar1_rho": rho}}
    return rec, info


def path_b(args) -> dict:
    from trackjax import replace
    from trackjax.hydraulics.strut import HPSUnit
    from trackjax.identify import export as ex
    from trackjax.identify.loop import close_the_loop
    from trackjax.identify.rig import HanUnitRig
    from trackjax.presets import load_preset, parameter_table

    t0 = time.time()
    nominal_tab = parameter_table(load_preset("han2017_vehicle")["unit"])
    truth = HPSUnit(**(nominal_tab | TRUTH))
    say("path (b): synthetic rig record of the true unit (solve_ivp) ...")
    rec, info = truth_record(truth, np.random.default_rng(7))
    say(f"  {rec.n} samples, force {info['force_range_N'][0] / 1e3:.1f} .. "
        f"{info['force_range_N'][1] / 1e3:.1f} kN, {info['solve_ivp_nfev']} RHS evaluations")
    rig = HanUnitRig(fit_offset=False)
    declared_v0 = float(nominal_tab["v0"])
    res = close_the_loop(rec, rig=rig, fixed={"v0": declared_v0}, max_effects=args.b_effects,
                         n_starts=1, progress=lambda m: say("  " + m))
    cov, bad = covariance_of(res.fit)
    meta = loop_meta(rec, res, {"truth": TRUTH, "declared_v0_m3": declared_v0,
                                "unidentifiable": bad, **{"rig_" + k: v for k, v in info.items()
                                                          if k != "excitation"}})
    file_b = ex.export_calibration(OUT / "seed001_unit.toml", res.rig, res.fit.theta,
                                   res.fit.param_names, cov, meta)
    cal = ex.load_calibration(file_b)
    hold = sorted(set(ex.unidentified(cal)) | set(bad))
    say(f"exported {file_b.relative_to(REPO)}: effects {list(cal.effects)}, hold-out NRMSE "
        f"{meta['nrmse_holdout_before']:.4f} -> {meta['nrmse_holdout_after']:.4f}")

    base = _vehicle()
    unit = base.suspension.unit
    over, carried, not_carried = ex.unit_overrides(cal, unit)
    draws = ex.sample_parameters(cal, args.draws, seed=21, hold=hold)
    over_d, *_ = ex.unit_overrides(cal, unit, theta=ex.stack_parameters(draws))
    truth_over = {f"suspension.unit.{k}": v for k, v in TRUTH.items()}
    keys = sorted(set(over) | set(truth_over))
    pre = "suspension.unit."
    nominal = {k: float(getattr(unit, k[len(pre):])) for k in keys}
    designs = {"nominal": nominal, "truth": nominal | truth_over, "calibrated": nominal | over}
    for i in range(args.draws):
        d = nominal | {k: float(np.asarray(v)[i]) for k, v in over_d.items()}
        replace(base, d)  # validates each drawn unit on its concrete values
        designs[f"draw{i}"] = d
    say(f"  vehicle: {len(designs)} unit designs x {args.b_seeds} seeds x speeds "
        f"{args.b_speeds}; unit fields {', '.join(k[len(pre):] for k in keys)}")
    veh = {}
    for kmh in args.b_speeds:
        m = _vehicle_metrics(base, designs, keys, kmh, args)
        row = {}
        for name in SAFETY:
            per = {lab: float(np.mean(v)) for lab, v in m[name].items()}
            draws_v = [per[f"draw{i}"] for i in range(args.draws)]
            row[name] = {"nominal": per["nominal"], "truth": per["truth"],
                         "calibrated": per["calibrated"], "draws": interval(draws_v),
                         "seed_std_calibrated": float(np.std(m[name]["calibrated"], ddof=1))}
        veh[f"E@{kmh:g}km/h"] = row
        say(f"  class E {kmh:g} km/h: F_ratio nominal {row['F_ratio']['nominal']:.3f}, truth "
            f"{row['F_ratio']['truth']:.3f}, calibrated {row['F_ratio']['calibrated']:.3f} "
            f"[{row['F_ratio']['draws']['p2.5']:.3f}, {row['F_ratio']['draws']['p97.5']:.3f}]")
    unit_rows = {k[len(pre):]: {"nominal": nominal[k], "truth": designs["truth"][k],
                                "calibrated": designs["calibrated"][k],
                                "draws": interval(np.asarray(over_d[k]) if k in over_d else
                                                  [nominal[k]] * 2)} for k in keys}
    return {"file": str(file_b.relative_to(REPO)), "effects": list(cal.effects),
            "dropped": cal.dropped, "theta": cal.theta, "stderr": cal.stderr,
            "names": list(cal.names), "held": hold, "meta": meta, "record": info,
            "unit": unit_rows, "carried": carried, "not_carried": not_carried,
            "vehicle": {"preset": "han2017_vehicle", "road_class": "E",
                        "n_seeds": args.b_seeds, "duration": args.b_duration, "settle": 1.0,
                        "dt": 1e-3, "save_every": 5, "draws": args.draws, "metrics": veh},
            "wall_s": time.time() - t0}


def _vehicle():
    from trackjax import inplane_preset

    return inplane_preset("han2017_vehicle")


def _vehicle_metrics(base, designs, keys, kmh, args) -> dict:
    """{metric: {design: (seeds,) values}} of the seed-001 vehicle on class E at kmh."""
    from trackjax import replace, simulate
    from trackjax.metrics.vehicles import TRACKED_OUTPUTS, tracked_metrics
    from trackjax.papers import seed001

    cfg = seed001.Config(n_seeds=args.b_seeds, duration=args.b_duration, settle=1.0,
                         speeds_kmh=(kmh,), p0_speeds_kmh=(), pt_speeds_kmh=(),
                         measured_speeds_kmh=(), scan_speed_kmh=kmh).validate()
    z = seed001.road_profiles("iso:E", cfg, seed001.road_length(cfg, base))
    u = seed001.road_inputs(base, z, cfg, kmh)
    labels = list(designs)
    vals = {k: jnp.asarray(np.repeat([designs[lab][k] for lab in labels], cfg.n_seeds))
            for k in keys}
    uu = jax.tree_util.tree_map(lambda a: jnp.asarray(np.tile(a, (len(labels),) + (1,) * (
        a.ndim - 1))), u)

    def one(val, ui):
        p = replace(base, val)
        sol = simulate(seed001.MODEL, p, ui, cfg.dt, outputs=TRACKED_OUTPUTS,
                       save_every=cfg.save_every)
        return tracked_metrics(sol.out, sol.prepared.static.wheel_load,
                               cfg.dt * cfg.save_every, cfg.settle, unit=p.suspension.unit)

    m = jax.jit(jax.vmap(one))(vals, uu)
    out = {}
    for name in SAFETY:
        arr = np.asarray(m[name], float).reshape(len(labels), cfg.n_seeds)
        if not np.all(np.isfinite(arr)) or np.max(np.asarray(m["peak_acc"])) > 1e3:
            raise FloatingPointError(f"vehicle at {kmh} km/h: {name} not finite or diverged")
        out[name] = {lab: arr[i] for i, lab in enumerate(labels)}
    return out


# ----------------------------------------------------------------------------- report
def write_doc(res: dict) -> Path:
    from trackjax import write_text

    a, b = res.get("a", {}), res.get("b", {})
    L = ["# Back into design: calibrations as presets", "",
         "Generated by `python scripts/calibrated_design.py` (numbers from "
         "`docs/figures/calibrated_design/results.json`; method in the script's docstring and "
         "in `trackjax/identify/export.py`).", ""]
    L += DOC_INTRO
    if a and "skipped" not in a:
        m = a["meta"]
        L += ["## (a) Real data -> design: the FSAE damper in a quarter car", "",
              f"Calibration: `{a['file']}` from {m['record']}; GasDamperRig (digressive "
              f"valve), effects {a['effects'] or 'none'} (dropped in the strut: "
              f"{list(a['dropped']) or 'none'}); hold-out NRMSE "
              f"{m['nrmse_holdout_before']:.4f} -> {m['nrmse_holdout_after']:.4f}; "
              f"n_eff = {m['n_eff']:.1f} of {m['n_train']} train samples. Held at the "
              f"fitted value when sampling (unidentified): {a['held'] or 'none'}.", "",
              "| parameter | value | 1 sd |", "|---|---|---|"]
        for n in a["names"]:
            L.append(f"| {n} | {a['theta'][n]:.4g} | {a['stderr'][n]:.3g} |")
        q = a["quarter_car"]
        L += ["", f"Quarter car `fsae_quarter_car` (60 kg corner, coil spring "
              f"{q['spring_stiffness'] / 1e3:.1f} kN/m, damper at the wheel), {q['n_seeds']} "
              f"road seeds x {q['duration']:g} s (first {q['settle']:g} s dropped), dt = "
              f"{q['dt'] * 1e3:g} ms; the calibrated damper and {q['draws']} draws of its "
              "parameters on the same roads (interval: 2.5 / 97.5 % of the draws' seed "
              "means; seed sd: the spread over road seeds of the calibrated car).", "",
              "| road | metric | calibrated | 2.5 % | 97.5 % | seed sd |",
              "|---|---|---|---|---|---|"]
        rates = []
        for cond, row in q["conditions"].items():
            for name, r in row.items():
                if name == "stroke_rate":
                    rates.append(f"{cond}: 1-99 % {r['p1_m_s']:.3f} .. {r['p99_m_s']:.3f} m/s, "
                                 f"{100 * r['outside_record_range']:.1f} % of the time outside")
                    continue
                L.append(f"| {cond} | {name} | {r['calibrated']:.4g} | {r['draws']['p2.5']:.4g}"
                         f" | {r['draws']['p97.5']:.4g} | {r['seed_std']:.3g} |")
        lo, hi = m["velocity_range_m_s"]
        L += ["", f"Stroke rates of the calibrated car against the record's range "
              f"{lo:.3f} .. {hi:.3f} m/s (outside it the valve law is extrapolated): "
              + "; ".join(rates) + "."]
        L += ["", "![damper band](figures/calibrated_design/damper_band.png)", ""]
        st = a.get("study")
        if st and "optimum" in st:
            bo, op = st["baseline"], st["optimum"]
            L += [f"Study `optimize/studies/qc_calibrated.toml` (`python -m optimize "
                  f"qc_calibrated`; results and report: `{Path(st['results']).parent}`): "
                  f"J = {bo['J']:.4f} at the baseline (k = 21.3 kN/m, lambda = 1) -> "
                  f"{op['J']:.4f} at ({', '.join(st.get('variables', []))}) = "
                  f"{_fmt_x(op['x'])} [SI] ({st['wall_s']:.0f} s)."]
            oos = st.get("out_of_sample", {}).get("designs", {})
            if oos:
                L += ["On fresh road seeds: " + "; ".join(
                    f"{k} J {v['J_in']:.4f} -> {v['J_out']:.4f}" if v["valid"] else
                    f"{k} invalid" for k, v in oos.items()) + "."]
            L.append("")
    elif a:
        L += ["## (a) Real data -> design", "", f"Skipped: {a['skipped']}.", ""]
    if b:
        m = b["meta"]
        L += ["## (b) Synthetic rig record -> the seed-001 vehicle", "",
              "True unit: the han2017_vehicle unit with "
              + ", ".join(f"{k} = {v:g}" for k, v in b["meta"]["truth"].items())
              + " [SI] (oil column, cavitation, thermal gas, seed-001 friction); record: "
              "multisine "
              f"{RIG['f_lo']}-{RIG['f_hi']} Hz, +-{RIG['amplitude'] * 1e3:g} mm about "
              f"{RIG['offset'] * 1e3:g} mm, {RIG['fs']:g} Hz, {RIG['duration']:g} s, solve_ivp; "
              f"fit HanUnitRig (v0 declared), effects {b['effects']}, hold-out NRMSE "
              f"{m['nrmse_holdout_before']:.4f} -> {m['nrmse_holdout_after']:.4f}.", "",
              "| parameter | value | 1 sd |", "|---|---|---|"]
        for n in b["names"]:
            L.append(f"| {n} | {b['theta'][n]:.4g} | {b['stderr'][n]:.3g} |")
        L += ["", "Unit fields on the vehicle (unit_overrides):", "",
              "| field | nominal | truth | calibrated | 2.5 % | 97.5 % |",
              "|---|---|---|---|---|---|"]
        for k, r in b["unit"].items():
            L.append(f"| {k} | {r['nominal']:.4g} | {r['truth']:.4g} | {r['calibrated']:.4g} | "
                     f"{r['draws']['p2.5']:.4g} | {r['draws']['p97.5']:.4g} |")
        L += ["", "Not carried: " + "; ".join(f"{k}: {v}" for k, v in b["not_carried"].items())
              + ".", ""]
        v = b["vehicle"]
        L += [f"Seed-001 vehicle, class E, {v['n_seeds']} seeds x {v['duration']:g} s, "
              f"{v['draws']} draws (interval 2.5 / 97.5 % of the draws' seed means; common "
              "roads). Ratios are Table 1's criteria (pass: < 1).", "",
              "| speed | metric | nominal | truth | calibrated | 2.5 % | 97.5 % |",
              "|---|---|---|---|---|---|---|"]
        for cond, row in v["metrics"].items():
            for name, r in row.items():
                L.append(f"| {cond} | {name} | {r['nominal']:.4g} | {r['truth']:.4g} | "
                         f"{r['calibrated']:.4g} | {r['draws']['p2.5']:.4g} | "
                         f"{r['draws']['p97.5']:.4g} |")
        L += ["", *_b_summary(b), ""]
    return write_text(DOC, "\n".join(L) + "\n")


def _b_summary(b) -> list[str]:
    """Sentences computed from path (b)'s table: how far the calibration moves each safety
    ratio from nominal towards the truth, whether the interval covers the truth, and the
    verdicts (ratio < 1) that change."""
    out = []
    for cond, row in b["vehicle"]["metrics"].items():
        cover, moved, flips = [], [], []
        for name in ("D_ratio", "F_ratio", "S_ratio", "W_ratio"):
            r = row[name]
            d_true, d_cal = r["truth"] - r["nominal"], r["calibrated"] - r["nominal"]
            moved.append(f"{name} {100 * d_cal / d_true:.0f} %" if d_true else f"{name} -")
            if r["draws"]["p2.5"] <= r["truth"] <= r["draws"]["p97.5"]:
                cover.append(name)
            verdict = [v < 1.0 for v in (r["nominal"], r["truth"], r["calibrated"])]
            if len(set(verdict)) > 1:
                flips.append(f"{name} (nominal {r['nominal']:.3f}, truth {r['truth']:.3f}, "
                             f"calibrated {r['calibrated']:.3f})")
        out.append(f"{cond}: the calibrated units move the ratios by this share of the "
                   f"nominal-to-truth change: {', '.join(moved)}; the draws' interval covers "
                   f"the truth for {', '.join(cover) or 'none of them'}"
                   + (f"; pass/fail changes: {'; '.join(flips)}." if flips else "."))
    out.append("The interval is the calibration's parameter uncertainty only; the rest of the "
               "gap to the truth is model error: what the rig model (HanUnitRig) cannot "
               "represent or the vehicle's unit does not take from it (the list above).")
    return out


def _fmt_x(x):
    return "(" + ", ".join(f"{float(v):.4g}" for v in x) + ")"


DOC_INTRO = [
    "A calibration (a fitted strut rig, its parameters and the covariance of the fitted ones) "
    "is written by `trackjax.identify.export.export_calibration(path, rig, theta, names, cov, "
    "meta)` as a TOML file and read back by `load_calibration(path)`. The quarter car takes "
    "it as a strut: `quarter_car_preset(name, strut=\"calibrated\", calibrated=cal)` (or "
    "`calibrated_quarter_car(name, path)`), `trackjax simulate quarter-car --preset "
    "fsae_quarter_car --strut calibrated --calibrated FILE`, and a study's `[base] calibrated "
    "= \"FILE\"`. The strut (`trackjax.hydraulics.calibrated.CalibratedDamperStrut`) is a "
    "coil spring in parallel with the rig's quasi-static force law "
    "(`rig.quasi_static_force(theta, x, v)`: gas + valve or tube law + steady friction + end "
    "stop + discovered term), written about the static position (the spring perch carries "
    "the load), with the damper's stroke zero placed at the record's mean stroke and a "
    "scale `damping_scale` on its velocity-dependent part; the sensor delay and the dynamic "
    "effects (compliance, heat transfer, fluid inertia, presliding friction) are dropped and "
    "listed in the file. A calibrated seed-001 unit goes onto the vehicle's HPSUnit fields "
    "(`unit_overrides(cal, unit)`: charge, tube, friction, oil stiffness, each mapping "
    "stated in its docstring, and what is not carried). Uncertainty: `sample_parameters(cal, "
    "n, seed, hold)` draws parameter sets from the covariance in the fit's unconstrained "
    "variables (log-normal for positive parameters, inside the bounds for bounded ones; "
    "parameters the data do not identify are held, the others drawn given them), and every "
    "draw is simulated on the same roads, so the intervals below are the calibration's "
    "uncertainty alone (the road-seed scatter is shown beside it).", "",
    "Limits: the covariance is the linearised (Gauss-Newton) one with the correlated "
    "residual counted as its AR(1) effective sample size; model error (path (b): the rig "
    "model is not the true unit) is not in it, so the interval need not cover the truth. "
    "The dyno's stroke zero and the FSAE damper's motion ratio are not known (mounted at "
    "the record's mean stroke, ratio 1); outside the record's velocity range the valve law "
    "is extrapolated.", ""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--draws", type=int, default=32)
    ap.add_argument("--only", choices=("a", "b"), default=None)
    ap.add_argument("--quick", action="store_true", help="smoke-test sizes")
    ap.add_argument("--no-study", action="store_true", help="path (a) without the study")
    ap.add_argument("--doc-only", action="store_true",
                    help="rewrite docs/calibrated_design.md from results.json")
    args = ap.parse_args(argv)
    if args.doc_only:
        from trackjax import read_json

        say(f"written: {write_doc(read_json(OUT / 'results.json'))}")
        return 0
    args.qc_seeds, args.qc_duration = (2, 3.0) if args.quick else (8, 10.0)
    args.b_seeds, args.b_duration = (2, 2.0) if args.quick else (4, 4.0)
    args.b_speeds = (30.0,) if args.quick else (30.0, 47.0)
    args.b_effects = 1 if args.quick else 2
    from trackjax import read_json, write_json

    t0 = time.time()
    old = read_json(OUT / "results.json") if (OUT / "results.json").is_file() else {}
    res = {"a": old.get("a"), "b": old.get("b")}
    if args.only in (None, "a"):
        res["a"] = path_a(args)
    if args.only in (None, "b"):
        res["b"] = path_b(args)
    res = {k: v for k, v in res.items() if v is not None}
    res["quick"] = bool(args.quick)
    res["wall_s"] = time.time() - t0
    say(f"written: {write_json(OUT / 'results.json', res, digits=6)}")
    say(f"written: {write_doc(res)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
