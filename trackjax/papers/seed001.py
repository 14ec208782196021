"""Reproduce seed 001 (Han et al. 2017) sections 4-5: ride safety of the tracked vehicle.

What is simulated. The in-plane tracked vehicle (trackjax/vehicles/inplane.py, preset
``han2017_vehicle``: hull bounce + pitch, 6 road-wheel stations with the seed-001 HPS unit
on the trailing arm, track tension and the jumping span at the sprocket) on ISO 8608
random roads, Monte Carlo over ``n_seeds`` road seeds per point (mean and 95 % CI of the
mean, Student t, trackjax.montecarlo.summarize). RK4 at dt = 1 ms (the paper's co-simulation
step), outputs every ``save_every`` steps, the first ``settle`` seconds discarded.

Sweeps (around Table 3's nominal d = 6 mm, p0 = 6.8 MPa, p_T = 6.2 MPa):
Figs. 8-10: tube diameter d at 20/30/40/47 km/h; Figs. 11-13: charge pressure p0 at
several speeds; Fig. 14: tensioner pressure p_T. All three parameters are traced leaves
(set with trackjax.replace by explicit path), so every point of every sweep is the same
compiled program: one
``jit(vmap)`` over a flat batch of (point, seed) instances, each with its own parameters
and road input, split over the CPU devices (one per core) when more than one is present.

Road. Seed 001 prints "G class road" (sec. 2.2 (3), eq. 8 = ISO
8608's PSD; the Chinese GB/T 7031 classes are ISO's A-H, same Gd(n0)). Class G is
Gd(n0) = 65536e-6 m^3, RMS elevation ~0.24 m over 0.011-16 cycles/m: a 28.5 t vehicle at
47 km/h on it spends most of the time with its wheels in the air. We run G as printed on a
reduced grid and class E (Gd(n0) = 4096e-6 m^3, "very poor") on the full grid. The
choice of E is by a rule fixed before the sweeps: the roughest ISO class on which the
NOMINAL vehicle (Table 3 values) at the top speed 47 km/h meets the paper's own track-wheel
gap criterion D_rms < 58/3 mm on every wheel (the paper treats its nominal settings as
safe and studies departures from them); the class scan D-G at 47 km/h, part of every run,
shows the rule's outcome. Profiles: spectral synthesis (road.profile_spectral, ISO 8608
annex, n from 1/L to Nyquist), dx = 3 cm, one profile per seed, the same profile for every
speed and design (common random numbers); because the phases come from the seed only, the
class G road of a seed is exactly 4x its class E road. The track's shoe-pitch filter
(0.15 m box) acts on every profile (inplane_inputs). Measured profiles
(../shared/data/road_profiles/) are run for the nominal design: segments at evenly spaced
starts, each detrended (the Belgian-block scan is 10 m long and tiled, seams included).

Metrics (seed 001 Table 1, per road wheel, the worst of the 6 wheels per seed):
D_rms = RMS track-wheel gap (track.py D) vs 58/3 mm; F_rms = RMS of wheel force minus the
level-ground static load vs 1/3 of that wheel's static load; S_rms = RMS of stroke minus
static vs 200/3 mm (and S_abs_rms = RMS of the stroke from full extension, the reading of
the paper's stroke sensor in its Fig. 6, static compression included: Table 1 does not say
which); W_rms = RMS jumping of the sprocket-side span vs 1/3 of the
track-sprocket engagement length, which seed 001 does not give: ENGAGE_LENGTH_M = 50 mm
(our choice: the tooth engagement depth of a tank sprocket is about 40-60 mm); F_D = std of
the track tension. Comfort at the driver station: ISO 2631-1 Wk RMS and absorbed power;
hull RMS acceleration at the CG; lift_fraction = share of time a wheel's gap exceeds 1 mm.
A seed is "diverged" when a metric is not finite or the hull peak acceleration exceeds
1000 m/s^2 (explicit RK4 at 1 ms is then outside its stability region: this happens on
class G, where wheels land on the bump stops at speed); diverged seeds are counted and
left out of the summary.

This module computes; ``trackjax reproduce seed001`` (trackjax/reproduce/seed001.py) writes
docs/seed001.md, the claims table (trackjax/papers/seed001_claims.py) and the figures.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import platform
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._struct import replace
from trackjax.batch import seed_mesh, shard_seeds, use_all_cores
from trackjax.metrics.vehicles import (
    DIVERGED_ACC,
    ENGAGE_LENGTH_M,
    TRACKED_OUTPUTS,
    tracked_metrics,
)
from trackjax.montecarlo import summarize
from trackjax.progress import tick
from trackjax.road import ISO8608_GQ0, RoadInput, load_profile, profile_spectral
from trackjax.simulate import simulate
from trackjax.stepsize import check_step
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles.inplane import InplaneModel, inplane_inputs, inplane_preset

NOMINAL = {"d_mm": 6.0, "p0_mpa": 6.8, "pt_mpa": 6.2}  # seed 001 Table 3
PRESET = "han2017_vehicle"
MEASURED = {"sorel": "sorel_iri_profile_1.txt", "belgian_block": "belgian_block_centreline.csv"}
OUTPUTS = TRACKED_OUTPUTS + ("road",)
SERIES = ("gap", "wheel_force_dyn", "stroke_dyn", "span_jump", "tension_dyn", "hull_acc",
          "road")
MODEL = InplaneModel()
METRICS = {  # name: (unit, scale for tables, table unit)
    "D_rms": ("m", 1e3, "mm"), "F_rms": ("N", 1e-3, "kN"), "F_ratio": ("-", 1.0, "-"),
    "S_rms": ("m", 1e3, "mm"), "S_abs_rms": ("m", 1e3, "mm"), "W_rms": ("m", 1e3, "mm"),
    "F_D": ("N", 1e-3, "kN"),
    "hull_acc_rms": ("m/s^2", 1.0, "m/s^2"), "driver_wk_rms": ("m/s^2", 1.0, "m/s^2"),
    "driver_ap": ("W", 1.0, "W"), "lift_fraction": ("-", 1.0, "-"),
    "D_rms_front": ("m", 1e3, "mm"),
}


@dataclasses.dataclass(frozen=True)
class Config:
    """Study size. Speeds [km/h], diameters [mm], pressures [MPa]; durations [s].

    full_class: the class run on every sweep; printed_class: the paper's class, run on the
    reduced grid (``printed_*`` speeds). batch: instances per compiled call (a multiple of
    the device count). measured: also run the measured profiles (skipped when absent).
    """

    n_seeds: int = 32
    duration: float = 8.0
    settle: float = 1.0
    dt: float = 1e-3
    save_every: int = 5
    dx: float = 0.03
    seed: int = 0
    batch: int = 64
    full_class: str = "E"
    printed_class: str = "G"
    speeds_kmh: tuple = (20.0, 30.0, 40.0, 47.0)
    diameters_mm: tuple = (4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0)
    p0_mpa: tuple = (1.0, 1.5, 2.0, 3.0, 4.5, 6.8, 10.0)
    p0_speeds_kmh: tuple = (20.0, 30.0, 47.0)
    pt_mpa: tuple = (1.0, 2.0, 4.0, 6.2, 8.0, 10.0)
    pt_speeds_kmh: tuple = (47.0,)
    printed_d_speeds_kmh: tuple = (20.0, 47.0)
    printed_p0_speeds_kmh: tuple = (47.0,)
    printed_pt_speeds_kmh: tuple = (47.0,)
    scan_classes: tuple = ("D", "E", "F", "G")
    scan_speed_kmh: float = 47.0
    measured: bool = True
    measured_speeds_kmh: tuple = (20.0, 47.0)
    data_dir: str | None = None

    def validate(self):
        for name in ("n_seeds", "batch", "save_every"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"{name} = {getattr(self, name)!r}; allowed: integer >= 1")
        if not 0 <= self.settle < self.duration:
            raise ValueError(f"settle = {self.settle} s; allowed: [0, duration = {self.duration})")
        n = int(round(self.duration / self.dt))
        if n % self.save_every:
            raise ValueError(f"save_every = {self.save_every} must divide N = {n} steps")
        for c in (self.full_class, self.printed_class, *self.scan_classes):
            if c not in ISO8608_GQ0:
                raise ValueError(f"road class {c!r}; allowed: {', '.join(ISO8608_GQ0)}")
        return self


def small_config(**kw) -> Config:
    """A tiny study (tests, notebook): 2 seeds, 1.5 s, 3 diameters, 3 pressures."""
    base = dict(n_seeds=2, duration=1.5, settle=0.5, batch=4, speeds_kmh=(20.0, 47.0),
                diameters_mm=(4.0, 6.0, 12.0), p0_mpa=(1.0, 2.0, 6.8), p0_speeds_kmh=(47.0,),
                pt_mpa=(2.0, 6.2), printed_d_speeds_kmh=(47.0,), scan_classes=("E", "G"),
                measured_speeds_kmh=(47.0,))
    return Config(**(base | kw)).validate()


class Point(NamedTuple):
    """One sweep point: road ("iso:E", "measured:sorel"), speed [km/h], d [mm], p0, p_T [MPa]."""

    road: str
    speed_kmh: float
    d_mm: float
    p0_mpa: float
    pt_mpa: float


def nominal_point(road, speed_kmh, **kw) -> Point:
    return Point(road, float(speed_kmh), *(float(kw.get(k, v)) for k, v in NOMINAL.items()))


def data_dir(cfg: Config) -> Path:
    if cfg.data_dir is not None:
        return Path(cfg.data_dir)
    env = os.environ.get("TRACKJAX_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


# ----------------------------------------------------------------------------- points
def study_points(cfg: Config) -> list[Point]:
    """The unique points of every sweep, class scan and measured road (ordered by road)."""
    pts = []

    def sweeps(road, d_speeds, p0_speeds, pt_speeds):
        for v in d_speeds:
            pts.extend(nominal_point(road, v, d_mm=d) for d in cfg.diameters_mm)
        for v in p0_speeds:
            pts.extend(nominal_point(road, v, p0_mpa=p) for p in cfg.p0_mpa)
        for v in pt_speeds:
            pts.extend(nominal_point(road, v, pt_mpa=p) for p in cfg.pt_mpa)

    sweeps(f"iso:{cfg.full_class}", cfg.speeds_kmh, cfg.p0_speeds_kmh, cfg.pt_speeds_kmh)
    sweeps(f"iso:{cfg.printed_class}", cfg.printed_d_speeds_kmh, cfg.printed_p0_speeds_kmh,
           cfg.printed_pt_speeds_kmh)
    pts.extend(nominal_point(f"iso:{c}", cfg.scan_speed_kmh) for c in cfg.scan_classes)
    if cfg.measured and data_dir(cfg).joinpath("road_profiles").is_dir():
        for name, fname in MEASURED.items():
            if (data_dir(cfg) / "road_profiles" / fname).is_file():
                pts.extend(nominal_point(f"measured:{name}", v) for v in cfg.measured_speeds_kmh)
    seen, out = set(), []
    for p in pts:
        if p not in seen:
            seen.add(p)
            out.append(p)
    return sorted(out, key=lambda p: (p.road, p.speed_kmh))


# ----------------------------------------------------------------------------- roads
def road_length(cfg: Config, params) -> float:
    """Profile length covering the fastest run with every wheel on the profile [m]."""
    x = np.asarray(params.stations, dtype=float)
    v_max = max(cfg.speeds_kmh + cfg.p0_speeds_kmh + cfg.pt_speeds_kmh + cfg.measured_speeds_kmh
                + (cfg.scan_speed_kmh,)) / 3.6
    return v_max * cfg.duration + float(x[0] - x[-1]) + 5 * cfg.dx


def road_profiles(road: str, cfg: Config, length: float) -> np.ndarray:
    """(n_seeds, M) profiles [m] on x = k dx for ``road`` ("iso:<class>" or "measured:<name>")."""
    kind, name = road.split(":")
    m = int(round(length / cfg.dx)) + 1
    if kind == "iso":
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(cfg.seed), i))(
            jnp.arange(cfg.n_seeds))
        z = jax.vmap(lambda k: profile_spectral(k, name, length, cfg.dx))(keys)
        return np.asarray(z)
    _, z = load_profile(data_dir(cfg) / "road_profiles" / MEASURED[name], dx=cfg.dx)
    z = np.asarray(z, dtype=float)
    if z.size < m + 1:  # short scan (Belgian block): tile it
        z = np.tile(z, int(math.ceil((m + z.size) / z.size)) + 1)
    span = z.size - m
    period = min(span, int(round(10.0 / cfg.dx))) if name == "belgian_block" else span
    starts = (np.arange(cfg.n_seeds) * period) // max(cfg.n_seeds, 1)
    out = np.stack([z[s:s + m] for s in starts])
    xs = np.arange(m) * cfg.dx
    for row in out:  # remove each segment's linear trend (grade and elevation)
        row -= np.polyval(np.polyfit(xs, row, 1), xs)
    return out


def road_inputs(params, profiles, cfg: Config, speed_kmh: float):
    """RoadInput (numpy) for every profile at ``speed_kmh``: (n_seeds, 2N+1, n_wheels)."""
    n = int(round(cfg.duration / cfg.dt))
    f = jax.jit(jax.vmap(lambda z: inplane_inputs(params, z, cfg.dx, speed_kmh / 3.6, cfg.dt, n)))
    u = f(jnp.asarray(profiles))
    return type(u)(np.asarray(u.q), np.asarray(u.qdot))


# ----------------------------------------------------------------------------- kernel
def _one(base, theta, u, settle, dt, save_every):
    """Metrics of one run (theta = (d [m], p0 [Pa], p_T [Pa])) and its saved series."""
    p = replace(base, {
        "suspension.unit.tube_diameter": theta[0],
        "suspension.unit.p0": theta[1],
        "track.tension_pressure": theta[2],
    })
    sol = simulate(MODEL, p, u, dt, outputs=OUTPUTS, save_every=save_every)
    o, load = sol.out, sol.prepared.static.wheel_load  # the run's own static solve
    metrics = tracked_metrics(o, load, dt * save_every, settle) | {"static_load": load}
    series = {k: o[k] for k in SERIES if k in o}
    series["tension_dyn"] = o["tension"] - o["tension"][0]
    series["road"] = o["road"][:, 0]
    return metrics, series


def check_designs(base, points, dt):
    """The boundary dt check (trackjax.stepsize.check_step) for every distinct design."""
    flat = jnp.zeros((3, base.n_wheels), dtype=jnp.result_type(float))
    for d, p0, pt in sorted({(pt.d_mm, pt.p0_mpa, pt.pt_mpa) for pt in points}):
        p = replace(base, {
            "suspension.unit.tube_diameter": d * 1e-3,
            "suspension.unit.p0": p0 * 1e6,
            "track.tension_pressure": pt * 1e6,
        })
        check_step(MODEL, p, RoadInput(q=flat, qdot=flat), dt)


@functools.partial(jax.jit, static_argnames=("settle", "dt", "save_every"))
def _kernel(base, theta, u, settle, dt, save_every):
    return jax.vmap(lambda th, uu: _one(base, th, uu, settle, dt, save_every))(theta, u)


def per_seed(m: dict) -> dict:
    """Per-seed scalar metrics (worst wheel) from the kernel's per-wheel arrays (numpy)."""
    out = {k: m[k] for k in ("D_rms", "D_rms_front", "F_rms", "F_ratio", "S_rms", "S_abs_rms",
                             "W_rms", "F_D", "hull_acc_rms", "driver_wk_rms", "driver_ap",
                             "lift_fraction")}
    ok = np.all([np.isfinite(v) for v in out.values()], axis=0) & (m["peak_acc"] < DIVERGED_ACC)
    return out | {"ok": ok}


