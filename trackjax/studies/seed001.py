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
(inplane_replace), so every point of every sweep is the same compiled program: one
``jit(vmap)`` over a flat batch of (point, seed) instances, each with its own parameters
and road input, split over the CPU devices (one per core) when more than one is present.

Road (item 1 of the issue). Seed 001 prints "G class road" (sec. 2.2 (3), eq. 8 = ISO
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
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trackjax.metrics import DESIGN_STROKE_M, GROUSER_HEIGHT_M, absorbed_power, wk_weighted_rms
from trackjax.montecarlo import summarize
from trackjax.road import ISO8608_GQ0, load_profile, profile_spectral
from trackjax.simulate import simulate
from trackjax.vehicles import kinematics as kin
from trackjax.vehicles.inplane import InplaneModel, inplane_inputs, inplane_preset, inplane_replace

ENGAGE_LENGTH_M = 0.05  # track-sprocket effective engagement length [m] (our choice, docstring)
LIFT_GAP_M = 1e-3  # gap counted as "wheel lifted off" [m]
DIVERGED_ACC = 1000.0  # hull peak acceleration beyond which a run is called diverged [m/s^2]
NOMINAL = {"d_mm": 6.0, "p0_mpa": 6.8, "pt_mpa": 6.2}  # seed 001 Table 3
PRESET = "han2017_vehicle"
MEASURED = {"sorel": "sorel_iri_profile_1.txt", "belgian_block": "belgian_block_centreline.csv"}
OUTPUTS = ("gap", "wheel_force_dyn", "stroke", "stroke_dyn", "span_jump", "tension", "hull_acc",
           "driver_acc", "road")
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
def _one(base, theta, u, k0, dt, save_every):
    """Metrics of one run (theta = (d [m], p0 [Pa], p_T [Pa])) and its saved series."""
    p = inplane_replace(base, tube_diameter=theta[0], p0=theta[1], tension_pressure=theta[2])
    load = MODEL.prepare(p).static.wheel_load
    o = simulate(MODEL, p, u, dt, outputs=OUTPUTS, save_every=save_every).out
    h = dt * save_every

    def rms(x):
        return jnp.sqrt(jnp.mean(x[k0:] ** 2, axis=0))

    tension = o["tension"][k0:]
    metrics = {
        "gap_rms": rms(o["gap"]), "force_rms": rms(o["wheel_force_dyn"]),
        "stroke_rms": rms(o["stroke_dyn"]), "stroke_abs_rms": rms(o["stroke"]),
        "W_rms": rms(o["span_jump"]),
        "F_D": jnp.sqrt(jnp.mean((tension - jnp.mean(tension)) ** 2)),
        "hull_acc_rms": rms(o["hull_acc"]),
        "driver_wk_rms": wk_weighted_rms(o["driver_acc"], h, k0),
        "driver_ap": absorbed_power(o["driver_acc"], h, k0),
        "lift": jnp.mean(o["gap"][k0:] > LIFT_GAP_M, axis=0),
        "peak_acc": jnp.max(jnp.abs(o["hull_acc"])), "static_load": load,
    }
    series = {k: o[k] for k in SERIES if k in o}
    series["tension_dyn"] = o["tension"] - o["tension"][0]
    series["road"] = o["road"][:, 0]
    return metrics, series


@functools.partial(jax.jit, static_argnames=("k0", "dt", "save_every"))
def _kernel(base, theta, u, k0, dt, save_every):
    return jax.vmap(lambda th, uu: _one(base, th, uu, k0, dt, save_every))(theta, u)


def use_all_cores() -> int:
    """One CPU device per core if JAX's backend is not started yet; the device count."""
    try:
        jax.config.update("jax_num_cpu_devices", os.cpu_count() or 1)
    except RuntimeError:
        pass  # backend already initialised (tests, notebooks): keep its devices
    return len(jax.devices())


def _sharded(tree):
    devs = jax.devices()
    lead = jax.tree_util.tree_leaves(tree)[0].shape[0]
    if len(devs) < 2 or lead % len(devs):
        return jax.device_put(tree)
    mesh = jax.sharding.Mesh(np.array(devs), ("b",))
    return jax.device_put(tree, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("b")))


