"""Seed 000 (Solomon & Padmanabhan 2011): sinusoidal inputs and ride comfort, qualitatively.

The seed-000 text we have is truncated after the introduction: the abstract says the
validated hydro-gas model (polytropic gas spring, orifice conductance) was put in an in-plane
model and run "for sinusoidal inputs of different wavelengths, amplitudes and vehicle
speeds", then used to study "the influence of suspension parameters on the ride comfort";
none of its numbers, figures or vehicle data are available. So this study makes the same
kind of runs on our estimate of such a vehicle (preset ``solomon2011_vehicle``: ~58 t,
7 road-wheel stations, seed-001 HPS unit with an orifice-equivalent tube; every number is
an estimate, see the preset) and compares only qualitatively.

Runs (trackjax/vehicles/inplane.py, RK4 at dt = 1 ms, first ``settle`` s discarded; one
jit(vmap) over all runs, each with its own parameters and road input):

* grid: sinusoids z = A sin(2 pi x / lambda) (road.sinusoid_profile, every wheel on the
  sine from t = 0) for wavelengths x amplitudes x speeds at the nominal design; the
  excitation frequency is f = v / lambda. Reported: RMS hull (CG) acceleration vs speed,
  and the "frequency response" RMS hull acceleration / amplitude vs f (for a linear
  vehicle one curve for all amplitudes; the spread between amplitudes measures the
  nonlinearity of the gas spring, orifice and lift-off);
* comfort: charge pressure p0 x tube diameter d at three excitations (low, mid, high f):
  ISO 2631-1 Wk-weighted RMS and absorbed power (Lee-Pradko, trackjax.metrics) of the
  vertical acceleration at the driver station;
* linear modes: eigenvalues of jax.jacfwd of the vector field at rest, seal friction off
  (its smoothed sign would read as a huge viscous term at zero velocity).

Findings, markdown and figures: ``trackjax reproduce seed000`` (trackjax/reproduce/seed000.py).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from trackjax._struct import replace
from trackjax.batch import seed_mesh, shard_seeds, use_all_cores
from trackjax.metrics import absorbed_power, wk_weighted_rms
from trackjax.metrics.vehicles import DIVERGED_ACC, LIFT_GAP_M
from trackjax.papers.seed001 import static_vs_p0
from trackjax.progress import tick
from trackjax.road import RoadInput, sinusoid_profile
from trackjax.simulate import simulate
from trackjax.stepsize import check_step
from trackjax.vehicles.inplane import (
    InplaneModel,
    InplaneState,
    inplane_inputs,
    inplane_preset,
)

PRESET = "solomon2011_vehicle"
MODEL = InplaneModel()
OUTPUTS = ("hull_acc", "driver_acc", "z", "pitch", "stroke_dyn", "gap")


@dataclasses.dataclass(frozen=True)
class Config:
    """Sizes: wavelengths [m], amplitudes [m], speeds [km/h], p0 [MPa], d [mm], times [s].

    comfort_cases: (speed [km/h], wavelength [m], amplitude [m]) of the comfort sweep.
    """

    duration: float = 10.0
    settle: float = 3.0
    dt: float = 1e-3
    save_every: int = 2
    dx: float = 0.02
    batch: int = 32
    wavelengths: tuple = (1.0, 2.0, 4.0, 8.0, 16.0)
    amplitudes: tuple = (0.01, 0.025, 0.05)
    speeds_kmh: tuple = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
    p0_mpa: tuple = (4.0, 6.0, 8.5, 11.0, 14.0)
    d_mm: tuple = (4.0, 6.0, 8.0, 12.0, 16.0)
    comfort_cases: tuple = ((30.0, 8.0, 0.025), (30.0, 2.0, 0.025), (40.0, 1.0, 0.01))

    def validate(self):
        if not 0 <= self.settle < self.duration:
            raise ValueError(f"settle = {self.settle} s; allowed: [0, duration = {self.duration})")
        if int(round(self.duration / self.dt)) % self.save_every:
            raise ValueError(f"save_every = {self.save_every} must divide the number of steps")
        return self


def small_config(**kw) -> Config:
    """Tiny size (tests): 2 s, 2 x 1 x 2 grid, 2 x 2 comfort sweep at one excitation."""
    base = dict(duration=2.0, settle=0.5, batch=4, wavelengths=(2.0, 8.0), amplitudes=(0.025,),
                speeds_kmh=(20.0, 40.0), p0_mpa=(6.0, 11.0), d_mm=(6.0, 12.0),
                comfort_cases=((30.0, 2.0, 0.025),))
    return Config(**(base | kw)).validate()


def _nominal(params):
    u = params.suspension.unit
    return float(u.p0) / 1e6, float(u.tube_diameter) * 1e3


def runs(cfg: Config, params) -> list[dict]:
    p0, d = _nominal(params)
    out = [dict(kind="grid", speed_kmh=v, wavelength=lam, amplitude=a, p0_mpa=p0, d_mm=d)
           for lam in cfg.wavelengths for a in cfg.amplitudes for v in cfg.speeds_kmh]
    out += [dict(kind="comfort", speed_kmh=v, wavelength=lam, amplitude=a, p0_mpa=pp, d_mm=dd)
            for (v, lam, a) in cfg.comfort_cases for pp in cfg.p0_mpa for dd in cfg.d_mm]
    return out


def _inputs(params, run, cfg: Config):
    x = np.asarray(params.stations, dtype=float)
    v = run["speed_kmh"] / 3.6
    n = int(round(cfg.duration / cfg.dt))
    length = v * cfg.duration + float(x[0] - x[-1]) + 5 * cfg.dx
    z = sinusoid_profile(length, cfg.dx, run["wavelength"], run["amplitude"])
    return inplane_inputs(params, z, cfg.dx, v, cfg.dt, n)


def _one(base, theta, u, k0, dt, save_every):
    p = replace(base, {"suspension.unit.p0": theta[0], "suspension.unit.tube_diameter": theta[1]})
    o = simulate(MODEL, p, u, dt, outputs=OUTPUTS, save_every=save_every).out
    h = dt * save_every

    def rms(x):
        return jnp.sqrt(jnp.mean(x[k0:] ** 2, axis=0))

    z = o["z"][k0:]
    return {
        "hull_acc_rms": rms(o["hull_acc"]), "driver_acc_rms": rms(o["driver_acc"]),
        "driver_wk_rms": wk_weighted_rms(o["driver_acc"], h, k0),
        "driver_ap": absorbed_power(o["driver_acc"], h, k0),
        "z_rms": jnp.sqrt(jnp.mean((z - jnp.mean(z)) ** 2)),
        "pitch_rms": jnp.sqrt(jnp.mean((o["pitch"][k0:] - jnp.mean(o["pitch"][k0:])) ** 2)),
        "stroke_rms": jnp.max(rms(o["stroke_dyn"])),
        "lift_fraction": jnp.max(jnp.mean(o["gap"][k0:] > LIFT_GAP_M, axis=0)),
        "peak_acc": jnp.max(jnp.abs(o["hull_acc"])),
    }


@functools.partial(jax.jit, static_argnames=("k0", "dt", "save_every"))
def _kernel(base, theta, u, k0, dt, save_every):
    return jax.vmap(lambda th, uu: _one(base, th, uu, k0, dt, save_every))(theta, u)


@jax.jit
def rest_jacobian(params):
    """d(vector field)/d(state) at the static equilibrium on level ground (flat state in
    InplaneState order: z, vz, theta, vtheta, w (N), vw (N), span_u, span_v)."""
    prep = MODEL.prepare(params)
    st = prep.static
    zero = jnp.zeros_like(st.z)
    y0 = InplaneState(z=st.z, vz=zero, theta=st.theta, vtheta=zero, w=st.w,
                      vw=jnp.zeros_like(st.w), span_u=zero, span_v=zero)
    u = RoadInput(jnp.zeros_like(st.w), jnp.zeros_like(st.w))
    flat, unravel = ravel_pytree(y0)

    def f(v):
        return ravel_pytree(MODEL.vector_field(0.0, unravel(v), (prep, u)))[0]

    return jax.jacfwd(f)(flat)


def linear_modes(params) -> list[dict]:
    """Damped modes of the linearisation at rest, seal friction off: f [Hz], zeta, kind."""
    p = replace(params, {"suspension.unit.f_piston": 0.0, "suspension.unit.f_rod": 0.0})
    nw = p.n_wheels
    lam, vec = np.linalg.eig(np.asarray(rest_jacobian(p)))
    half = 0.5 * float(np.ptp(np.asarray(p.stations)))
    pos = np.r_[0, 2, 4:4 + nw, 4 + 2 * nw]  # z, theta, w_i, span_u
    out = []
    for i in sorted(np.flatnonzero(lam.imag > 1e-6), key=lambda i: abs(lam[i])):
        amp = np.abs(vec[pos, i])
        amp[1] *= half
        j = int(np.argmax(amp))
        kind = "bounce" if j == 0 else "pitch" if j == 1 else (
            "track span" if j == len(pos) - 1 else f"wheel {j - 1}")
        out.append({"kind": kind, "f_hz": float(abs(lam[i]) / (2 * np.pi)),
                    "zeta": float(-lam[i].real / abs(lam[i]))})
    return out


def run(config: Config | None = None, progress=print, all_cores=True) -> dict:
    """Every sinusoid run of ``config``; JSON-ready dict (all_cores as seed001.run)."""
    cfg = (config or Config()).validate()
    n_dev = use_all_cores() if all_cores else len(jax.devices())
    batch = cfg.batch + (-cfg.batch) % n_dev
    base = inplane_preset(PRESET)
    t0 = time.time()
    rs = runs(cfg, base)
    flat = jnp.zeros((3, base.n_wheels), dtype=jnp.result_type(float))
    for p0, d in sorted({(r["p0_mpa"], r["d_mm"]) for r in rs}):  # the boundary dt check
        check_step(MODEL, replace(base, {
            "suspension.unit.p0": p0 * 1e6,
            "suspension.unit.tube_diameter": d * 1e-3,
        }),
                   RoadInput(flat, flat), cfg.dt)
    k0 = int(round(cfg.settle / (cfg.dt * cfg.save_every)))
    progress(f"seed000: {len(rs)} sinusoid runs of {cfg.duration:g} s, {n_dev} device(s)")
    results = []
    mesh = seed_mesh()
    for b0 in range(0, len(rs), batch):
        chunk = rs[b0:b0 + batch]
        full = chunk + [chunk[-1]] * (batch - len(chunk))
        us = [_inputs(base, r, cfg) for r in full]
        u = RoadInput(np.stack([np.asarray(x.q) for x in us]),
                      np.stack([np.asarray(x.qdot) for x in us]))
        theta = jnp.asarray([[r["p0_mpa"] * 1e6, r["d_mm"] * 1e-3] for r in full])
        (theta, u), _ = shard_seeds((theta, u), mesh)
        m = _kernel(base, theta, u, k0, cfg.dt, cfg.save_every)
        m = {k: np.asarray(v) for k, v in m.items()}
        for i, r in enumerate(chunk):
            vals = {k: float(v[i]) for k, v in m.items()}
            ok = all(math.isfinite(x) for x in vals.values()) and vals["peak_acc"] < DIVERGED_ACC
            results.append(r | vals | {"f_hz": r["speed_kmh"] / 3.6 / r["wavelength"], "ok": ok})
        tick(progress, min(b0 + batch, len(rs)), len(rs), "seed000 runs")
        progress(f"  batch {b0 // batch + 1}/{math.ceil(len(rs) / batch)} "
                 f"({time.time() - t0:.0f} s)")
    p0, d = _nominal(base)
    return {"config": dataclasses.asdict(cfg), "runs": results, "modes": linear_modes(base),
            "nominal": {"p0_mpa": p0, "d_mm": d}, "wall_s": time.time() - t0, "devices": n_dev,
            "static_vs_p0": static_vs_p0(base, cfg.p0_mpa)}