def evaluate(points, cfg: Config, progress=None, keep_series=False, params=None):
    """Run every point of ``points`` over cfg.n_seeds roads.

    Returns a list (one per point) of dicts: ``seeds`` (per-seed metrics, numpy, worst
    wheel), ``per_wheel`` (means over the finite seeds of the per-wheel RMS values),
    ``static_load`` (N,) [N], ``n_ok``, and ``series`` (seed 0's saved outputs) if asked.
    """
    say = progress or (lambda m: None)
    base = params if params is not None else inplane_preset(PRESET)
    check_designs(base, points, cfg.dt)
    n_steps = int(round(cfg.duration / cfg.dt))
    length = road_length(cfg, base)
    s = cfg.n_seeds
    jobs = [(i, j) for i in range(len(points)) for j in range(s)]  # (point, seed)
    profiles: dict[str, np.ndarray] = {}
    inputs: dict[tuple[str, float], RoadInput] = {}
    # per point: metrics of each seed, seed 0's saved outputs
    raw: list[dict] = [{"metrics": [None] * s, "series": None} for _ in points]
    mesh = seed_mesh()
    t0 = time.time()
    for b0 in range(0, len(jobs), cfg.batch):
        chunk = jobs[b0:b0 + cfg.batch]
        pad = cfg.batch - len(chunk)
        chunk_full = chunk + [chunk[-1]] * pad
        needed = {(points[i].road, points[i].speed_kmh) for i, _ in chunk}
        for key in list(inputs):  # free the inputs no longer needed
            if key not in needed and all((points[i].road, points[i].speed_kmh) != key
                                         for i, _ in jobs[b0:]):
                del inputs[key]
        for road, v in needed:
            if (road, v) not in inputs:
                if road not in profiles:
                    profiles[road] = road_profiles(road, cfg, length)
                inputs[(road, v)] = road_inputs(base, profiles[road], cfg, v)
        theta = np.array([[points[i].d_mm * 1e-3, points[i].p0_mpa * 1e6, points[i].pt_mpa * 1e6]
                          for i, _ in chunk_full])
        q = np.stack([inputs[(points[i].road, points[i].speed_kmh)].q[j] for i, j in chunk_full])
        qd = np.stack([inputs[(points[i].road, points[i].speed_kmh)].qdot[j]
                       for i, j in chunk_full])
        u = type(next(iter(inputs.values())))(q, qd)
        (theta, u), _ = shard_seeds((theta, u), mesh)
        met, ser = _kernel(base, theta, u, cfg.settle, cfg.dt, cfg.save_every)
        met = {k: np.asarray(v) for k, v in met.items()}
        ser = {k: np.asarray(v) for k, v in ser.items()} if keep_series else None
        for row, (i, j) in enumerate(chunk):
            raw[i]["metrics"][j] = {k: v[row] for k, v in met.items()}
            if ser is not None and j == 0:
                raw[i]["series"] = {k: v[row] for k, v in ser.items()}
        tick(progress, min(b0 + cfg.batch, len(jobs)), len(jobs), "seed001 runs")
        say(f"  batch {b0 // cfg.batch + 1}/{math.ceil(len(jobs) / cfg.batch)} "
            f"({time.time() - t0:.0f} s, {n_steps} steps x {cfg.batch} runs)")
    out = []
    for i, pt in enumerate(points):
        m = {k: np.stack([r[k] for r in raw[i]["metrics"]]) for k in raw[i]["metrics"][0]}
        ps = per_seed(m)
        ok = ps.pop("ok")
        okm = ok if ok.any() else np.ones_like(ok)
        res = {"point": pt, "seeds": ps, "ok": ok, "n_ok": int(ok.sum()),
               "static_load": m["static_load"][okm].mean(axis=0),
               "per_wheel": {k: m[k][okm].mean(axis=0) for k in ("gap_rms", "force_rms",
                                                                  "stroke_rms", "lift")}}
        if keep_series:
            res["series"] = raw[i]["series"] | {"t": cfg.dt * cfg.save_every * np.arange(
                raw[i]["series"]["hull_acc"].shape[0])}
        out.append(res)
    return out