def per_seed(m: dict) -> dict:
    """Per-seed scalar metrics (worst wheel) from the kernel's per-wheel arrays (numpy)."""
    load = m["static_load"]
    ratio = m["force_rms"] / (load / 3.0)
    worst = np.argmax(ratio, axis=-1)
    out = {
        "D_rms": m["gap_rms"].max(axis=-1), "D_rms_front": m["gap_rms"][..., 0],
        "F_rms": np.take_along_axis(m["force_rms"], worst[..., None], -1)[..., 0],
        "F_ratio": ratio.max(axis=-1), "S_rms": m["stroke_rms"].max(axis=-1),
        "S_abs_rms": m["stroke_abs_rms"].max(axis=-1),
        "W_rms": m["W_rms"], "F_D": m["F_D"], "hull_acc_rms": m["hull_acc_rms"],
        "driver_wk_rms": m["driver_wk_rms"], "driver_ap": m["driver_ap"],
        "lift_fraction": m["lift"].max(axis=-1),
    }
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
    n_steps = int(round(cfg.duration / cfg.dt))
    k0 = int(round(cfg.settle / (cfg.dt * cfg.save_every)))
    length = road_length(cfg, base)
    s = cfg.n_seeds
    jobs = [(i, j) for i in range(len(points)) for j in range(s)]  # (point, seed)
    profiles, inputs = {}, {}
    raw = [None] * len(points)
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
        met, ser = _kernel(base, _sharded(jnp.asarray(theta)), _sharded(u), k0, cfg.dt,
                           cfg.save_every)
        met = {k: np.asarray(v) for k, v in met.items()}
        ser = {k: np.asarray(v) for k, v in ser.items()} if keep_series else None
        for row, (i, j) in enumerate(chunk):
            if raw[i] is None:
                raw[i] = {"metrics": [None] * s, "series": None}
            raw[i]["metrics"][j] = {k: v[row] for k, v in met.items()}
            if keep_series and j == 0:
                raw[i]["series"] = {k: v[row] for k, v in ser.items()}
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
    k = i^2 k_s + F_s di/df) [kN/m] per wheel at each charge pressure (level ground)."""
    @jax.jit
    def one(p0):
        p = inplane_replace(base, p0=p0)
        st = MODEL.prepare(p).static
        sus = p.suspension
        return (st.stroke, sus.unit.gas_pressure(st.stroke),
                kin.equivalent_stiffness(sus.arm, sus.unit, st.travel))

    out = []
    for p0 in p0_mpa:
        s, pg, k = (np.asarray(v) for v in one(jnp.asarray(p0 * 1e6)))
        out.append({"p0_mpa": p0, "stroke_mm": (1e3 * s).tolist(),
                    "gas_pressure_mpa": (pg / 1e6).tolist(), "wheel_rate_kn_m": (k / 1e3).tolist()})
    return out


# ----------------------------------------------------------------------------- selection
def _match(a, b):
    return abs(float(a) - float(b)) < 1e-9


def curve(res, road, sweep, speed, metric):
    """(x, mean, lo, hi, seeds (n_x, S), ok (n_x, S)) of ``metric`` along ``sweep``
    ("d_mm", "p0_mpa", "pt_mpa", or "speed_kmh" at the nominal design) on ``road``."""
    rows = []
    for r in res["points"]:
        p = r["point"]
        if p["road"] != road:
            continue
        others = {k: v for k, v in NOMINAL.items() if k != sweep}
        if sweep != "speed_kmh" and not _match(p["speed_kmh"], speed):
            continue
        if all(_match(p[k], v) for k, v in others.items()):
            rows.append((p[sweep], r))
    rows.sort(key=lambda t: t[0])
    if not rows:
        return None
    x = np.array([t[0] for t in rows], dtype=float)
    s = [t[1]["summary"][metric] for t in rows]
    mean = np.array([v["mean"] for v in s])
    lo = np.array([v["ci95"][0] if v.get("ci95") else np.nan for v in s])
    hi = np.array([v["ci95"][1] if v.get("ci95") else np.nan for v in s])
    seeds = np.array([t[1]["seeds"][metric] for t in rows], dtype=float)
    ok = np.array([t[1]["ok"] for t in rows], dtype=bool)
    return x, mean, lo, hi, seeds, ok


# ----------------------------------------------------------------------------- claims
def _half(lo, hi, mean):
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


def _crossing(x, y, level):
    """First x where y crosses ``level`` (linear interpolation), scanning from x[0]; None."""
    for k in range(len(x) - 1):
        if (y[k] - level) * (y[k + 1] - level) <= 0 and y[k] != y[k + 1]:
            return float(x[k] + (level - y[k]) * (x[k + 1] - x[k]) / (y[k + 1] - y[k]))
    return None


def _fmt(v, metric, prec=3):
    return f"{v * METRICS[metric][1]:.{prec}g}"


class Claim(NamedTuple):
    key: str
    section: str
    text: str
    note: str  # what we lack / why, shown when not reproduced on the full class


_OPT_NOTE = (
    "With the ISO 8608 spectrum at w = 2 the road velocity under the wheels is white in time "
    "with an intensity proportional to v: a higher speed scales the input without changing its "
    "shape, so for a linear vehicle the best damping would not depend on speed. What is left is "
    "the nonlinearity: the turbulent tube (dp ~ Q^1.75) damps relatively more at higher flow, "
    "which favours a slightly LARGER tube at higher speed (ours: +0.1-0.2 mm from 20 to "
    "47 km/h). The paper's decrease needs an input whose spectral shape changes with speed "
    "(e.g. a band-limited road file, whose cut-off v n_max moves with v, or w != 2) or track "
    "dynamics that our per-wheel road filter + pad contact lack.")
_S_NOTE = (
    "Read about the static position, our stroke stays far from 66.7 mm RMS: the gas spring "
    "stiffens as it compresses and the bump stop (170 mm, static ~45 mm) caps the travel. "
    "Reaching 66.7 mm RMS needs the stroke range used end to end, i.e. a road between our "
    "E and G; the paper's figure values are not in the text.")
_P0_NOTE = (
    "At a fixed static load a lower p0 leaves less gas at the static position, so the gas "
    "spring is STIFFER (k ~ p0^(-1/n), wheel rates in seed001.md): our F_rms falls as p0 "
    "rises to ~7 MPa and jumps only when p0 exceeds the static cylinder pressure and the "
    "unit rests on its rebound stop (10 MPa). The paper's monotone rise needs a mechanism not "
    "in the text (e.g. a ride-height-levelled hull, or a top-out stop engaging progressively).")
_SP0_NOTE = (
    "Read about the static position, lower p0 makes the unit stiffer and its dynamic stroke "
    "smaller (20-30 km/h) or about the same (47 km/h); the sharp rise of the paper appears "
    "when the stroke is read from full extension (the '_abs' rows): the static compression "
    "grows as p0 falls (static strokes in seed001.md).")
_ABS = " (S read from full extension, static compression included)"

CLAIMS = (
    Claim("d_opt_D", "4.1, Fig. 8; 5 (1)", "an interior optimal tube diameter minimises D_rms "
          "at every speed", "-"),
    Claim("d_opt_F", "4.1, Fig. 9; 5 (1)", "an interior optimal tube diameter minimises F_rms "
          "at every speed", "-"),
    Claim("d_opt_D_speed", "4.1, Fig. 8; 5 (1)", "the optimal diameter for D_rms decreases as "
          "the speed increases", _OPT_NOTE),
    Claim("d_opt_F_speed", "4.1, Fig. 9; 5 (1)", "the optimal diameter for F_rms decreases as "
          "the speed increases", _OPT_NOTE),
    Claim("left_steeper_D", "4.1, Fig. 8", "below the optimum, decreasing d changes D_rms more "
          "than increasing d above it (slope per mm)", "-"),
    Claim("left_steeper_F", "4.1, Fig. 9", "below the optimum, decreasing d changes F_rms more "
          "than increasing d above it (slope per mm)", "-"),
    Claim("F_speed_effect", "4.1, Fig. 9", "the higher the speed, the stronger the effect of "
          "d on F_rms (range of F_rms over d grows with speed)", "The range saturates between "
          "40 and 47 km/h in our model."),
    Claim("F_low_speed_higher", "4.1, Fig. 9; 5 (1)", "with an improperly tuned d, F_rms at a "
          "low speed (20 km/h) can exceed F_rms at a high speed (47 km/h, best d)", "-"),
    Claim("S_rises_d_v", "4.1, Fig. 10", "S_rms increases with tube diameter and with speed",
          "At 40-47 km/h S_rms has a minimum at 5 mm: with the 4 mm tube the front wheel "
          "is off the ground about half of the time (lift-off share in seed001_results.json) "
          "and strokes on landing."),
    Claim("S_cross_10mm", "4.1, Fig. 10", "at 47 km/h S_rms passes 1/3 of the 200 mm stroke "
          "(66.7 mm) for d above about 10 mm", _S_NOTE),
    Claim("D_knee_2MPa", "4.2, Fig. 11", "D_rms rises slowly as p0 falls to 2 MPa and "
          "rapidly below 2 MPa", "At 20 km/h the wheels hardly lift off on class E at any p0."),
    Claim("D_cross_2MPa", "4.2, Fig. 11; 5 (2)", "D_rms passes 1/3 of the 58 mm grouser "
          "(19.3 mm) when p0 falls below about 2 MPa", "The knee is there (claim 11) but on "
          "class E D_rms stays below 19.3 mm down to 1 MPa; the level is set by the road class "
          "(the paper's G makes every wheel fly, see the class scan)."),
    Claim("F_rises_p0", "4.2, Fig. 12; 5 (2)", "F_rms increases with charge pressure at all "
          "speeds", _P0_NOTE),
    Claim("S_rises_low_p0", "5 (2)", "S_rms increases as the charge pressure decreases",
          _SP0_NOTE),
    Claim("S_knee_1p5MPa", "4.2, Fig. 13", "S_rms rises sharply as p0 falls below about "
          "1.5 MPa", _SP0_NOTE),
    Claim("S_cross_1p5MPa", "4.2, Fig. 13; 5 (2)", "at 47 km/h S_rms passes 1/3 of the stroke "
          "(66.7 mm) for p0 below about 1.5 MPa", _SP0_NOTE),
    Claim("S_rises_d_v_abs", "4.1, Fig. 10", "S_rms increases with tube diameter and with "
          "speed" + _ABS, "-"),
    Claim("S_cross_10mm_abs", "4.1, Fig. 10", "at 47 km/h S_rms passes 66.7 mm for d above "
          "about 10 mm" + _ABS, "-"),
    Claim("S_rises_low_p0_abs", "5 (2)", "S_rms increases as the charge pressure decreases"
          + _ABS, "-"),
    Claim("S_knee_1p5MPa_abs", "4.2, Fig. 13", "S_rms rises sharply as p0 falls below about "
          "1.5 MPa" + _ABS, "The static compression grows smoothly as p0 falls (no knee at "
          "1.5 MPa) until the unit reaches its bump stop."),
    Claim("S_cross_1p5MPa_abs", "4.2, Fig. 13; 5 (2)", "at 47 km/h S_rms passes 66.7 mm for "
          "p0 below about 1.5 MPa" + _ABS, "Read from full extension, the static compression "
          "alone passes 66.7 mm at a higher p0, at every speed."),
    Claim("W_rises_low_pT", "4.3, Fig. 14; 5 (3)", "W_rms increases as the tensioner pressure "
          "decreases", "-"),
    Claim("FD_rises_low_pT", "4.3, Fig. 14; 5 (3)", "F_D (std of track tension) increases as "
          "the tensioner pressure decreases", "Only the preload T0 = p_T A_T changes in our "
          "sweep (k_T fixed; a gas tensioner's stiffness would grow with p_T); slack-track "
          "flapping and plate impacts of the multibody track are not in a one-DOF span."),
)


def curve_has(res, road, sweep, v):
    c = curve(res, road, sweep, v, "D_rms")
    return c is not None and len(c[0]) >= 2


def _speeds(res, road, sweep):
    return sorted({r["point"]["speed_kmh"] for r in res["points"] if r["point"]["road"] == road
                   and curve_has(res, road, sweep, r["point"]["speed_kmh"])})


def _verdict(flags):
    flags = list(flags)
    if not flags:
        return "not run"
    if all(flags):
        return "reproduced"
    return "partly" if any(flags) else "not reproduced"


def _opt_claim(res, road, key):
    metric = "D_rms" if "_D" in key else "F_rms"
    speeds = _speeds(res, road, "d_mm")
    opts = {v: optimum(*curve(res, road, "d_mm", v, metric)[0:1],
                       *curve(res, road, "d_mm", v, metric)[4:6]) for v in speeds}
    if not key.endswith("speed"):
        txt = "; ".join(f"{v:g} km/h: d* = {o[0]:.1f} mm [{o[1][0]:.1f}, {o[1][1]:.1f}]"
                        f"{'' if o[3] else ' (not significant)'}" for v, o in opts.items())
        return txt, _verdict([o[3] for o in opts.values()])
    if len(speeds) < 2:
        return "one speed only", "not run"
    ds = [opts[v][0] for v in speeds]
    txt = (" -> ".join(f"{d:.1f}" for d in ds)
           + f" mm at {', '.join(f'{v:g}' for v in speeds)} km/h")
    decreasing = all(b <= a + 0.25 for a, b in zip(ds, ds[1:], strict=False))
    apart = opts[speeds[-1]][1][1] < opts[speeds[0]][1][0]  # bootstrap intervals of the ends
    verdict = ("reproduced" if decreasing and apart else
               "partly" if ds[-1] < ds[0] - 0.25 else "not reproduced")
    return txt + f"; ends' 95 % intervals {'apart' if apart else 'overlap'}", verdict


def _slopes_claim(res, road, metric):
    flags, parts = [], []
    for v in _speeds(res, road, "d_mm"):
        x, m, *_ = curve(res, road, "d_mm", v, metric)
        i = int(np.argmin(m))
        if i in (0, len(x) - 1):
            parts.append(f"{v:g} km/h: optimum at grid end")
            flags.append(False)
            continue
        left, right = (m[0] - m[i]) / (x[i] - x[0]), (m[-1] - m[i]) / (x[-1] - x[i])
        flags.append(left > right)
        u = METRICS[metric][1]
        parts.append(f"{v:g} km/h: {left * u:.3g} vs {right * u:.3g} {METRICS[metric][2]}/mm")
    return "; ".join(parts), _verdict(flags)


def _knee_claim(res, road, metric, knee):
    flags, parts = [], []
    for v in _speeds(res, road, "p0_mpa"):
        x, m, lo, hi, *_ = curve(res, road, "p0_mpa", v, metric)
        h = _half(lo, hi, m)
        y = lambda p, x=x, m=m: float(np.interp(p, x, m))  # noqa: E731
        low = (y(x[0]) - y(knee)) / (knee - x[0])
        high = (y(knee) - y(NOMINAL["p0_mpa"])) / (NOMINAL["p0_mpa"] - knee)
        sig = m[0] - h[0] > y(knee) + float(np.interp(knee, x, h))
        flags.append(bool(sig and low > 3.0 * max(high, 0.0)))
        u = METRICS[metric][1]
        parts.append(f"{v:g} km/h: slope below {knee:g} MPa {low * u:.3g}, {knee:g}-6.8 MPa "
                     f"{high * u:.3g} {METRICS[metric][2]}/MPa")
    return "; ".join(parts), _verdict(flags)


def _cross_p0_claim(res, road, metric, level, knee, speeds):
    """Crossing from above as p0 rises: the metric exceeds ``level`` below some p0."""
    parts, found = [], []
    for v in speeds:
        x, m, *_ = curve(res, road, "p0_mpa", v, metric)
        c = _crossing(x, m, level) if m[0] > level else None
        found.append(c)
        parts.append(f"{v:g} km/h: {_fmt(m[0], metric)} at {x[0]:g} MPa, {_fmt(m[-1], metric)} "
                     f"at {x[-1]:g} MPa {METRICS[metric][2]}; above {level * 1e3:.1f} mm below "
                     + (f"{c:.2f} MPa" if c else "no p0 of the grid"))
    near = [c for c in found if c is not None and 0.6 * knee <= c <= 1.4 * knee]
    return "; ".join(parts), ("reproduced" if near else "partly" if any(found) else
                              "not reproduced")


def evaluate_claim(res, road, key):
    """(our numbers, verdict) of claim ``key`` on ``road`` from the study result."""
    s_metric = "S_abs_rms" if key.endswith("_abs") else "S_rms"
    key = key.removesuffix("_abs")
    level_s = DESIGN_STROKE_M / 3
    if key.startswith("d_opt_"):
        return _opt_claim(res, road, key)
    if key.startswith("left_steeper"):
        return _slopes_claim(res, road, "D_rms" if key.endswith("D") else "F_rms")
    speeds = _speeds(res, road, "d_mm")
    if key == "F_speed_effect":
        rng = [np.ptp(curve(res, road, "d_mm", v, "F_rms")[1]) for v in speeds]
        txt = ", ".join(f"{v:g}: {r / 1e3:.3g}" for v, r in zip(speeds, rng, strict=True))
        if len(rng) < 2:
            return txt + " kN range", "not run"
        inc = all(b >= a for a, b in zip(rng, rng[1:], strict=False))
        return txt + " kN range", ("reproduced" if inc else
                                   "partly" if rng[-1] > rng[0] else "not reproduced")
    if key == "F_low_speed_higher":
        if len(speeds) < 2:
            return "one speed only", "not run"
        x, m20, lo20, *_ = curve(res, road, "d_mm", speeds[0], "F_rms")
        _, m47, _, hi47, *_ = curve(res, road, "d_mm", speeds[-1], "F_rms")
        j = int(np.argmin(m47))
        worse = lo20 > hi47[j]
        return (f"F_rms at {speeds[0]:g} km/h up to {m20.max() / 1e3:.3g} kN vs best at "
                f"{speeds[-1]:g} km/h {m47[j] / 1e3:.3g} kN (d = {x[j]:g} mm); exceeded "
                f"(95 % CIs apart) for d = {', '.join(f'{d:g}' for d in x[worse]) or 'none'} "
                "mm"), "reproduced" if worse.any() else "not reproduced"
    if key == "S_rises_d_v":
        curves = {v: curve(res, road, "d_mm", v, s_metric) for v in speeds}
        t_d = [trend(c[1], _half(c[2], c[3], c[1])) for c in curves.values()]
        t_v = []
        for k in range(len(curves[speeds[0]][0])):
            m = np.array([curves[v][1][k] for v in speeds])
            h = np.array([_half(curves[v][2], curves[v][3], curves[v][1])[k] for v in speeds])
            t_v.append(trend(m, h) if len(speeds) > 1 else "rising")
        by_d = ", ".join(f"{v:g} km/h {t}" for v, t in zip(speeds, t_d, strict=True))
        return (f"vs d: {by_d}; vs speed: rising at {sum(t == 'rising' for t in t_v)}/"
                f"{len(t_v)} diameters"), _verdict(t == "rising" for t in t_d + t_v)
    if key == "S_cross_10mm":
        x, m, *_ = curve(res, road, "d_mm", speeds[-1], s_metric)
        c = _crossing(x, m, level_s) if m[0] < level_s else None
        return (f"{speeds[-1]:g} km/h: {_fmt(m[0], 'S_rms')}-{_fmt(m.max(), 'S_rms')} mm over "
                f"d = {x[0]:g}-{x[-1]:g} mm; 66.7 mm passed at "
                + (f"{c:.1f} mm" if c else "no d of the grid")), (
            "reproduced" if c and 8.0 <= c <= 12.5 else "partly" if c else "not reproduced")
    if key in ("D_knee_2MPa", "S_knee_1p5MPa"):
        return _knee_claim(res, road, *(("D_rms", 2.0) if key[0] == "D" else (s_metric, 1.5)))
    p_speeds = _speeds(res, road, "p0_mpa")
    if key == "D_cross_2MPa":
        return _cross_p0_claim(res, road, "D_rms", GROUSER_HEIGHT_M / 3, 2.0, p_speeds)
    if key == "S_cross_1p5MPa":
        return _cross_p0_claim(res, road, s_metric, level_s, 1.5, p_speeds[-1:])
    if key in ("F_rises_p0", "S_rises_low_p0"):
        metric, want = ("F_rms", "rising") if key[0] == "F" else (s_metric, "falling")
        ts = {}
        for v in p_speeds:
            _, m, lo, hi, *_ = curve(res, road, "p0_mpa", v, metric)
            ts[v] = trend(m, _half(lo, hi, m))
        return (", ".join(f"{v:g} km/h: {t} with p0" for v, t in ts.items()),
                _verdict(t == want for t in ts.values()))
    if key in ("W_rises_low_pT", "FD_rises_low_pT"):
        metric = "W_rms" if key[0] == "W" else "F_D"
        parts, flags = [], []
        for v in _speeds(res, road, "pt_mpa"):
            x, m, lo, hi, *_ = curve(res, road, "pt_mpa", v, metric)
            t = trend(m, _half(lo, hi, m))
            flags.append(t == "falling")
            parts.append(f"{v:g} km/h: {_fmt(m[0], metric)} at {x[0]:g} MPa -> "
                         f"{_fmt(m[-1], metric)} at {x[-1]:g} MPa {METRICS[metric][2]} ({t} "
                         "with p_T)")
        return "; ".join(parts), _verdict(flags)
    raise ValueError(f"unknown claim {key!r}")


def claims_table(res) -> list[dict]:
    """One row per claim: our numbers and verdict on the full class and the printed class."""
    cfg = res["config"]
    rows = []
    for c in CLAIMS:
        row = {"key": c.key, "section": c.section, "claim": c.text, "note": c.note}
        for tag, cls in (("full", cfg["full_class"]), ("printed", cfg["printed_class"])):
            try:
                row[tag] = evaluate_claim(res, f"iso:{cls}", c.key)
            except (TypeError, ValueError, IndexError, KeyError):  # sweep not run on this class
                row[tag] = ("sweep not run", "not run")
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- report
def _ci(s, metric, prec=3):
    u = METRICS[metric][1]
    if np.isfinite(s["mean"]) and abs(s["mean"] * u) < 1e-9:
        return "0"
    if not s.get("ci95"):
        return f"{s['mean'] * u:.{prec}g}" if np.isfinite(s["mean"]) else "-"
    return f"{s['mean'] * u:.{prec}g} [{s['ci95'][0] * u:.{prec}g}, {s['ci95'][1] * u:.{prec}g}]"


def _point_row(res, road, speed, **kw):
    want = nominal_point(road, speed, **kw)._asdict()
    for r in res["points"]:
        if all(_match(r["point"][k], v) if k != "road" else r["point"][k] == v
               for k, v in want.items()):
            return r
    return None


def _sweep_table(res, road, sweep, metric, label):
    speeds = _speeds(res, road, sweep)
    if not speeds:
        return []
    xs = curve(res, road, sweep, speeds[0], metric)[0]
    lines = [f"| {label} | " + " | ".join(f"{v:g} km/h" for v in speeds) + " |",
             "|---|" + "---|" * len(speeds)]
    for x in xs:
        cells = []
        for v in speeds:
            kw = {sweep: x}
            r = _point_row(res, road, v, **kw)
            cells.append(_ci(r["summary"][metric], metric) + ("" if r["n_ok"] == len(r["ok"])
                         else f" ({len(r['ok']) - r['n_ok']} div.)"))
        lines.append(f"| {x:g} | " + " | ".join(cells) + " |")
    return lines


def markdown(res) -> str:
    cfg = res["config"]
    full, printed = f"iso:{cfg['full_class']}", f"iso:{cfg['printed_class']}"
    load = np.asarray(res["static_wheel_load_N"])
    n_run = len(res["points"]) * cfg["n_seeds"]
    lines = [
        "# Seed 001 reproduction: ride safety of a tracked vehicle with HPS",
        "",
        f"Generated by `trackjax reproduce seed001 --seeds {cfg['n_seeds']}` "
        f"(trackjax/studies/seed001.py): {len(res['points'])} points x {cfg['n_seeds']} road "
        f"seeds = {n_run} runs of {cfg['duration']:g} s, RK4 at dt = {cfg['dt'] * 1e3:g} ms, "
        f"outputs every {cfg['save_every']} steps, first {cfg['settle']:g} s discarded; wall "
        f"time {res['wall_s']:.0f} s on {res['devices']} CPU device(s) ({res['machine']}). "
        "Values: mean [95 % CI of the mean] over the seeds; per seed the worst of the 6 road "
        "wheels. Claims and verdicts: [seed001_claims.md](seed001_claims.md).",
        "",
        "## Model and inputs",
        "",
        "* Vehicle: preset `han2017_vehicle` (trackjax/vehicles/inplane.py): hull bounce + "
        "pitch, 6 road-wheel stations (left + right lumped), seed-001 HPS unit (Table 3) on "
        "the trailing arm and crank of Table 2, wheel-track-ground pad, track tension from "
        "the tensioner (T0 = p_T A_T = 12.4 kN nominal), jumping span at the rear sprocket. "
        "Estimates (masses, stations, pad, tensioner stiffness) are marked in the preset.",
        f"* Nominal design (Table 3): d = {NOMINAL['d_mm']:g} mm, p0 = {NOMINAL['p0_mpa']:g} "
        f"MPa, p_T = {NOMINAL['pt_mpa']:g} MPa. Static wheel loads (level ground, per wheel, "
        f"front to rear): {', '.join(f'{w / 1e3:.1f}' for w in load)} kN.",
        "* Road: ISO 8608 spectral synthesis (eq. 8 of seed 001 = ISO 8608, w = 2), dx = "
        f"{cfg['dx'] * 100:g} cm, one profile per seed shared by every speed and design, "
        "through the track's 0.15 m shoe-pitch filter. **Class G as printed is Gd(n0) = "
        "65536e-6 m^3** (GB/T 7031 uses ISO's A-H letters and values): a road of ~0.24 m RMS "
        "elevation. The class scan below shows what it does to a 28.5 t vehicle at 47 km/h. "
        f"We run class {cfg['printed_class']} as printed on a reduced grid and class "
        f"**{cfg['full_class']}** on every sweep, chosen by a rule fixed before the sweeps: the "
        "roughest class on which the nominal vehicle at 47 km/h meets D_rms < 58/3 mm on "
        "every wheel. With the same seed the class G profile is exactly 4x the class E one.",
        f"* Criteria (Table 1): D_rms < 58/3 = {GROUSER_HEIGHT_M / 3 * 1e3:.1f} mm (grouser "
        f"58 mm, sec. 4.2); F_rms < 1/3 static wheel load (F_ratio < 1); S_rms < 200/3 = "
        f"{DESIGN_STROKE_M / 3 * 1e3:.1f} mm; W_rms < 1/3 engagement length = "
        f"{ENGAGE_LENGTH_M / 3 * 1e3:.1f} mm with our choice of "
        f"{ENGAGE_LENGTH_M * 1e3:.0f} mm (not in seed 001; a tank sprocket engages ~40-60 mm); "
        "F_D = std of the track tension.",
        "",
        "## Class scan: nominal design at "
        f"{cfg['scan_speed_kmh']:g} km/h",
        "",
        "| ISO class | Gd(n0) [1e-6 m^3] | D_rms [mm] | F_ratio [-] | S_rms [mm] | lift-off "
        "share [-] | hull RMS acc [m/s^2] | diverged seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in cfg["scan_classes"]:
        r = _point_row(res, f"iso:{c}", cfg["scan_speed_kmh"])
        if r is None:
            continue
        s = r["summary"]
        lines.append(f"| {c} | {ISO8608_GQ0[c] * 1e6:.0f} | {_ci(s['D_rms'], 'D_rms')} | "
                     f"{_ci(s['F_ratio'], 'F_ratio')} | {_ci(s['S_rms'], 'S_rms')} | "
                     f"{_ci(s['lift_fraction'], 'lift_fraction', 2)} | "
                     f"{_ci(s['hull_acc_rms'], 'hull_acc_rms')} | "
                     f"{len(r['ok']) - r['n_ok']}/{len(r['ok'])} |")
    lines += ["", "Lift-off share: fraction of time the worst wheel's gap exceeds 1 mm.", ""]
    for road in (full, printed):
        cls = road.split(":")[1]
        lines += [f"## Sweeps on class {cls}", ""]
        for sweep, label, metrics in (
                ("d_mm", "d [mm]", ("D_rms", "F_rms", "F_ratio", "S_rms", "S_abs_rms")),
                ("p0_mpa", "p0 [MPa]", ("D_rms", "F_rms", "S_rms", "S_abs_rms")),
                ("pt_mpa", "p_T [MPa]", ("W_rms", "F_D"))):
            for metric in metrics:
                t = _sweep_table(res, road, sweep, metric, label)
                if t:
                    lines += [f"**{metric} [{METRICS[metric][2]}] vs {label}**", ""] + t + [""]
    lines += ["## Ride comfort of the nominal design (driver station)", "",
              "| road | speed [km/h] | hull RMS acc [m/s^2] | driver Wk RMS [m/s^2] | absorbed "
              "power [W] |", "|---|---|---|---|---|"]
    for r in res["points"]:
        p = r["point"]
        if all(_match(p[k], v) for k, v in NOMINAL.items()) and p["road"] != printed:
            s = r["summary"]
            lines.append(f"| {p['road']} | {p['speed_kmh']:g} | "
                         f"{_ci(s['hull_acc_rms'], 'hull_acc_rms')} | "
                         f"{_ci(s['driver_wk_rms'], 'driver_wk_rms')} | "
                         f"{_ci(s['driver_ap'], 'driver_ap')} |")
    lines += ["", "## Static state vs charge pressure (level ground, front to rear wheel)", "",
              "| p0 [MPa] | static stroke [mm] | gas pressure [MPa] | gas-spring wheel rate "
              "(eq. 1) [kN/m] |", "|---|---|---|---|"]
    for row in res.get("static_vs_p0", []):
        lines.append(f"| {row['p0_mpa']:g} | {', '.join(f'{v:.0f}' for v in row['stroke_mm'])}"
                     f" | {', '.join(f'{v:.1f}' for v in row['gas_pressure_mpa'])} | "
                     f"{', '.join(f'{v:.0f}' for v in row['wheel_rate_kn_m'])} |")
    meas = [r for r in res["points"] if r["point"]["road"].startswith("measured:")]
    lines += ["", "## Measured profiles (nominal design)", ""]
    if meas:
        lines += ["Segments of ../shared/data/road_profiles/ (one per seed, evenly spaced starts, "
                  "each linearly detrended; the 10 m Belgian-block scan is tiled, seams "
                  "included).", "", "| profile | speed [km/h] | D_rms [mm] | F_ratio [-] | "
                  "S_rms [mm] | W_rms [mm] | driver Wk RMS [m/s^2] |",
                  "|---|---|---|---|---|---|---|"]
        for r in meas:
            s = r["summary"]
            lines.append(f"| {r['point']['road'].split(':')[1]} | {r['point']['speed_kmh']:g} | "
                         f"{_ci(s['D_rms'], 'D_rms')} | {_ci(s['F_ratio'], 'F_ratio')} | "
                         f"{_ci(s['S_rms'], 'S_rms')} | {_ci(s['W_rms'], 'W_rms')} | "
                         f"{_ci(s['driver_wk_rms'], 'driver_wk_rms')} |")
    else:
        lines.append("Skipped: ../shared/data/road_profiles/ not present.")
    lines += ["", "## Spectra (seed 0, front wheel, class "
              f"{cfg['full_class']}, {max(cfg['speeds_kmh']):g} km/h)", "",
              "Shares of the variance of the track-wheel gap and of the dynamic wheel force in "
              "0-3 Hz (hull bounce and pitch), 3-10, 10-30 (wheel on its pad) and above 30 Hz:",
              "", "| d [mm] | gap | wheel force |", "|---|---|---|"]
    for x in cfg["diameters_mm"]:
        r = _point_row(res, full, max(cfg["speeds_kmh"]), d_mm=x)
        if r is not None and "bands" in r:
            lines.append(f"| {x:g} | " + " | ".join(
                " / ".join(f"{v:.2f}" for v in r["bands"][k]) for k in ("gap", "wheel_force_dyn"))
                + " |")
    lines += ["", discussion(res), ""]
    return "\n".join(lines)


def discussion(res) -> str:
    """The closing section of seed001.md (numbers from ``res``)."""
    cfg = res["config"]
    r = _point_row(res, f"iso:{cfg['full_class']}", max(cfg["speeds_kmh"]),
                   d_mm=max(cfg["diameters_mm"]))
    low = r["bands"]["gap"][0] if r is not None and "bands" in r else math.nan
    return f"""## Reading the results

