"""Reproduce seed 003's DLC study: Model 1 vs Model 2 over road class, speed, body mass.

Seed 003 §4 reports the reduction of DLC by Model 2 relative to Model 1,
100 (DLC_1 - DLC_2)/DLC_1 [%], for ISO classes A-E at 40 km/h; for 20-70 km/h on class
D; for body mass 25-200 % of m_b on class C at 40 km/h. We run both struts on the same
road seeds (common random numbers), ``n_seeds`` >= 64 per point, and report for each
point the mean DLC of each model with its 95 % CI and the mean paired reduction with
its 95 % CI, next to the paper's percentage. Nothing is tuned: the models are the
paper's equations with Table 1 (readings in trackjax/hydraulics/strut.py). The table and
figures are written by trackjax/reproduce/seed003.py.
"""

from __future__ import annotations

import time

import numpy as np

from trackjax.montecarlo import quarter_car_monte_carlo, summarize
from trackjax.progress import tick
from trackjax.vehicles.quarter_car import quarter_car_preset

PAPER_CLASS = {"A": 2.69, "B": 4.41, "C": 6.97, "D": 11.54, "E": 19.27}
PAPER_SPEED = {20: 5.74, 30: 5.88, 40: 6.97, 50: 7.96, 60: 8.68, 70: 8.61}
PAPER_MASS = {25: 3.11, 50: 4.86, 75: 6.78, 100: 6.97, 125: 4.23, 150: 4.18, 175: 5.75,
              200: 4.8}
# The paper labels the 40 km/h point of the speed sweep (class D) and the 100 % point of
# the mass sweep (class C) with the same 6.97 % as class C at 40 km/h; reported as printed.


def _point(road_class, speed_kmh, mass_scale, n_seeds, duration, dt, seed):
    res = {}
    for strut in ("model1", "model2"):
        p = quarter_car_preset(strut=strut)
        if mass_scale != 1.0:
            p = quarter_car_preset(strut=strut, body_mass=p.body_mass * mass_scale)
        res[strut] = quarter_car_monte_carlo(p, road_class, speed_kmh / 3.6, n_seeds,
                                             seed=seed, duration=duration, dt=dt)
    d1, d2 = res["model1"]["dlc"], res["model2"]["dlc"]
    red = 100.0 * (d1 - d2) / d1
    return {
        "dlc_model1": summarize(d1),
        "dlc_model2": summarize(d2),
        "reduction_pct": summarize(red),
        "tire_force_min_model1": float(np.min(res["model1"]["tire_force_min"])),
        "lift_off_model1": summarize(res["model1"]["lift_off_fraction"]),
        "lift_off_model2": summarize(res["model2"]["lift_off_fraction"]),
        "stroke_rms_model1": summarize(res["model1"]["stroke_rms"]),
    }


def run(n_seeds=64, duration=60.0, dt=1e-3, seed=0, progress=print):
    t0 = time.time()
    out = {"class": {}, "speed": {}, "mass": {}, "n_seeds": n_seeds, "duration_s": duration,
           "dt_s": dt, "seed": seed}
    n_points = len(PAPER_CLASS) + len(PAPER_SPEED) + len(PAPER_MASS)
    for c in PAPER_CLASS:
        tick(progress, len(out["class"]), n_points, "seed003 points")
        out["class"][c] = _point(c, 40.0, 1.0, n_seeds, duration, dt, seed)
        progress(f"class {c}: done ({time.time() - t0:.0f} s)")
    for v in PAPER_SPEED:
        tick(progress, len(PAPER_CLASS) + len(out["speed"]), n_points, "seed003 points")
        out["speed"][v] = _point("D", float(v), 1.0, n_seeds, duration, dt, seed)
        progress(f"speed {v} km/h: done ({time.time() - t0:.0f} s)")
    for m in PAPER_MASS:
        tick(progress, n_points - len(PAPER_MASS) + len(out["mass"]), n_points, "seed003 points")
        out["mass"][m] = _point("C", 40.0, m / 100.0, n_seeds, duration, dt, seed)
        progress(f"mass {m} %: done ({time.time() - t0:.0f} s)")
    tick(progress, n_points, n_points, "seed003 points")
    out["wall_s"] = time.time() - t0
    return out