def summary(result: dict) -> dict:
    """mean / 95 % CI over the finite seeds of every per-seed metric of one point."""
    ok = result["ok"]
    out = {}
    for k, v in result["seeds"].items():
        if ok.sum() >= 2:
            out[k] = summarize(v[ok])
        else:
            out[k] = {"mean": float(np.nanmean(v[ok])) if ok.any() else math.nan,
                      "ci95": None, "n": int(ok.sum())}
    return out


# ----------------------------------------------------------------------------- study
def run(n_seeds=32, duration=8.0, dt=1e-3, config: Config | None = None, progress=print,
        all_cores=True):
    """The whole study (Figs. 8-14 sweeps, class scan, measured roads); JSON-ready dict.

    all_cores: ask JAX for one CPU device per core (only effective before the backend
    starts, e.g. from the CLI); False keeps the devices as they are.
    """
    cfg = config or Config(n_seeds=n_seeds, duration=duration, dt=dt)
    cfg.validate()
    n_dev = use_all_cores() if all_cores else len(jax.devices())
    if cfg.batch % n_dev:
        cfg = dataclasses.replace(cfg, batch=cfg.batch + n_dev - cfg.batch % n_dev)
    t0 = time.time()
    pts = study_points(cfg)
    progress(f"seed001: {len(pts)} points x {cfg.n_seeds} seeds, {cfg.duration:g} s at "
             f"dt = {cfg.dt * 1e3:g} ms, {n_dev} device(s)")
    results = evaluate(pts, cfg, progress, keep_series=True)
    base = inplane_preset(PRESET)
    k0 = int(round(cfg.settle / (cfg.dt * cfg.save_every)))
    load = np.asarray(MODEL.prepare(base).static.wheel_load)
    rows = []
    for r in results:
        rows.append({"point": r["point"]._asdict(), "n_ok": r["n_ok"],
                     "summary": summary(r), "seeds": {k: v.tolist() for k, v in
                                                        r["seeds"].items()},
                     "ok": r["ok"].tolist(),
                     "per_wheel": {k: v.tolist() for k, v in r["per_wheel"].items()},
                     "bands": {k: band_shares(r["series"][k][k0:, 0], cfg.dt * cfg.save_every)
                               for k in ("gap", "wheel_force_dyn")}})
    return {"config": dataclasses.asdict(cfg), "points": rows, "wall_s": time.time() - t0,
            "static_wheel_load_N": load.tolist(), "devices": n_dev,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, load average "
                       f"{', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end",
            "nominal": NOMINAL, "engage_length_m": ENGAGE_LENGTH_M,
            "static_vs_p0": static_vs_p0(base, cfg.p0_mpa)}