* **Road class.** On class G as printed the nominal vehicle at 47 km/h has its worst wheel
  off the ground most of the time, a hull RMS acceleration above 1 g and gaps of tenths of a
  metre (class scan): Table 1's criteria, which presume a wheel that stays on the track with
  an occasional lift of a grouser height, do not apply there, and explicit RK4 at 1 ms
  diverges on some seeds (hard landings on the stops; counted, left out). On class E the
  nominal vehicle meets the gap criterion (the rule that chose E); class F already fails it.
  The G columns of the claims table are kept for completeness.
* **Tube diameter.** D_rms and F_rms have a clear interior minimum near 6.5-7 mm at every
  speed, close to Table 3's 6 mm; below it the tube nearly locks the unit, above it the
  hull's bounce and pitch are under-damped and lift the wheels (spectra above: at
  d = {max(cfg["diameters_mm"]):g} mm, {100 * low:.0f} % of the gap's variance is below
  3 Hz); the slopes are steeper on the small side, as the paper says. The optimum does
  not move with speed in our model (claims 3-4; why: the note there).
* **Charge pressure.** At a fixed static load a lower p0 means a smaller gas volume at the
  static position, i.e. a stiffer gas spring and a static stroke closer to the bump stop
  (table above); p0 = 10 MPa exceeds the static gas pressure, so the unit rests on its
  rebound stop. Hence D_rms rises as p0 falls, with a knee at about 2 MPa at 30-47 km/h
  (as in the paper), but F_rms falls as p0 rises to ~7 MPa (opposite to the paper) and
  jumps at 10 MPa. The paper's stroke trend (S rising as p0 falls) appears only if S is
  read from full extension (the '_abs' rows), where the static compression dominates; even
  then there is no knee at 1.5 MPa.