BANDS_HZ = (0.0, 3.0, 10.0, 30.0, math.inf)


def band_shares(x, h) -> list[float]:
    """Shares of the variance of x (sampled every h [s]) in the bands BANDS_HZ (periodogram)."""
    x = np.asarray(x, dtype=float)
    p = np.abs(np.fft.rfft(x - x.mean())) ** 2
    f = np.fft.rfftfreq(x.size, h)
    tot = max(float(p[1:].sum()), 1e-300)
    return [float(p[1:][(f[1:] >= a) & (f[1:] < b)].sum()) / tot
            for a, b in zip(BANDS_HZ[:-1], BANDS_HZ[1:], strict=True)]


def static_vs_p0(base, p0_mpa) -> list[dict]:
    """Static stroke [mm], gas pressure [MPa] and gas-spring wheel rate (seed 001 eq. 1,
    k = i^2 k_s + F_s di/df) [kN/m] per wheel at each charge pressure (level ground).
    The unit at rest (HPSUnit.rest_signals / rest_force): with the thermal gas that is
    isothermal at the wall temperature, so the rate is the quasi-static one."""
    @jax.jit
    def one(p0):
        p = replace(base, {"suspension.unit.p0": p0})
        st = MODEL.prepare(p).static
        sus = p.suspension
        return (st.stroke, sus.unit.rest_signals(st.stroke)["gas_pressure"],
                kin.equivalent_stiffness(sus.arm, sus.unit, st.travel))

    out = []
    for p0 in p0_mpa:
        s, pg, k = (np.asarray(v) for v in one(jnp.asarray(p0 * 1e6)))
        out.append({"p0_mpa": p0, "stroke_mm": (1e3 * s).tolist(),
                    "gas_pressure_mpa": (pg / 1e6).tolist(), "wheel_rate_kn_m": (k / 1e3).tolist()})
    return out