* **Tension.** W_rms grows clearly as p_T falls (span stiffness 4T/l_s); F_D grows only a
  few per cent, since our tensioner changes only its preload with p_T.
* **Wheel force criterion.** F_rms exceeds 1/3 of the static wheel load (F_ratio > 1) on
  every ISO class of the class scan at 47 km/h and on class E at every speed; only the
  smooth measured road (sorel) meets it. The pad contact on rigid ground makes the wheel
  force impulsive and wheels lift off; seed 001 gives no F_rms values to compare, and its
  deformable ground and 101-plate track would soften these impacts.
"""


def claims_markdown(res, rows) -> str:
    cfg = res["config"]
    fc, pc = cfg["full_class"], cfg["printed_class"]
    lines = [
        "# Seed 001 claims (sections 4 and 5) against our in-plane model",
        "",
        f"Generated by `trackjax reproduce seed001 --seeds {cfg['n_seeds']}` from "
        f"{cfg['n_seeds']} road seeds per point; details and tables in [seed001.md](seed001.md). "
        f"Class {fc}: our plausible reading of the road (full grid); class {pc}: as printed "
        "(reduced grid). Nothing was tuned to a claim: every constant is the preset's "
        "(trackjax/presets/han2017_vehicle.toml). Optimal diameters: parabolic vertex in log d "
        "around the grid minimum of the seed mean, with a 95 % bootstrap interval over seeds; "
        "'not significant' = an end of the grid is not above the minimum by 2 standard errors "
        "of the paired difference. Trends: 'rising'/'falling' need the end points' 95 % CIs "
        "apart and no significant step the other way.",
        "",
        f"| # | claim (seed 001 section) | class {fc}: ours | verdict | class {pc}: ours | "
        "verdict | what is missing / note |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(rows, 1):
        note = r["note"] if (r["full"][1] != "reproduced" and r["note"] != "-") else ""
        lines.append(f"| {k} | {r['claim']} ({r['section']}) | {r['full'][0]} | "
                     f"**{r['full'][1]}** | {r['printed'][0]} | {r['printed'][1]} | {note} |")
    counts = {v: sum(r["full"][1] == v for r in rows) for v in
              ("reproduced", "partly", "not reproduced", "not run")}
    lines += ["", f"Class {fc}: " + ", ".join(f"{n} {v}" for v, n in counts.items() if n) + ".",
              ""]
    return "\n".join(lines)


def figures(res, outdir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = res["config"]
    roads = [f"iso:{cfg['full_class']}", f"iso:{cfg['printed_class']}"]
    outdir.mkdir(parents=True, exist_ok=True)
    load_min = min(res["static_wheel_load_N"])
    limit_line = {"D_rms": GROUSER_HEIGHT_M / 3, "S_rms": DESIGN_STROKE_M / 3,
                  "S_abs_rms": DESIGN_STROKE_M / 3,
                  "F_rms": load_min / 3, "W_rms": ENGAGE_LENGTH_M / 3}
    paths = []

    all_speeds = sorted(set(cfg["speeds_kmh"]) | set(cfg["p0_speeds_kmh"])
                        | set(cfg["pt_speeds_kmh"]) | set(cfg["printed_d_speeds_kmh"]))
    color = {v: f"C{i}" for i, v in enumerate(all_speeds)}

    def panel(ax, road, sweep, metric, xlabel):
        u = METRICS[metric][1]
        for v in _speeds(res, road, sweep):
            x, m, lo, hi, *_ = curve(res, road, sweep, v, metric)
            ax.plot(x, m * u, "o-", ms=3, color=color.get(v), label=f"{v:g} km/h")
            ax.fill_between(x, lo * u, hi * u, alpha=0.25, color=color.get(v))
        if metric in limit_line:
            ax.axhline(limit_line[metric] * u, color="k", ls="--", lw=0.8, label="1/3 criterion")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{metric} [{METRICS[metric][2]}]")
        ax.set_title(f"class {road.split(':')[1]}", fontsize=9)
        ax.grid(alpha=0.3)

    xd, xp = "tube diameter d [mm]", "charge pressure p0 [MPa]"
    for fig_no, sweep, metric, xlabel in (
            (8, "d_mm", "D_rms", xd), (9, "d_mm", "F_rms", xd), (10, "d_mm", "S_rms", xd),
            (10, "d_mm", "S_abs_rms", xd), (11, "p0_mpa", "D_rms", xp),
            (12, "p0_mpa", "F_rms", xp), (13, "p0_mpa", "S_rms", xp),
            (13, "p0_mpa", "S_abs_rms", xp)):
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for ax, road in zip(axes, roads, strict=True):
            panel(ax, road, sweep, metric, xlabel)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"cf. seed 001 Fig. {fig_no}: {metric} vs {xlabel.split(' [')[0]} "
                     "(mean, 95 % CI band)", fontsize=10)
        fig.tight_layout()
        p = outdir / f"fig{fig_no:02d}_{metric}_vs_{sweep}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for j, road in enumerate(roads):
        panel(axes[0, j], road, "pt_mpa", "W_rms", "tensioner pressure p_T [MPa]")
        panel(axes[1, j], road, "pt_mpa", "F_D", "tensioner pressure p_T [MPa]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("cf. seed 001 Fig. 14: W_rms and F_D vs tensioner pressure", fontsize=10)
    fig.tight_layout()
    p = outdir / "fig14_W_rms_F_D_vs_pt.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    rows = [(c, _point_row(res, f"iso:{c}", cfg["scan_speed_kmh"])) for c in cfg["scan_classes"]]
    rows = [(c, r) for c, r in rows if r is not None]
    if rows:
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
        for ax, metric in zip(axes, ("D_rms", "lift_fraction", "hull_acc_rms"), strict=True):
            u = METRICS[metric][1]
            m = [r["summary"][metric]["mean"] * u for _, r in rows]
            ax.bar([c for c, _ in rows], m, color="C0")
            if metric in limit_line:
                ax.axhline(limit_line[metric] * u, color="k", ls="--", lw=0.8)
            ax.set_yscale("log" if metric != "lift_fraction" else "linear")
            ax.set_xlabel("ISO 8608 class")
            ax.set_ylabel(f"{metric} [{METRICS[metric][2]}]")
        fig.suptitle(f"nominal design at {cfg['scan_speed_kmh']:g} km/h on ISO classes "
                     "(dashed: D_rms criterion)", fontsize=10)
        fig.tight_layout()
        p = outdir / "class_scan.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths


def _rounded(obj):
    """JSON-ready copy with floats rounded to 6 significant digits (NaN/inf -> None)."""
    if isinstance(obj, dict):
        return {str(k): _rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_rounded(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(f"{obj:.6g}") if math.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    return obj


def load_results(path) -> dict:
    """The dict of :func:`run` back from docs/seed001_results.json (for re-writing docs)."""
    res = json.loads(Path(path).read_text())
    for r in res["points"]:
        r["seeds"] = {k: np.array([np.nan if x is None else x for x in v], dtype=float)
                      for k, v in r["seeds"].items()}
        r["ok"] = np.asarray(r["ok"], dtype=bool)
        for s in r["summary"].values():
            if s.get("mean") is None:
                s["mean"] = math.nan
    return res


def write(res, outdir) -> tuple[Path, Path]:
    """docs/seed001.md, docs/seed001_claims.md, docs/seed001_results.json and
    docs/figures/seed001/*.png."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rows = claims_table(res)
    res = res | {"claims": [{k: v for k, v in r.items()} for r in rows]}
    (outdir / "seed001_results.json").write_text(json.dumps(_rounded(res), default=float))
    figs = figures(res, outdir / "figures" / "seed001")
    md = markdown(res) + "\n## Figures\n\n" + "\n".join(
        f"![{p.stem}](figures/seed001/{p.name})" for p in figs) + "\n"
    (outdir / "seed001.md").write_text(md)
    (outdir / "seed001_claims.md").write_text(claims_markdown(res, rows))
    return outdir / "seed001.md", outdir / "seed001_claims.md"