# ---------------------------------------------------- statistics of sweep curves
def half_width(lo, hi):
    """Half-widths of the intervals [lo, hi]; 0 where an interval is missing (NaN)."""
    h = 0.5 * (np.asarray(hi) - np.asarray(lo))
    return np.where(np.isfinite(h), h, 0.0)


def trend(mean, half) -> str:
    """"rising" / "falling": significant overall change (ends' CIs apart) and no
    significant step the other way (a step is significant when it exceeds the sum of the
    two CI half-widths); "mixed": significant steps both ways; else "flat"."""
    mean, half = np.asarray(mean, float), np.asarray(half, float)
    step = np.diff(mean)
    tol = half[1:] + half[:-1]
    up, down = np.any(step > tol), np.any(step < -tol)
    overall = mean[-1] - mean[0]
    sig = abs(overall) > half[0] + half[-1]
    if up and down:
        return "mixed"
    if sig and overall > 0 and not down:
        return "rising"
    if sig and overall < 0 and not up:
        return "falling"
    return "flat"


def _vertex(x, y, i):
    """Parabolic vertex through (x, y) at i-1, i, i+1 (x in log space), clipped to them."""
    if i <= 0 or i >= len(x) - 1:
        return float(x[i])
    lx = np.log(x[i - 1:i + 2])
    a, b, _ = np.polyfit(lx, y[i - 1:i + 2], 2)
    if a <= 0:
        return float(x[i])
    return float(np.exp(np.clip(-b / (2 * a), lx[0], lx[-1])))


def optimum(x, seeds, ok, n_boot=300, rng_seed=0):
    """Interior optimum of the seed-mean curve: (x_opt, 95 % bootstrap interval, interior,
    significant). Seeds are resampled jointly (common random numbers across x)."""
    good = ok.all(axis=0)
    s = seeds[:, good]
    m = s.mean(axis=1)
    i = int(np.argmin(m))
    x_opt = _vertex(x, m, i)
    rng = np.random.default_rng(rng_seed)
    boots = []
    for _ in range(n_boot):
        mb = s[:, rng.integers(0, s.shape[1], s.shape[1])].mean(axis=1)
        boots.append(_vertex(x, mb, int(np.argmin(mb))))
    lo, hi = np.percentile(boots, [2.5, 97.5])
    d_end = np.stack([s[0] - s[i], s[-1] - s[i]])  # paired differences to both ends
    se = d_end.std(axis=1, ddof=1) / math.sqrt(max(s.shape[1], 2))
    significant = bool(0 < i < len(x) - 1 and np.all(d_end.mean(axis=1) > 2.0 * se))
    return x_opt, (float(lo), float(hi)), bool(0 < i < len(x) - 1), significant
